"""A Hugging Face Hub stand-in on 127.0.0.1 that misbehaves on purpose, for the download tests.

The server (http.server in a thread) serves in-memory files, ``files[name]``, at the Hub's
paths, ``/datasets/{repo_id}/resolve/{revision}/{name}`` (any repo and revision), and at
plain ones, ``/{name}``. It answers HEAD and GET with what huggingface_hub needs:
``X-Repo-Commit`` (always :attr:`Server.commit`), ``ETag`` (the sha256, as for LFS files) and
``Content-Length``, and supports ``Range``. Its ``mode`` picks a failure: 404, 503, truncated
bodies, corrupted bytes, a connection dropped (or reset, or stalled) mid-body on the first GET,
or ignoring ``Range``.

:func:`hub_env` points huggingface_hub at temporary folders and shrinks its chunk and sleeps so
the tests stay small and fast; nothing reaches the real network.
"""

from __future__ import annotations

import hashlib
import http.server
import re
import socket
import struct
import threading
import time
import types

import huggingface_hub.constants
import huggingface_hub.file_download

# huggingface_hub resumes from its last whole chunk (10 MiB); the tests use smaller ones.
CHUNK_BYTES = 10_000
DROP_AFTER = 100_000  # bytes sent before the first GET is cut off (a whole number of chunks)
HUB_PATH = re.compile(r"/datasets/[^/]+/[^/]+/resolve/[^/]+/(?P<name>.+)")
COMMIT = "0123456789abcdef0123456789abcdef01234567"


def hub_env(monkeypatch, tmp_path) -> None:
    """Keep huggingface_hub off the network and out of the user's folders; make it fast."""
    for name in ("http_proxy", "https_proxy", "HTTP_PROXY", "HTTPS_PROXY", "all_proxy", "ALL_PROXY",
                 "HF_HUB_OFFLINE", "HF_ENDPOINT", "HF_TOKEN"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf-home"))
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    # huggingface_hub reads its environment once, at import: set the values it took from it too.
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path / "hf-home" / "hub"))
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_DISABLE_TELEMETRY", True)
    monkeypatch.setattr(huggingface_hub.constants, "DOWNLOAD_CHUNK_SIZE", CHUNK_BYTES)
    # http_get waits 1 s before each resume; file_download uses `time` for nothing else.
    monkeypatch.setattr(huggingface_hub.file_download, "time", types.SimpleNamespace(sleep=lambda s: None))


class Handler(http.server.BaseHTTPRequestHandler):
    """Serves ``server.files``; ``server.mode`` selects the misbehaviour."""

    def log_message(self, *args):  # keep pytest output clean
        pass

    def do_HEAD(self):
        self._answer()

    def do_GET(self):
        self._answer()

    def _answer(self):
        server = self.server
        with server.lock:
            server.requests.append({"method": self.command, "path": self.path, "range": self.headers.get("Range")})
            first = len(server.gets()) == 1
        match = HUB_PATH.fullmatch(self.path)
        name = match.group("name") if match else self.path.lstrip("/")
        mode = server.mode
        if mode in ("404", "503") or name not in server.files:
            self.send_response(503 if mode == "503" else 404)
            if mode != "503":
                self.send_header("X-Error-Code", "EntryNotFound")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        body = server.files[name]
        if self.command == "HEAD":
            self.send_response(200)
            self._file_headers(body, len(body))
            return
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
        self._file_headers(server.files[name], len(body) - start)
        self._send_body(body, start, mode, first)

    def _file_headers(self, content: bytes, length: int) -> None:
        self.send_header("Content-Length", str(length))
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("ETag", f'"{hashlib.sha256(content).hexdigest()}"')
        if self.server.commit:  # None: answer like a plain file server
            self.send_header("X-Repo-Commit", self.server.commit)
        self.end_headers()

    def _range_start(self) -> int | None:
        match = re.fullmatch(r"bytes=(\d+)-", self.headers.get("Range", ""))
        return int(match.group(1)) if match else None

    def _send_body(self, body: bytes, start: int, mode: str, first: bool) -> None:
        if mode == "truncated":
            self.wfile.write(body[start:self.server.truncate_at])  # fewer bytes than Content-Length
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
            self.wfile.flush()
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
        self.truncate_at = 0  # a truncating server never sends bytes past this offset
        self.commit = COMMIT
        self.endpoint = f"http://127.0.0.1:{self.server_address[1]}"

    def handle_error(self, request, client_address):
        pass  # broken pipes after deliberate drops are expected

    def gets(self) -> list[dict]:
        return [r for r in self.requests if r["method"] == "GET"]

    def __enter__(self):
        threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True).start()
        return self

    def __exit__(self, *exc):
        self.shutdown()
        self.server_close()
