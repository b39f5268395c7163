"""Helpers shared by the tests that run the pipeline (importable by name from any test module)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def run_snakemake(workdir: Path, *args: str, cache_dir: Path | None = None, check: bool = True):
    """Run the pipeline's Snakefile in ``workdir`` (a real Snakemake process); return the result."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    if cache_dir is not None:
        env["SNAKEMAKE_OUTPUT_CACHE"] = str(cache_dir)
    cmd = [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"), "-d", str(workdir), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"snakemake failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    return proc


SMOKE_CONFIG = REPO / "configs" / "smoke.yaml"
SMOKE_DATASETS = tuple(yaml.safe_load(SMOKE_CONFIG.read_text())["datasets"]["names"])


def smoke_command(workdir: Path) -> list[str]:
    """The full smoke run of the pipeline in ``workdir`` (a real Snakemake command line)."""
    return [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"), "-d", str(workdir), "-j2", "all",
            "--configfile", str(SMOKE_CONFIG)]


def deterministic_outputs(workdir: Path) -> dict[str, str]:
    """sha256 of every smoke output that must be bit-identical between runs from scratch.

    Demos, saliency masks, datasets, policies and the frame and success tables; not the JSON
    summaries (they hold wall times) nor the figures (they embed matplotlib metadata).
    """
    from tsdcore.integrity import sha256_of

    res = workdir / "results" / "smoke"
    files = [*res.glob("*/demos.hdf5"), *res.glob("*/saliency.h5"), *res.glob("*/datasets/*.hdf5"),
             *res.glob("*/policies/*/seed*/policy.pt"), res / "tables" / "frames.csv",
             res / "tables" / "success.csv"]
    return {str(f.relative_to(workdir)): sha256_of(f) for f in sorted(files)}
