"""Tables and summary from per-job outputs; the interval is the Wilson score interval."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from tsdpipe.reports import tables as reports


def test_wilson_interval_matches_the_closed_form():
    lo, hi = reports.wilson_interval(0, 2)
    assert lo == 0.0 and hi == pytest.approx(0.6576, abs=1e-4)
    lo, hi = reports.wilson_interval(45, 50)
    assert (lo, hi) == pytest.approx((0.7864, 0.9565), abs=1e-4)
    assert reports.wilson_interval(50, 50)[1] == 1.0


def test_success_rows_summary_and_pooling(tmp_path):
    paths = []
    for dataset, seed, k in (("B2", 0, 9), ("B3", 0, 8), ("B2", 1, 7)):
        path = tmp_path / f"{dataset}_{seed}.json"
        path.write_text(json.dumps({"task": "lift", "train_seed": seed, "eval_seed": 0, "episodes": 10,
                                    "successes": k, "success_rate": k / 10, "per_episode": [],
                                    "tags": {"dataset": dataset}}))
        paths.append(path)
    table = reports.success_rows(paths)
    assert list(table.columns) == reports.SUCCESS_COLUMNS
    assert table[["dataset", "seed"]].values.tolist() == [["B2", 0], ["B2", 1], ["B3", 0]]
    pooled = reports.pooled_success(table).set_index("dataset")
    assert pooled.loc["B2", "episodes"] == 20 and pooled.loc["B2", "success_rate"] == 0.8
    frames = pd.DataFrame({"task": ["lift", "lift"], "dataset": ["B3", "B2"], "frames": [1000, 600]})
    text = reports.summary_markdown(frames, table)
    assert "| | B2 | B3 |" in text and "| frames | 600 | 1000 |" in text and "80.0% [" in text

    untagged = tmp_path / "untagged.json"
    untagged.write_text(json.dumps({"task": "lift", "train_seed": 0, "eval_seed": 0, "episodes": 1,
                                    "successes": 0, "success_rate": 0, "per_episode": []}))
    with pytest.raises(ValueError, match="untagged.json.*dataset"):
        reports.success_rows([untagged])
