"""Tables, figures and provenance from the pipeline's outputs: ``python -m tsdpipe.reports <verb>``.

Verbs
-----
success   results/tables/success.csv (task, dataset, seed, eval_seed, episodes, successes,
          success_rate) from evaluation JSONs (``python -m policy evaluate --tag dataset=... ``);
          ``seed`` is the training seed
comparisons  results/tables/comparisons.csv: paired differences between datasets
          (:mod:`tsdpipe.reports.comparisons`)
failures  results/tables/failures.csv (each policy's episodes by the phase they failed after
          and how) and failure_comparisons.csv (paired differences of those shares;
          :mod:`tsdpipe.reports.failures`)
summary   results/summary.md: per task, frames and success of every dataset side by side
figures   success vs frames per task, ablation and expansion bars, comparisons' forest plot,
          failure classes per task (PNG and PDF)
manifest  results/manifest.json: sha256 of every artifact (and of each JSON one without its
          timings), the config, the code version

Success is reported as the pooled rate over all episodes of all seeds of a (task, dataset),
with a 95% Wilson score interval on those pooled episodes (episodes are Bernoulli trials; the
interval covers episode-level sampling, and seeds enter only as more episodes).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
from pathlib import Path
from typing import Sequence

import pandas as pd

from tsdcore.cli_util import read_json
from tsdcore.phases import PHASES
from tsdpipe.reports.comparisons import comparison_table, sentence
from tsdpipe.reports.failures import failure_comparisons, failure_table, pooled_classes, task_paragraph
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


EPISODE_COLUMNS = ["task", "dataset", "seed", "eval_seed", "episode", "success", "phase", "failure"]


def episode_rows(paths: Sequence[str | Path]) -> pd.DataFrame:
    """One row per evaluation episode: task, dataset, seed (training), eval_seed, episode, success,
    furthest phase and failure class (None where the evaluation did not record them)."""
    rows = []
    for path in paths:
        summary = read_evaluation(path)
        for entry in summary["per_episode"]:
            rows.append({"task": summary["task"], "dataset": summary["tags"]["dataset"],
                         "seed": int(summary["train_seed"]), "eval_seed": int(summary["eval_seed"]),
                         "episode": int(entry["episode"]), "success": bool(entry["success"]),
                         "phase": entry.get("phase"), "failure": entry.get("failure")})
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
            lines += ["Paired comparisons (difference of pooled success, 95% hierarchical-bootstrap interval "
                      "over seeds and shared episodes; `tables/comparisons.csv`):", ""]
            lines += [f"- {sentence(row)}" for _, row in comparisons[comparisons["task"] == task].iterrows()]
            lines.append("")
        if failures is not None and (failures["task"] == task).any():
            lines += [task_paragraph(task, failures, failure_comparisons), ""]
    return "\n".join(lines)


def read_failure_table(path: str | Path) -> pd.DataFrame:
    """failures.csv as written (a success row's empty ``phase`` stays ``""``, not NaN)."""
    return pd.read_csv(path, keep_default_na=False)


def _cmd_summary(args: argparse.Namespace) -> None:
    comparisons = pd.read_csv(args.comparisons) if args.comparisons else None
    failure_comparisons = pd.read_csv(args.failure_comparisons) if args.failure_comparisons else None
    text = summary_markdown(pd.read_csv(args.frames), pd.read_csv(args.success), comparisons,
                            read_failure_table(args.failures) if args.failures else None, failure_comparisons)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)


def _cmd_figures(args: argparse.Namespace) -> None:
    from tsdpipe.reports import figures

    frames, success = pd.read_csv(args.frames), pd.read_csv(args.success)
    pooled = pooled_success(success).merge(frames[["task", "dataset", "frames"]], on=["task", "dataset"])
    figures.save(figures.success_vs_frames(pooled), args.success_vs_frames)
    figures.save(figures.dataset_bars(pooled, figures.ABLATIONS,
                                      "Ablations: TSD-condensed B2 without agile / without precise segments"),
                 args.ablations)
    figures.save(figures.dataset_bars(pooled, figures.EXPANSION,
                                      "Expansion: base A3 + salient intervals vs + as many frames of full demos"),
                 args.expansion)
    figures.save(figures.comparison_forest(pd.read_csv(args.comparisons)), args.forest)
    failures = pooled_classes(read_failure_table(args.failures))
    figures.save(figures.failure_bars(failures, PHASES), args.failure_bars)


