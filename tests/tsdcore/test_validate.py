"""validate_demo_file: a valid file's summary, and one deliberately broken file per check.

Each broken file starts from a valid two-demo file written by robomimic_io.write_demos and
breaks demo_1 (or a file-level item), so the tests also check that the error names the
right demo, not just the first one.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from tsdcore import robomimic_io, sim
from tsdcore.validate import DemoFileError, validate_demo_file

T = 6  # samples per demo


def env_args(task: str = "lift") -> dict:
    spec = sim.task_spec(task)
    return {"env_name": spec.env_name, "type": 1, "env_version": "1.5.2",
            "env_kwargs": {"robots": list(spec.robots), "control_freq": sim.CONTROL_HZ}}


def make_demo(task: str = "lift", length: int = T, seed: int = 0) -> robomimic_io.Demo:
    rng = np.random.default_rng(seed)
    obs = {"robot0_eef_pos": rng.normal(size=(length, 3)), "object": rng.normal(size=(length, 10))}
    next_obs = {k: np.roll(v, -1, axis=0) for k, v in obs.items()}
    dones = np.zeros(length, dtype=np.int64)
    dones[-1] = 1
    return robomimic_io.Demo(
        actions=rng.uniform(-1, 1, size=(length, sim.task_spec(task).action_dim)),
        states=rng.normal(size=(length, 20)), obs=obs, next_obs=next_obs,
        rewards=np.zeros(length), dones=dones, model_file="<mujoco/>",
    )


@pytest.fixture
def demo_file(tmp_path):
    path = tmp_path / "demos.hdf5"
    robomimic_io.write_demos(path, [make_demo(seed=0), make_demo(seed=1)], env_args())
    return path


def test_valid_file_summary(demo_file):
    summary = validate_demo_file(demo_file)
    assert summary == {
        "task": "lift", "num_demos": 2, "total_samples": 2 * T, "mean_length": float(T),
        "action_dim": 7, "obs_keys": ["object", "robot0_eef_pos"],
    }
    assert validate_demo_file(demo_file, task="lift")["num_demos"] == 2


def test_valid_two_arm_file(tmp_path):
    path = tmp_path / "transport.hdf5"
    robomimic_io.write_demos(path, [make_demo("transport")], env_args("transport"))
    summary = validate_demo_file(path)
    assert summary["task"] == "transport" and summary["action_dim"] == 14


def expect_error(path, *parts, task=None):
    """Validation fails with a message naming the file and every part (demo, key, problem)."""
    with pytest.raises(DemoFileError) as info:
        validate_demo_file(path, task=task)
    message = str(info.value)
    for part in (str(path), *parts):
        assert part in message, f"{part!r} not in {message!r}"
    return info.value


# ---- file-level problems --------------------------------------------------------------


def test_missing_file(tmp_path):
    expect_error(tmp_path / "absent.hdf5", "does not exist")


def test_not_hdf5(tmp_path):
    path = tmp_path / "junk.hdf5"
    path.write_bytes(b"this is not an HDF5 file")
    expect_error(path, "cannot be opened as HDF5")


def test_missing_data_group(tmp_path):
    path = tmp_path / "empty.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("other")
    error = expect_error(path, "data", "missing group")
    assert error.demo is None and error.key == "data"


def test_missing_env_args(demo_file):
    with h5py.File(demo_file, "r+") as f:
        del f["data"].attrs["env_args"]
    expect_error(demo_file, "data.attrs['env_args']", "missing")


def test_env_args_invalid_json(demo_file):
    with h5py.File(demo_file, "r+") as f:
        f["data"].attrs["env_args"] = '{"env_name": "Lift",'
    expect_error(demo_file, "data.attrs['env_args']", "not valid JSON")


def test_env_args_not_an_object(demo_file):
    with h5py.File(demo_file, "r+") as f:
        f["data"].attrs["env_args"] = json.dumps(["Lift"])
    expect_error(demo_file, "data.attrs['env_args']", "expected an object")


def test_unknown_environment(demo_file):
    with h5py.File(demo_file, "r+") as f:
        f["data"].attrs["env_args"] = json.dumps({"env_name": "Stack"})
    expect_error(demo_file, "env_name", "'Stack'")


def test_environment_of_another_task(demo_file):
    expect_error(demo_file, "env_name", "'Lift'", "expected task 'can'", task="can")


def test_no_demos(tmp_path):
    path = tmp_path / "none.hdf5"
    robomimic_io.write_demos(path, [], env_args())
    expect_error(path, "data", "contains no demos")


@pytest.mark.parametrize("bad_name", ["traj_0", "demo_x", "demo_"])
def test_demo_name_not_demo_int(demo_file, bad_name):
    with h5py.File(demo_file, "r+") as f:
        f["data"].move("demo_1", bad_name)
    error = expect_error(demo_file, f"data/{bad_name}", "demo_<int>")
    assert error.demo == bad_name


def test_total_attr_mismatch(demo_file):
    with h5py.File(demo_file, "r+") as f:
        f["data"].attrs["total"] = 3
    expect_error(demo_file, "data.attrs['total']", f"{2 * T} samples")


def test_mask_names_missing_demo(demo_file):
    with h5py.File(demo_file, "r+") as f:
        del f["mask/train"]
        f["mask"].create_dataset("train", data=np.array([b"demo_0", b"demo_7"]))
    expect_error(demo_file, "mask/train", "demo_7")


# ---- per-demo problems: every error names data/demo_1/<key> -----------------------------


def break_demo(path, edit):
    with h5py.File(path, "r+") as f:
        edit(f["data/demo_1"])


def replace(group, key, value):
    del group[key]
    group.create_dataset(key, data=value)


@pytest.mark.parametrize("key", ["actions", "rewards", "dones", "states"])
def test_missing_dataset(demo_file, key):
    break_demo(demo_file, lambda g: g.__delitem__(key))
    error = expect_error(demo_file, f"data/demo_1/{key}", "missing")
    assert (error.demo, error.key) == ("demo_1", key)


@pytest.mark.parametrize("key", ["obs", "next_obs"])
def test_missing_obs_group(demo_file, key):
    break_demo(demo_file, lambda g: g.__delitem__(key))
    expect_error(demo_file, f"data/demo_1/{key}", "missing group")


def test_obs_is_a_dataset(demo_file):
    def edit(g):
        del g["obs"]
        g.create_dataset("obs", data=np.zeros((T, 3)))
    break_demo(demo_file, edit)
    expect_error(demo_file, "data/demo_1/obs", "expected a group")


def test_missing_required_obs_key(demo_file):
    def edit(g):
        del g["obs/robot0_eef_pos"]
        del g["next_obs/robot0_eef_pos"]
    break_demo(demo_file, edit)
    expect_error(demo_file, "data/demo_1/obs/robot0_eef_pos", "required observation key")


def test_next_obs_key_missing(demo_file):
    break_demo(demo_file, lambda g: g.__delitem__("next_obs/object"))
    expect_error(demo_file, "data/demo_1/next_obs/object", "different keys")


def test_zero_length_demo(demo_file):
    def edit(g):
        for key in ("actions", "rewards", "dones", "states", "obs/robot0_eef_pos", "obs/object",
                    "next_obs/robot0_eef_pos", "next_obs/object"):
            replace(g, key, g[key][:0])
        g.attrs["num_samples"] = 0
    break_demo(demo_file, edit)
    expect_error(demo_file, "data/demo_1/actions", "zero-length")


@pytest.mark.parametrize(
    "key, value, kind",
    [
        ("actions", np.nan, "NaN"),
        ("actions", np.inf, "inf"),
        ("states", np.nan, "NaN"),
        ("rewards", -np.inf, "inf"),
        ("obs/robot0_eef_pos", np.nan, "NaN"),
        ("obs/object", np.inf, "inf"),
        ("next_obs/object", np.nan, "NaN"),
    ],
)
def test_non_finite_values(demo_file, key, value, kind):
    def edit(g):
        data = g[key][()]
        data[3] = value
        replace(g, key, data)
    break_demo(demo_file, edit)
    expect_error(demo_file, f"data/demo_1/{key}", f"contains {kind}", "sample 3")


@pytest.mark.parametrize(
    "key", ["rewards", "dones", "states", "obs/robot0_eef_pos", "obs/object", "next_obs/robot0_eef_pos"]
)
def test_length_mismatch(demo_file, key):
    break_demo(demo_file, lambda g: replace(g, key, g[key][:-1]))
    expect_error(demo_file, f"data/demo_1/{key}", f"length {T - 1}", f"{T} samples")


def test_num_samples_mismatch(demo_file):
    break_demo(demo_file, lambda g: g.attrs.__setitem__("num_samples", T + 2))
    expect_error(demo_file, "data/demo_1/attrs['num_samples']", f"is {T + 2}", f"{T} samples")


def test_num_samples_missing(demo_file):
    break_demo(demo_file, lambda g: g.attrs.__delitem__("num_samples"))
    expect_error(demo_file, "data/demo_1/attrs['num_samples']", "missing")


@pytest.mark.parametrize("task, action_dim", [("lift", 6), ("lift", 14), ("transport", 7)])
def test_wrong_action_dim(tmp_path, task, action_dim):
    path = tmp_path / "dims.hdf5"
    demos = [make_demo(task), make_demo(task)]
    demos[1].actions = np.zeros((T, action_dim))
    robomimic_io.write_demos(path, demos, env_args(task))
    expect_error(path, "data/demo_1/actions", f"expected (T, {sim.task_spec(task).action_dim})", f"{task!r}")


def test_unknown_environment_even_with_task_argument(demo_file):
    with h5py.File(demo_file, "r+") as f:
        f["data"].attrs["env_args"] = json.dumps({"env_name": "Custom"})
    expect_error(demo_file, "env_name", "'Custom'", task="lift")


def test_actions_not_two_dimensional(demo_file):
    break_demo(demo_file, lambda g: replace(g, "actions", np.zeros(T)))
    expect_error(demo_file, "data/demo_1/actions", "shape (6,)")


@pytest.mark.parametrize("key", ["actions", "dones", "obs/object"])
def test_non_numeric_dtype(demo_file, key):
    break_demo(demo_file, lambda g: replace(g, key, np.array([b"x"] * T)))
    expect_error(demo_file, f"data/demo_1/{key}", "is not numeric")
