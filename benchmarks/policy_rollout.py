"""Rollout throughput of the policy vs the raw environment step rate of the same task.

Raw rate: one env of the task (``--task``, default Lift) stepping random actions (no policy).
Rollout: ``policy.evaluate`` with K lockstep envs in one worker, DDIM inference batched over
them, ``--episodes-per-env`` episodes per environment (environments are reused across
episodes). Prints the policy time as a share of env time (goal <= 0.30) and the end-to-end rate
(env steps over the whole wall time, set-up included) as a share of the raw rate (goal >= 0.75).
The policy is the default CPU config with an untrained network (inference cost does not depend
on the weights).

    python benchmarks/policy_rollout.py [--task lift] [--envs 16] [--steps 80] [--episodes-per-env 3]
                                        [--threads 1] [--set key=value]
"""

from __future__ import annotations

import argparse
import sys
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from policy.config import load_config
from tsdcore.settings import parse_assignments as parse_set
from policy.evaluate import evaluate
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import write_random_demo_file  # noqa: E402  (the tests' random-action demo files)
from policy.train import train
from tsdcore import robomimic_io, sim


def raw_env_rate(env_args: dict, steps: int) -> float:
    env = sim.make_env(env_args, seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        raw, _, _, _ = env.step(rng.uniform(-1, 1, env.action_dim))
        sim.low_dim_obs(raw)
        sim.is_success(env)
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="lift", choices=sorted(sim.TASKS))
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--steps", type=int, default=80, help="control steps per episode")
    parser.add_argument("--episodes-per-env", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        data = write_random_demo_file(Path(tmp) / "demos.hdf5", args.task, lengths=(60, 60))
        cfg = load_config(None, {"train_steps": 0, "checkpoint_every": 0, **parse_set(args.set)})
        train(cfg, data, Path(tmp) / "run", progress=False)
        env_args = robomimic_io.read_env_args(data)
        raw = raw_env_rate(env_args, 300)
        print(json.dumps({"raw_env_steps_per_s": round(raw, 1)}))
        for k in args.envs:
            episodes = k * args.episodes_per_env
            s = evaluate(Path(tmp) / "run" / "policy.pt", data, episodes=episodes, seed=0, workers=1,
                         envs_per_worker=k, max_steps=args.steps, device="auto")
            # evaluate sets torch threads to cpu_count per worker; restore for the next row
            torch.set_num_threads(args.threads)
            print(json.dumps({
                "envs_lockstep": k, "ddim_steps": s["num_inference_steps"], "down_dims": cfg.down_dims,
                "rollout_env_steps_per_s": round(s["env_steps"] / (s["policy_s"] + s["env_s"]), 1),
                "env_only_steps_per_s": round(s["env_steps"] / s["env_s"], 1),
                "policy_s_per_call": round(s["policy_s"] / s["inference_calls"], 4),
                "policy_over_env_time": round(s["policy_over_env_time"], 3),
                "policy_time_share": round(s["policy_time_share"], 3),
                "env_setup_s_per_episode": round(s["env_setup_s"] / episodes, 3),
                "end_to_end_env_steps_per_s": round(s["env_steps"] / s["wall_s"], 1),
                "end_to_end_over_raw": round(s["env_steps"] / s["wall_s"] / raw, 3),
            }))


if __name__ == "__main__":
    main()
