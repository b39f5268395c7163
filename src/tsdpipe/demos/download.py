"""Verified downloads: Hugging Face Hub files with ``huggingface_hub``, other files over HTTP(S).

:func:`hub_download` fetches one file of a Hub repo at a given revision with
``huggingface_hub.hf_hub_download``; :func:`download` fetches a plain URL with huggingface_hub's
HTTP client (``http_get``). Both keep these guarantees on top:

* **Verified** -- size and sha256 of every file are written to a JSON lock file on its first
  download and checked on every later use. A file at the final path that no longer matches
  its lock entry is an :class:`IntegrityError` (file, expected and actual hash); it is never
  silently replaced -- pass ``force=True`` to download it again (the new bytes must then match
  the lock, or the lock entry must be deleted by hand to accept a changed upstream file).
* **Atomic** -- bytes land in a staging folder next to the final path (``.<name>.download``),
  so the final path only ever holds a complete file that matched the lock (``os.replace``
  after the check).
* **Resumed within a run** -- huggingface_hub continues a body cut off or stalled mid-transfer
  with an HTTP ``Range`` request from its last whole chunk (10 MiB) and starts again from
  byte 0 when the server ignores ``Range`` (files the Hub stores with Xet go through
  ``hf_xet``, which retries by itself). Further failures are retried ``retries`` times from
  the start; huggingface_hub keeps no partial file between attempts or runs.
* **Non-interactive, fast offline failure** -- each attempt starts with one metadata request
  (HEAD) that huggingface_hub does not retry; DNS failures, refused connections, connect
  timeouts and ``HF_HUB_OFFLINE=1`` raise :class:`OfflineError` at once, which names the URL
  and how to switch the pipeline to its offline demonstration source.

Timeouts: ``connect_timeout_s`` bounds the metadata requests; a body read that stalls is
bounded by huggingface_hub's ``HF_HUB_DOWNLOAD_TIMEOUT`` (environment variable, seconds,
default 10). No token is sent (``token=False``): the files are public.

Lock file layout (JSON)::

    {"version": 1,
     "files": {"<key>": {"url": "...", "size": <bytes>, "sha256": "<hex>"}}}

``<key>`` is the destination path relative to the lock file's folder (posix separators);
``url`` of a Hub file names the commit it was downloaded from.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import httpx2
from huggingface_hub import get_hf_file_metadata, hf_hub_download, hf_hub_url
from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError, OfflineModeIsEnabled
from huggingface_hub.file_download import http_get
from tqdm import tqdm

from tsdcore.integrity import sha256_of

log = logging.getLogger(__name__)

LOCK_FORMAT_VERSION = 1
OFFLINE_HINT = (
    "To run without network access, use the offline scripted demonstrations: set "
    "`demos: {source: scripted}` in config.yaml (or pass "
    "`--config demos='{source: scripted}'` to snakemake)."
)
# HTTP statuses worth another try: the server or a proxy is momentarily unable to answer.
RETRYABLE_STATUS = {408, 425, 429, 500, 502, 503, 504}
# Failures that mean "cannot reach the host": not retried.
UNREACHABLE = (httpx2.ConnectError, httpx2.ConnectTimeout, httpx2.ProxyError, OfflineModeIsEnabled)


class DownloadError(RuntimeError):
    """A download failed; the message names the URL (and file) and the cause."""


class OfflineError(DownloadError):
    """The server cannot be reached at all (no network, DNS failure, connection refused)."""


class IntegrityError(DownloadError):
    """A file's size or sha256 differs from what the lock file (or caller) expects."""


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
# Fetching
# --------------------------------------------------------------------------------------


def _bar_class(progress: bool | None) -> type[tqdm] | None:
    """tqdm class for huggingface_hub; None keeps its own bar (shown only on a terminal)."""
    if progress is None:
        return None

    class Bar(tqdm):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, disable=not progress, **kwargs)

    return Bar


def _failure(url: str, exc: Exception) -> str:
    """Why an attempt on ``url`` failed, when another may succeed; our error otherwise."""
    if isinstance(exc, LocalEntryNotFoundError) and exc.__cause__ is not None:
        exc = exc.__cause__  # hf_hub_download's own metadata request failed
    if isinstance(exc, UNREACHABLE):
        raise OfflineError(f"cannot reach {url}: {exc}. {OFFLINE_HINT}") from None
    if isinstance(exc, HfHubHTTPError):
        status = exc.response.status_code
        if status in RETRYABLE_STATUS:
            return f"HTTP {status}"
        hint = " (not found: check the URL, task, dataset version and revision)" if status == 404 else ""
        raise DownloadError(f"download of {url} failed: HTTP {status}{hint}") from None
    if isinstance(exc, OSError) and exc.errno is not None:
        raise exc  # a local error (full disk, permissions), not a network one
    return f"{type(exc).__name__}: {exc}"


def _attempts(url: str, fetch: Callable[[], tuple[Path, str]], *, retries: int, retry_wait_s: float):
    """``fetch()``, tried up to ``retries + 1`` times; huggingface_hub's errors become ours."""
    failures: list[str] = []
    for attempt in range(retries + 1):
        if attempt:
            time.sleep(retry_wait_s * attempt)
        try:
            return fetch()
        except (httpx2.HTTPError, OSError) as exc:  # HfHubHTTPError is both
            failures.append(_failure(url, exc))
            log.warning("download of %s failed (%s); retrying", url, failures[-1])
    raise DownloadError(
        f"download of {url} failed after {retries + 1} attempts; last: {failures[-1]}. The body was "
        "truncated or the connection kept failing; the next run starts the download again."
    )


