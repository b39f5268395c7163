"""Paired differences between datasets, in success and in progress through the task's phases,
with intervals over seeds and episodes.

The question of the paper is a comparison ("condensed B2 is as good as full B3 and better than
random B1"), so the tables report differences with their uncertainty, not only rates side by
side. Every policy of a task is evaluated on the same initial states (episode ``i`` of the
evaluation seed), so two datasets' outcomes on episode ``i`` are paired: a hard initial state is
hard for both, and the difference is measured more precisely than two separate rates allow.

Two measures of the same episodes (:data:`METRICS`): *success* (0 or 1) and *progress*, the
share of the task's phases the episode completed (:func:`tsdcore.phases.progress`: 1 for a
success, 1/6 for a Can episode that reached the can and no more). Progress is graded, so it
separates policies that fail equally often at different phases; it weighs every phase alike,
whatever its difficulty.

Method: a two-level (hierarchical) bootstrap of the pooled-mean difference. One replicate draws
the training seeds of each dataset with replacement (independently: seeds of two datasets are
separate trainings), and the evaluation episodes with replacement, the same episode draw for both
datasets (the pairing); the replicate's difference is that of the two pooled means over the drawn
seeds and episodes. The 95% interval is the 2.5 and 97.5 percentiles of 10 000 replicates from a
fixed generator (the same table gives the same interval; both measures use the same draws). Seed
variation is covered only where a dataset has several seeds: with one seed on both sides the
``method`` column says so and the interval covers episode sampling alone. With three seeds the
seed level is resampled from three values, which understates a large between-seed spread.
Coverage of the true difference in success, measured on simulated experiments (3 seeds x 150
shared episodes, logistic success with per-seed offsets of standard deviation 0.15 / 0.5 / 1.0
logits, 300 experiments each): 98-100% / 93% / 87% for the nominal 95%;
tests/tsdpipe/test_comparisons.py checks the first case.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

# (a, b) pairs reported as a - b, in the order of the paper's questions.
COMPARISONS: tuple[tuple[str, str], ...] = (
    ("B2", "B3"), ("B2", "B1"), ("A2", "A3"), ("A2", "A1"),
    ("B2_no_agile", "B2"), ("B2_no_precise", "B2"), ("A3_expand_salient", "A3_expand_full"),
)
# The per-episode measures compared (columns of tsdpipe.reports.tables.episode_rows), in table order.
METRICS: tuple[str, ...] = ("success", "progress")
# mean_a / mean_b: the pooled mean of the metric (the success rate, or the mean progress).
COLUMNS = ["task", "dataset_a", "dataset_b", "metric", "seeds", "episodes", "mean_a", "mean_b", "diff",
           "ci_low", "ci_high", "resolved", "method"]
N_BOOTSTRAP = 10_000
BOOTSTRAP_SEED = 0


def outcome_matrix(episodes: pd.DataFrame, metric: str = "success") -> np.ndarray:
    """(seeds, episodes) values of ``metric`` for one (task, dataset), episodes in index order.

    ``episodes`` has columns ``seed``, ``episode`` and ``metric``; every seed must have run the
    same episodes (ValueError otherwise). A NaN value (progress of an episode recorded without
    its phase) stays NaN.
    """
    table = episodes.pivot(index="seed", columns="episode", values=metric)
    ran = episodes.pivot(index="seed", columns="episode", values="episode")
    if ran.isna().any().any():
        raise ValueError("seeds of one dataset were evaluated on different episodes")
    return table.to_numpy(dtype=float)


def paired_bootstrap(a: np.ndarray, b: np.ndarray, n_bootstrap: int = N_BOOTSTRAP,
                     seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """Difference of pooled means ``a - b`` and its 95% hierarchical-bootstrap interval.

    Parameters
    ----------
    a, b : (seeds, episodes) per-episode values (success 0/1, or progress in [0, 1]); column ``j``
        of both is the same initial state.
    n_bootstrap : replicates.
    seed : seed of the replicate draws.

    Returns
    -------
    (diff, low, high) as fractions (multiply by 100 for percentage points).
    """
    a, b = _paired_outcomes(a, b)
    rng = np.random.default_rng(seed)
    n_episodes = a.shape[1]
    # episode multiplicities of each replicate (shared by a and b: the pairing)
    weights = rng.multinomial(n_episodes, np.full(n_episodes, 1.0 / n_episodes), size=n_bootstrap)
    diffs = _pooled(a, weights, rng) - _pooled(b, weights, rng)
    low, high = np.percentile(diffs, [2.5, 97.5])
    return float(a.mean() - b.mean()), float(low), float(high)


def _paired_outcomes(a, b) -> tuple[np.ndarray, np.ndarray]:
    """``a`` and ``b`` as float (seeds, episodes) arrays over the same episodes (ValueError if not)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or a.shape[1] == 0:
        raise ValueError(f"outcomes must be (seeds, episodes) over the same episodes, got {a.shape} and {b.shape}")
    return a, b


