"""Where the precise and agile frames of a saliency file lie in scripted demos' task phases.

Usage: python benchmarks/tsd_real_phases.py DEMOS.hdf5 SALIENCY.h5 [--rest-speed 0.02]

Phases come from each demo's own recording (no detector output is used):

* start rest / end rest: frames connected to the first / last frame where the
  end-effector speed stays below ``--rest-speed`` (m/s);
* grasp: from 2 s before the gripper's first close command to 0.5 s after it;
* placement: from 3 s before the first open command after the grasp to 0.5 s after it
  (Can: lowering into the bin; Square: centring over the peg and insertion);
* transit: every other frame.

Prints, per phase, its share of all frames, the share of its frames flagged precise and
agile, and the share of all precise frames that lie in it.
"""

import argparse
import sys

import numpy as np

from tsd.agile import savgol_derivative
from tsdcore.saliency_file import read_masks
from tsdcore import robomimic_io

PHASES = ("start rest", "grasp", "placement", "transit", "end rest")


def connected_from_end(mask: np.ndarray) -> int:
    """Number of leading True values of ``mask``."""
    off = np.flatnonzero(~mask)
    return len(mask) if len(off) == 0 else int(off[0])


def phase_labels(positions: np.ndarray, gripper: np.ndarray, hz: float, rest_speed: float) -> np.ndarray:
    """Phase name per frame (see the module docstring)."""
    n = len(positions)
    speed = np.linalg.norm(savgol_derivative(positions, 9, 3, 1, 1.0 / hz), axis=1)
    labels = np.full(n, "transit", dtype=object)
    closes = np.flatnonzero((gripper[1:] > 0) & (gripper[:-1] <= 0)) + 1
    if len(closes):
        c = int(closes[0])
        opens = np.flatnonzero((gripper[c + 1:] < 0) & (gripper[c:-1] >= 0)) + c + 1
        if len(opens):
            o = int(opens[0])
            labels[max(0, o - int(3.0 * hz)):o + int(0.5 * hz)] = "placement"
        labels[max(0, c - int(2.0 * hz)):c + int(0.5 * hz)] = "grasp"
    still = speed < rest_speed
    labels[:connected_from_end(still)] = "start rest"
    tail = connected_from_end(still[::-1])
    if tail:
        labels[n - tail:] = "end rest"
    return labels


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("demos")
    parser.add_argument("saliency")
    parser.add_argument("--rest-speed", type=float, default=0.02, help="rest speed (m/s)")
    args = parser.parse_args()
    names, precise, agile, _ = read_masks(args.saliency)
    hz = float(robomimic_io.read_env_args(args.demos).get("env_kwargs", {}).get("control_freq", 20.0))
    labels, flags_p, flags_a = [], [], []
    with robomimic_io.open_file(args.demos) as f:
        for name, p, a in zip(names, precise, agile):
            g = f["data"][name]
            pos = g["obs"]["robot0_eef_pos"][()]
            labels.append(phase_labels(pos, g["actions"][()][:, -1], hz, args.rest_speed))
            flags_p.append(p)
            flags_a.append(a)
    lab, fp, fa = np.concatenate(labels), np.concatenate(flags_p), np.concatenate(flags_a)
    print(f"{args.saliency}: {len(names)} demos, {len(lab)} frames; precise {fp.mean():.3f}, agile {fa.mean():.3f}")
    print(f"{'phase':11s} {'frames':>7s} {'precise':>8s} {'agile':>6s} {'of precise':>10s}")
    for phase in PHASES:
        sel = lab == phase
        if not sel.any():
            print(f"{phase:11s} {0:7.3f}")
            continue
        share_of_precise = (fp & sel).sum() / fp.sum() if fp.any() else 0.0
        print(f"{phase:11s} {sel.mean():7.3f} {fp[sel].mean():8.3f} {fa[sel].mean():6.3f} {share_of_precise:10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
