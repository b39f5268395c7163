"""``python -m policy.train_cli`` (also ``python -m policy train``): train a policy on a demo file.

A module of its own so that the workflow's cache key of a training covers the code a training
imports and nothing else: an edit to the evaluation code leaves trained policies cached.
Bad input ends with a one-line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from tsdcore.cli_util import run_cli

HELP = "train a policy on a Robomimic-format demo file"


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of a training run, added to ``parser``."""
    parser.add_argument("--data", required=True, help="demo HDF5 file")
    parser.add_argument("--out", required=True, help="output folder (checkpoint.pt, policy.pt, train.json)")
    parser.add_argument("--config", help="YAML file of PolicyConfig fields (preset: paper|cpu allowed)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one field")
    parser.add_argument("--resume", action="store_true", help="continue exactly from OUT/checkpoint.pt")
    parser.add_argument("--auto-resume", action="store_true",
                        help="resume if OUT/checkpoint.pt has this config and data, else start afresh (pipeline)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def run(args: argparse.Namespace) -> int:
    """Train as ``args`` say; print steps, final loss, samples/s and wall seconds as JSON."""
    from policy.config import load_config
    from tsdcore.settings import parse_assignments
    from tsdcore.validate import validate_demo_file

    # bad input is reported before torch is imported (seconds)
    validate_demo_file(args.data)
    cfg = load_config(args.config, parse_assignments(args.set))
    from policy.train import resumable, train

    resume = args.resume
    if args.auto_resume and not resume:
        resume, why = resumable(args.out, cfg, args.data)
        print(f"train: {why}{'' if resume else '; starting afresh'}", file=sys.stderr)
    summary = train(cfg, args.data, args.out, resume=resume, progress=not args.no_progress)
    print(json.dumps({k: summary[k] for k in ("steps", "final_loss", "samples_per_s", "wall_s")}))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m policy.train_cli", description=HELP)
    return run(add_arguments(parser).parse_args(argv))


if __name__ == "__main__":
    sys.exit(run_cli(main))
