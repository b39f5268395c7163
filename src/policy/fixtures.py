"""Tiny real demo files for tests and benchmarks: random-action robosuite rollouts.

Recorded through ``tsdcore.sim`` and written with ``robomimic_io.write_demos`` so they have
exactly the layout of real demo files (no mocks of robosuite).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from policy.config import PolicyConfig
from tsdcore import robomimic_io, sim


def _stack(dicts: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.stack([d[k] for d in dicts]) for k in dicts[0]}


def record_random_demos(task: str = "lift", lengths=(30, 12, 5), seed: int = 0) -> tuple[list, dict]:
    """One demo per entry of ``lengths``: smooth random actions from successive resets."""
    env_args = sim.env_args_for(task)
    env = sim.make_env(env_args, seed=seed)
    rng = np.random.default_rng(seed)
    demos = []
    try:
        for length in lengths:
            raw = env.reset()
            xml = sim.model_xml(env)
            obs_list, next_list, states, actions, rewards = [], [], [], [], []
            a = np.zeros(env.action_dim)
            for _ in range(int(length)):
                obs_list.append(sim.low_dim_obs(raw))
                states.append(sim.sim_state(env))
                a = np.clip(0.8 * a + 0.2 * rng.uniform(-1, 1, env.action_dim), -1, 1)
                raw, reward, _, _ = env.step(a)
                next_list.append(sim.low_dim_obs(raw))
                actions.append(a.copy())
                rewards.append(float(reward))
            dones = np.zeros(int(length), dtype=np.int64)
            dones[-1] = 1
            demos.append(robomimic_io.Demo(actions=np.array(actions), states=np.array(states),
                                           obs=_stack(obs_list), next_obs=_stack(next_list),
                                           rewards=np.array(rewards), dones=dones, model_file=xml))
    finally:
        env.close()
    return demos, env_args


def write_random_demo_file(path: str | Path, task: str = "lift", lengths=(30, 12, 5), seed: int = 0) -> Path:
    demos, env_args = record_random_demos(task, lengths, seed)
    robomimic_io.write_demos(path, demos, env_args)
    return Path(path)


def tiny_config(**overrides) -> PolicyConfig:
    """A network small enough for tests to train in a second or two."""
    values = dict(down_dims=(16, 32), n_groups=8, diffusion_step_embed_dim=16, batch_size=16,
                  train_steps=12, checkpoint_every=4, log_every=3, lr_warmup_steps=3,
                  num_inference_steps=4, device="cpu")
    values.update(overrides)
    return PolicyConfig.from_dict(values)
