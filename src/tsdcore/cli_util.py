"""What every stage CLI shares: clean error exits and small JSON writes."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import sys
import threading
from pathlib import Path
from typing import Callable, Sequence

# Errors that describe bad input or environment. They end a CLI with a one-line message naming
# the problem instead of a traceback from deep inside a library.
USER_ERRORS = (ValueError, KeyError, FileNotFoundError, PermissionError, RuntimeError, OSError)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwind (temporary files are removed on the way) and exit."""


def _interrupt(signum, frame) -> None:
    # Only the first signal unwinds; later ones (Ctrl-C to the whole process group plus the
    # workflow's SIGTERM to each job) must not cut short the cleanup that the first one started.
    for sig in _STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise Interrupted(signal.Signals(signum).name)


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)``; turn a user error into ``error: <message>`` on stderr and exit code 2.

    SIGINT (Ctrl-C) and SIGTERM (a scheduler, or the workflow stopping its jobs) unwind the
    stage like an error, so that no temporary file stays behind: ``error: interrupted by
    SIGTERM`` and exit code 128 + the signal number.
    """
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.getsignal(sig) for sig in _STOP_SIGNALS} if in_main_thread else {}
    for sig in previous:
        signal.signal(sig, _interrupt)
    try:
        return int(main(argv) or 0)
    except Interrupted as err:
        name = err.args[0]
        print(f"error: interrupted by {name}", file=sys.stderr)
        return 128 + signal.Signals[name].value
    except USER_ERRORS as err:
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        if isinstance(err, OSError) and err.errno in _DISK_ERRORS:
            message = f"{_DISK_ERRORS[err.errno]} while writing {_written_file(err)}: {_DISK_HINT}"
        print(f"error: {message}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


_DISK_ERRORS = {errno.ENOSPC: "no space left on device", errno.EROFS: "read-only file system",
                errno.EDQUOT: "disk quota exceeded"}
_DISK_HINT = "free space or set results_dir (and SNAKEMAKE_OUTPUT_CACHE) to a writable disk with room"


def _written_file(err: OSError) -> str:
    """The file an OSError was about: its ``filename``, or the one HDF5 names in its message."""
    if err.filename:
        return str(err.filename)
    match = re.search(r"filename = '([^']+)'", str(err))
    return match.group(1) if match else "a file"


def dispatch(parser, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` with a parser whose verbs set ``run``, and run the chosen verb."""
    args = parser.parse_args(argv)
    args.run(args)
    return 0


def read_json(path: str | Path):
    """A JSON file's content; a missing or malformed file is an error naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None


def write_json(path: str | Path, payload: dict) -> None:
    """Write JSON atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    finally:  # also when interrupted: no temporary file stays behind
        tmp.unlink(missing_ok=True)
