"""Result figures from small pooled tables: every dataset drawn, and runs without a family's datasets."""

from __future__ import annotations

import pandas as pd

from tsdpipe.reports import figures


def _pooled(names: list[str]) -> pd.DataFrame:
    return pd.DataFrame({"task": "lift", "dataset": names, "success_rate": 0.5, "ci_low": 0.3, "ci_high": 0.7,
                         "frames": [100 * (i + 1) for i in range(len(names))]})


def test_dataset_bars_draws_the_named_datasets_of_the_run_in_order():
    fig = figures.dataset_bars(_pooled(["B1", "B2", "B3"]), figures.ABLATIONS, "ablations")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["B3", "B2"]
    assert len(ax.patches) == 2


def test_dataset_bars_of_a_run_without_those_datasets_says_so():
    fig = figures.dataset_bars(_pooled(["B1", "B2"]), figures.EXPANSION, "expansion")
    ax = fig.axes[0]
    assert ax.get_legend() is None and not ax.patches
    assert [t.get_text() for t in ax.texts] == ["none of A3, A3_expand_full, A3_expand_salient in this run"]
