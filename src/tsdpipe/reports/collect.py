"""A record collected from the records of several runs, published like one run's.

``python -m tsdpipe.reports collect --source results can B1 B2 B3 --source results/five_tasks
transport B1 B2 B3 --out runs/verdict`` takes, from each source (a pipeline run's results folder,
one task, some of its datasets), the small files :mod:`tsdpipe.reports.archive` keeps of a run:
every evaluation record ``<task>/eval/<dataset>/seed<s>.json``, its training summary
``<task>/policies/<dataset>/seed<s>/train.json`` and the dataset's frame-count row
``<task>/datasets/<dataset>.json``. It copies them into ``out`` in the results folder's layout
and writes from the copies what a finished run's report rules write: ``tables/`` (frames,
success, comparisons, failures, cost), ``summary.md``, ``figures/`` and ``manifest.json``, whose
``collected_from`` names every source (and the commit of the source run's own manifest, where it
has one) and whose ``code`` is the commit that collected them. ``reports publish --results
runs/NAME --figures runs/NAME/figures`` then fills README.md and docs/ from it.

Use it when the datasets a verdict compares were trained by different runs (a task of the
default run beside tasks of the five-task run): one table, made by the same code as a run's,
from records anyone can recollect. Every (task, dataset) comes from one source; everything is
checked before anything is written, and an existing record is replaced only when asked.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Sequence

import pandas as pd

from tsdcore.cli_util import read_json, write_json
from tsdpipe.datasets.registry import DATASETS
from tsdpipe.reports.archive import EVALUATIONS, FRAME_ROWS, TRAININGS, write_record
from tsdpipe.reports.comparisons import comparison_table, read_comparisons
from tsdpipe.reports.cost import cost_table
from tsdpipe.reports.failures import failure_comparisons, failure_table
from tsdpipe.reports.figures import result_figures
from tsdpipe.reports.publish import FIGURES
from tsdpipe.reports.tables import (episode_rows, git_version, manifest_entry, read_failure_table, success_rows,
                                    summary_markdown)


def source_files(results: Path, task: str, dataset: str) -> list[Path]:
    """The record of ``dataset`` of ``task`` in the results folder ``results``: its evaluation
    records, their training summaries and its frame-count row, checked.

    ValueError naming the folder and what is missing or inconsistent: no evaluation record, a
    record of another task or dataset, a record without its ``train.json``, no frame-count row.
    """
    results = Path(results)
    where = f"{results}: {task} {dataset}"
    if dataset not in DATASETS:
        raise ValueError(f"{where}: unknown dataset {dataset!r} (known: {', '.join(DATASETS)})")
    evals = sorted((results / task / "eval" / dataset).glob("seed*.json"))
    if not evals:
        raise ValueError(f"{where}: no evaluation record ({results / task / 'eval' / dataset}/seed*.json)")
    files = []
    for path in evals:
        record = read_json(path)
        found = (record.get("task"), record.get("tags", {}).get("dataset")) if isinstance(record, dict) else None
        if found != (task, dataset):
            raise ValueError(f"{path}: the record of {found}, not of ({task!r}, {dataset!r})")
        training = results / task / "policies" / dataset / path.stem / "train.json"
        if not training.is_file():
            raise ValueError(f"{path}: its training summary {training} is missing")
        files += [path, training]
    row = results / task / "datasets" / f"{dataset}.json"
    if not row.is_file():
        raise ValueError(f"{where}: no frame-count row ({row})")
    return files + [row]


def write_tables(out: Path) -> None:
    """``tables/``, ``summary.md`` and ``figures/`` of the record in ``out`` (its copied
    evaluation records, training summaries and frame-count rows), by the report verbs' functions,
    each table written and read back as the pipeline's rules pass it on."""
    from tsdpipe.datasets.build import main as datasets_main

    evals = sorted(out.glob(EVALUATIONS))
    trainings = sorted(out.glob(TRAININGS))
    rows = [str(p) for p in sorted(out.glob(FRAME_ROWS))]
    tables, figures = out / "tables", out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    path = {name: tables / f"{name}.csv" for name in ("frames", "success", "comparisons", "failures",
                                                       "failure_comparisons", "cost")}
    datasets_main(["table", *rows, "--csv", str(path["frames"]), "--md", str(tables / "frames.md")])
    episodes = episode_rows(evals)
    for name, table in (("success", success_rows(evals)), ("comparisons", comparison_table(episodes)),
                        ("failures", failure_table(episodes)), ("failure_comparisons", failure_comparisons(episodes)),
                        ("cost", cost_table(trainings, evals))):
        table.to_csv(path[name], index=False)
    (out / "summary.md").write_text(summary_markdown(
        pd.read_csv(path["frames"]), pd.read_csv(path["success"]), read_comparisons(path["comparisons"]),
        read_failure_table(path["failures"]), pd.read_csv(path["failure_comparisons"])))
    result_figures(path["frames"], path["success"], path["comparisons"], path["failures"],
                   {"success_vs_frames": figures / "success_vs_frames", "ablations": figures / "ablations",
                    "expansion": figures / "expansion", "forest": figures / Path(FIGURES["glance"]).stem,
                    "failure_bars": figures / Path(FIGURES["details"]).stem})


