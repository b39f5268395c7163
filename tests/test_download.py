"""tsdpipe.download against a real HTTP server on 127.0.0.1 that misbehaves on purpose.

The server (http.server in a thread) serves in-memory files and supports ``Range``. Its
``mode`` picks a failure: 404, 503, truncated bodies, corrupted bytes, a connection dropped
(or reset, or stalled) mid-body on the first request, or ignoring ``Range``.
"""

from __future__ import annotations

import hashlib
import http.server
import json
import os
import re
import socket
import struct
import threading
import time

import pytest

from tsdpipe import download as dl

SIZE = 300_000  # bytes served; several socket reads, well under a second on loopback
DROP_AFTER = 100_000  # bytes sent before the first request is cut off
TRUNCATE_AT = SIZE - 5_000  # a truncating server never sends bytes past this offset


class Handler(http.server.BaseHTTPRequestHandler):
    """Serves ``server.files``; ``server.mode`` selects the misbehaviour."""

    def log_message(self, *args):  # keep pytest output clean
        pass

    def do_GET(self):
        server = self.server
        with server.lock:
            server.requests.append({"path": self.path, "range": self.headers.get("Range")})
            first = len(server.requests) == 1
        mode = server.mode
        if mode == "404" or self.path not in server.files:
            self.send_error(404)
            return
        if mode == "503":
            self.send_error(503)
            return
        body = server.files[self.path]
        if mode == "corrupted":
            body = bytes(b ^ 0x5A for b in body)  # same length, different content
        start = self._range_start()
        if start is not None and start >= len(body):
            self.send_response(416)
            self.send_header("Content-Range", f"bytes */{len(body)}")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        ignore_range = mode == "ignore_range" or (mode == "drop_then_ignore_range" and not first)
        if start is None or ignore_range:
            start = 0
            self.send_response(200)
        else:
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
        self.send_header("Content-Length", str(len(body) - start))
        self.send_header("Accept-Ranges", "bytes")
        self.end_headers()
        self._send_body(body, start, mode, first)

    def _range_start(self) -> int | None:
        match = re.fullmatch(r"bytes=(\d+)-", self.headers.get("Range", ""))
        return int(match.group(1)) if match else None

    def _send_body(self, body: bytes, start: int, mode: str, first: bool) -> None:
        if mode == "truncated":
            self.wfile.write(body[start:TRUNCATE_AT])  # fewer bytes than Content-Length
            self._close()
        elif first and mode in ("drop", "drop_then_ignore_range"):
            self.wfile.write(body[start:DROP_AFTER])
            self._close()
        elif first and mode == "reset":
            self.wfile.write(body[start:DROP_AFTER])
            time.sleep(0.05)  # let the bytes leave before the RST
            # SO_LINGER 0: close() sends a TCP RST, the client sees ECONNRESET mid-body.
            self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            self.connection.close()
        elif first and mode == "stall":
            self.wfile.write(body[start:DROP_AFTER])
            time.sleep(self.server.stall_s)  # longer than the client's read timeout
            self._close()
        else:
            self.wfile.write(body[start:])

    def _close(self) -> None:
        self.wfile.flush()
        self.connection.shutdown(socket.SHUT_RDWR)
        self.close_connection = True


class Server(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self):
        super().__init__(("127.0.0.1", 0), Handler)
        self.files: dict[str, bytes] = {}
        self.mode = "normal"
        self.requests: list[dict] = []
        self.lock = threading.Lock()
        self.stall_s = 1.0

    def handle_error(self, request, client_address):
        pass  # broken pipes after deliberate drops are expected

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}{path}"


@pytest.fixture(autouse=True)
def no_proxy(monkeypatch):
    # A proxy from the environment would answer instead of (or for) the local server.
    for name in ("http_proxy", "https_proxy", "HTTP_PROXY", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)


@pytest.fixture
def server():
    srv = Server()
    srv.files["/data/file.bin"] = os.urandom(SIZE)
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    yield srv
    srv.shutdown()
    srv.server_close()


