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

from tsdpipe.reports.publish import FIGURES

# What a record keeps of a results folder, as glob patterns relative to it.
KEPT = ("tables/*.csv", "tables/*.md", "summary.md", "manifest.json", "*/eval/*/seed*.json",
        "*/policies/*/seed*/train.json", "*/datasets/*.json")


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
    if out.exists() and any(out.iterdir()) and not replace:
        raise ValueError(f"{out} already holds a record; pass --replace to overwrite it")
    if out.exists() and replace:
        shutil.rmtree(out)
    written = []
    for source in files:
        target = out / source.relative_to(results)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target)
        written.append(target)
    for name in FIGURES.values():
        target = out / "figures" / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(figures / name, target)
        written.append(target)
    return written
