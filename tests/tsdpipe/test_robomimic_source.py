"""Robomimic source: a small Robomimic-layout file served from 127.0.0.1, fetched and imported.

The server (``loopback_hub``) answers like the Hugging Face Hub for the v1.5 file and like a
plain file server for the v1.4.1 one.

The served files are written with robomimic_io.write_demos. The v1.4.1 one carries a
robosuite 1.4 part-controller config and demos numbered from 1, as released files can; the
import must convert the controller, renumber the demos and record where the file came from.
"""

from __future__ import annotations

import hashlib
import json

import h5py
import numpy as np
import pytest

from helpers import COMMIT, Server, hub_env
from tsdcore import robomimic_io
from tsdpipe.demos import download
from tsdpipe.demos import robomimic as rm
from tsdcore.validate import DemoFileError, validate_demo_file

LEGACY_CONTROLLER = {
    "type": "OSC_POSE", "input_max": 1, "input_min": -1,
    "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5], "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
    "kp": 150, "damping": 1, "impedance_mode": "fixed", "kp_limits": [0, 300], "damping_limits": [0, 10],
    "position_limits": None, "orientation_limits": None, "uncouple_pos_ori": True,
    "control_delta": True, "interpolation": None, "ramp_ratio": 0.2,
}
COMPOSITE_CONTROLLER = {"type": "BASIC", "body_parts": {"right": {
    "type": "OSC_POSE", "input_type": "delta", "input_ref_frame": "base", "gripper": {"type": "GRIP"}}}}


def robomimic_env_args(controller: dict, env_version: str) -> dict:
    return {"env_name": "Lift", "env_version": env_version, "type": 1, "env_kwargs": {
        "robots": ["Panda"], "controller_configs": controller, "has_renderer": False,
        "has_offscreen_renderer": False, "use_camera_obs": False, "use_object_obs": True,
        "ignore_done": True, "reward_shaping": False, "control_freq": 20}}


def make_demos(n: int, length: int = 8) -> list[robomimic_io.Demo]:
    rng = np.random.default_rng(0)
    demos = []
    for _ in range(n):
        obs = {"robot0_eef_pos": rng.normal(size=(length, 3)), "object": rng.normal(size=(length, 10)),
               "robot0_gripper_qpos": rng.normal(size=(length, 2))}
        dones = np.zeros(length, dtype=np.int64)
        dones[-1] = 1
        demos.append(robomimic_io.Demo(
            actions=rng.uniform(-1, 1, size=(length, 7)), states=rng.normal(size=(length, 32)),
            obs=obs, next_obs={k: np.roll(v, -1, axis=0) for k, v in obs.items()},
            rewards=np.eye(length)[-1], dones=dones, model_file="<mujoco model='lift'/>"))
    return demos


def number_demos_from_one(path) -> None:
    """Rename demo_0..N-1 to demo_1..N (masks too), as in some released Robomimic files."""
    with h5py.File(path, "r+") as f:
        names = robomimic_io.sorted_demo_names(list(f["data"]))
        for name in reversed(names):
            f["data"].move(name, f"demo_{robomimic_io.demo_index(name) + 1}")
        for key in list(f["mask"]):
            members = [f"demo_{robomimic_io.demo_index(m.decode()) + 1}" for m in f["mask"][key][()]]
            del f["mask"][key]
            f["mask"].create_dataset(key, data=np.array(members, dtype="S"))


@pytest.fixture(autouse=True)
def hub(monkeypatch, tmp_path):
    hub_env(monkeypatch, tmp_path)


@pytest.fixture
def mirror(tmp_path):
    """A server on 127.0.0.1 with a v1.4.1 (plain) and a v1.5 (Hub) lift PH file."""
    root = tmp_path / "mirror"
    legacy = root / "rt_benchmark" / "lift" / "ph" / "low_dim_v141.hdf5"
    robomimic_io.write_demos(legacy, make_demos(3), robomimic_env_args(LEGACY_CONTROLLER, "1.4.1"),
                             masks={"train": ["demo_0", "demo_1"], "valid": ["demo_2"]})
    number_demos_from_one(legacy)
    current = root / "v1.5" / "lift" / "ph" / "low_dim_v15.hdf5"
    robomimic_io.write_demos(current, make_demos(2), robomimic_env_args(COMPOSITE_CONTROLLER, "1.5.1"))
    with Server() as server:
        for path in (legacy, current):
            server.files[path.relative_to(root).as_posix()] = path.read_bytes()
        server.root = root
        server.base = server.endpoint
        yield server


def test_official_urls():
    assert rm.dataset_url("square", "v1.5") == (
        f"https://huggingface.co/datasets/robomimic/robomimic_datasets/resolve/{rm.HF_REVISION}/v1.5/square/ph/"
        "low_dim_v15.hdf5")
    assert len(rm.HF_REVISION) == 40, "the v1.5 revision is pinned to a commit"
    assert rm.dataset_url("tool_hang", "v1.4.1") == (
        "http://downloads.cs.stanford.edu/downloads/rt_benchmark/tool_hang/ph/low_dim_v141.hdf5")
    assert rm.dataset_url("can", "v1.5", base_url="http://127.0.0.1:9/m/") == (
        f"http://127.0.0.1:9/m/datasets/robomimic/robomimic_datasets/resolve/{rm.HF_REVISION}/v1.5/can/ph/low_dim_v15.hdf5")
    assert rm.dataset_url("can", "v1.4.1", base_url="http://127.0.0.1:9/m/") == "http://127.0.0.1:9/m/can/ph/low_dim_v141.hdf5"
    with pytest.raises(ValueError, match="no PH dataset for task 'stack'"):
        rm.dataset_url("stack")
    with pytest.raises(ValueError, match="unknown Robomimic dataset version 'v0.1'"):
        rm.dataset_url("lift", "v0.1")


