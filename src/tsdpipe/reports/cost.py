"""What a run's policies cost: core-hours of training and evaluation per task and dataset.

Read from the records every run keeps (``<task>/policies/<dataset>/seed<s>/train.json`` and
``<task>/eval/<dataset>/seed<s>.json``), so a run resumed from its cache, or rebuilt from an
archived record, reports what each job cost when it was computed, on the machine that computed
it. The measure is *core-hours held*: a training's wall time (summed over its resumes) times its
torch threads, an evaluation's wall time times its workers (one process each), which is what a
cluster charges and, on a machine shared with other work, more than the CPU time proper.
Demonstrations, TSD and dataset builds are not included (minutes against the hours of the
policies: docs/results.md, "Cost").
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import pandas as pd

from tsdcore.cli_util import read_json
from tsdpipe.datasets.registry import sort_by_dataset
from tsdpipe.reports.tables import read_evaluation

COST_COLUMNS = ["task", "dataset", "policies", "train_steps", "training_core_h", "evaluation_core_h",
                "core_h", "cpus"]
TRAIN_KEYS = ("wall_s", "torch_threads", "steps", "cpu")


def training_cost(path: str | Path) -> dict:
    """task, dataset, seed (from the record's place in a results folder), steps, core-hours, CPU kind.

    ValueError naming the file where it is not a training record at
    ``<task>/policies/<dataset>/seed<s>/train.json``.
    """
    path = Path(path)
    parts = path.parts
    if len(parts) < 5 or parts[-4] != "policies" or not parts[-2].startswith("seed") or path.name != "train.json":
        raise ValueError(f"{path}: not a training record at <task>/policies/<dataset>/seed<s>/train.json")
    summary = read_json(path)
    missing = [k for k in TRAIN_KEYS if not isinstance(summary, dict) or k not in summary]
    if missing:
        raise ValueError(f"{path}: not a training summary (missing {', '.join(missing)})")
    return {"task": parts[-5], "dataset": parts[-3], "seed": int(parts[-2].removeprefix("seed")),
            "train_steps": int(summary["steps"]), "cpu": str(summary["cpu"]),
            "training_core_h": float(summary["wall_s"]) * int(summary["torch_threads"]) / 3600}


def evaluation_cost(path: str | Path) -> dict:
    """task, dataset, seed and core-hours (wall time x workers) of an evaluation record."""
    summary = read_evaluation(path)
    if "wall_s" not in summary or "workers" not in summary:
        raise ValueError(f"{path}: evaluation records no wall_s / workers")
    return {"task": summary["task"], "dataset": summary["tags"]["dataset"], "seed": int(summary["train_seed"]),
            "evaluation_core_h": float(summary["wall_s"]) * int(summary["workers"]) / 3600}


def cost_table(trainings: Sequence[str | Path], evaluations: Sequence[str | Path]) -> pd.DataFrame:
    """Per (task, dataset): policies, training steps, core-hours of training, of evaluation and both,
    and the CPU kinds the trainings ran on (``;``-joined), in task / dataset (paper order)."""
    train = pd.DataFrame([training_cost(p) for p in trainings],
                         columns=["task", "dataset", "seed", "train_steps", "cpu", "training_core_h"])
    evals = pd.DataFrame([evaluation_cost(p) for p in evaluations],
                         columns=["task", "dataset", "seed", "evaluation_core_h"])
    jobs = train.merge(evals, on=["task", "dataset", "seed"], how="outer")
    rows = []
    for (task, dataset), group in jobs.groupby(["task", "dataset"], sort=False):
        steps = sorted(set(group["train_steps"].dropna().astype(int)))
        training, evaluation = group["training_core_h"].sum(), group["evaluation_core_h"].sum()
        rows.append({"task": task, "dataset": dataset, "policies": len(group),
                     "train_steps": "/".join(map(str, steps)),
                     "training_core_h": training, "evaluation_core_h": evaluation,
                     "core_h": training + evaluation,
                     "cpus": ";".join(sorted(set(group["cpu"].dropna())))})
    table = pd.DataFrame(rows, columns=COST_COLUMNS)
    return sort_by_dataset(table, ["task", "dataset"]).reset_index(drop=True)


def task_totals(table: pd.DataFrame) -> pd.DataFrame:
    """Per task: policies and core-hours of training, evaluation and both (sums of :func:`cost_table`)."""
    sums = ["policies", "training_core_h", "evaluation_core_h", "core_h"]
    return table.groupby("task", sort=False)[sums].sum().reset_index()


def cost_markdown(table: pd.DataFrame) -> str:
    """The per-task totals as a Markdown table (core-hours to one decimal)."""
    lines = ["| task | policies | training core-h | evaluation core-h | total core-h |", "|---|---|---|---|---|"]
    for row in task_totals(table).itertuples(index=False):
        lines.append(f"| {row.task} | {row.policies} | {row.training_core_h:.1f} | {row.evaluation_core_h:.1f} "
                     f"| {row.core_h:.1f} |")
    return "\n".join(lines) + "\n"
