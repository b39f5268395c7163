"""Time-to-success study: B3 success rate against training CPU-seconds, per policy recipe.

For each (task, recipe) one training run of ``train_steps`` optimizer steps on B3 (every demo
of the task's demo file, whole trajectories; 100 scripted demos by default) is stopped at each
snapshot step (``policy.train.train``'s ``stop_at_step``), its EMA policy evaluated, and resumed
bit-exactly. The LR schedule of a run is that of its full ``train_steps`` (cosine to 0 at the
end), so an early snapshot shows what a run of that length *on the way* has reached, not what a
shorter run with its own full decay would reach; the last point of each run is a fully annealed
one.

Cost axis: process CPU-seconds of the training (``time.process_time`` around each training
segment, one torch thread, data loading included, summed over segments), not wall time: the
machine is shared. Evaluation CPU (``python -m policy evaluate`` in a child process, one worker)
is recorded separately and is not on the axis.

Evaluation uses initial states the final tables never use: ``--eval-seed 1000`` by default,
i.e. episode ``i`` starts from the scene of ``sim.make_env(seed=10_000 + i + 1000*1000)``; the
pipeline's tables use evaluation seeds 0-9 only, so the recipe is not tuned on their episodes.

Outputs (``--out``, default ``benchmarks/results/``): ``recipe_study.csv`` (one row per
(task, demo count, recipe, step): recipe fields, train_cpu_s, episodes, successes, success_rate,
Wilson 95% interval) and ``recipe_study.png`` (success vs training CPU-minutes, one line per run,
one panel per task and episode count). Runs (checkpoints, snapshots, evaluation JSONs) live in
``--work`` (default ``.cache/recipe_study``, git-ignored). Rerunning skips every point already in
the CSV with the same demo count, recipe fields, ``train_steps``, episodes and evaluation seed.
Several processes may share one ``--out`` (e.g. one recipe per core): each new row is merged into
the CSV as it stands on disk, under a lock.

    python benchmarks/recipe_study.py --tasks can --recipes w32_sample_a4,w32_sample_joints \\
        --snapshots 0.5,1 --episodes 50
    python benchmarks/recipe_study.py --plot-only
"""

from __future__ import annotations

import argparse
import csv
import fcntl
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

from tsdcore.sim import TASKS  # every task with a simulator, Lift to Transport

REPO = Path(__file__).resolve().parents[1]
# The pipeline's demo file of a task (`snakemake -j2 results/<task>/demos.hdf5`), or --demos.
DEMOS = str(REPO / "results" / "{task}" / "demos.hdf5")

# Fields every run shares: one thread (CPU-seconds are comparable), checkpoints only where a
# snapshot stops the run (a killed segment restarts from the previous snapshot, so no measured
# CPU is lost or counted twice).
BASE_FIELDS = {"num_threads": 1, "checkpoint_every": 0, "seed": 0}
# The recipes differ from the policy defaults of the study's time ("default": the 64/128/256 UNet
# predicting noise); written out, so the study does not move when PolicyConfig's defaults do.
STUDY_BASE = {"down_dims": [64, 128, 256], "prediction_type": "epsilon"}

