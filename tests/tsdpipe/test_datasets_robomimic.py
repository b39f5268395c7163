"""A built dataset is a standalone Robomimic file: robomimic's own SequenceDataset loads it."""

from __future__ import annotations

import numpy as np
import pytest

from tsdpipe.datasets import build as ds
from tsdpipe.datasets import selection as sel
from tsdcore import robomimic_io as rio
from helpers import make_demo

robomimic_dataset = pytest.importorskip("robomimic.utils.dataset", reason="robomimic 0.3.0 (make venv installs it)")
ObsUtils = pytest.importorskip("robomimic.utils.obs_utils")


def _load_in_robomimic(path, seq_length=4):
    ObsUtils.initialize_obs_modality_mapping_from_dict({"low_dim": ["robot0_eef_pos", "object"]})
    return robomimic_dataset.SequenceDataset(
        hdf5_path=str(path), obs_keys=("robot0_eef_pos", "object"), dataset_keys=("actions", "rewards", "dones"),
        seq_length=seq_length, frame_stack=1, pad_seq_length=True, filter_by_attribute="train", hdf5_cache_mode=None,
    )


def test_segments_load_in_robomimic_sequence_dataset(tmp_path):
    demo_file = tmp_path / "demos.hdf5"
    rio.write_demos(demo_file, [make_demo(n, seed=n) for n in (30, 25, 40)], {"env_name": "Lift", "type": 1, "env_kwargs": {}})
    keep = [np.zeros(30, bool), np.zeros(25, bool), np.ones(40, bool)]
    keep[0][3:12] = True
    keep[0][20:28] = True
    keep[1][5:7] = True  # shorter than min_segment_frames: dropped and counted
    out = tmp_path / "B2.hdf5"
    params = ds.BuildParams(min_segment_frames=4, valid_fraction=0.34)
    keep, dropped = sel.drop_short_runs(keep, params.min_segment_frames)
    row = ds.write_dataset(demo_file, ["demo_0", "demo_1", "demo_2"], keep, out, params=params, file_attrs={},
                           dropped=dropped)
    assert row == {"demos": 2, "starts_kept": 1, "segments": 3, "frames": 9 + 8 + 40, "frames_read": 9 + 8 + 40,
                   "dropped_segments": 1}
    assert rio.list_demos(out) == ["demo_0", "demo_1", "demo_2"]
    assert rio.total_samples(out) == row["frames"]

    dataset = _load_in_robomimic(out)
    assert len(dataset) == row["frames"]
    sample = dataset[0]
    assert sample["actions"].shape == (4, 7) and sample["obs"]["object"].shape == (4, 10)
    # segment demo_1 is frames 20..28 of source demo_0: its first action is source frame 20
    with rio.open_file(out) as f:
        seg = rio.read_demo(f, "demo_1")
        source = rio.read_demo(rio.open_file(demo_file), "demo_0")
    assert (seg.attrs["source_demo"], seg.attrs["source_start"], seg.attrs["source_end"]) == ("demo_0", 20, 28)
    np.testing.assert_array_equal(seg.actions, source.actions[20:28])
    np.testing.assert_array_equal(seg.next_obs["object"], source.next_obs["object"][20:28])
    assert seg.dones[-1] == 1 and seg.dones[:-1].sum() == 0
    assert set(rio.read_mask(out, "valid")) <= set(rio.read_mask(out, "train"))


