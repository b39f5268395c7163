"""Resumable, atomic, verified HTTP(S) downloads with the standard library only.

Guarantees of :func:`download`:

* **Atomic** -- bytes go to ``<dest>.part``; the final path only ever holds a complete,
  verified file (``os.replace`` after the checks).
* **Resumable** -- an existing ``.part`` is continued with an HTTP ``Range`` request; a server
  that ignores ``Range`` (answers ``200`` with the whole body) is detected and the transfer
  restarts from byte 0. A connection dropped mid-body is retried, resuming where it stopped.
* **Verified** -- size and sha256 of every file are written to a JSON lock file on its first
  download and checked on every later use. A file at the final path that no longer matches
  its lock entry is an :class:`IntegrityError` (file, expected and actual hash); it is never
  silently replaced -- pass ``force=True`` to download it again (the new bytes must then match
  the lock, or the lock entry must be deleted by hand to accept a changed upstream file).
* **Non-interactive, fast offline failure** -- nothing reads stdin; DNS failures, refused
  connections and connect timeouts (``connect_timeout_s``, short) are not retried and raise
  :class:`OfflineError`, which names the URL and how to switch the pipeline to its offline
  demonstration source.

Lock file layout (JSON)::

    {"version": 1,
     "files": {"<key>": {"url": "...", "size": <bytes>, "sha256": "<hex>"}}}

``<key>`` is the destination path relative to the lock file's folder (posix separators).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import http.client
import json
import logging
import os
import re
import socket
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from tqdm import tqdm

from tsdcore.integrity import sha256_of

log = logging.getLogger(__name__)

CHUNK_BYTES = 1 << 20
LOCK_FORMAT_VERSION = 1
USER_AGENT = "tsdpipe-download/1 (+python urllib)"
OFFLINE_HINT = (
    "To run without network access, use the offline scripted demonstrations: set "
    "`demos: {source: scripted}` in config.yaml (or pass "
    "`--config demos='{source: scripted}'` to snakemake)."
)
# HTTP statuses worth another try: the server or a proxy is momentarily unable to answer.
RETRYABLE_STATUS = {408, 425, 429, 500, 502, 503, 504}


class DownloadError(RuntimeError):
    """A download failed; the message names the URL (and file) and the cause."""


class OfflineError(DownloadError):
    """The server cannot be reached at all (no network, DNS failure, connection refused)."""


class IntegrityError(DownloadError):
    """A file's size or sha256 differs from what the lock file (or caller) expects."""


class _Interrupted(Exception):
    """The body stopped before its announced end; the ``.part`` file holds what arrived."""

    def __init__(self, received: int, expected: int | None, cause: str):
        super().__init__(cause)
        self.received = received
        self.expected = expected
        self.cause = cause


class _Retryable(Exception):
    """A failure (5xx, reset before the body) that another attempt may not see."""


# --------------------------------------------------------------------------------------
# Lock file
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LockEntry:
    """What a verified download looked like: source URL, size in bytes, sha256 (hex)."""

    url: str
    size: int
    sha256: str


def lock_key(dest: str | Path, lock_path: str | Path) -> str:
    """Key of ``dest`` in a lock file: its path relative to the lock's folder if inside it."""
    dest = Path(dest).resolve()
    root = Path(lock_path).resolve().parent
    try:
        return dest.relative_to(root).as_posix()
    except ValueError:
        return dest.as_posix()


@contextlib.contextmanager
def _locked(lock_path: Path) -> Iterator[None]:
    # Parallel Snakemake jobs share one lock file; serialise its read-modify-write. The flock
    # is on a sidecar because the JSON itself is replaced (new inode) on every write.
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path.with_name(lock_path.name + ".flock"), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _read_lock(lock_path: Path) -> dict:
    if not lock_path.exists():
        return {"version": LOCK_FORMAT_VERSION, "files": {}}
    try:
        content = json.loads(lock_path.read_text())
    except json.JSONDecodeError as exc:
        raise DownloadError(f"lock file {lock_path} is not valid JSON ({exc}); fix or delete it") from None
    if not isinstance(content, dict) or not isinstance(content.get("files"), dict):
        raise DownloadError(f"lock file {lock_path} has no 'files' table; fix or delete it")
    return content


