"""Public entry point :func:`detect` and its result :class:`Saliency`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .agile import agile_for_demo
from .align import align_to_reference, select_reference
from .config import TSDConfig
from .precise import (demo_end_zones, detect_valleys, entropy_on_reference, precise_segments, segments_to_mask,
                      slow_enough, trim_fast_flanks)


@dataclass
class Saliency:
    """Result of :func:`tsd.detect`.  Frame indices are 0-based, segments half-open ``[start, stop)``.

    Attributes
    ----------
    precise, agile : list of ndarray of bool, shape (T_i,)
        Per-demo masks; they may overlap.
    reference_index : int
        Index of the reference demo (approximate DTW medoid unless forced).
    warping_paths : list of ndarray of int, shape (L_i, 2)
        Pairs ``(reference_frame, demo_frame)`` per demo.
    dtw_costs : ndarray, shape (N,)
        DTW cost of each demo against the reference (m).
    entropy_raw, entropy_weighted : ndarray, shape (T_ref,)
        kNN entropy and weighted entropy (nats) on the reference timeline.
    rest_weight : ndarray, shape (T_ref,)
        ``exp(-(median speed / rest_speed)^2)`` (1 = demos at rest).
    velocity_variance : ndarray, shape (T_ref,)
        Cross-demo velocity variance (m^2/s^2).
    median_speed : ndarray, shape (T_ref,)
        Median over demos of the aligned speed (m/s); frames above
        ``precise_max_speed_mps`` cannot hold a valley's minimum.
    boundary : ndarray of bool, shape (T_ref,)
        The leading and trailing rest of the reference timeline (the start and
        end zones that half the demos share): penalised, never a valley.
    valley_indices : ndarray of int, shape (K,)
        Reference frame of each valley's minimum.
    valley_bounds : ndarray of int, shape (K, 2)
        Reference-frame [start, stop) of each valley.
    valley_threshold : float
        For display (nats): shoulder of the most prominent minimum of the
        weighted curve minus the prominence a valley needs, see
        :func:`tsd.precise.detect_valleys`.
    precise_segments, agile_segments : list of ndarray of int, shape (K_i, 2)
        Per-demo [start, stop) intervals behind the masks.
    keypoints : list of ndarray of int
        Per-demo RDP key point indices (pause points removed).
    tortuosity : list of ndarray
        Per-demo tortuosity at each key point (1 = straight).
    geometric_keypoints : list of ndarray of int
        Key points whose tortuosity reached the threshold.
    speed : list of ndarray, shape (T_i,)
        Smoothed speed (m/s).
    curvature : list of ndarray, shape (T_i,)
        Curvature (1/m), 0 at pause points.
    centripetal : list of ndarray, shape (T_i,)
        Centripetal acceleration ``v^2 kappa`` (m/s^2); the first and last
        ``smoothing_window_frames // 2`` frames (one-sided Savitzky-Golay
        fit) are clipped to the nearest centred value, see
        :func:`tsd.agile.clip_edge_frames`.
    centripetal_peaks : list of ndarray of int
        Adaptive peaks of ``centripetal`` per demo.
    peak_intervals : list of ndarray of int, shape (K_i, 2)
        Width interval of every peak (agile or not).
    hz : float
        Sampling rate (Hz).
    config : TSDConfig
    degenerate : str or None
        Why precise detection was skipped (``"single demo"``, ``"identical demos"``), else None.
    """

    precise: list
    agile: list
    reference_index: int
    warping_paths: list
    dtw_costs: np.ndarray
    entropy_raw: np.ndarray
    entropy_weighted: np.ndarray
    rest_weight: np.ndarray
    velocity_variance: np.ndarray
    median_speed: np.ndarray
    boundary: np.ndarray
    valley_indices: np.ndarray
    valley_bounds: np.ndarray
    valley_threshold: float
    precise_segments: list
    agile_segments: list
    keypoints: list
    tortuosity: list
    geometric_keypoints: list
    speed: list
    curvature: list
    centripetal: list
    centripetal_peaks: list
    peak_intervals: list
    hz: float
    config: TSDConfig = field(repr=False)
    degenerate: str | None = None

    @property
    def n_demos(self) -> int:
        return len(self.precise)


def validate_inputs(positions, hz, orientations, config):
    """Check and convert inputs; raise ValueError naming the problem.

    Returns (positions, orientations, hz, config) with float64 contiguous arrays
    and unit quaternions.
    """
    if config is None:
        config = TSDConfig()
    if not isinstance(config, TSDConfig):
        raise ValueError(f"config must be a tsd.TSDConfig, got {type(config).__name__}")
    try:
        hz = float(hz)
    except (TypeError, ValueError):
        raise ValueError(f"hz must be a number (Hz), got {hz!r}") from None
    if not (np.isfinite(hz) and hz > 0):
        raise ValueError(f"hz must be a positive finite sampling rate in Hz, got {hz!r}")
    if isinstance(positions, np.ndarray) and positions.ndim == 2:
        raise ValueError("positions must be a list of (T_i, 3) arrays, one per demo; "
                         "got a single 2-D array (wrap a single demo in a list)")
    try:
        positions = list(positions)
    except TypeError:
        raise ValueError(f"positions must be a list of (T_i, 3) arrays, got {type(positions).__name__}") from None
    if len(positions) == 0:
        raise ValueError("positions is empty: need at least one demo")
    min_frames = config.min_demo_frames()
    out = []
    for i, p in enumerate(positions):
        try:
            arr = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"demo {i}: positions are not a numeric array") from None
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"demo {i}: positions must have shape (T, 3), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
            raise ValueError(f"demo {i}: positions contain NaN or inf (first at frame {bad})")
        if len(arr) < min_frames:
            raise ValueError(f"demo {i} has {len(arr)} frames, shorter than the minimum {min_frames} "
                             "(smoothing window / entropy window, see TSDConfig.min_demo_frames)")
        out.append(np.ascontiguousarray(arr))
    quats = None
    if orientations is not None:
        orientations = list(orientations)
        if len(orientations) != len(out):
            raise ValueError(f"orientations has {len(orientations)} demos but positions has {len(out)}")
        quats = []
        for i, (q, p) in enumerate(zip(orientations, out)):
            q = np.asarray(q, dtype=np.float64)
            if q.shape != (len(p), 4):
                raise ValueError(f"demo {i}: orientations must have shape ({len(p)}, 4) (x, y, z, w), got {q.shape}")
            if not np.all(np.isfinite(q)):
                raise ValueError(f"demo {i}: orientations contain NaN or inf")
            norm = np.linalg.norm(q, axis=1, keepdims=True)
            if np.any(norm < 1e-8):
                raise ValueError(f"demo {i}: orientations contain a zero quaternion")
            quats.append(np.ascontiguousarray(q / norm))
    if config.reference_index is not None and not 0 <= config.reference_index < len(out):
        raise ValueError(f"TSDConfig.reference_index={config.reference_index} out of range for {len(out)} demos")
    return out, quats, hz, config


def _all_identical(positions) -> bool:
    first = positions[0]
    return all(p.shape == first.shape and np.array_equal(p, first) for p in positions[1:])


def detect(positions, hz: float = 20.0, orientations=None, config: TSDConfig | None = None) -> Saliency:
    """Detect precise and agile segments in a set of demonstrations.

    Parameters
    ----------
    positions : list of ndarray, shape (T_i, 3)
        End-effector positions (m) of each demo, sampled at ``hz``.
    hz : float
        Sampling rate (Hz).  Default 20.
    orientations : list of ndarray, shape (T_i, 4), optional
        Quaternions (x, y, z, w); used only in the DTW distance, and only if
        ``config.orientation_weight_m_per_rad > 0``.
    config : TSDConfig, optional
        Parameters; defaults to ``TSDConfig()``.

    Returns
    -------
    Saliency

    Raises
    ------
    ValueError
        Wrong shapes, NaN/inf, a demo shorter than ``config.min_demo_frames()``,
        non-positive ``hz``, mismatched orientations.

    Notes
    -----
    Degenerate inputs (documented choice, not an error):

    * a single demo: precise detection needs a cross-demo spread, so all
      precise masks are False, entropy curves are NaN and
      ``degenerate == "single demo"``; agile detection (per demo) still runs.
    * identical demos (every demo equal, same length): the cross-demo spread
      is exactly zero, so entropy only measures motion inside the window and
      says nothing about precision; precise masks are all False and
      ``degenerate == "identical demos"``; entropy curves are still reported.
    """
    positions, quats, hz, config = validate_inputs(positions, hz, orientations, config)
    n = len(positions)
    ori_w = config.orientation_weight_m_per_rad if quats is not None else 0.0

    agile = [agile_for_demo(p, hz, config) for p in positions]

    degenerate = None
    if n == 1:
        degenerate = "single demo"
    elif _all_identical(positions):
        degenerate = "identical demos"

    if config.reference_index is not None:
        ref = int(config.reference_index)
    else:
        ref, _ = select_reference(positions, downsample_frames=config.medoid_downsample_frames,
                                  max_candidates=config.medoid_max_candidates,
                                  band_fraction=config.medoid_band_fraction, orientations=quats,
                                  orientation_weight_m_per_rad=ori_w)
    paths, costs = align_to_reference(positions, ref, band_fraction=config.band_fraction,
                                      orientations=quats, orientation_weight_m_per_rad=ori_w)
    n_ref = len(positions[ref])

    if n == 1:
        nan = np.full(n_ref, np.nan)
        raw = weighted = var = median_speed = nan
        rest = np.full(n_ref, np.nan)
        boundary = np.zeros(n_ref, bool)
    else:
        velocities = [a["velocity"] for a in agile]
        zones = demo_end_zones([a["speed"] for a in agile], config)
        raw, weighted, rest, var, _, boundary, median_speed = entropy_on_reference(
            positions, velocities, paths, n_ref, config, zones=zones)

    if degenerate is None:
        bounds, minima, threshold = detect_valleys(
            weighted, min_prominence_nats=config.valley_min_prominence_nats,
            relative_prominence=config.valley_relative_prominence,
            edge_fraction=config.valley_edge_fraction, min_frames=config.valley_min_frames,
            eligible=~boundary, slow=median_speed <= config.precise_max_speed_mps)
        bounds, minima, _ = trim_fast_flanks(bounds, minima, median_speed, ~boundary,
                                             config.valley_fast_speed_fraction, config.valley_min_frames,
                                             config.precise_max_speed_mps, curve=weighted)
        bounds, minima = slow_enough(bounds, minima, median_speed, ~boundary, config.precise_max_speed_mps,
                                     config.valley_min_frames)
        segs = precise_segments(positions, paths, bounds, config, zones=zones)
    else:
        bounds, minima, threshold = np.zeros((0, 2), int), np.zeros(0, int), float("nan")
        segs = [np.zeros((0, 2), int) for _ in positions]

    return Saliency(
        precise=[segments_to_mask(s, len(p)) for s, p in zip(segs, positions)],
        agile=[a["mask"] for a in agile],
        reference_index=ref, warping_paths=paths, dtw_costs=costs,
        entropy_raw=raw, entropy_weighted=weighted, rest_weight=rest, velocity_variance=var,
        median_speed=median_speed, boundary=boundary,
        valley_indices=minima, valley_bounds=bounds, valley_threshold=threshold,
        precise_segments=segs, agile_segments=[a["segments"] for a in agile],
        keypoints=[a["keypoints"] for a in agile], tortuosity=[a["tortuosity"] for a in agile],
        geometric_keypoints=[a["geometric_keypoints"] for a in agile],
        speed=[a["speed"] for a in agile], curvature=[a["curvature"] for a in agile],
        centripetal=[a["centripetal"] for a in agile], centripetal_peaks=[a["peaks"] for a in agile],
        peak_intervals=[a["peak_intervals"] for a in agile],
        hz=hz, config=config, degenerate=degenerate,
    )
