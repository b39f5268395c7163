"""Precise-segment rules that real demos need: cross-demo entropy, mid-task pauses, adaptive valleys."""

import numpy as np
import pytest

import tsd
from tsd.entropy import gaussian_entropy, knn_entropy, windowed_entropy_curve
from tsd import precise
from tsd.precise import boundary_rest_mask, detect_valleys, trim_fast_flanks
from tsd.synthetic import PRECISE, make_demos, score_masks


def test_one_point_per_demo_measures_spread_across_demos_not_stillness():
    # 20 demos hold still for the whole window at spots spread 1.5 cm apart
    rng = np.random.default_rng(0)
    spots = rng.normal(0, 0.015, (20, 1, 3))
    aligned = np.repeat(spots, 11, axis=1) + rng.normal(0, 1e-4, (20, 11, 3))
    truth = gaussian_entropy(np.eye(3) * 0.015**2)
    pooled = windowed_entropy_curve(aligned, 2, per_demo_mean=False)[5]
    per_demo = windowed_entropy_curve(aligned, 2, per_demo_mean=True)[5]
    assert abs(per_demo - truth) < 1.0          # the spread across demos
    assert pooled < truth - 4.0                 # pooled frames see the 0.1 mm stillness


def test_whitened_estimate_is_unbiased_for_flat_clouds_at_demo_counts():
    # one point per demo: M = N = 20 points; grasp-like flat cloud (1.5 cm x 1.5 cm x 1.5 mm)
    rng = np.random.default_rng(3)
    cov = np.diag([0.015, 0.015, 0.0015]) ** 2
    est = [knn_entropy(rng.multivariate_normal(np.zeros(3), cov, 20), k=4) for _ in range(100)]
    raw = [knn_entropy(rng.multivariate_normal(np.zeros(3), cov, 20), k=4, whiten=False) for _ in range(100)]
    assert abs(np.mean(est) - gaussian_entropy(cov)) < 0.25
    assert np.mean(raw) - gaussian_entropy(cov) > 0.8   # why whitening stays on


def test_few_demos_reduce_k_instead_of_nan():
    aligned = np.random.default_rng(1).normal(0, 0.01, (3, 10, 3))
    h = windowed_entropy_curve(aligned, 1, k=4)
    assert np.isfinite(h).all()
    assert np.isnan(windowed_entropy_curve(aligned[:1], 1, k=4)).all()


def test_only_leading_and_trailing_rest_are_boundary():
    rest = np.r_[np.ones(5), np.zeros(10), np.ones(6), np.zeros(10), np.ones(4)]
    mask = boundary_rest_mask(rest, 0.05)
    assert mask[:5].all() and mask[-4:].all()
    assert not mask[5:-4].any()                 # the mid-task pause is not penalised


def test_valley_rule_adapts_to_the_curve():
    t = np.arange(120)
    # transit at -8 nats, a 3-nat convergence (5 cm -> 1.5 cm spread in 3-D is ~3.3 nats)
    curve = -8.0 - 3.0 * np.exp(-0.5 * ((t - 60) / 6.0) ** 2)
    bounds, minima, _ = detect_valleys(curve, min_prominence_nats=1.5, relative_prominence=0.3,
                                       edge_fraction=0.5, min_frames=4)
    assert minima.tolist() == [60] and bounds[0, 0] < 55 and bounds[0, 1] > 65
    # a 1-nat wiggle is not a valley
    wiggle = -8.0 - 1.0 * np.exp(-0.5 * ((t - 60) / 6.0) ** 2)
    assert len(detect_valleys(wiggle, min_prominence_nats=1.5, relative_prominence=0.3,
                              edge_fraction=0.5, min_frames=4)[0]) == 0


