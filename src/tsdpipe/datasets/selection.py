"""Which frames each dataset keeps: pure functions over per-demo boolean masks.

How transitional frames are chosen for ``2`` (``transitional``): by default as random contiguous
chunks of ``chunk_frames`` frames of the non-salient frames, drawn like the random baseline's
(``random_chunks``), until the budget is met. ``decimated`` thins every transit of every demo
evenly (about every k-th transitional frame), so no phase of any demo loses its coverage; its
single frames need a layout that stores them with their neighbours (``whole_demos``, ``joined``).
The others grow transitional frames outward from anchors, nearest first: from the salient frames (``salient``, the rule before), plus each
demo's first frame (``salient_and_start``) or first and last frames (``salient_and_ends``).
Growing outward drops the same phases from every demo at once: the starts and ends far from a
salient phase (on 100 scripted Lift demos ``salient`` kept the first frame of 27 demos in B2 and
of none in B2_no_agile), and with anchors at the ends the middle of every transit. Random chunks
leave every phase covered by most demos (measured success per rule: docs/studies.md, "Condensed
datasets"). ``starts_kept`` in the frame table counts the source demos whose
first frame is kept. With the budget at the salient count (``budget_fraction: null``) nothing
transitional is kept.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import ndimage

from tsdpipe.datasets.registry import TRANSITIONAL_RULES, BuildParams, DatasetSpec, dataset_spec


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
        dropped from every demo at once. ``"decimated"``: :func:`decimate` of the transitional
        frames, evenly spaced through every transit of every demo (no seed). The others grow
        outward from anchors, nearest first:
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
    if transitional == "decimated":
        keep = [np.array(m, dtype=bool) for m in salient]
        flat = np.concatenate(keep)
        flat[~flat] = decimate(total - n_salient, budget - n_salient)
        return np.split(flat, np.cumsum([len(m) for m in salient])[:-1])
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


def decimate(n_frames: int, n_kept: int) -> np.ndarray:
    """``n_kept`` of ``n_frames`` frames, evenly spaced: frame ``j`` is kept where
    ``floor((j + 1) * n_kept / n_frames)`` steps up, so every stretch of ``k`` consecutive frames
    keeps ``k * n_kept / n_frames`` of them, rounded up or down (exact integer arithmetic)."""
    if not 0 <= n_kept <= n_frames:
        raise ValueError(f"decimation asks for {n_kept} of {n_frames} frames")
    j = np.arange(n_frames, dtype=np.int64)
    return (j + 1) * n_kept // max(n_frames, 1) > j * n_kept // max(n_frames, 1)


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
    were dropped (in layout ``segments`` only, where each run is a demo of its own; whole or
    joined demos read a short run with its neighbours). A random baseline matches its condensed
    dataset's count after that drop.
    """
    conflicts = params.conflicts()
    if conflicts:
        raise ValueError(f"{spec.name}: datasets settings: " + "; ".join(conflicts))
    min_run = params.min_segment_frames if params.layout == "segments" else 1
    if spec.kind == "expansion":
        raise ValueError(f"{spec.name} is built by `python -m tsdpipe.datasets.expansion build`, not from masks alone")
    if spec.kind == "full":  # the same in every layout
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
        min_run)
    if spec.kind == "tsd":
        return condensed, dropped
    n_frames = int(sum(int(m.sum()) for m in condensed))
    return random_chunks(lengths, n_frames, params.chunk_frames, params.seed, params.min_segment_frames), 0


