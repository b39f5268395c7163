"""Dataset expansion: planning on arrays, and real re-recordings of scripted Lift demos.

The real part generates 4 scripted Lift demos once per module, runs the real TSD detector on
them and builds both expansion datasets twice (A = 2 demos, 2 held out): about 30 s.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from tsdpipe.datasets import build as ds
from tsdpipe.datasets import selection as sel
from tsdpipe.datasets import expansion as ex
from tsdcore import robomimic_io as rio
from tsdcore import sim
from tsdpipe.demos import scripted

SEED = 3


# ---------------------------------------------------------------------------------------------
# planning


def test_held_out_is_the_complement_of_a_and_empty_is_an_error():
    held = ex.held_out_indices(10, 0.5, seed=1)
    base = sel.subset_indices(10, 0.5, seed=1)
    assert sorted([*held, *base]) == list(range(10)) and len(held) == 5
    with pytest.raises(ValueError, match=r"datasets\.a_fraction=1\.0.*no held-out demos"):
        ex.held_out_indices(10, 1.0, seed=1)


def test_held_out_order_is_seeded_and_sized():
    held = np.arange(3, 23)
    order = ex.held_out_order(held, 1.0, seed=0)
    assert sorted(order) == list(held)
    np.testing.assert_array_equal(order, ex.held_out_order(held, 1.0, seed=0))
    assert not np.array_equal(order, ex.held_out_order(held, 1.0, seed=1))
    np.testing.assert_array_equal(ex.held_out_order(held, 0.25, seed=0), order[:5])
    assert len(ex.held_out_order(held, 0.01, seed=0)) == 1
    with pytest.raises(ValueError, match="held_out_share"):
        ex.held_out_order(held, 0.0, seed=0)


def test_salient_intervals_widen_merge_and_drop_short_runs():
    precise = np.zeros(40, bool)
    agile = np.zeros(40, bool)
    precise[10:14] = True
    agile[16:18] = True  # merges with the precise run once both are widened by 2
    precise[30] = True  # 1 frame -> 5 with the margin: kept at min 5, dropped at min 6
    assert ex.salient_intervals(precise, agile, 2, 5) == ([(8, 20), (28, 33)], 0)
    assert ex.salient_intervals(precise, agile, 2, 6) == ([(8, 20)], 1)
    assert ex.salient_intervals(precise, np.zeros(40, bool), 0, 1) == ([(10, 14), (30, 31)], 0)


def test_plan_follows_the_demo_order_then_time():
    precise = [np.zeros(20, bool) for _ in range(3)]
    agile = [np.zeros(20, bool) for _ in range(3)]
    precise[0][2:8] = True
    precise[2][1:6] = True
    precise[2][12:19] = True
    plan, dropped = ex.plan_intervals([2, 1, 0], precise, agile, margin=0, min_frames=4)
    assert plan == [ex.Interval(2, 1, 6), ex.Interval(2, 12, 19), ex.Interval(0, 2, 8)]
    assert dropped == 0 and [iv.length for iv in plan] == [5, 7, 6]


def test_full_masks_take_whole_demos_then_a_prefix_exactly():
    masks = ex.full_masks([30, 20, 25, 40], 62, min_frames=4)
    assert [sel.segments(m) for m in masks] == [[(0, 30)], [(0, 20)], [(0, 12)], []]
    # remainder 2 < min_frames: the previous demo gives 2 frames to the last one
    masks = ex.full_masks([30, 20, 25], 52, min_frames=4)
    assert [sel.segments(m) for m in masks] == [[(0, 30)], [(0, 18)], [(0, 4)]]
    assert sum(int(m.sum()) for m in masks) == 52
    masks = ex.full_masks([3, 30], 10, min_frames=4)  # a demo below min_frames is passed over
    assert [sel.segments(m) for m in masks] == [[], [(0, 10)]]
    assert sum(int(m.sum()) for m in ex.full_masks([30, 20], 50, 4)) == 50
    with pytest.raises(ValueError, match="exactly 51 frames"):
        ex.full_masks([30, 20], 51, min_frames=4)


def test_expansion_names_are_not_built_from_masks():
    assert set(ex.EXPANSION_NAMES) <= set(ds.DATASETS) and not set(ex.EXPANSION_NAMES) & set(ds.SLICED_DATASETS)
    with pytest.raises(ValueError, match="tsdpipe.datasets.expansion"):
        ds.build("unused.hdf5", None, ex.SALIENT, "unused_out.hdf5", ds.BuildParams())


# ---------------------------------------------------------------------------------------------
# bad input


def _non_scripted_file(path):
    """Demos with real Lift env_args but no expert_seed (as downloaded human data has)."""
    from helpers import make_demo

    rio.write_demos(path, [make_demo(30, seed=i) for i in range(3)], sim.env_args_for("lift"))


def test_demos_without_expert_seed_are_a_clear_error(tmp_path):
    demo_file = tmp_path / "human.hdf5"
    _non_scripted_file(demo_file)
    with pytest.raises(ValueError, match=r"demo_1 has no 'expert_seed'.*demos\.source: scripted"):
        ex.record_plan(demo_file, "lift", [ex.Interval(1, 5, 15)], seed=0, max_new_frames=None, min_frames=4)
    with rio.open_file(demo_file) as f:
        demo = rio.read_demo(f, "demo_0")
    with pytest.raises(ValueError, match="needs a scripted demo"):
        scripted.record_interval(None, "lift", demo, 5, 15, continuation_seed_value=1)


# ---------------------------------------------------------------------------------------------
# real robosuite


@pytest.fixture(scope="module")
def lift_source(tmp_path_factory):
    """4 scripted Lift demos and their real TSD masks."""
    from tsd.__main__ import main as tsd_main

    root = tmp_path_factory.mktemp("expansion")
    demos, _ = scripted.generate_demos("lift", 4, SEED, progress=False)
    demo_file = root / "demos.hdf5"
    rio.write_demos(demo_file, demos, sim.env_args_for("lift"),
                    file_attrs={"source": "scripted", "expert_seed": SEED, "task": "lift"})
    saliency = root / "saliency.h5"
    assert tsd_main(["detect", str(demo_file), "--out", str(saliency)]) == 0
    return root, demo_file, saliency


@pytest.fixture(scope="module")
def built(lift_source):
    root, demo_file, saliency = lift_source
    params = ds.BuildParams(a_fraction=0.5, seed=0)
    plan = ex.plan_summary(demo_file, saliency, params, ex.ExpansionParams())
    assert plan["intervals"] >= 1, plan  # TSD finds salient intervals in the held-out demos
    # cap the added frames at the first two planned intervals: keeps the test short
    cap = int(sum(end - start for _, start, end in plan["plan"][:2]))
    expansion = ex.ExpansionParams(max_new_frames=cap)
    out = {}
    for run in ("a", "b"):
        out[run] = ex.build(demo_file, saliency, "lift", root / f"{run}_salient.hdf5", root / f"{run}_full.hdf5",
                            params, expansion)
    a3 = ds.build(demo_file, None, "A3", root / "A3.hdf5", params)
    return root, demo_file, out, a3, cap


def _segments(path):
    with rio.open_file(path) as f:
        return [rio.read_demo(f, name) for name in rio.list_demos(path)]


def test_frame_counts_match_and_add_to_a3(built):
    root, demo_file, out, a3, cap = built
    report = out["a"]
    salient, full = report["rows"][ex.SALIENT], report["rows"][ex.FULL]
    assert report["failed_intervals"] == [] and report["recorded_intervals"] >= 1
    assert salient["added_frames"] == full["added_frames"] == report["new_frames"] <= cap
    assert salient["frames"] == full["frames"] == a3["frames"] + report["new_frames"]
    assert salient["base_frames"] == a3["frames"]
    assert salient["segments"] == a3["segments"] + report["recorded_intervals"]
    for name, row in report["rows"].items():
        path = root / f"a_{name.split('_')[-1]}.hdf5"
        assert rio.total_samples(path) == row["frames"]
        assert rio.list_demos(path) == [f"demo_{i}" for i in range(row["segments"])]
        assert rio.read_mask(path, "train") == rio.list_demos(path)
        assert set(rio.read_mask(path, "valid")) <= set(rio.read_mask(path, "train"))
        assert rio.read_env_args(path) == rio.read_env_args(demo_file)
        with h5py.File(path) as f:
            assert f["data"].attrs["dataset"] == name and int(f["data"].attrs["added_frames"]) == row["added_frames"]


def test_new_recordings_start_at_the_held_out_state_and_then_differ(built):
    root, demo_file, out, _, _ = built
    new = [s for s in _segments(root / "a_salient.hdf5") if s.attrs.get("new_recording") == 1]
    assert len(new) == out["a"]["recorded_intervals"]
    with rio.open_file(demo_file) as f:
        for seg in new:
            src = rio.read_demo(f, seg.attrs["source_demo"])
            start, end = int(seg.attrs["source_start"]), int(seg.attrs["source_end"])
            assert seg.num_samples == end - start
            assert int(seg.attrs["source_expert_seed"]) == int(src.attrs["expert_seed"])
            assert int(seg.attrs["continuation_seed"]) == scripted.continuation_seed(
                "lift", 0, rio.demo_index(seg.attrs["source_demo"]), start)
            assert seg.model_file == src.model_file
            np.testing.assert_array_equal(seg.states[0], src.states[start])  # exactly the held-out state
            for key in src.obs:
                np.testing.assert_array_equal(seg.obs[key][0], src.obs[key][start])
                np.testing.assert_array_equal(seg.next_obs[key][:-1], seg.obs[key][1:])
            # a new realisation from the first action on
            assert not np.array_equal(seg.actions[:2], src.actions[start:start + 2])
            assert not np.array_equal(seg.states[2], src.states[start + 2])
            assert seg.dones[-1] == 1 and seg.dones[:-1].sum() == 0
            assert 0 < float(seg.attrs["max_eef_deviation_m"]) < 0.05


def test_full_expansion_adds_slices_of_whole_held_out_demos(built):
    root, demo_file, out, a3, _ = built
    a3_segments = _segments(root / "A3.hdf5")
    full = _segments(root / "a_full.hdf5")
    base, added = full[: len(a3_segments)], full[len(a3_segments):]
    for x, y in zip(base, a3_segments):
        np.testing.assert_array_equal(x.actions, y.actions)
    a_names = {s.attrs["source_demo"] for s in a3_segments}
    with rio.open_file(demo_file) as f:
        for seg in added:
            assert seg.attrs["source_demo"] not in a_names and "new_recording" not in seg.attrs
            src = rio.read_demo(f, seg.attrs["source_demo"])
            assert int(seg.attrs["source_start"]) == 0
            np.testing.assert_array_equal(seg.actions, src.actions[: seg.num_samples])
            np.testing.assert_array_equal(seg.next_obs["object"], src.next_obs["object"][: seg.num_samples])
    assert sum(s.num_samples for s in added) == out["a"]["new_frames"]


def test_building_twice_gives_identical_arrays(built):
    root, _, out, _, _ = built
    assert out["a"]["rows"] == out["b"]["rows"]
    for kind in ("salient", "full"):
        a, b = _segments(root / f"a_{kind}.hdf5"), _segments(root / f"b_{kind}.hdf5")
        assert len(a) == len(b)
        for x, y in zip(a, b):
            for field in ("actions", "states", "rewards", "dones"):
                np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
            for key in x.obs:
                np.testing.assert_array_equal(x.obs[key], y.obs[key])
                np.testing.assert_array_equal(x.next_obs[key], y.next_obs[key])
            assert x.attrs == y.attrs


def test_a_changed_recording_is_a_hard_error(lift_source):
    _, demo_file, _ = lift_source
    with rio.open_file(demo_file) as f:
        demo = rio.read_demo(f, "demo_0")
    demo.actions = demo.actions.copy()
    demo.actions[2, 0] += 1e-9  # what a changed expert or simulator would give
    env = sim.make_env(sim.env_args_for("lift"), seed=0)
    try:
        with pytest.raises(scripted.ReplayMismatch, match="acts differently at step 2"):
            scripted.record_interval(env, "lift", demo, 10, 20, continuation_seed_value=1)
    finally:
        env.close()
