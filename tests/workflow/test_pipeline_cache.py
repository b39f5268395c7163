"""Content-addressed caching, shown with real Snakemake runs of the smoke configuration.

A rerun without results restores every cached artifact without recomputing, into the same or
another results folder; changing one parameter recomputes only the rule it feeds (and its
dependents); reverting it hits the cache.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from helpers import SMOKE_CONFIG, SMOKE_DATASETS, check_smoke_outputs, computed, copy_cache, restored, run_snakemake
from tsd.__main__ import FIGURES as TSD_FIGURES


@pytest.mark.slow
def test_rerun_restores_from_cache_and_parameter_changes_recompute_only_dependents(smoke_first_run, tmp_path):
    # the reruns work in a folder of their own, on a copy of the first run's cache: other tests
    # read the first run at the same time
    first_work = smoke_first_run["work"]
    work, cache = tmp_path / "work", copy_cache(smoke_first_run["cache"], tmp_path / "cache")
    work.mkdir()
    config = SMOKE_CONFIG

    def run(*extra):
        proc = run_snakemake(work, "-j2", "all", "--configfile", str(config), *extra, cache_dir=cache)
        return proc.stdout + proc.stderr

    res = "results/smoke/lift"
    demos, stats, replay = f"{res}/demos.hdf5", f"{res}/demos.json", f"{res}/replay.json"
    digests = {f"{demos}.sha256"}
    saliency = {f"{res}/saliency.h5", f"{res}/saliency.h5.sha256", f"{res}/saliency.json", f"{res}/convergence.json",
                *(f"figures/smoke/lift/tsd_{n}.{e}" for n in ("convergence", *TSD_FIGURES) for e in ("png", "pdf"))}
    names = SMOKE_DATASETS
    datasets = {f"{res}/datasets/{n}.{e}" for n in names for e in ("hdf5", "hdf5.sha256", "json")}
    datasets.add(f"{res}/datasets/expansion.json")
    policies = {f"{res}/policies/{n}/seed0/{f}" for n in names
                for f in ("policy.pt", "policy.pt.sha256", "train.json")}
    evals = {f"{res}/eval/{n}/seed0.json" for n in names}

    first = smoke_first_run["log"]
    assert computed(first) == {demos, stats, replay} | digests | saliency | datasets | policies | evals
    check_smoke_outputs(first_work, names)
    generation = json.loads((first_work / stats).read_text())

    second = run()  # no results in this folder: every artifact comes from the cache
    assert computed(second) == set()
    assert computed(first) <= restored(second)
    # the restored figures are the first run's, wall time included: nothing was regenerated
    assert json.loads((work / stats).read_text()) == generation

    # a parameter of the datasets stage: datasets and what depends on them are rebuilt,
    # demos and TSD come from the cache
    third = run("--config", "datasets={margin: 3}")
    assert computed(third) == datasets | policies | evals
    # a parameter of the replay check alone: only the replay check
    fourth = run("--config", "demos={replay_demos: 1}")
    assert computed(fourth) == {replay}
    assert json.loads((work / replay).read_text())["demos"] == ["demo_0"]

    fifth = run()  # back to the configuration of the first run: all cache hits
    assert computed(fifth) == set()
    assert len(json.loads((work / replay).read_text())["demos"]) == 6

    # another results and figures folder: the keys hold no path, so every artifact is restored
    moved = run("--config", "results_dir=results/elsewhere", "figures_dir=figures/elsewhere")
    assert computed(moved) == set()
    assert {path.replace("results/smoke/", "results/elsewhere/").replace("figures/smoke/", "figures/elsewhere/")
            for path in computed(first)} <= restored(moved)

    # a dry run after a complete run has nothing left to do
    assert "Nothing to be done" in run("-n")

    # a corrupted cache entry: the results file is a symlink into the cache; flip one byte
    corrupted = work / f"{res}/datasets/B2.hdf5"
    entry = corrupted.resolve()
    assert entry.is_relative_to(cache)
    original = entry.read_bytes()
    damaged = bytearray(original)
    damaged[len(damaged) // 2] ^= 0xFF
    entry.write_bytes(bytes(damaged))
    # a stage that reads it refuses it, naming the file and the repair
    refused = subprocess.run([sys.executable, "-m", "policy", "train", "--data", str(corrupted),
                              "--out", str(tmp_path / "refused")], capture_output=True, text=True)
    assert refused.returncode == 2 and "B2.hdf5" in refused.stderr and "corrupted" in refused.stderr
    assert not (tmp_path / "refused" / "policy.pt").exists()
    check = subprocess.run([sys.executable, "-m", "tsdcore.integrity", "check", str(work / "results"), "--repair"],
                           capture_output=True, text=True)
    assert check.returncode == 0 and f"corrupted: {corrupted}" in check.stderr, check.stderr
    assert not corrupted.exists() and not entry.exists()
    # the rerun rebuilds exactly that dataset (bit for bit); its policy is still a cache hit,
    # its key being the dataset's provenance, not its bytes
    sixth = run()
    assert computed(sixth) == {f"{res}/datasets/B2.{e}" for e in ("hdf5", "hdf5.sha256", "json")}
    assert corrupted.read_bytes() == original
