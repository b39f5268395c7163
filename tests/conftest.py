"""Shared test fixtures."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from filelock import FileLock

from helpers import SMOKE_CONFIG, deterministic_outputs, run_snakemake

os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_collection_modifyitems(config, items):
    """Modules with slow tests run first (collection order otherwise kept).

    ``make test`` sends whole modules to its workers in collection order (``--dist loadfile
    --no-loadscope-reorder``; xdist's own order puts the modules with most tests first, and so
    the few long Snakemake modules last); the long Snakemake and robosuite modules first leave
    the many short ones to fill the end, so that no worker idles while the other finishes a long
    module.
    """
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)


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
    """One complete smoke run from scratch, with its own empty cache, made once per test session.

    Returns {"work", "cache", "log", "outputs", "manifest"}; ``outputs`` (sha256 of the
    deterministic outputs) and ``manifest`` (results/smoke/manifest.json) are taken right after
    the run. The workers of a parallel session (pytest-xdist) share it: the first to need it makes
    it under a file lock, the others wait for it and read its record. No test changes its folders
    (a test that changes them works on copies, :func:`helpers.copy_cache`).
    """
    parallel = os.environ.get("PYTEST_XDIST_WORKER") is not None
    base = tmp_path_factory.getbasetemp().parent if parallel else tmp_path_factory.getbasetemp()
    root, record = base / "smoke_first_run", base / "smoke_first_run.json"
    with FileLock(str(base / "smoke_first_run.lock")):
        if not record.exists():
            shutil.rmtree(root, ignore_errors=True)  # what a failed attempt of another worker left
            work, cache = root / "work", root / "cache"
            work.mkdir(parents=True)
            cache.mkdir()
            proc = run_snakemake(work, "-j2", "all", "--configfile", str(SMOKE_CONFIG), cache_dir=cache)
            made = {"log": proc.stdout + proc.stderr, "outputs": deterministic_outputs(work),
                    "manifest": json.loads((work / "results" / "smoke" / "manifest.json").read_text())}
            record.write_text(json.dumps(made))
    return {"work": root / "work", "cache": root / "cache", **json.loads(record.read_text())}