# name -> (PolicyConfig overrides, default train_steps). Steps are set so each run costs about
# 10 CPU-minutes of training on this machine (64/128/256 at batch 64: ~0.14 s/step; 32/64/128:
# ~0.061 s/step).
RECIPES: dict[str, tuple[dict, int]] = {
    "default": ({}, 4000),
    "w32": ({"down_dims": [32, 64, 128]}, 10000),
    "w32_sample": ({"down_dims": [32, 64, 128], "prediction_type": "sample"}, 10000),
    # One change each from w32_sample (the pipeline's recipe): batch and LR, action steps, observations.
    "w32_sample_bs128_lr2e-3": ({"down_dims": [32, 64, 128], "prediction_type": "sample", "batch_size": 128,
                                 "lr": 2e-3}, 6000),
    "w32_sample_a4": ({"down_dims": [32, 64, 128], "prediction_type": "sample", "n_action_steps": 4}, 10000),
    "w32_sample_joints": ({"down_dims": [32, 64, 128], "prediction_type": "sample",
                           "obs_keys": ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos",
                                        "robot0_joint_pos"]}, 10000),
    # Quaternions as 6-D rotations (policy.rotations): where robosuite flips a quaternion's sign per
    # step (Square's nut-to-hand, Transport's payload), the policy sees a continuous feature.
    "w32_sample_rot6d": ({"down_dims": [32, 64, 128], "prediction_type": "sample", "rotations": "rotation_6d"},
                         10000),
    # Twice the width of w32_sample for as many steps: about 2.2x its training CPU.
    "w64_sample": ({"prediction_type": "sample"}, 10000),
    # w32_sample seeing both cameras (small CNN encoders) and the hand, not the object's pose; its
    # demo file must hold the images (--demos a file from python -m tsdpipe.datasets.images)
    "image_w32_sample": ({"down_dims": [32, 64, 128], "prediction_type": "sample", "observations": "image",
                          "obs_keys": ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]}, 3000),
}
# The success each task's B3 is to reach on the test seed (pooled over three training seeds), drawn
# for reference; Tool Hang has none.
FLOORS = {"lift": 0.95, "can": 0.90, "square": 0.80, "transport": 0.50}
# The same for a policy that sees the cameras (drawn where a panel has an image recipe).
IMAGE_FLOORS = {"lift": 0.90}
RECIPE_COLUMNS = ("down_dims", "horizon", "n_action_steps", "batch_size", "lr", "lr_schedule",
                  "prediction_type", "obs_keys")
COLUMNS = ("task", "demos", "recipe", *RECIPE_COLUMNS, "train_steps", "step", "train_cpu_s", "eval_seed",
           "episodes", "successes", "success_rate", "wilson_low", "wilson_high", "eval_cpu_s", "eval_wall_s")


def recipe_overrides(name: str) -> dict:
    """What recipe ``name`` changes from the study's base ({} for a recipe no longer defined)."""
    return RECIPES.get(name, ({}, 0))[0]


def recipe_config(name: str, train_steps: int | None):
    """The PolicyConfig of recipe ``name`` (KeyError naming the known ones)."""
    from policy.config import PolicyConfig

    if name not in RECIPES:
        raise KeyError(f"unknown recipe {name!r} (known: {', '.join(RECIPES)})")
    overrides, steps = RECIPES[name]
    return PolicyConfig.from_dict({**BASE_FIELDS, **STUDY_BASE, **overrides, "train_steps": train_steps or steps})


def snapshot_steps(spec: str, train_steps: int) -> list[int]:
    """``"0.33,0.67,1"`` -> steps; values <= 1 are fractions of ``train_steps``, others steps."""
    steps = set()
    for item in spec.split(","):
        value = float(item)
        step = int(round(value * train_steps)) if value <= 1 else int(value)
        if not 1 <= step <= train_steps:
            raise ValueError(f"--snapshots: {item} gives step {step}, outside [1, {train_steps}]")
        steps.add(step)
    return sorted(steps)


def recipe_row_fields(cfg) -> dict:
    d = cfg.to_dict()
    return {k: ("/".join(map(str, d[k])) if isinstance(d[k], list) else d[k]) for k in RECIPE_COLUMNS}


def point_key(row: dict) -> tuple:
    return tuple(str(row[k]) for k in ("task", "demos", "recipe", *RECIPE_COLUMNS, "train_steps", "step",
                                       "eval_seed", "episodes"))