def read_lock_entry(lock_path: str | Path, key: str) -> LockEntry | None:
    """The lock entry of ``key``, or None when the file was never downloaded."""
    raw = _read_lock(Path(lock_path))["files"].get(key)
    if raw is None:
        return None
    return LockEntry(url=str(raw["url"]), size=int(raw["size"]), sha256=str(raw["sha256"]))


def find_lock_entry(lock_path: str | Path, sha256: str) -> tuple[str, LockEntry] | None:
    """The ``(key, entry)`` whose hash is ``sha256`` (to find where a local file came from)."""
    lock_path = Path(lock_path)
    for key in _read_lock(lock_path)["files"]:
        entry = read_lock_entry(lock_path, key)
        if entry is not None and entry.sha256 == sha256:
            return key, entry
    return None


def write_lock_entry(lock_path: str | Path, key: str, entry: LockEntry) -> None:
    """Record (or replace) one entry; the lock file is rewritten atomically."""
    lock_path = Path(lock_path)
    with _locked(lock_path):
        content = _read_lock(lock_path)
        content["files"][key] = {"url": entry.url, "size": entry.size, "sha256": entry.sha256}
        tmp = lock_path.with_name(lock_path.name + ".tmp")
        tmp.write_text(json.dumps(content, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, lock_path)


# --------------------------------------------------------------------------------------
# Hashing and verification
# --------------------------------------------------------------------------------------


def verify_file(path: str | Path, entry: LockEntry, *, lock_path: str | Path | None = None) -> None:
    """Raise :class:`IntegrityError` unless ``path`` has the size and sha256 of ``entry``."""
    path = Path(path)
    where = f" (lock file {lock_path})" if lock_path else ""
    size = path.stat().st_size
    if size != entry.size:
        raise IntegrityError(
            f"{path}: size {size} bytes differs from the {entry.size} bytes recorded{where} for "
            f"{entry.url}; the file is corrupted or was modified. Delete it or pass force=True to "
            "download it again."
        )
    actual = sha256_of(path)
    if actual != entry.sha256:
        raise IntegrityError(
            f"{path}: sha256 mismatch{where}: expected {entry.sha256}, actual {actual} (source "
            f"{entry.url}); the file is corrupted or was modified. Delete it or pass force=True "
            "to download it again."
        )


# --------------------------------------------------------------------------------------
# HTTP with separate connect and read timeouts
# --------------------------------------------------------------------------------------


def _with_read_timeout(base: type, read_timeout_s: float) -> type:
    """A connection class that connects under the request timeout, then reads under another.

    The connect timeout is short so that an unreachable host fails fast; reads may stall
    longer on a slow link without being mistaken for "offline".
    """

    class Connection(base):  # type: ignore[misc, valid-type]
        def connect(self) -> None:
            super().connect()
            self.sock.settimeout(read_timeout_s)

    return Connection


class _HTTPHandler(urllib.request.HTTPHandler):
    def __init__(self, read_timeout_s: float):
        super().__init__()
        self._connection = _with_read_timeout(http.client.HTTPConnection, read_timeout_s)

    def http_open(self, req):
        return self.do_open(self._connection, req)


class _HTTPSHandler(urllib.request.HTTPSHandler):
    def __init__(self, read_timeout_s: float):
        super().__init__()
        self._connection = _with_read_timeout(http.client.HTTPSConnection, read_timeout_s)

    def https_open(self, req):
        return self.do_open(self._connection, req, context=getattr(self, "_context", None))


def _is_offline(reason: object) -> bool:
    """True for failures that mean "cannot reach the host" (not worth retrying)."""
    if isinstance(reason, (socket.gaierror, ConnectionRefusedError, socket.timeout, TimeoutError)):
        return True
    return isinstance(reason, OSError) and reason.errno in (
        errno.ENETUNREACH,
        errno.EHOSTUNREACH,
        errno.ENETDOWN,
        errno.EADDRNOTAVAIL,
    )


def _open(url: str, offset: int, connect_timeout_s: float, read_timeout_s: float):
    """Send the GET (with ``Range`` from ``offset``); the response, or a classified error."""
    headers = {"User-Agent": USER_AGENT, "Accept-Encoding": "identity"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
    opener = urllib.request.build_opener(_HTTPHandler(read_timeout_s), _HTTPSHandler(read_timeout_s))
    try:
        return opener.open(urllib.request.Request(url, headers=headers), timeout=connect_timeout_s)
    except urllib.error.HTTPError as exc:
        exc.close()
        if exc.code == 416 and offset:
            raise  # the caller restarts from byte 0
        if exc.code in RETRYABLE_STATUS:
            raise _Retryable(f"HTTP {exc.code} {exc.reason}") from None
        hint = " (not found: check the URL, task and dataset version)" if exc.code == 404 else ""
        raise DownloadError(f"download of {url} failed: HTTP {exc.code} {exc.reason}{hint}") from None
    except urllib.error.URLError as exc:
        if _is_offline(exc.reason):
            raise OfflineError(f"cannot reach {url}: {exc.reason}. {OFFLINE_HINT}") from None
        raise _Retryable(str(exc.reason)) from None
    except (http.client.HTTPException, ConnectionError, socket.timeout) as exc:
        # The server accepted the connection but dropped or garbled the status line.
        raise _Retryable(f"{type(exc).__name__}: {exc}") from None


_CONTENT_RANGE = re.compile(r"bytes (\d+)-(\d+)/(\d+|\*)")


def _body_span(response, offset: int) -> tuple[int, int | None]:
    """``(start, total)`` of the body: where its first byte goes and the full file size."""
    length = response.headers.get("Content-Length")
    length = int(length) if length is not None and length.isdigit() else None
    if response.status == 206:
        match = _CONTENT_RANGE.match(response.headers.get("Content-Range", ""))
        if match is None or int(match.group(1)) != offset:
            raise _Retryable(f"unexpected Content-Range {response.headers.get('Content-Range')!r}")
        total = None if match.group(3) == "*" else int(match.group(3))
        return offset, total if total is not None else (offset + length if length is not None else None)
    # 200: the whole file, whether or not we asked for a range (servers may ignore Range).
    return 0, length


def _transfer(url: str, part: Path, *, connect_timeout_s: float, read_timeout_s: float, progress: bool | None) -> int:
    """One GET into ``part`` (continuing it when possible); the file size on success."""
    offset = part.stat().st_size if part.exists() else 0
    try:
        response = _open(url, offset, connect_timeout_s, read_timeout_s)
    except urllib.error.HTTPError:  # 416: our .part is at or past the end; start again
        part.unlink()
        offset = 0
        response = _open(url, 0, connect_timeout_s, read_timeout_s)
    with response:
        start, total = _body_span(response, offset)
        if start != offset:
            log.info("%s ignored the Range request; restarting from byte 0", url)
        received = start
        with open(part, "r+b" if part.exists() else "wb") as out, tqdm(
            total=total, initial=start, unit="B", unit_scale=True, unit_divisor=1024,
            desc=part.name.removesuffix(".part"), disable=None if progress is None else not progress,
        ) as bar:
            out.seek(start)
            out.truncate()
            while True:
                try:
                    # read1: at most one socket read, so bytes that arrived before a drop or a
                    # stall are written (and resumed from), not lost in a half-filled buffer.
                    chunk = response.read1(CHUNK_BYTES)
                except (http.client.HTTPException, OSError) as exc:  # reset, timeout, TLS
                    raise _Interrupted(received, total, f"{type(exc).__name__}: {exc}") from None
                if not chunk:
                    break
                out.write(chunk)  # outside the try: a full disk is not a network hiccup
                received += len(chunk)
                bar.update(len(chunk))
    if total is not None and received < total:
        raise _Interrupted(received, total, "connection closed before Content-Length was reached")
    if total is not None and received > total:
        raise DownloadError(f"download of {url}: received {received} bytes, more than the {total} announced")
    return received


def _fetch_part(url: str, part: Path, *, retries: int, retry_wait_s: float, **transfer) -> int:
    """Fill ``part`` with the whole body, resuming after interruptions; its size in bytes."""
    failures: list[str] = []
    for attempt in range(retries + 1):
        if attempt:
            time.sleep(retry_wait_s * attempt)
        try:
            return _transfer(url, part, **transfer)
        except _Interrupted as exc:
            expected = "unknown" if exc.expected is None else str(exc.expected)
            failures.append(f"received {exc.received} of {expected} bytes ({exc.cause})")
            log.warning("download of %s interrupted, %s; resuming", url, failures[-1])
        except _Retryable as exc:
            failures.append(str(exc))
            log.warning("download of %s failed (%s); retrying", url, exc)
    raise DownloadError(
        f"download of {url} failed after {retries + 1} attempts; last: {failures[-1]}. The body was "
        f"truncated or the connection kept failing; the partial data is kept in {part} and the "
        "next run resumes it."
    )


# --------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------


def download(
    url: str,
    dest: str | Path,
    *,
    lock_path: str | Path,
    force: bool = False,
    connect_timeout_s: float = 5.0,
    read_timeout_s: float = 60.0,
    retries: int = 3,
    retry_wait_s: float = 1.0,
    progress: bool | None = None,
) -> Path:
    """Download ``url`` to ``dest`` once, verify it against the lock file on every call.

    Parameters
    ----------
    url : http(s) source.
    dest : final path; it only ever holds a complete file that matches the lock.
    lock_path : JSON lock file recording url, size and sha256 of each download.
    force : download again even if ``dest`` exists (e.g. after an :class:`IntegrityError`);
        the new bytes must still match an existing lock entry.
    connect_timeout_s : seconds to establish the connection (short: fail fast offline).
    read_timeout_s : seconds a read may stall before the transfer counts as interrupted.
    retries : further attempts after an interrupted transfer or a 5xx answer; each resumes.
    retry_wait_s : back-off, seconds times the attempt number.
    progress : tqdm bar on stderr; None shows it only on a terminal.

    Returns
    -------
    Path of the verified file.

    Raises
    ------
    OfflineError : the host cannot be reached (message says how to work offline).
    IntegrityError : size or sha256 differs from the lock entry.
    DownloadError : HTTP errors (404, ...), bodies still truncated after ``retries``.
    """
    dest, lock_path = Path(dest), Path(lock_path)
    key = lock_key(dest, lock_path)
    entry = read_lock_entry(lock_path, key)
    if dest.exists() and not force:
        if entry is not None:
            verify_file(dest, entry, lock_path=lock_path)
        else:
            # Placed by hand (or downloaded before locking existed): adopt what is there.
            log.info("%s exists without a lock entry; recording its hash in %s", dest, lock_path)
            write_lock_entry(lock_path, key, LockEntry(url, dest.stat().st_size, sha256_of(dest)))
        return dest

    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    if entry is not None and part.exists() and part.stat().st_size > entry.size:
        part.unlink()  # longer than the locked file: cannot be a prefix of it
    size = _fetch_part(
        url, part, retries=retries, retry_wait_s=retry_wait_s,
        connect_timeout_s=connect_timeout_s, read_timeout_s=read_timeout_s, progress=progress,
    )
    actual = sha256_of(part)
    if entry is not None and (actual != entry.sha256 or size != entry.size):
        part.unlink()  # corrupted: resuming from these bytes would only repeat the error
        raise IntegrityError(
            f"download of {url} to {dest} is corrupted: sha256 expected {entry.sha256} "
            f"({entry.size} bytes, lock file {lock_path}), actual {actual} ({size} bytes). If the "
            f"upstream file changed on purpose, delete its entry {key!r} from the lock file."
        )
    os.replace(part, dest)
    if entry is None:
        write_lock_entry(lock_path, key, LockEntry(url, size, actual))
    return dest
