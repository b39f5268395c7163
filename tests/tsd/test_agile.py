"""Kinematics on a helix, RDP on known polylines, tortuosity, agile decision."""

import numpy as np
import pytest

import tsd
from tsd.agile import _segment_distance, agile_for_demo, keypoint_tortuosity, kinematics, rdp


def helix(r, c, omega, hz, seconds):
    t = np.arange(int(seconds * hz)) / hz
    return np.stack([r * np.cos(omega * t), r * np.sin(omega * t), c * omega * t], axis=1)


@pytest.mark.parametrize("r,c,omega", [(0.1, 0.02, 4.0), (0.05, 0.0, 8.0)])
def test_helix_curvature_and_centripetal_closed_form(r, c, omega):
    hz = 100.0
    kin = kinematics(helix(r, c, omega, hz, 3.0), hz, window=9, polyorder=3)
    inner = slice(20, -20)
    speed = omega * np.hypot(r, c)
    kappa = r / (r**2 + c**2)
    np.testing.assert_allclose(kin["speed"][inner], speed, rtol=1e-2)
    np.testing.assert_allclose(kin["curvature"][inner], kappa, rtol=1e-2)
    np.testing.assert_allclose(kin["centripetal"][inner], speed**2 * kappa, rtol=2e-2)


def test_straight_line_has_no_centripetal_acceleration():
    t = np.arange(100) / 20.0
    line = np.stack([0.5 * t, 0.2 * t, np.zeros_like(t)], axis=1)
    kin = kinematics(line, 20.0)
    assert np.abs(kin["centripetal"]).max() < 1e-9


def test_rdp_known_polylines():
    line = np.stack([np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)], axis=1)
    assert rdp(line, 0.01).tolist() == [0, 10]
    corner = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]], float)
    assert rdp(corner, 0.1).tolist() == [0, 2, 4]
    # zig-zag below / above tolerance
    zig = np.array([[0, 0, 0], [1, 0.05, 0], [2, 0, 0], [3, 0.05, 0], [4, 0, 0]], float)
    assert rdp(zig, 0.1).tolist() == [0, 4]
    assert rdp(zig, 0.01).tolist() == [0, 1, 2, 3, 4]


def test_rdp_uses_segment_not_infinite_line():
    # the middle point lies on the infinite line through the ends but far beyond the segment
    pts = np.array([[0, 0, 0], [3, 0, 0], [1, 0, 0]], float)
    assert rdp(pts, 0.5).tolist() == [0, 1, 2]
    assert _segment_distance(np.array([3.0, 0, 0]), np.zeros(3), np.array([1.0, 0, 0])) == pytest.approx(2.0)


def test_rdp_long_input_has_no_recursion_limit():
    t = np.linspace(0, 200 * np.pi, 200_000)
    pts = np.stack([np.cos(t), np.sin(t), t / 100], axis=1)
    kept = rdp(pts, 1e-6)
    assert kept[0] == 0 and kept[-1] == len(pts) - 1 and np.all(np.diff(kept) > 0)


def test_tortuosity_of_semicircle():
    ang = np.linspace(0, np.pi, 101)
    semi = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    tort = keypoint_tortuosity(semi, np.array([0, 50, 100]), span=1)
    assert tort[1] == pytest.approx(np.pi / 2, rel=1e-3)


def _arc_demo(speed, radius, hz=20.0):
    """Straight, a 180 deg arc, straight, at constant speed."""
    ds = speed / hz
    straight = np.arange(0, 0.3, ds)
    a = np.stack([straight - 0.3, np.full_like(straight, -radius), np.zeros_like(straight)], axis=1)
    ang = np.arange(-np.pi / 2, np.pi / 2, ds / radius)
    b = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros_like(ang)], axis=1)
    c = np.stack([-straight, np.full_like(straight, radius), np.zeros_like(straight)], axis=1)
    return np.concatenate([a, b, c]), len(a), len(a) + len(b)


def test_fast_tight_arc_is_agile_slow_arc_and_fast_line_are_not():
    cfg = tsd.TSDConfig()
    fast, a0, a1 = _arc_demo(0.6, 0.09)
    res = agile_for_demo(fast, 20.0, cfg)
    assert res["mask"][a0 + 2:a1 - 2].all() and res["mask"].sum() <= (a1 - a0) + 6
    slow, _, _ = _arc_demo(0.05, 0.09)
    assert not agile_for_demo(slow, 20.0, cfg)["mask"].any()
    t = np.arange(60) / 20.0
    line = np.stack([0.7 * t, 0.1 * t, np.zeros_like(t)], axis=1)
    assert not agile_for_demo(line, 20.0, cfg)["mask"].any()


def test_savgol_derivative_matches_scipy():
    from scipy.signal import savgol_filter

    from tsd.agile import savgol_derivative
    y = np.random.default_rng(0).normal(size=(40, 3))
    for deriv in (1, 2):
        ref = savgol_filter(y, 9, 3, deriv=deriv, delta=0.05, axis=0, mode="interp")
        np.testing.assert_allclose(savgol_derivative(y, 9, 3, deriv, 0.05), ref, rtol=1e-8, atol=1e-8)


def test_edge_frames_cannot_create_centripetal_peaks():
    from tsd.agile import clip_edge_frames
    sig = np.r_[3.0, 2.0, 0.5, 0.2, 0.1, np.full(20, 0.1), 0.1, 0.2, 0.5, 2.0, 3.0]
    out = clip_edge_frames(sig, 4)
    assert out[:4].max() <= out[4] and out[-4:].max() <= out[-5]
    np.testing.assert_array_equal(out[4:-4], sig[4:-4])
    # a demo that starts with a jittery hook at low speed: no agile frames at the edges
    rng = np.random.default_rng(0)
    t = np.arange(60) / 20.0
    line = np.stack([0.3 * t, 0.05 * t, np.zeros_like(t)], axis=1)
    line[:3] += rng.normal(0, 3e-3, (3, 3))
    res = agile_for_demo(line, 20.0, tsd.TSDConfig())
    assert not res["mask"][:5].any() and not res["mask"][-5:].any()
