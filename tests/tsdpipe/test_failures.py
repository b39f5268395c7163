"""Failure tables, their paired differences, the summary paragraph and the figure, from evaluation
JSONs written here (the evaluator's own records are checked in tests/policy/test_evaluate.py)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tsdpipe.reports import failures
from tsdpipe.reports import figures
from tsdpipe.reports import cli as reports_cli
from tsdpipe.reports import tables as reports

EPISODES = 60


def _write_eval(path, dataset: str, seed: int, outcomes: list[tuple]) -> str:
    """An evaluation JSON of Can; ``outcomes`` is (success, phase, failure) per episode."""
    per_episode = [{"episode": i, "success": s, "steps": 10, **({"phase": p, "failure": f} if p else {})}
                   for i, (s, p, f) in enumerate(outcomes)]
    k = sum(s for s, _, _ in outcomes)
    path.write_text(json.dumps({"task": "can", "train_seed": seed, "eval_seed": 1000, "episodes": len(outcomes),
                                "successes": k, "success_rate": k / len(outcomes), "per_episode": per_episode,
                                "tags": {"dataset": dataset}}))
    return str(path)


@pytest.fixture
def evals(tmp_path):
    """B3 fails 10 of 60 episodes after lifting (lost); B2 fails those and 20 more before reaching
    (stalled), three seeds each, on the same episodes."""
    paths = []
    for seed in range(3):
        b3 = [(True, "placed", None)] * EPISODES
        b3[:10] = [(False, "lifted", "lost")] * 10
        b2 = list(b3)
        b2[10:30] = [(False, "start", "stalled")] * 20
        paths.append(_write_eval(tmp_path / f"B3_{seed}.json", "B3", seed, b3))
        paths.append(_write_eval(tmp_path / f"B2_{seed}.json", "B2", seed, b2))
    return paths


def test_the_table_counts_every_class_of_every_policy_and_shares_add_up(evals):
    table = failures.failure_table(reports.episode_rows(evals))
    assert list(table.columns) == failures.TABLE_COLUMNS
    assert table.groupby(["dataset", "seed"])["share"].sum().to_numpy() == pytest.approx(1.0)
    b2 = table[(table["dataset"] == "B2") & (table["seed"] == 0)].set_index("class")
    assert b2.loc["start: stalled", "count"] == 20 and b2.loc["lifted: lost", "count"] == 10
    assert b2.loc["success", "count"] == 30 and b2.loc["start: stalled", "phase"] == "start"
    # the stack's order: earlier phases first, success last
    assert list(b2.index) == ["start: stalled", "lifted: lost", "success"]
    assert table["dataset"].tolist()[0] == "B2"  # paper order: B2 before B3


def test_the_paired_difference_is_resolved_where_the_failures_differ(evals):
    table = failures.failure_comparisons(reports.episode_rows(evals))
    rows = table[(table["dataset_a"] == "B2") & (table["dataset_b"] == "B3")].set_index("stopped_after")
    assert set(rows.index) == {"start", "lifted"}
    assert rows.loc["start", "diff"] == pytest.approx(20 / EPISODES) and rows.loc["start", "resolved"]
    assert rows.loc["lifted", "diff"] == 0.0 and not rows.loc["lifted", "resolved"]


def test_an_episode_recorded_without_phases_is_unclassified(tmp_path):
    path = _write_eval(tmp_path / "old.json", "B3", 0, [(False, None, None), (True, None, None)])
    table = failures.failure_table(reports.episode_rows([path])).set_index("class")
    assert table.loc["unclassified", "count"] == 1 and table.loc["success", "count"] == 1


def test_the_summary_paragraph_names_where_most_episodes_fail(evals, tmp_path):
    episodes = reports.episode_rows(evals)
    table, comparisons = failures.failure_table(episodes), failures.failure_comparisons(episodes)
    text = failures.task_paragraph("can", table, comparisons)
    assert "B2: 90 of 180 failed, most before *reached* (60: stalled 60)" in text
    assert "B3: 30 of 180 failed, most after *lifted* (30: lost 30)" in text
    assert "B2 − B3 +33.3 pp before *reached*" in text


def test_the_cli_writes_both_tables_and_the_figure_reads_them_back(evals, tmp_path):
    out = tmp_path / "tables"
    assert reports_cli.main(["failures", *evals, "--csv", str(out / "failures.csv"),
                         "--comparisons-csv", str(out / "failure_comparisons.csv")]) == 0
    table = reports.read_failure_table(out / "failures.csv")
    assert table[table["class"] == "success"]["phase"].eq("").all()
    pooled = failures.pooled_classes(table)
    fig = figures.failure_bars(pooled, {"can": ("reached", "grasped", "lifted", "over_bin", "in_bin", "placed")})
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["B2", "B3"]
    # B2: stalled at the start, lost after lifting, success; B3: the last two
    heights = sorted(round(p.get_height(), 6) for p in ax.patches if p.get_height() > 0)
    assert heights == sorted(np.round(100 * np.array([1 / 3, 1 / 6, 1 / 2, 1 / 6, 5 / 6]), 6))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:3] == ["failed before reached", "failed after lifted", "success"]


def test_pooled_classes_pool_over_seeds():
    table = pd.DataFrame({"task": "can", "dataset": "B3", "seed": [0, 0, 1], "eval_seed": 0,
                          "class": ["start: moving", "success", "success"], "phase": ["start", "", ""],
                          "failure": ["moving", "", ""], "count": [2, 8, 10], "episodes": 10,
                          "share": [0.2, 0.8, 1.0]})
    pooled = failures.pooled_classes(table).set_index("class")
    assert pooled.loc["success", "count"] == 18 and pooled.loc["start: moving", "share"] == pytest.approx(0.1)
