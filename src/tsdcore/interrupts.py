"""Ending a run, with every process it started, on Ctrl-C or SIGTERM.

Snakemake 9.27 does not stop the jobs it runs locally when it is interrupted: on SIGINT it waits
for them to finish, on SIGTERM it "will exit after finishing currently running jobs", and when
a second signal ends Snakemake itself, the jobs (a training, an evaluation and its worker
processes) run on as orphans. Two pieces close that gap:

- :func:`stop_jobs_on_interrupt`, called by the workflow when it starts (``onstart``), wraps
  Snakemake's own handlers of SIGINT and SIGTERM: each signal first sends SIGTERM to every
  process the run has started (jobs, their shells, their workers), then lets Snakemake handle
  it as usual (it sees the jobs fail, removes their outputs and exits). Processes still alive
  ``grace_s`` seconds later get SIGKILL. Snakemake starts jobs from worker threads, so a job
  it had just handed over can start after the signal; from the first signal on, a watcher
  thread therefore stops every new process of the run as soon as it appears. A repeated
  Ctrl-C is not passed on: Snakemake is already shutting down, and a second
  KeyboardInterrupt would cut its cleanup short. Snakemake's SIGTERM handler is run in a thread
  of its own: it takes the scheduler's non-reentrant lock, and run inside the signal handler it
  hangs Snakemake for good whenever SIGTERM arrives while the main thread holds that lock.
- :func:`die_with_parent`, run at the start of a worker process, makes the kernel end the
  worker when the process that started it ends, however it ends (even by SIGKILL).

The stage CLIs turn SIGTERM and SIGINT into an exception (:func:`tsdcore.cli_util.run_cli`),
so a stopped job removes its temporary files; every output is written to a temporary name and
renamed when complete, so none is left half-written.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

GRACE_S = 5.0
WATCH_POLL_S = 0.1
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def stop_jobs_on_interrupt(grace_s: float = GRACE_S, poll_s: float = WATCH_POLL_S) -> None:
    """Make SIGINT and SIGTERM to this process end all its descendants first (main thread only).

    Parameters
    ----------
    grace_s : seconds a signalled process has to exit after SIGTERM before it gets SIGKILL.
    poll_s : seconds between two looks for processes started after the first signal.
    """
    import psutil

    me = psutil.Process()
    signalled: set[int] = set()
    seen: set[int] = set()
    lock = threading.RLock()  # a second signal may arrive while the main thread holds it
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def kill_survivors(procs: list) -> None:
        _, alive = psutil.wait_procs(procs, timeout=grace_s)
        for proc in alive:
            _send(proc, signal.SIGKILL)

    def stop_new() -> int:
        with lock:
            try:
                new = [p for p in me.children(recursive=True) if p.pid not in signalled]
            except psutil.Error:
                new = []
            for proc in new:
                _send(proc, signal.SIGTERM)
                signalled.add(proc.pid)
        if new:
            # not a daemon: Snakemake may exit first, and the survivors must still be ended
            threading.Thread(target=kill_survivors, args=(new,), name="stop-jobs", daemon=False).start()
        return len(new)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            try:
                stop_new()
            except RuntimeError:  # no new thread at interpreter shutdown: the run is ending
                return

    def handler(signum, frame):
        repeated = signum in seen
        if not seen:
            threading.Thread(target=watch, name="stop-new-jobs", daemon=True).start()
        seen.add(signum)
        stopped = stop_new()
        print(f"{signal.Signals(signum).name}: stopping {stopped} processes of this run, and any it "
              f"starts from now on (SIGKILL for any left after {grace_s:g} s)", file=sys.stderr, flush=True)
        handle = previous[signum]
        if repeated and signum == signal.SIGINT:
            return  # Snakemake is already shutting down: a second KeyboardInterrupt would cut it short
        if handle is signal.default_int_handler:
            handle(signum, frame)  # raises KeyboardInterrupt, which must happen here, in the main thread
        elif callable(handle):
            # Snakemake's SIGTERM handler takes its scheduler's lock (a threading.Lock): called here it
            # deadlocks whenever the signal lands while the main thread holds that lock. A thread of
            # its own waits for the lock instead.
            threading.Thread(target=handle, args=(signum, frame), name=f"{signal.Signals(signum).name}-handler",
                             daemon=True).start()
        elif handle == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    for sig in previous:
        signal.signal(sig, handler)


def _send(proc, sig: int) -> None:
    import psutil

    try:
        proc.send_signal(sig)  # psutil checks the pid still names the same process
    except psutil.Error:
        pass


def die_with_parent(parent_pid: int) -> None:
    """End this process with SIGKILL when its parent ends (Linux; elsewhere nothing is done).

    ``parent_pid`` is the parent's pid as the parent saw it: if the parent has already gone
    before this call, the process exits at once.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent_pid:
        os._exit(1)
