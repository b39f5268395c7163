"""Tables from the pipeline's per-job outputs: ``python -m tsdpipe.reports <verb> ...``.

Verbs
-----
success   results/tables/success.csv (task, dataset, seed, episodes, successes, success_rate)
          from evaluation JSONs (``python -m policy evaluate --tag dataset=... ``)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Sequence

import pandas as pd

from tsdpipe.datasets import DATASETS

SUCCESS_COLUMNS = ["task", "dataset", "seed", "episodes", "successes", "success_rate"]


def success_rows(paths: Sequence[str | Path]) -> pd.DataFrame:
    """One row per evaluation JSON, in task / dataset (paper order) / seed order."""
    rows = []
    for path in paths:
        summary = json.loads(Path(path).read_text())
        dataset = summary.get("tags", {}).get("dataset")
        if dataset is None:
            raise ValueError(f"{path}: evaluation has no 'dataset' tag (run evaluate with --tag dataset=NAME)")
        rows.append({"task": summary["task"], "dataset": dataset, "seed": int(summary["seed"]),
                     "episodes": int(summary["episodes"]), "successes": int(summary["successes"]),
                     "success_rate": float(summary["success_rate"])})
    table = pd.DataFrame(rows, columns=SUCCESS_COLUMNS)
    order = {name: i for i, name in enumerate(DATASETS)}
    return table.sort_values(["task", "dataset", "seed"],
                             key=lambda c: c.map(order) if c.name == "dataset" else c).reset_index(drop=True)


def _cmd_success(args: argparse.Namespace) -> None:
    table = success_rows(args.evals)
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.csv, index=False)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.reports", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("success", help="success table from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True)
    p.set_defaults(run=_cmd_success)
    from tsdpipe.cli_util import dispatch

    return dispatch(parser, argv)


if __name__ == "__main__":
    from tsdpipe.cli_util import run_cli

    raise SystemExit(run_cli(main))
