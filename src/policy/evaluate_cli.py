"""``python -m policy.evaluate_cli`` (also ``python -m policy evaluate``): roll out a policy.

A module of its own so that the workflow's cache key of an evaluation covers the code an
evaluation imports (the model included, the training loop not).
Bad input ends with a one-line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from tsdcore.cli_util import run_cli

HELP = "roll out a trained policy in robosuite"


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of an evaluation, added to ``parser``."""
    parser.add_argument("--policy", required=True, help="policy.pt written by train")
    parser.add_argument("--data", required=True, help="demo file whose env_args define the task")
    parser.add_argument("--episodes", type=int, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, help="output JSON")
    parser.add_argument("--workers", type=int, default=1, help="worker processes")
    parser.add_argument("--envs-per-worker", type=int, default=None,
                        help="lockstep envs per worker (default: all of its episodes, at most 32)")
    parser.add_argument("--max-steps", type=int, default=None, help="override the task's max steps")
    parser.add_argument("--inference-steps", type=int, default=None, help="override DDIM steps")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads per worker")
    parser.add_argument("--video-episodes", type=int, default=0, help="record GIFs of the first N episodes")
    parser.add_argument("--video-dir", default=None)
    parser.add_argument("--tag", action="append", default=[], metavar="KEY=VALUE",
                        help="label copied into the output JSON (e.g. dataset=B2)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Evaluate as ``args`` say; print episodes, successes, success rate and wall seconds as JSON."""
    from policy.evaluate import evaluate
    from tsdcore.settings import parse_assignments
    from tsdcore.validate import validate_demo_file

    validate_demo_file(args.data)
    summary = evaluate(args.policy, args.data, args.episodes, args.seed, out=args.out, workers=args.workers,
                       envs_per_worker=args.envs_per_worker, max_steps=args.max_steps, device=args.device,
                       num_inference_steps=args.inference_steps, video_episodes=args.video_episodes,
                       video_dir=args.video_dir, threads=args.threads,
                       tags=parse_assignments(args.tag, "--tag"))
    print(json.dumps({k: summary[k] for k in ("episodes", "successes", "success_rate", "wall_s")}))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m policy.evaluate_cli", description=HELP)
    return run(add_arguments(parser).parse_args(argv))


if __name__ == "__main__":
    sys.exit(run_cli(main))
