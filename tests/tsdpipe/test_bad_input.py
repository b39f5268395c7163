"""Fuzz-style bad input for every stage's CLI: malformed HDF5 files and invalid settings.

Each case must end in exit code 2 with one ``error:`` line that names the problem (file, key,
value), no traceback, and no output file left behind. The CLIs run in-process through the same
``run_cli`` boundary as ``python -m ...`` (fast enough to run every file against every stage);
one case per stage also runs as a real subprocess.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from policy.__main__ import main as policy_main
from helpers import tiny_config
from policy.train import train
from tsd.__main__ import main as tsd_main
from tsdcore import integrity, robomimic_io
from tsdcore.cli_util import run_cli
from tsdpipe.datasets.build import main as datasets_main
from tsdpipe.demos.cli import main as demos_main
from tsdpipe.datasets.expansion import main as expansion_main
from tsdpipe.reports.cli import main as reports_main
from tsdcore.sim import env_args_for

T = 30


def _valid_demo(seed: int) -> robomimic_io.Demo:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0, 0.01, (T + 1, 3)), axis=0)
    obs = lambda s: {"robot0_eef_pos": path[s], "robot0_eef_quat": np.tile([0, 0, 0, 1.0], (T, 1)),  # noqa: E731
                     "robot0_gripper_qpos": np.zeros((T, 2)), "object": rng.normal(size=(T, 10))}
    return robomimic_io.Demo(actions=rng.uniform(-1, 1, (T, 7)), states=rng.normal(size=(T, 32)),
                             obs=obs(slice(0, T)), next_obs=obs(slice(1, T + 1)), rewards=np.zeros(T),
                             dones=np.r_[np.zeros(T - 1), 1].astype(int),
                             attrs={"expert_seed": seed, "source": "scripted"})


def _edit(path: Path, change) -> None:
    with h5py.File(path, "r+") as f:
        change(f)


def _replace(group, key, value) -> None:
    del group[key]
    group[key] = value


def _point_outside(path: Path, key: str, kind: str) -> None:
    """Replace dataset ``key`` by one whose data HDF5 would read from another file."""
    with h5py.File(path, "r+") as f:
        value = f[key][()]
        del f[key]
        outside = path.with_name(f"{path.stem}_outside.{'bin' if kind == 'storage' else 'h5'}")
        if kind == "storage":  # raw bytes of any file, e.g. a private key
            outside.write_bytes(value.tobytes())
            f.create_dataset(key, shape=value.shape, dtype=value.dtype, external=[(str(outside), 0, value.nbytes)])
            return
        with h5py.File(outside, "w") as other:
            other["x"] = value
        if kind == "link":
            f[key] = h5py.ExternalLink(str(outside), "/x")
        else:
            layout = h5py.VirtualLayout(shape=value.shape, dtype=value.dtype)
            layout[:] = h5py.VirtualSource(str(outside), "x", shape=value.shape)
            f.create_virtual_dataset(key, layout)


# name -> (mutation of a valid 3-demo Lift file, text the error must contain)
MALFORMED = {
    "external_storage": (lambda p: _point_outside(p, "data/demo_0/obs/object", "storage"), "external file"),
    "external_link": (lambda p: _point_outside(p, "data/demo_1/actions", "link"), "external link"),
    "virtual_dataset": (lambda p: _point_outside(p, "data/demo_2/obs/robot0_eef_pos", "virtual"), "virtual dataset"),
    "not_hdf5": (lambda p: p.write_bytes(b"this is not an HDF5 file\n" * 40), "HDF5"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 3]), "HDF5"),
    "no_data_group": (lambda p: _edit(p, lambda f: f.move("data", "payload")), "data"),
    "no_env_args": (lambda p: _edit(p, lambda f: f["data"].attrs.__delitem__("env_args")), "env_args"),
    "env_args_not_json": (lambda p: _edit(p, lambda f: f["data"].attrs.__setitem__("env_args", "{oops")), "env_args"),
    "no_demos": (lambda p: _edit(p, lambda f: [f["data"].__delitem__(n) for n in list(f["data"])]), "no demo"),
    "bad_demo_name": (lambda p: _edit(p, lambda f: f["data"].move("demo_1", "trajectory_1")), "trajectory_1"),
    "no_obs_group": (lambda p: _edit(p, lambda f: f["data/demo_1"].__delitem__("obs")), "data/demo_1/obs"),
    "no_eef_pos": (lambda p: _edit(p, lambda f: f["data/demo_0/obs"].__delitem__("robot0_eef_pos")),
                   "robot0_eef_pos"),
    "string_actions": (lambda p: _edit(p, lambda f: _replace(f["data/demo_2"], "actions",
                                                             np.array([b"left"] * T))), "data/demo_2/actions"),
    "nan_actions": (lambda p: _edit(p, lambda f: f["data/demo_1/actions"].__setitem__((5, 2), np.nan)),
                    "data/demo_1/actions"),
    "inf_eef_pos": (lambda p: _edit(p, lambda f: f["data/demo_0/obs/robot0_eef_pos"].__setitem__((3, 0), np.inf)),
                    "data/demo_0/obs/robot0_eef_pos"),
    "empty_demo": (lambda p: _edit(p, lambda f: [_replace(f["data/demo_1"], k, np.zeros((0,) + f["data/demo_1"][k].shape[1:]))
                                                 for k in ("actions", "rewards", "dones", "states")]),
                   "data/demo_1"),
    "inconsistent_lengths": (lambda p: _edit(p, lambda f: _replace(f["data/demo_2"], "actions",
                                                                   np.zeros((T - 4, 7)))), "data/demo_2"),
    "wrong_num_samples": (lambda p: _edit(p, lambda f: f["data/demo_0"].attrs.__setitem__("num_samples", 7)),
                          "num_samples"),
    "wrong_action_dim": (lambda p: _edit(p, lambda f: _replace(f["data/demo_0"], "actions", np.zeros((T, 3)))),
                         "data/demo_0/actions"),
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A valid file (and a tiny policy trained on it) plus every malformed variant."""
    root = tmp_path_factory.mktemp("bad_input")
    valid = root / "valid.hdf5"
    robomimic_io.write_demos(valid, [_valid_demo(s) for s in range(3)], env_args_for("lift"))
    train(tiny_config(train_steps=1, checkpoint_every=0), valid, root / "policy", progress=False)
    bad = {}
    for name, (mutate, _) in MALFORMED.items():
        path = root / f"{name}.hdf5"
        path.write_bytes(valid.read_bytes())
        mutate(path)
        bad[name] = path  # no sidecar: a file from elsewhere, checked by its content alone
    return {"root": root, "valid": valid, "policy": root / "policy" / "policy.pt", "bad": bad}


