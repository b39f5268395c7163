"""Shared test fixtures."""

from __future__ import annotations

import json
import os
import shutil

import pytest
import yaml
from filelock import FileLock

from helpers import (LONG_TRAINING_ARGS, LONG_TRAININGS, PRETRAINED, SMOKE_CONFIG, copy_cache,
                     deterministic_outputs, run_snakemake)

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


def _made_once(tmp_path_factory, name: str, make) -> dict:
    """The record of ``make(root)`` (a JSON-able dict), made once per test session in folder ``root``.

    The workers of a parallel session (pytest-xdist) share it: the first to need it makes it under
    a file lock, the others wait for it and read its record. A failed attempt writes no record,
    so the next one starts again from an empty folder. Returns the record with ``root`` added.
    """
    parallel = os.environ.get("PYTEST_XDIST_WORKER") is not None
    base = tmp_path_factory.getbasetemp().parent if parallel else tmp_path_factory.getbasetemp()
    root, record = base / name, base / f"{name}.json"
    with FileLock(str(base / f"{name}.lock")):
        if not record.exists():
            shutil.rmtree(root, ignore_errors=True)  # what a failed attempt of another worker left
            root.mkdir()
            record.write_text(json.dumps(make(root)))
    return {"root": root, **json.loads(record.read_text())}


@pytest.fixture(scope="session")
def smoke_first_run(tmp_path_factory):
    """One complete smoke run from scratch, with its own empty cache, made once per test session.

    Returns {"work", "cache", "log", "outputs", "manifest"}; ``outputs`` (sha256 of the
    deterministic outputs) and ``manifest`` (results/smoke/manifest.json) are taken right after
    the run. No test changes its folders (a test that changes them works on copies,
    :func:`helpers.copy_cache`).
    """
    def make(root):
        work, cache = root / "work", root / "cache"
        work.mkdir()
        cache.mkdir()
        proc = run_snakemake(work, "-j2", "all", "--configfile", str(SMOKE_CONFIG), cache_dir=cache)
        return {"log": proc.stdout + proc.stderr, "outputs": deterministic_outputs(work),
                "manifest": json.loads((work / "results" / "smoke" / "manifest.json").read_text())}

    made = _made_once(tmp_path_factory, "smoke_first_run", make)
    return {"work": made["root"] / "work", "cache": made["root"] / "cache", **made}


@pytest.fixture(scope="session")
def half_trained(smoke_first_run, tmp_path_factory):
    """Where the kill and interrupt tests start, and what an uninterrupted run from there gives.

    The configuration is :data:`helpers.LONG_TRAININGS` over the smoke one. ``start_cache``
    holds the smoke run's demos, TSD and datasets and the policy of
    :data:`helpers.PRETRAINED`, so that a run from it starts that policy's evaluation and the
    other training at once. ``outputs`` are the deterministic outputs of a run from there to the end
    (made once per test session, like the smoke run). Returns {"configs" (Snakemake arguments),
    "start_cache", "outputs"}; a test runs on a copy of ``start_cache`` (:func:`helpers.copy_cache`).
    """
    def make(root):
        config = root / "long_trainings.yaml"
        config.write_text(yaml.safe_dump(LONG_TRAININGS))
        configs = ["--configfile", str(SMOKE_CONFIG), str(config), *LONG_TRAINING_ARGS]
        work, cache = root / "work", copy_cache(smoke_first_run["cache"], root / "cache")
        work.mkdir()
        pretrained = [f"results/smoke/lift/policies/{name}/seed0/policy.pt" for name in PRETRAINED]
        run_snakemake(work, *pretrained, *configs, cache_dir=cache)
        copy_cache(cache, root / "start_cache")
        run_snakemake(work, "all", *configs, cache_dir=cache)
        return {"configs": configs, "outputs": deterministic_outputs(work)}

    made = _made_once(tmp_path_factory, "half_trained", make)
    return {"start_cache": made["root"] / "start_cache", **made}
