"""How far off the can's centre may a grasp close before the carry loses the can?

The Can expert (``tsdpipe.demos.scripted.tasks.CanExpert``) aims its grasp at the can's centre.
Here every position it reads of the can is shifted by a fixed offset (world frame, m), so the
hand descends, closes and lifts that far off centre, and then carries the can as a demo does.
Each offset runs the same ``--attempts`` scenes (one environment seed), each to success or the
task's horizon, classed by :mod:`tsdcore.phases`; the table gives the outcomes and the mean
centre of the can in the hand's frame when the grasp started (what ``trace_episodes.py`` prints
for a policy's grasps).

    python benchmarks/grasp_offsets.py --offsets "0,0,0;0.015,0,0;0.025,0,0;0,0.025,0" --attempts 5
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np


def run_offset(offset: np.ndarray, attempts: int, seed: int) -> tuple[Counter, np.ndarray]:
    """Outcome classes of ``attempts`` shifted grasps, and the mean can centre in the hand's frame."""
    from tsdcore import phases, sim
    from tsdpipe.demos.scripted import tasks

    env = sim.make_env(sim.env_args_for("can"), seed=seed)
    site = env.robots[0].eef_site_id["right"]
    true_position = tasks._body_pos
    outcomes, centres = Counter(), []
    try:
        for attempt in range(attempts):
            env.reset()
            can = env.obj_body_id["Can"]
            tasks._body_pos = lambda e, body: true_position(e, body) + (offset if body == can else 0.0)
            expert = tasks.CanExpert(env, np.random.default_rng(seed + attempt))
            tracker = phases.EpisodeTracker("can", env)
            success, centre = False, None
            for _ in range(sim.task_spec("can").max_steps):
                env.step(np.clip(np.asarray(expert.act(), dtype=np.float64), -1.0, 1.0))
                tracker.update(env)
                if centre is None and tracker.probe.carries[0].held(env):
                    hand = env.sim.data.site_xmat[site].reshape(3, 3)
                    centre = hand.T @ (true_position(env, can) - env.sim.data.site_xpos[site])
                    centres.append(centre)
                if sim.is_success(env):
                    success = True
                    break
            record = tracker.outcome(success)
            outcomes["success" if success else f"{record['phase']}: {record['failure']}"] += 1
    finally:
        tasks._body_pos = true_position
        env.close()
    return outcomes, (np.mean(centres, axis=0) if centres else np.full(3, np.nan))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--offsets", default="0,0,0;0.015,0,0;0.025,0,0;0,0.015,0;0,0.025,0;0,0,0.035",
                        help="semicolon-separated x,y,z shifts of the grasp point (world frame, m)")
    parser.add_argument("--attempts", type=int, default=5)
    parser.add_argument("--seed", type=int, default=123, help="environment seed (the same scenes for every offset)")
    args = parser.parse_args(argv)
    print(f"{'offset x, y, z (m)':>22}  {'centre in hand frame (m)':>26}  outcomes of {args.attempts}")
    for text in args.offsets.split(";"):
        offset = np.array([float(v) for v in text.split(",")])
        if offset.shape != (3,):
            parser.error(f"--offsets: {text!r} is not x,y,z")
        outcomes, centre = run_offset(offset, args.attempts, args.seed)
        shown = [np.array2string(np.round(v, 3) + 0.0, precision=3, suppress_small=True) for v in (offset, centre)]
        print(f"{shown[0]:>22}  {shown[1]:>26}  "
              + ", ".join(f"{name} {count}" for name, count in sorted(outcomes.items())), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
