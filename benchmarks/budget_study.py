"""Budget study: success of the condensed (B2) and random (B1) sets against their frame budget.

For each ``budget_fraction`` (``datasets.budget_fraction``: the share of B3's frames a B1/B2
dataset keeps) and training seed, the dataset is built from the pipeline's demos and saliency
(``python -m tsdpipe.datasets build --set budget_fraction=...``, every other setting at its
default), a policy is trained with the default recipe (``python -m policy train``, one thread,
``--train-steps`` steps: the default config's Can budget) and evaluated with
``python -m policy evaluate`` on initial states the final tables never use (``--eval-seed 1000``),
so the default budget is not chosen on the test set. B3 (all frames, no budget) is trained with
the same seeds as the reference.

Cells run one after another; start two instances with different ``--seeds`` to use two cores.
Each cell's result is a JSON file in ``--work`` (default ``.cache/budget_study``, git-ignored);
a killed training resumes (``--auto-resume``), a finished cell is skipped. After every cell the
CSV and figure are rewritten from all cells in ``--work``:

- ``budget_study.csv``: one row per (task, dataset, budget, training seed): frames, successes,
  Wilson 95% interval of that seed, training and evaluation CPU-seconds;
- ``budget_study.png``: success vs budget, per dataset the pooled rate over seeds (its Wilson
  interval counts episodes only, not seed variation) and each seed's rate.

    python benchmarks/budget_study.py --task can --budgets 0.6,0.75,0.9 --datasets B1,B2,B3 --seeds 1
    python benchmarks/budget_study.py --plot-only
"""

from __future__ import annotations

import argparse
import csv
import fcntl
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from recipe_study import evaluate_point

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "results" / "{task}"
BUDGETED = ("B1", "B2")  # datasets whose size is the budget; B3 keeps every frame
COLUMNS = ("task", "dataset", "budget_fraction", "frames", "train_seed", "train_steps", "eval_seed",
           "episodes", "successes", "success_rate", "wilson_low", "wilson_high", "train_cpu_s", "eval_cpu_s")


def cell_dir(work: Path, task: str, dataset: str, budget: float | None, seed: int) -> Path:
    where = work / task / (f"budget{budget:g}" if dataset in BUDGETED else "full")
    return where / dataset / f"seed{seed}"


def build(task: str, dataset: str, budget: float | None, out: Path, results: Path) -> dict:
    """Build ``dataset`` at ``budget`` into ``out`` (once); its frame-count row."""
    row = out.with_suffix(".json")
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".lock"), "w") as lock:  # another instance may be building it
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out.is_file() and row.is_file()):
            settings = ["--set", f"budget_fraction={budget:g}"] if dataset in BUDGETED else []
            subprocess.run([sys.executable, "-m", "tsdpipe.datasets", "build", "--task", task, "--name", dataset,
                            "--demos", str(results / "demos.hdf5"), "--saliency", str(results / "saliency.h5"),
                            "--out", str(out), "--row", str(row), *settings], check=True)
    return json.loads(row.read_text())


def train(data: Path, run: Path, seed: int, steps: int) -> float:
    """Train (resuming a killed run) into ``run``; the training's CPU-seconds."""
    cpu_file = run / "train_cpu_s.json"
    if (run / "policy.pt").is_file() and cpu_file.is_file():
        return json.loads(cpu_file.read_text())
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", "policy", "train", "--data", str(data), "--out", str(run),
                    "--set", f"train_steps={steps}", "--set", f"seed={seed}", "--set", "num_threads=1",
                    "--auto-resume", "--no-progress"], check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    cpu_file.write_text(json.dumps(round(cpu, 1)))
    return cpu


def run_cell(task: str, dataset: str, budget: float | None, seed: int, args) -> dict:
    from tsdpipe.reports.tables import wilson_interval

    cell = cell_dir(args.work, task, dataset, budget, seed)
    result = cell / f"cell_eval{args.eval_seed}_{args.episodes}_steps{args.train_steps}.json"
    if result.is_file():
        print(f"[budget] {task} {dataset} {budget} seed {seed}: done, skipped", file=sys.stderr)
        return json.loads(result.read_text())
    data = cell.parent.parent / f"{dataset}.hdf5"  # one dataset per (budget, name), shared by seeds
    frames = build(task, dataset, budget, data,
                   Path(str(RESULTS).format(task=task)) if args.results is None else args.results)
    print(f"[budget] {time.strftime('%H:%M:%S')} {task} {dataset} {budget} seed {seed}: training "
          f"({frames['frames']} frames)", file=sys.stderr)
    train_cpu = train(data, cell / "policy", seed, args.train_steps)
    summary, eval_cpu, _ = evaluate_point(cell / "policy" / "policy.pt", data,
                                          cell / f"eval_seed{args.eval_seed}_{args.episodes}.json",
                                          args.episodes, args.eval_seed)
    low, high = wilson_interval(summary["successes"], summary["episodes"])
    row = {"task": task, "dataset": dataset, "budget_fraction": budget if dataset in BUDGETED else "",
           "frames": frames["frames"], "train_seed": seed, "train_steps": args.train_steps,
           "eval_seed": args.eval_seed, "episodes": summary["episodes"], "successes": summary["successes"],
           "success_rate": round(summary["success_rate"], 4), "wilson_low": round(low, 4),
           "wilson_high": round(high, 4), "train_cpu_s": round(train_cpu, 1), "eval_cpu_s": round(eval_cpu, 1)}
    tmp = result.with_name(result.name + ".tmp")
    tmp.write_text(json.dumps(row, indent=1))
    os.replace(tmp, result)
    print(f"[budget] {time.strftime('%H:%M:%S')} {task} {dataset} {budget} seed {seed}: "
          f"{row['successes']}/{row['episodes']}", file=sys.stderr)
    return row


