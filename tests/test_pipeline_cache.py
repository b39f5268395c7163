"""Content-addressed caching, shown with real Snakemake runs on the demos stage.

After ``rm -rf results`` a rerun restores every cached artifact without recomputing; changing one
parameter recomputes only the rule it feeds (and its dependents); reverting it hits the cache.
"""

from __future__ import annotations

import json
import shutil

import pytest

from conftest import run_snakemake


def computed(log: str) -> set[str]:
    """Outputs a run computed (Snakemake moves each new output of a cached rule into the cache)."""
    return {line.split()[3] for line in log.splitlines() if line.startswith("Moving output file ")}


def restored(log: str) -> set[str]:
    return {line.split()[3] for line in log.splitlines() if line.startswith("Symlinking output file ")}


@pytest.mark.slow
def test_rerun_restores_from_cache_and_parameter_changes_recompute_only_dependents(tmp_path):
    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    cache.mkdir()
    config = work / "config.yaml"
    config.write_text("tasks: [lift]\ndemos:\n  n_demos: 2\n  replay_demos: 0\n")

    def run(*extra):
        proc = run_snakemake(work, "-j2", "all", "--configfile", str(config), *extra, cache_dir=cache)
        return proc.stdout + proc.stderr

    demos, stats, replay = "results/lift/demos.hdf5", "results/lift/demos.json", "results/lift/replay.json"
    first = run()
    assert computed(first) == {demos, stats, replay}
    generation = json.loads((work / stats).read_text())
    assert generation["successes"] == 2

    shutil.rmtree(work / "results")
    second = run()
    assert computed(second) == set()
    assert {demos, stats, replay} <= restored(second)
    # the restored figures are the first run's, wall time included: nothing was regenerated
    assert json.loads((work / stats).read_text()) == generation

    third = run("--config", "demos={replay_demos: 1}")
    assert computed(third) == {replay}
    assert json.loads((work / replay).read_text())["demos"] == ["demo_0"]

    fourth = run()
    assert computed(fourth) == set()
    assert json.loads((work / replay).read_text())["demos"] == ["demo_0", "demo_1"]

    # a dry run after a complete run has nothing left to do
    dry = run("-n")
    assert "Nothing to be done" in dry
