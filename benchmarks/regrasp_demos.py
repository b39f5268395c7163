"""Transport demos in which robot1 sometimes closes off the hammer's handle, reopens and grasps again.

A Transport policy drops the hammer at the handover mostly because robot1 closes beside or above
the handle and robot0 lets go anyway, on the timing of robot1's close (docs/studies.md, "What a
dropped hammer is"): the scripted demos never show robot1 missing. In these demos, a share
(``--miss-share``) of the handovers first close 2-4 cm off the handle (above it, or across the
fingers), reopen, rise and grasp as the expert always does; robot0 keeps holding throughout,
since it lets go only when robot1 takes the hammer, which now comes after the real grasp. The
expert is the pipeline's (``tsdpipe.demos.scripted.tasks.TransportExpert``) with those phases
inserted in this process only, so the pipeline's demos and cache keys are untouched.

    python benchmarks/regrasp_demos.py --miss-share 0.3 --n-demos 100 --seed 0 --out /tmp/regrasp/demos.hdf5

then train and evaluate on them like any demo file (``benchmarks/recipe_study.py --tasks transport
--demos /tmp/regrasp/demos.hdf5 ...``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

# How far off the handle a missed close lands (m), and how long each step of the miss takes.
MISS_M = (0.02, 0.04)
CLOSE_STEPS, REOPEN_STEPS, RISE_STEPS, RISE_M = (9, 12), (6, 9), (8, 12), 0.03


def regrasp_expert(miss_share: float):
    """The Transport expert with a missed close before robot1's grasp in ``miss_share`` of demos."""
    from tsdpipe.demos.scripted.core import Phase
    from tsdpipe.demos.scripted.tasks import CLOSE, OPEN, TransportExpert

    class RegraspTransportExpert(TransportExpert):
        missed = held_anyway = 0  # attempts with a miss, and misses that caught the handle all the same

        def __init__(self, env, rng: np.random.Generator):
            super().__init__(env, rng)
            if rng.random() >= miss_share:
                return
            RegraspTransportExpert.missed += 1
            phases = self.trackers[1].phases
            at = [p.name for p in phases].index("approach_handle")
            approach = phases[at]
            handle = env.sim.model.geom_name2id("payload_handle")

            def count_a_catch() -> None:  # the miss closed on the handle after all
                if env._check_grasp(gripper=env.robots[1].gripper, object_geoms=env.transport.payload):
                    RegraspTransportExpert.held_anyway += 1

            def across_fingers() -> np.ndarray:  # horizontal, square to the handle
                axis = np.array(env.sim.data.geom_xmat[handle]).reshape(3, 3)[:, 2]
                side = np.array([-axis[1], axis[0], 0.0])
                return side / np.linalg.norm(side)

            size, sign, above = rng.uniform(*MISS_M), rng.choice([-1.0, 1.0]), rng.random() < 0.5
            off = (lambda: approach.target() + [0.0, 0.0, size]) if above else (
                lambda: approach.target() + sign * size * across_fingers())
            phases[at:at] = [
                replace(approach, name="approach_off", target=off),
                Phase("close_off", off, duration=0, grip=CLOSE, yaw=approach.yaw, hold=int(rng.integers(*CLOSE_STEPS))),
                Phase("reopen", off, duration=0, grip=OPEN, yaw=approach.yaw, hold=int(rng.integers(*REOPEN_STEPS)),
                      on_start=count_a_catch),
                Phase("rise", lambda: approach.target() + [0.0, 0.0, RISE_M], duration=int(rng.integers(*RISE_STEPS)),
                      grip=OPEN, yaw=approach.yaw),
            ]

    return RegraspTransportExpert


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--miss-share", type=float, default=0.3, help="share of demos with a missed close")
    parser.add_argument("--n-demos", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="demo file to write (Robomimic layout)")
    args = parser.parse_args(argv)
    if not 0.0 <= args.miss_share <= 1.0:
        parser.error(f"--miss-share {args.miss_share}: must be in [0, 1]")
    from tsdcore import robomimic_io, sim
    from tsdcore.validate import validate_demo_file
    from tsdpipe.demos.scripted import recording, tasks

    expert = regrasp_expert(args.miss_share)
    recording.EXPERTS = {**tasks.EXPERTS, "transport": expert}  # this process only
    demos, stats = recording.generate_demos("transport", args.n_demos, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    robomimic_io.write_demos(args.out, demos, sim.env_args_for("transport"),
                             file_attrs={"source": "scripted_regrasp", "expert_seed": args.seed, "task": "transport"})
    validate_demo_file(args.out, task="transport")
    stats = {**stats, "miss_share": args.miss_share, "attempts_with_a_miss": expert.missed,
             "misses_that_caught_the_handle": expert.held_anyway}
    stats.pop("lengths")
    print(json.dumps(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
