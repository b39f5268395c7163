"""Detection time of recorded episodes against the Robomimic path on the same data.

Builds a recording of ``--episodes`` episodes from a Robomimic demo file (its demos repeated in
order as needed), writes it as Robomimic HDF5, LeRobot v3.0, npz and CSV, and times reading plus
``tsd.detect`` for each, ``--repeats`` times (median printed). The floor: a LeRobot, npz or CSV
recording costs at most 2x the Robomimic path.

    python benchmarks/recording_speed.py --demos results/can/demos.hdf5 --episodes 200
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from tsd.detect import detect
from tsdcore import lerobot_io, robomimic_io
from tsdcore.recordings import read_trajectories

REPO = Path(__file__).resolve().parents[1]


def write_recordings(demo_file: Path, episodes: int, work: Path) -> dict[str, tuple[Path, dict]]:
    """The same episodes in every format: {format: (path, reader options)}."""
    demos = [demo for _, demo in robomimic_io.iter_demos(demo_file)]
    demos = [demos[i % len(demos)] for i in range(episodes)]
    env_args = robomimic_io.read_env_args(demo_file)
    robomimic = work / "demos.hdf5"
    robomimic_io.write_demos(robomimic, demos, env_args)
    lerobot_io.from_robomimic(robomimic, work / "lerobot")
    positions = [d.obs["robot0_eef_pos"] for d in demos]
    ids = np.concatenate([np.full(len(p), i) for i, p in enumerate(positions)])
    stacked = np.concatenate(positions)
    np.savez(work / "demos.npz", ee=stacked, episode_index=ids, fps=20.0)
    pd.DataFrame({"episode": ids, "x": stacked[:, 0], "y": stacked[:, 1], "z": stacked[:, 2]}).to_csv(
        work / "demos.csv", index=False)
    return {"robomimic": (robomimic, {}),
            "lerobot": (work / "lerobot", {"position": "observation.robot0_eef_pos"}),
            "npz": (work / "demos.npz", {"position": "ee"}),
            "csv": (work / "demos.csv", {"position": "x,y,z", "fps": 20.0})}


def time_detection(path: Path, options: dict) -> tuple[float, float]:
    """Seconds to read the trajectories and seconds to detect them."""
    start = time.perf_counter()
    recording = read_trajectories(path, **options)
    read = time.perf_counter() - start
    detect(recording.positions["robot0"], hz=recording.hz)
    return read, time.perf_counter() - start - read


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", type=Path, default=REPO / "results" / "can" / "demos.hdf5")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        inputs = write_recordings(args.demos, args.episodes, Path(tmp))
        frames = sum(len(p) for p in read_trajectories(inputs["robomimic"][0]).positions["robot0"])
        print(f"{args.episodes} episodes, {frames} frames, from {args.demos}; median of {args.repeats} runs")
        totals = {}
        for name, (path, options) in inputs.items():
            runs = [time_detection(path, options) for _ in range(args.repeats)]
            read, det = statistics.median(r for r, _ in runs), statistics.median(d for _, d in runs)
            totals[name] = statistics.median(r + d for r, d in runs)
            print(f"{name:10s} read {read:7.3f} s  detect {det:7.3f} s  total {totals[name]:7.3f} s  "
                  f"{totals[name] / totals['robomimic']:.2f}x the Robomimic path")
    worst = max(v / totals["robomimic"] for k, v in totals.items() if k != "robomimic")
    print(f"worst recorded format: {worst:.2f}x (floor: 2x)")
    return 0 if worst <= 2.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
