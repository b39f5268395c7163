"""Content-addressed caching, shown with real Snakemake runs of the smoke configuration.

After ``rm -rf results`` a rerun restores every cached artifact without recomputing; changing one
parameter recomputes only the rule it feeds (and its dependents); reverting it hits the cache.
"""

from __future__ import annotations

import json
import shutil

import pytest

from conftest import REPO, run_snakemake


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
    config = REPO / "configs" / "smoke.yaml"

    def run(*extra):
        proc = run_snakemake(work, "-j2", "all", "--configfile", str(config), *extra, cache_dir=cache)
        return proc.stdout + proc.stderr

    res = "results/smoke/lift"
    demos, stats, replay = f"{res}/demos.hdf5", f"{res}/demos.json", f"{res}/replay.json"
    saliency = {f"{res}/saliency.h5", f"{res}/saliency.json"}
    datasets = {f"{res}/datasets/{n}.{e}" for n in ("A3", "B2", "B1") for e in ("hdf5", "json")}

    first = run()
    assert computed(first) == {demos, stats, replay} | saliency | datasets
    generation = json.loads((work / stats).read_text())

    shutil.rmtree(work / "results")
    second = run()
    assert computed(second) == set()
    assert computed(first) <= restored(second)
    # the restored figures are the first run's, wall time included: nothing was regenerated
    assert json.loads((work / stats).read_text()) == generation

    # a parameter of the datasets stage: only datasets are rebuilt (demos and TSD come from the cache)
    third = run("--config", "datasets={margin: 3}")
    assert computed(third) == datasets
    # a parameter of the replay check alone: only the replay check
    fourth = run("--config", "demos={replay_demos: 1}")
    assert computed(fourth) == {replay}
    assert json.loads((work / replay).read_text())["demos"] == ["demo_0"]

    fifth = run()  # back to the configuration of the first run: all cache hits
    assert computed(fifth) == set()
    assert len(json.loads((work / replay).read_text())["demos"]) == 6

    # a dry run after a complete run has nothing left to do
    assert "Nothing to be done" in run("-n")