def test_whole_demos_layout_keeps_every_frame_and_anchors_windows_at_the_kept_ones(tmp_path):
    from policy.data import SequenceDataset

    demo_file = tmp_path / "demos.hdf5"
    demos = [make_demo(n, seed=n) for n in (30, 25, 40)]
    rio.write_demos(demo_file, demos, {"env_name": "Lift", "type": 1, "env_kwargs": {}})
    keep = [np.zeros(30, bool), np.zeros(25, bool), np.ones(40, bool)]
    keep[0][3:12] = True
    keep[0][20:28] = True  # demo_1 keeps nothing: left out
    names = ["demo_0", "demo_1", "demo_2"]
    segments_row = ds.write_dataset(demo_file, names, keep, tmp_path / "segments.hdf5",
                                    params=ds.BuildParams(), file_attrs={})
    out = tmp_path / "whole.hdf5"
    row = ds.write_dataset(demo_file, names, keep, out, params=ds.BuildParams(layout="whole_demos"), file_attrs={})
    # the same frame-count row as the segments layout (the kept frames, in as many runs), but for
    # the frames training windows read: the dropped frames of demo_0 too
    assert segments_row == {"demos": 2, "starts_kept": 1, "segments": 3, "frames": 9 + 8 + 40,
                            "frames_read": 9 + 8 + 40, "dropped_segments": 0}
    assert row == {**segments_row, "frames_read": 30 + 40}
    with rio.open_file(out) as f:
        whole, full = rio.read_demo(f, "demo_0"), rio.read_demo(f, "demo_1")
    np.testing.assert_array_equal(whole.actions, demos[0].actions)
    np.testing.assert_array_equal(whole.train_anchors, keep[0])
    assert full.train_anchors is None  # kept whole: no anchors written, as in a full dataset
    assert rio.total_samples(out) == 30 + 40

    keys, horizon, n_obs, n_act = ["robot0_eef_pos", "object"], 8, 2, 4
    anchored = SequenceDataset(out, keys, horizon, n_obs, n_act)
    every = SequenceDataset(tmp_path / "demos.hdf5", keys, horizon, n_obs, n_act, demo_names=["demo_0", "demo_2"])
    # the windows are the full demos' windows whose last observation is a kept frame
    anchor_of = every.windows[:, 2] + every.pad_before
    first_episode = every.windows[:, 0] == 0
    expected = every.windows[~first_episode | keep[0][np.minimum(anchor_of, 29)]]
    np.testing.assert_array_equal(anchored.windows, expected)
    got = anchored.get(np.arange(len(anchored)))
    window = int(np.flatnonzero(anchored.windows[:, 2] + anchored.pad_before == 11)[0])
    # a window anchored at the last kept frame of a run reads on through the dropped frames
    np.testing.assert_array_equal(got["action"][window], demos[0].actions[10:18].astype(np.float32))
    assert anchored.n_unanchored_episodes == 0 and anchored.summary()["frames"] == 70

    with pytest.raises(ValueError, match="datasets.layout must be one of"):
        ds.write_dataset(demo_file, names, keep, tmp_path / "bad.hdf5", params=ds.BuildParams(layout="pieces"),
                         file_attrs={})



def test_joined_layout_is_one_shorter_demo_per_source_with_its_joins_marked(tmp_path):
    from policy.data import SequenceDataset

    demo_file = tmp_path / "demos.hdf5"
    demos = [make_demo(n, seed=n) for n in (30, 25, 40)]
    rio.write_demos(demo_file, demos, {"env_name": "Lift", "type": 1, "env_kwargs": {}})
    keep = [np.zeros(30, bool), np.zeros(25, bool), np.ones(40, bool)]
    keep[0][3:12] = True
    keep[0][20:28] = True
    keep[1][5:7] = True  # two frames: kept, joined to nothing
    names = ["demo_0", "demo_1", "demo_2"]
    out = tmp_path / "joined.hdf5"
    params = ds.BuildParams(layout="joined")
    row = ds.write_dataset(demo_file, names, keep, out, params=params, file_attrs={})
    assert row == {"demos": 3, "starts_kept": 1, "segments": 4, "frames": 9 + 8 + 2 + 40, "frames_read": 9 + 8 + 2 + 40,
                   "dropped_segments": 0}
    assert rio.list_demos(out) == ["demo_0", "demo_1", "demo_2"] and rio.total_samples(out) == row["frames"]
    with rio.open_file(out) as f:
        joined, short, whole = (rio.read_demo(f, n) for n in names)
    kept = np.flatnonzero(keep[0])
    np.testing.assert_array_equal(joined.source_frames, kept)
    np.testing.assert_array_equal(joined.actions, demos[0].actions[kept])  # every frame its own action
    np.testing.assert_array_equal(joined.next_obs["object"], demos[0].next_obs["object"][kept])
    np.testing.assert_array_equal(np.flatnonzero(joined.joins()), [8])  # after source frame 11 comes 20
    assert (joined.attrs["source_demo"], joined.attrs["source_start"], joined.attrs["source_end"]) == ("demo_0", 3, 28)
    assert joined.dones[-1] == 1 and joined.dones[:-1].sum() == 0
    assert short.source_frames is None and whole.source_frames is None  # one run each: nothing joined

    # robomimic's own loader reads it: one sequence per frame, across the join
    dataset = _load_in_robomimic(out)
    assert len(dataset) == row["frames"]
    np.testing.assert_array_equal(dataset[7]["actions"], demos[0].actions[[10, 11, 20, 21]])

    # our windows run across the join, and are counted
    horizon = 8
    windows = SequenceDataset(out, ["robot0_eef_pos", "object"], horizon, 2, 4)
    frames = windows.frame_indices(np.arange(len(windows)))
    first_demo = windows.windows[:, 0] == 0
    spans = first_demo & (frames[:, 0] <= 8) & (frames[:, -1] >= 9)
    assert windows.summary()["windows_across_joins"] == int(spans.sum()) > 0
    assert SequenceDataset(demo_file, ["object"], horizon, 2, 4).summary()["windows_across_joins"] == 0

    again = tmp_path / "again.hdf5"
    assert ds.write_dataset(demo_file, names, keep, again, params=params, file_attrs={}) == row
    assert again.read_bytes() == out.read_bytes()
