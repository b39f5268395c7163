"""Precise segments: weighted cross-demo entropy valleys on the reference timeline.

Pipeline (paper section 3, "Precise-segment detection"):

1. every demo's positions and velocities are averaged onto the reference
   timeline through its warping path;
2. ``H(t)``: kNN entropy (nats) of the demos' positions around ``t``.  Each
   demo contributes ONE point, the mean of its aligned positions in
   ``[t-w, t+w]`` (``TSDConfig.entropy_one_point_per_demo``), so ``H``
   measures the spread ACROSS demos.  Pooling all ``2w+1`` frames instead
   lets a demo that holds still (the gripper closing) supply its own k
   nearest neighbours: on real Lift demos that produced a -17 nats "1 mm
   cloud" at the grasp although grasp positions spread over centimetres.
   With ``M = N`` points the whitening of :mod:`tsd.entropy` matters (flat
   grasp clouds are biased by ~+1.3 nats at N = 20 without it);
3. weighting (the paper's formula is not reproduced in our copy; this is our
   reading of "weights entropy by normalized velocity magnitude and velocity
   variance ... because low entropy can also occur at task start or end").
   Entropy is in nats and can be negative, so weights are *additive*::

       H_w(t) = H(t) + rest_penalty * B(t) * Z(t) + var_penalty * var_v(t) / max_t var_v(t)

   Every demo's *start and end zone* (:func:`end_zones`) is found in its own
   time: the rest connected to its first / last frame, however long, plus
   the slow departure or final approach (slower than
   ``boundary_approach_speed_mps``).  ``Z(t)`` is the share of demos whose
   frames matched to ``t`` lie in a zone, and ``B`` is 1 only on the
   *leading and trailing rest* of the reference timeline: the frames,
   connected to either end, where ``Z >= 0.5`` (:func:`boundary_rest_mask`).
   They are pushed up and excluded from the valley search, and zone frames
   are removed from every demo's precise segments, so the rule is the same
   at both ends and does not depend on how long each demo rests.
   A pause in the MIDDLE of the task is not penalised: demos pause where
   they have converged (the gripper closing on the object, a peg settling),
   which is precise manipulation; penalising
   every slow frame wiped out the Lift grasp together with the start/end
   rests.  ``var_v`` is the cross-demo variance of the aligned velocity
   (m^2/s^2, trace of the covariance): a precise phase is executed the same
   way by everyone;
4. valleys (:func:`detect_valleys`): slow local minima of ``H_w`` whose
   topographic prominence (against slow lower ground only) reaches
   ``max(valley_min_prominence_nats, valley_relative_prominence * (P95 -
   P5))`` (range over slow frames), searched on the frames between the
   leading and trailing rest; "slow" is a median aligned speed at most
   ``precise_max_speed_mps``.  The start is closed (frame 0's
   low entropy is the shared home pose, not a convergence), the end is open
   (a recording may stop during a placement; the trailing rest itself is
   not eligible).
   Each valley spans its full width at ``valley_edge_fraction`` of the
   prominence; valleys shorter than ``valley_min_frames`` are dropped;
5. fast flanks (:func:`trim_fast_flanks`): the ends of a valley where the
   median aligned speed ``v_med`` (m/s) exceeds ``valley_fast_speed_fraction``
   of the task's transit speed, or ``precise_max_speed_mps``, are cut up to
   the first slow frame, so a fast transport funnelling into a fixed target
   is not called precise (an end running into the leading or trailing rest
   is not cut: the rest brackets it);
6. absolute anchor (:func:`slow_enough`, with steps 4 and 5): a valley
   stays only if at least ``valley_min_frames`` of its frames have a median
   speed at or below ``precise_max_speed_mps``: a task that never slows
   down has no precise phase, however its entropy dips;
7. each valley ``[a, b)`` maps to demo frames through the warping path
   (all demo frames matched to a reference index inside it);
8. spatiotemporal expansion: the mapped segment grows frame by frame while
   the demo stays within ``expand_radius_m`` of the positions it visited inside
   the segment (the demo is still "at" the precise spot), at most
   ``expand_max_frames`` per side; the demo's own start/end zone frames are
   then removed.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .align import aligned_mean
from .entropy import windowed_entropy_curve


def rest_weight(median_speed_mps: np.ndarray, rest_speed_mps: float) -> np.ndarray:
    """``exp(-(v / rest_speed)^2)`` in [0, 1]: 1 at rest, ~0 when moving."""
    return np.exp(-(np.asarray(median_speed_mps) / rest_speed_mps) ** 2)


def boundary_rest_mask(rest: np.ndarray, min_weight: float) -> np.ndarray:
    """Frames of the leading and trailing rest: runs with ``rest >= min_weight`` touching frame 0 or the last frame.

    :func:`tsd.detect` passes the share of demos in their :func:`end_zones`
    with ``min_weight`` 0.5.  A pause in the middle of the timeline (the
    gripper closing on an object, a peg settling) is NOT in the mask: it
    happens at a convergence point and is part of precise manipulation.
    """
    rest = np.asarray(rest, float)
    still = np.isfinite(rest) & (rest >= min_weight)
    return leading_run(still) | leading_run(still[::-1])[::-1]


def end_zones(speed_mps: np.ndarray, rest_speed_mps: float, min_weight: float,
              approach_speed_mps: float) -> np.ndarray:
    """One demo's start and end rest with the slow motion out of / into it, in its own time.

    From each end of the demo, the run of frames slower than
    ``approach_speed_mps`` is a zone if it holds a rest (a frame whose rest
    weight ``exp(-(v / rest_speed)^2)`` is at least ``min_weight``): the
    rest, however long, plus the slow departure from it or the slow final
    approach into it.  A demo that starts or ends moving has no zone there.

    Parameters
    ----------
    speed_mps : ndarray, shape (T,)
        The demo's own speed (m/s).

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    speed = np.asarray(speed_mps, float)
    rest_max = rest_speed_mps * np.sqrt(-np.log(min_weight))  # rest weight >= min_weight
    slow = (speed <= rest_max) | (speed < approach_speed_mps)
    n = len(speed)
    zone = np.zeros(n, bool)
    head = int(np.argmin(slow)) if not slow.all() else n     # frames [0, head) are slow
    tail = int(np.argmin(slow[::-1])) if not slow.all() else n
    if head and speed[:head].min() <= rest_max:
        zone[:head] = True
    if tail and speed[n - tail:].min() <= rest_max:
        zone[n - tail:] = True
    return zone


