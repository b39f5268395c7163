"""``python -m policy train|evaluate`` - see ``--help``.

Bad input (missing file, missing observation key, unknown config key...) ends with a one-line
``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from tsdcore.cli_util import run_cli


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m policy", description="CNN Diffusion Policy (low-dim).")
    sub = parser.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a policy on a Robomimic-format demo file")
    t.add_argument("--data", required=True, help="demo HDF5 file")
    t.add_argument("--out", required=True, help="output folder (checkpoint.pt, policy.pt, train.json)")
    t.add_argument("--config", help="YAML file of PolicyConfig fields (preset: paper|cpu allowed)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one field")
    t.add_argument("--resume", action="store_true", help="continue exactly from OUT/checkpoint.pt")
    t.add_argument("--auto-resume", action="store_true",
                   help="resume if OUT/checkpoint.pt has this config and data, else start afresh (pipeline)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")

    e = sub.add_parser("evaluate", help="roll out a trained policy in robosuite")
    e.add_argument("--policy", required=True, help="policy.pt written by train")
    e.add_argument("--data", required=True, help="demo file whose env_args define the task")
    e.add_argument("--episodes", type=int, required=True)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--out", required=True, help="output JSON")
    e.add_argument("--workers", type=int, default=1, help="worker processes")
    e.add_argument("--envs-per-worker", type=int, default=None, help="lockstep envs per worker (default: all of its episodes, at most 32)")
    e.add_argument("--max-steps", type=int, default=None, help="override the task's max steps")
    e.add_argument("--inference-steps", type=int, default=None, help="override DDIM steps")
    e.add_argument("--device", default="auto")
    e.add_argument("--threads", type=int, default=1, help="torch CPU threads per worker")
    e.add_argument("--video-episodes", type=int, default=0, help="record GIFs of the first N episodes")
    e.add_argument("--video-dir", default=None)
    e.add_argument("--tag", action="append", default=[], metavar="KEY=VALUE",
                   help="label copied into the output JSON (e.g. dataset=B2)")
    return parser




def _tags(items: Sequence[str]) -> dict:
    from tsdcore.settings import parse_assignments

    return parse_assignments(items, "--tag")


def main(argv: Sequence[str] | None = None) -> int:
    from tsdcore.validate import validate_demo_file

    args = _parser().parse_args(argv)
    validate_demo_file(args.data)
    if args.command == "train":
        from policy.config import load_config
        from tsdcore.settings import parse_assignments
        from policy.train import train

        cfg = load_config(args.config, parse_assignments(args.set))
        resume = args.resume
        if args.auto_resume and not resume:
            from policy.train import resumable

            resume, why = resumable(args.out, cfg, args.data)
            print(f"train: {why}{'' if resume else '; starting afresh'}", file=sys.stderr)
        summary = train(cfg, args.data, args.out, resume=resume, progress=not args.no_progress)
        print(json.dumps({k: summary[k] for k in ("steps", "final_loss", "samples_per_s", "wall_s")}))
        return 0
    from policy.evaluate import evaluate

    summary = evaluate(args.policy, args.data, args.episodes, args.seed, out=args.out, workers=args.workers,
                       envs_per_worker=args.envs_per_worker, max_steps=args.max_steps, device=args.device,
                       num_inference_steps=args.inference_steps, video_episodes=args.video_episodes,
                       video_dir=args.video_dir, threads=args.threads, tags=_tags(args.tag))
    print(json.dumps({k: summary[k] for k in ("episodes", "successes", "success_rate", "wall_s")}))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
