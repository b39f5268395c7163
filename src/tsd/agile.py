"""Agile segments: geometric key points (RDP + tortuosity) that coincide with centripetal-acceleration peaks.

Per demo (paper section 3, "Agile-segment detection"):

1. kinematics from Savitzky-Golay derivatives (smoothing and differentiation
   in one least-squares fit, so noise is not amplified twice): velocity
   ``v`` (m/s), acceleration ``a`` (m/s^2), speed ``|v|``, curvature
   ``kappa = |v x a| / |v|^3`` (1/m) and centripetal acceleration
   ``v^2 kappa = |v x a| / |v|`` (m/s^2).  At pause points (speed below
   ``pause_speed_mps``) curvature is undefined and both are set to 0;
2. pause points are removed and the remaining path is simplified with
   Ramer-Douglas-Peucker (distance to the *segment*, iterative);
3. tortuosity of each key point = path length over the ``tortuosity_span_segments``
   simplified segments on each side / the chord of that span; key points with tortuosity at least
   ``tortuosity_threshold`` are geometric key points (they "vote");
4. peaks of ``v^2 kappa`` (its first and last ``window // 2`` frames, where
   the Savitzky-Golay fit is one-sided, clipped to the nearest centred value:
   :func:`clip_edge_frames`) with an adaptive height ``max(floor,
   median + c * 1.4826 MAD)`` (scipy.signal.find_peaks); each peak's interval
   is its width at ``peak_rel_height`` of the prominence;
5. a peak interval containing a geometric key point (within
   ``keypoint_tolerance_frames``) is agile.

So a curve taken slowly (key points, no peak) and a fast straight move (speed,
no curvature, no key point) are both not agile.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.signal import find_peaks, peak_widths

try:
    from numba import njit
except ImportError as exc:  # pragma: no cover
    raise ImportError("tsd.agile needs numba for its compiled RDP kernel (pip install numba)") from exc


def kinematics(positions: np.ndarray, hz: float, window: int = 9, polyorder: int = 3,
               pause_speed_mps: float = 0.02):
    """Smoothed velocity, acceleration, speed, curvature and centripetal acceleration.

    Parameters
    ----------
    positions : ndarray, shape (T, 3)
        Positions in metres, sampled at ``hz``.
    hz : float
        Sampling rate (Hz).
    window, polyorder : int
        Savitzky-Golay window (frames, odd, <= T) and polynomial order.
    pause_speed_mps : float
        Below this speed (m/s) curvature and centripetal acceleration are 0.

    Returns
    -------
    dict with ``velocity`` (T, 3) m/s, ``acceleration`` (T, 3) m/s^2,
    ``speed`` (T,) m/s, ``curvature`` (T,) 1/m, ``centripetal`` (T,) m/s^2.
    """
    dt = 1.0 / hz
    vel, acc = savgol_derivatives(positions, window, polyorder, (1, 2), dt)
    speed = np.linalg.norm(vel, axis=1)
    # |v x a| written out: np.cross costs more than the products for (T, 3) arrays
    cx = vel[:, 1] * acc[:, 2] - vel[:, 2] * acc[:, 1]
    cy = vel[:, 2] * acc[:, 0] - vel[:, 0] * acc[:, 2]
    cz = vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]
    cross = np.sqrt(cx * cx + cy * cy + cz * cz)
    moving = speed >= pause_speed_mps
    safe = np.where(moving, speed, 1.0)
    centripetal = np.where(moving, cross / safe, 0.0)
    curvature = np.where(moving, cross / safe ** 3, 0.0)
    return {"velocity": vel, "acceleration": acc, "speed": speed,
            "curvature": curvature, "centripetal": centripetal}


@lru_cache(maxsize=32)
def _savgol_operator(window: int, polyorder: int, deriv: int) -> np.ndarray:
    """(window, window) matrix: row s maps a window of samples to the fitted polynomial's
    ``deriv``-th derivative (per sample^deriv) at window position s."""
    from scipy.signal import savgol_coeffs

    return np.stack([savgol_coeffs(window, polyorder, deriv=deriv, pos=s, use="dot") for s in range(window)])


def savgol_derivative(y: np.ndarray, window: int, polyorder: int, deriv: int, delta: float) -> np.ndarray:
    """Savitzky-Golay derivative along axis 0 with polynomial-fit edges.

    Same result as ``scipy.signal.savgol_filter(y, window, polyorder, deriv,
    delta, axis=0, mode="interp")`` (tested), but the edge fits reuse one
    cached operator instead of a least-squares solve per call, which made
    scipy's version the slowest step of :func:`tsd.detect` (T, d) -> (T, d).
    """
    return savgol_derivatives(y, window, polyorder, (deriv,), delta)[0]


def savgol_derivatives(y: np.ndarray, window: int, polyorder: int, derivs, delta: float) -> list:
    """:func:`savgol_derivative` for several derivative orders, sharing one window view of ``y``."""
    half = window // 2
    n = len(y)
    windows = np.lib.stride_tricks.sliding_window_view(y, window, axis=0)  # (n-w+1, d, w)
    outs = []
    for deriv in derivs:
        op = _savgol_operator(int(window), int(polyorder), int(deriv)) / delta ** deriv
        out = np.empty_like(y, dtype=float)
        out[half:n - half] = windows @ op[half]
        out[:half] = op[:half] @ y[:window]
        out[n - half:] = op[half + 1:] @ y[n - window:]
        outs.append(out)
    return outs


@njit(cache=True)
def _segment_distance(p, a, b):
    """Distance from point p to the segment [a, b] (not the infinite line)."""
    d = p.shape[0]
    ab2 = 0.0
    t = 0.0
    for c in range(d):
        ab = b[c] - a[c]
        ab2 += ab * ab
        t += (p[c] - a[c]) * ab
    if ab2 > 0.0:
        t = min(1.0, max(0.0, t / ab2))
    else:
        t = 0.0
    s = 0.0
    for c in range(d):
        diff = p[c] - (a[c] + t * (b[c] - a[c]))
        s += diff * diff
    return math.sqrt(s)


@njit(cache=True)
def _rdp_kernel(points, epsilon):
    n = points.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    stack = np.empty((n, 2), dtype=np.int64)  # explicit stack: no recursion limit
    top = 0
    stack[0, 0] = 0
    stack[0, 1] = n - 1
    top = 1
    while top > 0:
        top -= 1
        first = stack[top, 0]
        last = stack[top, 1]
        best = -1.0
        best_idx = -1
        for i in range(first + 1, last):
            dist = _segment_distance(points[i], points[first], points[last])
            if dist > best:
                best = dist
                best_idx = i
        if best > epsilon:
            keep[best_idx] = True
            stack[top, 0] = first
            stack[top, 1] = best_idx
            top += 1
            stack[top, 0] = best_idx
            stack[top, 1] = last
            top += 1
    return np.flatnonzero(keep)


def rdp(points: np.ndarray, epsilon_m: float) -> np.ndarray:
    """Ramer-Douglas-Peucker simplification; returns the kept indices (sorted, ends included).

    Parameters
    ----------
    points : ndarray, shape (T, d)
        Polyline vertices (m).
    epsilon_m : float
        Maximum distance (m) of a dropped vertex from its simplified *segment*.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    if len(points) <= 2:
        return np.arange(len(points))
    return _rdp_kernel(points, float(epsilon_m))