def leading_run(mask: np.ndarray) -> np.ndarray:
    """The run of True values that starts at index 0 (all False if ``mask[0]`` is False)."""
    mask = np.asarray(mask, bool)
    off = np.flatnonzero(~mask)
    out = np.zeros(len(mask), bool)
    out[:len(mask) if len(off) == 0 else off[0]] = True
    return out


def velocity_variance(aligned_velocity: np.ndarray) -> np.ndarray:
    """Cross-demo velocity variance (m^2/s^2) per reference frame: trace of the covariance.

    Parameters
    ----------
    aligned_velocity : ndarray, shape (N, T_ref, 3)
    """
    if aligned_velocity.shape[0] < 2:
        return np.zeros(aligned_velocity.shape[1])
    return aligned_velocity.var(axis=0, ddof=1).sum(axis=1)


def weighted_entropy(entropy_nats: np.ndarray, rest: np.ndarray, boundary: np.ndarray, velocity_var: np.ndarray,
                     rest_penalty_nats: float, variance_penalty_nats: float) -> np.ndarray:
    """Weighted entropy curve ``H_w`` (nats); see the module docstring for the formula.

    ``rest`` is the penalty weight in [0, 1] (the share of demos in their end
    zones), ``boundary`` the leading/trailing rest mask on the reference
    timeline; only those frames get the rest penalty.
    """
    vmax = float(np.max(velocity_var)) if velocity_var.size else 0.0
    var_norm = velocity_var / vmax if vmax > 0 else np.zeros_like(velocity_var)
    return (entropy_nats + rest_penalty_nats * np.where(boundary, rest, 0.0)
            + variance_penalty_nats * var_norm)


def _runs(mask: np.ndarray) -> np.ndarray:
    """Half-open [start, stop) runs of True in a 1-D bool array, shape (K, 2)."""
    padded = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return edges.reshape(-1, 2)


def required_prominence(curve: np.ndarray, eligible: np.ndarray, min_prominence_nats: float,
                        relative_prominence: float) -> float:
    """Prominence (nats) a valley needs: ``max(floor, relative * (P95 - P5))`` of the eligible curve."""
    values = curve[eligible & np.isfinite(curve)]
    if values.size == 0:
        return float("inf")
    p5, p95 = np.percentile(values, [5, 95])
    return max(min_prominence_nats, relative_prominence * float(p95 - p5))


