"""What the kept frames carry against how a condensed set is built: Can's B1 and B2 in every layout.

A pipeline run's B2 and B1 store every kept run of frames as its own demo (``datasets.layout:
segments``), so each run's windows stop at its ends. This study separates that cutting from the
frames dropped, with arms built from the run's own demos and TSD masks:

- ``B3``, ``B2``, ``B1``: the run's datasets (and, where their recipe matches, its trainings);
- ``B3_cut``: B3 cut at B2's segment boundaries, every frame kept (the cost of cutting alone);
- ``B2_whole``, ``B1_whole``: B2's and B1's kept frames with ``datasets.layout: whole_demos``
  (every demo stored whole, only the kept frames anchor a training window: the same number of
  trajectories, fewer frames);
- ``B2_joined``, ``B1_joined``: the same kept frames with ``datasets.layout: joined`` (each demo's
  kept frames joined into one shorter trajectory, windows across the joins);
- ``B2_decimated_whole``, ``B2_decimated_joined``: B2 with ``datasets.transitional: decimated``
  (every transit thinned evenly to the budget) in those two layouts;
- ``B3_thinned_whole``: every demo thinned evenly to B2's frame count, saliency unused, stored whole
  (the spacing of ``B2_decimated_whole`` without its salient frames: whether its lead over the
  random ``B1_whole`` is saliency or even spacing).

Every arm is trained with the pipeline's recipe and ``--seeds`` training seeds and evaluated on
the same ``--episodes`` episodes of ``--eval-seed`` (default 1000, the development seed) by
:mod:`benchmarks.failure_study`, which prints the failure classes and the paired differences
(``--pairs``) and writes ``failure_study_seed<eval seed>*`` to ``--out``. Then the verdict under
each construction (:data:`CONSTRUCTIONS`: its condensed arm against B3 and against its random arm,
in success and in progress, beside its frame counts) is printed and written to
``constructions_seed<eval seed>.csv`` and ``.md``. Slices of the arms (``--arms``) may run at once
in one ``--work``; a run with every arm then only reads their results.

    python benchmarks/construction_study.py --results results --task can --seeds 0,1,2
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

# Arms rebuilt from the run's demos and masks: arm -> (dataset, settings changed from the run's).
REBUILT = {
    "B2_whole": ("B2", {"layout": "whole_demos"}),
    "B1_whole": ("B1", {"layout": "whole_demos"}),
    "B2_joined": ("B2", {"layout": "joined"}),
    "B1_joined": ("B1", {"layout": "joined"}),
    "B2_decimated_whole": ("B2", {"layout": "whole_demos", "transitional": "decimated"}),
    "B2_decimated_joined": ("B2", {"layout": "joined", "transitional": "decimated"}),
}
# Arms that are the run's own datasets (and trainings).
RUN_ARMS = ("B3", "B2", "B1")
ARMS = (*RUN_ARMS, "B3_cut", *REBUILT, "B3_thinned_whole")
# construction -> (its condensed arm, the random arm it is compared with): a decimated fill is a rule
# for the condensed set alone, so its random arm is the random set in the same layout.
CONSTRUCTIONS = {
    "segments": ("B2", "B1"),
    "whole_demos": ("B2_whole", "B1_whole"),
    "joined": ("B2_joined", "B1_joined"),
    "decimated, whole_demos": ("B2_decimated_whole", "B1_whole"),
    "decimated, joined": ("B2_decimated_joined", "B1_joined"),
}
PAIRS = ("B2:B3,B2:B1,B3_cut:B3,B2_whole:B2,B1_whole:B1,B2_whole:B1_whole,B2_whole:B3,"
         "B2_joined:B3,B2_joined:B1_joined,B2_decimated_whole:B3,B2_decimated_whole:B1_whole,"
         "B2_decimated_joined:B3,B2_decimated_joined:B1_joined,"
         # each construction against the default's segments: what choosing it would change
         "B2_joined:B2,B1_joined:B1,B2_decimated_joined:B2,B2_decimated_whole:B2,"
         # even spacing without saliency
         "B2_decimated_whole:B3_thinned_whole,B3_thinned_whole:B3,B3_thinned_whole:B1_whole")


def pipeline_params(results: Path, task: str, config_files=()):
    """The BuildParams the run built ``task``'s datasets with: the ``datasets`` section of the
    run's config, with the task's own settings over it. The config is ``manifest.json``'s where the
    run wrote one (a finished ``all``), else ``config.yaml`` with ``config_files`` over it, as the
    run was started (:func:`build_arms` checks that B2 and B1 rebuilt with them are the run's)."""
    from failure_study import run_config
    from tsdpipe.datasets.registry import BuildParams, settings_from_mapping
    from tsdpipe.workflow.config import task_build_settings

    manifest = results / "manifest.json"
    config = json.loads(manifest.read_text())["config"] if manifest.is_file() else run_config(config_files)
    # the defaults under what the config sets (an older manifest may lack a newer setting)
    datasets = {**dataclasses.asdict(BuildParams()), **config.get("datasets", {})}
    return settings_from_mapping(BuildParams, task_build_settings({"datasets": datasets}, task),
                                 what=f"datasets of {task}")


def cut_at(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ranges covering every frame of a demo, cut wherever ``mask`` changes value."""
    from tsdpipe.datasets.selection import segments

    mask = np.asarray(mask, dtype=bool)
    return sorted(segments(mask) + segments(~mask))


def build_cut_full(demo_file: Path, saliency: Path, out: Path, params) -> dict:
    """B3 cut at B2's segment boundaries, every frame kept: one demo per piece."""
    from tsdcore import robomimic_io
    from tsdpipe.datasets.build import _slice_demo, read_source, write_segments
    from tsdpipe.datasets.registry import dataset_spec
    from tsdpipe.datasets.selection import kept_masks

    names, lengths, precise, agile, _, _ = read_source(demo_file, saliency)
    keep, _ = kept_masks(dataset_spec("B2"), lengths, precise, agile, params)
    pieces, sources = [], []
    with robomimic_io.open_file(demo_file) as f:
        for name, mask in zip(names, keep):
            demo = robomimic_io.read_demo(f, name)
            for start, end in cut_at(mask):
                pieces.append(_slice_demo(demo, start, end, name))
                sources.append(name)
    return write_segments(out, pieces, sources, robomimic_io.read_env_args(demo_file), params=params,
                          file_attrs={"dataset": "B3_cut"})


def thinned_masks(lengths, n_kept: int) -> list[np.ndarray]:
    """``n_kept`` frames of demos of ``lengths`` frames, evenly spaced over all of them
    (:func:`tsdpipe.datasets.selection.decimate`, saliency unused): one mask per demo."""
    from tsdpipe.datasets.selection import decimate

    return np.split(decimate(int(sum(lengths)), n_kept), np.cumsum(lengths)[:-1])


def build_thinned_whole(demo_file: Path, saliency: Path, out: Path, params) -> dict:
    """Every demo of B3 thinned evenly to B2's frame count (:func:`thinned_masks`), stored whole:
    only the kept frames anchor a training window."""
    from tsdpipe.datasets.build import read_source, write_dataset
    from tsdpipe.datasets.registry import dataset_spec
    from tsdpipe.datasets.selection import kept_masks

    names, lengths, precise, agile, source_sha, _ = read_source(demo_file, saliency)
    b2, _ = kept_masks(dataset_spec("B2"), lengths, precise, agile, params)
    keep = thinned_masks(lengths, int(sum(int(m.sum()) for m in b2)))
    return write_dataset(demo_file, names, keep, out, params=dataclasses.replace(params, layout="whole_demos"),
                         file_attrs={"dataset": "B3_thinned_whole", "source_sha256": source_sha})


# Arms built here from the run's demos and masks by their own rule: arm -> builder.
BUILT_HERE = {"B3_cut": build_cut_full, "B3_thinned_whole": build_thinned_whole}


def build_arms(results: Path, task: str, work: Path, arms, config_files=()) -> dict[str, Path]:
    """The dataset file of every arm of ``arms``: the run's own, or built into ``work`` (reused
    when there)."""
    from tsdcore import integrity
    from tsdpipe.datasets.build import build

    source = results / task
    params = pipeline_params(results, task, config_files)
    demos, saliency = source / "demos.hdf5", source / "saliency.h5"
    paths = {name: source / "datasets" / f"{name}.hdf5" for name in RUN_ARMS}
    work.mkdir(parents=True, exist_ok=True)
    for name in ("B2", "B1"):  # the rebuilt segments layout must equal the run's (same settings)
        check = work / f"{name}_check_{os.getpid()}.hdf5"  # slices of the study may run at once
        rebuilt = build(demos, saliency, name, check, params)
        recorded = json.loads((source / "datasets" / f"{name}.json").read_text())
        if rebuilt["frames"] != recorded["frames"] or rebuilt["segments"] != recorded["segments"]:
            raise SystemExit(f"{name}: rebuilt with {params} it has {rebuilt['frames']} frames in "
                             f"{rebuilt['segments']} segments, the run's {recorded['frames']} in "
                             f"{recorded['segments']}: not the run's settings")
        for leftover in (check, integrity.sidecar(check)):  # the file and its digest
            leftover.unlink(missing_ok=True)
    for arm, (name, changes) in REBUILT.items():
        paths[arm] = work / f"{arm}.hdf5"
        if arm in arms and not paths[arm].is_file():
            row = build(demos, saliency, name, paths[arm], dataclasses.replace(params, **changes))
            built(arm, row, work)
    for arm, builder in BUILT_HERE.items():
        paths[arm] = work / f"{arm}.hdf5"
        if arm in arms and not paths[arm].is_file():
            built(arm, builder(demos, saliency, paths[arm], params), work)
    return paths


def built(arm: str, row: dict, work: Path) -> None:
    """Keep a rebuilt arm's frame-count row beside its file (``<arm>.json``), and print it."""
    (work / f"{arm}.json").write_text(json.dumps(row, indent=2, sort_keys=True) + "\n")
    print(f"{arm}: {row['demos']} demos, {row['segments']} segments, {row['frames']} frames "
          f"({row['frames_read']} read by training windows)", flush=True)


def frame_rows(results: Path, task: str, work: Path, arms) -> dict[str, dict]:
    """The frame-count row of every arm: the run's datasets' rows, and the rebuilt arms' own."""
    rows = {}
    for arm in arms:
        path = results / task / "datasets" / f"{arm}.json" if arm in RUN_ARMS else work / f"{arm}.json"
        if path.is_file():
            rows[arm] = json.loads(path.read_text())
    return rows


def construction_table(differences, rows: dict[str, dict]):
    """The verdict under each construction whose arms were compared.

    Parameters
    ----------
    differences : rows of ``failure_study_seed<eval seed>_differences.csv`` (columns ``dataset_a,
        dataset_b, metric, diff, ci_low, ci_high, resolved, mean_a``).
    rows : frame-count row per arm (:func:`frame_rows`).

    Returns
    -------
    One row per construction of :data:`CONSTRUCTIONS` with both of its comparisons (against B3 and
    against its random arm), each in ``success`` and ``progress``: the difference and its interval
    (fractions), whether it is resolved, and the condensed arm's success and frame counts.
    """
    import pandas as pd

    def lookup(a, b, metric):
        hit = differences[(differences["dataset_a"] == a) & (differences["dataset_b"] == b)
                          & (differences["metric"] == metric)]
        return None if hit.empty else hit.iloc[0]

    table = []
    for construction, (condensed, random) in CONSTRUCTIONS.items():
        line = {"construction": construction, "condensed": condensed, "random": random}
        for reference, label in (("B3", "vs_full"), (random, "vs_random")):
            for metric in ("success", "progress"):
                hit = lookup(condensed, reference, metric)
                line.update({f"{label}_{metric}": None if hit is None else hit["diff"],
                             f"{label}_{metric}_low": None if hit is None else hit["ci_low"],
                             f"{label}_{metric}_high": None if hit is None else hit["ci_high"],
                             f"{label}_{metric}_resolved": None if hit is None else bool(hit["resolved"])})
                if metric == "success" and hit is not None:
                    line["success"] = hit["mean_a"]
        if line.get("vs_full_success") is None and line.get("vs_random_success") is None:
            continue
        row = rows.get(condensed, {})
        line.update({"frames": row.get("frames"), "frames_read": row.get("frames_read"),
                     "segments": row.get("segments")})
        table.append(line)
    return pd.DataFrame(table)


def construction_markdown(table, eval_seed: int) -> str:
    """:func:`construction_table` as a markdown table (differences in percentage points, ``*``
    resolved)."""
    import pandas as pd

    def cell(line, key):
        if not pd.notna(line.get(key)):
            return "not measured"
        mark = "*" if line[f"{key}_resolved"] else ""
        return f"{100 * line[key]:+.1f} [{100 * line[key + '_low']:+.1f}, {100 * line[key + '_high']:+.1f}]{mark}"

    head = ("| construction (condensed / random arm) | condensed success | frames (read) | B2 − B3 success "
            "| B2 − B3 progress | B2 − B1 success | B2 − B1 progress |")
    lines = [head, "|" + "---|" * 7]
    for _, line in table.iterrows():
        line = line.to_dict()
        frames = f"{line['frames']:.0f} ({line['frames_read']:.0f})" if pd.notna(line.get("frames")) else "?"
        lines.append(f"| {line['construction']} ({line['condensed']} / {line['random']}) | {100 * line['success']:.1f}% "
                     f"| {frames} | {cell(line, 'vs_full_success')} | {cell(line, 'vs_full_progress')} "
                     f"| {cell(line, 'vs_random_success')} | {cell(line, 'vs_random_progress')} |")
    lines.append("")
    lines.append(f"*Evaluation seed {eval_seed}; percentage points with 95% paired intervals over training seeds "
                 "and shared episodes; * resolved. B2 and B1 stand for each construction's own condensed and "
                 "random arms.*")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, required=True, help="a pipeline run's results folder")
    parser.add_argument("--task", default="can")
    parser.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated, of {', '.join(ARMS)}")
    parser.add_argument("--pairs", default=PAIRS, help="A:B pairs compared (those among --arms)")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument("--configfile", type=Path, action="append", default=[],
                        help="the run's --configfile (over config.yaml): its recipe, and its datasets' settings "
                             "where its results hold no manifest.json")
    parser.add_argument("--work", type=Path, default=REPO / ".cache" / "construction_study")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "construction_study")
    parser.add_argument("--records", type=Path, default=None,
                        help="where the evaluations are recorded (default: in --work); a kept folder carries the "
                             "study to another machine: an arm seed recorded there is not trained again")
    args = parser.parse_args(argv)
    arms = [a for a in args.arms.split(",") if a]
    unknown = sorted(set(arms) - set(ARMS))
    if unknown:
        parser.error(f"unknown arm {unknown[0]!r}; known: {', '.join(ARMS)}")
    import failure_study

    results, arms_dir = args.results.absolute(), args.work.absolute() / args.task / "arms"
    paths = build_arms(results, args.task, arms_dir, arms, args.configfile)
    pairs = ",".join(p for p in args.pairs.split(",") if p and set(p.split(":")) <= set(arms))
    forwarded = ["--task", args.task, "--data", str(paths["B3"]), "--variants", "", "--seeds", args.seeds,
                 "--episodes", str(args.episodes), "--eval-seed", str(args.eval_seed),
                 "--work", str(args.work / "runs"), "--out", str(args.out), "--reference", arms[0]]
    if args.records:
        forwarded += ["--records", str(args.records.absolute())]
    forwarded += [f"--configfile={path.absolute()}" for path in args.configfile]
    forwarded += [f"--data-variant={arm}={paths[arm]}" for arm in arms]
    if pairs:
        forwarded += ["--pairs", pairs]
    status = failure_study.main(forwarded)
    if status or not pairs:
        return status
    import pandas as pd

    differences = pd.read_csv(args.out / f"failure_study_seed{args.eval_seed}_differences.csv")
    table = construction_table(differences, frame_rows(results, args.task, arms_dir, arms))
    stem = args.out / f"constructions_seed{args.eval_seed}"
    table.to_csv(stem.with_suffix(".csv"), index=False)
    text = construction_markdown(table, args.eval_seed)
    stem.with_suffix(".md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
