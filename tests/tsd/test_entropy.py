"""kNN entropy against the Gaussian closed form and cKDTree."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tsd.entropy import _kth_neighbour_sq, gaussian_entropy, knn_entropy, windowed_entropy_curve


@pytest.mark.parametrize("scales", [(0.01, 0.01, 0.01), (0.03, 0.01, 0.001)])
def test_gaussian_entropy_matches_closed_form(scales):
    rng = np.random.default_rng(7)
    cov = np.diag(np.square(scales))
    x = rng.multivariate_normal(np.zeros(3), cov, size=4000)
    assert knn_entropy(x, k=4, floor_m=1e-7) == pytest.approx(gaussian_entropy(cov), abs=0.1)


def test_whitening_reduces_flat_cloud_bias_at_small_n():
    rng = np.random.default_rng(11)
    cov = np.diag([0.05, 0.02, 0.0005]) ** 2
    truth = gaussian_entropy(cov)
    raw, white = [], []
    for _ in range(20):
        x = rng.multivariate_normal(np.zeros(3), cov, size=200)
        raw.append(knn_entropy(x, whiten=False, floor_m=1e-7))
        white.append(knn_entropy(x, whiten=True, floor_m=1e-7))
    assert abs(np.mean(white) - truth) < abs(np.mean(raw) - truth)


def test_sweep_knn_is_exact():
    z = np.random.default_rng(5).normal(size=(700, 3))
    d, _ = cKDTree(z).query(z, k=5)
    np.testing.assert_allclose(np.sqrt(_kth_neighbour_sq(z, 4)), d[:, 4], rtol=1e-12)


def test_repeated_points_are_floored_not_minus_infinity():
    x = np.zeros((50, 3))
    h = knn_entropy(x, floor_m=1e-4)
    assert np.isfinite(h)
    # entropy grows with spread
    assert knn_entropy(np.random.default_rng(0).normal(0, 0.01, (50, 3))) > h


def test_entropy_curve_tracks_spread():
    rng = np.random.default_rng(2)
    spread = np.where(np.arange(40) < 20, 0.05, 0.001)
    aligned = rng.normal(size=(30, 40, 3)) * spread[None, :, None]
    h = windowed_entropy_curve(aligned, 2)
    assert h[:15].mean() > h[25:].mean() + 3 * np.log(10)
    assert np.isnan(windowed_entropy_curve(aligned[:1, :, :], 0, k=4)).all()


def test_too_few_points_raises():
    with pytest.raises(ValueError, match="M > k"):
        knn_entropy(np.zeros((3, 3)), k=4)
