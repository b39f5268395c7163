"""Planted-segment floors (a small version of benchmarks/tsd_planted.py)."""

import numpy as np
import pytest

import tsd
from tsd.synthetic import flagged_fraction, make_demos, score_masks


@pytest.fixture(scope="module")
def planted():
    demos = make_demos("pick_avoid_place", n_demos=25, seed=1)
    return demos, tsd.detect(demos.positions, hz=demos.hz)


def test_precise_and_agile_floors(planted):
    demos, sal = planted
    assert score_masks(sal.precise, demos.precise_masks)["f1"] >= 0.8
    assert score_masks(sal.agile, demos.agile_masks)["f1"] >= 0.8


def test_rests_are_not_flagged(planted):
    demos, sal = planted
    either = [p | a for p, a in zip(sal.precise, sal.agile)]
    assert flagged_fraction(either, demos.rest_masks) <= 0.05


def test_all_transitional_control_is_not_flagged():
    demos = make_demos("all_transitional", n_demos=25, seed=2)
    sal = tsd.detect(demos.positions, hz=demos.hz)
    assert flagged_fraction([p | a for p, a in zip(sal.precise, sal.agile)]) <= 0.05


def test_result_carries_inspection_data(planted):
    demos, sal = planted
    n_ref = len(demos.positions[sal.reference_index])
    assert sal.entropy_raw.shape == sal.entropy_weighted.shape == (n_ref,)
    assert len(sal.valley_bounds) >= 1 and np.all(sal.valley_bounds[:, 0] < sal.valley_bounds[:, 1])
    assert len(sal.warping_paths) == len(sal.keypoints) == len(sal.centripetal) == 25
    # the weighting only adds (leading/trailing rest, velocity variance)
    assert np.all(sal.entropy_weighted >= sal.entropy_raw - 1e-12)


def test_generator_is_deterministic_and_scorer_tolerates_boundaries():
    a, b = make_demos(n_demos=3, seed=4), make_demos(n_demos=3, seed=4)
    assert all(np.array_equal(x, y) for x, y in zip(a.positions, b.positions))
    truth = [np.r_[np.zeros(10, bool), np.ones(10, bool), np.zeros(10, bool)]]
    shifted = [np.roll(truth[0], 1)]
    assert score_masks(shifted, truth, tolerance_frames=2)["f1"] == 1.0
    assert score_masks(shifted, truth, tolerance_frames=0)["f1"] < 1.0
    with pytest.raises(ValueError, match="unknown scenario"):
        make_demos("nope")


def test_detect_is_deterministic():
    demos = make_demos(n_demos=8, seed=9)
    a, b = tsd.detect(demos.positions), tsd.detect(demos.positions)
    assert a.reference_index == b.reference_index
    np.testing.assert_array_equal(a.entropy_weighted, b.entropy_weighted)
    assert all(np.array_equal(x, y) for x, y in zip(a.precise, b.precise))
    assert all(np.array_equal(x, y) for x, y in zip(a.agile, b.agile))
