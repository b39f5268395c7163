"""tsdpipe.demos.download against a Hub stand-in on 127.0.0.1 that misbehaves on purpose.

Every case runs twice: through :func:`tsdpipe.demos.download.hub_download` (huggingface_hub's
``hf_hub_download``, endpoint set to the local server) and through
:func:`tsdpipe.demos.download.download` (a plain URL on the same server). See ``loopback_hub`` for
the server and its failure modes.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import time

import huggingface_hub.constants
import pytest
from huggingface_hub import hf_hub_url

from helpers import COMMIT, DROP_AFTER, Server, hub_env
from tsdpipe.demos import download as dl

SIZE = 300_000  # bytes served; several socket reads, well under a second on loopback
TRUNCATE_AT = SIZE - 50_000  # a truncating server never sends bytes past this offset
REPO = "test/repo"
NAME = "data/file.bin"


@pytest.fixture(autouse=True)
def hub(monkeypatch, tmp_path):
    hub_env(monkeypatch, tmp_path)


@pytest.fixture
def server():
    with Server() as srv:
        srv.files[NAME] = os.urandom(SIZE)
        srv.truncate_at = TRUNCATE_AT
        yield srv


@pytest.fixture
def paths(tmp_path):
    return tmp_path / "data" / "file.bin", tmp_path / "downloads.lock.json"


@pytest.fixture(params=["hub", "plain"])
def kind(request):
    return request.param


def requested_url(kind: str, endpoint: str) -> str:
    if kind == "hub":
        return hf_hub_url(REPO, NAME, repo_type="dataset", revision="main", endpoint=endpoint)
    return f"{endpoint}/{NAME}"


def get(kind: str, endpoint: str, dest, lock, **options):
    options = {"retries": 2, "retry_wait_s": 0.0, "progress": False, **options}
    if kind == "hub":
        return dl.hub_download(REPO, NAME, dest, lock_path=lock, revision="main", endpoint=endpoint, **options)
    return dl.download(requested_url(kind, endpoint), dest, lock_path=lock, **options)


@pytest.fixture
def fetch(server, paths, kind):
    return lambda **options: get(kind, server.endpoint, *paths, **options)


@pytest.fixture
def url(server, kind):
    """The URL requested, named in error messages."""
    return requested_url(kind, server.endpoint)


@pytest.fixture
def recorded_url(server, kind):
    """The URL in the lock file: a Hub file's names the commit the revision resolved to."""
    if kind == "hub":
        return hf_hub_url(REPO, NAME, repo_type="dataset", revision=COMMIT, endpoint=server.endpoint)
    return requested_url(kind, server.endpoint)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def assert_no_final_file(paths):
    dest, _ = paths
    assert not dest.exists(), "a failed download left a file at the final path"
    assert not dest.parent.exists() or list(dest.parent.iterdir()) == [], "staging files were left behind"


def leave_staging(paths, content: bytes) -> None:
    """What an interrupted run may leave: files in the staging folder, an old-style .part."""
    dest, _ = paths
    staging = dest.with_name(".file.bin.download")
    for path in (staging / NAME, staging / dest.name, dest.with_name("file.bin.part")):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)


# ---- success paths and the lock file ------------------------------------------------------


def test_download_writes_file_and_lock(fetch, server, paths, recorded_url, capsys):
    dest, lock = paths
    assert fetch(progress=True) == dest
    assert dest.read_bytes() == server.files[NAME]
    assert list(dest.parent.iterdir()) == [dest], "staging files were left behind"
    entry = json.loads(lock.read_text())["files"]["data/file.bin"]
    assert entry == {"url": recorded_url, "size": SIZE, "sha256": sha(server.files[NAME])}
    assert "file.bin" in capsys.readouterr().err  # the tqdm bar


def test_second_use_verifies_without_downloading(fetch, server):
    fetch()
    sent = len(server.requests)
    fetch()
    assert len(server.requests) == sent and len(server.gets()) == 1


def test_tampered_file_is_an_error_and_kept(fetch, server, paths):
    dest, lock = paths
    fetch()
    tampered = bytearray(dest.read_bytes())
    tampered[10] ^= 0xFF
    dest.write_bytes(bytes(tampered))
    with pytest.raises(dl.IntegrityError) as info:
        fetch()
    message = str(info.value)
    assert str(dest) in message
    assert f"expected {sha(server.files[NAME])}" in message
    assert f"actual {sha(bytes(tampered))}" in message
    assert dest.read_bytes() == bytes(tampered), "a mismatching file must not be overwritten silently"
    assert len(server.gets()) == 1


def test_tampered_size_is_an_error(fetch, paths):
    dest, _ = paths
    fetch()
    with open(dest, "ab") as handle:
        handle.write(b"extra")
    with pytest.raises(dl.IntegrityError, match=rf"size {SIZE + 5} bytes differs from the {SIZE} bytes"):
        fetch()


def test_force_downloads_again_after_tampering(fetch, server, paths):
    dest, _ = paths
    fetch()
    dest.write_bytes(b"garbage")
    fetch(force=True)
    assert dest.read_bytes() == server.files[NAME]


def test_file_without_lock_entry_is_adopted(fetch, server, paths):
    dest, lock = paths
    dest.parent.mkdir(parents=True)
    dest.write_bytes(b"placed by hand")
    fetch()
    assert json.loads(lock.read_text())["files"]["data/file.bin"]["sha256"] == sha(b"placed by hand")
    assert server.requests == []


