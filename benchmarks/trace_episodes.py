"""Replay chosen evaluation episodes of a policy and print what the object did around each grasp change.

The episodes are the evaluator's own (``policy.evaluate``: the same initial state and diffusion
noise for episode ``i`` of an evaluation seed), run one at a time. For every step at which the
object's grasp starts or ends it prints the gripper commands and the object's height over the
steps before, and where a grasp starts, the object's centre in the hand's frame (the offset that
``benchmarks/grasp_offsets.py`` imposes on the scripted expert); then the episode's class
(:mod:`tsdcore.phases`) and the object's final position: enough to tell a release from a slip or
a collision, and a grasp that slipped from one that started off centre.

For Transport, the hammer and both arms: which gripper holds it at each change, and both arms'
gripper commands before it (a handover that drops the hammer shows whether robot0 let go before
robot1 closed on the handle).

    python benchmarks/trace_episodes.py --policy results/can/policies/B3/seed0/policy.pt \\
        --data results/can/datasets/B3.hdf5 --seed 1000 --episodes 12,25,29
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

# The object each task carries: its body (for its position) and its geoms (for the grasp check).
OBJECT = {
    "lift": (lambda env: env.cube_body_id, lambda env, probe: env.cube),
    "can": (lambda env: env.obj_body_id["Can"], lambda env, probe: probe.can),
    "square": (lambda env: env.obj_body_id[env.nuts[env.nut_id].name], lambda env, probe: probe.nut),
    "transport": (lambda env: env.sim.model.body_name2id("payload_root"), lambda env, probe: env.transport.payload),
}
BEFORE_STEPS = 12


def trace(policy_path: str, data: str, seed: int, episode: int, max_steps: int | None = None) -> None:
    """Print what episode ``episode`` of evaluation seed ``seed`` did (up to ``max_steps``, by
    default the task's horizon)."""
    import torch

    from policy import evaluate as ev
    from policy.model import load_policy
    from tsdcore import robomimic_io, sim

    policy, meta = load_policy(policy_path, "cpu")
    env_args = robomimic_io.read_env_args(data)
    spec = sim.task_of_env_args(env_args)
    if spec.name not in OBJECT:
        raise SystemExit(f"trace_episodes: no carried object known for task {spec.name!r} "
                         f"(known: {', '.join(OBJECT)})")
    job = {"env_args": env_args, "seed": seed, "max_steps": max_steps or spec.max_steps, "task": spec.name}
    read_obs = ev._ObservationReader(meta, policy.cfg.image_keys)
    slot = ev._start_episode(episode, job, read_obs, policy.cfg.n_obs_steps, [], [])
    slot.noise = torch.Generator().manual_seed(slot.env_seed)
    env, probe = slot.env, slot.phases.probe
    body, geoms = OBJECT[spec.name][0](env), OBJECT[spec.name][1](env, probe)
    arms = len(env.robots)
    sites = [robot.eef_site_id["right"] for robot in env.robots]
    log = []  # (step, gripper command per arm, object position, held per arm, object centre in each hand's frame)
    while not slot.done:
        obs, images = ev._policy_input([slot], policy.cfg.image_keys)
        chunk = policy.predict_action(torch.from_numpy(obs), generator=[slot.noise], images=images).cpu().numpy()[0]
        for action in chunk:
            before = slot.steps
            ev._run_chunk(slot, action[None], read_obs, job)
            if slot.steps > before:
                position = np.array(env.sim.data.body_xpos[body])
                hands = [env.sim.data.site_xmat[site].reshape(3, 3).T @ (position - env.sim.data.site_xpos[site])
                         for site in sites]
                held = tuple(bool(env._check_grasp(gripper=robot.gripper, object_geoms=geoms)) for robot in env.robots)
                # an arm's action is its pose delta then its gripper command (-1 open, 1 close)
                commands = [float(action[(arm + 1) * (len(action) // arms) - 1]) for arm in range(arms)]
                log.append((slot.steps, commands, position, held, hands))
            if slot.done:
                break
    outcome = slot.phases.outcome(slot.success)
    print(f"episode {episode}: {'success' if slot.success else outcome['phase'] + ': ' + outcome['failure']}"
          f" after {slot.steps} steps")
    for i in range(1, len(log)):
        if log[i][3] != log[i - 1][3]:
            step, _, pos, held, hands = log[i]
            window = log[max(0, i - BEFORE_STEPS): i + 1]
            holders = " and ".join(f"robot{a}" for a in range(arms) if held[a])
            state = ("grasped" + (f" by {holders}" if arms > 1 else "")) if any(held) else "out of the gripper"
            # where the object is from each hand (from every hand of a two-arm task: a hand that closed
            # beside the handle shows how far off it was)
            print(f"  step {step}: {state} at {np.round(pos, 3)}" + "".join(
                f", centre in {f'robot{a}' if arms > 1 else 'the'}'s hand frame {np.round(hands[a], 3)} m"
                for a in range(arms) if held[a] or arms > 1))
            for arm in range(arms):
                label = f"robot{arm} " if arms > 1 else ""
                print(f"    {label}gripper commands before: {[round(w[1][arm], 2) for w in window]}")
            print(f"    object height before (m): {[round(float(w[2][2]), 3) for w in window]}")
    print(f"  final object position {np.round(log[-1][2], 3)}")
    env.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True)
    parser.add_argument("--data", required=True, help="demo file whose env_args define the task")
    parser.add_argument("--seed", type=int, default=1000, help="evaluation seed")
    parser.add_argument("--episodes", required=True, help="comma-separated episode numbers")
    parser.add_argument("--max-steps", type=int, default=None, help="stop an episode here (default: the horizon)")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    for episode in (int(e) for e in args.episodes.split(",")):
        trace(args.policy, args.data, args.seed, episode, args.max_steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
