"""The paper's datasets (section 4) from a task's demonstrations and TSD masks.

Dataset names and what each keeps: :mod:`tsdpipe.registry`; settings: :data:`BuildParams`
(config section ``datasets``, from the schema).

How transitional frames are chosen for ``2`` (``transitional``): by default as random contiguous
chunks of ``chunk_frames`` frames of the non-salient frames, drawn like the random baseline's
(``random_chunks``), until the budget is met. The alternatives grow transitional frames outward
from anchors, nearest first: from the salient frames (``salient``, the rule before), plus each
demo's first frame (``salient_and_start``) or first and last frames (``salient_and_ends``).
Growing outward drops the same phases from every demo at once: the starts and ends far from a
salient phase (on 100 scripted Lift demos ``salient`` kept the first frame of 27 demos in B2 and
of none in B2_no_agile), and with anchors at the ends the middle of every transit. Random chunks
leave every phase covered by most demos (measured success per rule: README, "Condensed
datasets"). ``starts_kept`` in the frame table counts the source demos whose
first frame is kept. With the budget at the salient count (``budget_fraction: null``) nothing
transitional is kept.

Every kept contiguous run of frames (a *segment*) becomes its own demo, named contiguously
``demo_0 ... demo_{N-1}``, with attrs ``source_demo``, ``source_start`` and ``source_end``
(half-open frame range). Segments shorter than ``min_segment_frames`` are dropped and counted:
a policy window over a 1-3 frame fragment is almost all padding. ``mask/train`` holds every
segment; ``mask/valid`` the segments of a seeded ``valid_fraction`` of source demos (a
monitoring subset: the paper trains on the whole set and its frame counts include everything).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy import ndimage

from tsdcore import integrity, robomimic_io
from tsdpipe.registry import (DATASETS, SLICED_DATASETS, TRANSITIONAL_RULES, BuildParams, DatasetSpec,  # noqa: F401
                              dataset_spec, settings_from_args)


def sort_by_dataset(table, columns: list[str]):
    """Sort a DataFrame by ``columns``; the ``dataset`` column in the paper's order (A1 ... ablations)."""
    order = {name: i for i, name in enumerate(DATASETS)}
    return table.sort_values(columns, key=lambda c: c.map(order) if c.name == "dataset" else c)


def subset_indices(n_demos: int, a_fraction: float, seed: int) -> np.ndarray:
    """Sorted indices of the base subset A: ``round(a_fraction * n_demos)`` demos drawn from a seed."""
    if not 0.0 < a_fraction <= 1.0:
        raise ValueError(f"datasets.a_fraction must be in (0, 1], got {a_fraction}")
    size = max(1, int(round(a_fraction * n_demos)))
    rng = np.random.default_rng([seed, 0xA])
    return np.sort(rng.choice(n_demos, size=size, replace=False))


def dilate(mask: np.ndarray, margin: int) -> np.ndarray:
    """Widen every True run of a 1-D mask by ``margin`` frames on each side."""
    mask = np.asarray(mask, dtype=bool)
    if margin <= 0 or not mask.any():
        return mask.copy()
    return ndimage.binary_dilation(mask, iterations=margin)


def segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``(start, end)`` frame ranges of the True runs of a 1-D mask."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2])]