@pytest.fixture
def paths(tmp_path):
    return tmp_path / "data" / "file.bin", tmp_path / "downloads.lock.json"


def fetch(server, paths, **options):
    dest, lock = paths
    options = {"retries": 2, "retry_wait_s": 0.0, "progress": False, **options}
    return dl.download(server.url("/data/file.bin"), dest, lock_path=lock, **options)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def assert_no_final_file(paths):
    dest, _ = paths
    assert not dest.exists(), "a failed download left a file at the final path"


# ---- success paths and the lock file ------------------------------------------------------


def test_download_writes_file_and_lock(server, paths, capsys):
    dest, lock = paths
    assert fetch(server, paths, progress=True) == dest
    assert dest.read_bytes() == server.files["/data/file.bin"]
    assert not dest.with_name("file.bin.part").exists()
    entry = json.loads(lock.read_text())["files"]["data/file.bin"]
    assert entry == {"url": server.url("/data/file.bin"), "size": SIZE,
                     "sha256": sha(server.files["/data/file.bin"])}
    assert "file.bin" in capsys.readouterr().err  # the tqdm bar


def test_second_use_verifies_without_downloading(server, paths):
    fetch(server, paths)
    fetch(server, paths)
    assert len(server.requests) == 1


def test_tampered_file_is_an_error_and_kept(server, paths):
    dest, lock = paths
    fetch(server, paths)
    tampered = bytearray(dest.read_bytes())
    tampered[10] ^= 0xFF
    dest.write_bytes(bytes(tampered))
    with pytest.raises(dl.IntegrityError) as info:
        fetch(server, paths)
    message = str(info.value)
    assert str(dest) in message
    assert f"expected {sha(server.files['/data/file.bin'])}" in message
    assert f"actual {sha(bytes(tampered))}" in message
    assert dest.read_bytes() == bytes(tampered), "a mismatching file must not be overwritten silently"
    assert len(server.requests) == 1


def test_tampered_size_is_an_error(server, paths):
    dest, _ = paths
    fetch(server, paths)
    with open(dest, "ab") as handle:
        handle.write(b"extra")
    with pytest.raises(dl.IntegrityError, match=rf"size {SIZE + 5} bytes differs from the {SIZE} bytes"):
        fetch(server, paths)


def test_force_downloads_again_after_tampering(server, paths):
    dest, _ = paths
    fetch(server, paths)
    dest.write_bytes(b"garbage")
    fetch(server, paths, force=True)
    assert dest.read_bytes() == server.files["/data/file.bin"]


def test_file_without_lock_entry_is_adopted(server, paths):
    dest, lock = paths
    dest.parent.mkdir(parents=True)
    dest.write_bytes(b"placed by hand")
    fetch(server, paths)
    assert json.loads(lock.read_text())["files"]["data/file.bin"]["sha256"] == sha(b"placed by hand")
    assert server.requests == []


def test_invalid_lock_file_is_an_error(server, paths):
    _, lock = paths
    lock.write_text("{not json")
    with pytest.raises(dl.DownloadError, match="not valid JSON"):
        fetch(server, paths)


# ---- failures: each leaves nothing at the final path ----------------------------------------


def test_corrupted_download_against_lock(server, paths):
    dest, _ = paths
    fetch(server, paths)
    dest.unlink()
    server.mode = "corrupted"
    with pytest.raises(dl.IntegrityError) as info:
        fetch(server, paths)
    corrupted = bytes(b ^ 0x5A for b in server.files["/data/file.bin"])
    message = str(info.value)
    assert server.url("/data/file.bin") in message and str(dest) in message
    assert f"expected {sha(server.files['/data/file.bin'])}" in message
    assert f"actual {sha(corrupted)}" in message
    assert_no_final_file(paths)
    assert not dest.with_name("file.bin.part").exists(), "corrupted bytes must not be resumed from"