def read_rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def add_row(path: Path, row: dict) -> list[dict]:
    """Merge ``row`` into the CSV at ``path`` as it is on disk (replacing its point), under a lock; all rows."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.with_name(path.name + ".lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        rows = [r for r in read_rows(path) if point_key(r) != point_key(row)] + [{k: str(v) for k, v in row.items()}]
        write_rows(path, rows)
    return rows


def write_rows(path: Path, rows: list[dict]) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        order = {t: i for i, t in enumerate(TASKS)}
        for row in sorted(rows, key=lambda r: (order.get(r["task"], 99), int(r["demos"]), r["recipe"],
                                              int(r["train_steps"]), int(r["step"]))):
            writer.writerow({k: row[k] for k in COLUMNS})
    os.replace(tmp, path)


def build_b3(task: str, work: Path, demos_template: str = DEMOS) -> tuple[Path, int]:
    """B3 of ``task`` (``python -m tsdpipe.datasets build``, default parameters) and its demo count.

    It lives in ``work/<task>/<demo file's sha256, 12 digits>/``, with the runs trained on it, so
    another demo file never meets the runs of this one.
    """
    from tsdcore.integrity import sha256_of
    from tsdcore.robomimic_io import list_demos

    demos = Path(demos_template.format(task=task))
    if not demos.is_file():
        raise FileNotFoundError(f"{demos}: no demo file for {task}")
    out = work / task / sha256_of(demos)[:12] / "B3.hdf5"
    if out.is_file():
        return out, len(list_demos(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "tsdpipe.datasets", "build", "--task", task, "--name", "B3",
                    "--demos", str(demos), "--out", str(out), "--row", str(out.with_suffix(".json"))],
                   check=True)
    return out, len(list_demos(out))


def train_to(cfg, data: Path, run_dir: Path, step: int) -> float:
    """Cumulative training CPU-seconds at ``step``; trains (resuming) and snapshots if needed."""
    from policy.train import resumable, train

    cpu_file = run_dir / "cpu.json"
    cpu = {int(k): v for k, v in json.loads(cpu_file.read_text()).items()} if cpu_file.is_file() else {}
    snap = run_dir / f"step{step}"
    if step in cpu and (snap / "policy.pt").is_file():
        return cpu[step]
    ok, why = resumable(run_dir, cfg, data)
    at = re.search(r"from step (\d+)", why) if ok else None
    done = max(cpu) if cpu else 0
    if ok and (at is None or int(at.group(1)) != done):  # e.g. killed before cpu.json was written
        ok, why = False, f"checkpoint is not at the last measured snapshot (step {done})"
    if ok and done > step:
        raise RuntimeError(f"{run_dir}: run is at step {done}, past snapshot {step}; delete it to add earlier snapshots")
    if not ok and run_dir.exists():
        print(f"[study] {run_dir}: {why}; starting afresh", file=sys.stderr)
        shutil.rmtree(run_dir)
        cpu, done = {}, 0
    t0 = time.process_time()
    summary = train(cfg, data, run_dir, resume=ok and done > 0, progress=False, stop_at_step=step)
    cpu[step] = (cpu[done] if done else 0.0) + time.process_time() - t0
    if summary["steps"] != step:
        raise RuntimeError(f"{run_dir}: training stopped at step {summary['steps']}, not {step}")
    snap.mkdir(parents=True, exist_ok=True)
    for f in run_dir.glob("policy.pt*"):
        shutil.copy2(f, snap / f.name)
    shutil.copy2(run_dir / "train.json", snap / "train.json")
    cpu_file.write_text(json.dumps({str(k): v for k, v in sorted(cpu.items())}, indent=1))
    return cpu[step]


def evaluate_point(policy: Path, data: Path, out: Path, episodes: int, seed: int) -> tuple[dict, float, float]:
    """Run ``python -m policy evaluate`` (one worker); the summary, its CPU-seconds and wall-seconds."""
    if out.is_file():
        summary = json.loads(out.read_text())
        if summary["episodes"] == episodes and summary["seed"] == seed:
            return summary, summary.get("study_cpu_s", float("nan")), summary.get("study_wall_s", float("nan"))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "policy", "evaluate", "--policy", str(policy), "--data", str(data),
                    "--episodes", str(episodes), "--seed", str(seed), "--workers", "1", "--out", str(out)],
                   check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    wall = time.perf_counter() - t0
    summary = json.loads(out.read_text())
    summary.update(study_cpu_s=cpu, study_wall_s=wall)
    out.write_text(json.dumps(summary, indent=1))
    return summary, cpu, wall


def plot(rows: list[dict], path: Path) -> None:
    from tsdcore.figure_file import save_png  # sets the Agg backend first
    import matplotlib.pyplot as plt

    # One panel per task and evaluation size (30 and 50 episodes are two rounds of the study).
    panels = sorted({(r["task"], int(r["episodes"])) for r in rows}, key=lambda p: (list(TASKS).index(p[0]), p[1]))
    if not panels:
        return
    n_cols = min(3, len(panels))
    n_rows = -(-len(panels) // n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(6.8 * n_cols, 6.4 * n_rows), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)

    def run_of(row):  # one line per run and evaluation size
        return row["recipe"], row["train_steps"], row["demos"], row["episodes"]

    runs = list(dict.fromkeys(run_of(r) for r in rows))
    # One marker per demo count (B3 of 100 scripted demos: circles).
    demo_counts = sorted({int(r["demos"]) for r in rows}, key=lambda n: (n != 100, n))
    marker_of = {str(n): "osD^v"[i % 5] for i, n in enumerate(demo_counts)}
    # One colour per recipe in every panel; runs of one recipe with other lengths get other dashes.
    recipes = list(dict.fromkeys(RECIPES)) + [n for n in dict.fromkeys(r["recipe"] for r in rows) if n not in RECIPES]
    colour_of = {name: plt.cm.tab10(i % 10) for i, name in enumerate(recipes)}
    for ax, (task, n_episodes) in zip(axes.flat, panels):
        drawn: dict[str, int] = {}
        for run in runs:
            name = run[0]
            pts = sorted((r for r in rows if r["task"] == task and int(r["episodes"]) == n_episodes
                          and run_of(r) == run),
                         key=lambda r: int(r["step"]))
            if not pts:
                continue
            x = [float(r["train_cpu_s"]) / 60 for r in pts]
            y = [100 * float(r["success_rate"]) for r in pts]
            lo = [y_i - 100 * float(r["wilson_low"]) for y_i, r in zip(y, pts)]
            hi = [100 * float(r["wilson_high"]) - y_i for y_i, r in zip(y, pts)]
            p = pts[0]
            label = (f"{name} ({p['demos']} demos): {p['down_dims']}, bs {p['batch_size']}, "
                     f"lr {float(p['lr']):g} {p['lr_schedule']} to {int(p['train_steps']) / 1000:g}k, "
                     f"{p['prediction_type']}, h{p['horizon']}/a{p['n_action_steps']}")
            if recipe_overrides(name).get("rotations") == "rotation_6d":
                label += ", 6-D rotations"
            colour, dashes = colour_of[name], ("-", "--", ":", "-.")[drawn.get(name, 0) % 4]
            drawn[name] = drawn.get(name, 0) + 1
            ax.errorbar(x, y, yerr=[lo, hi], marker=marker_of[p["demos"]], capsize=3, color=colour,
                        linestyle=dashes, label=label)
            for xi, yi, r in zip(x, y, pts):
                ax.annotate(f"{int(r['step']) / 1000:g}k", (xi, yi),
                            textcoords="offset points", xytext=(4, -10), fontsize=7, color=colour)
        kinds = {recipe_overrides(r["recipe"]).get("observations", "low_dim")
                 for r in rows if r["task"] == task and int(r["episodes"]) == n_episodes}
        for kind, floors in (("low_dim", FLOORS), ("image", IMAGE_FLOORS)):
            if kind in kinds and task in floors:
                ax.axhline(100 * floors[task], color="grey", linestyle="--", linewidth=1)
                ax.annotate(f"target {100 * floors[task]:g}%" + (" (cameras)" if kind == "image" else ""),
                            (0, 100 * floors[task]), textcoords="offset points", xytext=(3, 3), fontsize=7,
                            color="grey")
        ax.set_title(f"Time to success: {task} B3, {n_episodes} episodes per point, eval seed "
                     f"{rows[0]['eval_seed']}", fontsize=9)
        ax.set_xlabel("training CPU-minutes (1 thread); point labels: optimizer steps")
        ax.set_ylabel("success rate (%), Wilson 95% interval")
        ax.set_ylim(-3, 103)
        ax.set_xlim(left=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    save_png(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", default="can", help="comma-separated, from " + ",".join(TASKS))
    parser.add_argument("--recipes", default="w32_sample",
                        help="comma-separated, from " + ",".join(RECIPES))
    parser.add_argument("--train-steps", type=int, default=None, help="total steps of every run (default: per recipe)")
    parser.add_argument("--snapshots", default="0.33,0.67,1", help="fractions of train_steps (<= 1) or steps")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--eval-seed", type=int, default=1000, help="never one of the tables' seeds 0-9")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    parser.add_argument("--work", type=Path, default=REPO / ".cache" / "recipe_study")
    parser.add_argument("--demos", default=DEMOS, help="demo file per task, {task} replaced (default: %(default)s)")
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args(argv)
    if 0 <= args.eval_seed <= 9:
        raise SystemExit("--eval-seed 0-9 are the final tables' seeds; use another (default 1000)")
    from tsdpipe.reports.tables import wilson_interval

    csv_path, png_path = args.out / "recipe_study.csv", args.out / "recipe_study.png"
    rows = read_rows(csv_path)
    if args.plot_only:
        plot(rows, png_path)
        return 0
    tasks = args.tasks.split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        raise SystemExit(f"unknown task(s) {unknown} (known: {', '.join(TASKS)})")
    plan = [(t, r, recipe_config(r, args.train_steps)) for t in tasks for r in args.recipes.split(",")]
    b3 = {task: build_b3(task, args.work, args.demos) for task in tasks}  # (path, demo count)
    for task, name, cfg in plan:
        data, n_demos = b3[task]
        run_dir = data.parent / name / f"steps{cfg.train_steps}"
        for step in snapshot_steps(args.snapshots, cfg.train_steps):
            row = {"task": task, "demos": n_demos, "recipe": name, **recipe_row_fields(cfg),
                   "train_steps": cfg.train_steps, "step": step, "eval_seed": args.eval_seed,
                   "episodes": args.episodes}
            if any(point_key(r) == point_key(row) for r in rows):
                print(f"[study] {task} {name} step {step}: done, skipped", file=sys.stderr)
                continue
            print(f"[study] {time.strftime('%H:%M:%S')} {task} {name}: training to step {step}", file=sys.stderr)
            cpu = train_to(cfg, data, run_dir, step)
            print(f"[study] {time.strftime('%H:%M:%S')} {task} {name} step {step}: {cpu:.0f} CPU-s; evaluating",
                  file=sys.stderr)
            summary, eval_cpu, eval_wall = evaluate_point(
                run_dir / f"step{step}" / "policy.pt", data,
                run_dir / f"step{step}" / f"eval_seed{args.eval_seed}_{args.episodes}.json",
                args.episodes, args.eval_seed)
            low, high = wilson_interval(summary["successes"], summary["episodes"])
            row.update(train_cpu_s=round(cpu, 1), successes=summary["successes"],
                       success_rate=round(summary["success_rate"], 4), wilson_low=round(low, 4),
                       wilson_high=round(high, 4), eval_cpu_s=round(eval_cpu, 1), eval_wall_s=round(eval_wall, 1))
            rows = add_row(csv_path, row)
            plot(rows, png_path)
            print(f"[study] {time.strftime('%H:%M:%S')} {task} {name} step {step}: "
                  f"{summary['successes']}/{summary['episodes']} ({eval_cpu:.0f} eval CPU-s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
