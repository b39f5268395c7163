"""Scripted demonstrator: success, Robomimic layout, determinism and bit-exact replay.

Real robosuite; each implemented task generates 2 demos once per module (a few seconds each) and
replays them.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
import robosuite

from tsdcore import phases, sim
from tsdpipe.demos.scripted import EXPERTS, generate_demos, replay_check

SEED = 7
TASKS = sorted(sim.TASKS)
REQUIRED_OBS = ("object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")
pytestmark = pytest.mark.slow  # robosuite generation and replay of every task's demos


@pytest.fixture(scope="module", params=TASKS)
def generated(request):
    task = request.param
    demos, stats = generate_demos(task, 2, SEED, progress=False)
    return task, demos, stats


def test_successful_demos_and_stats(generated):
    task, demos, stats = generated
    assert len(demos) == 2
    assert stats["task"] == task and stats["seed"] == SEED
    assert stats["successes"] == 2 and stats["attempts"] >= 2
    assert stats["success_rate"] == pytest.approx(2 / stats["attempts"])
    assert stats["lengths"] == [d.num_samples for d in demos]
    assert stats["mean_length"] == pytest.approx(np.mean(stats["lengths"]))
    for demo in demos:
        assert 0 < demo.num_samples <= sim.task_spec(task).max_steps
        assert demo.model_file.startswith("<mujoco")
        # assets named relative to robosuite, not by the path of this install (the same bytes anywhere)
        assert 'file="robosuite/models/assets/' in demo.model_file
        assert os.path.dirname(robosuite.__file__) not in demo.model_file
        assert "expert_seed" in demo.attrs


def test_layout(generated):
    task, demos, _ = generated
    spec = sim.task_spec(task)
    for demo in demos:
        T = demo.num_samples
        assert demo.actions.shape == (T, spec.action_dim)
        assert np.all(np.abs(demo.actions) <= 1.0) and np.all(np.isfinite(demo.actions))
        assert demo.states.ndim == 2 and demo.states.shape[0] == T
        assert demo.rewards.shape == (T,)
        assert demo.dones.shape == (T,) and demo.dones[-1] == 1 and demo.dones[:-1].sum() == 0
        assert set(REQUIRED_OBS) <= set(demo.obs)
        assert set(demo.obs) == set(demo.next_obs)
        for key in demo.obs:
            assert demo.obs[key].shape[0] == T and demo.next_obs[key].shape[0] == T
            np.testing.assert_array_equal(demo.next_obs[key][:-1], demo.obs[key][1:])


def test_replay_reproduces_each_demo_passes_every_phase_in_order_and_ends_in_success(generated):
    # the pipeline's own replay check (one fresh environment for both demos): every recorded
    # state and observation bit for bit, success at the end, and the failure taxonomy's
    # predicates (tsdcore/phases.py) on the experts' own demos
    task, demos, _ = generated
    report = replay_check(demos, sim.env_args_for(task))
    assert report["replay_success_share"] == 1.0, report
    assert report["failures"] == [] and report["replayed"] == 2 and report["reproduced"] == 2, report
    for record in report["per_demo"]:
        assert record["first_mismatch"] is None and record["success_at_end"], (task, record)
        steps = [record["phase_steps"][name] for name in phases.phases_of(task)]
        assert record["phase"] == phases.phases_of(task)[-1], (task, record)
        assert steps == sorted(steps), (task, record["phase_steps"])


@pytest.mark.parametrize("generated", ["lift"], indirect=True)
def test_replay_check_reports_where_a_replay_departs_from_its_recording(generated):
    _, demos, _ = generated
    demo = demos[0]
    step = demo.num_samples // 2
    actions = demo.actions.copy()
    actions[step] = -actions[step]  # the recording no longer follows from its own actions
    report = replay_check([dataclasses.replace(demo, actions=actions), demo], sim.env_args_for("lift"))
    assert report["reproduced"] == 1
    # the observation after the changed action differs first, then the state before the next one
    assert [r["first_mismatch"] for r in report["per_demo"]] == [step, None]


# Regenerated in full, stats included; transport and tool_hang (the slowest experts) their first demo.
FULL_RERUN = ("lift", "can", "square")


def test_deterministic(generated):
    task, demos, stats = generated
    # the same (task, seed) again: its demos must be the same bit for bit
    again, again_stats = generate_demos(task, len(demos) if task in FULL_RERUN else 1, SEED, progress=False)
    if task in FULL_RERUN:
        assert again_stats == stats
    else:
        assert again_stats["attempts"] == demos[0].attrs["attempt"] + 1
    for x, y in zip(again, demos):
        np.testing.assert_array_equal(x.actions, y.actions)
        np.testing.assert_array_equal(x.states, y.states)
        np.testing.assert_array_equal(x.obs["robot0_eef_pos"], y.obs["robot0_eef_pos"])
        assert x.model_file == y.model_file


def test_unknown_task():
    with pytest.raises(ValueError):
        generate_demos("no_such_task", 1, 0, progress=False)


def test_every_task_has_an_expert():
    assert set(EXPERTS) == set(sim.TASKS)


def test_runtime_error_when_attempts_run_out():
    with pytest.raises(RuntimeError, match="successful demos"):
        generate_demos("lift", 1, 0, max_attempts=0, progress=False)