def collect(work: Path) -> list[dict]:
    rows = [json.loads(p.read_text()) for p in sorted(work.glob("*/*/*/seed*/cell_*.json"))]
    return sorted(rows, key=lambda r: (r["task"], r["dataset"], str(r["budget_fraction"]), r["train_seed"]))


def write_csv(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows({k: r[k] for k in COLUMNS} for r in rows)
    os.replace(tmp, path)


def plot(rows: list[dict], path: Path) -> None:
    from tsdcore.figure_file import save_png  # sets the Agg backend first
    import matplotlib.pyplot as plt
    from tsdpipe.reports.tables import wilson_interval

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    if not tasks:
        return
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.4 * len(tasks), 4.8), squeeze=False)
    colours = {"B1": "tab:orange", "B2": "tab:blue", "B3": "tab:grey"}
    for ax, task in zip(axes[0], tasks):
        mine = [r for r in rows if r["task"] == task]
        budgets = sorted({float(r["budget_fraction"]) for r in mine if r["budget_fraction"] != ""})
        for k, dataset in enumerate(sorted({r["dataset"] for r in mine})):
            cells = [r for r in mine if r["dataset"] == dataset]
            colour = colours.get(dataset, f"C{k}")
            xs, ys, lows, highs, seeds = [], [], [], [], []
            # B3 keeps every frame: drawn at 1.0, with its interval as a band for comparison
            for b in (budgets if dataset in BUDGETED else [1.0]):
                at = [r for r in cells if dataset not in BUDGETED or float(r["budget_fraction"]) == b]
                if not at:
                    continue
                wins, n = sum(r["successes"] for r in at), sum(r["episodes"] for r in at)
                low, high = wilson_interval(wins, n)
                offset = (k - 1) * 0.008  # datasets side by side at one budget
                xs.append(b + offset)
                ys.append(100 * wins / n)
                lows.append(100 * (wins / n - low))
                highs.append(100 * (high - wins / n))
                seeds.append(len(at))
                ax.scatter([b + offset] * len(at), [100 * r["success_rate"] for r in at], s=16,
                           color=colour, alpha=0.6, marker="x")
                if dataset not in BUDGETED:
                    ax.axhspan(100 * low, 100 * high, color=colour, alpha=0.12)
            label = f"{dataset} ({'all frames' if dataset not in BUDGETED else 'budget'}), pooled over seeds"
            ax.errorbar(xs, ys, yerr=[lows, highs], marker="o", capsize=3, color=colour, label=label)
            for x, y, n_seeds in zip(xs, ys, seeds):
                ax.annotate(f"{y:.0f}% ({n_seeds} seed{'s' if n_seeds > 1 else ''})", (x, y),
                            textcoords="offset points", xytext=(6, 4), fontsize=7, color=colour)
        ax.scatter([], [], marker="x", color="black", label="one training seed")
        episodes = sorted({r["episodes"] for r in mine})
        ax.set_title(f"{task}: {'/'.join(map(str, episodes))} episodes per seed, evaluation seed "
                     f"{mine[0]['eval_seed']}, {mine[0]['train_steps']} steps", fontsize=9)
        ax.set_xlabel("budget_fraction (share of B3's frames kept; B3 at 1)")
        ax.set_ylabel("success rate (%), pooled Wilson 95%")
        ticks = sorted({*budgets, 1.0})
        ax.set_xticks(ticks)
        ax.set_xlim(ticks[0] - 0.05, 1.05)
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    save_png(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="can")
    parser.add_argument("--budgets", default="0.6,0.75,0.9", help="comma-separated budget_fraction values")
    parser.add_argument("--datasets", default="B1,B2,B3", help="comma-separated, from B1,B2,B3")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated training seeds")
    parser.add_argument("--train-steps", type=int, default=10000)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=1000, help="never one of the tables' seeds 0-9")
    parser.add_argument("--results", type=Path, default=None,
                        help="folder with demos.hdf5 and saliency.h5 (default results/<task>)")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    parser.add_argument("--work", type=Path, default=REPO / ".cache" / "budget_study")
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args(argv)
    if 0 <= args.eval_seed <= 9:
        raise SystemExit("--eval-seed 0-9 are the final tables' seeds; use another (default 1000)")
    datasets = args.datasets.split(",")
    unknown = [d for d in datasets if d not in (*BUDGETED, "B3")]
    if unknown:
        raise SystemExit(f"--datasets: unknown {unknown} (known: B1, B2, B3)")
    csv_path, png_path = args.out / "budget_study.csv", args.out / "budget_study.png"
    if not args.plot_only:
        budgets = [float(b) for b in args.budgets.split(",")]
        bad = [b for b in budgets if not 0 < b <= 1]
        if bad:
            raise SystemExit(f"--budgets: {bad} outside (0, 1]")
        # in the order given: budgets first, datasets within a budget, B3 (no budget) last
        cells = [(d, b) for b in budgets for d in datasets if d in BUDGETED]
        cells += [(d, None) for d in datasets if d not in BUDGETED]
        for seed in (int(s) for s in args.seeds.split(",")):
            for dataset, budget in cells:
                run_cell(args.task, dataset, budget, seed, args)
                rows = collect(args.work)
                write_csv(rows, csv_path)
                plot(rows, png_path)
    rows = collect(args.work)
    write_csv(rows, csv_path)
    plot(rows, png_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
