"""Why a task's B3 policies fail, and what one change does to it: failure classes per variant.

Each variant is one change from the pipeline's recipe for the task (``config.yaml``'s policy
settings, e.g. Can's 10000 steps, with a run's ``--configfile`` over them): a policy setting
(trained anew), an evaluation setting (DDIM steps; it reuses the trainings of the variant without
it), or other demonstrations
(``--data-variant NAME=B3.hdf5``: the B3 of a demo file made by a changed scripted expert).
Every variant gets ``--seeds`` training seeds, every policy is evaluated on the same
``--episodes`` episodes of ``--eval-seed`` (default 1000, the development seed; the tables use 0),
and each episode is classed by the phase it failed after and how (:mod:`tsdcore.phases`).
Printed, and written to ``--out``:

- ``failure_study_seed<eval seed>.csv``: per variant and training seed, the episodes of every class
  (:func:`tsdpipe.reports.failures.failure_table`, the ``dataset`` column holding the variant);
- ``failure_study_seed<eval seed>_comparisons.csv``: each variant minus ``--reference``
  (``baseline``) in the share of episodes failing after each phase (paired hierarchical
  bootstrap over seeds and episodes);
- ``failure_study_seed<eval seed>_differences.csv``: the same pairs in success and in progress
  (:func:`tsdpipe.reports.comparisons.comparison_table`, printed too);
- ``failure_study_seed<eval seed>.png``: the classes of every variant, stacked.

Trainings and evaluations live in ``--work`` (default ``.cache/failure_study``, git-ignored) and
are reused on a rerun; ``--records`` puts the evaluations elsewhere (a folder kept in the
repository), and a policy whose evaluation is recorded there is not trained again. A dataset inside a pipeline results folder
(``<results>/<task>/datasets/<NAME>.hdf5``) lends the study that folder's trainings of it wherever
their recorded configuration equals the variant's, and its evaluations of them wherever they ran
the study's (eval seed, episodes, ``--workers``, DDIM steps: the pipeline runs 2 workers), so a
published table's episodes are read, not rerun. ``--pairs`` compares other pairs than every
variant with ``--reference``.

    python benchmarks/failure_study.py --task can --data results/can/datasets/B3.hdf5 \\
        --variants baseline,ddim20 --seeds 0,1,2 --episodes 50
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]

# name -> (policy settings changed from the pipeline's recipe, evaluation settings changed)
VARIANTS: dict[str, tuple[dict, dict]] = {
    "baseline": ({}, {}),
    "ddim5": ({}, {"num_inference_steps": 5}),
    "ddim20": ({}, {"num_inference_steps": 20}),
    "a4": ({"n_action_steps": 4}, {}),
    "a12": ({"n_action_steps": 12}, {}),
    "obs1": ({"n_obs_steps": 1}, {}),
    "h32": ({"horizon": 32, "n_action_steps": 16}, {}),
    "rot6d": ({"rotations": "rotation_6d"}, {}),
    "rot6d_steps2x": ({"rotations": "rotation_6d", "train_steps": "2x"}, {}),
    "rot6d_w64": ({"rotations": "rotation_6d", "down_dims": (64, 128, 256)}, {}),
}
# Settings that do not change what a training computes.
BOOKKEEPING = ("checkpoint_every", "log_every", "device", "num_threads")


@dataclass(frozen=True)
class Variant:
    """One arm of the study: its name, training data, and what it changes."""

    name: str
    data: Path
    policy: dict = field(default_factory=dict)
    evaluation: dict = field(default_factory=dict)
    data_name: str = "default"


def run_config(config_files=()) -> dict:
    """A run's config as Snakemake merges it: ``config.yaml``, then each ``--configfile`` over it."""
    from snakemake.utils import update_config

    config = {}
    for path in (REPO / "config.yaml", *config_files):
        update_config(config, yaml.safe_load(Path(path).read_text()) or {})
    return config


def pipeline_recipe(task: str, config_files=()) -> dict:
    """The policy settings a run trains ``task`` with (its config's params, then the task's): the
    default run's, or with ``config_files`` the run started with them."""
    config = run_config(config_files)["policy"]
    return {**config.get("params", {}), **config.get("tasks", {}).get(task, {}).get("params", {})}


def training_config(task: str, variant: Variant, seed: int, config_files=()):
    """The variant's training: the run's recipe (:func:`pipeline_recipe`) with its changes ("2x"
    doubles the recipe's ``train_steps``)."""
    from policy.config import PolicyConfig

    recipe = pipeline_recipe(task, config_files)
    full = {**PolicyConfig().to_dict(), **recipe}
    changes = {k: 2 * full[k] if v == "2x" else v for k, v in variant.policy.items()}
    return PolicyConfig.from_dict({**recipe, **changes, "seed": seed, "num_threads": 1})


