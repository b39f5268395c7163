"""benchmarks/kept_coverage.py reads back the kept frames of a dataset in every layout."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from tsdpipe.datasets import build as ds
from tsdcore import robomimic_io as rio
from helpers import make_demo

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import kept_coverage  # noqa: E402


@pytest.mark.parametrize("layout", ["segments", "whole_demos", "joined"])
def test_kept_masks_are_the_frames_the_build_kept(tmp_path, layout):
    demo_file = tmp_path / "demos.hdf5"
    demos = [make_demo(n, seed=n) for n in (30, 25, 40)]
    rio.write_demos(demo_file, demos, {"env_name": "Lift", "type": 1, "env_kwargs": {}})
    keep = [np.zeros(30, bool), np.zeros(25, bool), np.ones(40, bool)]
    keep[0][0:12] = True
    keep[0][20:28] = True  # demo_1 keeps nothing
    names = ["demo_0", "demo_1", "demo_2"]
    out = tmp_path / f"{layout}.hdf5"
    ds.write_dataset(demo_file, names, keep, out, params=ds.BuildParams(layout=layout), file_attrs={})

    kept = kept_coverage.kept_masks(out, {"demo_0": 30, "demo_1": 25, "demo_2": 40})
    for name, expected in zip(names, keep):
        np.testing.assert_array_equal(kept[name], expected)
    shares = kept_coverage.share_by_tenth(kept)
    # first tenth: demo_0's frames 0-2 kept, demo_1's 0-2 dropped, demo_2's 0-3 kept
    assert shares[0] == pytest.approx(7 / 10)
    # last tenth: demo_0's 27 of 27-29 kept, demo_1's 23-24 dropped, demo_2's 36-39 kept
    assert shares[9] == pytest.approx(5 / 9)


def test_a_dataset_naming_an_unknown_source_demo_is_a_clear_error(tmp_path):
    demo_file = tmp_path / "demos.hdf5"
    rio.write_demos(demo_file, [make_demo(20, seed=0)], {"env_name": "Lift", "type": 1, "env_kwargs": {}})
    out = tmp_path / "B2.hdf5"
    ds.write_dataset(demo_file, ["demo_0"], [np.ones(20, bool)], out, params=ds.BuildParams(), file_attrs={})
    with pytest.raises(ValueError, match="B2.hdf5: /data/demo_0 names source demo 'demo_0', not in the task's demos"):
        kept_coverage.kept_masks(out, {"demo_7": 20})
