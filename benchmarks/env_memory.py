"""Memory of one evaluation worker: resident MB of a process holding N environments of a task.

An evaluation worker runs up to 32 episodes in lockstep (policy.evaluate), one environment each,
so its memory grows with the environments it holds; this prints, per task, the resident memory
after building and resetting 1 and ``--envs`` environments and the growth per environment.

    python benchmarks/env_memory.py --tasks lift,can,square,tool_hang,transport --envs 5
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import resource
import sys


def _resident_mb() -> float:
    """This process's resident memory (MB), from /proc."""
    with open("/proc/self/statm") as statm:
        pages = int(statm.read().split()[1])
    return pages * resource.getpagesize() / 2**20


def measure(task: str, envs: int, queue) -> None:
    """Build ``envs`` environments of ``task`` one by one, reset each, and put the resident MB."""
    from tsdcore import sim

    args = sim.env_args_for(task)
    held, resident = [], []
    for i in range(envs):
        env = sim.make_env(args)
        sim.reset_to_seed(env, 10_000 + i)
        held.append(env)
        resident.append(_resident_mb())
    queue.put(resident)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="lift,can,square,tool_hang,transport")
    parser.add_argument("--envs", type=int, default=5)
    args = parser.parse_args(argv)
    if args.envs < 2:
        parser.error("--envs must be >= 2 (the growth per environment needs two points)")
    context = multiprocessing.get_context("spawn")  # a fresh process per task: nothing shared
    for task in args.tasks.split(","):
        queue = context.Queue()
        process = context.Process(target=measure, args=(task, args.envs, queue))
        process.start()
        resident = queue.get()
        process.join()
        per_env = (resident[-1] - resident[0]) / (args.envs - 1)
        print(json.dumps({"task": task, "envs": args.envs, "resident_mb_1_env": round(resident[0]),
                          f"resident_mb_{args.envs}_envs": round(resident[-1]),
                          "mb_per_env": round(per_env, 1)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
