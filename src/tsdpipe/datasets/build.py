"""The paper's datasets (section 4) from a task's demonstrations and TSD masks.

Dataset names and what each keeps: :mod:`tsdpipe.datasets.registry`; settings: :data:`BuildParams`
(config section ``datasets``, from the schema).

Which frames a dataset keeps: :mod:`tsdpipe.datasets.selection`.

How the kept frames are stored (``layout``). ``segments`` (default): every kept contiguous run
of frames (a *segment*) becomes its own demo, named contiguously ``demo_0 ... demo_{N-1}``, with
attrs ``source_demo``, ``source_start`` and ``source_end`` (half-open frame range).
``whole_demos``: every source demo with a kept frame is stored whole (``source_start`` 0), with
its kept frames as ``train_anchors``, the only frames a training window may be anchored at
(:class:`policy.data.SequenceDataset`). ``joined``: every source demo's kept frames, in order,
are one demo (``source_start`` / ``source_end`` its first and one past its last kept frame), with
each frame's source frame as ``source_frames``; every frame keeps its own recorded action and
next observation, so across a join the action sequence skips the dropped frames' actions and
training windows (observation history, action targets) run across it
(:class:`policy.data.SequenceDataset` counts those windows). In ``segments``, runs shorter than
``min_segment_frames`` are dropped and counted (a policy window over a 1-3 frame fragment is almost
all padding). The frame count is that of the kept frames in every layout; ``frames_read`` counts
the frames stored, which training windows read (above the kept frames in ``whole_demos`` only). ``mask/train`` holds every demo of the file;
``mask/valid`` those of a seeded ``valid_fraction`` of source demos (a monitoring subset: the
paper trains on the whole set and its frame counts include everything).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Sequence

import numpy as np

from tsdcore import integrity, robomimic_io
from tsdpipe.datasets.registry import DATASETS, LAYOUTS, SLICED_DATASETS, BuildParams, dataset_spec, settings_from_args, sort_by_dataset
from tsdpipe.datasets.selection import kept_masks, segments, subset_indices


def _take_frames(demo: robomimic_io.Demo, frames: np.ndarray, source: str) -> robomimic_io.Demo:
    """The given frames (ascending source frame indices) of ``demo`` as a demo of their own."""
    dones = np.zeros(len(frames), dtype=np.int64)
    dones[-1] = 1
    return robomimic_io.Demo(
        actions=demo.actions[frames],
        states=demo.states[frames],
        obs={k: v[frames] for k, v in demo.obs.items()},
        next_obs={k: v[frames] for k, v in demo.next_obs.items()},
        rewards=demo.rewards[frames],
        dones=dones,
        model_file=demo.model_file,
        attrs={"source_demo": source, "source_start": int(frames[0]), "source_end": int(frames[-1]) + 1},
    )


def _slice_demo(demo: robomimic_io.Demo, start: int, end: int, source: str) -> robomimic_io.Demo:
    return _take_frames(demo, np.arange(start, end), source)


def kept_segments(demo_file: str | Path, names: Sequence[str], keep: Sequence[np.ndarray],
                  layout: str = "segments") -> tuple[list[robomimic_io.Demo], list[str]]:
    """The kept frames of the named source demos as demos of a dataset file (see ``layout`` in
    the module docstring), and each one's source name."""
    if layout not in LAYOUTS:
        raise ValueError(f"datasets.layout must be one of {LAYOUTS}, got {layout!r}")
    segments_out: list[robomimic_io.Demo] = []
    sources: list[str] = []
    with robomimic_io.open_file(demo_file) as f:
        for name, mask in zip(names, keep):
            runs = segments(mask)
            if not runs:
                continue
            demo = robomimic_io.read_demo(f, name)
            if len(mask) != demo.num_samples:
                raise ValueError(f"{demo_file}: {name} has {demo.num_samples} samples but its mask {len(mask)}")
            if layout == "whole_demos":
                whole = _slice_demo(demo, 0, demo.num_samples, name)
                if not np.all(mask):  # a demo kept whole needs no anchors (full datasets stay as they are)
                    whole.train_anchors = np.asarray(mask, dtype=bool)
                segments_out.append(whole)
                sources.append(name)
                continue
            if layout == "joined":
                frames = np.flatnonzero(mask)
                joined = _take_frames(demo, frames, name)
                if len(runs) > 1:  # a demo kept in one run is a segment: nothing joined to mark
                    joined.source_frames = frames
                segments_out.append(joined)
                sources.append(name)
                continue
            for start, end in runs:
                segments_out.append(_slice_demo(demo, start, end, name))
                sources.append(name)
    return segments_out, sources