def detect_valleys(curve: np.ndarray, *, min_prominence_nats: float, relative_prominence: float,
                   edge_fraction: float, min_frames: int, eligible: np.ndarray | None = None,
                   slow: np.ndarray | None = None):
    """Adaptive low-entropy valleys of a curve: minima by topographic prominence.

    A valley is a local minimum of ``curve`` whose *prominence* -- how far the
    curve climbs, on the lower of its two sides, before it reaches lower
    ground again (the topographic definition, as computed by ``scipy.signal``
    on ``-curve``) -- is at least :func:`required_prominence`: an absolute
    floor in nats (estimator noise; keeps a flat curve from producing
    valleys) or a fraction of the curve's robust range P95 - P5 (so a task
    whose transit spreads 5 cm and whose grasp spreads 1.5 cm -- about 3 nats
    of convergence -- is found, while on a curve with one 6-nat valley a
    1-nat wiggle is not).

    Only the *eligible* span is searched (from its first to its last frame;
    by default all finite frames; :func:`tsd.detect` excludes the leading
    and trailing rests), and its ends are treated as follows:

    * the START is closed: a minimum must be preceded by higher entropy.
      Low entropy at the start (every demo leaving a shared home pose, or
      the end of the leading rest) is not a convergence;
    * the END is open: a recording may stop during its precise phase (a
      placement, an insertion), whether or not a short trailing rest follows,
      so the curve counts as climbing after the eligible span and a minimum
      there needs prominence on its left only. The trailing rest itself is
      not eligible. (A closed end lost Square's insertion -- the deepest dip
      of its curve -- on 100 scripted demos: the span stops at the trailing
      rest, so the dip had no climb on its right.)

    ``slow`` (bool per frame, optional; :func:`tsd.detect` passes the frames
    whose median speed is at most ``precise_max_speed_mps``): only slow
    frames can be a valley's minimum (the lowest frame of a slow stretch
    counts, also where the curve goes on falling into a fast stretch), only
    slow frames count as the lower ground that ends a climb, and the robust
    range is taken over slow frames.  A consistent fast passage (the lift
    after a grasp, a shared gap) then neither is a valley nor takes the
    prominence of the slow phase next to it, while a fast stretch between
    slow frames (a quick lowering between a hover and a release) still lies
    inside the valley's width.

    Each valley spans the frames around its minimum where the curve stays
    below ``min + edge_fraction * prominence`` (full width at half prominence
    by default, ``scipy.signal.peak_widths``); overlapping valleys merge and
    valleys shorter than ``min_frames`` are dropped.

    Returns
    -------
    bounds : ndarray of int, shape (K, 2)
        Half-open ``[start, stop)`` reference-frame bounds of each valley.
    minima : ndarray of int, shape (K,)
        Index of the lowest point of each valley.
    threshold : float
        For display (nats): the level a valley minimum had to reach below the
        shoulder of the most prominent candidate minimum (or below the maximum
        of the eligible curve if there is none), i.e. shoulder minus the
        required prominence.
    """
    from scipy.signal import find_peaks, peak_widths

    curve = np.asarray(curve, float)
    finite = np.isfinite(curve)
    eligible = finite if eligible is None else np.asarray(eligible, bool) & finite
    empty = (np.zeros((0, 2), int), np.zeros(0, int), float("nan"))
    idx = np.flatnonzero(eligible)
    if len(idx) < 3:
        return empty
    first, stop = int(idx[0]), int(idx[-1]) + 1
    scale = eligible if slow is None else eligible & np.asarray(slow, bool)
    need = required_prominence(curve, scale if scale.any() else eligible, min_prominence_nats,
                               relative_prominence)
    span = curve[first:stop]
    top = float(np.max(span[np.isfinite(span)]))
    neg = -np.where(np.isfinite(span), span, top)  # a NaN inside the span counts as high entropy
    # After the span the curve "climbs" above everything (open end).
    neg = np.concatenate([neg, [-(top + 10.0 * need + 1.0)]])
    if slow is None:
        peaks, props = find_peaks(neg, prominence=(None, None))
        inside = peaks < len(span)
        peaks = peaks[inside]
        prom, lb, rb = (props["prominences"][inside], props["left_bases"][inside], props["right_bases"][inside])
    else:
        # candidate minima: the lowest frames of the slow stretches (a slow frame next to a fast
        # one counts as a minimum when it is the low end of its stretch)
        lower_ok = np.concatenate([np.asarray(slow, bool)[first:stop], [False]])
        walled = np.concatenate([[-np.inf], np.where(lower_ok, neg, -np.inf), [-np.inf]])
        peaks, _ = find_peaks(walled)
        peaks = peaks - 1
        peaks = peaks[peaks < len(span)]
        prom, lb, rb = _prominence_against(neg, peaks, lower_ok)
    if len(peaks) == 0:
        return empty[0], empty[1], top - need
    best = int(np.argmax(prom))
    threshold = float(span[peaks[best]] + prom[best] - need)
    ok = (prom >= need) & eligible[first + peaks]
    if not ok.any():
        return empty[0], empty[1], threshold
    peaks, data = peaks[ok], (prom[ok], lb[ok], rb[ok])
    _, _, left, right = peak_widths(neg, peaks, rel_height=edge_fraction, prominence_data=data)
    bounds, minima = [], []
    for p, lo, hi in sorted(zip(peaks, left, right)):
        a = first + max(0, int(np.ceil(lo)))
        b = first + min(len(span), int(np.floor(hi)) + 1)
        p = first + int(p)
        if bounds and a <= bounds[-1][1]:  # overlapping widths: one valley
            bounds[-1] = (bounds[-1][0], max(b, bounds[-1][1]))
            if curve[p] < curve[minima[-1]]:
                minima[-1] = p
            continue
        bounds.append((a, b))
        minima.append(p)
    keep = [i for i, (a, b) in enumerate(bounds) if b - a >= min_frames]
    return (np.array([bounds[i] for i in keep], int).reshape(-1, 2),
            np.array([minima[i] for i in keep], int), threshold)


