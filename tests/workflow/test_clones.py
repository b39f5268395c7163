"""Two clones at other paths, each with its own venv, run the smoke pipeline at the same time and
share one SNAKEMAKE_OUTPUT_CACHE: the artifacts do not depend on where the clone or robosuite
lives, and the concurrent runs leave no corrupted or half-written cache entry.

The clones build two of the smoke run's datasets (B2 and B1: one from the saliency masks, one
random, and their comparison), which is all the path question needs, at less than half the
run's cost; every artifact they share with the session's first smoke run must match it.

A full second venv takes minutes and gigabytes to install; what matters here is that the
robosuite the jobs import (whose asset paths a demo file used to embed) lives at another path.
So each clone gets a real venv (``python -m venv``) whose site-packages holds its own copy of
robosuite (hard links where the file system allows, else a copy) and a ``.pth`` line adding the
test's own site-packages after it for every other package. The test checks that the venv's
python imports robosuite from there.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import h5py
import pytest
import robosuite

from helpers import SMOKE_DATASETS, deterministic_outputs
from helpers import copy_repository
from helpers import check_smoke_outputs, computed
from tsdcore import integrity
from tsdcore.integrity import sha256_of


CLONE_DATASETS = ("B2", "B1")
assert set(CLONE_DATASETS) < set(SMOKE_DATASETS)


def _summarises_the_datasets(path: str) -> bool:
    """Tables, summary, manifest and the cross-dataset figures: they differ from the first run's by design."""
    parts = Path(path).parts
    return (parts[:3] == ("results", "smoke", "tables")
            or path in ("results/smoke/summary.md", "results/smoke/manifest.json")
            or (parts[:2] == ("figures", "smoke") and len(parts) == 3))