def _stage_commands(data: Path, out: Path, policy: Path) -> dict[str, tuple]:
    """Every stage that reads a demo file: (main, argv, outputs that must not appear)."""
    return {
        "demos validate": (demos_main, ["validate", str(data), "--task", "lift"], []),
        "demos replay": (demos_main, ["replay", str(data), "--out", str(out / "replay.json")], [out / "replay.json"]),
        "tsd detect": (tsd_main, ["detect", str(data), "--out", str(out / "s.h5")], [out / "s.h5"]),
        "datasets build": (datasets_main, ["build", "--task", "lift", "--demos", str(data), "--name", "B3",
                                           "--out", str(out / "B3.hdf5"), "--row", str(out / "B3.json")],
                           [out / "B3.hdf5", out / "B3.json"]),
        "expansion build": (expansion_main, ["build", "--task", "lift", "--demos", str(data), "--saliency",
                                             str(out / "none.h5"), "--out-salient", str(out / "x.hdf5"),
                                             "--row-salient", str(out / "x.json"), "--out-full", str(out / "y.hdf5"),
                                             "--row-full", str(out / "y.json"), "--report", str(out / "r.json"),
                                             "--no-progress"],
                            [out / "x.hdf5", out / "y.hdf5", out / "r.json"]),
        "policy train": (policy_main, ["train", "--data", str(data), "--out", str(out / "run"), "--no-progress",
                                       "--set", "train_steps=1"], [out / "run" / "policy.pt"]),
        "policy evaluate": (policy_main, ["evaluate", "--policy", str(policy), "--data", str(data), "--episodes", "1",
                                          "--out", str(out / "eval.json")], [out / "eval.json"]),
    }