def condense(salient: Sequence[np.ndarray], budget: int, seed: int,
             transitional: str = "random_chunks", chunk_frames: int = 16,
             min_frames: int = 1) -> list[np.ndarray]:
    """Keep every salient frame, then transitional frames (see ``transitional``) up to ``budget``.

    Parameters
    ----------
    salient : one boolean (T_i,) mask per demo.
    budget : total frames to keep; at least the number of salient frames.
    seed : seed of the tie-breaking shuffle.
    transitional : how transitional frames are chosen. ``"random_chunks"`` (default): random
        contiguous chunks of ``chunk_frames`` of the transitional frames (runs of at least
        ``min_frames``), as the random baseline draws them, so that no phase of the task is
        dropped from every demo at once. The others grow outward from anchors, nearest first:
        ``"salient_and_ends"``: the salient
        frames and each demo's first and last frames, so every demo's start (the initial state
        and the motion out of it) and end (the motion that completes the task) are kept like
        salient intervals; ``"salient_and_start"``: the salient frames and the first frames;
        ``"salient"``: the salient frames only (demos without any grow from their middle frame,
        after every other demo's frames).
    """
    if transitional not in TRANSITIONAL_RULES:
        raise ValueError(f"datasets.transitional must be one of {TRANSITIONAL_RULES}, got {transitional!r}")
    n_salient = int(sum(int(m.sum()) for m in salient))
    if budget < n_salient:
        raise ValueError(
            f"datasets.budget_fraction gives a budget of {budget} frames, below the "
            f"{n_salient} salient frames; raise it or set it to null (salient frames only)"
        )
    total = int(sum(len(m) for m in salient))
    budget = min(budget, total)
    if transitional == "random_chunks":
        # salient runs shorter than a kept segment are widened to min_frames first, where the
        # budget allows, so that the later drop of short runs cannot take salient frames away
        keep = [_widen_short_runs(np.asarray(m, dtype=bool), min_frames) for m in salient]
        owed = budget - int(sum(int(k.sum()) for k in keep))
        if owed < 0:  # e.g. budget_fraction null: salient frames only, as with the other rules
            keep, owed = [np.array(m, dtype=bool) for m in salient], budget - n_salient
        gaps = [(d, s, e) for d, k in enumerate(keep) for s, e in segments(~k)]
        chunks = random_chunks([e - s for _, s, e in gaps], owed, chunk_frames, seed, min_frames)
        for (d, s, e), chunk in zip(gaps, chunks):
            keep[d][s:e] |= chunk
        return keep
    # Distance (frames) of each frame to the nearest anchor of its demo.
    distance = []
    for mask in salient:
        mask = np.asarray(mask, dtype=bool)
        anchors = mask.copy()
        if transitional != "salient" and len(mask):
            anchors[0] = True
            if transitional == "salient_and_ends":
                anchors[-1] = True
        if anchors.any():
            distance.append(ndimage.distance_transform_edt(~anchors))
        else:
            distance.append(total + np.abs(np.arange(len(mask)) - (len(mask) - 1) / 2))
    flat_distance = np.concatenate(distance)
    not_salient = ~np.concatenate([np.asarray(m, dtype=bool) for m in salient])
    tie_break = np.random.default_rng([seed, 0xC]).random(total)
    order = np.lexsort((tie_break, flat_distance, not_salient))  # salient frames come first
    keep = np.zeros(total, dtype=bool)
    keep[order[:budget]] = True
    return np.split(keep, np.cumsum([len(m) for m in salient])[:-1])


