"""Why policies fail: evaluation episodes classed by the phase they stopped after and how they ended.

An evaluation records, per episode, its furthest phase and failure class (:mod:`tsdcore.phases`).
Here they become ``results/tables/failures.csv`` (one row per policy and class, with its share of
the policy's episodes), paired differences of the share stopping after each phase between the
datasets :mod:`tsdpipe.reports.comparisons` compares (``failure_comparisons.csv``, the same hierarchical
bootstrap), and one paragraph per task for ``summary.md``. Classes are ``"<phase>: <how>"``
(``"lifted: lost"``), ``success``, and ``unclassified`` for an episode recorded without a phase
(an evaluation made before the phases were recorded).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from tsdcore.phases import FAILURE_CLASSES, START, phases_of
from tsdpipe.reports.comparisons import COMPARISONS, outcome_matrix, paired_bootstrap
from tsdpipe.datasets.registry import sort_by_dataset

SUCCESS, UNCLASSIFIED = "success", "unclassified"
TABLE_COLUMNS = ["task", "dataset", "seed", "eval_seed", "class", "phase", "failure", "count", "episodes", "share"]
COMPARISON_COLUMNS = ["task", "dataset_a", "dataset_b", "stopped_after", "seeds", "episodes", "share_a", "share_b",
                      "diff", "ci_low", "ci_high", "resolved"]


def stop_order(task: str) -> tuple[str, ...]:
    """Where a failed episode of ``task`` can stop, earliest first: START, then every phase."""
    return (START, *phases_of(task))


def stop_words(task: str, phase: str) -> str:
    """Where an episode failed, in words: ``after *lifted*``, or ``before *reached*`` for START."""
    return f"before *{phases_of(task)[0]}*" if phase == START else f"after *{phase}*"


def episode_class(success: bool, phase, failure) -> str:
    """``success``, ``"<phase>: <failure>"``, or ``unclassified`` when the record has no phase."""
    if success:
        return SUCCESS
    if not isinstance(phase, str) or failure not in FAILURE_CLASSES:
        return UNCLASSIFIED
    return f"{phase}: {failure}"


def class_order(task: str) -> list[str]:
    """Every class of ``task``'s table, in the order of the figure's stack (success last)."""
    return [UNCLASSIFIED] + [f"{p}: {f}" for p in stop_order(task) for f in FAILURE_CLASSES] + [SUCCESS]


def failure_table(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per (task, dataset, training seed, class) that occurs.

    Parameters
    ----------
    episodes : one row per evaluation episode with columns ``task, dataset, seed, eval_seed,
        episode, success, phase, failure`` (``tsdpipe.reports.tables.episode_rows``).

    Returns
    -------
    Columns :data:`TABLE_COLUMNS`; ``share`` is ``count / episodes`` of that policy, so a policy's
    shares add up to 1.
    """
    rows = []
    labelled = episodes.assign(**{"class": [episode_class(s, p, f) for s, p, f in
                                            zip(episodes["success"], episodes["phase"], episodes["failure"])]})
    for (task, dataset, seed, eval_seed), group in labelled.groupby(["task", "dataset", "seed", "eval_seed"],
                                                                    sort=False):
        counts = group["class"].value_counts()
        for rank, name in enumerate(class_order(task)):
            if name not in counts:
                continue
            phase, _, how = name.partition(": ")
            rows.append({"rank": rank, "task": task, "dataset": dataset, "seed": int(seed), "eval_seed": int(eval_seed),
                         "class": name, "phase": phase if how else "", "failure": how,
                         "count": int(counts[name]), "episodes": len(group), "share": counts[name] / len(group)})
    table = pd.DataFrame(rows, columns=["rank", *TABLE_COLUMNS])
    return sort_by_dataset(table, ["task", "dataset", "seed", "rank"]).drop(columns="rank").reset_index(drop=True)