def test_not_found(server, paths):
    server.mode = "404"
    with pytest.raises(dl.DownloadError, match="HTTP 404") as info:
        fetch(server, paths)
    assert server.url("/data/file.bin") in str(info.value)
    assert len(server.requests) == 1, "a 404 is not retried"
    assert_no_final_file(paths)
    assert not paths[1].exists()


def test_server_error_is_retried_then_reported(server, paths):
    server.mode = "503"
    with pytest.raises(dl.DownloadError, match=r"after 3 attempts.*HTTP 503"):
        fetch(server, paths)
    assert len(server.requests) == 3
    assert_no_final_file(paths)


def test_truncated_body(server, paths):
    dest, _ = paths
    server.mode = "truncated"
    with pytest.raises(dl.DownloadError) as info:
        fetch(server, paths)
    message = str(info.value)
    assert server.url("/data/file.bin") in message
    assert f"received {TRUNCATE_AT} of {SIZE} bytes" in message
    assert_no_final_file(paths)
    # The partial data is kept, and a later run resumes it instead of starting over.
    assert dest.with_name("file.bin.part").stat().st_size == TRUNCATE_AT
    server.mode = "normal"
    fetch(server, paths)
    assert server.requests[-1]["range"] == f"bytes={TRUNCATE_AT}-"
    assert dest.read_bytes() == server.files["/data/file.bin"]


@pytest.mark.parametrize("mode", ["drop", "reset"])
def test_interrupted_transfer_resumes(server, paths, mode):
    dest, _ = paths
    server.mode = mode
    fetch(server, paths)
    assert dest.read_bytes() == server.files["/data/file.bin"]
    assert len(server.requests) == 2
    if mode == "drop":  # after a clean close the client holds exactly DROP_AFTER bytes
        assert server.requests[1]["range"] == f"bytes={DROP_AFTER}-"


def test_stalled_transfer_times_out_and_resumes(server, paths):
    dest, _ = paths
    server.mode = "stall"
    server.stall_s = 1.0
    fetch(server, paths, read_timeout_s=0.3)
    assert dest.read_bytes() == server.files["/data/file.bin"]
    assert server.requests[1]["range"] == f"bytes={DROP_AFTER}-"


def test_server_ignoring_range_restarts(server, paths):
    dest, _ = paths
    server.mode = "drop_then_ignore_range"
    fetch(server, paths)
    assert server.requests[1]["range"] == f"bytes={DROP_AFTER}-"  # asked to resume, got 200
    assert dest.read_bytes() == server.files["/data/file.bin"]


def test_stale_part_with_range_ignored(server, paths):
    dest, _ = paths
    dest.parent.mkdir(parents=True)
    dest.with_name("file.bin.part").write_bytes(b"x" * 1000)
    server.mode = "ignore_range"
    fetch(server, paths)
    assert dest.read_bytes() == server.files["/data/file.bin"]


def test_complete_part_gets_416_and_restarts(server, paths):
    # A crash between the last byte and the rename leaves a complete .part: Range is then
    # unsatisfiable (416) and the downloader starts again.
    dest, _ = paths
    dest.parent.mkdir(parents=True)
    dest.with_name("file.bin.part").write_bytes(server.files["/data/file.bin"])
    fetch(server, paths)
    assert [r["range"] for r in server.requests] == [f"bytes={SIZE}-", None]
    assert dest.read_bytes() == server.files["/data/file.bin"]


# ---- offline --------------------------------------------------------------------------------


def closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.parametrize("url", [f"http://127.0.0.1:{closed_port()}/robomimic/lift.hdf5",
                                 "http://nonexistent.invalid/robomimic/lift.hdf5"])
def test_offline_fails_with_hint(tmp_path, url):
    dest = tmp_path / "lift.hdf5"
    with pytest.raises(dl.OfflineError) as info:
        dl.download(url, dest, lock_path=tmp_path / "lock.json", retries=5, retry_wait_s=10.0)
    message = str(info.value)
    assert url in message
    assert "demos: {source: scripted}" in message and "config.yaml" in message
    assert "--config demos='{source: scripted}'" in message
    assert not dest.exists()