def git_version(repo: Path) -> dict:
    """Commit of the code that ran, and whether the work tree had changes."""
    def git(*cmd):
        out = subprocess.run(["git", "-C", str(repo), *cmd], capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


# Top-level fields of the stages' JSON outputs that record how long something took: they differ
# between two runs of the same code on the same data.
TIMING_KEYS = frozenset({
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


def _cmd_manifest(args: argparse.Namespace) -> None:
    from tsdcore.cli_util import write_json

    artifacts = {str(p): manifest_entry(p) for p in sorted(args.files)}
    config = json.loads(args.config_json) if args.config_json else None
    write_json(args.out, {"code": git_version(Path(args.repo)), "config": config, "artifacts": artifacts})


def _cmd_comparisons(args: argparse.Namespace) -> None:
    table = comparison_table(episode_rows(args.evals))
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.csv, index=False)


def _cmd_failures(args: argparse.Namespace) -> None:
    episodes = episode_rows(args.evals)
    for table, path in ((failure_table(episodes), args.csv), (failure_comparisons(episodes), args.comparisons_csv)):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(path, index=False)


def _cmd_success(args: argparse.Namespace) -> None:
    table = success_rows(args.evals)
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.csv, index=False)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.reports", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("success", help="success table from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True)
    p.set_defaults(run=_cmd_success)
    p = verbs.add_parser("comparisons", help="paired dataset differences from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True)
    p.set_defaults(run=_cmd_comparisons)
    p = verbs.add_parser("failures", help="failure classes and their paired differences from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True, help="failures.csv: episodes per policy and class")
    p.add_argument("--comparisons-csv", required=True, help="failure_comparisons.csv: paired differences")
    p.set_defaults(run=_cmd_failures)
    p = verbs.add_parser("summary", help="paper-shaped Markdown summary")
    p.add_argument("--frames", required=True)
    p.add_argument("--success", required=True)
    p.add_argument("--comparisons", default=None, help="comparisons.csv (adds a sentence per comparison)")
    p.add_argument("--failures", default=None, help="failures.csv (adds a paragraph per task)")
    p.add_argument("--failure-comparisons", default=None, help="failure_comparisons.csv (for that paragraph)")
    p.add_argument("--out", required=True)
    p.set_defaults(run=_cmd_summary)
    p = verbs.add_parser("figures", help="success vs frames, ablation and expansion bars")
    p.add_argument("--frames", required=True)
    p.add_argument("--success", required=True)
    p.add_argument("--success-vs-frames", required=True, help="figure stem (writes .png and .pdf)")
    p.add_argument("--ablations", required=True, help="figure stem (writes .png and .pdf)")
    p.add_argument("--expansion", required=True, help="figure stem (writes .png and .pdf)")
    p.add_argument("--comparisons", required=True, help="comparisons.csv for the forest plot")
    p.add_argument("--forest", required=True, help="figure stem of the comparisons' forest plot")
    p.add_argument("--failures", required=True, help="failures.csv for the failure bars")
    p.add_argument("--failure-bars", required=True, help="figure stem of the failure classes per task")
    p.set_defaults(run=_cmd_figures)
    p = verbs.add_parser("manifest", help="sha256 of every artifact, config, code version")
    p.add_argument("files", nargs="+")
    p.add_argument("--config-json", default=None, help="the run's resolved configuration (JSON)")
    p.add_argument("--repo", default=".", help="repository whose commit made the artifacts")
    p.add_argument("--out", required=True)
    p.set_defaults(run=_cmd_manifest)
    from tsdcore.cli_util import dispatch

    return dispatch(parser, argv)