def pooled_classes(table: pd.DataFrame) -> pd.DataFrame:
    """Per (task, dataset, class): count and share pooled over training seeds."""
    totals = table.drop_duplicates(["task", "dataset", "seed"]).groupby(["task", "dataset"])["episodes"].sum()
    pooled = table.groupby(["task", "dataset", "class", "phase", "failure"], as_index=False, sort=False)["count"].sum()
    pooled["episodes"] = [int(totals[(t, d)]) for t, d in zip(pooled["task"], pooled["dataset"])]
    pooled["share"] = pooled["count"] / pooled["episodes"]
    return pooled


def _stop_matrix(side: pd.DataFrame, phase: str) -> np.ndarray:
    """(seeds, episodes) 1 where the episode failed having got no further than ``phase``."""
    stopped = (~side["success"].astype(bool)) & (side["phase"] == phase)
    return outcome_matrix(side.assign(success=stopped))


def failure_comparisons(episodes: pd.DataFrame, pairs: Sequence[tuple[str, str]] = COMPARISONS) -> pd.DataFrame:
    """Paired differences ``a - b`` of the share of episodes that failed after each phase.

    For every pair of :data:`tsdpipe.reports.comparisons.COMPARISONS` evaluated on the same episodes and
    every phase either side stopped after, the difference of pooled shares and its 95%
    hierarchical-bootstrap interval (:func:`tsdpipe.reports.comparisons.paired_bootstrap`: seeds drawn per
    dataset, episodes shared). Pairs evaluated on different episodes are left out here
    (:func:`tsdpipe.reports.comparisons.comparison_table` already refuses them).
    """
    rows = []
    for task in sorted(episodes["task"].unique()):
        of_task = episodes[episodes["task"] == task]
        for name_a, name_b in pairs:
            side_a, side_b = (of_task[of_task["dataset"] == n] for n in (name_a, name_b))
            if side_a.empty or side_b.empty or set(side_a["episode"]) != set(side_b["episode"]):
                continue
            for phase in stop_order(task):
                a, b = _stop_matrix(side_a, phase), _stop_matrix(side_b, phase)
                if a.sum() == 0 and b.sum() == 0:
                    continue
                diff, low, high = paired_bootstrap(a, b)
                rows.append({"task": task, "dataset_a": name_a, "dataset_b": name_b, "stopped_after": phase,
                             "seeds": f"{a.shape[0]}/{b.shape[0]}", "episodes": a.shape[1],
                             "share_a": a.mean(), "share_b": b.mean(), "diff": diff, "ci_low": low,
                             "ci_high": high, "resolved": bool(low > 0 or high < 0)})
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def task_paragraph(task: str, table: pd.DataFrame, comparisons: pd.DataFrame | None = None) -> str:
    """One paragraph of ``summary.md`` on how ``task``'s policies fail (from :func:`failure_table`)."""
    pooled = pooled_classes(table[table["task"] == task])
    parts = []
    for dataset, group in pooled.groupby("dataset", sort=False):
        failed = group[group["class"] != SUCCESS]
        n, k = int(group["episodes"].iloc[0]), int(failed["count"].sum())
        if k == 0:
            parts.append(f"{dataset}: none of {n} episodes failed")
            continue
        by_phase = failed.groupby("phase", sort=False)["count"].sum()
        top = by_phase.idxmax()
        hows = failed[failed["phase"] == top].set_index("failure")["count"]
        how = ", ".join(f"{h} {int(hows[h])}" for h in FAILURE_CLASSES if h in hows)
        where = "without a phase recorded" if top == "" else stop_words(task, top)
        parts.append(f"{dataset}: {k} of {n} failed, most {where} ({int(by_phase[top])}: {how})")
    text = "Failures (furthest phase reached; `tables/failures.csv`): " + "; ".join(parts) + "."
    if comparisons is not None:
        resolved = comparisons[(comparisons["task"] == task) & comparisons["resolved"]]
        if len(resolved):
            lines = [f"{r.dataset_a} − {r.dataset_b} {100 * r['diff']:+.1f} pp {stop_words(task, r.stopped_after)} "
                     f"[{100 * r.ci_low:+.1f}, {100 * r.ci_high:+.1f}]" for _, r in resolved.iterrows()]
            text += " Resolved differences in where episodes fail: " + "; ".join(lines) + "."
        else:
            text += " No difference between compared datasets in where episodes fail is resolved."
    return text
