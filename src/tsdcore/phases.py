"""How far an episode got, and how it failed, read from the simulator state at every control step.

Each task has an ordered list of phases (:data:`PHASES`), each a predicate on the robosuite
environment: for Can, the hand *reached* the can, *grasped* it, *lifted* it, carried it *over_bin*,
set it *in_bin* (its quadrant, at the bin's height) and *placed* it (the task's own success check,
which also wants the hand backed off). :class:`EpisodeTracker` checks every predicate after every
control step and keeps the first step at which each held. An episode's *furthest* phase is the
last of the longest run of phases, from the first, that all held at some step ("start" when the
first never did); the scripted experts pass every phase in order (tests/tsdpipe/test_scripted.py).

A failed episode (the horizon reached without success) is classed by how it ended, first match:

lost
    an object was lifted (the phase that says so) and, at the end, is neither in a gripper nor
    past the phase where it is meant to be let go: it was dropped or knocked out of the hand.
stalled
    every hand position of the last :data:`STALL_WINDOW_STEPS` steps lies within
    :data:`STALL_RADIUS_M` of their mean: the hand stood (nearly) still before the horizon.
moving
    neither: the hand was still moving when the horizon came.

Grasps are robosuite's own contact test (both finger pads touching the object's geoms).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tsdcore.sim import CONTROL_HZ

# A hand that stays within this radius (m) of its mean position for this many control steps
# (3 s at 20 Hz) has stalled.
STALL_WINDOW_STEPS = 3 * CONTROL_HZ
STALL_RADIUS_M = 0.02
# The hand (grip site) is within this distance (m) of the object's grasp point.
REACH_M = 0.04
# An object is lifted when it is this far (m) above its initial height while grasped.
LIFT_M = 0.05

FAILURE_CLASSES = ("lost", "stalled", "moving")
# The furthest phase of an episode that never completed the first one.
START = "start"


@dataclass(frozen=True)
class Carry:
    """One object carried in a task: lifted at ``lifted``, let go on purpose from ``released``
    on; ``held(env)`` says whether a gripper holds it now."""

    lifted: str
    released: str
    held: Callable


def _eef(env, robot: int = 0) -> np.ndarray:
    r = env.robots[robot]
    return np.array(env.sim.data.site_xpos[r.eef_site_id["right"]])


def _body(env, body_id: int) -> np.ndarray:
    return np.array(env.sim.data.body_xpos[body_id])


def _grasps(env, obj, robot: int = 0) -> bool:
    return bool(env._check_grasp(gripper=env.robots[robot].gripper, object_geoms=obj))


class _Probe:
    """Per-task predicates, built at the episode's initial state (for reference heights)."""

    phases: tuple[str, ...]
    carries: tuple[Carry, ...]
    n_arms = 1

    def flags(self, env) -> dict[str, bool]:
        raise NotImplementedError

    def hands(self, env) -> np.ndarray:
        return np.stack([_eef(env, i) for i in range(self.n_arms)])


class _LiftProbe(_Probe):
    phases = ("reached", "grasped", "lifted")

    def __init__(self, env):
        self.cube = env.cube_body_id
        # lifted is the task's success, which ends the episode: nothing lifted is ever lost
        self.carries = (Carry("lifted", "lifted", lambda e: _grasps(e, e.cube)),)

    def flags(self, env) -> dict[str, bool]:
        return {"reached": bool(np.linalg.norm(_eef(env) - _body(env, self.cube)) < REACH_M),
                "grasped": _grasps(env, env.cube), "lifted": bool(env._check_success())}


class _CanProbe(_Probe):
    phases = ("reached", "grasped", "lifted", "over_bin", "in_bin", "placed")

    def __init__(self, env):
        self.can_id = env.obj_body_id["Can"]
        self.can = env.objects[env.object_id]
        self.z0 = _body(env, self.can_id)[2]
        self.bin_low = env.bin2_pos[:2] - env.bin_size[:2] / 2
        self.bin_high = env.bin2_pos[:2] + env.bin_size[:2] / 2
        self.carries = (Carry("lifted", "in_bin", lambda e: _grasps(e, self.can)),)

    def flags(self, env) -> dict[str, bool]:
        can = _body(env, self.can_id)
        grasped = _grasps(env, self.can)
        return {
            "reached": bool(np.linalg.norm(_eef(env) - can) < REACH_M),
            "grasped": grasped,
            "lifted": grasped and bool(can[2] > self.z0 + LIFT_M),
            "over_bin": bool(np.all(can[:2] > self.bin_low) and np.all(can[:2] < self.bin_high)),
            "in_bin": not env.not_in_bin(can, env.object_id),
            "placed": bool(env._check_success()),
        }


