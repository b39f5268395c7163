"""Shared test fixtures."""

from __future__ import annotations

import json
import os

import pytest

from helpers import SMOKE_CONFIG, deterministic_outputs, run_snakemake

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True)
def _own_output_cache(tmp_path_factory, monkeypatch):
    """Snakemake runs of a test that names no cache get an empty one of their own.

    Never the clone's ``.cache/snakemake``: a developer's filled cache would turn the tests' jobs
    into cache hits (a test of a failing job then sees no job run), and tests would write into it.
    """
    monkeypatch.setenv("SNAKEMAKE_OUTPUT_CACHE", str(tmp_path_factory.mktemp("output_cache")))


@pytest.fixture
def snakemake_run():
    return run_snakemake


@pytest.fixture(scope="session")
def smoke_first_run(tmp_path_factory):
    """One complete smoke run from scratch, with its own empty cache.

    Returns {"work", "cache", "log", "outputs", "manifest"}; ``outputs`` (sha256 of the
    deterministic outputs) and ``manifest`` (results/smoke/manifest.json) are taken right after
    the run, before any test changes the folder.
    """
    root = tmp_path_factory.mktemp("smoke_first_run")
    work, cache = root / "work", root / "cache"
    work.mkdir()
    cache.mkdir()
    proc = run_snakemake(work, "-j2", "all", "--configfile", str(SMOKE_CONFIG), cache_dir=cache)
    return {"work": work, "cache": cache, "log": proc.stdout + proc.stderr,
            "outputs": deterministic_outputs(work),
            "manifest": json.loads((work / "results" / "smoke" / "manifest.json").read_text())}