def keypoint_tortuosity(positions: np.ndarray, keypoints: np.ndarray, span: int = 2) -> np.ndarray:
    """Tortuosity (1) at each key point over the ``span`` simplified segments on each side.

    ``tortuosity_j = path length from key point j-span to j+span / chord`` (indices
    clipped at the ends).  Returns an array aligned with ``keypoints``; a
    chord of zero length (the path returns to where it was) gives +inf.
    """
    keypoints = np.asarray(keypoints, int)
    tort = np.ones(len(keypoints))
    if len(keypoints) == 0:
        return tort
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
    j = np.arange(len(keypoints))
    a = keypoints[np.maximum(0, j - span)]
    b = keypoints[np.minimum(len(keypoints) - 1, j + span)]
    chord = np.linalg.norm(positions[b] - positions[a], axis=1)
    length = cum[b] - cum[a]
    distinct = a != b
    with np.errstate(divide="ignore", invalid="ignore"):
        tort[distinct] = np.where(chord[distinct] > 0, length[distinct] / chord[distinct], np.inf)
    return tort


def _median(x: np.ndarray) -> float:
    """``np.median`` of a 1-D float array (the same value), without its overhead."""
    n = len(x)
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2)


def adaptive_peaks(signal: np.ndarray, floor: float, mad_factor: float, rel_height: float):
    """Peaks of ``signal`` above ``max(floor, median + mad_factor * 1.4826 MAD)``.

    Returns
    -------
    peaks : ndarray of int
    intervals : ndarray of int, shape (K, 2)
        Half-open [start, stop) width of each peak at ``rel_height`` of its prominence.
    height : float
        The adaptive height used.
    """
    median = _median(signal)
    height = max(floor, median + mad_factor * 1.4826 * _median(np.abs(signal - median)))
    # Prominence is asked to be half the height so that two close humps of one
    # manoeuvre do not both count, and flat noise on a plateau never does.
    peaks, _ = find_peaks(signal, height=height, prominence=0.5 * height)
    if len(peaks) == 0:
        return peaks, np.zeros((0, 2), int), height
    _, _, left, right = peak_widths(signal, peaks, rel_height=rel_height)
    intervals = np.stack([np.floor(left).astype(int), np.ceil(right).astype(int) + 1], axis=1)
    intervals = np.clip(intervals, 0, len(signal))
    return peaks, intervals, height