class _SquareProbe(_Probe):
    phases = ("reached", "grasped", "lifted", "over_peg", "aligned", "placed")
    # centred over the peg within these (m); the nut's yaw within ALIGN_YAW_RAD of the peg's (mod 90 deg)
    OVER_PEG_M, ALIGN_M, ALIGN_YAW_RAD = 0.03, 0.01, np.radians(10.0)

    def __init__(self, env):
        self.nut = env.nuts[env.nut_id]
        self.nut_id = env.obj_body_id[self.nut.name]
        self.handle_site = env.sim.model.site_name2id(self.nut.important_sites["handle"])
        self.peg_id = env.peg1_body_id if env.nut_id == 0 else env.peg2_body_id
        self.z0 = _body(env, self.nut_id)[2]
        self.carries = (Carry("lifted", "aligned", lambda e: _grasps(e, self.nut)),)

    def flags(self, env) -> dict[str, bool]:
        nut, peg = _body(env, self.nut_id), _body(env, self.peg_id)
        handle = np.array(env.sim.data.site_xpos[self.handle_site])
        grasped = _grasps(env, self.nut)
        off = float(np.linalg.norm(nut[:2] - peg[:2]))
        R = np.array(env.sim.data.body_xmat[self.nut_id]).reshape(3, 3)
        yaw = np.arctan2(R[1, 0], R[0, 0])
        yaw_error = abs((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)
        return {
            "reached": bool(np.linalg.norm(_eef(env) - handle) < REACH_M),
            "grasped": grasped,
            "lifted": grasped and bool(nut[2] > self.z0 + LIFT_M),
            "over_peg": off < self.OVER_PEG_M,
            "aligned": off < self.ALIGN_M and yaw_error < self.ALIGN_YAW_RAD,
            "placed": bool(env._check_success()),
        }


class _TransportProbe(_Probe):
    # robot1 drops the trash while robot0 clears the lid, before the hammer's grasp
    phases = ("lid_off", "trash_in_bin", "hammer_grasped", "hammer_lifted", "handed_over", "hammer_in_bin",
              "placed")
    n_arms = 2
    LID_MOVED_M = 0.15

    def __init__(self, env):
        group = env.transport
        self.lid0 = np.array(group.lid_handle_pos)
        self.payload_z0 = float(group.payload_pos[2])
        self.carries = (
            Carry("hammer_lifted", "hammer_in_bin",
                  lambda e: _grasps(e, e.transport.payload, 0) or _grasps(e, e.transport.payload, 1)),
        )

    def flags(self, env) -> dict[str, bool]:
        group = env.transport
        by0, by1 = _grasps(env, group.payload, 0), _grasps(env, group.payload, 1)
        return {
            "lid_off": bool(np.linalg.norm(np.array(group.lid_handle_pos)[:2] - self.lid0[:2]) > self.LID_MOVED_M),
            "trash_in_bin": bool(group.trash_in_trash_bin),
            "hammer_grasped": by0,
            "hammer_lifted": (by0 or by1) and bool(group.payload_pos[2] > self.payload_z0 + LIFT_M),
            "handed_over": by1 and not by0,
            "hammer_in_bin": bool(group.payload_in_target_bin),
            "placed": bool(env._check_success()),
        }


class _ToolHangProbe(_Probe):
    phases = ("frame_grasped", "frame_lifted", "frame_in_stand", "tool_grasped", "tool_lifted", "placed")

    def __init__(self, env):
        self.frame_id, self.tool_id = env.obj_body_id["frame"], env.obj_body_id["tool"]
        self.frame_z0, self.tool_z0 = _body(env, self.frame_id)[2], _body(env, self.tool_id)[2]
        self.carries = (Carry("frame_lifted", "frame_in_stand", lambda e: _grasps(e, e.frame)),
                        Carry("tool_lifted", "placed", lambda e: _grasps(e, e.tool)))

    def flags(self, env) -> dict[str, bool]:
        frame, tool = _grasps(env, env.frame), _grasps(env, env.tool)
        return {
            "frame_grasped": frame,
            "frame_lifted": frame and bool(_body(env, self.frame_id)[2] > self.frame_z0 + LIFT_M),
            "frame_in_stand": bool(env._check_frame_assembled()),
            "tool_grasped": tool,
            "tool_lifted": tool and bool(_body(env, self.tool_id)[2] > self.tool_z0 + LIFT_M),
            "placed": bool(env._check_success()),
        }


_PROBES: dict[str, type[_Probe]] = {"lift": _LiftProbe, "can": _CanProbe, "square": _SquareProbe,
                                    "transport": _TransportProbe, "tool_hang": _ToolHangProbe}
# The ordered phases of every task.
PHASES: dict[str, tuple[str, ...]] = {task: probe.phases for task, probe in _PROBES.items()}


def phases_of(task: str) -> tuple[str, ...]:
    """The ordered phase names of ``task``; ValueError naming the known tasks otherwise."""
    if task not in PHASES:
        raise ValueError(f"no phases for task {task!r}; known: {sorted(PHASES)}")
    return PHASES[task]


def furthest_phase(task: str, first_steps: dict) -> str:
    """Last phase of the longest run, from the first, of phases with a first step (else START)."""
    furthest = START
    for name in phases_of(task):
        if first_steps.get(name) is None:
            break
        furthest = name
    return furthest


def progress(task: str, phase, success: bool) -> float:
    """Share of ``task``'s phases an episode completed: 1 for a success, else the furthest
    phase's place in the order over the number of phases (0 for START; ``reached`` of Can's six
    phases is 1/6). NaN where the episode recorded no phase (an evaluation made before phases
    were recorded) and did not succeed.

    A graded measure of the same episodes as success: two policies that fail as often, one
    before reaching the object and one after lifting it, differ in progress and not in success.
    """
    names = phases_of(task)
    if success:
        return 1.0
    if not isinstance(phase, str):
        return float("nan")
    if phase == START:
        return 0.0
    if phase not in names:
        raise ValueError(f"{phase!r} is not a phase of {task!r}; its phases: {', '.join(names)}")
    return (names.index(phase) + 1) / len(names)


def hand_spread(positions: np.ndarray) -> float:
    """Largest distance (m) of any hand position in ``positions`` (steps, arms, 3) from that arm's mean."""
    positions = np.asarray(positions, dtype=float)
    return float(np.max(np.linalg.norm(positions - positions.mean(axis=0, keepdims=True), axis=-1)))


class EpisodeTracker:
    """Phases and hand motion of one episode: build it at the initial state, call
    :meth:`update` after every control step, :meth:`outcome` at the end.

    Parameters
    ----------
    task : task id (``tsdcore.sim.TASKS``).
    env : the robosuite environment, at the episode's initial state.
    """

    def __init__(self, task: str, env):
        phases_of(task)
        self.task = task
        self.probe = _PROBES[task](env)
        self.steps = 0
        self.first_steps: dict[str, int | None] = {name: None for name in self.probe.phases}
        self.hands: deque = deque(maxlen=STALL_WINDOW_STEPS)
        self._env = env

    def update(self, env) -> None:
        """Check every phase's predicate and record the hands, after one control step."""
        self.steps += 1
        for name, holds in self.probe.flags(env).items():
            if holds and self.first_steps[name] is None:
                self.first_steps[name] = self.steps
        self.hands.append(self.probe.hands(env))

    def failure(self, success: bool) -> str | None:
        """None for a success; else the failure class (see the module docstring)."""
        if success:
            return None
        reached = [name for name, step in self.first_steps.items() if step is not None]
        for carry in self.probe.carries:
            if carry.lifted in reached and carry.released not in reached and not carry.held(self._env):
                return "lost"
        if len(self.hands) == STALL_WINDOW_STEPS and hand_spread(np.stack(self.hands)) < STALL_RADIUS_M:
            return "stalled"
        return "moving"

    def outcome(self, success: bool) -> dict:
        """The episode's record: furthest phase, first step of each phase, failure class, hand spread."""
        return {"phase": furthest_phase(self.task, self.first_steps),
                "phase_steps": dict(self.first_steps),
                "failure": self.failure(success),
                "hand_spread_m": hand_spread(np.stack(self.hands)) if self.hands else None}
