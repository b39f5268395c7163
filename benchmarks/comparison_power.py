"""How many training seeds and evaluation episodes a paired comparison needs, from measured results.

Reads the evaluations of two datasets of one task from a results folder (the per-episode
outcomes of ``results/{task}/eval/{dataset}/seed*.json``) and projects, for a grid of seeds per
dataset and shared episodes, the half-width of ``comparisons.csv``'s 95% interval
(``tsdpipe.reports.comparisons.projected_half_width``) with the cost of such an experiment in core-hours
(a training's wall time from ``train.json``, one thread; an evaluation's wall time times its
workers, per episode: what the jobs occupied, an upper bound on their CPU). Prints
one line per grid point and writes a CSV:

    python benchmarks/comparison_power.py --results results --task can --pair B2,B3 \\
        --seeds 3,12,24,48 --episodes 50,150,300
"""

from __future__ import annotations

import argparse
import csv
import glob
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def measured(results: Path, task: str, dataset: str) -> tuple[np.ndarray, float, float]:
    """(seeds, episodes) outcomes, training core-s per seed and evaluation core-s per episode."""
    from tsdcore.cli_util import read_json
    from tsdpipe.reports.comparisons import outcome_matrix
    from tsdpipe.reports.tables import episode_rows, read_evaluation

    evals = sorted(glob.glob(str(results / task / "eval" / dataset / "seed*.json")))
    if not evals:
        raise SystemExit(f"{results / task / 'eval' / dataset}: no evaluation JSONs (seed*.json)")
    summaries = [read_evaluation(p) for p in evals]
    eval_seeds = {s["eval_seed"] for s in summaries}
    if len(eval_seeds) != 1:
        raise SystemExit(f"{task} {dataset}: evaluations on several evaluation seeds {sorted(eval_seeds)}")
    outcomes = outcome_matrix(episode_rows(evals))
    trainings = [read_json(p)["wall_s"]
                 for p in glob.glob(str(results / task / "policies" / dataset / "seed*" / "train.json"))]
    # trainings run on one thread; evaluations on `workers` processes for their whole wall time
    per_episode = [s["wall_s"] * s["workers"] / s["episodes"] for s in summaries]
    return outcomes, float(np.mean(trainings)) if trainings else float("nan"), float(np.mean(per_episode))


def main(argv=None) -> int:
    from tsdpipe.reports.comparisons import paired_bootstrap, projected_half_width

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--task", default="can")
    parser.add_argument("--pair", default="B2,B3", help="datasets a,b of the difference a - b")
    parser.add_argument("--seeds", default="3,12,24,48", help="seeds per dataset, comma-separated")
    parser.add_argument("--episodes", default="50,150,300", help="shared episodes per seed, comma-separated")
    parser.add_argument("--floor-pp", type=float, default=8.0, help="half-width asked for, percentage points")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None, help="CSV (default benchmarks/results/...)")
    args = parser.parse_args(argv)

    if args.pair.count(",") != 1:
        parser.error(f"--pair {args.pair!r}: give two datasets, e.g. B2,B3")
    name_a, name_b = args.pair.split(",")
    a, train_a, episode_a = measured(args.results, args.task, name_a)
    b, train_b, episode_b = measured(args.results, args.task, name_b)
    diff, low, high = paired_bootstrap(a, b)
    print(f"[power] {args.task} {name_a} - {name_b} measured: {a.shape[0]}/{b.shape[0]} seeds x {a.shape[1]} "
          f"episodes, {100 * diff:+.1f} pp [{100 * low:+.1f}, {100 * high:+.1f}], half-width "
          f"{100 * (high - low) / 2:.1f} pp; training {train_a / 60:.1f}/{train_b / 60:.1f} core-min per seed, "
          f"evaluation {episode_a:.1f}/{episode_b:.1f} core-s per episode", flush=True)
    rows = []
    for n_seeds in (int(s) for s in args.seeds.split(",")):
        for n_episodes in (int(e) for e in args.episodes.split(",")):
            half = 100 * projected_half_width(a, b, n_seeds, n_episodes, repeats=args.repeats)
            core_h = n_seeds * (train_a + train_b + n_episodes * (episode_a + episode_b)) / 3600
            rows.append({"task": args.task, "pair": f"{name_a}-{name_b}", "seeds": n_seeds,
                         "episodes": n_episodes, "half_width_pp": round(half, 1), "core_hours": round(core_h, 1),
                         "meets_floor": half <= args.floor_pp})
            print(f"[power] {n_seeds:3d} seeds x {n_episodes:4d} episodes: +-{half:4.1f} pp, "
                  f"{core_h:6.1f} core-h{'  <= floor' if half <= args.floor_pp else ''}", flush=True)
    out = args.out or HERE / "results" / f"comparison_power_{args.task}_{name_a}_{name_b}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"[power] wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
