"""``python -m tsdpipe.reports <verb>``: tables, figures and provenance from the pipeline's outputs.

Verbs
-----
success   results/tables/success.csv (task, dataset, seed, eval_seed, episodes, successes,
          success_rate) from evaluation JSONs (``python -m policy evaluate --tag dataset=... ``);
          ``seed`` is the training seed
comparisons  results/tables/comparisons.csv: paired differences between datasets in success
          and in progress through the phases (:mod:`tsdpipe.reports.comparisons`)
cost      results/tables/cost.csv: core-hours of training and evaluation per task and dataset,
          from the training and evaluation records (:mod:`tsdpipe.reports.cost`)
failures  results/tables/failures.csv (each policy's episodes by the phase they failed after
          and how) and failure_comparisons.csv (paired differences of those shares;
          :mod:`tsdpipe.reports.failures`)
summary   results/summary.md: per task, frames and success of every dataset side by side
figures   success vs frames per task, ablation and expansion bars, comparisons' forest plot,
          failure classes per task (PNG and PDF)
manifest  results/manifest.json: sha256 of every artifact (and of each JSON one without its
          timings), the config, the code version
publish   the result tables and verdicts of README.md and docs/ from a results folder
          (:mod:`tsdpipe.reports.publish`)
collect   one record from the records of several runs (a task's datasets from each results
          folder), with the tables, figures and manifest publish reads
          (:mod:`tsdpipe.reports.collect`)
archive   a run's record (tables, evaluation records, training summaries, the published
          figures) copied into a folder kept with the code, from which publish reruns
          (:mod:`tsdpipe.reports.archive`)

Success is reported as the pooled rate over all episodes of all seeds of a (task, dataset),
with a 95% Wilson score interval on those pooled episodes (episodes are Bernoulli trials; the
interval covers episode-level sampling, and seeds enter only as more episodes).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Sequence

import pandas as pd

from tsdpipe.reports.comparisons import comparison_table, read_comparisons
from tsdpipe.reports.failures import failure_comparisons, failure_table
from tsdpipe.reports.tables import (episode_rows, git_version, manifest_entry, read_failure_table,
                                    success_rows, summary_markdown)


def _write_csv(table: pd.DataFrame, path) -> None:
    """A table as CSV at ``path``, its folder made if missing."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)


def _cmd_summary(args: argparse.Namespace) -> None:
    comparisons = read_comparisons(args.comparisons) if args.comparisons else None
    failure_comparisons = pd.read_csv(args.failure_comparisons) if args.failure_comparisons else None
    text = summary_markdown(pd.read_csv(args.frames), pd.read_csv(args.success), comparisons,
                            read_failure_table(args.failures) if args.failures else None, failure_comparisons)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)


def _cmd_figures(args: argparse.Namespace) -> None:
    from tsdpipe.reports.figures import result_figures

    result_figures(args.frames, args.success, args.comparisons, args.failures,
                   {"success_vs_frames": args.success_vs_frames, "ablations": args.ablations,
                    "expansion": args.expansion, "forest": args.forest, "failure_bars": args.failure_bars})


def _cmd_manifest(args: argparse.Namespace) -> None:
    from tsdcore.cli_util import write_json

    artifacts = {str(p): manifest_entry(p) for p in sorted(args.files)}
    config = json.loads(args.config_json) if args.config_json else None
    write_json(args.out, {"code": git_version(Path(args.repo)), "config": config, "artifacts": artifacts})


def _cmd_comparisons(args: argparse.Namespace) -> None:
    table = comparison_table(episode_rows(args.evals))
    _write_csv(table, args.csv)


def _phase_skills(items) -> dict:
    """``{task: phase_skill_shares(...)}`` from ``--skills TASK REPLAY SALIENCY`` triples."""
    from tsdcore.cli_util import read_json
    from tsdcore.saliency_file import read_masks
    from tsdpipe.reports.failures import phase_skill_shares

    skills = {}
    for task, replay_path, saliency_path in items or []:
        replay = read_json(replay_path)
        names, precise, agile, _ = read_masks(saliency_path)
        if not isinstance(replay, dict) or "demos" not in replay or "per_demo" not in replay:
            raise ValueError(f"{replay_path}: not a replay report (no demos and per_demo)")
        index = {name: i for i, name in enumerate(names)}
        missing = [name for name in replay["demos"] if name not in index]
        if missing:
            raise ValueError(f"{replay_path}: demos {missing[:3]} are not in {saliency_path}")
        order = [index[name] for name in replay["demos"]]
        skills[task] = phase_skill_shares(task, [r["phase_steps"] for r in replay["per_demo"]],
                                          [precise[i] for i in order], [agile[i] for i in order])
    return skills


def _cmd_failures(args: argparse.Namespace) -> None:
    episodes = episode_rows(args.evals)
    compared = failure_comparisons(episodes, skills=_phase_skills(args.skills))
    for table, path in ((failure_table(episodes), args.csv), (compared, args.comparisons_csv)):
        _write_csv(table, path)


def _cmd_publish(args: argparse.Namespace) -> None:
    from tsdpipe.reports.publish import publish

    publish(args.results, args.figures, args.documents, args.figure_dir)


def _cmd_archive(args: argparse.Namespace) -> None:
    from tsdpipe.reports.archive import archive

    written = archive(args.results, args.figures, args.out, replace=args.replace)
    print(f"{args.out}: {len(written)} files")


