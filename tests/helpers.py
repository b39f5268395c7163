"""Helpers shared by the tests (``from helpers import ...`` in any test module; tests/conftest.py
puts this folder on the import path). No test module imports another."""

from __future__ import annotations

import hashlib
import json
import http.server
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import huggingface_hub.constants
import huggingface_hub.file_download
import numpy as np
import pandas as pd
import yaml
from PIL import Image

from policy.config import PolicyConfig
from tsdcore import lerobot_io, robomimic_io, sim
from tsdcore.validate import validate_demo_file
from tsdpipe.reports.comparisons import METRICS
from tsdpipe.reports.tables import manifest_entry, read_failure_table


# ----------------------------------------------------------------------------------------------
# Running the pipeline
# ----------------------------------------------------------------------------------------------

REPO = Path(__file__).resolve().parents[1]


def snakemake_command(workdir: Path, *args: str) -> list[str]:
    """The command line of a Snakemake run of the pipeline's Snakefile in ``workdir``."""
    return [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"), "-d", str(workdir), *args]


def snakemake_env(cache_dir: Path | None = None) -> dict[str, str]:
    """This environment for a Snakemake run: this venv first on PATH (the rules run ``python -m``),
    and the output cache at ``cache_dir`` when given."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    if cache_dir is not None:
        env["SNAKEMAKE_OUTPUT_CACHE"] = str(cache_dir)
    return env


def run_snakemake(workdir: Path, *args: str, cache_dir: Path | None = None, check: bool = True):
    """Run the pipeline's Snakefile in ``workdir`` (a real Snakemake process); return the result."""
    proc = subprocess.run(snakemake_command(workdir, *args), capture_output=True, text=True,
                          env=snakemake_env(cache_dir))
    if check and proc.returncode != 0:
        raise AssertionError(f"snakemake failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    return proc

SMOKE_CONFIG = REPO / "configs" / "smoke.yaml"

_SMOKE = yaml.safe_load(SMOKE_CONFIG.read_text())
SMOKE_DATASETS = tuple(_SMOKE["datasets"]["names"])
SMOKE_EVAL_MAX_STEPS = _SMOKE["policy"]["eval_max_steps"]

# The smoke configuration with trainings long enough to be caught mid-way (one left running would
# take longer than the tests' deadlines to end by itself) and evaluations with two worker
# processes each, for the kill and interrupt tests (tests/conftest.py ``half_trained``).
LONG_TRAININGS = {"policy": {"params": {"train_steps": 200, "checkpoint_every": 50}, "episodes": 2, "eval_workers": 2},
                  "datasets": {"names": ["B2", "B1"]}}
LONG_TRAINING_DATASETS = tuple(LONG_TRAININGS["datasets"]["names"])
# Trained before the state those tests start from: with its policy at hand, the start's first
# jobs are its evaluation and the other training, both at once (an evaluation takes one job slot).
PRETRAINED = ("B2",)
LONG_TRAINING_ARGS = ("-j2", "--set-threads", "evaluate_policy=1")


def deterministic_outputs(workdir: Path) -> dict[str, str]:
    """sha256 of every smoke output that must be bit-identical between runs from scratch.

    Demos, saliency masks, datasets, policies and the frame and success tables; not the JSON
    summaries (they hold wall times) nor the figures (they embed matplotlib metadata).
    """
    from tsdcore.integrity import sha256_of

    res = workdir / "results" / "smoke"
    files = [*res.glob("*/demos.hdf5"), *res.glob("*/saliency.h5"), *res.glob("*/datasets/*.hdf5"),
             *res.glob("*/policies/*/seed*/policy.pt"), res / "tables" / "frames.csv",
             res / "tables" / "success.csv"]
    return {str(f.relative_to(workdir)): sha256_of(f) for f in sorted(files)}


# ----------------------------------------------------------------------------------------------
# Checking a smoke run's outputs
# ----------------------------------------------------------------------------------------------


def computed(log: str) -> set[str]:
    """Outputs a run computed (Snakemake moves each new output of a cached rule into the cache)."""
    return {line.split()[3] for line in log.splitlines() if line.startswith("Moving output file ")}


def restored(log: str) -> set[str]:
    return {line.split()[3] for line in log.splitlines() if line.startswith("Symlinking output file ")}


def check_smoke_outputs(work: Path, names: tuple[str, ...]) -> None:
    """Every output of the smoke run exists and is well-formed, not merely present."""
    res = work / "results" / "smoke"
    frames = pd.read_csv(res / "tables" / "frames.csv")
    assert list(frames.columns[:5]) == ["task", "dataset", "demos", "segments", "frames"]
    assert sorted(frames["dataset"]) == sorted(names)
    for row in frames.itertuples():
        data = res / row.task / "datasets" / f"{row.dataset}.hdf5"
        validate_demo_file(data, task=row.task)
        assert robomimic_io.total_samples(data) == row.frames
        assert len(robomimic_io.list_demos(data)) == row.segments
    md = (res / "tables" / "frames.md").read_text()
    assert all(name in md for name in names)
    success = pd.read_csv(res / "tables" / "success.csv")
    assert list(success.columns) == ["task", "dataset", "seed", "eval_seed", "episodes", "successes", "success_rate"]
    assert sorted(success["dataset"]) == sorted(names)
    assert (success["success_rate"] == success["successes"] / success["episodes"]).all()
    for row in success.itertuples():
        outcomes = json.loads((res / row.task / "eval" / row.dataset / f"seed{row.seed}.json").read_text())
        assert outcomes["max_steps"] == SMOKE_EVAL_MAX_STEPS
        assert max(e["steps"] for e in outcomes["per_episode"]) <= SMOKE_EVAL_MAX_STEPS
    comparisons = pd.read_csv(res / "tables" / "comparisons.csv")
    pairs = [pair for pair in (["B2", "B1"], ["A3_expand_salient", "A3_expand_full"]) if set(pair) <= set(names)]
    # every pair in both measures (every smoke evaluation records its phases)
    assert comparisons[["dataset_a", "dataset_b", "metric"]].values.tolist() == [
        [*pair, metric] for pair in pairs for metric in METRICS]
    assert ((comparisons["ci_low"] <= comparisons["diff"]) & (comparisons["diff"] <= comparisons["ci_high"])).all()
    failures = read_failure_table(res / "tables" / "failures.csv")
    assert sorted(failures["dataset"].unique()) == sorted(names)
    assert "unclassified" not in set(failures["class"])  # every evaluation records its phases
    per_policy = failures.groupby(["task", "dataset", "seed"])
    assert (per_policy["share"].sum() - 1).abs().max() < 1e-9
    counts = per_policy["count"].sum().sort_index()
    assert counts.to_dict() == success.set_index(["task", "dataset", "seed"])["episodes"].sort_index().to_dict()
    # every phase a failure stopped before is read against the demos' saliency on the way to it
    where_failed = pd.read_csv(res / "tables" / "failure_comparisons.csv")
    assert where_failed[["precise_share", "agile_share"]].notna().all().all()
    assert where_failed[["precise_share", "agile_share"]].stack().between(0, 1).all()
    cost = pd.read_csv(res / "tables" / "cost.csv")  # every policy's training and evaluation, once
    assert cost.set_index(["task", "dataset"])["policies"].to_dict() == success.groupby(["task", "dataset"]).size().to_dict()
    assert (cost["training_core_h"] > 0).all() and (cost["evaluation_core_h"] > 0).all()
    for figure in sorted((work / "figures" / "smoke").rglob("*")):
        if figure.suffix == ".png":
            with Image.open(figure) as image:
                image.verify()
        elif figure.suffix == ".pdf":
            assert figure.read_bytes()[:5] == b"%PDF-"
    assert len(list((work / "figures" / "smoke").rglob("*.png"))) == 9
    summary = (res / "summary.md").read_text()
    assert "## lift" in summary and "Failures (furthest phase reached" in summary
    assert all(f"| {name}" in summary or f" {name} |" in summary for name in names)
    manifest = json.loads((res / "manifest.json").read_text())
    assert manifest["config"]["results_dir"] == "results/smoke"
    listed = set(manifest["artifacts"])
    assert "results/smoke/tables/success.csv" in listed and "results/smoke/summary.md" in listed
    for path, entry in manifest["artifacts"].items():
        assert len(entry["sha256"]) == 64, path
        now = manifest_entry(work / path)
        if "sha256_without_timings" in entry:
            # a run sharing the cache may store its own timings over an equal entry
            assert now.get("sha256_without_timings") == entry["sha256_without_timings"], path
        else:
            assert now == entry, path


# ----------------------------------------------------------------------------------------------
# Copying the repository
# ----------------------------------------------------------------------------------------------


def copy_cache(source: Path, dest: Path) -> Path:
    """A copy of a Snakemake output cache (its entries, symlinks kept) that a test may change."""
    shutil.copytree(source, dest, symlinks=True)
    return dest


def copy_repository(dest: Path) -> Path:
    """The repository's files as git sees them (tracked, plus new files not ignored)."""
    listed = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            capture_output=True, check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        if (REPO / rel).is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, dest / rel)
    return dest


# ----------------------------------------------------------------------------------------------
# Synthetic demos
# ----------------------------------------------------------------------------------------------


def make_demo(length: int, seed: int = 0, action_dim: int = 7) -> robomimic_io.Demo:
    rng = np.random.default_rng(seed)
    obs = {"robot0_eef_pos": rng.normal(size=(length + 1, 3)), "object": rng.normal(size=(length + 1, 10))}
    return robomimic_io.Demo(
        actions=rng.uniform(-1, 1, size=(length, action_dim)),
        states=rng.normal(size=(length, 32)),
        obs={k: v[:-1] for k, v in obs.items()},
        next_obs={k: v[1:] for k, v in obs.items()},
        rewards=np.zeros(length),
        dones=np.r_[np.zeros(length - 1), 1].astype(int),
        model_file="<mujoco/>",
        attrs={"source_demo": "demo_7"},
    )


# ----------------------------------------------------------------------------------------------
# Tiny real demo files and policy configs (random-action robosuite rollouts)
# ----------------------------------------------------------------------------------------------


def _stack(dicts: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.stack([d[k] for d in dicts]) for k in dicts[0]}


def record_random_demos(task: str = "lift", lengths=(30, 12, 5), seed: int = 0) -> tuple[list, dict]:
    """One demo per entry of ``lengths``: smooth random actions from successive resets."""
    env_args = sim.env_args_for(task)
    env = sim.make_env(env_args, seed=seed)
    rng = np.random.default_rng(seed)
    demos = []
    try:
        for length in lengths:
            raw = env.reset()
            xml = sim.model_xml(env)
            obs_list, next_list, states, actions, rewards = [], [], [], [], []
            a = np.zeros(env.action_dim)
            for _ in range(int(length)):
                obs_list.append(sim.low_dim_obs(raw))
                states.append(sim.sim_state(env))
                a = np.clip(0.8 * a + 0.2 * rng.uniform(-1, 1, env.action_dim), -1, 1)
                raw, reward, _, _ = env.step(a)
                next_list.append(sim.low_dim_obs(raw))
                actions.append(a.copy())
                rewards.append(float(reward))
            dones = np.zeros(int(length), dtype=np.int64)
            dones[-1] = 1
            demos.append(robomimic_io.Demo(actions=np.array(actions), states=np.array(states),
                                           obs=_stack(obs_list), next_obs=_stack(next_list),
                                           rewards=np.array(rewards), dones=dones, model_file=xml))
    finally:
        env.close()
    return demos, env_args


def write_random_demo_file(path: str | Path, task: str = "lift", lengths=(30, 12, 5), seed: int = 0) -> Path:
    demos, env_args = record_random_demos(task, lengths, seed)
    robomimic_io.write_demos(path, demos, env_args)
    return Path(path)


def tiny_config(**overrides) -> PolicyConfig:
    """A network small enough for tests to train in a second or two."""
    values = dict(down_dims=(16, 32), n_groups=8, diffusion_step_embed_dim=16, batch_size=16,
                  train_steps=12, checkpoint_every=4, log_every=3, lr_warmup_steps=3,
                  num_inference_steps=4, device="cpu")
    values.update(overrides)
    return PolicyConfig.from_dict(values)


# ----------------------------------------------------------------------------------------------
# A Hugging Face Hub stand-in on 127.0.0.1
# ----------------------------------------------------------------------------------------------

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


# A recorded LeRobot dataset with a camera (tests of tsdpipe.datasets.recorded and rules/recordings.smk)

RECORDING_FPS = 10.0
RECORDING_LENGTHS = (60, 48, 72, 54, 66, 57)
RECORDING_CAMERA = "observation.images.front"
RECORDING_SIDE = 32


def camera_pattern(frame: int) -> tuple[int, int]:
    """The colour (red, green) of the camera's frame ``frame``: unique per frame, far apart."""
    return 30 + (frame % 10) * 20, 30 + (frame // 10) * 5


def pick_like_path(rng, length: int) -> np.ndarray:
    """A pick-like path (m): a fast transit, a slow precise approach to a fixed spot, a transit."""
    t = np.linspace(0, 1, length)[:, None]
    target = np.array([0.5, 0.0, 0.1])
    start, end = rng.normal([0.2, 0.3, 0.3], 0.05), rng.normal([0.2, -0.3, 0.3], 0.05)
    slow = np.clip((t - 0.35) / 0.3, 0, 1)
    path = np.where(t < 0.35, start + (target + rng.normal(0, 0.003, 3) - start) * (t / 0.35),
                    np.where(t < 0.65, target + rng.normal(0, 0.0005, (length, 3)) * slow,
                             target + (end - target) * ((t - 0.65) / 0.35)))
    return path + rng.normal(0, 0.0005, (length, 3))


def write_synthetic_recording(root: Path) -> Path:
    """Six episodes with a state, an action and one camera whose frames all lie in one MP4 file
    (encoded with PyAV, frame ``i`` coloured :func:`camera_pattern`): the dataset at ``root / "lerobot"``."""
    import av

    rng = np.random.default_rng(0)
    episodes = [{"observation.state": np.hstack([pick_like_path(rng, n), rng.normal(size=(n, 2))]),
                 "action": rng.normal(size=(n, 7)).astype(np.float32),
                 "task_index": np.full(n, i % 2)} for i, n in enumerate(RECORDING_LENGTHS)]
    video = root / "frames" / lerobot_io.VIDEO_PATH.format(video_key=RECORDING_CAMERA, chunk_index=0, file_index=0)
    video.parent.mkdir(parents=True)
    with av.open(str(video), "w") as container:
        stream = container.add_stream("libx264", rate=int(RECORDING_FPS))
        stream.width = stream.height = RECORDING_SIDE
        stream.pix_fmt = "yuv444p"
        stream.options = {"crf": "0"}
        for frame in range(sum(RECORDING_LENGTHS)):
            image = np.zeros((RECORDING_SIDE, RECORDING_SIDE, 3), np.uint8)
            image[..., 0], image[..., 1] = camera_pattern(frame)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    starts = np.cumsum([0, *RECORDING_LENGTHS])
    refs = [lerobot_io.VideoRef(0, 0, a / RECORDING_FPS, b / RECORDING_FPS) for a, b in zip(starts[:-1], starts[1:])]
    spec = {"dtype": "video", "shape": [RECORDING_SIDE, RECORDING_SIDE, 3], "names": ["height", "width", "channels"],
            "info": {"video.fps": RECORDING_FPS, "video.codec": "h264", "video.pix_fmt": "yuv444p"}}
    lerobot_io.write_lerobot(root / "lerobot", episodes, RECORDING_FPS, tasks=["pick", "place"],
                             videos={RECORDING_CAMERA: (spec, refs)}, video_source=root / "frames")
    return root / "lerobot"


