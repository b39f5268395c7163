"""One live pipeline run per working directory, and no manual ``--unlock`` after a crash.

Snakemake locks a working directory with plain files under ``.snakemake/locks``. A run killed
with SIGKILL (or a power loss) leaves them behind, and the next run refuses to start until
someone runs ``snakemake --unlock``. The Snakefile therefore also takes a kernel lock
(``flock``) on ``.snakemake/tsd-pipeline.lock`` for the lifetime of the main Snakemake process:
the kernel drops it when the process dies, however it dies. A run that gets the kernel lock
knows that no other run of this pipeline is alive in the directory, so any Snakemake lock files
present are stale and it removes them. A run that does not get it stops with a clear error.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

LOCK_NAME = "tsd-pipeline.lock"

_held: list[int] = []  # file descriptors kept open (and locked) until the process exits


class ConcurrentRunError(RuntimeError):
    """Another live run of the pipeline holds the working directory."""


def claim(workdir: str | Path, *, remove_stale: bool = True) -> list[Path]:
    """Take the working directory's kernel lock; return the stale Snakemake lock files removed.

    ConcurrentRunError if another live process holds the lock (its pid is named).
    """
    meta = Path(workdir) / ".snakemake"
    meta.mkdir(parents=True, exist_ok=True)
    fd = os.open(meta / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise ConcurrentRunError(
            f"another run of this pipeline (pid {holder}) is active in {Path(workdir).resolve()}; "
            "wait for it to finish, or run in another directory") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _held.append(fd)
    removed = []
    if remove_stale:
        for stale in sorted((meta / "locks").glob("*.lock")):
            stale.unlink()
            removed.append(stale)
    return removed