def _venv_with_own_robosuite(dest: Path) -> Path:
    """A venv whose robosuite is its own copy, every other package from this interpreter's."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(dest)], check=True)
    site = Path(subprocess.run([str(dest / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               capture_output=True, text=True, check=True).stdout.strip())
    package = Path(robosuite.__file__).parent
    try:
        shutil.copytree(package, site / "robosuite", copy_function=os.link)
    except OSError:
        shutil.rmtree(site / "robosuite", ignore_errors=True)
        shutil.copytree(package, site / "robosuite")
    shared = sysconfig.get_path("purelib")
    (site / "zz_shared_site_packages.pth").write_text(f"import site; site.addsitedir({shared!r})\n")
    found = subprocess.run([str(dest / "bin" / "python"), "-c", "import robosuite; print(robosuite.__file__)"],
                           capture_output=True, text=True, check=True, env=dict(os.environ, PYTHONPATH="")).stdout
    assert Path(found.strip()).is_relative_to(site), found
    return dest / "bin" / "python"


def _artifact_hashes(manifest: dict) -> dict[str, str]:
    """sha256 of every artifact in a manifest, without the timings of the JSON ones."""
    return {path: entry.get("sha256_without_timings", entry["sha256"]) for path, entry in manifest["artifacts"].items()}


def _check_cache_entries(cache: Path) -> int:
    """Every entry is whole: each sidecar matches its file, JSON parses, HDF5 opens. Returns the count.

    Snakemake names the files of an entry ``<key>_<output name><suffix>``: a dataset entry is
    ``<key>_data.hdf5``, ``<key>_digest.sha256`` and ``<key>_row.json``; the expansion entry has
    ``<key>_salient.hdf5`` with ``<key>_salient_digest.sha256``, and so on.
    """
    files = sorted(cache.iterdir())
    assert all(p.is_file() for p in files), f"left in the cache: {[p.name for p in files if not p.is_file()]}"
    verified = set()
    for side in (p for p in files if p.name.endswith("_digest" + integrity.SUFFIX)):
        digest, name = side.read_text().split()
        stem = side.name[: -len("_digest" + integrity.SUFFIX)]
        key = side.name[:64]
        targets = ([cache / f"{stem}{Path(name).suffix}"] if stem != key else
                   [p for p in files if p.name.startswith(f"{key}_") and p.suffix == Path(name).suffix])
        assert len(targets) == 1 and targets[0].is_file(), f"{side.name}: no single file for its sidecar ({targets})"
        assert sha256_of(targets[0]) == digest, f"{targets[0].name}: does not match its sidecar"
        verified.add(targets[0])
    for path in files:
        if path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix in (".hdf5", ".h5"):
            with h5py.File(path, "r"):
                pass
        if path.suffix in (".hdf5", ".h5", ".pt"):
            assert path in verified, f"{path.name}: no sidecar"
    return len(files)


@pytest.mark.slow
def test_two_clones_with_their_own_venvs_share_a_cache_at_once_and_match_the_first_run(smoke_first_run, tmp_path):
    cache = tmp_path / "shared_cache"
    cache.mkdir()
    runs = {}
    for name in ("one", "two"):
        clone = tmp_path / f"clones_{name}" / "tsd-repro"
        clone.mkdir(parents=True)
        copy_repository(clone)
        python = _venv_with_own_robosuite(tmp_path / f"venv_{name}")
        env = dict(os.environ, SNAKEMAKE_OUTPUT_CACHE=str(cache), PYTHONPATH=str(clone / "src"),
                   PATH=f"{python.parent}{os.pathsep}{os.environ.get('PATH', '')}")
        command = [str(python), "-m", "snakemake", "-j2", "all", "--configfile", str(clone / "configs" / "smoke.yaml"),
                   "--config", f"datasets={{names: [{', '.join(CLONE_DATASETS)}]}}"]
        log = open(tmp_path / f"{name}.log", "w")
        runs[name] = (clone, subprocess.Popen(command, cwd=clone, env=env, stdout=log, stderr=subprocess.STDOUT), log)
    for name, (clone, proc, log) in runs.items():
        proc.wait()
        log.close()
        assert proc.returncode == 0, (tmp_path / f"{name}.log").read_text()[-4000:]

    entries = _check_cache_entries(cache)
    reference = _artifact_hashes(smoke_first_run["manifest"])
    first_outputs = smoke_first_run["outputs"]
    stored = {}
    for name, (clone, _, _) in runs.items():
        check_smoke_outputs(clone, CLONE_DATASETS)
        manifest = json.loads((clone / "results" / "smoke" / "manifest.json").read_text())
        assert manifest["config"] == {**smoke_first_run["manifest"]["config"],
                                      "datasets": {**smoke_first_run["manifest"]["config"]["datasets"],
                                                   "names": list(CLONE_DATASETS)}}
        artifacts = _artifact_hashes(manifest)
        per_artifact = {p: h for p, h in artifacts.items() if not _summarises_the_datasets(p)}
        assert per_artifact.items() <= reference.items(), name
        outputs = {p: h for p, h in deterministic_outputs(clone).items() if not _summarises_the_datasets(p)}
        assert outputs.items() <= first_outputs.items(), name
        res = "results/smoke/lift"
        assert {f"{res}/demos.hdf5", f"{res}/saliency.h5"} <= per_artifact.keys() & outputs.keys()
        for dataset in CLONE_DATASETS:
            assert f"{res}/eval/{dataset}/seed0.json" in per_artifact
            assert {f"{res}/datasets/{dataset}.hdf5", f"{res}/policies/{dataset}/seed0/policy.pt"} <= outputs.keys()
        stored[name] = computed((tmp_path / f"{name}.log").read_text())
    # both runs computed the demos (neither found them in the cache), so each stored an entry
    # over the other's: the race this test is about
    demos = "results/smoke/lift/demos.hdf5"
    assert demos in stored["one"] and demos in stored["two"], stored
    print(f"{entries} cache entries checked; computed: one {len(stored['one'])}, two {len(stored['two'])}, "
          f"both {len(stored['one'] & stored['two'])}")