def _pooled(outcomes: np.ndarray, weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Pooled mean per replicate over seeds drawn with replacement and weighted episodes."""
    n_seeds, n_episodes = outcomes.shape
    per_seed = weights @ outcomes.T / n_episodes  # (replicates, seeds)
    drawn = rng.integers(0, n_seeds, size=(len(weights), n_seeds))
    return np.take_along_axis(per_seed, drawn, axis=1).mean(axis=1)


def projected_half_width(a: np.ndarray, b: np.ndarray, n_seeds: int, n_episodes: int, repeats: int = 20,
                         n_bootstrap: int = 2000, seed: int = BOOTSTRAP_SEED) -> float:
    """Expected half-width of :func:`paired_bootstrap`'s 95% interval for a planned experiment.

    Projected from measured outcomes: each repeat builds an experiment of ``n_seeds`` training
    seeds per dataset and ``n_episodes`` shared initial states by drawing, with replacement,
    rows of ``a`` and of ``b`` (independently: separate trainings) and columns (shared: the
    pairing) from what was measured, and runs :func:`paired_bootstrap` on it.

    Parameters
    ----------
    a, b : (seeds, episodes) 0/1 outcomes measured on the same episodes.
    n_seeds : training seeds per dataset of the planned experiment.
    n_episodes : evaluation episodes per seed, shared by both datasets.
    repeats : planned experiments drawn; the result is their mean half-width.
    n_bootstrap, seed : replicates of each interval; seed of all draws.

    Returns
    -------
    Mean half-width as a fraction (multiply by 100 for percentage points). A plug-in projection:
    it assumes new seeds and initial states vary as the measured ones do, so it is only as good
    as the measured spread (few measured seeds measure it poorly). tests/tsdpipe/test_comparisons.py
    checks it against simulated experiments; docs/results.md against measured intervals.
    """
    a, b = _paired_outcomes(a, b)
    if n_seeds < 1 or n_episodes < 1:
        raise ValueError(f"a planned experiment needs at least one seed and episode, got {n_seeds} and {n_episodes}")
    rng = np.random.default_rng(seed)
    widths = []
    for _ in range(repeats):
        columns = rng.integers(0, a.shape[1], n_episodes)
        plan_a = a[rng.integers(0, a.shape[0], n_seeds)][:, columns]
        plan_b = b[rng.integers(0, b.shape[0], n_seeds)][:, columns]
        _, low, high = paired_bootstrap(plan_a, plan_b, n_bootstrap, int(rng.integers(2**31)))
        widths.append((high - low) / 2)
    return float(np.mean(widths))


def method_name(seeds_a: int, seeds_b: int) -> str:
    if seeds_a > 1 or seeds_b > 1:
        return "paired hierarchical bootstrap (seeds, then shared episodes)"
    return "paired bootstrap over shared episodes (one seed each: seed variation not covered)"


def comparison_table(episodes: pd.DataFrame, pairs: Sequence[tuple[str, str]] = COMPARISONS) -> pd.DataFrame:
    """One row per (task, pair, metric) whose two datasets are both in ``episodes``.

    ``episodes`` has columns ``task, dataset, seed, eval_seed, episode`` and every metric of
    :data:`METRICS` (:func:`tsdpipe.reports.tables.episode_rows`). Both datasets of a pair must
    have been evaluated on the same evaluation seed and episodes (ValueError naming them
    otherwise). A pair has no progress row where either side has an episode without a recorded
    phase (its progress is NaN).
    """
    rows = []
    for task in sorted(episodes["task"].unique()):
        of_task = episodes[episodes["task"] == task]
        present = set(of_task["dataset"])
        for name_a, name_b in pairs:
            if name_a not in present or name_b not in present:
                continue
            side_a, side_b = (of_task[of_task["dataset"] == n] for n in (name_a, name_b))
            same = (set(side_a["eval_seed"]) == set(side_b["eval_seed"])
                    and set(side_a["episode"]) == set(side_b["episode"]) and side_a["eval_seed"].nunique() == 1)
            if not same:
                raise ValueError(f"{task}: {name_a} and {name_b} were not evaluated on the same evaluation "
                                 f"seed and episodes, so they cannot be compared episode by episode")
            for metric in METRICS:
                a, b = outcome_matrix(side_a, metric), outcome_matrix(side_b, metric)
                if np.isnan(a).any() or np.isnan(b).any():
                    continue
                diff, low, high = paired_bootstrap(a, b)
                rows.append({"task": task, "dataset_a": name_a, "dataset_b": name_b, "metric": metric,
                             "seeds": f"{a.shape[0]}/{b.shape[0]}", "episodes": a.shape[1],
                             "mean_a": a.mean(), "mean_b": b.mean(), "diff": diff, "ci_low": low, "ci_high": high,
                             "resolved": bool(low > 0 or high < 0), "method": method_name(a.shape[0], b.shape[0])})
    return pd.DataFrame(rows, columns=COLUMNS)


def read_comparisons(path) -> pd.DataFrame:
    """comparisons.csv as written; a table written before progress was compared (no ``metric``
    column) is read as success rows."""
    table = pd.read_csv(path)
    if "metric" not in table.columns:
        table = table.rename(columns={"rate_a": "mean_a", "rate_b": "mean_b"})
        table.insert(3, "metric", "success")
    return table


def pp(x: float) -> str:
    """A fraction as signed percentage points, one decimal: ``+12.3``."""
    return f"{100 * x:+.1f}"


def difference_text(row) -> str:
    """``-17.3 pp [-28.2, -6.8], resolved`` from a comparisons.csv row."""
    state = "resolved" if row.resolved else "not resolved"
    return f"{pp(row['diff'])} pp [{pp(row.ci_low)}, {pp(row.ci_high)}], {state}"


def sentence(rows: pd.DataFrame) -> str:
    """One line of the summary on one comparison: its rows of every metric (same task and pair),
    each difference with its interval, and which of the measures resolve it."""
    first = rows.iloc[0]
    head = (f"{first.dataset_a} − {first.dataset_b}: " + "; ".join(f"{r.metric} {difference_text(r)}" for _, r in rows.iterrows())
            + f" (95% intervals; seeds {first.seeds}, {first.episodes} shared episodes)")
    resolved = rows[rows["resolved"]]
    if resolved.empty:
        return f"{head}: resolved by neither measure." if len(rows) > 1 else f"{head}: not resolved."
    parts = []
    for _, row in resolved.iterrows():
        better, worse = (row.dataset_a, row.dataset_b) if row["diff"] > 0 else (row.dataset_b, row.dataset_a)
        parts.append(f"{better} {'succeeds more often' if row.metric == 'success' else 'gets further'} than {worse}")
    which = " and ".join(resolved["metric"]) if len(resolved) < len(rows) or len(rows) == 1 else "both measures"
    return f"{head}: resolved by {which}, " + " and ".join(parts) + "."


def sentences(comparisons: pd.DataFrame) -> list[str]:
    """:func:`sentence` of every (task, pair) of ``comparisons``, in table order."""
    keys = ["task", "dataset_a", "dataset_b"]
    return [sentence(rows) for _, rows in comparisons.groupby(keys, sort=False)]
