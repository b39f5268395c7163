"""Replay chosen evaluation episodes of a policy and print what the object did around each grasp change.

The episodes are the evaluator's own (``policy.evaluate``: the same initial state and diffusion
noise for episode ``i`` of an evaluation seed), run one at a time. For every step at which the
object's grasp starts or ends it prints the gripper commands and the object's height over the
steps before, and where a grasp starts, the object's centre in the hand's frame (the offset that
``benchmarks/grasp_offsets.py`` imposes on the scripted expert); then the episode's class
(:mod:`tsdcore.phases`) and the object's final position: enough to tell a release from a slip or
a collision, and a grasp that slipped from one that started off centre.

    python benchmarks/trace_episodes.py --policy results/can/policies/B3/seed0/policy.pt \\
        --data results/can/datasets/B3.hdf5 --seed 1000 --episodes 12,25,29
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

# The object each single-object task carries: its body's name in the robosuite environment.
OBJECT_BODY = {"lift": lambda env: env.cube_body_id, "can": lambda env: env.obj_body_id["Can"],
               "square": lambda env: env.obj_body_id[env.nuts[env.nut_id].name]}
BEFORE_STEPS = 12


def trace(policy_path: str, data: str, seed: int, episode: int) -> None:
    import torch

    from policy import evaluate as ev
    from policy.model import load_policy
    from tsdcore import robomimic_io, sim

    policy, meta = load_policy(policy_path, "cpu")
    env_args = robomimic_io.read_env_args(data)
    spec = sim.task_of_env_args(env_args)
    if spec.name not in OBJECT_BODY:
        raise SystemExit(f"trace_episodes: no single carried object in task {spec.name!r}")
    job = {"env_args": env_args, "seed": seed, "max_steps": spec.max_steps, "task": spec.name}
    slot = ev._start_episode(episode, job, meta["obs_keys"], policy.cfg.n_obs_steps, [], [])
    slot.noise = torch.Generator().manual_seed(slot.env_seed)
    env, body = slot.env, OBJECT_BODY[spec.name](slot.env)
    probe = slot.phases.probe
    site = env.robots[0].eef_site_id["right"]
    log = []  # (step, gripper command, object position, held, object centre in the hand's frame)
    while not slot.done:
        obs = torch.from_numpy(np.stack([np.stack(slot.history)]))
        chunk = policy.predict_action(obs, generator=[slot.noise]).cpu().numpy()[0]
        for action in chunk:
            before = slot.steps
            ev._run_chunk(slot, action[None], meta["obs_keys"], job)
            if slot.steps > before:
                position = np.array(env.sim.data.body_xpos[body])
                hand = env.sim.data.site_xmat[site].reshape(3, 3).T @ (position - env.sim.data.site_xpos[site])
                log.append((slot.steps, float(action[-1]), position, bool(probe.carries[0].held(env)), hand))
            if slot.done:
                break
    outcome = slot.phases.outcome(slot.success)
    print(f"episode {episode}: {'success' if slot.success else outcome['phase'] + ': ' + outcome['failure']}"
          f" after {slot.steps} steps")
    for i in range(1, len(log)):
        if log[i][3] != log[i - 1][3]:
            step, _, pos, held, hand = log[i]
            window = log[max(0, i - BEFORE_STEPS): i + 1]
            print(f"  step {step}: {'grasped' if held else 'out of the gripper'} at {np.round(pos, 3)}"
                  + (f", centre in the hand's frame {np.round(hand, 3)} m" if held else ""))
            print(f"    gripper commands before: {[round(w[1], 2) for w in window]}")
            print(f"    object height before (m): {[round(float(w[2][2]), 3) for w in window]}")
    print(f"  final object position {np.round(log[-1][2], 3)}")
    env.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True)
    parser.add_argument("--data", required=True, help="demo file whose env_args define the task")
    parser.add_argument("--seed", type=int, default=1000, help="evaluation seed")
    parser.add_argument("--episodes", required=True, help="comma-separated episode numbers")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    for episode in (int(e) for e in args.episodes.split(",")):
        trace(args.policy, args.data, args.seed, episode)
    return 0


if __name__ == "__main__":
    sys.exit(main())
