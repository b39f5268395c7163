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
  (every transit thinned evenly to the budget) in those two layouts.

Every arm is trained with the pipeline's recipe and ``--seeds`` training seeds and evaluated on
the same ``--episodes`` episodes of ``--eval-seed`` (default 1000, the development seed) by
:mod:`benchmarks.failure_study`, which prints the failure classes and the paired differences
(``--pairs``) and writes ``failure_study_seed<eval seed>*`` to ``--out``. Slices of the arms
(``--arms``) may run at once in one ``--work``; a run with every arm then only reads their results.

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
ARMS = ("B3", "B2", "B1", "B3_cut", *REBUILT)
PAIRS = ("B2:B3,B2:B1,B3_cut:B3,B2_whole:B2,B1_whole:B1,B2_whole:B1_whole,B2_whole:B3,"
         "B2_joined:B3,B2_joined:B1_joined,B2_decimated_whole:B3,B2_decimated_whole:B1_whole,"
         "B2_decimated_joined:B3,B2_decimated_joined:B1_joined")


def pipeline_params(results: Path, task: str):
    """The BuildParams the run built ``task``'s datasets with (``manifest.json``'s config: the
    ``datasets`` section, with the task's own settings over it)."""
    from tsdpipe.datasets.registry import BuildParams, settings_from_mapping

    datasets = json.loads((results / "manifest.json").read_text())["config"].get("datasets", {})
    section = {k: v for k, v in datasets.items() if k in {f.name for f in dataclasses.fields(BuildParams)}}
    section.update(datasets.get("tasks", {}).get(task, {}))
    return settings_from_mapping(BuildParams, section, what=f"datasets of {task}")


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


def build_arms(results: Path, task: str, work: Path, arms) -> dict[str, Path]:
    """The dataset file of every arm of ``arms``: the run's own, or built into ``work`` (reused
    when there)."""
    from tsdpipe.datasets.build import build

    source = results / task
    params = pipeline_params(results, task)
    demos, saliency = source / "demos.hdf5", source / "saliency.h5"
    paths = {name: source / "datasets" / f"{name}.hdf5" for name in ("B3", "B2", "B1")}
    work.mkdir(parents=True, exist_ok=True)
    for name in ("B2", "B1"):  # the rebuilt segments layout must equal the run's (same settings)
        check = work / f"{name}_check_{os.getpid()}.hdf5"  # slices of the study may run at once
        rebuilt = build(demos, saliency, name, check, params)
        recorded = json.loads((source / "datasets" / f"{name}.json").read_text())
        if rebuilt["frames"] != recorded["frames"] or rebuilt["segments"] != recorded["segments"]:
            raise SystemExit(f"{name}: rebuilt with {params} it has {rebuilt['frames']} frames in "
                             f"{rebuilt['segments']} segments, the run's {recorded['frames']} in "
                             f"{recorded['segments']}: not the run's settings")
        check.unlink()
    rows = {}
    for arm, (name, changes) in REBUILT.items():
        paths[arm] = work / f"{arm}.hdf5"
        if arm in arms and not paths[arm].is_file():
            rows[arm] = build(demos, saliency, name, paths[arm], dataclasses.replace(params, **changes))
    paths["B3_cut"] = work / "B3_cut.hdf5"
    if "B3_cut" in arms and not paths["B3_cut"].is_file():
        rows["B3_cut"] = build_cut_full(demos, saliency, paths["B3_cut"], params)
    for name, row in rows.items():
        print(f"{name}: {row['demos']} demos, {row['segments']} segments, {row['frames']} frames "
              f"({row['frames_read']} read by training windows)", flush=True)
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, required=True, help="a pipeline run's results folder")
    parser.add_argument("--task", default="can")
    parser.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated, of {', '.join(ARMS)}")
    parser.add_argument("--pairs", default=PAIRS, help="A:B pairs compared (those among --arms)")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=1000)
    parser.add_argument("--work", type=Path, default=REPO / ".cache" / "construction_study")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "construction_study")
    args = parser.parse_args(argv)
    arms = [a for a in args.arms.split(",") if a]
    unknown = sorted(set(arms) - set(ARMS))
    if unknown:
        parser.error(f"unknown arm {unknown[0]!r}; known: {', '.join(ARMS)}")
    import failure_study

    paths = build_arms(args.results.absolute(), args.task, args.work.absolute() / args.task / "arms", arms)
    pairs = ",".join(p for p in args.pairs.split(",") if p and set(p.split(":")) <= set(arms))
    forwarded = ["--task", args.task, "--data", str(paths["B3"]), "--variants", "", "--seeds", args.seeds,
                 "--episodes", str(args.episodes), "--eval-seed", str(args.eval_seed),
                 "--work", str(args.work / "runs"), "--out", str(args.out), "--reference", arms[0]]
    forwarded += [f"--data-variant={arm}={paths[arm]}" for arm in arms]
    if pairs:
        forwarded += ["--pairs", pairs]
    return failure_study.main(forwarded)


if __name__ == "__main__":
    sys.exit(main())
