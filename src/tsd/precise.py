"""Precise segments: weighted cross-demo entropy valleys on the reference timeline.

Pipeline (paper section 3, "Precise-segment detection"):

1. every demo's positions and velocities are averaged onto the reference
   timeline through its warping path;
2. ``H(t)``: kNN entropy (nats) of all demos' positions in ``[t-w, t+w]``;
3. weighting (the paper's formula is not reproduced in our copy; this is our
   reading of "weights entropy by normalized velocity magnitude and velocity
   variance").  Entropy is in nats and can be negative, so weights are
   *additive* in nats rather than multiplicative::

       H_w(t) = H(t) + rest_penalty * exp(-(v_med(t) / rest_speed)^2)
                     + var_penalty  * var_v(t) / max_t var_v(t)

   ``v_med`` is the median over demos of the aligned speed (m/s), so the rest
   term is ~1 while demos hold still and ~0 once they move faster than a few
   ``rest_speed``: start/end rests, where all demos may sit at the same spot,
   are pushed UP and cannot form valleys.  ``var_v`` is the cross-demo
   variance of the aligned velocity (m^2/s^2, trace of the covariance): a
   precise phase is executed the same way by everyone.
4. valleys: frames below ``median - max(min_depth, mad_factor * 1.4826 MAD)``
   form cores; each core widens to where the curve has climbed back
   ``edge_fraction`` of the way from the core's minimum to the median (full
   width at half depth by default); valleys shorter than ``valley_min_frames``
   are dropped.  The absolute ``min_depth`` in nats keeps tasks without any
   precise phase (a flat-ish curve) from producing valleys.
5. each valley ``[a, b)`` maps to demo frames through the warping path
   (all demo frames matched to a reference index inside it);
6. spatiotemporal expansion: the mapped segment grows frame by frame while
   the demo stays within ``expand_radius_m`` of the positions it visited inside
   the segment (the demo is still "at" the precise spot), at most
   ``expand_max_frames`` per side.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .align import aligned_mean
from .entropy import windowed_entropy_curve


def rest_weight(median_speed_mps: np.ndarray, rest_speed_mps: float) -> np.ndarray:
    """``exp(-(v / rest_speed)^2)`` in [0, 1]: 1 at rest, ~0 when moving."""
    return np.exp(-(np.asarray(median_speed_mps) / rest_speed_mps) ** 2)


def velocity_variance(aligned_velocity: np.ndarray) -> np.ndarray:
    """Cross-demo velocity variance (m^2/s^2) per reference frame: trace of the covariance.

    Parameters
    ----------
    aligned_velocity : ndarray, shape (N, T_ref, 3)
    """
    if aligned_velocity.shape[0] < 2:
        return np.zeros(aligned_velocity.shape[1])
    return aligned_velocity.var(axis=0, ddof=1).sum(axis=1)


def weighted_entropy(entropy_nats: np.ndarray, median_speed_mps: np.ndarray, velocity_var: np.ndarray,
                     rest_speed_mps: float, rest_penalty_nats: float,
                     variance_penalty_nats: float) -> np.ndarray:
    """Weighted entropy curve ``H_w`` (nats); see the module docstring for the formula."""
    vmax = float(np.max(velocity_var)) if velocity_var.size else 0.0
    var_norm = velocity_var / vmax if vmax > 0 else np.zeros_like(velocity_var)
    return (entropy_nats + rest_penalty_nats * rest_weight(median_speed_mps, rest_speed_mps)
            + variance_penalty_nats * var_norm)


def _runs(mask: np.ndarray) -> np.ndarray:
    """Half-open [start, stop) runs of True in a 1-D bool array, shape (K, 2)."""
    padded = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return edges.reshape(-1, 2)


def detect_valleys(curve: np.ndarray, *, min_depth_nats: float, mad_factor: float,
                   edge_fraction: float, min_frames: int):
    """Adaptive low-entropy valleys of a curve.

    Returns
    -------
    bounds : ndarray of int, shape (K, 2)
        Half-open ``[start, stop)`` reference-frame bounds of each valley.
    minima : ndarray of int, shape (K,)
        Index of the lowest point of each valley.
    threshold : float
        Core threshold (nats) that valley cores lie below.
    """
    finite = np.isfinite(curve)
    if not finite.any():
        return np.zeros((0, 2), int), np.zeros(0, int), float("nan")
    values = curve[finite]
    median = float(np.median(values))
    robust_sd = 1.4826 * float(np.median(np.abs(values - median)))
    threshold = median - max(min_depth_nats, mad_factor * robust_sd)
    filled = np.where(finite, curve, np.inf)
    bounds, minima = [], []
    for start, stop in _runs(filled < threshold):
        low = start + int(np.argmin(filled[start:stop]))
        edge = filled[low] + edge_fraction * (median - filled[low])
        a, b = start, stop
        while a > 0 and filled[a - 1] < edge:
            a -= 1
        while b < len(curve) and filled[b] < edge:
            b += 1
        if bounds and a <= bounds[-1][1]:  # two cores in one widened valley: merge
            prev_a, _ = bounds[-1]
            bounds[-1] = (prev_a, max(b, bounds[-1][1]))
            if filled[low] < filled[minima[-1]]:
                minima[-1] = low
            continue
        bounds.append((a, b))
        minima.append(low)
    keep = [i for i, (a, b) in enumerate(bounds) if b - a >= min_frames]
    return (np.array([bounds[i] for i in keep], int).reshape(-1, 2),
            np.array([minima[i] for i in keep], int), threshold)


def map_valley_to_demo(bounds: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Demo-frame bounds [start, stop) of each reference valley via a warping path (ref, demo) pairs."""
    out = np.zeros((len(bounds), 2), int)
    for v, (a, b) in enumerate(bounds):
        inside = (path[:, 0] >= a) & (path[:, 0] < b)
        frames = path[inside, 1]
        out[v] = (frames.min(), frames.max() + 1)
    return out


