"""Fault injection with real Snakemake runs: SIGKILL mid-run, a second live run, a read-only or
full results folder. (A corrupted cache entry: tests/workflow/test_pipeline_cache.py; training killed
with SIGKILL: tests/policy/test_train.py.)"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from helpers import LONG_TRAINING_DATASETS, SMOKE_CONFIG, check_smoke_outputs, copy_cache, deterministic_outputs
from helpers import run_snakemake, snakemake_command, snakemake_env


@pytest.mark.slow
def test_pipeline_killed_mid_training_completes_on_rerun_with_identical_results(half_trained, tmp_path):
    """SIGKILL to Snakemake and every job, during a training; a plain rerun completes.

    The run starts where the interrupt tests start (tests/conftest.py ``half_trained``: an
    evaluation with two workers and the other training at once). The rerun needs no --unlock,
    resumes the killed training from its checkpoint, consumes no partial file, and ends
    bit-identical to an uninterrupted run from the same state: masks, datasets, policies, frame
    and success tables.
    (Runs from scratch in other folders and caches matching the first smoke run:
    tests/workflow/test_clones.py.)
    """
    work, cache = tmp_path / "work", copy_cache(half_trained["start_cache"], tmp_path / "cache")
    work.mkdir()
    configs = half_trained["configs"]
    run = subprocess.Popen(snakemake_command(work, "all", *configs), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, env=snakemake_env(cache), start_new_session=True)
    policies = work / "results" / "smoke" / "lift" / "policies"
    deadline = time.monotonic() + 900
    try:
        while not list(policies.glob("*/seed0/checkpoint.pt")):
            assert run.poll() is None, "the run ended before its first training checkpoint"
            assert time.monotonic() < deadline, "no training checkpoint within 15 minutes"
            time.sleep(0.1)
    finally:
        os.killpg(run.pid, signal.SIGKILL)
        run.wait()
    interrupted = {p.parent.parent.name for p in policies.glob("*/seed0/checkpoint.pt")}
    assert not all((policies / n / "seed0" / "train.json").exists() for n in interrupted)
    assert list((work / ".snakemake" / "locks").glob("*.lock")), "the kill left no lock: not a real test"

    rerun = run_snakemake(work, "all", *configs, cache_dir=cache)
    assert "removed a stale lock left by a killed run" in rerun.stderr
    logs = [(work / "results" / "smoke" / "logs" / "lift" / f"train_{n}_seed0.log").read_text()
            for n in interrupted]
    assert any("resuming from step" in log for log in logs), logs
    check_smoke_outputs(work, LONG_TRAINING_DATASETS)
    assert not list((work / "results").rglob("*.tmp")), "a partial file was left behind"
    assert deterministic_outputs(work) == half_trained["outputs"]


def test_a_second_live_run_in_the_same_folder_is_refused(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from tsdpipe.workflow import runlock; runlock.claim(sys.argv[1]);"
         " print('held', flush=True); time.sleep(60)", str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        proc = run_snakemake(tmp_path, "-j1", "all", "--configfile", str(SMOKE_CONFIG), check=False)
        assert proc.returncode != 0
        assert f"another run of this pipeline (pid {holder.pid}) is active" in proc.stdout + proc.stderr
        # a dry run only reads: it may look while a run is active
        assert run_snakemake(tmp_path, "-n", "all", "--configfile", str(SMOKE_CONFIG)).returncode == 0
    finally:
        holder.kill()
        holder.wait()
    assert not (tmp_path / "results").exists()


@contextmanager
def _tmpfs(path: Path, size: str, read_only: bool = False):
    """A real small (or read-only) file system at ``path``; skips where mounting is not allowed."""
    path.mkdir()
    options = f"size={size}" + (",ro" if read_only else "")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.decode().strip()}); needs root")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=True)


def test_read_only_results_folder_stops_before_any_job(tmp_path):
    with _tmpfs(tmp_path / "ro", "1m", read_only=True) as ro:
        proc = run_snakemake(tmp_path, "-j1", "all", "--configfile", str(SMOKE_CONFIG),
                             "--config", f"results_dir={ro}/results", check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert f"results_dir: cannot write to '{ro}/results' (Read-only file system)" in out
    assert "--config results_dir=<folder>" in out and "Traceback" not in out


@pytest.mark.slow
def test_full_results_folder_fails_the_job_clearly_and_leaves_no_partial_file(tmp_path):
    with _tmpfs(tmp_path / "small", "200k") as small:
        proc = run_snakemake(tmp_path, "-j1", "all", "--configfile", str(SMOKE_CONFIG),
                             "--config", f"results_dir={small}/results", check=False)
        left = sorted(p.name for p in (small / "results").rglob("*") if p.is_file())
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Error in rule demos" in out
    assert "error: no space left on device while writing" in out and "demos.hdf5" in out
    assert "free space or set results_dir" in out
    # the job's log survives; no demo file, whole or partial
    assert left == ["demos.log"], left
