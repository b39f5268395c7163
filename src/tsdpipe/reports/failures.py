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
from tsdpipe.reports.comparisons import COMPARISONS, outcome_matrix, paired_bootstrap, pp
from tsdpipe.datasets.registry import sort_by_dataset

SUCCESS, UNCLASSIFIED = "success", "unclassified"
TABLE_COLUMNS = ["task", "dataset", "seed", "eval_seed", "class", "phase", "failure", "count", "episodes", "share"]
COMPARISON_COLUMNS = ["task", "dataset_a", "dataset_b", "stopped_after", "seeds", "episodes", "share_a", "share_b",
                      "diff", "ci_low", "ci_high", "resolved", "precise_share", "agile_share"]
# The ablations of the paper's mechanism: (ablation, reference, the saliency class it removes).
ABLATIONS = (("B2_no_precise", "B2", "precise"), ("B2_no_agile", "B2", "agile"))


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


def next_phase(task: str, phase: str) -> str | None:
    """The phase an episode that stopped after ``phase`` failed to reach (None after the last)."""
    order = stop_order(task)
    i = order.index(phase)
    return order[i + 1] if i + 1 < len(order) else None


def phase_skill_shares(task: str, phase_steps: Sequence[dict], precise: Sequence[np.ndarray],
                       agile: Sequence[np.ndarray]) -> dict[str, tuple[float, float]]:
    """Per phase of ``task``: the shares of the demos' frames on the way to it (from the step the
    phase before it first held, or the start, to the step it first held) that TSD marks precise
    and agile, pooled over demos.

    Parameters
    ----------
    phase_steps : per demo, the first step (1-based action count) at which each phase held
        (``replay.json``'s ``per_demo[i]["phase_steps"]``).
    precise, agile : per demo, TSD's masks (``saliency.h5``), the same demos in the same order.

    Phases that no demo reaches after its predecessor are left out.
    """
    totals: dict[str, list[int]] = {}
    for steps, p, a in zip(phase_steps, precise, agile):
        start = 0
        for name in phases_of(task):
            end = steps.get(name)
            if end is None:
                break
            if end > start:
                counts = totals.setdefault(name, [0, 0, 0])
                counts[0] += end - start
                counts[1] += int(np.count_nonzero(np.asarray(p[start:end], dtype=bool)))
                counts[2] += int(np.count_nonzero(np.asarray(a[start:end], dtype=bool)))
            start = max(start, end)
    return {name: (c[1] / c[0], c[2] / c[0]) for name, c in totals.items()}


def _stop_matrix(side: pd.DataFrame, phase: str) -> np.ndarray:
    """(seeds, episodes) 1 where the episode failed having got no further than ``phase``."""
    stopped = (~side["success"].astype(bool)) & (side["phase"] == phase)
    return outcome_matrix(side.assign(success=stopped))


def failure_comparisons(episodes: pd.DataFrame, pairs: Sequence[tuple[str, str]] = COMPARISONS,
                        skills: dict[str, dict[str, tuple[float, float]]] | None = None) -> pd.DataFrame:
    """Paired differences ``a - b`` of the share of episodes that failed after each phase.

    For every pair of :data:`tsdpipe.reports.comparisons.COMPARISONS` evaluated on the same episodes and
    every phase either side stopped after, the difference of pooled shares and its 95%
    hierarchical-bootstrap interval (:func:`tsdpipe.reports.comparisons.paired_bootstrap`: seeds drawn per
    dataset, episodes shared). Pairs evaluated on different episodes are left out here
    (:func:`tsdpipe.reports.comparisons.comparison_table` already refuses them). ``skills``: per
    task, :func:`phase_skill_shares`; each row then says how precise and agile the demos' way to
    the phase those episodes failed to reach is (NaN where not given).
    """
    skills = skills or {}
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
                precise_share, agile_share = skills.get(task, {}).get(next_phase(task, phase), (np.nan, np.nan))
                rows.append({"task": task, "dataset_a": name_a, "dataset_b": name_b, "stopped_after": phase,
                             "seeds": f"{a.shape[0]}/{b.shape[0]}", "episodes": a.shape[1],
                             "share_a": a.mean(), "share_b": b.mean(), "diff": diff, "ci_low": low,
                             "ci_high": high, "resolved": bool(low > 0 or high < 0),
                             "precise_share": precise_share, "agile_share": agile_share})
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def mechanism_sentence(task: str, comparisons: pd.DataFrame) -> str | None:
    """Whether ``task``'s ablations fail where the paper says (without precise segments, grasping
    and fine alignment; without agile ones, obstacle avoidance): one sentence, or None where no
    ablation was compared with B2.

    An ablation's extra failures count for the mechanism where they stop before a phase whose way
    in the demos is richer in the saliency class it removed than in the other (``precise_share``
    against ``agile_share``); only resolved increases count.
    """
    of_task = comparisons[comparisons["task"] == task]
    parts = []
    for ablation, reference, removed in ABLATIONS:
        rows = of_task[(of_task["dataset_a"] == ablation) & (of_task["dataset_b"] == reference)]
        if rows.empty:
            continue
        other = "agile" if removed == "precise" else "precise"
        more = rows[rows["resolved"] & (rows["diff"] > 0)]
        if more.empty:
            parts.append(f"{ablation} − {reference}: no resolved increase of failures at any phase, so the "
                         f"mechanism is not shown")
            continue
        shares = [(r.get(f"{removed}_share", np.nan), r.get(f"{other}_share", np.nan)) for _, r in more.iterrows()]
        where = [f"{pp(r['diff'])} pp {stop_words(task, r.stopped_after)} [{pp(r.ci_low)}, {pp(r.ci_high)}]"
                 + ("" if np.isnan(mine) else f" ({100 * mine:.0f}% {removed}, {100 * theirs:.0f}% {other} frames "
                                              "on the demos' way to the next phase)")
                 for (_, r), (mine, theirs) in zip(more.iterrows(), shares)]
        if any(np.isnan(mine) for mine, _ in shares):
            verdict = "not read by phase (no phase skill shares)"
        else:
            fits = [mine > theirs for mine, theirs in shares]
            verdict = ("where the paper's mechanism says" if all(fits) else
                       "partly where the paper's mechanism says" if any(fits) else
                       "not where the paper's mechanism says")
        parts.append(f"{ablation} − {reference} fails more " + "; ".join(where) + f": {verdict} "
                     f"(without {removed} segments, more failures on the way to {removed} phases)")
    return "Mechanism: " + "; ".join(parts) + "." if parts else None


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
            lines = [f"{r.dataset_a} − {r.dataset_b} {pp(r['diff'])} pp {stop_words(task, r.stopped_after)} "
                     f"[{pp(r.ci_low)}, {pp(r.ci_high)}]" for _, r in resolved.iterrows()]
            text += " Resolved differences in where episodes fail: " + "; ".join(lines) + "."
        else:
            text += " No difference between compared datasets in where episodes fail is resolved."
        mechanism = mechanism_sentence(task, comparisons)
        if mechanism:
            text += " " + mechanism
    return text
