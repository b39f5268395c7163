"""Wall time of a workflow parse (`snakemake -n all`) and the heavy modules it imports.

Every `snakemake` call parses the Snakefile and rules/*.smk first, so what they import is paid
by a dry run, a `--lint`, a status query and each cluster job. Runs the dry run ``--repeats``
times in each given clone (interleaved, so machine load hits all alike) and prints the median
wall time and which of numpy, scipy, h5py, pandas, matplotlib, torch the parse imported.

    python benchmarks/workflow_parse.py .                       # this clone
    git worktree add /tmp/before <commit>
    python benchmarks/workflow_parse.py /tmp/before .          # before / after

A clone's own ``src`` goes first on PYTHONPATH, so each parse imports its own code.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("numpy", "scipy", "h5py", "pandas", "matplotlib", "torch")


def parse_once(clone: Path) -> tuple[float, set[str]]:
    """One `snakemake -n all -q` in ``clone``: (wall seconds, heavy top-level modules imported)."""
    env = {**os.environ, "PYTHONPATH": str(clone / "src")}
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-X", "importtime", "-m", "snakemake", "-n", "all", "-q"],
                         cwd=clone, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if run.returncode != 0:
        raise SystemExit(f"{clone}: snakemake -n all failed:\n{run.stderr[-2000:]}")
    imported = {line.rsplit("|", 1)[-1].strip() for line in run.stderr.splitlines() if line.startswith("import time:")}
    return wall, {name for name in HEAVY if name in imported}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clones", nargs="+", type=Path)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    clones = [c.resolve() for c in args.clones]
    walls: dict[Path, list[float]] = {c: [] for c in clones}
    heavy: dict[Path, set[str]] = {c: set() for c in clones}
    parse_once(clones[0])  # warm the file cache and bytecode
    for _ in range(args.repeats):
        for clone in clones:
            wall, modules = parse_once(clone)
            walls[clone].append(wall)
            heavy[clone] |= modules
    print(f"snakemake -n all, {args.repeats} runs each, load average {os.getloadavg()[0]:.1f}")
    for clone in clones:
        print(f"  {clone}: median {statistics.median(walls[clone]):.2f} s "
              f"(min {min(walls[clone]):.2f}, max {max(walls[clone]):.2f}); "
              f"heavy imports: {', '.join(sorted(heavy[clone])) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