def _prominence_against(neg: np.ndarray, peaks: np.ndarray, counts: np.ndarray):
    """Topographic prominence of ``peaks`` of ``neg`` where only ``counts`` points can end a side's search.

    As ``scipy.signal.peak_prominences``, except that the search on each side
    stops at the first point that is higher than the peak AND in ``counts``
    (for :func:`detect_valleys`: a slow frame with lower entropy).  Returns
    ``(prominences, left_bases, right_bases)``.
    """
    prom = np.zeros(len(peaks))
    left_bases = np.zeros(len(peaks), int)
    right_bases = np.zeros(len(peaks), int)
    for k, p in enumerate(peaks):
        stop_at = np.flatnonzero(counts & (neg > neg[p]))
        before, after = stop_at[stop_at < p], stop_at[stop_at > p]
        lo = before[-1] + 1 if len(before) else 0
        hi = after[0] if len(after) else len(neg)
        left_bases[k] = lo + int(np.argmin(neg[lo:p + 1]))
        right_bases[k] = p + int(np.argmin(neg[p:hi]))
        prom[k] = neg[p] - max(neg[left_bases[k]], neg[right_bases[k]])
    return prom, left_bases, right_bases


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
    before = positions[max(0, start - max_frames):start][::-1]   # nearest frame first
    after = positions[stop:stop + max_frames]
    grow = []
    for frames in (before, after):
        if len(frames) == 0:
            grow.append(0)
            continue
        far = tree.query(frames)[0] > radius_m
        grow.append(int(np.argmax(far)) if far.any() else len(frames))
    return start - grow[0], stop + grow[1]


def segments_to_mask(segments: np.ndarray, length: int) -> np.ndarray:
    """Bool mask of length ``length`` that is True on every [start, stop) segment."""
    mask = np.zeros(length, bool)
    for a, b in segments:
        mask[a:b] = True
    return mask


