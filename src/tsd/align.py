"""Dynamic Time Warping of demonstrations onto a reference timeline.

The local distance between frame ``i`` of ``x`` and frame ``j`` of ``y`` is the
Euclidean position distance (metres) plus, optionally,
``orientation_weight * angle(q_i, q_j)`` where ``angle = 2 acos(|<q_i, q_j>|)``
(radians; the absolute value makes q and -q, the same rotation, cost 0).
The cumulative cost is ``D(i, j) = d(i, j) + min(D(i-1, j-1), D(i-1, j), D(i, j-1))``.

Sakoe-Chiba band for unequal lengths: row ``i`` of ``x`` (length n) may only
match columns ``j`` with ``|j - c_i| <= R`` where ``c_i = round(i (m-1)/(n-1))``
is the rescaled diagonal and ``R = |n - m| + ceil(band_fraction * max(n, m))``.
The band therefore always holds both corners and a connected path.

The kernel is compiled with numba; there is deliberately no pure Python
fallback (it would be ~1000x slower and silently make a 200-demo run take
minutes).
"""

from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
except ImportError as exc:  # pragma: no cover - exercised only on broken installs
    raise ImportError(
        "tsd.align needs numba for its compiled DTW kernel (pip install numba); "
        "there is intentionally no pure-Python fallback"
    ) from exc


def band_radius(n: int, m: int, band_fraction: float) -> int:
    """Sakoe-Chiba radius (frames) for sequences of lengths ``n`` and ``m``.

    ``R = |n - m| + ceil(band_fraction * max(n, m))``, at least 1.
    """
    return max(1, abs(n - m) + int(math.ceil(band_fraction * max(n, m))))


@njit(cache=True)
def _band_bounds(n, m, radius):
    """Per-row [lo, hi] column limits of the band around the rescaled diagonal."""
    lo = np.empty(n, dtype=np.int64)
    hi = np.empty(n, dtype=np.int64)
    for i in range(n):
        centre = int(np.floor(i * (m - 1) / (n - 1) + 0.5)) if n > 1 else 0
        lo[i] = max(0, centre - radius)
        hi[i] = min(m - 1, centre + radius)
    return lo, hi


@njit(cache=True)
def _local_cost_row(x, y, qx, qy, ori_weight, i, lo, hi, out):
    dim = x.shape[1]
    for j in range(lo, hi + 1):
        s = 0.0
        for c in range(dim):
            diff = x[i, c] - y[j, c]
            s += diff * diff
        out[j - lo] = math.sqrt(s)
    if ori_weight > 0.0:
        for j in range(lo, hi + 1):
            dot = abs(qx[i, 0] * qy[j, 0] + qx[i, 1] * qy[j, 1] + qx[i, 2] * qy[j, 2] + qx[i, 3] * qy[j, 3])
            out[j - lo] += ori_weight * 2.0 * math.acos(min(dot, 1.0))


@njit(cache=True)
def _dtw_kernel(x, y, qx, qy, ori_weight, radius, want_path):
    """Banded DTW.  Returns (cost, path) with path an (L, 2) int64 array of (i, j).

    Row ``i`` of ``acc`` stores columns ``lo[i]-1 .. hi[i]`` at offsets
    ``0 .. hi[i]-lo[i]+1``; offset 0 and everything never written stay +inf,
    so the recurrence reads out-of-band neighbours as inf without branches.
    """
    n = x.shape[0]
    m = y.shape[0]
    lo, hi = _band_bounds(n, m, radius)
    width = 1
    for i in range(n):
        w = hi[i] - lo[i] + 2
        if i > 0:
            w = max(w, hi[i] - lo[i - 1] + 2)
        width = max(width, w)
    inf = np.inf
    acc = np.full((n, width), inf)
    local = np.empty(width)
    for i in range(n):
        li = lo[i]
        _local_cost_row(x, y, qx, qy, ori_weight, i, li, hi[i], local)
        if i == 0:
            run = 0.0
            for j in range(li, hi[i] + 1):
                run += local[j - li]
                acc[0, j - li + 1] = run
            continue
        pl = lo[i - 1]
        left = inf
        for j in range(li, hi[i] + 1):
            up = acc[i - 1, j - pl + 1]
            diag = acc[i - 1, j - pl]
            best = left
            if up < best:
                best = up
            if diag < best:
                best = diag
            left = local[j - li] + best
            acc[i, j - li + 1] = left
    cost = acc[n - 1, m - 1 - lo[n - 1] + 1]
    if not want_path:
        return cost, np.empty((0, 2), dtype=np.int64)
    path = np.empty((n + m, 2), dtype=np.int64)
    i = n - 1
    j = m - 1
    k = 0
    path[0, 0] = i
    path[0, 1] = j
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            pl = lo[i - 1]
            diag = acc[i - 1, j - pl] if j - pl < width else inf
            up = acc[i - 1, j - pl + 1] if j - pl + 1 < width else inf
            left = acc[i, j - lo[i]]
            # Prefer the diagonal on ties so equal sequences give the identity path.
            if diag <= up and diag <= left:
                i -= 1
                j -= 1
            elif up <= left:
                i -= 1
            else:
                j -= 1
        k += 1
        path[k, 0] = i
        path[k, 1] = j
    out = np.empty((k + 1, 2), dtype=np.int64)
    for r in range(k + 1):
        out[r, 0] = path[k - r, 0]
        out[r, 1] = path[k - r, 1]
    return cost, out


