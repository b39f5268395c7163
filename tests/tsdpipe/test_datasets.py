"""Dataset builders: budgets, transitional-frame choice, random chunks, standalone files."""

from __future__ import annotations

import numpy as np
import pytest

from tsdpipe.datasets import build as ds
from tsdpipe.datasets import selection as sel


def test_segments_and_dilate():
    mask = np.array([0, 1, 1, 0, 0, 1, 0, 0], dtype=bool)
    assert sel.segments(mask) == [(1, 3), (5, 6)]
    assert sel.segments(sel.dilate(mask, 1)) == [(0, 7)]
    assert sel.segments(np.zeros(4, bool)) == []
    assert sel.segments(np.ones(3, bool)) == [(0, 3)]


def test_subset_is_seeded_and_sized():
    a = sel.subset_indices(200, 0.5, seed=3)
    assert len(a) == 100 and np.all(np.diff(a) > 0)
    np.testing.assert_array_equal(a, sel.subset_indices(200, 0.5, seed=3))
    assert not np.array_equal(a, sel.subset_indices(200, 0.5, seed=4))
    with pytest.raises(ValueError, match="a_fraction"):
        sel.subset_indices(10, 1.5, seed=0)


def test_condense_keeps_salient_and_grows_outward_to_the_budget():
    salient = [np.zeros(20, bool), np.zeros(10, bool)]
    salient[0][8:10] = True
    keep = sel.condense(salient, budget=6, seed=0, transitional="salient")
    grown = sel.condense(salient, budget=26, seed=0, transitional="salient")
    assert sel.segments(grown[1]) == [(2, 8)]  # a demo with nothing salient gives one central run
    assert sum(int(k.sum()) for k in keep) == 6
    assert keep[0][8:10].all()
    # the four transitional frames are the nearest ones: distance 1 then 2 on each side
    assert sel.segments(keep[0]) == [(6, 12)]
    assert not keep[1].any()  # the demo without salient frames comes last
    with pytest.raises(ValueError, match="budget_fraction.*below the 2 salient"):
        sel.condense(salient, budget=1, seed=0)


def test_condense_keeps_every_demo_start_and_end():
    """salient_and_ends grows transitional frames from the salient frames and each demo's ends."""
    salient = [np.zeros(40, bool), np.zeros(30, bool), np.zeros(12, bool)]
    salient[0][30:34] = True
    salient[1][20:22] = True
    keep = sel.condense(salient, budget=6 + 6 + 10, seed=0, transitional="salient_and_ends")  # + 6 ends + distance 1
    assert sum(int(k.sum()) for k in keep) == 22
    assert keep[0][30:34].all() and keep[1][20:22].all()
    assert all(k[0] and k[-1] for k in keep)  # every start and end, also of the demo without salient frames
    assert sel.segments(keep[0]) == [(0, 2), (29, 35), (38, 40)] and sel.segments(keep[2]) == [(0, 2), (10, 12)]
    start_only = sel.condense(salient, budget=6 + 3 + 7, seed=0, transitional="salient_and_start")
    assert all(k[0] and not k[-1] for k in start_only)
    assert sel.segments(start_only[0]) == [(0, 2), (29, 35)]
    old = sel.condense(salient, budget=22, seed=0, transitional="salient")
    assert not any(k[0] for k in old)  # the salient-only rule: starts far from salient frames go first
    for rule in sel.TRANSITIONAL_RULES:  # a budget of the salient count keeps nothing else
        only_salient = sel.condense(salient, budget=6, seed=0, transitional=rule)
        assert sum(int(k.sum()) for k in only_salient) == 6 and not any(k[0] for k in only_salient)
    with pytest.raises(ValueError, match="transitional"):
        sel.condense(salient, budget=6, seed=0, transitional="middle")


def test_condense_with_random_transitional_chunks():
    salient = [np.zeros(n, bool) for n in (80, 60, 90)]
    salient[0][10:16] = salient[0][50:56] = salient[1][30:36] = salient[2][70:76] = True
    salient[2][0] = True  # a 1-frame salient run: widened to min_frames, not dropped later
    budget = sum(int(m.sum()) for m in salient) + 3 + 50
    keep = sel.condense(salient, budget, seed=2, chunk_frames=10, min_frames=4)  # the default rule
    assert keep[2][:4].all()
    # a budget of the salient count keeps the salient frames alone (no room to widen)
    only = sel.condense(salient, sum(int(m.sum()) for m in salient), seed=2, chunk_frames=10, min_frames=4)
    assert all(np.array_equal(k, m) for k, m in zip(only, salient))
    assert sum(int(k.sum()) for k in keep) == budget
    assert all(k[m].all() for k, m in zip(keep, salient))
    extra = [k & ~m for k, m in zip(keep, salient)]
    assert max(e - s for m in extra for s, e in sel.segments(m)) >= 8  # chunks, not scattered frames
    again = sel.condense(salient, budget, seed=2, transitional="random_chunks", chunk_frames=10, min_frames=4)
    assert all(np.array_equal(a, b) for a, b in zip(keep, again))


def test_random_chunks_hit_the_count_exactly_and_are_contiguous():
    lengths = [50, 37, 80]
    masks = sel.random_chunks(lengths, 61, chunk_frames=8, seed=1)
    assert sum(int(m.sum()) for m in masks) == 61
    runs = [e - s for m in masks for s, e in sel.segments(m)]
    assert max(runs) >= 8  # chunks, not scattered frames
    again = sel.random_chunks(lengths, 61, chunk_frames=8, seed=1)
    assert all(np.array_equal(a, b) for a, b in zip(masks, again))


