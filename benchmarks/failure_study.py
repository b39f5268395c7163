"""Why a task's B3 policies fail, and what one change does to it: failure classes per variant.

Each variant is one change from the pipeline's recipe for the task (``config.yaml``'s policy
settings, e.g. Can's 10000 steps): a policy setting (trained anew, ``--seeds`` training seeds) or
an evaluation setting (DDIM steps, reusing the trainings of the variant without it). Every policy
is evaluated on the same ``--episodes`` episodes of ``--eval-seed`` (default 1000, the development
seed; the tables use 0), and each episode is classed by the phase it failed after and how
(:mod:`tsdcore.phases`). Printed and written to ``--out``:

- ``failure_study.csv``: per variant and training seed, the episodes of every class
  (:func:`tsdpipe.failures.failure_table`, the ``dataset`` column holding the variant);
- ``failure_study_comparisons.csv``: each variant minus ``baseline``, in success and in the share
  of episodes failing after each phase (paired hierarchical bootstrap over seeds and episodes).

Trainings and evaluations live in ``--work`` (default ``.cache/failure_study``, git-ignored) and
are reused on a rerun; ``--pipeline-results`` reuses the pipeline's own B3 trainings where their
recorded configuration equals the variant's.

    python benchmarks/failure_study.py --task can --data results/can/datasets/B3.hdf5 \\
        --pipeline-results results --variants baseline,ddim20 --seeds 0,1,2 --episodes 50
"""

from __future__ import annotations

import argparse
import sys
import time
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
}
# Settings that do not change what a training computes.
BOOKKEEPING = ("checkpoint_every", "log_every", "device", "num_threads")


def pipeline_recipe(task: str) -> dict:
    """The policy settings the default run trains ``task`` with (config.yaml: params, then the task's)."""
    config = yaml.safe_load((REPO / "config.yaml").read_text())["policy"]
    return {**config.get("params", {}), **config.get("tasks", {}).get(task, {}).get("params", {})}


def training_config(task: str, variant: str, seed: int):
    from policy.config import PolicyConfig

    return PolicyConfig.from_dict({**pipeline_recipe(task), **VARIANTS[variant][0], "seed": seed,
                                   "num_threads": 1})


def _same_training(a: dict, b: dict) -> bool:
    return {k: v for k, v in a.items() if k not in BOOKKEEPING} == {k: v for k, v in b.items() if k not in BOOKKEEPING}


def trained_policy(task: str, variant: str, seed: int, data: Path, work: Path, pipeline: Path | None) -> Path:
    """The policy.pt of ``variant``'s training with ``seed``: the pipeline's if it is the same
    training, else one trained (or resumed) in ``work``."""
    from policy.model import load_policy
    from policy.train import train

    cfg = training_config(task, variant, seed)
    if pipeline is not None:
        candidate = pipeline / task / "policies" / "B3" / f"seed{seed}" / "policy.pt"
        if candidate.is_file() and _same_training(load_policy(candidate, "cpu")[1]["config"], cfg.to_dict()):
            return candidate
    key = "+".join(f"{k}={v}" for k, v in sorted(VARIANTS[variant][0].items())) or "recipe"
    out = work / task / key / f"seed{seed}"
    if not (out / "train.json").is_file():  # written last: the training ended
        print(f"train {variant} seed {seed} -> {out}", flush=True)
        train(cfg, data, out, resume=(out / "checkpoint.pt").is_file(), progress=False)
    return out / "policy.pt"


def evaluation(task: str, variant: str, seed: int, policy: Path, data: Path, args) -> Path:
    from policy.evaluate import evaluate

    out = Path(args.work) / task / "eval" / f"seed{args.eval_seed}_n{args.episodes}" / variant / f"seed{seed}.json"
    if not out.is_file():
        print(f"evaluate {variant} seed {seed} -> {out}", flush=True)
        t0 = time.perf_counter()
        evaluate(policy, data, args.episodes, args.eval_seed, out=out, workers=args.workers,
                 num_inference_steps=VARIANTS[variant][1].get("num_inference_steps"), tags={"dataset": variant})
        print(f"  {time.perf_counter() - t0:.0f} s", flush=True)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="can")
    parser.add_argument("--data", required=True, help="the task's B3 (results/<task>/datasets/B3.hdf5)")
    parser.add_argument("--variants", default="baseline", help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--pipeline-results", default=None, help="a results folder whose B3 trainings to reuse")
    parser.add_argument("--work", default=str(REPO / ".cache" / "failure_study"))
    parser.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = parser.parse_args(argv)

    from tsdpipe.comparisons import comparison_table
    from tsdpipe.failures import failure_comparisons, failure_table, pooled_classes
    from tsdpipe.reports import episode_rows

    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant {unknown[0]!r}; known: {', '.join(VARIANTS)}")
    data, work = Path(args.data), Path(args.work)
    pipeline = Path(args.pipeline_results) if args.pipeline_results else None
    paths = []
    for variant in variants:
        for seed in (int(s) for s in args.seeds.split(",")):
            policy = trained_policy(args.task, variant, seed, data, work, pipeline)
            paths.append(evaluation(args.task, variant, seed, policy, data, args))
    episodes = episode_rows(paths)
    table = failure_table(episodes)
    pairs = [(v, "baseline") for v in variants if v != "baseline"] if "baseline" in variants else []
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "failure_study.csv", index=False)
    success = comparison_table(episodes, pairs)
    phases = failure_comparisons(episodes, pairs)
    phases.to_csv(out / "failure_study_comparisons.csv", index=False)
    pooled = pooled_classes(table)
    with_rate = pooled.pivot_table(index="dataset", columns="class", values="count", aggfunc="sum", fill_value=0)
    print(with_rate.reindex([v for v in variants if v in with_rate.index]).to_string())
    for _, row in success.iterrows():
        print(f"{row.dataset_a} - baseline: success {100 * row['diff']:+.1f} pp [{100 * row.ci_low:+.1f}, "
              f"{100 * row.ci_high:+.1f}]")
    for _, row in phases.iterrows():
        print(f"{row.dataset_a} - baseline: failed after {row.stopped_after} {100 * row['diff']:+.1f} pp "
              f"[{100 * row.ci_low:+.1f}, {100 * row.ci_high:+.1f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
