"""The detector on recorded trajectories: LeRobot v3.0 datasets, npz and CSV files
(tsdcore/recordings.py, tsdcore/lerobot_io.py), against the Robomimic path they must match."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tsd.__main__ import main as tsd_main
from tsdcore import lerobot_io, robomimic_io, sim
from tsdcore.cli_util import run_cli
from tsdcore.lerobot_io import FeatureSlice
from tsdcore.recordings import read_trajectories
from tsdcore.saliency_file import read_masks
from tsdpipe.demos.scripted import generate_demos

POSITION = "observation.robot0_eef_pos"


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """Six scripted Lift demos as a Robomimic file and as its LeRobot, npz and CSV conversions."""
    root = tmp_path_factory.mktemp("recordings")
    demos, _ = generate_demos("lift", 6, seed=3, progress=False)
    demo_file = root / "demos.hdf5"
    robomimic_io.write_demos(demo_file, demos, sim.env_args_for("lift"))
    lerobot_io.from_robomimic(demo_file, root / "lerobot")
    positions = robomimic_io.read_obs_key(demo_file, "robot0_eef_pos")
    ids = np.concatenate([np.full(len(p), 10 + i) for i, p in enumerate(positions)])  # ids need not start at 0
    stacked = np.concatenate(positions)
    np.savez(root / "demos.npz", ee=np.hstack([stacked, np.ones((len(stacked), 1))]), episode_index=ids, fps=20.0)
    pd.DataFrame({"episode": ids, "timestamp": np.concatenate([np.arange(len(p)) / 20.0 for p in positions]),
                  "x": stacked[:, 0], "y": stacked[:, 1], "z": stacked[:, 2]}).to_csv(root / "demos.csv", index=False)
    return root


def _detect(path, out, *options) -> int:
    return run_cli(tsd_main, ["detect", str(path), "--out", str(out), *options])


def test_the_masks_of_a_conversion_are_bit_identical_to_those_of_the_robomimic_file(scripted, tmp_path):
    assert _detect(scripted / "demos.hdf5", tmp_path / "robomimic.h5") == 0
    reference = read_masks(tmp_path / "robomimic.h5")
    for source, options in (("lerobot", ["--position", POSITION]), ("demos.npz", ["--position", "ee:0:3"]),
                            ("demos.csv", ["--position", "x,y,z"])):
        out = tmp_path / f"{source}.h5"
        assert _detect(scripted / source, out, *options) == 0, source
        names, precise, agile, attrs = read_masks(out)
        assert len(names) == 6 and float(attrs["hz"]) == 20.0
        assert all(np.array_equal(a, b) for a, b in zip(precise, reference[1])), source
        assert all(np.array_equal(a, b) for a, b in zip(agile, reference[2])), source
        assert any(m.any() for m in precise)  # something to compare
    assert read_masks(tmp_path / "demos.csv.h5")[0][0] == "episode_10"


def test_a_lerobot_conversion_keeps_every_value_and_dtype(scripted):
    episodes = lerobot_io.read_lerobot(scripted / "lerobot", [POSITION, "action"])
    for i, (_, demo) in enumerate(robomimic_io.iter_demos(scripted / "demos.hdf5")):
        assert np.array_equal(episodes.features[POSITION][i], demo.obs["robot0_eef_pos"])
        assert episodes.features[POSITION][i].dtype == demo.obs["robot0_eef_pos"].dtype
        assert np.array_equal(episodes.features["action"][i], demo.actions)
    starts = np.cumsum([0, *[len(a) for a in episodes.features["action"]]])
    assert episodes.frame_ranges.tolist() == [[int(a), int(b)] for a, b in zip(starts[:-1], starts[1:])]


def test_a_plot_of_a_recording_reads_it_like_the_detector(scripted, tmp_path):
    assert _detect(scripted / "lerobot", tmp_path / "s.h5", "--position", POSITION) == 0
    assert run_cli(tsd_main, ["plot", str(tmp_path / "s.h5"), "--demos", str(scripted / "lerobot"),
                              "--position", POSITION, "--prefix", str(tmp_path / "fig_")]) == 0
    assert {p.name for p in tmp_path.glob("fig_*.png")} == {f"fig_{n}.png" for n in ("trajectories", "entropy",
                                                                                        "centripetal")}


def _copy(src, dest):
    import shutil

    shutil.copytree(src, dest)
    return dest


def _parquet(root, rel, change):
    import pyarrow.parquet as pq

    table = pq.read_table(root / rel)
    pq.write_table(change(table), root / rel)


def _set_feature(table, name, values):
    import pyarrow as pa

    flat = np.asarray(values)
    column = pa.FixedSizeListArray.from_arrays(pa.array(flat.ravel()), flat.shape[1])
    return table.set_column(table.column_names.index(name), name, column)


DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"


def _nan_at_frame_3(root):
    def change(table):
        values = lerobot_io._column(table, POSITION, root).copy()
        values[3, 1] = np.nan
        return _set_feature(table, POSITION, values)
    _parquet(root, DATA, change)


def _version(root, version):
    info = json.loads((root / "meta/info.json").read_text())
    info["codebase_version"] = version
    (root / "meta/info.json").write_text(json.dumps(info))


def _empty_first_episode(root):
    import pyarrow.compute as pc

    _parquet(root, DATA, lambda t: t.filter(pc.not_equal(t.column("episode_index"), 0)))


def _truncate(root):
    path = root / DATA
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


@pytest.mark.parametrize("damage, options, expected", [
    (None, ["--position", "observation.ee_pos"], ["meta/info.json", "no feature 'observation.ee_pos'",
                                                   POSITION]),
    (None, [], ["needs the feature that holds the end-effector position", "--position"]),
    (None, ["--position", "observation.robot0_joint_pos"], ["robot0_joint_pos", "not 3 coordinates"]),
    (_nan_at_frame_3, ["--position", POSITION], [DATA, POSITION, "episode 0, frame 3", "NaN"]),
    (lambda root: _version(root, "v2.1"), ["--position", POSITION], ["meta/info.json", "codebase_version 'v2.1'"]),
    (_empty_first_episode, ["--position", POSITION], [DATA, "episode 0: no frames"]),
    (_truncate, ["--position", POSITION], [DATA, "cannot be read as parquet"]),
    (lambda root: (root / EPISODES).unlink(), ["--position", POSITION], ["meta/episodes", "no episodes metadata"]),
], ids=["missing feature", "no position named", "joint space", "NaN", "unknown version", "empty episode",
        "truncated parquet", "no episodes"])
def test_bad_input_ends_with_one_clear_error_naming_file_and_field_and_writes_nothing(
        scripted, tmp_path, capsys, damage, options, expected):
    root = _copy(scripted / "lerobot", tmp_path / "lerobot")
    if damage is not None:
        damage(root)
    out = tmp_path / "saliency.h5"
    assert _detect(root, out, *options) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and all(part in err for part in expected), err
    assert not out.exists() and list(tmp_path.glob("saliency*")) == []


def test_a_joint_space_feature_is_named_as_such(tmp_path):
    root = tmp_path / "arm"
    lerobot_io.write_lerobot(root, [{"observation.state": np.zeros((5, 6))}], 30.0)
    info = json.loads((root / "meta/info.json").read_text())
    info["features"]["observation.state"]["names"] = [f"joint_{i}.pos" for i in range(6)]
    (root / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match="joint positions\\? TSD needs Cartesian end-effector positions"):
        read_trajectories(root, position="observation.state")


@pytest.mark.parametrize("text, expected", [("a.b:0:3", FeatureSlice("a.b", 0, 3)), ("a.b", FeatureSlice("a.b")),
                                            ("ns:x:1:4", FeatureSlice("ns:x", 1, 4))])
def test_feature_slices_parse(text, expected):
    assert FeatureSlice.parse(text) == expected


@pytest.mark.parametrize("text", ["a:3:1", "a:x:y", ":0:3"])
def test_a_bad_feature_slice_is_named(text):
    with pytest.raises(ValueError, match=repr(text)):
        FeatureSlice.parse(text)


def test_npz_and_csv_errors_name_the_array_or_column(scripted, tmp_path):
    with pytest.raises(ValueError, match="no array 'pos' \\(arrays: ee, episode_index, fps\\)"):
        read_trajectories(scripted / "demos.npz", position="pos:0:3")
    with pytest.raises(ValueError, match="no column 'w'"):
        read_trajectories(scripted / "demos.csv", position="x,y,w")
    table = pd.read_csv(scripted / "demos.csv")
    table.loc[7, "y"] = np.nan
    table.to_csv(tmp_path / "nan.csv", index=False)
    with pytest.raises(ValueError, match="nan.csv: x,y,z of episode_10, frame 7: NaN"):
        read_trajectories(tmp_path / "nan.csv", position="x,y,z")
    table.drop(columns="timestamp").to_csv(tmp_path / "no_time.csv", index=False)
    with pytest.raises(ValueError, match="no 'timestamp' column .* \\(--fps\\)"):
        read_trajectories(tmp_path / "no_time.csv", position="x,y,z")


def test_a_dataset_is_never_written_over(tmp_path):
    root = tmp_path / "ds"
    lerobot_io.write_lerobot(root, [{"a": np.zeros((3, 2))}], 10.0)
    before = (root / "meta/info.json").read_text()
    with pytest.raises(ValueError, match="exists already"):
        lerobot_io.write_lerobot(root, [{"a": np.ones((3, 2))}], 10.0)
    assert (root / "meta/info.json").read_text() == before


def test_a_hub_dataset_id_is_fetched_by_what_its_metadata_names_and_read_like_a_local_folder(
        scripted, tmp_path, monkeypatch):
    from helpers import Server, hub_env

    hub_env(monkeypatch, tmp_path)
    local = scripted / "lerobot"
    with Server() as server:
        server.files = {p.relative_to(local).as_posix(): p.read_bytes() for p in local.rglob("*") if p.is_file()}
        monkeypatch.setenv("HF_ENDPOINT", server.endpoint)
        monkeypatch.setenv("TSD_RECORDINGS", str(tmp_path / "recordings"))
        fetched = read_trajectories("test/recording", position=POSITION)
        asked = {r["path"].rsplit("/resolve/main/", 1)[-1] for r in server.gets()}
        again = len(server.gets())
        read_trajectories("test/recording", position=POSITION)  # the local copy, nothing fetched
        assert len(server.gets()) == again
    here = read_trajectories(local, position=POSITION)
    assert fetched.names == here.names and fetched.source_sha256 == here.source_sha256
    assert all(np.array_equal(a, b) for a, b in zip(fetched.positions["robot0"], here.positions["robot0"]))
    # fetched: what the metadata names (the probes for a second episodes file found none)
    assert asked == {"meta/info.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                     "data/chunk-000/file-000.parquet"}


def test_an_unreachable_hub_id_is_one_clear_error(tmp_path, monkeypatch):
    import huggingface_hub.constants

    from helpers import hub_env

    hub_env(monkeypatch, tmp_path)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)  # no network, at once
    monkeypatch.setenv("TSD_RECORDINGS", str(tmp_path / "recordings"))
    with pytest.raises(ValueError, match="no/such: no such file or folder, and fetching it as a Hugging Face Hub"):
        read_trajectories("no/such", position=POSITION)
