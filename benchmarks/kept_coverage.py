"""Where a condensed set's frames come from: the share of the source frames kept per tenth of a demo.

A condensed set that keeps nearly every frame of one part of the task has to thin the others to
stay in its budget; when it thins the same part of every demo, a rollout reaches that part off
its data. This prints, for each dataset of a task, the share of the source demos' frames it keeps
in each tenth of their duration (every demo's frame t falls in tenth ``floor(10 t / T)``), and how
many source demos keep their first frame. Every layout is read: ``segments`` (each demo a kept run,
``source_start`` / ``source_end``), ``whole_demos`` (``train_anchors``), ``joined``
(``source_frames``).

    python benchmarks/kept_coverage.py --results results/five_tasks --task transport \
        --datasets B1,B2,B2_no_agile,B2_no_precise
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py
import numpy as np

BINS = 10


def kept_masks(dataset: Path, lengths: dict[str, int]) -> dict[str, np.ndarray]:
    """Per source demo, a (T,) bool mask of the frames ``dataset`` keeps, whatever its layout."""
    kept = {name: np.zeros(n, dtype=bool) for name, n in lengths.items()}
    with h5py.File(dataset, "r") as f:
        for demo in f["data"].values():
            source = demo.attrs["source_demo"]
            source = source.decode() if isinstance(source, bytes) else str(source)
            if source not in kept:
                raise ValueError(f"{dataset}: {demo.name} names source demo {source!r}, "
                                 f"not in the task's demos")
            if "source_frames" in demo:
                kept[source][demo["source_frames"][()]] = True
                continue
            start, end = int(demo.attrs["source_start"]), int(demo.attrs["source_end"])
            run = demo["train_anchors"][()].astype(bool) if "train_anchors" in demo else True
            kept[source][start:end] |= run
    return kept


def share_by_tenth(kept: dict[str, np.ndarray], bins: int = BINS) -> np.ndarray:
    """(bins,) share of all source frames kept in each bin of the demos' normalised time."""
    hits, total = np.zeros(bins), np.zeros(bins)
    for mask in kept.values():
        index = np.arange(len(mask)) * bins // len(mask)
        np.add.at(hits, index, mask)
        np.add.at(total, index, 1)
    return hits / total


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--task", required=True)
    parser.add_argument("--datasets", default="B1,B2,B2_no_agile,B2_no_precise")
    args = parser.parse_args(argv)

    task = args.results / args.task
    with h5py.File(task / "demos.hdf5", "r") as f:
        lengths = {name: int(g.attrs["num_samples"]) for name, g in f["data"].items()}
    header = " | ".join(f"{10 * i}-{10 * (i + 1)}%" for i in range(BINS))
    print(f"| {args.task} | {header} | frames kept | demos keeping their first frame |")
    print("|---" * (BINS + 3) + "|")
    for name in args.datasets.split(","):
        kept = kept_masks(task / "datasets" / f"{name}.hdf5", lengths)
        shares = " | ".join(f"{s:.2f}" for s in share_by_tenth(kept))
        frames = sum(int(m.sum()) for m in kept.values())
        starts = sum(bool(m[0]) for m in kept.values())
        print(f"| {name} | {shares} | {frames} | {starts} / {len(kept)} |")


if __name__ == "__main__":
    main()
