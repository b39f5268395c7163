"""Ctrl-C (once or twice) and SIGTERM to a real Snakemake run end every process of the run.

The run is signalled while a training and an evaluation with two spawned workers are both
running. Each case starts from the same state (tests/conftest.py ``half_trained``: the smoke
configuration with longer trainings and two evaluation workers, one of its two policies
already trained), so its first jobs are that policy's evaluation and the other training, at
once. After the signal every job process of the run is gone within 10 s, Snakemake itself
within 60 s, and nothing is half-written; after the two-signal cases the next run completes,
with outputs bit-identical to an uninterrupted run from the same state.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from helpers import copy_cache, deterministic_outputs, run_snakemake, snakemake_command, snakemake_env

# (case, whom the signals go to, the signals): Ctrl-C in a terminal signals the whole process
# group; a scheduler or `kill` signals Snakemake alone.
CASES = [("Ctrl-C", "group", [signal.SIGINT]),
         ("Ctrl-C twice", "group", [signal.SIGINT, signal.SIGINT]),
         ("SIGTERM (a scheduler)", "snakemake", [signal.SIGTERM]),
         ("SIGINT, then SIGTERM", "snakemake", [signal.SIGINT, signal.SIGTERM])]
# The rerun is checked after the two-signal cases: the second signal cuts Snakemake's own
# clean-up short, so they leave the most to take over.
RERUN_CASES = {"Ctrl-C twice", "SIGINT, then SIGTERM"}
# Seconds after the first signal by which every job process must have ended (a training of
# helpers.LONG_TRAININGS left running would take longer to finish by itself), and Snakemake's own.
JOBS_END_S = 10
SNAKEMAKE_END_S = 60


def _alive(proc: psutil.Process) -> bool:
    try:
        return proc.is_running() and proc.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def _processes_in(work: Path) -> list[psutil.Process]:
    """Every live process working in ``work`` (Snakemake, the jobs' shells, the jobs, their workers)."""
    found = []
    for proc in psutil.process_iter(["cwd"]):
        try:
            if proc.info["cwd"] and Path(proc.info["cwd"]).is_relative_to(work) and _alive(proc):
                found.append(proc)
        except (psutil.Error, ValueError):
            continue
    return found


def _cmdline(proc: psutil.Process) -> str:
    """The process's command line, "" if it has ended."""
    try:
        return " ".join(proc.cmdline())
    except psutil.Error:
        return ""


def _training_and_evaluation_with_workers(procs: list[psutil.Process]) -> bool:
    lines = {p.pid: _cmdline(p) for p in procs}
    training = any("-m policy.train_cli" in c for c in lines.values())
    evaluations = [p for p in procs if "-m policy.evaluate_cli" in lines[p.pid] and not lines[p.pid].startswith("/bin/")]
    try:  # the pool's workers (not its resource tracker)
        with_workers = any(sum("spawn_main" in _cmdline(c) for c in p.children()) >= 2 for p in evaluations)
    except psutil.Error:
        with_workers = False
    return training and with_workers


def _describe(pids: list[int]) -> list[str]:
    """``pid: command line`` of each process, for a failure message."""
    described = []
    for pid in pids:
        try:
            line = _cmdline(psutil.Process(pid))
        except psutil.Error:  # ended before it could be looked up
            line = ""
        described.append(f"{pid}: {line[:200] or '(ended)'}")
    return described


def _interrupt(case: str, target: str, signals: list, command: list[str], work: Path, cache: Path, log: Path):
    """Start the run, signal it once a training and an evaluation overlap, check every process ends."""
    with open(log, "w") as out:
        run = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=snakemake_env(cache),
                               start_new_session=True)
    deadline = time.monotonic() + 600
    try:
        while not _training_and_evaluation_with_workers(_processes_in(work)):
            assert run.poll() is None, f"{case}: the run ended before a training and an evaluation overlapped"
            assert time.monotonic() < deadline, f"{case}: no overlap of training and evaluation in 10 min"
            time.sleep(0.2)
        snakemake = psutil.Process(run.pid)
        tree = [snakemake, *snakemake.children(recursive=True)]
        signalled = time.monotonic()
        for i, sig in enumerate(signals):
            if i:
                time.sleep(0.5)
            os.killpg(run.pid, sig) if target == "group" else os.kill(run.pid, sig)

        def jobs_left():  # what Snakemake had started, and anything else working in the run's folder
            return sorted(({p.pid for p in tree if _alive(p)} | {p.pid for p in _processes_in(work)}) - {run.pid})

        while jobs_left() and time.monotonic() - signalled < JOBS_END_S:
            time.sleep(0.1)
        assert jobs_left() == [], (f"{case}: processes of the run left {JOBS_END_S} s after the signal: "
                                   f"{_describe(jobs_left())}\n{log.read_text()[-3000:]}")
        jobs_ended = time.monotonic() - signalled
        # Snakemake itself may take longer on a loaded machine (its clean-up, its timer threads)
        try:
            returncode = run.wait(timeout=SNAKEMAKE_END_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{case}: Snakemake still running {SNAKEMAKE_END_S} s after the signal "
                                 f"(its jobs had ended)\n{log.read_text()[-3000:]}") from None
        print(f"{case}: every job of the run ended {jobs_ended:.1f} s after the first signal, Snakemake "
              f"{time.monotonic() - signalled:.1f} s")
        assert returncode != 0
        outlived = [p.pid for p in _processes_in(work)]
        assert outlived == [], f"{case}: {_describe(outlived)} outlived Snakemake"
    finally:
        for proc in _processes_in(work):
            try:
                proc.kill()
            except psutil.Error:
                pass
        run.wait()