def _same_training(a: dict, b: dict) -> bool:
    return {k: v for k, v in a.items() if k not in BOOKKEEPING} == {k: v for k, v in b.items() if k not in BOOKKEEPING}


def trained_policy(task: str, variant: Variant, seed: int, work: Path, config_files=()) -> Path:
    """The policy.pt of ``variant``'s training with ``seed``: the pipeline's if its B3 lies in a
    results folder that holds the same training, else one trained (or resumed) in ``work``. A
    training already in ``work`` with another recipe (another run's config) is an error, not reused."""
    from policy.model import load_policy
    from policy.train import train

    cfg = training_config(task, variant, seed, config_files)
    data = variant.data.absolute()  # not resolve(): a cached result is a link into the cache
    if data.parent.name == "datasets":
        candidate = data.parents[1] / "policies" / data.stem / f"seed{seed}" / "policy.pt"
        if candidate.is_file() and _same_training(load_policy(candidate, "cpu")[1]["config"], cfg.to_dict()):
            return candidate
    key = "+".join(f"{k}={v}" for k, v in sorted(variant.policy.items())) or "recipe"
    out = work / task / variant.data_name / key / f"seed{seed}"
    if not (out / "train.json").is_file():  # written last: the training ended
        print(f"train {variant.name} seed {seed} -> {out}", flush=True)
        train(cfg, variant.data, out, resume=(out / "checkpoint.pt").is_file(), progress=False)
    trained, wanted = load_policy(out / "policy.pt", "cpu")[1]["config"], cfg.to_dict()
    if not _same_training(trained, wanted):
        changed = sorted(k for k in wanted.keys() | trained.keys()
                         if k not in BOOKKEEPING and trained.get(k) != wanted.get(k))
        raise SystemExit(f"{out}: trained with other settings than this study's recipe ({', '.join(changed)}); "
                         "move it away or use another --work")
    return out / "policy.pt"


def pipeline_evaluation(task: str, variant: Variant, seed: int, policy: Path, args) -> dict | None:
    """The pipeline's evaluation record of ``policy`` (``<results>/<task>/eval/<NAME>/seed<seed>.json``
    beside a pipeline's ``policies/<NAME>/seed<seed>/policy.pt``) if it ran exactly the evaluation
    this study would: the same eval seed, episodes, workers (they batch the episodes), DDIM steps and
    episode length. None otherwise."""
    from policy.model import policy_metadata
    from tsdcore import sim

    if policy.parents[2].name != "policies":
        return None
    record_path = policy.parents[3] / "eval" / policy.parents[1].name / f"{policy.parent.name}.json"
    if not record_path.is_file():
        return None
    record = json.loads(record_path.read_text())
    wanted = {
        "eval_seed": args.eval_seed,
        "episodes": args.episodes,
        "workers": min(args.workers, args.episodes),
        "num_inference_steps": variant.evaluation.get("num_inference_steps")
        or policy_metadata(policy)["config"]["num_inference_steps"],
        "max_steps": sim.TASKS[task].max_steps,
        "train_seed": seed,
    }
    if any(record.get(key) != value for key, value in wanted.items()):
        return None
    return {**record, "tags": {**record.get("tags", {}), "dataset": variant.name}, "lent_from": str(record_path)}


def evaluation_record(task: str, variant: Variant, seed: int, args) -> Path:
    """Where the evaluation of ``variant``'s training with ``seed`` is recorded (under ``--records``)."""
    return (Path(args.records or args.work) / task / "eval" / f"seed{args.eval_seed}_n{args.episodes}"
            / variant.name / f"seed{seed}.json")