def collect(sources: Sequence[tuple[str | Path, str, Sequence[str]]], out: Path, repo: Path = Path("."),
            replace: bool = False) -> list[Path]:
    """Collect the records of ``sources`` (``(results folder, task, datasets)`` triples) into
    ``out`` and make its tables, summary, figures and manifest; the files written.

    ValueError (nothing written) for a (task, dataset) given twice, a source's missing or
    inconsistent record (:func:`source_files`), or ``out`` already holding a record when
    ``replace`` is false.
    """
    taken, copies, provenance = {}, {}, []
    for results, task, datasets in sources:
        results = Path(results)
        for dataset in datasets:
            if (task, dataset) in taken:
                raise ValueError(f"{task} {dataset} is taken from {taken[task, dataset]} and from {results}: "
                                 "give each dataset of a task once")
            taken[task, dataset] = results
            for path in source_files(results, task, dataset):
                copies[path.relative_to(results)] = path
        manifest = results / "manifest.json"
        code = read_json(manifest).get("code") if manifest.is_file() else None
        provenance.append({"results": str(results), "task": task, "datasets": list(datasets), "code": code})

    def fill(folder: Path) -> None:
        for relative, source in copies.items():
            (folder / relative).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, folder / relative)
        write_tables(folder)
        artifacts = {str(p.relative_to(folder)): manifest_entry(p) for p in sorted(folder.rglob("*")) if p.is_file()}
        write_json(folder / "manifest.json", {"code": git_version(Path(repo)), "config": None,
                                              "collected_from": provenance, "artifacts": artifacts})

    return write_record(Path(out), replace, fill)


def read_sources(items: Sequence[Sequence[str]]) -> list[tuple[str, str, list[str]]]:
    """``--source RESULTS TASK DATASET [DATASET ...]`` items as triples; ValueError for one
    without a dataset."""
    triples = []
    for item in items:
        if len(item) < 3:
            raise ValueError(f"--source {' '.join(item)}: give a results folder, a task and at least one dataset")
        triples.append((item[0], item[1], list(item[2:])))
    return triples


def recorded_sources(record: str | Path) -> list[tuple[str, str, list[str]]]:
    """The sources a collected record was made from (its manifest's ``collected_from``), to
    collect it again with more; ValueError naming the record where it is not a collected one."""
    manifest = Path(record) / "manifest.json"
    sources = read_json(manifest).get("collected_from") if manifest.is_file() else None
    if not sources:
        raise ValueError(f"{record}: not a collected record (no collected_from in {manifest})")
    return [(s["results"], s["task"], list(s["datasets"])) for s in sources]
