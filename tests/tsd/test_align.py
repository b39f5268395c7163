"""DTW kernel against a brute-force O(n m) dynamic programme."""

import math

import numpy as np
import pytest

from tsd.align import aligned_mean, align_to_reference, band_radius, dtw, select_reference


def brute_dtw(x, y, radius=None, qx=None, qy=None, w=0.0):
    n, m = len(x), len(y)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(n):
        centre = math.floor(i * (m - 1) / (n - 1) + 0.5) if n > 1 else 0
        for j in range(m):
            if radius is not None and abs(j - centre) > radius:
                continue
            d = np.linalg.norm(x[i] - y[j])
            if w > 0:
                d += w * 2 * math.acos(min(1.0, abs(float(qx[i] @ qy[j]))))
            acc[i + 1, j + 1] = d + min(acc[i, j], acc[i, j + 1], acc[i + 1, j])
    return acc[n, m]


def path_cost(x, y, path):
    return sum(np.linalg.norm(x[i] - y[j]) for i, j in path)


def check_path(path, n, m):
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(axis=1) >= 1)


@pytest.mark.parametrize("band_fraction", [None, 0.0001, 0.1, 0.3])
def test_dtw_matches_brute_force(band_fraction):
    rng = np.random.default_rng(42)
    for _ in range(15):
        n, m = rng.integers(1, 25, size=2)
        x, y = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
        radius = None if band_fraction is None else band_radius(n, m, band_fraction)
        cost, path = dtw(x, y, band_fraction=band_fraction)
        assert cost == pytest.approx(brute_dtw(x, y, radius), rel=1e-12, abs=1e-12)
        check_path(path, n, m)
        assert path_cost(x, y, path) == pytest.approx(cost, rel=1e-12, abs=1e-12)


def test_band_constrains_cost():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(40, 3)), rng.normal(size=(30, 3))
    full = dtw(x, y, band_fraction=None, path=False)
    banded = dtw(x, y, band_fraction=0.01, path=False)
    assert banded >= full - 1e-12
    assert banded == pytest.approx(brute_dtw(x, y, band_radius(40, 30, 0.01)))


def test_band_radius_covers_length_difference():
    assert band_radius(300, 200, 0.1) == 100 + 30
    assert band_radius(5, 5, 0.0001) == 1


def test_orientation_term_matches_brute_force_and_is_sign_invariant():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(12, 3)), rng.normal(size=(15, 3))
    qx = rng.normal(size=(12, 4)); qx /= np.linalg.norm(qx, axis=1, keepdims=True)
    qy = rng.normal(size=(15, 4)); qy /= np.linalg.norm(qy, axis=1, keepdims=True)
    cost = dtw(x, y, band_fraction=None, qx=qx, qy=qy, orientation_weight_m_per_rad=0.3, path=False)
    assert cost == pytest.approx(brute_dtw(x, y, None, qx, qy, 0.3))
    flipped = qy * rng.choice([-1, 1], size=(15, 1))
    assert dtw(x, y, band_fraction=None, qx=qx, qy=flipped, orientation_weight_m_per_rad=0.3,
               path=False) == pytest.approx(cost)


def test_identical_sequences_give_identity_path():
    x = np.random.default_rng(1).normal(size=(20, 3))
    cost, path = dtw(x, x)
    assert cost == 0.0
    assert np.array_equal(path, np.stack([np.arange(20)] * 2, axis=1))


def test_time_warped_copy_is_recovered():
    t = np.linspace(0, 1, 60)
    ref = np.stack([np.sin(3 * t), np.cos(2 * t), t], axis=1)
    slow = np.stack([np.sin(3 * t**1.3), np.cos(2 * t**1.3), t**1.3], axis=1)
    cost, path = dtw(ref, slow, band_fraction=0.3)
    lockstep = np.linalg.norm(ref - slow, axis=1).sum()
    assert cost < 0.25 * lockstep


def test_reference_selection_picks_central_demo():
    t = np.linspace(0, 1, 50)[:, None]
    demos = [np.hstack([t, np.full_like(t, off), np.zeros_like(t)]) for off in (-0.2, -0.1, 0.0, 0.1, 0.2)]
    ref, _ = select_reference(demos)
    assert ref == 2
    paths, costs = align_to_reference(demos, ref)
    assert costs[ref] == 0 and len(paths) == 5


def test_aligned_mean_averages_matched_frames():
    values = np.arange(4, dtype=float)[:, None]
    path = np.array([[0, 0], [0, 1], [1, 2], [2, 3]])
    assert aligned_mean(values, path, 3)[:, 0].tolist() == [0.5, 2.0, 3.0]
