"""The scripted experts' set-point tracker on real robosuite scenes: full orientation, rotated bases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsdcore import sim
from tsdpipe.demos.scripted.core import Arm, Phase, PhaseTracker, interpolate_rotation, rotvec


def _angle_between(R0: np.ndarray, R1: np.ndarray) -> float:
    return float(np.linalg.norm(rotvec(R0.T @ R1)))


def _axis_rotation(axis, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(axis, dtype=float) * angle).as_matrix()


def test_interpolated_rotation_goes_the_shortest_way_at_the_given_share():
    R0 = _axis_rotation([0, 0, 1], 0.3)
    R1 = R0 @ _axis_rotation([1, 1, 0] / np.sqrt(2), 1.2)
    np.testing.assert_allclose(interpolate_rotation(R0, R1, 0.0), R0, atol=1e-12)
    np.testing.assert_allclose(interpolate_rotation(R0, R1, 1.0), R1, atol=1e-12)
    half = interpolate_rotation(R0, R1, 0.5)
    assert _angle_between(R0, half) == pytest.approx(0.6, abs=1e-9)
    assert _angle_between(half, R1) == pytest.approx(0.6, abs=1e-9)


def _run(env, trackers: list[PhaseTracker], steps: int) -> None:
    for _ in range(steps):
        env.step(np.concatenate([t.step() for t in trackers]))


def test_the_tracker_tilts_the_gripper_to_a_full_orientation_goal():
    env = sim.make_env(sim.env_args_for("lift"), seed=0)
    arm = Arm(env)
    start_pos, start = arm.pos(), arm.mat()
    goal = _axis_rotation([0, 1, 0], math.radians(35)) @ _axis_rotation([1, 0, 0], math.radians(-20)) @ start
    tracker = PhaseTracker(arm, [Phase("tilt", lambda: start_pos, duration=40, hold=20, grip=-1.0,
                                       orientation=lambda: goal)], np.random.default_rng(0))
    assert tracker.base_rotation is None  # the single-arm scenes' base is unrotated
    _run(env, [tracker], 60)
    assert _angle_between(arm.mat(), goal) < math.radians(3)
    assert np.linalg.norm(arm.pos() - start_pos) < 0.01


def test_a_phase_without_an_orientation_goal_keeps_the_last_full_one():
    # e.g. letting go of a held object: the hand must not turn back to pointing down meanwhile
    env = sim.make_env(sim.env_args_for("lift"), seed=0)
    arm = Arm(env)
    start_pos, start = arm.pos(), arm.mat()
    goal = _axis_rotation([0, 1, 0], math.radians(40)) @ start
    tracker = PhaseTracker(arm, [Phase("tilt", lambda: start_pos, duration=40, hold=10, grip=-1.0,
                                       orientation=lambda: goal),
                                 Phase("release", lambda: start_pos, duration=0, hold=40, grip=-1.0)],
                           np.random.default_rng(0))
    _run(env, [tracker], 90)
    assert tracker.phase.name == "release"
    assert _angle_between(arm.mat(), goal) < math.radians(3)


def test_each_arm_of_the_opposed_scene_moves_along_world_axes_despite_its_rotated_base():
    env = sim.make_env(sim.env_args_for("transport"), seed=0)
    arms = [Arm(env, robot=0), Arm(env, robot=1)]
    moves = [np.array([0.08, 0.0, 0.05]), np.array([0.0, -0.08, 0.05])]  # world frame
    starts = [a.pos() for a in arms]
    orientations = [a.mat() for a in arms]
    trackers = []
    for arm, start, move, R in zip(arms, starts, moves, orientations):
        assert arm.base_rotation() is not None
        trackers.append(PhaseTracker(arm, [Phase("move", lambda s=start, m=move: s + m, duration=40, hold=20,
                                                 grip=-1.0, orientation=lambda R=R: R)],
                                     np.random.default_rng(0)))
    _run(env, trackers, 60)
    for arm, start, move, R in zip(arms, starts, moves, orientations):
        assert np.linalg.norm(arm.pos() - (start + move)) < 0.01
        assert _angle_between(arm.mat(), R) < math.radians(3)
