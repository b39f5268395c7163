"""The pipeline's result tables: success per policy, pooled rates with Wilson intervals, the
per-episode rows the comparisons and failure classes start from, the summary's Markdown, and the
provenance manifest's entries. The verbs that write them: :mod:`tsdpipe.reports.cli`.

Success is reported as the pooled rate over all episodes of all seeds of a (task, dataset),
with a 95% Wilson score interval on those pooled episodes (episodes are Bernoulli trials; the
interval covers episode-level sampling, and seeds enter only as more episodes).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Sequence

import pandas as pd

from tsdcore.cli_util import read_json
from tsdcore.phases import progress
from tsdpipe.reports.comparisons import sentences
from tsdpipe.reports.failures import task_paragraph
from tsdpipe.datasets.registry import DATASETS, sort_by_dataset

SUCCESS_COLUMNS = ["task", "dataset", "seed", "eval_seed", "episodes", "successes", "success_rate"]
EVAL_KEYS = ("task", "train_seed", "eval_seed", "episodes", "successes", "success_rate", "per_episode")


def read_evaluation(path: str | Path) -> dict:
    """An evaluation JSON of ``python -m policy evaluate --tag dataset=NAME``, checked."""
    summary = read_json(path)
    missing = [k for k in EVAL_KEYS if not isinstance(summary, dict) or k not in summary]
    if missing:
        raise ValueError(f"{path}: not an evaluation summary (missing {', '.join(missing)})")
    if summary.get("tags", {}).get("dataset") is None:
        raise ValueError(f"{path}: evaluation has no 'dataset' tag (run evaluate with --tag dataset=NAME)")
    return summary


def success_rows(paths: Sequence[str | Path]) -> pd.DataFrame:
    """One row per evaluation JSON, in task / dataset (paper order) / seed order."""
    rows = []
    for path in paths:
        summary = read_evaluation(path)
        rows.append({"task": summary["task"], "dataset": summary["tags"]["dataset"],
                     "seed": int(summary["train_seed"]), "eval_seed": int(summary["eval_seed"]),
                     "episodes": int(summary["episodes"]), "successes": int(summary["successes"]),
                     "success_rate": float(summary["success_rate"])})
    table = pd.DataFrame(rows, columns=SUCCESS_COLUMNS)
    return sort_by_dataset(table, ["task", "dataset", "seed"]).reset_index(drop=True)


EPISODE_COLUMNS = ["task", "dataset", "seed", "eval_seed", "episode", "success", "progress", "phase", "failure"]


def episode_rows(paths: Sequence[str | Path]) -> pd.DataFrame:
    """One row per evaluation episode: task, dataset, seed (training), eval_seed, episode, success,
    progress (the share of the task's phases completed, :func:`tsdcore.phases.progress`; NaN
    where no phase was recorded), furthest phase and failure class (None where the evaluation
    did not record them)."""
    rows = []
    for path in paths:
        summary = read_evaluation(path)
        for entry in summary["per_episode"]:
            success, phase = bool(entry["success"]), entry.get("phase")
            rows.append({"task": summary["task"], "dataset": summary["tags"]["dataset"],
                         "seed": int(summary["train_seed"]), "eval_seed": int(summary["eval_seed"]),
                         "episode": int(entry["episode"]), "success": success,
                         "progress": progress(summary["task"], phase, success),
                         "phase": phase, "failure": entry.get("failure")})
    return pd.DataFrame(rows, columns=EPISODE_COLUMNS)


def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (bounds in [0, 1]; NaN for no trials)."""
    from scipy.stats import binomtest

    if trials == 0:
        return (float("nan"), float("nan"))
    interval = binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(interval.low), float(interval.high))


def pooled_success(success: pd.DataFrame) -> pd.DataFrame:
    """Per (task, dataset): seeds, episodes, successes, rate and its 95% Wilson interval."""
    rows = []
    for (task, dataset), group in success.groupby(["task", "dataset"], sort=False):
        n, k = int(group["episodes"].sum()), int(group["successes"].sum())
        lo, hi = wilson_interval(k, n)
        rows.append({"task": task, "dataset": dataset, "seeds": len(group), "episodes": n, "successes": k,
                     "success_rate": k / n, "ci_low": lo, "ci_high": hi})
    return pd.DataFrame(rows)


