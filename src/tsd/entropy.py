"""Kozachenko-Leonenko k-nearest-neighbour differential entropy (nats).

For M points in d dimensions with ``rho_i`` the distance from point i to its
k-th nearest other point,

    H = psi(M) - psi(k) + log(V_d) + (d / M) * sum_i log(rho_i),

with ``V_d = pi^(d/2) / Gamma(d/2 + 1)`` the unit-ball volume (Kozachenko &
Leonenko 1987).  Two guards matter for robot data:

* zero distances: a robot holding still repeats a position exactly; distances
  are floored at ``floor_m`` metres (in whitened coordinates the floor is
  rescaled so that the kNN *ball volume* is floored at that of an
  ``floor_m``-ball in metres);
* shape bias: at small M the estimator is biased for strongly anisotropic
  (flat, line-like) clouds.  Whitening the cloud with its covariance
  ``C + floor_m^2 I`` and adding back ``0.5 * logdet`` of that covariance
  removes the shape bias but keeps the entropy a measure of spread, because
  ``H(X) = H(L^-1 X) + log|det L|`` exactly for ``C = L L^T``.

The per-step loop over the reference timeline is compiled with numba and
runs steps in parallel (``prange``; each step is independent, so results do
not depend on the thread count).  The
neighbour search is an exact sort-and-sweep along the first whitened axis,
which for a few hundred to a few thousand points in 3-D is faster than
building a cKDTree per step (and exact: tests compare it with cKDTree).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import digamma, gammaln

try:
    from numba import njit, prange
except ImportError as exc:  # pragma: no cover
    raise ImportError("tsd.entropy needs numba for its compiled kNN kernel (pip install numba)") from exc


def log_unit_ball_volume(d: int) -> float:
    """log of the volume of the unit ball in ``d`` dimensions."""
    return 0.5 * d * math.log(math.pi) - float(gammaln(0.5 * d + 1.0))


def gaussian_entropy(cov: np.ndarray) -> float:
    """Closed-form entropy (nats) of a Gaussian: ``0.5 * log((2 pi e)^d det cov)``."""
    cov = np.atleast_2d(cov)
    d = cov.shape[0]
    sign, logdet = np.linalg.slogdet(cov)
    return 0.5 * (d * math.log(2 * math.pi * math.e) + logdet)


@njit(cache=True)
def _kth_neighbour_sq(z, k):
    """Squared distance from each row of ``z`` to its k-th nearest other row (exact)."""
    n, d = z.shape
    order = np.argsort(z[:, 0])
    zs = z[order]
    out = np.empty(n)
    best = np.empty(k)
    for s in range(n):
        for b in range(k):
            best[b] = np.inf
        x0 = zs[s, 0]
        for direction in (-1, 1):
            t = s + direction
            while 0 <= t < n:
                dx = zs[t, 0] - x0
                dx2 = dx * dx
                if dx2 >= best[k - 1]:
                    break
                dist = dx2
                for c in range(1, d):
                    diff = zs[t, c] - zs[s, c]
                    dist += diff * diff
                if dist < best[k - 1]:
                    # insertion into the sorted list of the k best
                    pos = k - 1
                    while pos > 0 and best[pos - 1] > dist:
                        best[pos] = best[pos - 1]
                        pos -= 1
                    best[pos] = dist
                t += direction
        out[order[s]] = best[k - 1]
    return out


@njit(cache=True)
def _cholesky_logdet(cov):
    """Lower Cholesky factor and log-determinant of a small SPD matrix."""
    d = cov.shape[0]
    low = np.zeros((d, d))
    for i in range(d):
        for j in range(i + 1):
            s = cov[i, j]
            for p in range(j):
                s -= low[i, p] * low[j, p]
            if i == j:
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    logdet = 0.0
    for i in range(d):
        logdet += 2.0 * math.log(low[i, i])
    return low, logdet


@njit(cache=True)
def _entropy_of_cloud(x, k, floor_m, whiten, log_vd, psi_m_minus_psi_k):
    n, d = x.shape
    if whiten:
        mean = np.zeros(d)
        for i in range(n):
            for c in range(d):
                mean[c] += x[i, c]
        for c in range(d):
            mean[c] /= n
        cov = np.zeros((d, d))
        for i in range(n):
            for a in range(d):
                da = x[i, a] - mean[a]
                for b in range(a + 1):
                    cov[a, b] += da * (x[i, b] - mean[b])
        for a in range(d):
            for b in range(a + 1):
                cov[a, b] /= n - 1
                cov[b, a] = cov[a, b]
            cov[a, a] += floor_m * floor_m
        low, logdet = _cholesky_logdet(cov)
        z = np.empty((n, d))
        for i in range(n):  # forward substitution: z = L^-1 (x - mean)
            for a in range(d):
                s = x[i, a] - mean[a]
                for b in range(a):
                    s -= low[a, b] * z[i, b]
                z[i, a] = s / low[a, a]
        # floor the kNN ball volume at that of a floor_m-ball in metres
        floor = floor_m / math.exp(logdet / (2.0 * d))
    else:
        z = x
        logdet = 0.0
        floor = floor_m
    rho2 = _kth_neighbour_sq(z, k)
    floor2 = floor * floor
    acc = 0.0
    for i in range(n):
        acc += 0.5 * math.log(max(rho2[i], floor2))
    return psi_m_minus_psi_k + log_vd + d * acc / n + 0.5 * logdet


def knn_entropy(points: np.ndarray, k: int = 4, floor_m: float = 1e-4, whiten: bool = True) -> float:
    """Kozachenko-Leonenko entropy (nats) of one point cloud.

    Parameters
    ----------
    points : ndarray, shape (M, d)
        Samples, in metres for positions.
    k : int
        Neighbour order; needs ``M > k``.
    floor_m : float
        Distance floor (same unit as ``points``) guarding repeated points.
    whiten : bool
        Whiten with the (floor-regularised) covariance and add back
        ``0.5 * logdet``; see the module docstring.

    Returns
    -------
    float
        Differential entropy estimate in nats.
    """
    x = np.ascontiguousarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] <= k:
        raise ValueError(f"knn_entropy needs an (M, d) array with M > k={k}, got shape {x.shape}")
    m, d = x.shape
    return float(_entropy_of_cloud(x, int(k), float(floor_m), bool(whiten),
                                   log_unit_ball_volume(d), float(digamma(m) - digamma(k))))


@njit(cache=True, parallel=True)
def _entropy_curve_kernel(aligned, valid, half_window, k, floor_m, whiten, log_vd, psi, per_demo_mean):
    n_demos, n_ref, d = aligned.shape
    out = np.empty(n_ref)
    for t in prange(n_ref):  # reference steps are independent
        lo = max(0, t - half_window)
        hi = min(n_ref - 1, t + half_window)
        width = hi - lo + 1
        buf = np.empty((n_demos if per_demo_mean else n_demos * width, d))
        m = 0
        for i in range(n_demos):
            if not valid[i]:
                continue
            if per_demo_mean:
                for c in range(d):
                    s = 0.0
                    for u in range(lo, hi + 1):
                        s += aligned[i, u, c]
                    buf[m, c] = s / width
                m += 1
            else:
                for u in range(lo, hi + 1):
                    for c in range(d):
                        buf[m, c] = aligned[i, u, c]
                    m += 1
        if m < 2:
            out[t] = np.nan
            continue
        k_eff = min(k, m - 1)
        out[t] = _entropy_of_cloud(buf[:m], k_eff, floor_m, whiten, log_vd, psi[m] - psi[k_eff])
    return out


def windowed_entropy_curve(aligned: np.ndarray, half_window: int, k: int = 4, floor_m: float = 1e-4,
                           whiten: bool = True, demo_mask: np.ndarray | None = None,
                           per_demo_mean: bool = True) -> np.ndarray:
    """Cross-demo entropy (nats) at each reference time of the demos' aligned positions in ``[t-w, t+w]``.

    Parameters
    ----------
    aligned : ndarray, shape (N, T_ref, d)
        Each demo's position (m) on the reference timeline (see
        :func:`tsd.align.aligned_mean`).
    half_window : int
        ``w`` in reference frames; the window is truncated at the ends.
    k, floor_m, whiten
        See :func:`knn_entropy`.  With ``M`` points in a window the
        neighbour order is ``min(k, M - 1)`` (the digamma terms use the order
        actually used, so the estimate stays consistent for few demos).
    demo_mask : ndarray of bool, shape (N,), optional
        Use only these demos (the convergence study adds demos one by one).
    per_demo_mean : bool
        True (default): each demo contributes ONE point per reference time,
        the mean of its aligned positions over the window, so ``M = N``.
        False: every aligned position in the window is a point (``M = N (2w+1)``).
        Why one point per demo: with pooled frames, a demo that holds still
        contributes ``2w+1`` near-identical points that are each other's k
        nearest neighbours, so the estimate measures *within-demo stillness*
        (a 1 mm "cloud" while the gripper closes) instead of the spread
        *across* demos that precise manipulation is defined by.  With one
        point per demo, a pause and a slow approach through the same spots
        give the same entropy, and a moving-but-shared path is not penalised.

    Returns
    -------
    ndarray, shape (T_ref,)
        Entropy in nats; NaN where the window holds fewer than 2 points.
    """
    aligned = np.ascontiguousarray(aligned, dtype=np.float64)
    n_demos = aligned.shape[0]
    valid = np.ones(n_demos, dtype=np.bool_) if demo_mask is None else np.asarray(demo_mask, dtype=np.bool_)
    m_max = n_demos * (1 if per_demo_mean else 2 * half_window + 1)
    psi = np.zeros(m_max + 1)
    if m_max >= 1:
        psi[1:] = digamma(np.arange(1, m_max + 1))
    return _entropy_curve_kernel(aligned, valid, int(half_window), int(k), float(floor_m), bool(whiten),
                                 log_unit_ball_volume(aligned.shape[2]), psi, bool(per_demo_mean))