def _cmd_collect(args: argparse.Namespace) -> None:
    from tsdpipe.reports.collect import collect, read_sources, recorded_sources

    sources = (recorded_sources(args.sources_of) if args.sources_of else []) + read_sources(args.source or [])
    if not sources:
        raise ValueError("collect: give --source RESULTS TASK DATASET... or --sources-of RECORD")
    written = collect(sources, args.out, repo=args.repo, replace=args.replace)
    print(f"{args.out}: {len(written)} files")


def _cmd_cost(args: argparse.Namespace) -> None:
    from tsdpipe.reports.cost import cost_table

    table = cost_table(args.trainings, args.evaluations)
    _write_csv(table, args.csv)


def _cmd_success(args: argparse.Namespace) -> None:
    table = success_rows(args.evals)
    _write_csv(table, args.csv)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.reports", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("success", help="success table from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True)
    p.set_defaults(run=_cmd_success)
    p = verbs.add_parser("comparisons", help="paired dataset differences from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True)
    p.set_defaults(run=_cmd_comparisons)
    p = verbs.add_parser("failures", help="failure classes and their paired differences from evaluation JSONs")
    p.add_argument("evals", nargs="+")
    p.add_argument("--csv", required=True, help="failures.csv: episodes per policy and class")
    p.add_argument("--comparisons-csv", required=True, help="failure_comparisons.csv: paired differences")
    p.add_argument("--skills", nargs=3, action="append", metavar=("TASK", "REPLAY", "SALIENCY"),
                   help="a task's replay.json and saliency.h5: how precise and agile the demos' way to each "
                        "phase is (repeat per task)")
    p.set_defaults(run=_cmd_failures)
    p = verbs.add_parser("cost", help="core-hours of training and evaluation from their records")
    p.add_argument("--trainings", nargs="+", required=True, help="train.json of every policy")
    p.add_argument("--evaluations", nargs="+", required=True, help="every evaluation JSON")
    p.add_argument("--csv", required=True)
    p.set_defaults(run=_cmd_cost)
    p = verbs.add_parser("summary", help="paper-shaped Markdown summary")
    p.add_argument("--frames", required=True)
    p.add_argument("--success", required=True)
    p.add_argument("--comparisons", default=None, help="comparisons.csv (adds a sentence per comparison)")
    p.add_argument("--failures", default=None, help="failures.csv (adds a paragraph per task)")
    p.add_argument("--failure-comparisons", default=None, help="failure_comparisons.csv (for that paragraph)")
    p.add_argument("--out", required=True)
    p.set_defaults(run=_cmd_summary)
    p = verbs.add_parser("figures", help="success vs frames, ablation and expansion bars")
    p.add_argument("--frames", required=True)
    p.add_argument("--success", required=True)
    p.add_argument("--success-vs-frames", required=True, help="figure stem (writes .png and .pdf)")
    p.add_argument("--ablations", required=True, help="figure stem (writes .png and .pdf)")
    p.add_argument("--expansion", required=True, help="figure stem (writes .png and .pdf)")
    p.add_argument("--comparisons", required=True, help="comparisons.csv for the forest plot")
    p.add_argument("--forest", required=True, help="figure stem of the comparisons' forest plot")
    p.add_argument("--failures", required=True, help="failures.csv for the failure bars")
    p.add_argument("--failure-bars", required=True, help="figure stem of the failure classes per task")
    p.set_defaults(run=_cmd_figures)
    p = verbs.add_parser("manifest", help="sha256 of every artifact, config, code version")
    p.add_argument("files", nargs="+")
    p.add_argument("--config-json", default=None, help="the run's resolved configuration (JSON)")
    p.add_argument("--repo", default=".", help="repository whose commit made the artifacts")
    p.add_argument("--out", required=True)
    p.set_defaults(run=_cmd_manifest)
    p = verbs.add_parser("publish", help="fill the generated result blocks of README.md and docs/")
    p.add_argument("documents", nargs="+", type=Path, help="Markdown files with generated blocks")
    p.add_argument("--results", type=Path, default=Path("results"), help="the run's results folder")
    p.add_argument("--figures", type=Path, default=Path("figures"), help="the run's figures folder")
    p.add_argument("--figure-dir", type=Path, default=Path("docs/figures"),
                   help="where the documents' figures are copied")
    p.set_defaults(run=_cmd_publish)
    p = verbs.add_parser("archive", help="keep a run's record (tables, evaluation records) with the code")
    p.add_argument("--results", type=Path, default=Path("results"), help="the run's results folder")
    p.add_argument("--figures", type=Path, default=Path("figures"), help="the run's figures folder")
    p.add_argument("--out", type=Path, required=True, help="the record's folder (e.g. runs/default)")
    p.add_argument("--replace", action="store_true", help="overwrite an existing record")
    p.set_defaults(run=_cmd_archive)
    p = verbs.add_parser("collect", help="one record from the records of several runs, for publish")
    p.add_argument("--source", nargs="+", action="append", metavar="RESULTS TASK DATASET",
                   help="a results folder, a task and its datasets to take from it (repeat per source)")
    p.add_argument("--sources-of", type=Path, default=None, metavar="RECORD",
                   help="also every source a collected record was made from (its manifest), before the --source ones")
    p.add_argument("--out", type=Path, required=True, help="the record's folder (e.g. runs/verdict)")
    p.add_argument("--repo", type=Path, default=Path("."), help="repository whose commit collects the record")
    p.add_argument("--replace", action="store_true", help="overwrite an existing record")
    p.set_defaults(run=_cmd_collect)
    from tsdcore.cli_util import dispatch

    return dispatch(parser, argv)