def test_invalid_lock_file_is_an_error(fetch, paths):
    _, lock = paths
    lock.write_text("{not json")
    with pytest.raises(dl.DownloadError, match="not valid JSON"):
        fetch()


# ---- failures: each leaves nothing at the final path ----------------------------------------


def test_corrupted_download_against_lock(fetch, server, paths, recorded_url):
    dest, _ = paths
    fetch()
    dest.unlink()
    server.mode = "corrupted"
    with pytest.raises(dl.IntegrityError) as info:
        fetch()
    corrupted = bytes(b ^ 0x5A for b in server.files[NAME])
    message = str(info.value)
    assert recorded_url in message and str(dest) in message
    assert f"expected {sha(server.files[NAME])}" in message
    assert f"actual {sha(corrupted)}" in message
    assert_no_final_file(paths)  # corrupted bytes are not kept to be resumed from


def test_not_found(fetch, server, paths, url):
    server.mode = "404"
    with pytest.raises(dl.DownloadError, match="HTTP 404") as info:
        fetch()
    assert url in str(info.value)
    assert len(server.requests) == 1, "a 404 is not retried"
    assert_no_final_file(paths)
    assert not paths[1].exists()


def test_server_error_is_retried_then_reported(fetch, server, paths):
    server.mode = "503"
    with pytest.raises(dl.DownloadError, match=r"after 3 attempts.*HTTP 503"):
        fetch()
    assert len(server.requests) == 3
    assert_no_final_file(paths)


def test_truncated_body(fetch, server, paths, url):
    dest, _ = paths
    server.mode = "truncated"
    with pytest.raises(dl.DownloadError) as info:
        fetch()
    message = str(info.value)
    assert url in message and "after 3 attempts" in message
    # Within an attempt the transfer is resumed from the last whole chunk received.
    assert f"bytes={TRUNCATE_AT}-" in [r["range"] for r in server.gets()]
    assert_no_final_file(paths)
    # huggingface_hub keeps no partial data between runs: a later run downloads it whole.
    server.mode = "normal"
    fetch()
    assert server.gets()[-1]["range"] is None
    assert dest.read_bytes() == server.files[NAME]


@pytest.mark.parametrize("mode", ["drop", "reset"])
def test_interrupted_transfer_resumes(fetch, server, paths, mode):
    dest, _ = paths
    server.mode = mode
    fetch()
    assert dest.read_bytes() == server.files[NAME]
    assert len(server.gets()) == 2
    if mode == "drop":  # after a clean close the client holds exactly DROP_AFTER bytes
        assert server.gets()[1]["range"] == f"bytes={DROP_AFTER}-"


def test_stalled_transfer_times_out_and_resumes(fetch, server, paths, monkeypatch):
    dest, _ = paths
    server.mode = "stall"
    server.stall_s = 5.0
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_DOWNLOAD_TIMEOUT", 0.3)
    start = time.monotonic()
    fetch()
    assert time.monotonic() - start < server.stall_s, "the read timeout did not end the stalled read"
    assert dest.read_bytes() == server.files[NAME]
    assert server.gets()[1]["range"] == f"bytes={DROP_AFTER}-"


def test_server_ignoring_range_restarts(fetch, server, paths):
    dest, _ = paths
    server.mode = "drop_then_ignore_range"
    fetch()
    assert server.gets()[1]["range"] == f"bytes={DROP_AFTER}-"  # asked to resume, got 200
    assert dest.read_bytes() == server.files[NAME]


def test_stale_part_with_range_ignored(fetch, server, paths):
    dest, _ = paths
    leave_staging(paths, b"x" * 1000)
    server.mode = "ignore_range"
    fetch()
    assert dest.read_bytes() == server.files[NAME]


def test_complete_leftover_is_not_trusted(fetch, server, paths):
    # A crash between the last byte and the rename leaves a complete file in staging; the
    # next run downloads again from byte 0 rather than use bytes nobody checked.
    dest, _ = paths
    leave_staging(paths, server.files[NAME])
    fetch()
    assert [r["range"] for r in server.gets()] == [None]
    assert dest.read_bytes() == server.files[NAME]


def test_endpoint_that_is_not_a_hub(server, paths):
    server.commit = None  # no X-Repo-Commit header
    with pytest.raises(dl.DownloadError, match="not a Hugging Face Hub endpoint"):
        get("hub", server.endpoint, *paths)
    assert_no_final_file(paths)


# ---- offline --------------------------------------------------------------------------------


def closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


# fixed ids: the closed port differs between the collections of parallel test workers
@pytest.mark.parametrize("endpoint", [f"http://127.0.0.1:{closed_port()}", "http://nonexistent.invalid"],
                         ids=["closed-port", "unknown-host"])
def test_offline_fails_with_hint(tmp_path, kind, endpoint):
    dest = tmp_path / "lift.hdf5"
    with pytest.raises(dl.OfflineError) as info:
        get(kind, endpoint, dest, tmp_path / "lock.json", retries=5, retry_wait_s=10.0)
    message = str(info.value)
    assert requested_url(kind, endpoint) in message
    assert "demos: {source: scripted}" in message and "config.yaml" in message
    assert "--config demos='{source: scripted}'" in message
    assert not dest.exists()


def test_hf_hub_offline_is_offline(server, paths, kind, monkeypatch):
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)
    with pytest.raises(dl.OfflineError, match="HF_HUB_OFFLINE"):
        get(kind, server.endpoint, *paths, retries=5, retry_wait_s=10.0)
    assert server.requests == []