def test_fetch_and_import_v141(mirror, tmp_path):
    data_dir = tmp_path / "data" / "robomimic"
    base = f"{mirror.base}/rt_benchmark"
    raw = rm.fetch_robomimic("lift", version="v1.4.1", data_dir=data_dir, base_url=base, progress=False)
    assert raw == data_dir / "v1.4.1" / "lift" / "ph" / "low_dim_v141.hdf5"
    served = mirror.root / "rt_benchmark" / "lift" / "ph" / "low_dim_v141.hdf5"
    sha256 = hashlib.sha256(served.read_bytes()).hexdigest()
    lock = json.loads((data_dir / "downloads.lock.json").read_text())
    assert lock["files"]["v1.4.1/lift/ph/low_dim_v141.hdf5"]["sha256"] == sha256

    dest = tmp_path / "results" / "lift" / "demos.hdf5"
    with pytest.warns(rm.LegacyObservationWarning, match="at your own risk"):
        info = rm.import_robomimic(raw, dest, "lift")

    env_args = robomimic_io.read_env_args(dest)
    arm = env_args["env_kwargs"]["controller_configs"]["body_parts"]["right"]
    assert env_args["env_kwargs"]["controller_configs"]["type"] == "BASIC"
    assert arm["type"] == "OSC_POSE" and arm["input_type"] == "delta" and arm["gripper"] == {"type": "GRIP"}
    assert "control_delta" not in arm and "interpolation" not in arm
    with h5py.File(dest, "r") as f:
        attrs = f["data"].attrs
        assert attrs["source_url"] == f"{base}/lift/ph/low_dim_v141.hdf5"
        assert attrs["source_version"] == "v1.4.1" and attrs["source_sha256"] == sha256
        assert attrs["obs_convention"] == "robosuite-1.4" and bool(attrs["controller_converted"])
        assert json.loads(attrs["source_env_args"])["env_kwargs"]["controller_configs"] == LEGACY_CONTROLLER
        assert f["data/demo_0"].attrs["source_demo"] == "demo_1"
    assert robomimic_io.list_demos(dest) == ["demo_0", "demo_1", "demo_2"]
    assert robomimic_io.read_mask(dest, "valid") == ["demo_2"]
    assert info["controller_converted"] and info["source_sha256"] == sha256
    # Demo content is carried over unchanged.
    with h5py.File(raw, "r") as src, h5py.File(dest, "r") as out:
        np.testing.assert_array_equal(src["data/demo_1/obs/object"][()], out["data/demo_0/obs/object"][()])
    summary = validate_demo_file(dest, task="lift")
    assert summary["num_demos"] == 3 and summary["action_dim"] == 7
    assert not dest.with_name("demos.hdf5.tmp").exists()


def test_fetch_and_import_v15_keeps_controller(mirror, tmp_path, recwarn):
    data_dir = tmp_path / "robomimic"
    raw = rm.fetch_robomimic("lift", data_dir=data_dir, base_url=mirror.base, progress=False)
    dest = tmp_path / "demos.hdf5"
    info = rm.import_robomimic(raw, dest, "lift")
    assert not [w for w in recwarn if issubclass(w.category, rm.LegacyObservationWarning)]
    assert robomimic_io.read_env_args(dest)["env_kwargs"]["controller_configs"] == COMPOSITE_CONTROLLER
    assert info["source_version"] == "v1.5" and not info["controller_converted"]
    # The revision resolved to the server's commit, which the lock file (and provenance) names.
    assert info["source_url"] == (f"{mirror.base}/datasets/robomimic/robomimic_datasets/resolve/{COMMIT}/"
                                  "v1.5/lift/ph/low_dim_v15.hdf5")
    assert validate_demo_file(dest)["num_demos"] == 2


def test_import_rejects_wrong_task_and_writes_nothing(mirror, tmp_path):
    raw = rm.fetch_robomimic("lift", data_dir=tmp_path / "robomimic", base_url=mirror.base, progress=False)
    dest = tmp_path / "demos.hdf5"
    with pytest.raises(DemoFileError, match="expected task 'can'"):
        rm.import_robomimic(raw, dest, "can")
    assert not dest.exists()


def test_tampered_download_is_caught_by_fetch_and_import(mirror, tmp_path):
    data_dir = tmp_path / "robomimic"
    raw = rm.fetch_robomimic("lift", data_dir=data_dir, base_url=mirror.base, progress=False)
    with h5py.File(raw, "r+") as f:
        f["data/demo_0/actions"][0, 0] = 0.123  # still a valid file, but not the locked one
    with pytest.raises(download.IntegrityError, match="sha256 mismatch"):
        rm.fetch_robomimic("lift", data_dir=data_dir, base_url=mirror.base)
    with pytest.raises(download.IntegrityError, match="sha256 mismatch"):
        rm.import_robomimic(raw, tmp_path / "demos.hdf5", "lift")
    assert not (tmp_path / "demos.hdf5").exists()


def test_missing_task_on_mirror_is_404(mirror, tmp_path):
    with pytest.raises(download.DownloadError, match="HTTP 404"):
        rm.fetch_robomimic("can", data_dir=tmp_path, base_url=mirror.base, progress=False)


def test_fetch_offline_names_url_and_scripted_source(tmp_path):
    with pytest.raises(download.OfflineError) as info:
        rm.fetch_robomimic("lift", data_dir=tmp_path, base_url="http://nonexistent.invalid")
    message = str(info.value)
    assert rm.dataset_url("lift", base_url="http://nonexistent.invalid") in message
    assert "demos: {source: scripted}" in message