def write_dataset(demo_file: str | Path, names: Sequence[str], keep: Sequence[np.ndarray], out: str | Path,
                  *, params: BuildParams, file_attrs: dict, dropped: int = 0) -> dict:
    """Write the kept segments of the named source demos as a standalone Robomimic file.

    ``dropped`` is the number of short runs already removed from ``keep`` (reported in the row).
    Returns the frame-count row: source demos, segments, frames, dropped short segments.
    """
    segments_out, sources = kept_segments(demo_file, names, keep, params.layout)
    return write_segments(out, segments_out, sources, robomimic_io.read_env_args(demo_file), params=params,
                          file_attrs=file_attrs, dropped=dropped)


def write_segments(out: str | Path, segments_out: Sequence[robomimic_io.Demo], sources: Sequence[str],
                   env_args: dict, *, params: BuildParams, file_attrs: dict, dropped: int = 0) -> dict:
    """Write segment demos (``sources[i]``: the source demo name of segment i) as a dataset file.

    ``mask/train`` holds every segment, ``mask/valid`` those of a seeded ``valid_fraction`` of
    the source demos. Returns the frame-count row (see :func:`write_dataset`).
    """
    if not segments_out:
        raise ValueError(f"{out}: no segment of at least datasets.min_segment_frames="
                         f"{params.min_segment_frames} frames is kept")
    unique_sources = sorted(set(sources), key=robomimic_io.demo_index)
    rng = np.random.default_rng([params.seed, 0xE])
    n_valid = int(round(params.valid_fraction * len(unique_sources)))
    valid_sources = set(rng.choice(unique_sources, size=n_valid, replace=False)) if n_valid else set()
    seg_names = [f"demo_{i}" for i in range(len(segments_out))]
    masks = {"train": seg_names, "valid": [n for n, s in zip(seg_names, sources) if s in valid_sources]}
    robomimic_io.write_demos(out, segments_out, env_args, masks=masks, file_attrs=file_attrs)
    kept = [np.ones(d.num_samples, dtype=bool) if d.train_anchors is None else d.train_anchors
            for d in segments_out]
    starts = {src for src, seg, k in zip(sources, segments_out, kept)
              if int(seg.attrs.get("source_start", 0)) == 0 and k[0]}
    # kept runs of the source demos: anchored runs of a whole demo, joined runs of a joined one
    runs = sum(len(segments(k)) + int(d.joins().sum()) for d, k in zip(segments_out, kept))
    return {
        "demos": len(unique_sources),
        "starts_kept": len(starts),
        "segments": int(runs),
        "frames": int(sum(int(k.sum()) for k in kept)),
        "frames_read": int(sum(d.num_samples for d in segments_out)),
        "dropped_segments": dropped,
    }


def read_source(demo_file: str | Path, saliency_file: str | Path | None):
    """Demo names, lengths, precise and agile masks (all False without a saliency file), and the
    sha256 of the demo and saliency files.

    The saliency file must have been computed from this very demo file, or from the one it is a
    copy of with camera images (its recorded sha256 is checked).
    """
    names = robomimic_io.list_demos(demo_file)
    if not names:
        raise ValueError(f"{demo_file}: no demos")
    source_sha = robomimic_io.kinematic_source_sha256(demo_file)
    with robomimic_io.open_file(demo_file) as f:
        lengths_all = [int(f["data"][n].attrs["num_samples"]) for n in names]
    if saliency_file is None:
        return names, lengths_all, [np.zeros(n, dtype=bool) for n in lengths_all], \
            [np.zeros(n, dtype=bool) for n in lengths_all], source_sha, ""
    precise_all, agile_all = masks_of_source(saliency_file, demo_file, "demo file", source_sha, names)
    return names, lengths_all, precise_all, agile_all, source_sha, integrity.digest(saliency_file)


