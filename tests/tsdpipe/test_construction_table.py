"""benchmarks/construction_study.py's verdict per construction, from a study's paired differences."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import construction_study  # noqa: E402


def differences(rows):
    return pd.DataFrame([{"dataset_a": a, "dataset_b": b, "metric": m, "mean_a": mean, "diff": d,
                          "ci_low": d - 0.1, "ci_high": d + 0.1, "resolved": abs(d) > 0.1}
                         for a, b, m, mean, d in rows])


def test_each_construction_pairs_its_condensed_arm_with_b3_and_its_own_random_arm():
    table = construction_study.construction_table(
        differences([("B2", "B3", "success", 0.6, -0.2), ("B2", "B3", "progress", 0.6, -0.05),
                     ("B2", "B1", "success", 0.6, -0.15), ("B2", "B1", "progress", 0.6, -0.12),
                     ("B2_decimated_joined", "B3", "success", 0.7, -0.08),
                     ("B2_decimated_joined", "B1_joined", "success", 0.7, 0.3),
                     # a pair of two random arms says nothing about a construction's verdict
                     ("B1_joined", "B3", "success", 0.4, -0.4)]),
        {"B2": {"frames": 16006, "frames_read": 16006, "segments": 327},
         "B2_decimated_joined": {"frames": 16006, "frames_read": 16006, "segments": 100}})
    assert list(table["construction"]) == ["segments", "decimated, joined"]  # the others were not measured
    segments, decimated = (row for _, row in table.iterrows())
    assert (segments["vs_full_success"], segments["vs_random_progress"], segments["success"]) == (-0.2, -0.12, 0.6)
    assert segments["vs_full_success_resolved"] and not segments["vs_full_progress_resolved"]
    assert decimated["random"] == "B1_joined" and decimated["vs_random_success"] == 0.3
    assert pd.isna(decimated["vs_full_progress"])

    text = construction_study.construction_markdown(table, eval_seed=1000)
    lines = text.splitlines()
    assert lines[2].startswith("| segments (B2 / B1) | 60.0% | 16006 (16006) | -20.0 [-30.0, -10.0]* | -5.0 [-15.0, +5.0] |")
    assert "| decimated, joined (B2_decimated_joined / B1_joined) | 70.0% |" in lines[3]
    assert "+30.0 [+20.0, +40.0]*" in lines[3] and "not measured" in lines[3]
    assert "Evaluation seed 1000" in text
