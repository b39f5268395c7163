"""What every stage CLI shares: clean error exits and small JSON writes."""

from __future__ import annotations

import errno
import json
import os
import re
import sys
from pathlib import Path
from typing import Callable, Sequence

# Errors that describe bad input or environment. They end a CLI with a one-line message naming
# the problem instead of a traceback from deep inside a library.
USER_ERRORS = (ValueError, KeyError, FileNotFoundError, PermissionError, RuntimeError, OSError)


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)``; turn a user error into ``error: <message>`` on stderr and exit code 2."""
    try:
        return int(main(argv) or 0)
    except USER_ERRORS as err:
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        if isinstance(err, OSError) and err.errno in _DISK_ERRORS:
            message = f"{_DISK_ERRORS[err.errno]} while writing {_written_file(err)}: {_DISK_HINT}"
        print(f"error: {message}", file=sys.stderr)
        return 2


_DISK_ERRORS = {errno.ENOSPC: "no space left on device", errno.EROFS: "read-only file system",
                errno.EDQUOT: "disk quota exceeded"}
_DISK_HINT = "free space or set results_dir (and SNAKEMAKE_OUTPUT_CACHE) to a writable disk with room"


def _written_file(err: OSError) -> str:
    """The file an OSError was about: its ``filename``, or the one HDF5 names in its message."""
    if err.filename:
        return str(err.filename)
    match = re.search(r"filename = '([^']+)'", str(err))
    return match.group(1) if match else "a file"


def parse_key_values(items: Sequence[str], option: str = "--set") -> dict[str, str]:
    """``["lr=3e-4", "seed=1"]`` -> ``{"lr": "3e-4", "seed": "1"}``; a malformed item is named."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{option} expects key=value, got {item!r}")
        out[key.strip()] = value.strip()
    return out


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
    tmp.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