def _assert_clear_error(code: int, err: str, *expected: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, err
    for text in expected:
        assert text in lines[0], (text, lines[0])


STAGES = list(_stage_commands(Path("d"), Path("o"), Path("p")))


@pytest.mark.parametrize("stage", STAGES)
@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_demo_file(stage, case, workspace, tmp_path, capsys):
    data = workspace["bad"][case]
    main, argv, outputs = _stage_commands(data, tmp_path, workspace["policy"])[stage]
    code = run_cli(main, argv)
    err = capsys.readouterr().err
    _assert_clear_error(code, err, data.name, MALFORMED[case][1])
    assert not [p for p in outputs if p.exists()]


@pytest.mark.parametrize("stage", ["tsd detect", "datasets build", "policy train", "policy evaluate"])
def test_corrupted_pipeline_artifact_is_caught_by_its_hash(stage, workspace, tmp_path, capsys):
    data = tmp_path / "demos.hdf5"
    data.write_bytes(workspace["valid"].read_bytes())
    integrity.record(data)
    with h5py.File(data, "r+") as f:  # a silent, valid-looking change: one action value
        f["data/demo_0/actions"][0, 0] = 0.5
    main, argv, outputs = _stage_commands(data, tmp_path, workspace["policy"])[stage]
    _assert_clear_error(run_cli(main, argv), capsys.readouterr().err, "demos.hdf5: content sha256", "corrupted")
    assert not [p for p in outputs if p.exists()]


BAD_SETTINGS = {
    "policy unknown field": (policy_main, ["train", "--set", "learning_rate=0.1"], "learning_rate"),
    "policy bad type": (policy_main, ["train", "--set", "batch_size=many"], "batch_size"),
    "policy bad value": (policy_main, ["train", "--set", "horizon=0"], "horizon"),
    "policy bad --set": (policy_main, ["train", "--set", "horizon"], "key=value"),
    "policy missing config file": (policy_main, ["train", "--config", "nowhere.yaml"], "nowhere.yaml"),
    "tsd unknown parameter": (tsd_main, ["detect", "{valid}", "--out", "{out}", "--set", "band=3"], "band"),
    "datasets masks from a non-saliency file": (datasets_main, ["build", "--task", "lift", "--demos", "{valid}", "--name", "B2",
                                                      "--saliency", "{valid}", "--out", "{out}", "--row", "{out}.json"],
                                      "valid.hdf5"),
    "evaluate missing policy": (policy_main, ["evaluate", "--policy", "nothing.pt", "--data", "{valid}",
                                              "--episodes", "1", "--out", "{out}"], "nothing.pt"),
    "evaluate not a policy": (policy_main, ["evaluate", "--policy", "{valid}", "--data", "{valid}",
                                            "--episodes", "1", "--out", "{out}"], "not a policy file"),
    "reports malformed eval JSON": (reports_main, ["success", "{garbage}", "--csv", "{out}"], "garbage.json"),
    "datasets malformed row JSON": (datasets_main, ["table", "{garbage}", "--csv", "{out}", "--md", "{out}.md"],
                                    "garbage.json"),
}


@pytest.mark.parametrize("case", list(BAD_SETTINGS))
def test_bad_settings_and_side_files(case, workspace, tmp_path, capsys):
    main, argv, expected = BAD_SETTINGS[case]
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    out = tmp_path / "out"
    fill = {"valid": workspace["valid"], "out": out, "garbage": garbage}
    argv = [a.format(**fill) for a in argv]
    if main is policy_main and argv[0] == "train":
        argv += ["--data", str(workspace["valid"]), "--out", str(out)]
    _assert_clear_error(run_cli(main, argv), capsys.readouterr().err, expected)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith("out")]


@pytest.mark.parametrize("module, argv", [
    ("tsd", ["detect", "{bad}", "--out", "{out}"]),
    ("tsdpipe.datasets", ["build", "--task", "lift", "--demos", "{bad}", "--name", "A3", "--out", "{out}",
                          "--row", "{out}.json"]),
    ("policy", ["train", "--data", "{bad}", "--out", "{out}"]),
])
def test_real_process_reports_one_line(module, argv, workspace, tmp_path):
    bad = workspace["bad"]["nan_actions"]
    argv = [a.format(bad=bad, out=tmp_path / "out") for a in argv]
    proc = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True)
    _assert_clear_error(proc.returncode, proc.stderr, "nan_actions.hdf5", "data/demo_1/actions")
    assert not list(tmp_path.iterdir())
