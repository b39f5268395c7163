"""How often each quaternion of a demo file's observations flips its sign from one step to the next.

robosuite picks the sign of some quaternion observables per step (``policy.rotations``); where it
flips, a policy sees a feature jump between +1 and -1 while the object hardly moves, and
``policy.rotations: rotation_6d`` gives it a continuous feature instead. Printed per quaternion
(every ``*_quat`` key, and every ``*_quat`` observable inside ``object``): the mean number of
flips per demo and the share of demos with at least one.

    python benchmarks/quaternion_flips.py --task transport --demos results/five_tasks/transport/demos.hdf5
"""

from __future__ import annotations

import argparse
import sys

import h5py
import numpy as np


def sign_flips(q: np.ndarray) -> int:
    """Steps at which a (T, 4) quaternion sequence turns to the other hemisphere (q_t . q_t+1 < 0)."""
    return int((np.sum(q[1:] * q[:-1], axis=1) < 0).sum())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--demos", required=True, help="a robomimic-format demo file of the task")
    args = parser.parse_args(argv)

    from policy.rotations import quaternion_slices
    from tsdcore import sim

    layout = sim.object_layout_for(sim.env_args_for(args.task))
    part_at, offset = {}, 0  # where each observable of ``object`` starts, to name its quaternions
    for name, size in layout:
        part_at[offset] = name
        offset += size
    flips: dict[str, list[int]] = {}
    with h5py.File(args.demos, "r") as f:
        for demo in f["data"].values():
            obs = demo["obs"]
            for key in obs:
                values = obs[key][:]
                for lo, hi in quaternion_slices([key], {key: values.shape[-1]}, layout):
                    name = f"object/{part_at[lo]}" if key == "object" else key
                    flips.setdefault(name, []).append(sign_flips(values[:, lo:hi]))
    for name, counts in flips.items():
        counts = np.asarray(counts)
        print(f"{name}: {counts.mean():.2f} sign flips per demo, {100 * (counts > 0).mean():.0f}% of "
              f"{len(counts)} demos with any")
    return 0


if __name__ == "__main__":
    sys.exit(main())
