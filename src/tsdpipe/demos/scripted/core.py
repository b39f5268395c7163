"""Building blocks of the scripted demonstrator: geometry, a time-parametrised Cartesian
reference (minimum-jerk progress + smooth via-point bumps, yaw or full orientation) and a
proportional OSC set-point tracker.

The OSC_POSE delta controller moves its set-point to ``eef + 0.05 m * a[:3]`` and rotates the
orientation set-point by ``0.5 rad * a[3:6]`` (axis-angle), both in the robot's base frame. The
single-arm Panda scenes have an unrotated base (base frame = world frame); the two-arm
"opposed" scenes turn each base by +-90 deg about z, so the tracker rotates its world-frame
deltas into the arm's base frame. With kp=150 and critical damping the hand settles at a steady
speed of about ``0.31 * offset`` per 50 ms control step, so the tracker feeds forward ``~3.2 x``
the reference's per-step displacement and adds a proportional term on the tracking error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from tsdcore import sim

# Orientation of the grip site when the gripper points straight down at yaw 0: site x axis
# (the finger closing axis) along world +y, site y along world +x, site z (approach) down.
R_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Steady state of the OSC loop: displacement per step ~= FF_GAIN^-1 * set-point offset.
FF_GAIN = 3.2


def rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotvec(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (log map)."""
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    s = math.sin(angle)
    if s < 1e-6:  # angle ~ pi: axis from the symmetric part
        axis = np.sqrt(np.clip((np.diag(R) + 1.0) / 2.0, 0.0, None))
        return axis * angle
    return w * (angle / (2.0 * s))