def evaluation(task: str, variant: Variant, seed: int, policy: Path, args) -> Path:
    """Record the evaluation of ``policy`` (not recorded yet): the pipeline's own where it ran this
    study's (:func:`pipeline_evaluation`), a new one otherwise. A record outlives its policy, so it
    says which kind of CPU trained it (``trained_on``, train.json's ``cpu``)."""
    from policy.evaluate import evaluate
    from tsdcore.cli_util import write_json

    out = evaluation_record(task, variant, seed, args)
    record = pipeline_evaluation(task, variant, seed, policy, args)
    if record is not None:
        print(f"evaluate {variant.name} seed {seed}: the pipeline's {record['lent_from']}", flush=True)
    else:
        print(f"evaluate {variant.name} seed {seed} -> {out}", flush=True)
        t0 = time.perf_counter()
        record = evaluate(policy, variant.data, args.episodes, args.eval_seed, workers=args.workers,
                          num_inference_steps=variant.evaluation.get("num_inference_steps"),
                          tags={"dataset": variant.name})
        print(f"  {time.perf_counter() - t0:.0f} s", flush=True)
    summary = policy.parent / "train.json"
    if summary.is_file():
        record["trained_on"] = json.loads(summary.read_text()).get("cpu")
    write_json(out, record)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="can")
    parser.add_argument("--data", required=True, help="the task's B3 (results/<task>/datasets/B3.hdf5)")
    parser.add_argument("--variants", default="baseline",
                        help=f"comma-separated, of {', '.join(VARIANTS)} (empty: only the --data-variant ones)")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--data-variant", action="append", default=[], metavar="NAME=PATH",
                        help="a variant trained on another B3 (other demos), with the recipe unchanged")
    parser.add_argument("--reference", default="baseline", help="the variant every other one is compared with")
    parser.add_argument("--pairs", default="", metavar="A:B,...",
                        help="compare these pairs of variants (A minus B) instead of each with --reference")
    parser.add_argument("--work", default=str(REPO / ".cache" / "failure_study"))
    parser.add_argument("--records", default=None,
                        help="where evaluations are recorded (default: --work); a policy whose evaluation is "
                             "recorded there is not trained again, so a kept folder of records carries a study "
                             "to another machine")
    parser.add_argument("--configfile", type=Path, action="append", default=[],
                        help="a run's --configfile over config.yaml: its recipe is the one trained")
    parser.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = parser.parse_args(argv)

    from tsdcore.figure_file import save_png
    from tsdcore.phases import PHASES
    from tsdpipe.reports.comparisons import comparison_table
    from tsdpipe.reports.failures import failure_comparisons, failure_table, pooled_classes
    from tsdpipe.reports.figures import failure_bars
    from tsdpipe.reports.tables import episode_rows

    chosen = [v for v in args.variants.split(",") if v]
    unknown = [v for v in chosen if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant {unknown[0]!r}; known: {', '.join(VARIANTS)}")
    variants = [Variant(v, Path(args.data), *VARIANTS[v]) for v in chosen]
    for item in args.data_variant:
        name, _, path = item.partition("=")
        if not path or name in VARIANTS:
            parser.error(f"--data-variant {item!r}: expected NAME=PATH with a NAME not in {', '.join(VARIANTS)}")
        variants.append(Variant(name, Path(path), data_name=name))
    paths = []
    for variant in variants:
        for seed in (int(s) for s in args.seeds.split(",")):
            record = evaluation_record(args.task, variant, seed, args)
            if not record.is_file():
                policy = trained_policy(args.task, variant, seed, Path(args.work), args.configfile)
                record = evaluation(args.task, variant, seed, policy, args)
            paths.append(record)
    episodes = episode_rows(paths)
    table = failure_table(episodes)
    names = [v.name for v in variants]
    pairs = [(n, args.reference) for n in names if n != args.reference] if args.reference in names else []
    if args.pairs:
        pairs = [tuple(pair.split(":", 1)) for pair in args.pairs.split(",")]
        unknown = sorted({n for pair in pairs for n in pair} - set(names))
        if unknown or any(len(pair) != 2 for pair in pairs):
            parser.error(f"--pairs {args.pairs!r}: expected A:B pairs of variants ({', '.join(names)})")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"failure_study_seed{args.eval_seed}"
    table.to_csv(out / f"{stem}.csv", index=False)
    success = comparison_table(episodes, pairs)
    success.to_csv(out / f"{stem}_differences.csv", index=False)
    phases = failure_comparisons(episodes, pairs)
    phases.to_csv(out / f"{stem}_comparisons.csv", index=False)
    pooled = pooled_classes(table).sort_values("dataset", key=lambda c: c.map(names.index), kind="stable")
    save_png(failure_bars(pooled, PHASES), out / f"{stem}.png")
    with_rate = pooled.pivot_table(index="dataset", columns="class", values="count", aggfunc="sum", fill_value=0)
    print(with_rate.reindex([n for n in names if n in with_rate.index]).to_string())
    for _, row in success.iterrows():
        print(f"{row.dataset_a} - {row.dataset_b}: {row.metric} {100 * row['diff']:+.1f} pp [{100 * row.ci_low:+.1f}, "
              f"{100 * row.ci_high:+.1f}]")
    for _, row in phases.iterrows():
        print(f"{row.dataset_a} - {row.dataset_b}: failed after {row.stopped_after} {100 * row['diff']:+.1f} pp "
              f"[{100 * row.ci_low:+.1f}, {100 * row.ci_high:+.1f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
