"""``python -m policy train|evaluate`` - see ``--help``.

Each verb is a module of its own (:mod:`policy.train_cli`, :mod:`policy.evaluate_cli`), which
the workflow runs directly so that each rule's cache key covers only the code its verb imports.
Bad input (missing file, missing observation key, unknown config key...) ends with a one-line
``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from policy import evaluate_cli, train_cli
from tsdcore.cli_util import run_cli

VERBS = {"train": train_cli, "evaluate": evaluate_cli}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m policy", description="CNN Diffusion Policy (low-dim).")
    sub = parser.add_subparsers(dest="command", required=True)
    for verb, module in VERBS.items():
        module.add_arguments(sub.add_parser(verb, help=module.HELP))
    args = parser.parse_args(argv)
    return VERBS[args.command].run(args)


if __name__ == "__main__":
    sys.exit(run_cli(main))