def _widen_short_runs(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """``mask`` with every True run shorter than ``min_frames`` widened to it (less at a demo's edges)."""
    out = mask.copy()
    for start, end in segments(mask):
        short = min_frames - (end - start)
        if short > 0:
            lo = max(0, start - short // 2)
            hi = min(len(mask), lo + min_frames)
            out[max(0, hi - min_frames):hi] = True
    return out


def random_chunks(lengths: Sequence[int], n_frames: int, chunk_frames: int, seed: int,
                  min_frames: int = 1) -> list[np.ndarray]:
    """Exactly ``n_frames`` frames in random contiguous chunks of about ``chunk_frames``.

    Each demo is cut into consecutive chunks at a random phase; chunks of at least
    ``min_frames`` are drawn without replacement across all demos while they fit the count.
    The rest (less than one chunk) lengthens chosen runs into free neighbouring frames, so no
    kept run is shorter than ``min_frames`` and the count is exact.
    """
    total = int(sum(lengths))
    if not 0 <= n_frames <= total:
        raise ValueError(f"random baseline asks for {n_frames} frames of {total}")
    if chunk_frames < 1:
        raise ValueError(f"datasets.chunk_frames must be >= 1, got {chunk_frames}")
    rng = np.random.default_rng([seed, 0xD])
    chunks = []  # (demo, start, end)
    for demo, length in enumerate(lengths):
        phase = int(rng.integers(chunk_frames)) if length > chunk_frames else 0
        bounds = sorted({0, *range(phase, length, chunk_frames), length})
        chunks += [(demo, s, e) for s, e in zip(bounds[:-1], bounds[1:]) if e - s >= min(min_frames, chunk_frames)]
    masks = [np.zeros(n, dtype=bool) for n in lengths]
    remaining = n_frames
    for index in rng.permutation(len(chunks)):
        demo, start, end = chunks[index]
        if end - start <= remaining:
            masks[demo][start:end] = True
            remaining -= end - start
    # Lengthen kept runs (random order, alternating sides) by the frames still owed.
    while remaining > 0:
        grown = False
        for demo in rng.permutation(len(masks)):
            for start, end in segments(masks[demo]):
                for frame in (end, start - 1):
                    if remaining and 0 <= frame < len(masks[demo]) and not masks[demo][frame]:
                        masks[demo][frame] = True
                        remaining -= 1
                        grown = True
        if not grown:  # nothing kept yet: start a run at a random frame
            demo = int(rng.integers(len(masks)))
            masks[demo][int(rng.integers(len(masks[demo])))] = True
            remaining -= 1
    return masks


def drop_short_runs(masks: Sequence[np.ndarray], min_frames: int) -> tuple[list[np.ndarray], int]:
    """Clear every True run shorter than ``min_frames``; return the masks and the count dropped."""
    out, dropped = [], 0
    for mask in masks:
        mask = np.array(mask, dtype=bool)
        for start, end in segments(mask):
            if end - start < min_frames:
                mask[start:end] = False
                dropped += 1
        out.append(mask)
    return out, dropped


def salient_masks(precise: Sequence[np.ndarray], agile: Sequence[np.ndarray], spec: DatasetSpec,
                  margin: int) -> list[np.ndarray]:
    """The salient frames of each demo for a dataset's saliency classes, widened by ``margin``."""
    out = []
    for p, a in zip(precise, agile):
        mask = np.zeros(len(p), dtype=bool)
        if spec.use_precise:
            mask |= np.asarray(p, dtype=bool)
        if spec.use_agile:
            mask |= np.asarray(a, dtype=bool)
        out.append(dilate(mask, margin))
    return out


def kept_masks(spec: DatasetSpec, lengths: Sequence[int], precise: Sequence[np.ndarray],
               agile: Sequence[np.ndarray], params: BuildParams) -> tuple[list[np.ndarray], int]:
    """Frames kept by a dataset, one mask per demo of its subset (masks given for that subset).

    Returns the masks and the number of runs shorter than ``params.min_segment_frames`` that
    were dropped. A random baseline matches its condensed dataset's count after that drop.
    """
    if spec.kind == "expansion":
        raise ValueError(f"{spec.name} is built by `python -m tsdpipe.expansion build`, not from masks alone")
    if spec.kind == "full":
        return drop_short_runs([np.ones(n, dtype=bool) for n in lengths], params.min_segment_frames)
    if not any(np.asarray(m).any() for m in [*precise, *agile]):
        raise ValueError(f"{spec.name}: the TSD masks are empty for every demo; nothing is salient")
    tsd_spec = spec if spec.kind == "tsd" else dataset_spec(spec.matched_tsd)
    salient = salient_masks(precise, agile, tsd_spec, params.margin)
    if params.budget_fraction is None:
        budget = int(sum(int(m.sum()) for m in salient))
    else:
        if not 0.0 < params.budget_fraction <= 1.0:
            raise ValueError(f"datasets.budget_fraction must be in (0, 1] or null, got {params.budget_fraction}")
        budget = int(round(params.budget_fraction * sum(lengths)))
    condensed, dropped = drop_short_runs(
        condense(salient, budget, params.seed, params.transitional, params.chunk_frames, params.min_segment_frames),
        params.min_segment_frames)
    if spec.kind == "tsd":
        return condensed, dropped
    n_frames = int(sum(int(m.sum()) for m in condensed))
    return random_chunks(lengths, n_frames, params.chunk_frames, params.seed, params.min_segment_frames), 0


def _slice_demo(demo: robomimic_io.Demo, start: int, end: int, source: str) -> robomimic_io.Demo:
    dones = np.zeros(end - start, dtype=np.int64)
    dones[-1] = 1
    return robomimic_io.Demo(
        actions=demo.actions[start:end],
        states=demo.states[start:end],
        obs={k: v[start:end] for k, v in demo.obs.items()},
        next_obs={k: v[start:end] for k, v in demo.next_obs.items()},
        rewards=demo.rewards[start:end],
        dones=dones,
        model_file=demo.model_file,
        attrs={"source_demo": source, "source_start": start, "source_end": end},
    )


def kept_segments(demo_file: str | Path, names: Sequence[str],
                  keep: Sequence[np.ndarray]) -> tuple[list[robomimic_io.Demo], list[str]]:
    """The kept runs of the named source demos as segment demos, and each one's source name."""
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
    segments_out, sources = kept_segments(demo_file, names, keep)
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
    starts = {src for src, seg in zip(sources, segments_out) if int(seg.attrs.get("source_start", 0)) == 0}
    return {
        "demos": len(unique_sources),
        "starts_kept": len(starts),
        "segments": len(segments_out),
        "frames": int(sum(d.num_samples for d in segments_out)),
        "dropped_segments": dropped,
    }


def read_source(demo_file: str | Path, saliency_file: str | Path | None):
    """Demo names, lengths, precise and agile masks (all False without a saliency file), and the
    sha256 of the demo and saliency files.

    The saliency file must have been computed from this very demo file (its recorded sha256 is
    checked).
    """
    names = robomimic_io.list_demos(demo_file)
    if not names:
        raise ValueError(f"{demo_file}: no demos")
    source_sha = integrity.digest(demo_file)
    with robomimic_io.open_file(demo_file) as f:
        lengths_all = [int(f["data"][n].attrs["num_samples"]) for n in names]
    if saliency_file is None:
        return names, lengths_all, [np.zeros(n, dtype=bool) for n in lengths_all], \
            [np.zeros(n, dtype=bool) for n in lengths_all], source_sha, ""
    from tsdcore.saliency_file import read_masks

    mask_names, precise_all, agile_all, attrs = read_masks(saliency_file)
    if attrs.get("source_sha256") != source_sha:
        raise ValueError(
            f"{saliency_file} was computed from a different demo file than {demo_file} "
            f"(source sha256 {attrs.get('source_sha256', '?')[:12]} != {source_sha[:12]}); rerun TSD"
        )
    if mask_names != names:
        raise ValueError(f"{saliency_file}: demo names differ from {demo_file}")
    return names, lengths_all, precise_all, agile_all, source_sha, integrity.digest(saliency_file)


def build(demo_file: str | Path, saliency_file: str | Path | None, name: str, out: str | Path,
          params: BuildParams) -> dict:
    """Build dataset ``name`` of a task; return its frame-count row.

    The saliency file must have been computed from this very demo file (its recorded sha256 is
    checked); full datasets (``A3``, ``B3``) need none.
    """
    spec = dataset_spec(name)
    if spec.kind == "expansion":
        raise ValueError(f"{name} is built by `python -m tsdpipe.expansion build` (it needs the simulator)")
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
                        help=f"a setting ({', '.join(names)}); defaults and meanings: "
                             "schemas/config.schema.yaml, section datasets")


def _cmd_build(args) -> None:
    from tsdcore.cli_util import write_json

    from tsdcore.validate import validate_demo_file

    (params,) = settings_from_args(args.set, BuildParams)
    validate_demo_file(args.demos, task=args.task)
    row = build(args.demos, args.saliency, args.name, args.out, params)
    row["task"] = args.task
    write_json(args.row, row)
    print(f"{args.task} {args.name}: {row['demos']} demos, {row['segments']} segments, {row['frames']} frames")


TABLE_COLUMNS = ["task", "dataset", "demos", "segments", "frames", "dropped_segments", "starts_kept"]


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


if __name__ == "__main__":
    from tsdcore.cli_util import run_cli

    raise SystemExit(run_cli(main))
