"""Scripted expert floors: attempts that succeed, demo lengths and replays, per (task, seed).

Every attempt of the expert is run (``tsdpipe.demos.scripted.record_demo``, the environment's own
success check), not only until enough demos are kept, so the success share is over all
attempts; the kept demos are then replayed from their recorded initial states on a fresh
environment (``replay_check``). One JSON line per seed:

    python benchmarks/expert_floors.py --task transport --attempts 15 --seeds 0,1
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def floors(task: str, attempts: int, seed: int) -> dict:
    from tsdcore import sim
    from tsdpipe.demos.scripted import env_seed, expert_seed, record_demo, replay_check

    started = time.perf_counter()
    env = sim.make_env(sim.env_args_for(task), seed=env_seed(task, seed))
    kept, failed = [], []
    try:
        for attempt in range(attempts):
            demo, _ = record_demo(env, task, expert_seed(task, seed, attempt))
            if demo is None:
                failed.append(attempt)
            else:
                kept.append(demo)
            print(f"[floors] {task} seed {seed}: attempt {attempt + 1}/{attempts}, {len(kept)} succeeded",
                  file=sys.stderr, flush=True)
    finally:
        env.close()
    lengths = [d.num_samples for d in kept]
    replay = replay_check(kept, sim.env_args_for(task)) if kept else {"replayed": 0, "succeeded": 0, "failures": []}
    return {"task": task, "seed": seed, "attempts": attempts, "successes": len(kept),
            "success_rate": round(len(kept) / attempts, 4) if attempts else 0.0, "failed_attempts": failed,
            "length_mean": round(float(np.mean(lengths)), 1) if lengths else None,
            "length_std": round(float(np.std(lengths)), 1) if lengths else None,
            "length_min": min(lengths, default=None), "length_max": max(lengths, default=None),
            "replayed": replay["replayed"], "replay_succeeded": replay["succeeded"],
            "replay_failures": replay["failures"], "wall_s": round(time.perf_counter() - started, 1)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--attempts", type=int, default=15)
    parser.add_argument("--seeds", default="0,1", help="comma-separated")
    args = parser.parse_args(argv)
    for seed in (int(s) for s in args.seeds.split(",")):
        print(json.dumps(floors(args.task, args.attempts, seed)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
