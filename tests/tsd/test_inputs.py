"""Bad input gives a clear ValueError; degenerate inputs give documented results."""

import numpy as np
import pytest

import tsd


def demo(n=60, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    return np.hstack([t, t**2, np.zeros_like(t)]) + rng.normal(0, 1e-3, (n, 3))


@pytest.mark.parametrize("bad,match", [
    (lambda: [demo(), demo()[:5]], "demo 1 has 5 frames, shorter than the minimum"),
    (lambda: [demo(), np.where(np.arange(60)[:, None] == 7, np.nan, demo())], "demo 1: positions contain NaN or inf .*frame 7"),
    (lambda: [demo(), np.full((60, 3), np.inf)], "NaN or inf"),
    (lambda: [demo(), demo()[:, :2]], r"demo 1: positions must have shape \(T, 3\)"),
    (lambda: [demo(), demo()[:, :, None]], r"shape \(T, 3\)"),
    (lambda: demo(), "single 2-D array"),
    (lambda: [], "empty"),
    (lambda: [demo(), "abc"], "demo 1"),
])
def test_bad_positions(bad, match):
    with pytest.raises(ValueError, match=match):
        tsd.detect(bad())


def test_bad_hz_orientations_and_config():
    with pytest.raises(ValueError, match="hz"):
        tsd.detect([demo(), demo(seed=1)], hz=0)
    with pytest.raises(ValueError, match="hz"):
        tsd.detect([demo(), demo(seed=1)], hz="fast")
    with pytest.raises(ValueError, match="orientations has 1 demos"):
        tsd.detect([demo(), demo(seed=1)], orientations=[np.tile([0, 0, 0, 1.0], (60, 1))])
    with pytest.raises(ValueError, match=r"demo 0: orientations must have shape \(60, 4\)"):
        tsd.detect([demo(), demo(seed=1)], orientations=[np.zeros((60, 3)), np.zeros((60, 3))])
    with pytest.raises(ValueError, match="zero quaternion"):
        tsd.detect([demo(), demo(seed=1)], orientations=[np.zeros((60, 4))] * 2)
    with pytest.raises(ValueError, match="TSDConfig"):
        tsd.detect([demo(), demo(seed=1)], config={"knn_k": 3})
    with pytest.raises(ValueError, match="smoothing_window_frames must be odd"):
        tsd.TSDConfig(smoothing_window_frames=8)
    with pytest.raises(ValueError, match="reference_index"):
        tsd.detect([demo(), demo(seed=1)], config=tsd.TSDConfig(reference_index=5))


def test_single_demo_is_documented_degenerate_result():
    sal = tsd.detect([demo()])
    assert sal.degenerate == "single demo"
    assert not sal.precise[0].any() and sal.precise[0].shape == (60,)
    assert sal.agile[0].shape == (60,)
    assert np.isnan(sal.entropy_raw).all()


def test_identical_demos_are_documented_degenerate_result():
    d = demo()
    sal = tsd.detect([d, d.copy(), d.copy()])
    assert sal.degenerate == "identical demos"
    assert not any(m.any() for m in sal.precise)
    assert np.isfinite(sal.entropy_raw).all()
    for p in sal.warping_paths:
        assert np.array_equal(p[:, 0], p[:, 1])


def test_orientations_and_unequal_lengths_are_accepted():
    demos = [demo(60), demo(75, 1), demo(50, 2)]
    quats = [np.tile([0, 0, 0, -1.0], (len(d), 1)) for d in demos]
    cfg = tsd.TSDConfig(orientation_weight_m_per_rad=0.05)
    sal = tsd.detect(demos, orientations=quats, config=cfg)
    assert [len(m) for m in sal.precise] == [60, 75, 50]
    for p, d in zip(sal.warping_paths, demos):
        assert p[-1, 1] == len(d) - 1 and p[-1, 0] == len(demos[sal.reference_index]) - 1