def _head(url: str, timeout: float):
    """Metadata of ``url`` from one HEAD request, which huggingface_hub does not retry."""
    return get_hf_file_metadata(url, token=False, timeout=timeout, retry_on_errors=False)


def _locked_download(url: str, dest: Path, lock_path: Path, force: bool,
                     fetch: Callable[[Path], tuple[Path, str]]) -> Path:
    """Verify ``dest`` against its lock entry, or fetch it into a staging folder and check it.

    ``fetch(staging)`` returns the complete file it wrote under ``staging`` and the URL to
    record; the file is moved to ``dest`` only once it matches the lock entry (if any).
    """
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

    staging = dest.with_name(f".{dest.name}.download")
    shutil.rmtree(staging, ignore_errors=True)  # an interrupted run's leftovers are never used
    staging.mkdir(parents=True)
    try:
        fetched, source = fetch(staging)
        size, actual = fetched.stat().st_size, sha256_of(fetched)
        if entry is not None and (actual != entry.sha256 or size != entry.size):
            raise IntegrityError(
                f"download of {source} to {dest} is corrupted: sha256 expected {entry.sha256} "
                f"({entry.size} bytes, lock file {lock_path}), actual {actual} ({size} bytes). If the "
                f"upstream file changed on purpose, delete its entry {key!r} from the lock file."
            )
        os.replace(fetched, dest)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if entry is None:
        write_lock_entry(lock_path, key, LockEntry(source, size, actual))
    return dest


# --------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------


def hub_download(
    repo_id: str,
    filename: str,
    dest: str | Path,
    *,
    lock_path: str | Path,
    revision: str,
    repo_type: str = "dataset",
    endpoint: str | None = None,
    force: bool = False,
    connect_timeout_s: float = 10.0,
    retries: int = 3,
    retry_wait_s: float = 1.0,
    progress: bool | None = None,
) -> Path:
    """Download one file of a Hugging Face Hub repo to ``dest`` once; verify it on every call.

    Each attempt resolves ``revision`` to a commit with one HEAD request, then calls
    ``huggingface_hub.hf_hub_download`` at that commit into the staging folder (``local_dir``;
    huggingface_hub copies the file from its own cache, ``HF_HOME``, when it is there).

    Parameters
    ----------
    repo_id : Hub repo, ``owner/name``.
    filename : path of the file inside the repo.
    dest : final path; it only ever holds a complete file that matches the lock.
    lock_path : JSON lock file recording url, size and sha256 of each download.
    revision : commit sha (pinned) or branch/tag name (resolved on each download, so only the
        lock file's sha256 pins the content).
    repo_type : ``dataset``, ``model`` or ``space``.
    endpoint : Hub endpoint (a mirror, a test server); None: ``HF_ENDPOINT`` or huggingface.co.
    force : download again even if ``dest`` exists (e.g. after an :class:`IntegrityError`);
        the new bytes must still match an existing lock entry.
    connect_timeout_s : seconds the metadata requests may take (short: fail fast offline).
    retries : further attempts after a failed transfer or a 5xx answer; each starts afresh.
    retry_wait_s : back-off, seconds times the attempt number.
    progress : tqdm bar on stderr; None shows it only on a terminal.

    Returns
    -------
    Path of the verified file.

    Raises
    ------
    OfflineError : the endpoint cannot be reached (message says how to work offline).
    IntegrityError : size or sha256 differs from the lock entry.
    DownloadError : HTTP errors (404, ...), an endpoint that is not a Hub, transfers still
        failing after ``retries``.
    """
    endpoint = endpoint.rstrip("/") if endpoint else None
    url = hf_hub_url(repo_id, filename, repo_type=repo_type, revision=revision, endpoint=endpoint)

    def fetch(staging: Path) -> tuple[Path, str]:
        commit = _head(url, connect_timeout_s).commit_hash
        if commit is None:
            raise DownloadError(f"{url} answered without an X-Repo-Commit header: {endpoint} is not a "
                                "Hugging Face Hub endpoint")
        path = hf_hub_download(
            repo_id, filename, repo_type=repo_type, revision=commit, endpoint=endpoint,
            local_dir=staging, token=False, etag_timeout=connect_timeout_s, tqdm_class=_bar_class(progress),
        )
        return Path(path), hf_hub_url(repo_id, filename, repo_type=repo_type, revision=commit, endpoint=endpoint)

    return _locked_download(url, Path(dest), Path(lock_path), force, lambda staging: _attempts(
        url, lambda: fetch(staging), retries=retries, retry_wait_s=retry_wait_s))


def download(
    url: str,
    dest: str | Path,
    *,
    lock_path: str | Path,
    force: bool = False,
    connect_timeout_s: float = 10.0,
    retries: int = 3,
    retry_wait_s: float = 1.0,
    progress: bool | None = None,
) -> Path:
    """Download a plain http(s) ``url`` to ``dest`` once; verify it on every call.

    Same guarantees, parameters and errors as :func:`hub_download`, for a file outside the Hub.
    """
    dest = Path(dest)

    def fetch(staging: Path) -> tuple[Path, str]:
        size = _head(url, connect_timeout_s).size
        part = staging / dest.name
        with open(part, "wb") as out:
            http_get(url, out, expected_size=size, displayed_filename=dest.name, tqdm_class=_bar_class(progress))
        return part, url

    return _locked_download(url, dest, Path(lock_path), force, lambda staging: _attempts(
        url, lambda: fetch(staging), retries=retries, retry_wait_s=retry_wait_s))
