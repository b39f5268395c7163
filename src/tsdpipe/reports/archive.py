"""A run's record: the small outputs its published tables are made from, kept beside the code.

``python -m tsdpipe.reports archive --results R --figures F --out runs/NAME`` copies, from a
pipeline run's results and figures folders, everything :mod:`tsdpipe.reports.publish` reads and
everything the tables are computed from, in the results folder's own layout:

- ``tables/*.csv|md``, ``summary.md``, ``manifest.json``;
- every evaluation record, ``<task>/eval/<dataset>/seed<s>.json`` (per episode: success, phases,
  failure class), from which ``python -m tsdpipe.reports comparisons|failures|success`` rebuild
  the tables, with measures added since;
- every training summary, ``<task>/policies/<dataset>/seed<s>/train.json`` (loss curve, steps,
  CPU time), and every dataset's frame-count row, ``<task>/datasets/<dataset>.json``;
- ``figures/``: the figures the published blocks show.

Policies, datasets and demos stay in the results folder and the cache (they are large and
rebuilt by content). ``reports publish --results runs/NAME --figures runs/NAME/figures`` then
works from a clone. An existing record is never overwritten unless asked (``--replace``).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

from tsdpipe.reports.publish import FIGURES

# The per-policy and per-dataset records of a results folder, as glob patterns relative to it.
EVALUATIONS = "*/eval/*/seed*.json"
TRAININGS = "*/policies/*/seed*/train.json"
FRAME_ROWS = "*/datasets/*.json"
# What a record keeps of a results folder.
KEPT = ("tables/*.csv", "tables/*.md", "summary.md", "manifest.json", EVALUATIONS, TRAININGS, FRAME_ROWS)


def write_record(out: Path, replace: bool, fill: Callable[[Path], None]) -> list[Path]:
    """Make a record in ``out`` by ``fill(folder)``; the files written.

    ValueError when ``out`` already holds a record and ``replace`` is false. ``fill`` writes into a
    staging folder beside ``out``, moved into place when it returns: a ``fill`` that fails leaves
    an existing record as it was (and a staging folder left by a killed one is cleared first).
    """
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not replace:
        raise ValueError(f"{out} already holds a record; pass --replace to overwrite it")
    staging = out.with_name(f".{out.name}.staging")
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    try:
        fill(staging)
        if out.exists():
            shutil.rmtree(out)
        staging.rename(out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return sorted(p for p in out.rglob("*") if p.is_file())


def archive(results: Path, figures: Path, out: Path, replace: bool = False) -> list[Path]:
    """Copy a run's record from ``results`` and ``figures`` into ``out``; the files written.

    ValueError naming what is missing (no tables, no manifest, a figure of :data:`FIGURES`), or
    ``out`` when it already holds a record and ``replace`` is false; nothing is written then.
    """
    results, figures, out = Path(results), Path(figures), Path(out)
    files = sorted({p for pattern in KEPT for p in results.glob(pattern) if p.is_file()})
    missing = [str(results / name) for name in ("tables/success.csv", "tables/comparisons.csv", "manifest.json")
               if results / name not in files]
    missing += [str(figures / name) for name in FIGURES.values() if not (figures / name).is_file()]
    if missing:
        raise ValueError(f"not a finished run's results: missing {', '.join(missing)}")

    def fill(folder: Path) -> None:
        for source in files:
            target = folder / source.relative_to(results)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        (folder / "figures").mkdir()
        for name in FIGURES.values():
            shutil.copyfile(figures / name, folder / "figures" / name)

    return write_record(out, replace, fill)