def expand_segment(positions: np.ndarray, start: int, stop: int, radius_m: float, max_frames: int):
    """Grow ``[start, stop)`` while the demo stays within ``radius_m`` of the segment's positions."""
    tree = cKDTree(positions[start:stop])
    a, b = start, stop
    while a > 0 and start - a < max_frames and tree.query(positions[a - 1])[0] <= radius_m:
        a -= 1
    while b < len(positions) and b - stop < max_frames and tree.query(positions[b])[0] <= radius_m:
        b += 1
    return a, b


def segments_to_mask(segments: np.ndarray, length: int) -> np.ndarray:
    """Bool mask of length ``length`` that is True on every [start, stop) segment."""
    mask = np.zeros(length, bool)
    for a, b in segments:
        mask[a:b] = True
    return mask


def entropy_on_reference(positions, velocities, paths, n_ref: int, config, demo_mask=None):
    """Raw entropy, weighted entropy, rest weight and velocity variance on the reference timeline.

    Returns
    -------
    raw, weighted, rest, var : ndarray, shape (T_ref,)
        Entropy (nats), weighted entropy (nats), rest weight (1), velocity
        variance (m^2/s^2).
    aligned : ndarray, shape (N, T_ref, 3)
        Aligned positions (m).
    """
    aligned = np.stack([aligned_mean(p, wp, n_ref) for p, wp in zip(positions, paths)])
    aligned_vel = np.stack([aligned_mean(v, wp, n_ref) for v, wp in zip(velocities, paths)])
    if demo_mask is not None:
        aligned_vel = aligned_vel[np.asarray(demo_mask, bool)]
    raw = windowed_entropy_curve(aligned, config.entropy_window_frames, config.knn_k,
                                 config.position_floor_m, config.whiten, demo_mask)
    median_speed = np.median(np.linalg.norm(aligned_vel, axis=2), axis=0)
    var = velocity_variance(aligned_vel)
    rest = rest_weight(median_speed, config.rest_speed_mps)
    weighted = weighted_entropy(raw, median_speed, var, config.rest_speed_mps,
                                config.rest_penalty_nats, config.velocity_variance_penalty_nats)
    return raw, weighted, rest, var, aligned


def precise_segments(positions, paths, valley_bounds, config):
    """Per-demo precise segments (list of (K_i, 2) [start, stop) arrays) from reference valleys."""
    out = []
    for p, wp in zip(positions, paths):
        mapped = map_valley_to_demo(valley_bounds, wp)
        grown = [expand_segment(p, a, b, config.expand_radius_m, config.expand_max_frames) for a, b in mapped]
        out.append(_merge(np.array(grown, int).reshape(-1, 2)))
    return out


def _merge(segments: np.ndarray) -> np.ndarray:
    if len(segments) == 0:
        return segments
    segments = segments[np.argsort(segments[:, 0])]
    merged = [list(segments[0])]
    for a, b in segments[1:]:
        if a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return np.array(merged, int)
