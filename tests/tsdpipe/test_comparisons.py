"""Paired comparisons: the bootstrap uses the pairing and the seeds, and covers the truth."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tsdpipe.reports import comparisons
from tsdpipe.reports import cli as reports_cli
from tsdpipe.reports import tables as reports


def test_identical_outcomes():
    a = np.random.default_rng(0).random((3, 40)) < 0.7
    same_seeds = np.tile(a[:1], (3, 1))
    assert comparisons.paired_bootstrap(same_seeds, same_seeds) == (0.0, 0.0, 0.0)
    # seeds that differ are drawn independently for the two datasets: an interval around 0
    diff, low, high = comparisons.paired_bootstrap(a, a.copy())
    assert diff == 0.0 and low < 0 < high


def test_pairing_narrows_the_interval():
    rng = np.random.default_rng(1)
    hard = rng.random(200) < 0.4  # initial states that defeat both policies
    a = np.tile(~hard, (3, 1))
    b = a.copy()
    b[:, rng.choice(np.flatnonzero(~hard), 10, replace=False)] = False  # b fails 10 more states
    diff, low, high = comparisons.paired_bootstrap(a, b)
    assert diff == pytest.approx(10 / 200)
    assert low > 0  # resolved: b fails a subset of a's states
    unpaired = comparisons.paired_bootstrap(a, b[:, rng.permutation(200)])
    assert (high - low) < 0.5 * (unpaired[2] - unpaired[1])


def test_seed_spread_widens_the_interval():
    rng = np.random.default_rng(2)
    b = rng.random((3, 150)) < 0.6
    steady = rng.random((3, 150)) < 0.7
    spread = np.vstack([rng.random(150) < p for p in (0.5, 0.7, 0.9)])
    w_steady = np.subtract(*comparisons.paired_bootstrap(steady, b)[2:0:-1])
    w_spread = np.subtract(*comparisons.paired_bootstrap(spread, b)[2:0:-1])
    assert w_spread > 1.3 * w_steady


def test_interval_covers_the_true_difference():
    """Simulated experiments: 3 seeds x 150 shared episodes, seed effects and episode difficulty."""
    rng = np.random.default_rng(3)
    hits, trials = 0, 300
    for _ in range(trials):
        difficulty = rng.normal(0, 1.0, 150)  # shared by both datasets: the pairing
        def arm(mean_logit):
            seeds = mean_logit + rng.normal(0, 0.15, (3, 1))
            return rng.random((3, 150)) < 1 / (1 + np.exp(-(seeds - difficulty)))
        a, b = arm(2.0), arm(1.5)
        # truth: expected pooled rate difference (seed effects and difficulty integrated out)
        z = rng.normal(0, 1, 20000)
        s = rng.normal(0, 0.15, 20000)
        truth = np.mean(1 / (1 + np.exp(-(2.0 + s - z)))) - np.mean(1 / (1 + np.exp(-(1.5 + s - z))))
        _, low, high = comparisons.paired_bootstrap(a, b, n_bootstrap=1000, seed=int(rng.integers(1 << 30)))
        hits += low <= truth <= high
    assert 0.88 <= hits / trials <= 0.99, hits / trials


def test_projection_from_a_pilot_predicts_the_interval_of_a_larger_experiment():
    """A 5-seed x 50-episode pilot projects the half-width of 12 seeds x 150 episodes."""
    rng = np.random.default_rng(4)

    def experiment(n_seeds, n_episodes):
        difficulty = rng.normal(0, 1.0, n_episodes)
        def arm(mean_logit, seed_sd):
            seeds = mean_logit + rng.normal(0, seed_sd, (n_seeds, 1))
            return rng.random((n_seeds, n_episodes)) < 1 / (1 + np.exp(-(seeds - difficulty)))
        return arm(0.4, 0.5), arm(1.1, 0.3)

    pilot = experiment(5, 50)
    measured = comparisons.paired_bootstrap(*pilot, n_bootstrap=1000)
    assert comparisons.projected_half_width(*pilot, 5, 50, repeats=10, n_bootstrap=1000) == pytest.approx(
        (measured[2] - measured[1]) / 2, rel=0.25)
    projected = comparisons.projected_half_width(*pilot, 12, 150, repeats=10, n_bootstrap=1000)
    actual = np.mean([np.diff(comparisons.paired_bootstrap(*experiment(12, 150), n_bootstrap=1000, seed=i)[1:])
                      for i in range(8)]) / 2
    assert 0.75 * actual <= projected <= 1.5 * actual, (projected, actual)
    assert projected < 0.75 * (measured[2] - measured[1]) / 2
    assert projected == comparisons.projected_half_width(*pilot, 12, 150, repeats=10, n_bootstrap=1000)


def _write_eval(path, dataset, train_seed, outcomes, eval_seed=0, phases=None, task="can"):
    """An evaluation file; ``phases`` (one per episode) are recorded where given."""
    per_episode = [{"episode": i, "env_seed": 10_000 + i, "success": bool(x), "steps": 5}
                   for i, x in enumerate(outcomes)]
    for entry, phase in zip(per_episode, phases or []):
        entry.update(phase=phase, failure=None if entry["success"] else "stalled")
    path.write_text(json.dumps({"task": task, "train_seed": train_seed, "eval_seed": eval_seed,
                                "episodes": len(outcomes), "successes": int(sum(outcomes)),
                                "success_rate": float(np.mean(outcomes)), "per_episode": per_episode,
                                "tags": {"dataset": dataset}}))
    return path


def test_table_from_evaluation_files(tmp_path):
    rng = np.random.default_rng(4)
    paths = [_write_eval(tmp_path / f"{d}_{s}.json", d, s, rng.random(30) < p)
             for d, p in (("B3", 0.9), ("B2", 0.85), ("B1", 0.5)) for s in range(3)]
    paths.append(_write_eval(tmp_path / "A3.json", "A3", 0, rng.random(30) < 0.8))
    table = comparisons.comparison_table(reports.episode_rows(paths))
    assert list(table.columns) == comparisons.COLUMNS
    # no phase recorded: success rows only
    assert table[["dataset_a", "dataset_b", "metric"]].values.tolist() == [["B2", "B3", "success"],
                                                                           ["B2", "B1", "success"]]
    row = table.iloc[1]
    assert row.seeds == "3/3" and row.episodes == 30 and "hierarchical" in row.method
    assert row["diff"] == pytest.approx(row.mean_a - row.mean_b)
    assert row.ci_low < row["diff"] < row.ci_high
    assert "B2 − B1: success" in comparisons.sentence(table.iloc[[1]])

    out = tmp_path / "comparisons.csv"
    assert reports_cli.main(["comparisons", *map(str, paths), "--csv", str(out)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out), table, check_dtype=False)
    # a table written before the metric column is read as success rows
    old = tmp_path / "old.csv"
    table.drop(columns="metric").rename(columns={"mean_a": "rate_a", "mean_b": "rate_b"}).to_csv(old, index=False)
    pd.testing.assert_frame_equal(comparisons.read_comparisons(old), pd.read_csv(out))


def test_progress_separates_datasets_whose_success_ties(tmp_path):
    """B2 and B3 succeed on the same 20 of 60 episodes; B3's failures mostly lift the can before
    losing it, B2's mostly never reach it: success ties, progress resolves."""
    rng = np.random.default_rng(5)
    success = np.zeros(60, bool)
    success[rng.choice(60, 20, replace=False)] = True
    failed = np.flatnonzero(~success)

    def phases_where(late_share, seed):
        draw = np.random.default_rng(seed).random(len(failed)) < late_share
        out = np.full(60, "placed", dtype=object)
        out[failed] = np.where(draw, "lifted", "start")
        return list(out)

    paths = []
    for s in range(3):
        paths.append(_write_eval(tmp_path / f"B3_{s}.json", "B3", s, success, phases=phases_where(0.9, s)))
        paths.append(_write_eval(tmp_path / f"B2_{s}.json", "B2", s, success, phases=phases_where(0.1, 10 + s)))
    episodes = reports.episode_rows(paths)
    assert set(episodes["progress"].round(6)) == {0.0, 0.5, 1.0}  # start, lifted (3 of Can's 6), success
    table = comparisons.comparison_table(episodes).set_index("metric")
    assert list(table.index) == list(comparisons.METRICS)
    tie, graded = table.loc["success"], table.loc["progress"]
    assert tie["diff"] == 0 and not tie.resolved
    assert graded["diff"] < -0.2 and graded.ci_high < 0 and graded.resolved
    line = comparisons.sentence(table.reset_index())
    assert "success +0.0 pp" in line and "resolved by progress, B3 gets further than B2" in line


def test_datasets_on_other_initial_states_are_refused(tmp_path):
    paths = [_write_eval(tmp_path / "B3.json", "B3", 0, [1, 0, 1]),
             _write_eval(tmp_path / "B2.json", "B2", 0, [1, 1, 1], eval_seed=5)]
    with pytest.raises(ValueError, match="can: B2 and B3 were not evaluated on the same"):
        comparisons.comparison_table(reports.episode_rows(paths))
