"""Consensus-curve and entropy-curve change definitions."""

import numpy as np

import tsd
from tsd.convergence import masks_on_reference
from tsd.synthetic import make_demos


def test_consensus_change_closed_form():
    masks = np.array([[1, 1, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0]], bool)
    curves = tsd.consensus_curves(masks)
    np.testing.assert_allclose(curves[1], [1, 0.5, 0, 0])
    dm = tsd.agile_consensus_change(masks)
    assert np.isnan(dm[0])
    np.testing.assert_allclose(dm[1:], [0.5 / 4, (2 / 3 - 0.5) / 4])


def test_entropy_change_closed_form():
    curves = np.array([[np.nan, np.nan], [1.0, 2.0], [1.5, 2.0]])
    dh = tsd.entropy_change(curves)
    assert np.isnan(dh[0]) and np.isnan(dh[1])
    assert dh[2] == 0.25


def test_masks_on_reference_majority():
    path = np.array([[0, 0], [1, 1], [1, 2], [2, 3]])
    out = masks_on_reference([np.array([1, 1, 0, 0], bool)], [path], 3)
    assert out[0].tolist() == [True, True, False]


def test_convergence_on_planted_set_decreases():
    demos = make_demos(n_demos=12, seed=3)
    sal = tsd.detect(demos.positions, hz=demos.hz)
    conv = tsd.convergence(demos.positions, sal)
    assert conv.n.tolist() == list(range(1, 13))
    assert np.nanmean(conv.delta_m[-4:]) <= np.nanmean(conv.delta_m[1:5])
    assert np.nanmean(conv.delta_h[-4:]) < np.nanmean(conv.delta_h[2:6])
