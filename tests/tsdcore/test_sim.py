"""Environment reuse: ``sim.reset_to_seed`` gives a state that depends on the seed alone."""

import numpy as np
import pytest

from tsdcore import sim


def _rollout(env, seed: int, steps: int = 15) -> np.ndarray:
    """Sim states of ``steps`` seeded random actions from the initial state of ``seed``."""
    sim.reset_to_seed(env, seed)
    rng = np.random.default_rng(seed)
    states = [sim.sim_state(env)]
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, env.action_dim))
        states.append(sim.sim_state(env))
    return np.stack(states)


@pytest.mark.parametrize("task", ["lift", "can", "square"])
def test_reused_environment_matches_a_fresh_one(task):
    args = sim.env_args_for(task)
    reused = sim.make_env(args, seed=1)
    _rollout(reused, 7)  # an earlier episode, from another initial state
    fresh = sim.make_env(args, seed=2)
    try:
        expected, got = _rollout(fresh, 5), _rollout(reused, 5)
        np.testing.assert_array_equal(got, expected)
        assert not np.array_equal(_rollout(fresh, 6)[0], expected[0])  # the seed matters
    finally:
        reused.close()
        fresh.close()


def test_lift_needs_its_model_rebuilt():
    """Lift draws its cube's size when the model is built: a soft reset keeps the old cube."""
    assert sim.task_spec("lift").model_from_seed
    env = sim.make_env(sim.env_args_for("lift"), seed=1)
    try:
        reference = _rollout(env, 5, steps=0)[0]
        _rollout(env, 8, steps=0)
        env.rng.bit_generator.state = np.random.default_rng(5).bit_generator.state
        env.hard_reset = False
        env.reset()
        assert not np.array_equal(sim.sim_state(env), reference)
    finally:
        env.close()


@pytest.mark.parametrize("task", ["can", "square", "tool_hang"])
def test_the_first_observation_of_an_episode_is_complete(task):
    """robosuite's reset leaves the object-to-hand observables at zero; reset_to_seed's
    observation has them, as the first frame of a demo started through restore has."""
    env = sim.make_env(sim.env_args_for(task), seed=0)
    try:
        env.rng.bit_generator.state = np.random.default_rng(3).bit_generator.state
        bare = sim.low_dim_obs(env.reset())["object"]
        first = sim.low_dim_obs(sim.reset_to_seed(env, 3))["object"]
        assert not bare[:7].any() and first[:7].any()  # the hand-relative position and quaternion
        np.testing.assert_array_equal(sim.low_dim_obs(env._get_observations(force_update=True))["object"], first)
        # the recorder's path (a scene rebuilt from its XML: equal to float32 precision)
        np.testing.assert_allclose(sim.restore(env, sim.model_xml(env), sim.sim_state(env))["object"], first,
                                   atol=1e-6)
    finally:
        env.close()
