"""Condensed datasets of a recorded LeRobot v3.0 dataset, written as LeRobot datasets whose camera
streams point into the source's MP4 file (tsdpipe/datasets/recorded.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tsd.__main__ import main as tsd_main
from tsdcore import lerobot_io
from tsdcore.cli_util import run_cli
from helpers import REPO, RECORDING_CAMERA as CAMERA, RECORDING_FPS as FPS, RECORDING_LENGTHS as LENGTHS
from helpers import RECORDING_SIDE as SIDE, camera_pattern, write_synthetic_recording
from tsdpipe.datasets import recorded


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The synthetic recording (helpers.write_synthetic_recording) and its saliency file."""
    root = tmp_path_factory.mktemp("recorded")
    write_synthetic_recording(root)
    assert run_cli(tsd_main, ["detect", str(root / "lerobot"), "--position", "observation.state:0:3",
                              "--out", str(root / "saliency.h5")]) == 0
    return root


def _decoded_frames(path) -> list[np.ndarray]:
    import av

    with av.open(str(path)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


@pytest.mark.parametrize("name", ["B3", "B2", "B1", "A2"])
def test_every_kept_frame_has_the_source_values_and_the_source_camera_frame(recording, tmp_path, name):
    out = tmp_path / name
    row = recorded.build(recording / "lerobot", recording / "saliency.h5", name, out, recorded.BuildParams())
    source = lerobot_io.read_lerobot(recording / "lerobot", ["observation.state", "action", "task_index"])
    built = lerobot_io.read_lerobot(out, ["observation.state", "action", "task_index"])
    rows = lerobot_io.read_episodes_table(out)
    assert row["segments"] == len(rows) and row["frames"] == sum(r["length"] for r in rows)
    frames = _decoded_frames(out / lerobot_io.VIDEO_PATH.format(video_key=CAMERA, chunk_index=0, file_index=0))
    refs = lerobot_io.video_refs(out, rows, CAMERA)
    source_starts = np.cumsum([0, *LENGTHS])
    for k, meta in enumerate(rows):
        ep, a, b = meta["source_episode_index"], meta["source_from_frame"], meta["source_to_frame"]
        for feature in ("observation.state", "action", "task_index"):
            assert np.array_equal(built.features[feature][k], source.features[feature][ep][a:b])
            assert built.features[feature][k].dtype == source.features[feature][ep].dtype
        assert meta["tasks"] == [["pick", "place"][ep % 2]]
        first = round(refs[k].from_timestamp * FPS)
        assert first == source_starts[ep] + a and round(refs[k].to_timestamp * FPS) == source_starts[ep] + b
        for j in range(b - a):  # the camera frame the reference points at is the source's own
            red, green = frames[first + j][SIDE // 2, SIDE // 2, :2].astype(int)
            assert abs(red - camera_pattern(source_starts[ep] + a + j)[0]) <= 3
            assert abs(green - camera_pattern(source_starts[ep] + a + j)[1]) <= 2
    info = json.loads((out / "meta/info.json").read_text())
    assert info["features"][CAMERA]["dtype"] == "video" and info["total_frames"] == row["frames"]
    if name == "B3":
        assert row["frames"] == sum(LENGTHS) and row["segments"] == len(LENGTHS)
    else:
        assert 0 < row["frames"] < sum(LENGTHS)


def test_the_random_set_matches_the_condensed_set_s_size(recording, tmp_path):
    rows = {name: recorded.build(recording / "lerobot", recording / "saliency.h5", name, tmp_path / name,
                                 recorded.BuildParams()) for name in ("B1", "B2")}
    assert rows["B1"]["frames"] == rows["B2"]["frames"]


def test_the_cli_refuses_a_saliency_file_of_another_recording_and_writes_nothing(recording, tmp_path, capsys):
    other = tmp_path / "other"
    lerobot_io.write_lerobot(other, [{"observation.state": np.zeros((20, 5))}] * 3, FPS)
    argv = ["build", "--recording", str(other), "--saliency", str(recording / "saliency.h5"), "--name", "B2",
            "--out", str(tmp_path / "B2"), "--row", str(tmp_path / "B2.json")]
    assert run_cli(recorded.main, argv) == 2
    assert "computed from a different recording" in capsys.readouterr().err
    assert not (tmp_path / "B2").exists() and not (tmp_path / "B2.json").exists()
    argv[2], argv[8] = str(recording / "lerobot"), str(recording / "lerobot")  # an existing folder as --out
    assert run_cli(recorded.main, argv) == 2
    assert "exists already" in capsys.readouterr().err


COMPAT = REPO / "tests" / "lerobot_compat"


@pytest.fixture(scope="session")
def lerobot_python():
    """The python of a venv with LeRobot's own loader (lerobot-dataset), built from
    tests/lerobot_compat/requirements.lock at .venv-lerobot by the Makefile's recipe (``make test``
    does it first; here where it is missing or its lock changed: about 2 minutes, 1.8 GB, PyPI
    must be reachable then)."""
    import hashlib
    import subprocess
    import sys

    from filelock import FileLock

    venv = REPO / ".venv-lerobot"
    stamp = venv / ".installed"
    wanted = hashlib.sha256((COMPAT / "requirements.lock").read_bytes()).hexdigest()
    with FileLock(str(REPO / ".venv-lerobot.lock")):
        if not stamp.is_file() or stamp.read_text() != wanted:
            done = subprocess.run(["make", "-B", "--no-print-directory", str(stamp.relative_to(REPO)),
                                   f"PYTHON={sys.executable}"], cwd=REPO, capture_output=True, text=True)
            assert done.returncode == 0, f"building {venv} failed:\n{done.stdout[-1500:]}{done.stderr[-3000:]}"
            assert stamp.read_text() == wanted, f"{stamp}: not the sha256 of the lock it was built from"
    return venv / "bin" / "python"


@pytest.mark.slow
def test_lerobot_s_own_loader_returns_the_source_s_values_and_camera_frames_at_every_kept_frame(
        recording, tmp_path, lerobot_python):
    import subprocess

    out = tmp_path / "B2"
    recorded.build(recording / "lerobot", recording / "saliency.h5", "B2", out, recorded.BuildParams())
    rows = lerobot_io.read_episodes_table(out)
    source_starts = np.cumsum([0, *LENGTHS])
    np.savez(tmp_path / "map.npz",
             source_index=np.concatenate([source_starts[r["source_episode_index"]] + np.arange(r["source_from_frame"],
                                                                                              r["source_to_frame"])
                                          for r in rows]),
             episode_index=np.concatenate([np.full(r["length"], r["episode_index"]) for r in rows]),
             frame_index=np.concatenate([np.arange(r["length"]) for r in rows]))
    check = subprocess.run([str(lerobot_python), str(COMPAT / "check_dataset.py"), str(recording / "lerobot"), str(out),
                            str(tmp_path / "map.npz")], capture_output=True, text=True,
                           env={"HF_HUB_OFFLINE": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert check.returncode == 0, check.stdout + check.stderr[-3000:]
    report = json.loads(check.stdout.strip().splitlines()[-1])
    assert report["frames"] == sum(r["length"] for r in rows) and report["mismatches"] == []
