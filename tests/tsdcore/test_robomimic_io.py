"""The Robomimic HDF5 layout: written atomically, read back exactly."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from helpers import make_demo
from tsdcore import robomimic_io as rio


def test_round_trip_layout(tmp_path):
    path = tmp_path / "demos.hdf5"
    demos = [make_demo(n, seed=n) for n in (5, 12, 3)]
    env_args = {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20}}
    rio.write_demos(path, demos, env_args, masks={"train": ["demo_0", "demo_2"], "valid": ["demo_1"]})

    with h5py.File(path) as f:
        assert sorted(f["data"]) == ["demo_0", "demo_1", "demo_2"]
        assert f["data"].attrs["total"] == 20
        assert json.loads(f["data"].attrs["env_args"]) == env_args
        assert f["data/demo_1"].attrs["num_samples"] == 12
        for key in ("obs", "next_obs", "actions", "rewards", "dones", "states"):
            assert key in f["data/demo_0"]
    assert rio.read_mask(path, "valid") == ["demo_1"]
    assert rio.total_samples(path) == 20
    for (name, back), original in zip(rio.iter_demos(path), demos):
        np.testing.assert_array_equal(back.actions, original.actions)
        np.testing.assert_array_equal(back.next_obs["object"], original.next_obs["object"])
        assert back.model_file == "<mujoco/>" and back.attrs["source_demo"] == "demo_7"
    assert [len(p) for p in rio.read_obs_key(path, "robot0_eef_pos")] == [5, 12, 3]


def test_demo_names_sort_numerically():
    assert rio.sorted_demo_names(["demo_10", "demo_2", "demo_1"]) == ["demo_1", "demo_2", "demo_10"]
    with pytest.raises(ValueError, match="demo_x"):
        rio.demo_index("demo_x")


def test_failed_write_leaves_previous_file_untouched(tmp_path):
    path = tmp_path / "demos.hdf5"
    rio.write_demos(path, [make_demo(4)], {"env_name": "Lift"})
    before = path.read_bytes()
    with pytest.raises(ValueError, match="demo_9"):
        rio.write_demos(path, [make_demo(6)], {"env_name": "Lift"}, masks={"train": ["demo_9"]})
    assert path.read_bytes() == before
    assert sorted(tmp_path.iterdir()) == [path, path.with_name("demos.hdf5.sha256")]


def test_missing_file_and_missing_key_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.hdf5"):
        rio.list_demos(tmp_path / "nope.hdf5")
    path = tmp_path / "demos.hdf5"
    rio.write_demos(path, [make_demo(4)], {"env_name": "Lift"})
    with pytest.raises(KeyError, match="demo_0/obs has no key 'robot1_eef_pos'"):
        rio.read_obs_key(path, "robot1_eef_pos")