def clip_edge_frames(signal: np.ndarray, half_window: int) -> np.ndarray:
    """Clip the first and last ``half_window`` frames to the nearest centred estimate.

    Savitzky-Golay derivatives at the first and last ``window // 2`` frames
    come from a one-sided polynomial fit evaluated off its centre (an
    extrapolation); its second derivative there amplifies noise many times
    and makes ``v^2 kappa`` spike at the very first and last frames of a
    demo.  Those frames are therefore not allowed to exceed the value at the
    first / last frame with a centred window: a real fast turn that reaches
    the end of a demo still shows at full height there, but the one-sided fit
    can no longer create a peak of its own.
    """
    out = np.array(signal, dtype=float, copy=True)
    n = len(out)
    h = int(half_window)
    if h <= 0 or n <= 2 * h:
        return out
    out[:h] = np.minimum(out[:h], out[h])
    out[n - h:] = np.minimum(out[n - h:], out[n - h - 1])
    return out


def agile_for_demo(positions: np.ndarray, hz: float, config):
    """Agile analysis of one demo.

    Returns
    -------
    dict with the :func:`kinematics` entries plus ``keypoints`` (RDP kept
    indices, pause points excluded), ``tortuosity`` (per key point),
    ``geometric_keypoints``, ``peaks``, ``peak_intervals``, ``peak_height``
    (m/s^2), ``segments`` ((K, 2) [start, stop) agile intervals) and ``mask``.
    """
    kin = kinematics(positions, hz, config.smoothing_window_frames, config.smoothing_polyorder,
                     config.pause_speed_mps)
    moving_idx = np.flatnonzero(kin["speed"] >= config.pause_speed_mps)
    if len(moving_idx) >= 2:
        keypoints = moving_idx[rdp(positions[moving_idx], config.rdp_epsilon_m)]
    else:
        keypoints = moving_idx
    tort = keypoint_tortuosity(positions, keypoints, config.tortuosity_span_segments)
    geometric = keypoints[tort >= config.tortuosity_threshold]
    kin["centripetal"] = clip_edge_frames(kin["centripetal"], config.smoothing_window_frames // 2)
    peaks, intervals, height = adaptive_peaks(kin["centripetal"], config.centripetal_min_mps2,
                                              config.centripetal_mad_factor, config.peak_rel_height)
    tol = config.keypoint_tolerance_frames
    segments = [(a, b) for a, b in intervals
                if np.any((geometric >= a - tol) & (geometric < b + tol))]
    segments = np.array(segments, int).reshape(-1, 2)
    mask = np.zeros(len(positions), bool)
    for a, b in segments:
        mask[a:b] = True
    return dict(kin, keypoints=keypoints, tortuosity=tort, geometric_keypoints=geometric, peaks=peaks,
                peak_intervals=intervals, peak_height=height, segments=segments, mask=mask)
