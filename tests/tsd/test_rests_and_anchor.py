"""No saliency where there is none: start/end rests (with the slow motion into them) and all-transit tasks.

Small versions of the floors of benchmarks/tsd_planted.py, plus the rules behind them.
"""

import numpy as np
import pytest

import tsd
from tsd.precise import demo_end_zones, detect_valleys, end_zones, trim_fast_flanks
from tsd.synthetic import PRECISE, flagged_fraction, make_demos, score_masks

LONG_RESTS = dict(start_rest_s=(0.2, 4.0), end_rest_s=(0.2, 4.0))
PICK_CASES = {
    "long rests": LONG_RESTS,
    "homes not shared": dict(shared_home=False, **LONG_RESTS),
    "quick settle": dict(final_approach_m=(0.005, 0.015), **LONG_RESTS),
}
CONTROL_CASES = {
    "via 0.5-5 cm": dict(via_spread_m=(0.005, 0.02, 0.05)),
    "common waypoint": dict(via_spread_m=(0.01, 0.03, 0.02), common_waypoint=True, **LONG_RESTS),
}


def either(sal):
    return [p | a for p, a in zip(sal.precise, sal.agile)]


@pytest.fixture(scope="module", params=sorted(PICK_CASES))
def pick(request):
    demos = make_demos("pick_carry_place_return", n_demos=20, seed=11, **PICK_CASES[request.param])
    return demos, tsd.detect(demos.positions, hz=demos.hz)


def test_pick_carry_place_return_floors(pick):
    demos, sal = pick
    assert score_masks(sal.precise, demos.precise_masks)["f1"] >= 0.85
    assert score_masks(sal.agile, demos.agile_masks)["f1"] >= 0.85
    assert flagged_fraction(either(sal), demos.start_rest_masks) <= 0.05
    assert flagged_fraction(either(sal), demos.end_rest_masks) <= 0.05


def test_precise_phases_of_different_depths_are_both_found(pick):
    # the grasp spreads +-2 cm (object on a table), the placement +-4 mm (a fixture)
    demos, sal = pick
    hits, totals = np.zeros(2), np.zeros(2)
    for lab, pred in zip(demos.labels, sal.precise):
        edges = np.flatnonzero(np.diff(np.r_[0, (lab == PRECISE).astype(int), 0])).reshape(-1, 2)
        assert len(edges) == 2
        for k, (a, b) in enumerate(edges):
            hits[k] += pred[a:b].sum()
            totals[k] += b - a
    assert np.all(hits / totals > 0.9)


def test_no_precise_frame_in_a_demos_own_start_or_end_zone(pick):
    demos, sal = pick
    zones = demo_end_zones(sal.speed, sal.config)
    assert sum(z.sum() for z in zones) > 0.2 * sum(map(len, zones))   # rests plus slow approaches
    assert not any((z & p).any() for z, p in zip(zones, sal.precise))


@pytest.mark.parametrize("case", sorted(CONTROL_CASES))
def test_all_transit_controls_are_not_flagged(case):
    demos = make_demos("via_transit", n_demos=20, seed=12, **CONTROL_CASES[case])
    sal = tsd.detect(demos.positions, hz=demos.hz)
    assert flagged_fraction(either(sal)) <= 0.05
    assert flagged_fraction(either(sal), demos.start_rest_masks) <= 0.05
    assert flagged_fraction(either(sal), demos.end_rest_masks) <= 0.05


def test_speed_anchor_keeps_a_fast_crossing_out():
    # fast straight moves that all pass one point (within 1 mm) at 0.1-0.2 m/s
    demos = make_demos("crossing", n_demos=20, seed=0)
    assert flagged_fraction(tsd.detect(demos.positions, hz=demos.hz).precise) == 0.0
    # the relative rules alone (a deep dip, fast = 0.4 x transit speed) call the crossing precise
    unanchored = tsd.detect(demos.positions, hz=demos.hz, config=tsd.TSDConfig(precise_max_speed_mps=10.0))
    assert flagged_fraction(unanchored.precise) > 0.05


def test_fast_shared_gap_next_to_a_placement_stays_out():
    demos = make_demos("pick_carry_place_return", n_demos=20, seed=0, common_waypoint=True)
    sal = tsd.detect(demos.positions, hz=demos.hz)
    assert score_masks(sal.precise, demos.precise_masks)["f1"] >= 0.85
    assert score_masks(sal.precise, demos.precise_masks)["precision"] >= 0.9