_EMPTY_Q = np.zeros((1, 4))


def dtw(x: np.ndarray, y: np.ndarray, *, band_fraction: float | None = 0.15,
        qx: np.ndarray | None = None, qy: np.ndarray | None = None,
        orientation_weight_m_per_rad: float = 0.0, path: bool = True):
    """Banded DTW between two trajectories.

    Parameters
    ----------
    x, y : ndarray, shape (n, d) and (m, d)
        Positions in metres (any ``d``; TSD uses 3).
    band_fraction : float or None
        Sakoe-Chiba slack as a fraction of ``max(n, m)``, see :func:`band_radius`.
        None means no band (full O(n m) DTW).
    qx, qy : ndarray, shape (n, 4) and (m, 4), optional
        Unit quaternions (x, y, z, w); used only if ``orientation_weight_m_per_rad > 0``.
    orientation_weight_m_per_rad : float
        Metres of cost per radian of rotation between matched frames.
    path : bool
        Also return the warping path.

    Returns
    -------
    cost : float
        Cumulative cost of the optimal path (metres, plus weighted radians).
    warping_path : ndarray of int, shape (L, 2)
        Matched index pairs ``(i, j)`` from (0, 0) to (n-1, m-1); only if ``path``.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    n, m = len(x), len(y)
    radius = max(n, m) if band_fraction is None else band_radius(n, m, band_fraction)
    use_ori = orientation_weight_m_per_rad > 0
    if use_ori and (qx is None or qy is None):
        raise ValueError("orientation_weight_m_per_rad > 0 needs both qx and qy")
    qxa = np.ascontiguousarray(qx, dtype=np.float64) if use_ori else _EMPTY_Q
    qya = np.ascontiguousarray(qy, dtype=np.float64) if use_ori else _EMPTY_Q
    cost, wp = _dtw_kernel(x, y, qxa, qya, float(orientation_weight_m_per_rad), int(radius), bool(path))
    return (float(cost), wp) if path else float(cost)


def resample_uniform(x: np.ndarray, n_frames: int) -> np.ndarray:
    """Linearly resample a (T, d) trajectory to ``n_frames`` over normalised time."""
    t_old = np.linspace(0.0, 1.0, len(x))
    t_new = np.linspace(0.0, 1.0, n_frames)
    return np.stack([np.interp(t_new, t_old, x[:, c]) for c in range(x.shape[1])], axis=1)


def select_reference(positions, *, downsample_frames: int = 40, max_candidates: int = 32,
                     band_fraction: float = 0.25, orientations=None,
                     orientation_weight_m_per_rad: float = 0.0) -> tuple[int, np.ndarray]:
    """Approximate DTW medoid: the candidate demo with least summed DTW cost to all demos.

    Why approximate: the exact medoid needs N(N-1)/2 full-resolution DTWs
    (about 20 000 for 200 demos).  Instead every demo is resampled to
    ``downsample_frames`` frames and only ``max_candidates`` evenly spaced demos
    are candidates; each candidate is scored against *all* demos.  The medoid
    only needs to be central, and coarse DTW ranks centrality reliably.

    Returns
    -------
    index : int
        Index of the chosen reference demo.
    scores : ndarray, shape (n_candidates,)
        Summed downsampled DTW cost of each candidate (m), aligned with
        ``candidates = np.linspace(0, N-1, n_candidates).round()``.
    """
    n_demos = len(positions)
    if n_demos == 1:
        return 0, np.zeros(1)
    small = [resample_uniform(np.asarray(p, float), downsample_frames) for p in positions]
    small_q = None
    if orientations is not None and orientation_weight_m_per_rad > 0:
        small_q = [resample_uniform(np.asarray(q, float), downsample_frames) for q in orientations]
        small_q = [q / np.linalg.norm(q, axis=1, keepdims=True) for q in small_q]
    n_cand = min(n_demos, max_candidates)
    candidates = np.unique(np.round(np.linspace(0, n_demos - 1, n_cand)).astype(int))
    use_q = small_q is not None
    stack = np.ascontiguousarray(np.stack(small), dtype=np.float64)
    stack_q = np.ascontiguousarray(np.stack(small_q), dtype=np.float64) if use_q else np.zeros((1, 1, 4))
    radius = band_radius(downsample_frames, downsample_frames, band_fraction)
    scores = _summed_dtw_costs(stack, stack_q, use_q, candidates.astype(np.int64),
                               float(orientation_weight_m_per_rad) if use_q else 0.0, int(radius))
    return int(candidates[int(np.argmin(scores))]), scores


@njit(cache=True)
def _summed_dtw_costs(stack, stack_q, use_q, candidates, ori_weight, radius):
    """Summed DTW cost (no path) of each candidate against every other demo of ``stack`` (N, T, d).

    One compiled loop instead of N x candidates Python calls of :func:`dtw`
    (the same kernel, the same order of summation).
    """
    scores = np.zeros(len(candidates))
    empty = np.zeros((1, 4))
    for a in range(len(candidates)):
        c = candidates[a]
        total = 0.0
        for b in range(stack.shape[0]):
            if b == c:
                continue
            if use_q:
                cost, _ = _dtw_kernel(stack[c], stack[b], stack_q[c], stack_q[b], ori_weight, radius, False)
            else:
                cost, _ = _dtw_kernel(stack[c], stack[b], empty, empty, 0.0, radius, False)
            total += cost
        scores[a] = total
    return scores


def align_to_reference(positions, reference_index: int, *, band_fraction: float = 0.15,
                       orientations=None, orientation_weight_m_per_rad: float = 0.0):
    """DTW every demo to the reference demo.

    Returns
    -------
    paths : list of ndarray, shape (L_i, 2), int
        Pairs ``(reference_index, demo_index)`` for each demo (the reference's
        own path is the identity).
    costs : ndarray, shape (N,)
        DTW cost of each demo against the reference (m).
    """
    ref = positions[reference_index]
    qref = None if orientations is None else orientations[reference_index]
    paths, costs = [], np.zeros(len(positions))
    for i, demo in enumerate(positions):
        if i == reference_index:
            idx = np.arange(len(ref))
            paths.append(np.stack([idx, idx], axis=1).astype(np.int64))
            continue
        costs[i], wp = dtw(ref, demo, band_fraction=band_fraction,
                           qx=qref, qy=None if orientations is None else orientations[i],
                           orientation_weight_m_per_rad=orientation_weight_m_per_rad)
        paths.append(wp)
    return paths, costs


def aligned_mean(values: np.ndarray, path: np.ndarray, n_ref: int) -> np.ndarray:
    """Average of a demo's per-frame ``values`` (T_i, d) over the frames matched to each reference index.

    Returns an (n_ref, d) array: one value per reference frame, so a demo that
    lingers (many frames on one reference index) still counts once.
    """
    ref_idx = path[:, 0]
    d = values.shape[1]
    counts = np.bincount(ref_idx, minlength=n_ref).astype(float)
    # one bincount over (reference frame, column) bins; each bin sums in path order, as per column
    bins = (ref_idx[:, None] * d + np.arange(d)).ravel()
    sums = np.bincount(bins, weights=np.asarray(values, float)[path[:, 1]].ravel(), minlength=n_ref * d)
    return sums.reshape(n_ref, d) / counts[:, None]
