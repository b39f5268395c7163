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


def test_failure_bars_slant_long_names_and_widen_a_panel_of_many_bars():
    arms = ["B1", "B2", "B3", "B2_whole", "B1_whole", "B2_joined", "B1_joined", "B2_decimated_joined"]
    pooled = pd.DataFrame({"task": "can", "dataset": arms, "class": "success", "count": 10, "episodes": 10,
                           "share": 1.0})
    ax = figures.failure_bars(pooled, {"can": ("reached",)}).axes[0]
    assert {t.get_rotation() for t in ax.get_xticklabels()} == {30.0}
    assert ax.figure.get_figwidth() > 6.0  # eight bars get a wider panel than three
    renderer = ax.figure.canvas.get_renderer()
    names_bottom = min(t.get_window_extent(renderer).y0 for t in ax.get_xticklabels())
    assert ax.get_legend().get_window_extent(renderer).y1 <= names_bottom  # the legend clears the names
    short = figures.failure_bars(pooled[:3], {"can": ("reached",)}).axes[0]
    assert {t.get_rotation() for t in short.get_xticklabels()} == {0.0} and short.figure.get_figwidth() == 6.0


def test_pooled_classes_pool_over_seeds():
    table = pd.DataFrame({"task": "can", "dataset": "B3", "seed": [0, 0, 1], "eval_seed": 0,
                          "class": ["start: moving", "success", "success"], "phase": ["start", "", ""],
                          "failure": ["moving", "", ""], "count": [2, 8, 10], "episodes": 10,
                          "share": [0.2, 0.8, 1.0]})
    pooled = failures.pooled_classes(table).set_index("class")
    assert pooled.loc["success", "count"] == 18 and pooled.loc["start: moving", "share"] == pytest.approx(0.1)


def test_phase_skill_shares_read_tsd_masks_between_the_phases_first_steps():
    # Lift: reached at step 4, grasped at 6, lifted at 10 (1-based action counts)
    steps = [{"reached": 4, "grasped": 6, "lifted": 10}, {"reached": 2, "grasped": None, "lifted": None}]
    precise = [np.array([0, 0, 0, 0, 1, 1, 1, 0, 0, 0], bool), np.array([1, 1, 1], bool)]
    agile = [np.array([1, 1, 0, 0, 0, 0, 0, 0, 0, 0], bool), np.zeros(3, bool)]
    shares = failures.phase_skill_shares("lift", steps, precise, agile)
    # reached: frames 0-3 of demo 0 (2 agile) and 0-1 of demo 1 (2 precise); grasped: frames 4-5
    assert shares["reached"] == (pytest.approx(2 / 6), pytest.approx(2 / 6))
    assert shares["grasped"] == (1.0, 0.0) and shares["lifted"] == (0.25, 0.0)
    assert failures.next_phase("lift", "start") == "reached" and failures.next_phase("lift", "lifted") is None


def _ablation_evals(tmp_path, stops_of_ablation):
    """B2 and an ablation on Can, three seeds: B2 fails 5 of 60 after lifting; the ablation fails
    those and 20 more, stopping after each phase of ``stops_of_ablation``."""
    paths = []
    for seed in range(3):
        b2 = [(True, "placed", None)] * EPISODES
        b2[:5] = [(False, "lifted", "lost")] * 5
        ablation = list(b2)
        for i, (name, phase) in enumerate(stops_of_ablation):
            ablation[5 + 20 * i:25 + 20 * i] = [(False, phase, "stalled")] * 20
        paths.append(_write_eval(tmp_path / f"B2_{seed}.json", "B2", seed, b2))
        paths.append(_write_eval(tmp_path / f"{name}_{seed}.json", name, seed, ablation))
    return paths


def test_the_mechanism_sentence_reads_resolved_increases_by_the_skill_of_their_phase(tmp_path):
    # the demos' way to grasped is precise, to over_bin agile
    skills = {"can": {"reached": (0.1, 0.1), "grasped": (0.7, 0.0), "lifted": (0.1, 0.1), "over_bin": (0.0, 0.6),
                      "in_bin": (0.5, 0.0), "placed": (0.4, 0.0)}}
    no_precise = _ablation_evals(tmp_path, [("B2_no_precise", "reached")])  # fails on the way to grasped
    table = failures.failure_comparisons(reports.episode_rows(no_precise), skills=skills)
    row = table[(table["dataset_a"] == "B2_no_precise") & (table["stopped_after"] == "reached")].iloc[0]
    assert row.resolved and row.precise_share == 0.7 and row.agile_share == 0.0
    text = failures.mechanism_sentence("can", table)
    assert text.startswith("Mechanism: B2_no_precise − B2 fails more +33.3 pp after *reached*")
    assert "(70% precise, 0% agile frames on the demos' way to the next phase): where the paper's mechanism" in text
    assert "B2_no_agile" not in text

    other = tmp_path / "other"
    other.mkdir()
    no_agile = _ablation_evals(other, [("B2_no_agile", "reached")])  # an agile ablation failing at a precise phase
    table = failures.failure_comparisons(reports.episode_rows(no_agile), skills=skills)
    assert "B2_no_agile − B2 fails more +33.3 pp after *reached*" in failures.mechanism_sentence("can", table)
    assert ": not where the paper's mechanism says" in failures.mechanism_sentence("can", table)
    # no shares given: the increase is named, not read by phase; no ablation: no sentence
    plain = failures.failure_comparisons(reports.episode_rows(no_agile))
    assert "not read by phase" in failures.mechanism_sentence("can", plain)
    assert failures.mechanism_sentence("lift", plain) is None
    assert "Mechanism: B2_no_agile" in failures.task_paragraph("can", failures.failure_table(
        reports.episode_rows(no_agile)), table)