def entropy_on_reference(positions, velocities, paths, n_ref: int, config, demo_mask=None, zones=None):
    """Raw entropy, weighted entropy, rest weight and velocity variance on the reference timeline.

    ``zones``: per-demo :func:`end_zones` masks (computed from the velocities
    if None).  The leading/trailing rest on the reference timeline is where at
    least half the demos are in their zones (:func:`boundary_rest_mask`).

    Returns
    -------
    raw, weighted, rest, var : ndarray, shape (T_ref,)
        Entropy (nats), weighted entropy (nats), rest weight (1), velocity
        variance (m^2/s^2).
    aligned : ndarray, shape (N, T_ref, 3)
        Aligned positions (m).
    boundary : ndarray of bool, shape (T_ref,)
        Leading/trailing rest frames (penalised, never valleys).
    median_speed : ndarray, shape (T_ref,)
        Median over demos of the aligned speed (m/s).
    """
    aligned = np.stack([aligned_mean(p, wp, n_ref) for p, wp in zip(positions, paths)])
    aligned_vel = np.stack([aligned_mean(v, wp, n_ref) for v, wp in zip(velocities, paths)])
    if demo_mask is not None:
        aligned_vel = aligned_vel[np.asarray(demo_mask, bool)]
    raw = windowed_entropy_curve(aligned, config.entropy_window_frames, config.knn_k,
                                 config.position_floor_m, config.whiten, demo_mask,
                                 per_demo_mean=config.entropy_one_point_per_demo)
    median_speed = np.median(np.linalg.norm(aligned_vel, axis=2), axis=0)
    var = velocity_variance(aligned_vel)
    rest = rest_weight(median_speed, config.rest_speed_mps)
    if zones is None:
        zones = demo_end_zones([np.linalg.norm(v, axis=1) for v in velocities], config)
    share = np.stack([aligned_mean(z[:, None].astype(float), wp, n_ref)[:, 0] for z, wp in zip(zones, paths)])
    if demo_mask is not None:
        share = share[np.asarray(demo_mask, bool)]
    share = share.mean(axis=0)
    boundary = boundary_rest_mask(share, 0.5)
    weighted = weighted_entropy(raw, share, boundary, var, config.rest_penalty_nats,
                                config.velocity_variance_penalty_nats)
    return raw, weighted, rest, var, aligned, boundary, median_speed


def demo_end_zones(speeds, config) -> list:
    """:func:`end_zones` of every demo from its speed (T_i,) (m/s)."""
    return [end_zones(v, config.rest_speed_mps, config.boundary_rest_min_weight,
                      config.boundary_approach_speed_mps) for v in speeds]


def slow_enough(bounds: np.ndarray, minima: np.ndarray, median_speed: np.ndarray, eligible: np.ndarray,
                max_speed_mps: float, min_frames: int):
    """Keep the valleys with at least ``min_frames`` eligible frames whose median speed is <= ``max_speed_mps``.

    The absolute anchor of the precise decision: precise motion is slow in
    metres per second, not only slower than the rest of the task, so a task
    whose demos never slow down (all transit) yields no precise valley,
    however its entropy curve dips.  Returns ``(bounds, minima)``.
    """
    speed = np.asarray(median_speed, float)
    ok = np.asarray(eligible, bool) & np.isfinite(speed) & (speed <= max_speed_mps)
    keep = [k for k, (a, b) in enumerate(bounds) if int(ok[a:b].sum()) >= min_frames]
    return bounds[keep].reshape(-1, 2), minima[keep]


def trim_fast_flanks(bounds: np.ndarray, minima: np.ndarray, median_speed: np.ndarray, eligible: np.ndarray,
                     fraction: float, min_frames: int, max_speed_mps: float = float("inf"),
                     curve: np.ndarray | None = None):
    """Drop the fast flanks of each valley: precise motion is slow.

    A valley's half-prominence width also covers the transit that *funnels*
    into a shared spot (the fast transport towards a fixed bin) and out of
    it.  Frames at either end of a valley whose median aligned speed exceeds
    ``fraction`` times the task's transit speed (the 90th percentile of the
    median speed over the eligible frames), or the absolute ``max_speed_mps``
    (m/s) if that is lower, are removed, from each end up to its first slow
    frame, past the minimum if need be: a fast stretch *between* slow frames
    (a quick descent between a hover and a release) stays, a fast pass
    through a shared spot next to a slow phase does not.  An end that runs
    into a non-eligible frame (the leading or trailing rest) is not trimmed:
    the rest brackets it like a slow frame (Square: centring over the peg,
    the push down the peg, then the release that ends the recording).
    Valleys shorter than ``min_frames`` afterwards are dropped; a minimum cut
    off moves to the lowest remaining frame of ``curve`` (or the nearest
    remaining frame if no curve is given).

    Returns ``(bounds, minima, fast_speed_mps)``.
    """
    speed = np.asarray(median_speed, float)
    ok = np.asarray(eligible, bool) & np.isfinite(speed)
    if len(bounds) == 0 or not ok.any() or (fraction <= 0 and not np.isfinite(max_speed_mps)):
        return bounds, minima, float("inf")
    relative = fraction * float(np.percentile(speed[ok], 90)) if fraction > 0 else float("inf")
    fast = min(relative, max_speed_mps)
    out_b, out_m = [], []
    eligible = np.asarray(eligible, bool)
    n = len(speed)
    for (a, b), m in zip(bounds, minima):
        # an end that runs into the leading / trailing rest is bracketed by it, as by a slow frame
        if not (a > 0 and not eligible[a - 1]):
            while a < b and speed[a] > fast:
                a += 1
        if not (b < n and not eligible[b]):
            while b > a and speed[b - 1] > fast:
                b -= 1
        if b - a >= min_frames:
            if not a <= m < b:
                m = a + int(np.nanargmin(curve[a:b])) if curve is not None else min(max(m, a), b - 1)
            out_b.append((a, b))
            out_m.append(m)
    return np.array(out_b, int).reshape(-1, 2), np.array(out_m, int), fast