def wrap(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return float((a + math.pi) % (2.0 * math.pi) - math.pi)


def nearest_equivalent(target: float, reference: float, period: float) -> float:
    """``target + k*period`` closest to ``reference``."""
    return float(target + period * round((reference - target) / period))


def yaw_of_mat(R: np.ndarray) -> float:
    """Heading of a body's local x axis in the world xy plane."""
    return float(math.atan2(R[1, 0], R[0, 0]))


def closing_axis(yaw: float) -> np.ndarray:
    """World direction of the finger closing axis of a down-pointing gripper at ``yaw``."""
    return np.array([-math.sin(yaw), math.cos(yaw), 0.0])


def gripper_yaw(R_site: np.ndarray) -> float:
    """Yaw of the grip site, so that ``R_site ~= rot_z(yaw) @ R_DOWN``."""
    x = R_site[:, 0]
    return float(math.atan2(-x[0], x[1]))


def interpolate_rotation(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """Rotation ``s`` of the way from ``R0`` to ``R1`` along the shortest arc (s in [0, 1])."""
    step = Rotation.from_matrix(R0.T @ R1).as_rotvec()
    return R0 @ Rotation.from_rotvec(s * step).as_matrix()


def minimum_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass
class Arm:
    """Accessors of one arm of a robosuite env (grip site pose)."""

    env: object
    robot: int = 0
    arm: str = "right"

    @property
    def site_id(self) -> int:
        return self.env.robots[self.robot].eef_site_id[self.arm]

    def pos(self) -> np.ndarray:
        return np.array(self.env.sim.data.site_xpos[self.site_id])

    def mat(self) -> np.ndarray:
        return np.array(self.env.sim.data.site_xmat[self.site_id]).reshape(3, 3)

    def yaw(self) -> float:
        return gripper_yaw(self.mat())

    def base_rotation(self) -> np.ndarray | None:
        """World-from-base rotation of the arm's robot; None where the base is unrotated."""
        R = np.asarray(self.env.robots[self.robot].base_ori, dtype=float).reshape(3, 3)
        return None if np.allclose(R, np.eye(3), atol=1e-9) else R


@dataclass
class Phase:
    """One segment of the reference: from the pose at phase start to ``target()``.

    target : eef position goal, re-evaluated every step (closed loop on object poses).
    yaw : gripper yaw goal (re-evaluated every step); None keeps the yaw at phase start.
    orientation : grip-site orientation goal, a world-frame rotation matrix (re-evaluated every
        step); when given it replaces ``yaw``, and the orientation moves along the shortest arc.
        A later phase with neither ``yaw`` nor ``orientation`` keeps the last orientation reached
        this way (a held object is let go without turning the hand back to pointing down).
    duration : control steps of the minimum-jerk progress from start to target.
    hold : steps spent at the target after ``duration``.
    grip : gripper command (-1 open, +1 close).
    bump, bump2 : via-point offsets added as ``sin(pi s) * bump + sin(2 pi s) * bump2``
        (zero and with zero velocity at both ends, s the progress).
    warp : time warp exponent of the progress (peak speed earlier < 1 < later).
    until : optional condition; the phase holds (up to ``max_wait`` extra steps) until it holds.
    noise : standard deviation of the (low-pass filtered) action noise on the position part.
    gain : proportional gain on the position tracking error (per step, in set-point units).
    """

    name: str
    target: Callable[[], np.ndarray]
    duration: int
    grip: float
    yaw: Callable[[], float] | None = None
    orientation: Callable[[], np.ndarray] | None = None
    hold: int = 0
    bump: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bump2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    warp: float = 1.0
    until: Callable[[], bool] | None = None
    max_wait: int = 0
    noise: float = 0.0
    gain: float = 1.3
    yaw_gain: float = 1.2
    on_start: Callable[[], None] | None = None


class PhaseTracker:
    """Runs a list of phases for one arm, producing the 7 arm action entries each step."""

    def __init__(self, arm: Arm, phases: list[Phase], rng: np.random.Generator, *, noise_alpha: float = 0.7):
        self.arm = arm
        self.phases = list(phases)
        self.rng = rng
        self.index = -1
        self.k = 0
        self.noise_state = np.zeros(6)
        self.noise_alpha = noise_alpha
        self.grip = -1.0
        self.yaw_ref: float | None = None  # yaw reference carried over from phase to phase
        self.R_ref: np.ndarray | None = None  # orientation reference carried over likewise
        self.full_orientation = False  # the last orientation goal was a full one (kept by later phases)
        self.base_rotation = arm.base_rotation()
        self._start_phase(0)

    @property
    def finished(self) -> bool:
        return self.index >= len(self.phases)

    @property
    def phase(self) -> Phase | None:
        return None if self.finished else self.phases[self.index]

    def _start_phase(self, index: int) -> None:
        self.index = index
        self.k = 0
        if self.finished:
            return
        ph = self.phases[index]
        if ph.on_start is not None:
            ph.on_start()
        self.p0 = self.arm.pos()
        self.yaw0 = self.arm.yaw() if self.yaw_ref is None else self.yaw_ref
        self.yaw_ref = self.yaw0
        self.R0 = self.arm.mat() if self.R_ref is None else self.R_ref

    def _reference(self, ph: Phase, k: int, target: np.ndarray, yaw_target: float) -> tuple[np.ndarray, float]:
        u = min(k / max(ph.duration, 1), 1.0)
        s = minimum_jerk(u**ph.warp)
        p = self.p0 + s * (target - self.p0) + math.sin(math.pi * s) * ph.bump + math.sin(2 * math.pi * s) * ph.bump2
        yaw = self.yaw0 + s * (yaw_target - self.yaw0)
        return p, yaw

    def step(self) -> np.ndarray:
        """The arm's action for this control step (7 entries), advancing the phase clock."""
        # advance phases whose time is up
        while not self.finished:
            ph = self.phases[self.index]
            if self.k < ph.duration + ph.hold:
                break
            if ph.until is not None and not ph.until() and self.k < ph.duration + ph.hold + ph.max_wait:
                break
            self._start_phase(self.index + 1)
        if self.finished:
            # keep still at the last pose
            return np.concatenate([np.zeros(6), [self.grip]])
        ph = self.phases[self.index]
        target = np.asarray(ph.target(), dtype=float)
        yaw_target = self.yaw0 if ph.yaw is None else nearest_equivalent(ph.yaw(), self.yaw0, 2 * math.pi)
        p_ref, yaw_ref = self._reference(ph, self.k, target, yaw_target)
        p_next, _ = self._reference(ph, self.k + 1, target, yaw_target)
        self.yaw_ref = yaw_ref
        pos = self.arm.pos()
        offset = FF_GAIN * (p_next - p_ref) + ph.gain * (p_ref - pos)
        a_pos = offset / sim.OSC_POSITION_SCALE_M
        if ph.orientation is None and ph.yaw is None and self.full_orientation:
            R_des = self.R_ref  # after a full-orientation phase, a phase that sets none keeps it
        elif ph.orientation is None:
            R_des = rot_z(yaw_ref) @ R_DOWN
            self.full_orientation = False
        else:  # full orientation: the yaw reference follows it, for a later yaw-only phase
            u = min(self.k / max(ph.duration, 1), 1.0)
            R_des = interpolate_rotation(self.R0, np.asarray(ph.orientation(), dtype=float), minimum_jerk(u**ph.warp))
            self.yaw_ref = gripper_yaw(R_des)
            self.full_orientation = True
        self.R_ref = R_des
        err = rotvec(R_des @ self.arm.mat().T)
        a_rot = ph.yaw_gain * err / sim.OSC_ROTATION_SCALE_RAD
        # human-like tremor: low-pass filtered noise
        self.noise_state = self.noise_alpha * self.noise_state + math.sqrt(1 - self.noise_alpha**2) * self.rng.normal(size=6)
        a_pos = a_pos + ph.noise * self.noise_state[:3]
        a_rot = a_rot + 0.3 * ph.noise * self.noise_state[3:]
        if self.base_rotation is not None:  # world-frame deltas into the arm's base frame
            a_pos, a_rot = self.base_rotation.T @ a_pos, self.base_rotation.T @ a_rot
        self.grip = ph.grip
        self.k += 1
        return np.concatenate([a_pos, a_rot, [ph.grip]])


def hover_bump(rng: np.random.Generator, start: np.ndarray, end: np.ndarray, *, lateral: float, up: float) -> tuple[np.ndarray, np.ndarray]:
    """Random via-point offsets for a transit from ``start`` to ``end``: a sideways/upward arc
    and a smaller S-shaped second component (one or two effective via points)."""
    d = end - start
    horiz = np.array([d[0], d[1], 0.0])
    n = np.linalg.norm(horiz)
    side = np.array([-horiz[1], horiz[0], 0.0]) / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])
    bump = side * rng.uniform(-lateral, lateral) + np.array([0.0, 0.0, rng.uniform(0.0, up)])
    bump2 = side * rng.uniform(-0.4 * lateral, 0.4 * lateral) * (rng.random() < 0.5)
    return bump, bump2


def transit_duration(rng: np.random.Generator, distance: float, peak_speed: float, *, lo: int, hi: int) -> int:
    """Steps of a minimum-jerk move of ``distance`` metres with the given peak speed (m/s)."""
    steps = 1.875 * distance / (peak_speed / sim.CONTROL_HZ)
    return int(np.clip(round(steps * rng.uniform(0.9, 1.1)), lo, hi))
