"""Convergence of the detector as demos are added one at a time (paper section 5).

Definitions implemented (the paper's formulas are not reproduced in our copy):

* consensus curve ``M_n(t)``, t on the reference timeline: the mean over the
  first ``n`` demos of their agile masks resampled onto the reference timeline
  through each demo's warping path (a reference frame counts as agile for
  demo i when at least half of the demo frames matched to it are agile);
* ``dM(n) = mean_t |M_n(t) - M_{n-1}(t)|`` for n = 2..N;
* entropy curve ``H_n(t)``: the raw windowed kNN entropy (nats) of the first
  ``n`` demos, on the same reference timeline and warping paths as the full
  run (so only the demo set changes, not the alignment);
* ``dH(n) = mean_t |H_n(t) - H_{n-1}(t)|`` (nats), for n where both curves
  are defined (the window must hold more than k points).

Demos are added in the order given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .align import aligned_mean
from .entropy import windowed_entropy_curve


@dataclass
class ConvergenceCurves:
    """``n`` (number of demos), ``delta_m`` (1) and ``delta_h`` (nats), aligned arrays; NaN where undefined."""

    n: np.ndarray
    delta_m: np.ndarray
    delta_h: np.ndarray


def masks_on_reference(masks, paths, n_ref: int) -> np.ndarray:
    """(N, T_ref) bool: each demo's mask carried onto the reference timeline (majority of matched frames)."""
    out = np.zeros((len(masks), n_ref), bool)
    for i, (m, wp) in enumerate(zip(masks, paths)):
        frac = aligned_mean(np.asarray(m, float)[:, None], wp, n_ref)[:, 0]
        out[i] = frac >= 0.5
    return out


def consensus_curves(masks_ref: np.ndarray) -> np.ndarray:
    """(N, T_ref) running consensus: row n-1 is ``M_n`` = mean of the first n rows of ``masks_ref``."""
    masks_ref = np.asarray(masks_ref, float)
    return np.cumsum(masks_ref, axis=0) / np.arange(1, len(masks_ref) + 1)[:, None]


def agile_consensus_change(masks_ref: np.ndarray) -> np.ndarray:
    """``dM(n)`` for n = 1..N (NaN at n = 1) from (N, T_ref) reference-timeline masks."""
    curves = consensus_curves(masks_ref)
    out = np.full(len(curves), np.nan)
    out[1:] = np.abs(np.diff(curves, axis=0)).mean(axis=1)
    return out


def entropy_change(curves: np.ndarray) -> np.ndarray:
    """``dH(n)`` for consecutive rows of an (N, T_ref) array of entropy curves (NaN at n = 1)."""
    curves = np.asarray(curves, float)
    out = np.full(len(curves), np.nan)
    diff = np.abs(np.diff(curves, axis=0))
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(diff)
        counts = valid.sum(axis=1)
        sums = np.where(valid, diff, 0).sum(axis=1)
        out[1:] = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return out


def convergence(positions, saliency, max_demos: int | None = None) -> ConvergenceCurves:
    """dM(n) and dH(n) for a finished :func:`tsd.detect` run.

    Parameters
    ----------
    positions : list of ndarray, shape (T_i, 3)
        The positions given to :func:`tsd.detect` (m).
    saliency : tsd.Saliency
        Its result (supplies warping paths, agile masks and config).
    max_demos : int, optional
        Only evaluate n = 1..max_demos (each n costs one entropy curve).

    Returns
    -------
    ConvergenceCurves with n = 1..N'; entries are NaN where undefined.
    """
    cfg = saliency.config
    paths = saliency.warping_paths
    n_total = len(paths) if max_demos is None else min(max_demos, len(paths))
    n_ref = len(positions[saliency.reference_index])
    masks_ref = masks_on_reference(saliency.agile[:n_total], paths[:n_total], n_ref)
    delta_m = agile_consensus_change(masks_ref)
    aligned = np.stack([aligned_mean(np.asarray(p, float), wp, n_ref)
                        for p, wp in zip(positions[:n_total], paths[:n_total])])
    curves = np.full((n_total, n_ref), np.nan)
    for n in range(2, n_total + 1):
        mask = np.zeros(n_total, bool)
        mask[:n] = True
        curves[n - 1] = windowed_entropy_curve(aligned, cfg.entropy_window_frames, cfg.knn_k,
                                               cfg.position_floor_m, cfg.whiten, mask,
                                               per_demo_mean=cfg.entropy_one_point_per_demo)
    delta_h = entropy_change(curves)
    return ConvergenceCurves(np.arange(1, n_total + 1), delta_m, delta_h)