def masks_of_source(saliency_file: str | Path, source: str | Path, what: str, source_sha: str,
                    names: Sequence[str]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Precise and agile masks of a saliency file that must have been computed from ``source``
    (a ``what``: demo file, recording), whose sha256 and demo or episode names it must record."""
    from tsdcore.saliency_file import read_masks

    mask_names, precise, agile, attrs = read_masks(saliency_file)
    if attrs.get("source_sha256") != source_sha:
        raise ValueError(
            f"{saliency_file} was computed from a different {what} than {source} "
            f"(source sha256 {str(attrs.get('source_sha256', '?'))[:12]} != {source_sha[:12]}); rerun TSD"
        )
    if mask_names != list(names):
        raise ValueError(f"{saliency_file}: its demo names differ from those of {source}")
    return precise, agile


def build(demo_file: str | Path, saliency_file: str | Path | None, name: str, out: str | Path,
          params: BuildParams) -> dict:
    """Build dataset ``name`` of a task; return its frame-count row.

    The saliency file must have been computed from this very demo file (its recorded sha256 is
    checked); full datasets (``A3``, ``B3``) need none.
    """
    spec = dataset_spec(name)
    if spec.kind == "expansion":
        raise ValueError(f"{name} is built by `python -m tsdpipe.datasets.expansion build` (it needs the simulator)")
    if spec.kind != "full" and saliency_file is None:
        raise ValueError(f"{name} needs a saliency file (--saliency)")
    names, lengths_all, precise_all, agile_all, source_sha, saliency_sha = read_source(
        demo_file, None if spec.kind == "full" else saliency_file)
    chosen = np.arange(len(names)) if spec.subset == "B" else subset_indices(len(names), params.a_fraction, params.seed)
    pick = lambda seq: [seq[i] for i in chosen]  # noqa: E731
    keep, dropped = kept_masks(spec, pick(lengths_all), pick(precise_all), pick(agile_all), params)
    file_attrs = {"dataset": name, "source_sha256": source_sha, "saliency_sha256": saliency_sha,
                  "build_params": repr(params)}
    row = write_dataset(demo_file, pick(names), keep, out, params=params, file_attrs=file_attrs, dropped=dropped)
    return {"dataset": name, **row}


def add_settings_argument(parser, *classes) -> None:
    """The ``--set key=value`` option for the fields of ``classes`` (default :data:`BuildParams`)."""
    names = [f.name for cls in (classes or (BuildParams,)) for f in fields(cls)]
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"a setting ({', '.join(names)}); defaults and meanings: BuildParams and "
                             "ExpansionParams in src/tsdpipe/datasets/registry.py")


def _cmd_build(args) -> None:
    from tsdcore.cli_util import write_json

    from tsdcore.validate import validate_demo_file

    (params,) = settings_from_args(args.set, BuildParams)
    validate_demo_file(args.demos, task=args.task)
    row = build(args.demos, args.saliency, args.name, args.out, params)
    row["task"] = args.task
    write_json(args.row, row)
    print(f"{args.task} {args.name}: {row['demos']} demos, {row['segments']} segments, {row['frames']} frames")


TABLE_COLUMNS = ["task", "dataset", "demos", "segments", "frames", "frames_read", "dropped_segments", "starts_kept"]


def _cmd_table(args) -> None:
    import pandas as pd

    from tsdcore.cli_util import read_json

    rows = []
    for path in args.rows:
        row = read_json(path)
        missing = [c for c in TABLE_COLUMNS if not isinstance(row, dict) or c not in row]
        if missing:
            raise ValueError(f"{path}: not a frame-count row (missing {', '.join(missing)})")
        rows.append(row)
    table = pd.DataFrame(rows)[TABLE_COLUMNS]
    table = sort_by_dataset(table, ["task", "dataset"])
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.csv, index=False)
    wide = table.pivot(index="task", columns="dataset", values="frames")
    wide = wide[[c for c in DATASETS if c in wide.columns]]
    Path(args.md).write_text(
        "# Frames per dataset\n\nNumber of (observation, action) samples; one row per task.\n\n"
        + wide.to_markdown() + "\n"
    )


def main(argv=None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m tsdpipe.datasets", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("build", help="build one dataset of a task")
    p.add_argument("--task", required=True)
    p.add_argument("--demos", type=Path, required=True)
    p.add_argument("--saliency", type=Path, default=None)
    p.add_argument("--name", required=True, choices=list(SLICED_DATASETS))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--row", type=Path, required=True, help="JSON frame-count row")
    add_settings_argument(p)
    p.set_defaults(run=_cmd_build)
    p = verbs.add_parser("table", help="frame-count table from build rows")
    p.add_argument("rows", nargs="+")
    p.add_argument("--csv", required=True)
    p.add_argument("--md", required=True)
    p.set_defaults(run=_cmd_table)
    from tsdcore.cli_util import dispatch

    return dispatch(parser, argv)