def test_start_is_closed_end_is_open():
    t = np.arange(100)
    start_low = -12.0 + 4.0 * (1 - np.exp(-t / 10.0))      # low at frame 0 only: shared home pose
    assert len(detect_valleys(start_low, min_prominence_nats=1.5, relative_prominence=0.3,
                              edge_fraction=0.5, min_frames=4)[0]) == 0
    end_low = start_low[::-1]                              # converging until the recording stops
    bounds, _, _ = detect_valleys(end_low, min_prominence_nats=1.5, relative_prominence=0.3,
                                  edge_fraction=0.5, min_frames=4)
    assert len(bounds) == 1 and bounds[0, 1] == 100
    # ... also when a trailing rest follows: the approach into it (a final insertion) is
    # precise, the rest itself is not eligible
    eligible = np.r_[np.ones(95, bool), np.zeros(5, bool)]
    bounds, _, _ = detect_valleys(end_low, min_prominence_nats=1.5, relative_prominence=0.3,
                                  edge_fraction=0.5, min_frames=4, eligible=eligible)
    assert len(bounds) == 1 and 80 < bounds[0, 0] and bounds[0, 1] == 95


def test_fast_flanks_are_trimmed_but_fast_interior_stays():
    speed = np.r_[np.full(10, 0.3), np.full(5, 0.02), np.full(3, 0.25), np.full(5, 0.0), np.full(10, 0.3)]
    bounds, minima, fast = trim_fast_flanks(np.array([[5, 28]]), np.array([12]), speed,
                                            np.ones(len(speed), bool), 0.4, 4)
    assert fast == pytest.approx(0.12)
    assert bounds.tolist() == [[10, 23]]


def test_planted_pause_inside_precise_is_detected():
    demos = make_demos(n_demos=20, seed=5)
    sal = tsd.detect(demos.positions, hz=demos.hz)
    # frames of the planted gripper-closing pause: precise and not moving
    pause = [(lab == PRECISE) & (sp < 0.005) for lab, sp in zip(demos.labels, sal.speed)]
    assert sum(p.sum() for p in pause) > 100
    hit = sum((p & m).sum() for p, m in zip(pause, sal.precise)) / sum(p.sum() for p in pause)
    assert hit > 0.95
    assert score_masks(sal.precise, demos.precise_masks)["f1"] >= 0.8


def test_planted_precise_spread_is_centimetres():
    demos = make_demos(n_demos=30, seed=6)
    grasp = np.array([p[lab == PRECISE][-1] for p, lab in zip(demos.positions, demos.labels)])
    sd = grasp.std(axis=0)
    assert 0.008 < sd[0] < 0.02 and 0.008 < sd[1] < 0.02 and sd[2] < 0.003


def test_control_pause_at_unconverged_via_point_is_not_precise():
    demos = make_demos("all_transitional", n_demos=25, seed=2)
    sal = tsd.detect(demos.positions, hz=demos.hz)
    assert sum(m.sum() for m in sal.precise) == 0
    # the regression this guards: pooled window frames turn the pause's stillness into a valley
    pooled = tsd.detect(demos.positions, hz=demos.hz, config=tsd.TSDConfig(entropy_one_point_per_demo=False))
    assert sum(m.sum() for m in pooled.precise) > 0.05 * sum(map(len, demos.positions))


def test_rejected_dips_name_why_each_dip_under_the_threshold_is_not_precise():
    # five dips under the threshold (0): a kept valley (frames 40-50), one in the leading rest,
    # one at speed, one slow but too short of slow frames, one slow and searched
    curve = np.ones(100)
    for a, b in ((2, 6), (20, 25), (40, 50), (60, 64), (80, 86)):
        curve[a:b] = -1.0
        curve[a + (b - a) // 2] = -2.0
    boundary = np.zeros(100, bool)
    boundary[:8] = True
    speed = np.full(100, 0.01)
    speed[20:25] = 0.3          # fast at its minimum
    speed[60:64] = 0.3
    speed[62] = 0.01            # slow at its minimum, but one slow frame of four
    found = precise.rejected_dips(curve, 0.0, np.array([[40, 50]]), boundary, speed, max_speed_mps=0.05,
                                  min_frames=2)
    assert found == [(4, "start/end zone"), (22, "too fast (speed anchor)"), (62, "too fast (speed anchor)"),
                     (83, "too little prominence")]
    assert set(r for _, r in found) <= set(precise.REJECTED_REASONS)
    assert precise.rejected_dips(curve, float("nan"), np.zeros((0, 2)), boundary, speed, 0.05, 2) == []