@pytest.mark.slow
@pytest.mark.parametrize(("case", "target", "signals"), CASES, ids=[case for case, _, _ in CASES])
def test_an_interrupt_ends_every_process_of_the_run_and_the_rerun_completes(
        half_trained, tmp_path, case, target, signals):
    work, cache = tmp_path / "work", copy_cache(half_trained["start_cache"], tmp_path / "cache")
    work.mkdir()
    configs = half_trained["configs"]
    _interrupt(case, target, signals, snakemake_command(work, "all", *configs), work, cache,
               tmp_path / "interrupted.log")
    # nothing half-written: no temporary file, every artifact matches its sidecar
    assert not list((work / "results").rglob("*.tmp"))
    check = subprocess.run([sys.executable, "-m", "tsdcore.integrity", "check", str(work / "results")],
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    if case not in RERUN_CASES:
        return
    # the next run takes over and gives what the uninterrupted run gave
    run_snakemake(work, "all", *configs, cache_dir=cache)
    assert deterministic_outputs(work) == half_trained["outputs"]


# --- the pieces, with real processes (fast) ------------------------------------------------------

def _python(code: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, **kwargs)


def test_sigterm_to_a_stage_cli_unwinds_it_and_removes_its_temporary_file(tmp_path):
    script = tmp_path / "stage.py"
    script.write_text(
        "import sys, time\n"
        "from pathlib import Path\n"
        "from tsdcore.cli_util import run_cli\n"
        "def main(argv):\n"
        "    tmp = Path(sys.argv[1])\n"
        "    tmp.write_text('partial')\n"
        "    try:\n"
        "        print('writing', flush=True)\n"
        "        time.sleep(60)\n"
        "    finally:\n"
        "        tmp.unlink()\n"
        "sys.exit(run_cli(main))\n")
    stage = subprocess.Popen([sys.executable, str(script), str(tmp_path / "out.tmp")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert stage.stdout.readline().strip() == "writing"
    stage.send_signal(signal.SIGTERM)
    _, err = stage.communicate(timeout=10)
    assert stage.returncode == 128 + signal.SIGTERM
    assert "error: interrupted by SIGTERM" in err and "Traceback" not in err
    assert not (tmp_path / "out.tmp").exists()


def test_a_worker_that_called_die_with_parent_ends_when_its_parent_is_killed():
    parent = _python(
        "import subprocess, sys, time\n"
        "child = subprocess.Popen([sys.executable, '-c', 'import os, sys, time; "
        "from tsdcore.interrupts import die_with_parent; die_with_parent(int(sys.argv[1])); "
        "print(os.getpid(), flush=True); time.sleep(60)', str(__import__('os').getpid())], stdout=sys.stdout)\n"
        "time.sleep(60)\n")
    worker = psutil.Process(int(parent.stdout.readline()))
    parent.kill()
    parent.wait()
    worker.wait(timeout=5)  # psutil.TimeoutExpired if the worker outlived its parent
    assert not worker.is_running()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_stop_jobs_on_interrupt_ends_every_descendant_then_hands_the_signal_on(sig):
    # like Snakemake: a main process whose jobs are shells running a program with workers
    main = _python(
        "import signal, subprocess\n"
        "from tsdcore.interrupts import stop_jobs_on_interrupt\n"
        "signal.signal(signal.SIGTERM, lambda *a: print('handed on', flush=True))\n"
        # Python's own Ctrl-C handler, also where this test runs in the background (SIGINT ignored)
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "stop_jobs_on_interrupt(grace_s=2)\n"
        "job = subprocess.Popen(['/bin/bash', '-c', 'sleep 60 & sleep 60 & trap \"\" TERM; while :; do sleep 0.2; done'])\n"
        "print(job.pid, flush=True)\n"
        "try:\n"
        "    job.wait()\n"
        "except KeyboardInterrupt:\n"
        "    print('handed on', flush=True)\n"
        "print('job ended', job.wait(), flush=True)\n")
    job = psutil.Process(int(main.stdout.readline()))
    deadline = time.monotonic() + 10
    while len(job.children()) < 2:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    tree = [job, *job.children()]
    main.send_signal(sig)
    assert main.stdout.readline().strip() == "handed on"
    # the sleeps end at once; the shell ignores SIGTERM and ends by SIGKILL after the grace period
    gone, alive = psutil.wait_procs(tree, timeout=8)
    assert alive == []
    assert main.stdout.readline().split() == ["job", "ended", str(-signal.SIGKILL)]
    main.wait(timeout=5)


def test_a_sigterm_handler_that_takes_a_lock_held_by_the_main_thread_does_not_hang_it():
    # Snakemake's SIGTERM handler takes its scheduler's threading.Lock, which the main thread holds
    # while it selects jobs; run inside the signal handler, it would wait for itself forever
    main = _python(
        "import signal, threading, time\n"
        "from tsdcore.interrupts import stop_jobs_on_interrupt\n"
        "lock, handled = threading.Lock(), threading.Event()\n"
        "def scheduler_handler(*args):\n"
        "    with lock:\n"
        "        handled.set()\n"
        "signal.signal(signal.SIGTERM, scheduler_handler)\n"
        "stop_jobs_on_interrupt(grace_s=1)\n"
        "with lock:\n"
        "    print('holding the lock', flush=True)\n"
        "    time.sleep(1)  # SIGTERM lands here\n"
        "print('released', flush=True)\n"
        "print('handed on' if handled.wait(5) else 'not handed on', flush=True)\n")
    assert main.stdout.readline().strip() == "holding the lock"
    main.send_signal(signal.SIGTERM)
    out, _ = main.communicate(timeout=10)  # subprocess.TimeoutExpired: the handler deadlocked
    assert out.split("\n")[:2] == ["released", "handed on"]


def test_a_job_started_after_the_signal_is_stopped_too():
    # Snakemake hands jobs to worker threads, so one can start just after the signal was handled
    main = _python(
        "import signal, subprocess, time\n"
        "from tsdcore.interrupts import stop_jobs_on_interrupt\n"
        "signalled = []\n"
        "signal.signal(signal.SIGTERM, lambda *a: signalled.append(True))\n"
        "stop_jobs_on_interrupt(grace_s=2)\n"
        "print('ready', flush=True)\n"
        "while not signalled:\n"
        "    time.sleep(0.05)\n"
        "started = time.monotonic()\n"
        "late = subprocess.Popen(['sleep', '60'])\n"
        "late.wait()\n"
        "print(time.monotonic() - started, flush=True)\n")
    assert main.stdout.readline().strip() == "ready"
    main.send_signal(signal.SIGTERM)
    # (a signal that lands between fork and exec can end it with status 0, so only its life counts)
    out, _ = main.communicate(timeout=10)  # subprocess.TimeoutExpired if the late job ran on
    assert float(out) < 5
