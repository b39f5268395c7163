"""Every tunable parameter of the Trajectory Saliency Detector in one dataclass.

The paper (Zhao et al., 2026, section 3) names the building blocks but gives no
numbers; the defaults below were chosen for end-effector trajectories sampled at
about 20 Hz with millimetre-level sensor noise, and are validated on the planted
segment benchmark in :mod:`tsd.synthetic`.  Units are part of every field name
or docstring: metres (m), seconds (s), frames, Hz, nats.
"""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class TSDConfig:
    """Parameters of :func:`tsd.detect`.

    Attributes
    ----------
    band_fraction : float
        Sakoe-Chiba band half-width as a fraction of the longer trajectory,
        added on top of ``|T_i - T_ref|`` frames (so the band always contains
        the rescaled diagonal and both corners for unequal lengths).
        Default 0.15 (15 % of the duration of timing slack).
    orientation_weight_m_per_rad : float
        Weight of the orientation term in the DTW local distance, in metres per
        radian of rotation angle.  The angle ``2 acos(|<q1, q2>|)`` is sign
        invariant (q and -q are the same rotation).  0 disables orientation.
        Default 0.0; 0.05 makes a 1 rad rotation cost as much as 5 cm.
    medoid_downsample_frames : int
        Length (frames) to which every demo is linearly resampled when choosing
        the reference (DTW medoid).  The medoid only has to be *central*; coarse
        trajectories rank demos almost identically at a fraction of the cost.
        Default 40.
    medoid_max_candidates : int
        At most this many evenly spaced demos are candidate references; each
        candidate's summed DTW distance to *all* demos is computed on the
        downsampled trajectories.  Keeps reference selection O(N) instead of
        O(N^2).  Default 32.
    medoid_band_fraction : float
        Band fraction used for the downsampled medoid DTW.  Default 0.25.
    reference_index : int or None
        Force a reference demo instead of the DTW medoid.  Default None.
    entropy_window_frames : int
        Half-width ``w`` (reference frames) of the local window ``[t-w, t+w]``
        whose aligned positions form the point cloud at reference time ``t``.
        Default 2 (a 0.25 s window at 20 Hz).
    knn_k : int
        Neighbour order ``k`` of the Kozachenko-Leonenko estimator.  Default 4.
    position_floor_m : float
        Floor epsilon in metres: kNN distances below it (a robot holding still
        produces repeated points) are raised to it, and ``position_floor_m**2``
        is added to each variance before whitening.  Default 1e-4 (0.1 mm,
        about the repeatability of an industrial arm).
    whiten : bool
        Whiten every step's point cloud before the kNN estimate and add back
        ``0.5 * logdet(Cov)``.  Removes the small-sample bias of flat clouds
        while keeping entropy a measure of spread.  Default True.
    entropy_one_point_per_demo : bool
        True: each demo contributes one point per reference time to the
        entropy estimate, the mean of its aligned positions over the window
        (``M = N`` points), so the entropy measures the spread ACROSS demos.
        False pools every aligned frame of the window (``M = N (2w+1)``),
        which lets a demo that holds still (the gripper closing) supply its own
        k nearest neighbours and turns within-demo stillness into a spurious
        millimetre "cloud".  Default True.
    rest_speed_mps : float
        Speed scale (m/s) of the rest weight ``exp(-(v/rest_speed)^2)``;
        aligned median speed well below it means the demos are holding still.
        Default 0.01.
    boundary_rest_min_weight : float
        A demo is at rest where its own rest weight ``exp(-(v/rest_speed)^2)``
        is at least this (0.05: speed below about 1.7 cm/s at the default
        rest speed).  The slow frames connected to a demo's first (last)
        frame form its start (end) zone if they include a rest: see
        ``boundary_approach_speed_mps``.  Default 0.05.
    boundary_approach_speed_mps : float
        A start or end zone runs, in the demo's own time, from its end through
        every connected frame slower than this (m/s): the rest, however long,
        plus the slow departure from it or the slow final approach into it.
        Zone frames are never precise; on the reference timeline the leading
        and trailing rest are the frames, connected to either end, where at
        least half the demos are in a zone: they get the rest penalty and are
        not searched for valleys.  Default 0.05, the value of
        ``precise_max_speed_mps``: the frames just outside a zone are at least
        that fast, so the slow approach into a rest cannot be what makes a
        valley slow enough to be precise.
    rest_penalty_nats : float
        Entropy (nats) added to the leading and trailing rest on the reference
        timeline, scaled by the share of demos in their zones, so start/end
        rests (low entropy but not precision) are pushed up, never into a
        valley.  A pause in the middle of the task (the gripper closing at
        the grasp) is NOT penalised: it happens where demos converge and is
        precise manipulation.  Default 20.
    velocity_variance_penalty_nats : float
        Entropy (nats) added at the step with the largest cross-demo velocity
        variance (normalised to [0, 1] by its maximum): precise phases are
        executed the same way by everyone.  Default 1.
    valley_min_prominence_nats : float
        Absolute floor on a valley's topographic prominence (nats): how far
        the weighted entropy must climb on the lower side of a minimum.  About
        5 standard deviations of the kNN estimate's sampling noise for 20
        demos (0.3 nats), so a curve without any convergence gives no valley;
        a 3-D cloud shrinking by a factor 1.65 per axis is 1.5 nats.
        Default 1.5.
    valley_relative_prominence : float
        A valley's prominence must also reach this fraction of the weighted
        curve's robust range (P95 - P5 over the slow frames outside the
        leading and trailing rest, see ``precise_max_speed_mps``): adapts the rule
        to the curve, so that a task with a deep convergence does not report
        its wiggles.  Default 0.3.
    valley_edge_fraction : float
        A valley extends from its minimum to where the curve has climbed back
        this fraction of the valley's prominence (0.5 is the full width at
        half prominence).  Default 0.5.
    valley_fast_speed_fraction : float
        Precise motion is slow: the ends of a valley are trimmed while the
        median aligned speed exceeds this fraction of the task's transit
        speed (90th percentile of the median speed) or
        ``precise_max_speed_mps``, whichever is lower, so a fast transport
        funnelling into a shared spot is not precise.  0 leaves only the
        absolute speed.  Default 0.4.
    precise_max_speed_mps : float
        Absolute anchor of the precise decision (m/s), on the median aligned
        speed: only frames at or below it ("slow") can be a valley's minimum
        or the lower ground that bounds its prominence, and set the robust
        range of ``valley_relative_prominence``; a valley's ends are trimmed
        to its first and last slow frame; a valley is precise only if at
        least ``valley_min_frames`` of its frames (outside the leading and
        trailing rest) are slow.  The valley rule is relative (a dip of the
        task's own curve) and finds dips in any task; precise motion is also
        slow in absolute terms.  Default 0.05: precise phases run at 0-5 cm/s
        (planted descents and placements 2-3.5 cm/s; in the scripted Lift,
        Can and Square demos 1-6 cm/s on the final approaches and while
        centring over the peg, 0 while the gripper closes), transits at
        0.1-0.6 m/s; demos that all cross one point at 0.1-0.2 m/s (planted
        "crossing") had 7 % of their frames called precise without it.
    valley_min_frames : int
        Minimum valley duration in reference frames.  Default 4.
    expand_radius_m : float
        Spatiotemporal expansion: a mapped precise segment grows frame by frame
        while the demo stays within this distance (m) of the positions it
        visited inside the valley.  Default 0.003.
    expand_max_frames : int
        Maximum frames added on each side by the expansion.  Default 10.
    smoothing_window_frames : int
        Savitzky-Golay window (frames, odd) for velocity and acceleration.
        Default 9.
    smoothing_polyorder : int
        Savitzky-Golay polynomial order.  Default 3.
    rdp_epsilon_m : float
        Ramer-Douglas-Peucker tolerance (m): maximum distance of dropped points
        to their simplified segment.  Default 0.02: at 20 Hz a 0.6 m/s move
        advances 3 cm per frame, so a 1 cm tolerance keeps almost every frame
        of a tight arc and the two segments around a key point span too little
        of the curve for tortuosity to rise.
    pause_speed_mps : float
        Points slower than this (m/s) are pause points: removed before RDP, and
        their centripetal acceleration is set to 0 (curvature is undefined at
        rest).  Default 0.02.
    tortuosity_span_segments : int
        Tortuosity of a key point is measured over this many simplified
        segments on each side.  Default 2: on a fast tight arc RDP keeps a
        point every 2-3 frames, and one segment per side spans too little
        turning angle to separate an arc (tortuosity 1.3-1.5 over two
        segments per side) from gentle transitional bends (< 1.1).
    tortuosity_threshold : float
        A key point votes as a geometric key point when the path length over
        its span divided by the span's chord is at least this.  Default 1.15.
    centripetal_min_mps2 : float
        Absolute floor (m/s^2) on the adaptive peak height of ``v^2 kappa``;
        transitional motion of a robot arm stays well below 1 m/s^2.  Default 1.0.
    centripetal_mad_factor : float
        Adaptive peak height: ``median + factor * 1.4826 MAD`` of the demo's
        ``v^2 kappa`` curve (whichever of this and the floor is larger).  Default 3.
    peak_rel_height : float
        Agile interval around a peak = its width at this relative height of the
        prominence (scipy.signal.peak_widths).  Default 0.5.
    keypoint_tolerance_frames : int
        A geometric key point within this many frames of the peak interval
        counts as contained in it (RDP places points at the segment ends,
        not necessarily inside the curve's half-height width).  Default 3.
    """

    # alignment
    band_fraction: float = 0.15
    orientation_weight_m_per_rad: float = 0.0
    medoid_downsample_frames: int = 40
    medoid_max_candidates: int = 32
    medoid_band_fraction: float = 0.25
    reference_index: int | None = None
    # precise
    entropy_window_frames: int = 2
    knn_k: int = 4
    position_floor_m: float = 1e-4
    whiten: bool = True
    entropy_one_point_per_demo: bool = True
    rest_speed_mps: float = 0.01
    boundary_rest_min_weight: float = 0.05
    boundary_approach_speed_mps: float = 0.05
    rest_penalty_nats: float = 20.0
    velocity_variance_penalty_nats: float = 1.0
    valley_min_prominence_nats: float = 1.5
    valley_relative_prominence: float = 0.3
    valley_edge_fraction: float = 0.5
    valley_fast_speed_fraction: float = 0.4
    precise_max_speed_mps: float = 0.05
    valley_min_frames: int = 4
    expand_radius_m: float = 0.003
    expand_max_frames: int = 10
    # agile
    smoothing_window_frames: int = 9
    smoothing_polyorder: int = 3
    rdp_epsilon_m: float = 0.02
    pause_speed_mps: float = 0.02
    tortuosity_span_segments: int = 2
    tortuosity_threshold: float = 1.15
    centripetal_min_mps2: float = 1.0
    centripetal_mad_factor: float = 3.0
    peak_rel_height: float = 0.5
    keypoint_tolerance_frames: int = 3

    def __post_init__(self) -> None:
        positive = (
            "band_fraction medoid_band_fraction position_floor_m rest_speed_mps "
            "rdp_epsilon_m pause_speed_mps centripetal_min_mps2 expand_radius_m "
            "boundary_approach_speed_mps precise_max_speed_mps"
        ).split()
        for name in positive:
            value = getattr(self, name)
            if not (value > 0 and value < float("inf")):
                raise ValueError(f"TSDConfig.{name} must be a positive finite number, got {value!r}")
        non_negative = (
            "orientation_weight_m_per_rad rest_penalty_nats velocity_variance_penalty_nats "
            "valley_min_prominence_nats valley_relative_prominence valley_fast_speed_fraction "
            "centripetal_mad_factor"
        ).split()
        for name in non_negative:
            value = getattr(self, name)
            if not (value >= 0 and value < float("inf")):
                raise ValueError(f"TSDConfig.{name} must be a non-negative finite number, got {value!r}")
        for name in ("medoid_downsample_frames", "medoid_max_candidates", "knn_k", "valley_min_frames",
                     "smoothing_window_frames", "tortuosity_span_segments"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"TSDConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("entropy_window_frames", "expand_max_frames", "keypoint_tolerance_frames"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"TSDConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.smoothing_window_frames % 2 == 0:
            raise ValueError("TSDConfig.smoothing_window_frames must be odd, got "
                             f"{self.smoothing_window_frames}")
        if not 0 <= self.smoothing_polyorder < self.smoothing_window_frames:
            raise ValueError("TSDConfig.smoothing_polyorder must be in [0, smoothing_window_frames)")
        if self.smoothing_polyorder < 2:
            raise ValueError("TSDConfig.smoothing_polyorder must be >= 2 to estimate acceleration")
        if not 0 < self.boundary_rest_min_weight <= 1:
            raise ValueError("TSDConfig.boundary_rest_min_weight must be in (0, 1]")
        if not 0 < self.valley_edge_fraction <= 1:
            raise ValueError("TSDConfig.valley_edge_fraction must be in (0, 1]")
        if not 0 < self.peak_rel_height <= 1:
            raise ValueError("TSDConfig.peak_rel_height must be in (0, 1]")
        if self.tortuosity_threshold < 1:
            raise ValueError("TSDConfig.tortuosity_threshold must be >= 1 (a straight path has 1)")

    def min_demo_frames(self) -> int:
        """Shortest demo (frames) the detector accepts: the smoothing window and the entropy window must fit."""
        return max(self.smoothing_window_frames, 2 * self.entropy_window_frames + 1)

    def as_dict(self) -> dict:
        """Plain dict of all parameters (for logging / provenance)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