def test_random_baseline_matches_the_condensed_frame_count():
    rng = np.random.default_rng(0)
    lengths = [60, 70, 65]
    precise = [rng.random(n) > 0.97 for n in lengths]
    agile = [np.zeros(n, bool) for n in lengths]
    params = ds.BuildParams(budget_fraction=0.5)
    tsd_keep, _ = sel.kept_masks(ds.dataset_spec("B2"), lengths, precise, agile, params)
    rnd_keep, _ = sel.kept_masks(ds.dataset_spec("B1"), lengths, precise, agile, params)
    n = sum(int(m.sum()) for m in tsd_keep)
    assert n == round(0.5 * sum(lengths)) == sum(int(m.sum()) for m in rnd_keep)
    for p, k in zip(precise, tsd_keep):
        assert k[sel.dilate(p, params.margin)].all()
    assert min(e - s for m in [*tsd_keep, *rnd_keep] for s, e in sel.segments(m)) >= params.min_segment_frames


def test_random_chunks_owe_no_short_run():
    for seed in range(20):
        masks = sel.random_chunks([23, 41, 17, 64], 77, chunk_frames=10, seed=seed, min_frames=4)
        assert sum(int(m.sum()) for m in masks) == 77
        assert min(e - s for m in masks for s, e in sel.segments(m)) >= 4


def test_drop_short_runs_counts_what_it_drops():
    masks, dropped = sel.drop_short_runs([np.array([1, 0, 1, 1, 1, 1, 0, 1, 1], bool)], 3)
    assert dropped == 2 and sel.segments(masks[0]) == [(2, 6)]


def test_empty_masks_and_bad_budget_are_clear_errors():
    lengths = [10, 10]
    empty = [np.zeros(10, bool)] * 2
    with pytest.raises(ValueError, match="masks are empty"):
        sel.kept_masks(ds.dataset_spec("B2"), lengths, empty, empty, ds.BuildParams())
    some = [np.ones(10, bool), np.zeros(10, bool)]
    with pytest.raises(ValueError, match="budget_fraction"):
        sel.kept_masks(ds.dataset_spec("B2"), lengths, some, empty, ds.BuildParams(budget_fraction=0.2))


def test_decimate_spaces_the_kept_frames_evenly_and_exactly():
    kept = sel.decimate(100, 25)
    assert kept.sum() == 25 and set(np.diff(np.flatnonzero(kept))) == {4}  # every 4th frame
    for n, k in ((97, 31), (10, 0), (10, 10), (7, 6), (0, 0)):
        kept = sel.decimate(n, k)
        assert kept.sum() == k
        # any stretch of m frames keeps m * k / n of them, rounded either way
        c = np.concatenate([[0], np.cumsum(kept)])
        for m in range(1, n + 1):
            counts = c[m:] - c[:-m]
            assert counts.min() >= np.floor(m * k / n) and counts.max() <= np.ceil(m * k / n)
    with pytest.raises(ValueError, match="decimation asks for 11 of 10 frames"):
        sel.decimate(10, 11)


def test_decimated_transitional_thins_every_transit_of_every_demo_alike():
    salient = [np.zeros(n, bool) for n in (80, 60, 120)]
    salient[0][10:16] = salient[1][30:36] = salient[2][70:82] = True
    n_salient = sum(int(m.sum()) for m in salient)
    transit = sum(len(m) for m in salient) - n_salient
    budget = n_salient + transit // 2
    keep = sel.condense(salient, budget, seed=0, transitional="decimated")
    assert sum(int(k.sum()) for k in keep) == budget and all(k[m].all() for k, m in zip(keep, salient))
    for k, m in zip(keep, salient):  # half of each transit, every other frame
        for s, e in sel.segments(~m):
            assert abs(int(k[s:e].sum()) - (e - s) / 2) <= 1
    assert all(np.array_equal(a, b) for a, b in zip(keep, sel.condense(salient, budget, seed=7,
                                                                       transitional="decimated")))


def test_decimated_needs_a_layout_that_keeps_single_frames():
    lengths = [60, 70]
    rng = np.random.default_rng(0)
    precise = [rng.random(n) > 0.9 for n in lengths]
    agile = [np.zeros(n, bool) for n in lengths]
    with pytest.raises(ValueError, match="B2: datasets settings: transitional 'decimated' .* layout 'segments'"):
        sel.kept_masks(ds.dataset_spec("B2"), lengths, precise, agile, ds.BuildParams(transitional="decimated"))
    with pytest.raises(ValueError, match="datasets: transitional 'decimated'"):
        ds.settings_from_args(["transitional=decimated"], ds.BuildParams)
    params = ds.BuildParams(transitional="decimated", layout="joined")
    keep, dropped = sel.kept_masks(ds.dataset_spec("B2"), lengths, precise, agile, params)
    assert dropped == 0 and sum(int(k.sum()) for k in keep) == round(0.75 * sum(lengths))
    assert min(e - s for k in keep for s, e in sel.segments(k)) < params.min_segment_frames  # single frames kept
    random_keep, _ = sel.kept_masks(ds.dataset_spec("B1"), lengths, precise, agile, params)
    assert sum(int(k.sum()) for k in random_keep) == sum(int(k.sum()) for k in keep)