def summary_markdown(frames: pd.DataFrame, success: pd.DataFrame, comparisons: pd.DataFrame | None = None,
                     failures: pd.DataFrame | None = None, failure_comparisons: pd.DataFrame | None = None) -> str:
    """The paper-shaped summary: one table per task, datasets side by side, its comparisons, then
    how its episodes failed (``failures``: :func:`tsdpipe.reports.failures.failure_table`)."""
    pooled = pooled_success(success)
    lines = ["# Summary", "",
             "Frames = (observation, action) samples of the dataset. Success = pooled rate over all",
             "evaluation episodes of all seeds, with its 95% Wilson score interval.", ""]
    for task in sorted(frames["task"].unique()):
        f = frames[frames["task"] == task].set_index("dataset")
        p = pooled[pooled["task"] == task].set_index("dataset")
        names = [n for n in DATASETS if n in f.index]
        lines += [f"## {task}", "", "| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        lines.append("| frames | " + " | ".join(str(int(f.loc[n, "frames"])) for n in names) + " |")
        cells = []
        for n in names:
            if n in p.index:
                r = p.loc[n]
                cells.append(f"{100 * r.success_rate:.1f}% [{100 * r.ci_low:.0f}, {100 * r.ci_high:.0f}]"
                             f" (n={int(r.episodes)})")
            else:
                cells.append("–")
        lines += ["| success | " + " | ".join(cells) + " |", ""]
        if comparisons is not None and (comparisons["task"] == task).any():
            lines += ["Paired comparisons (difference of pooled success and of mean progress, the share of "
                      "the task's phases completed; 95% hierarchical-bootstrap intervals over seeds and shared "
                      "episodes; `tables/comparisons.csv`):", ""]
            lines += [f"- {line}" for line in sentences(comparisons[comparisons["task"] == task])]
            lines.append("")
        if failures is not None and (failures["task"] == task).any():
            lines += [task_paragraph(task, failures, failure_comparisons), ""]
    return "\n".join(lines)


def read_failure_table(path: str | Path) -> pd.DataFrame:
    """failures.csv as written (a success row's empty ``phase`` stays ``""``, not NaN)."""
    return pd.read_csv(path, keep_default_na=False)


def git_version(repo: Path) -> dict:
    """Commit of the code that ran, and whether the work tree had changes."""
    def git(*cmd):
        out = subprocess.run(["git", "-C", str(repo), *cmd], capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


# Top-level fields of the stages' JSON outputs that record how long something took (or on which
# CPU): they differ between two runs of the same code on the same data.
TIMING_KEYS = frozenset({"cpu",
    "wall_s", "wall_s_this_run", "detect_s", "env_s", "env_setup_s", "policy_s",
    "env_steps_per_s", "env_steps_per_s_per_worker", "policy_over_env_time", "policy_time_share",
    "samples_per_s", "steps_per_s", "time_share", "sim_seconds", "sim_seconds_per_held_out_demo",
})


def without_timings(data):
    """A JSON object without its top-level timing fields (anything else as it is)."""
    return {k: v for k, v in data.items() if k not in TIMING_KEYS} if isinstance(data, dict) else data


def manifest_entry(path: str | Path) -> dict:
    """``{"sha256", "bytes"}`` of one artifact, plus ``sha256_without_timings`` for a JSON file
    with timing fields: the sha256 of its content without them (sorted keys, compact), equal
    between two runs that computed the same thing."""
    from tsdcore.integrity import sha256_of

    entry = {"sha256": sha256_of(path), "bytes": Path(path).stat().st_size}
    if str(path).endswith(".json"):
        data = json.loads(Path(path).read_text())
        if isinstance(data, dict) and TIMING_KEYS & set(data):
            canonical = json.dumps(without_timings(data), sort_keys=True, separators=(",", ":"))
            entry["sha256_without_timings"] = hashlib.sha256(canonical.encode()).hexdigest()
    return entry