def test_slow_final_approach_is_not_precise_and_rule_is_symmetric():
    demos = make_demos("pick_carry_place_return", n_demos=20, seed=13, **LONG_RESTS)
    sal = tsd.detect(demos.positions, hz=demos.hz)
    assert score_masks(sal.precise, demos.precise_masks)["precision"] >= 0.85
    # the approach into the end rest (2-4 cm/s, onto a shared home) looks precise to the
    # valley rule when the zone is only the rest itself
    rest_only = tsd.detect(demos.positions, hz=demos.hz, config=tsd.TSDConfig(boundary_approach_speed_mps=1e-3))
    assert score_masks(rest_only.precise, demos.precise_masks)["precision"] < 0.8
    # time-reversed demos: the end rest becomes the start rest and the other way round
    reversed_pos = [p[::-1].copy() for p in demos.positions]
    rev = tsd.detect(reversed_pos, hz=demos.hz)
    flagged = [m[::-1] for m in either(rev)]
    assert flagged_fraction(flagged, demos.start_rest_masks) <= 0.05
    assert flagged_fraction(flagged, demos.end_rest_masks) <= 0.05
    assert score_masks([m[::-1] for m in rev.precise], demos.precise_masks)["f1"] >= 0.85


def test_end_zones_rest_plus_slow_approach_at_either_end_only():
    speed = np.r_[np.zeros(5), np.full(3, 0.03), np.full(10, 0.3), np.zeros(4), np.full(10, 0.3),
                  np.full(4, 0.04), np.zeros(7)]
    zone = end_zones(speed, rest_speed_mps=0.01, min_weight=0.05, approach_speed_mps=0.05)
    assert zone[:8].all() and zone[-11:].all()
    assert not zone[8:-11].any()                 # the mid-task pause is not a zone
    moving_end = np.r_[np.zeros(5), np.full(10, 0.3), np.full(3, 0.03)]
    zone = end_zones(moving_end, rest_speed_mps=0.01, min_weight=0.05, approach_speed_mps=0.05)
    assert zone[:5].all() and not zone[5:].any()  # slow at the end but never at rest: no zone


def test_flanks_are_trimmed_at_the_absolute_speed():
    speed = np.r_[np.full(10, 0.3), np.full(4, 0.08), np.full(5, 0.02), np.full(4, 0.08), np.full(10, 0.3)]
    args = (np.array([[8, 25]]), np.array([16]), speed, np.ones(len(speed), bool), 0.4, 4)
    assert trim_fast_flanks(*args)[0].tolist() == [[10, 23]]           # relative: 0.4 x 0.3 m/s
    assert trim_fast_flanks(*args, max_speed_mps=0.05)[0].tolist() == [[14, 19]]
    # a fast minimum (a shared spot passed at speed) next to a slow phase: trimmed past it
    curve = -np.exp(-0.5 * ((np.arange(len(speed)) - 9) / 3.0) ** 2) - 0.5 * (np.abs(np.arange(len(speed)) - 16) < 3)
    bounds, minima, _ = trim_fast_flanks(np.array([[5, 25]]), np.array([9]), speed, np.ones(len(speed), bool),
                                         0.4, 4, 0.05, curve=curve)
    assert bounds.tolist() == [[14, 19]] and 14 <= minima[0] < 19
    # fast only: no valley left
    assert len(trim_fast_flanks(np.array([[0, 9]]), np.array([4]), speed, np.ones(len(speed), bool),
                                0.4, 4, 0.05)[0]) == 0


def test_a_lower_fast_stretch_does_not_take_a_slow_dips_prominence():
    # a slow grasp (2-nat dip at frame 40), then a deeper dip 14 frames later that is fast
    # (a consistent lift): the ridge between them is only 1.2 nats above the grasp
    t = np.arange(120, dtype=float)
    curve = -8.0 - 2.0 * np.exp(-0.5 * ((t - 40) / 3.0) ** 2) - 4.0 * np.exp(-0.5 * ((t - 54) / 4.0) ** 2)
    slow = (t >= 30) & (t <= 46)
    kw = dict(min_prominence_nats=1.5, relative_prominence=0.3, edge_fraction=0.5, min_frames=4)
    bounds, minima, _ = detect_valleys(curve, **kw)
    assert minima.tolist() == [54] and bounds[0, 0] > 40          # the grasp is lost
    bounds, minima, _ = detect_valleys(curve, slow=slow, **kw)
    assert minima.tolist() == [40] and bounds[0, 0] < 40 < bounds[0, 1] <= 46
