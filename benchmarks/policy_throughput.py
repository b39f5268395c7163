"""Training throughput of the default CPU policy config.

Prints samples/s and the share of step time spent outside the network's forward+backward
(batch gathering, optimizer, EMA). Uses a small real Lift demo file recorded with random
actions (``tests/helpers.py``); the data size does not affect step time.

    python benchmarks/policy_throughput.py [--steps 30] [--threads 1] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import sys
import json
import tempfile
from pathlib import Path

import torch

from policy.config import load_config
from tsdcore.settings import parse_assignments as parse_set
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import write_random_demo_file  # noqa: E402  (the tests' random-action demo files)
from policy.train import train


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--data", default=None, help="demo file (default: record a small random one)")
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else write_random_demo_file(Path(tmp) / "lift.hdf5", lengths=(120,) * 4)
        overrides = {"train_steps": args.steps, "checkpoint_every": 0, "log_every": args.steps,
                     "num_threads": args.threads, **parse_set(args.set)}
        cfg = load_config(None, overrides)
        warm = train(cfg.replace(train_steps=3), data, Path(tmp) / "warm", progress=False)  # one-time init
        del warm
        s = train(cfg, data, Path(tmp) / "run", progress=False)
    share = s["time_share"]
    print(json.dumps({
        "device": s["device"], "threads": s["torch_threads"], "down_dims": cfg.down_dims,
        "batch_size": cfg.batch_size, "parameters": s["parameters"], "steps": s["steps_this_run"],
        "step_s": round(1.0 / s["steps_per_s"], 4), "samples_per_s": round(s["samples_per_s"], 1),
        "share_data": round(share["data"], 4), "share_optimizer_ema": round(share["optimizer_ema"], 4),
        "share_outside_forward_backward": round(share["outside_forward_backward"], 4),
    }))


if __name__ == "__main__":
    main()