REJECTED_REASONS = ("start/end zone", "too fast (speed anchor)", "too little prominence")


def rejected_dips(curve: np.ndarray, threshold: float, valley_bounds: np.ndarray, boundary: np.ndarray,
                  median_speed: np.ndarray, max_speed_mps: float, min_frames: int) -> list[tuple[int, str]]:
    """Dips of the weighted entropy under the valley threshold that are not precise, and why.

    A dip is a run of reference frames whose ``curve`` (nats) lies below ``threshold`` outside
    every kept valley (``valley_bounds``, [start, stop) frames); it is reported at its lowest
    frame with the first reason that applies, in the order of :data:`REJECTED_REASONS`:

    * ``start/end zone``: its lowest frame lies in the leading or trailing rest (``boundary``),
      which is never searched;
    * ``too fast (speed anchor)``: the median aligned speed (m/s) exceeds ``max_speed_mps`` at
      its lowest frame, or fewer than ``min_frames`` of its frames are that slow (precise motion
      is slow in absolute terms; a fast flank cut from a kept valley is one of these);
    * ``too little prominence``: slow and searched, but it does not climb far enough on both
      sides before lower ground (or is shorter than ``min_frames``).

    For display and checks by eye (:func:`tsd.plots.plot_entropy`); the detector's decision is
    made by :func:`detect_valleys`, :func:`trim_fast_flanks` and :func:`slow_enough`.

    Returns
    -------
    list of (frame, reason) : one per dip, in time order.
    """
    curve = np.asarray(curve, float)
    if not np.isfinite(threshold):
        return []
    below = np.isfinite(curve) & (curve < threshold)
    for a, b in np.asarray(valley_bounds, int).reshape(-1, 2):
        below[a:b] = False
    slow = np.asarray(median_speed, float) <= max_speed_mps
    found = []
    for a, b in _runs(below):
        low = a + int(np.argmin(curve[a:b]))
        if boundary[low]:
            reason = REJECTED_REASONS[0]
        elif not slow[low] or int(slow[a:b].sum()) < min_frames:
            reason = REJECTED_REASONS[1]
        else:
            reason = REJECTED_REASONS[2]
        found.append((low, reason))
    return found


def precise_segments(positions, paths, valley_bounds, config, zones=None):
    """Per-demo precise segments (list of (K_i, 2) [start, stop) arrays) from reference valleys.

    ``zones``: per-demo :func:`end_zones` masks; their frames are removed from
    the segments (a demo's own start/end rest is never precise, whatever the
    reference timeline says).
    """
    out = []
    for i, (p, wp) in enumerate(zip(positions, paths)):
        mapped = map_valley_to_demo(valley_bounds, wp)
        grown = [expand_segment(p, a, b, config.expand_radius_m, config.expand_max_frames) for a, b in mapped]
        segs = _merge(np.array(grown, int).reshape(-1, 2))
        if zones is not None and zones[i].any() and len(segs):
            mask = segments_to_mask(segs, len(p)) & ~zones[i]
            segs = _runs(mask)
            segs = segs[segs[:, 1] - segs[:, 0] >= 1]
        out.append(segs)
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
