"""Phases and failure classes on real robosuite episodes: a scripted Can demo, and hand-made
failures built from it (cut before its grasp, the gripper opened in mid-air, a hand that keeps
moving, zero actions from the start). Every scripted task's demos passing every phase in order is
checked in tests/tsdpipe/test_scripted.py."""

from __future__ import annotations

import numpy as np
import pytest

from tsdcore import phases, sim
from tsdpipe.demos.scripted import generate_demos

HORIZON = 300


@pytest.fixture(scope="module")
def can():
    demos, _ = generate_demos("can", 1, 3, progress=False)
    env = sim.make_env(sim.env_args_for("can"), seed=0)
    yield env, demos[0]
    env.close()


def _episode(env, demo, actions: np.ndarray, horizon: int = HORIZON) -> dict:
    """Run ``actions`` from the demo's initial state (zeros after them) until success or ``horizon``."""
    sim.restore(env, demo.model_file, demo.states[0])
    tracker = phases.EpisodeTracker("can", env)
    success = False
    for t in range(horizon):
        env.step(actions[t] if t < len(actions) else np.zeros(7))
        tracker.update(env)
        if sim.is_success(env):
            success = True
            break
    return tracker.outcome(success)


@pytest.fixture(scope="module")
def demo_phases(can):
    env, demo = can
    return _episode(env, demo, demo.actions)


def test_the_scripted_demo_passes_every_phase_in_order(demo_phases):
    assert demo_phases["phase"] == "placed" and demo_phases["failure"] is None
    assert phases.progress("can", demo_phases["phase"], True) == 1.0
    steps = [demo_phases["phase_steps"][name] for name in phases.PHASES["can"]]
    assert all(s is not None for s in steps) and steps == sorted(steps)


def test_a_demo_cut_before_its_grasp_stalls_after_reaching(can, demo_phases):
    env, demo = can
    outcome = _episode(env, demo, demo.actions[: demo_phases["phase_steps"]["grasped"] - 8])
    assert outcome["phase"] == "reached" and outcome["failure"] == "stalled"
    assert outcome["phase_steps"]["grasped"] is None
    assert phases.progress("can", outcome["phase"], False) == pytest.approx(1 / 6)  # reached, of six


def test_a_gripper_opened_in_mid_air_loses_the_can(can, demo_phases):
    env, demo = can
    lifted = demo_phases["phase_steps"]["lifted"]
    opened = np.zeros((40, 7))
    opened[:, 6] = -1.0  # open, hand still
    outcome = _episode(env, demo, np.concatenate([demo.actions[: lifted + 10], opened]))
    assert outcome["phase"] == "lifted" and outcome["failure"] == "lost"
    assert phases.progress("can", outcome["phase"], False) == pytest.approx(3 / 6)


def test_a_hand_that_keeps_moving_times_out_moving(can, demo_phases):
    env, demo = can
    t = np.arange(HORIZON)
    circling = np.zeros((HORIZON, 7))
    circling[:, 0], circling[:, 1] = 0.3 * np.cos(t / 10), 0.3 * np.sin(t / 10)  # a 15 cm circle, forever
    outcome = _episode(env, demo, circling)
    assert outcome["failure"] == "moving" and outcome["hand_spread_m"] > phases.STALL_RADIUS_M


def test_zero_actions_stall_at_the_start(can):
    env, demo = can
    outcome = _episode(env, demo, np.zeros((0, 7)))
    assert outcome["phase"] == phases.START and outcome["failure"] == "stalled"
    assert outcome["hand_spread_m"] < 1e-3
    assert phases.progress("can", outcome["phase"], False) == 0.0


def test_progress_is_the_share_of_phases_completed():
    assert [phases.progress("lift", p, False) for p in (phases.START, "reached", "grasped")] == [0, 1 / 3, 2 / 3]
    assert phases.progress("lift", phases.START, True) == 1.0  # a success completed the task
    assert np.isnan(phases.progress("can", None, False))  # recorded before phases were
    with pytest.raises(ValueError, match="'over_bin' is not a phase of 'lift'"):
        phases.progress("lift", "over_bin", False)


def test_furthest_phase_is_the_end_of_the_first_unbroken_run():
    steps = {"reached": 3, "grasped": None, "lifted": 9, "over_bin": None, "in_bin": None, "placed": None}
    assert phases.furthest_phase("can", steps) == "reached"
    assert phases.furthest_phase("can", {**steps, "reached": None}) == phases.START
    assert phases.furthest_phase("lift", {"reached": 1, "grasped": 2, "lifted": 3}) == "lifted"


def test_hand_spread_is_the_largest_distance_from_the_mean():
    positions = np.zeros((4, 1, 3))
    positions[0, 0, 0] = 0.04  # mean x 0.01: the outlier is 0.03 m from it
    assert phases.hand_spread(positions) == pytest.approx(0.03)


def test_an_unknown_task_is_refused_by_name():
    with pytest.raises(ValueError, match="no phases for task 'stack'"):
        phases.phases_of("stack")
