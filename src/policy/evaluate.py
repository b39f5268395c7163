"""Closed-loop rollouts of a trained policy in robosuite.

The task is the one the demo file's ``env_args`` describe (``sim.make_env``). Episode ``i`` of
evaluation seed ``s`` starts from ``sim.reset_to_seed(env, 10_000 + i + 1000*s)``: the same
initial state for every policy evaluated with that seed, whatever its dataset or training seed,
so comparisons between policies are paired episode by episode. The scripted demos come from
other (hashed) seeds, so evaluation scenes are distinct from the training demos. An environment
is built once per lockstep slot and reused for the slot's later episodes. An episode ends at the
task's own success check (``sim.is_success``) or after ``TaskSpec.max_steps`` control steps.
Every episode's record also says how far it got and, when it failed, how
(:mod:`tsdcore.phases`: its furthest phase, the first step of each phase, the failure class).
An image policy's cameras (only those) are rendered by the renderer that made its training
images (:mod:`tsdcore.cameras`), at the size it was trained on, for the frames the policy looks at:
the reset and the last ``n_obs_steps`` of each action chunk.

Inference is batched: each worker process runs up to ``envs_per_worker`` environments in
lockstep; at every chunk boundary the policy is called once for all active environments, then
each executes its ``n_action_steps`` actions. Finished slots are refilled at the next boundary,
so all slots stay in phase. Episodes are spread over ``workers`` processes (spawn). Each
episode draws its diffusion noise from its own generator, seeded like its scene, so an
episode's outcome does not depend on ``workers`` or on which episodes share its batch (up to
float rounding of batched kernels).
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import signal
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from policy.rotations import to_features
from tsdcore import phases, robomimic_io, sim
from tsdcore.cli_util import write_json
from tsdcore.interrupts import die_with_parent

EVAL_SEED_BASE = 10_000
# Episodes per evaluation seed: the initial states of seeds s and s + 1 never overlap.
EPISODES_PER_EVAL_SEED = 1000
# Default cap of lockstep envs per worker (memory); more envs per batched policy call cut the
# policy's share of rollout time (benchmarks/policy_rollout.py prints it per count).
MAX_DEFAULT_LOCKSTEP_ENVS = 32


def worker_layout(episodes: int, workers: int, envs_per_worker: int | None = None) -> tuple[int, int]:
    """Worker processes and lockstep environments per worker of an evaluation of ``episodes``.

    At most ``workers`` processes (no more than episodes); each runs its share of the episodes
    (an even split, rounded up), ``envs_per_worker`` at once, by default all of its share up to
    MAX_DEFAULT_LOCKSTEP_ENVS.
    """
    workers = min(workers, episodes)
    share = -(-episodes // workers)
    return workers, int(envs_per_worker) if envs_per_worker else min(share, MAX_DEFAULT_LOCKSTEP_ENVS)


def episode_env_seed(episode: int, seed: int) -> int:
    """Environment seed of episode ``episode`` (0-based) of evaluation seed ``seed``."""
    return EVAL_SEED_BASE + int(episode) + EPISODES_PER_EVAL_SEED * int(seed)


class _ObservationReader:
    """The policy's observation of an environment: the vector of the recorded keys of its file's
    ``obs_keys``, concatenated, with the quaternions it was trained to see as 6-D rotations
    converted (``quaternion_slices``, :mod:`policy.rotations`), and for an image policy its
    cameras' images (None otherwise)."""

    def __init__(self, meta: dict, image_keys: tuple[str, ...] = (), environments: int = 1):
        self.keys = meta["obs_keys"]
        self.slices = [tuple(r) for r in meta.get("quaternion_slices", [])]
        self.recorded_dim = meta.get("recorded_obs_dim")
        self.renderer = None
        if image_keys:
            from tsdcore import cameras

            settings = cameras.CameraSettings(tuple(cameras.camera_of_key(k) for k in image_keys),
                                              int(meta["image_size"]))
            self.renderer = cameras.CameraRenderer(settings, max_scenes=environments)

    def __call__(self, raw: dict, env, images: bool = True) -> tuple[np.ndarray, dict | None]:
        """The vector and the images (None for a low-dim policy or where ``images`` is False)."""
        seen = self.renderer.render(env) if self.renderer is not None and images else None
        return self.vector(raw), seen

    def vector(self, raw: dict) -> np.ndarray:
        obs = sim.low_dim_obs(raw)
        missing = [k for k in self.keys if k not in obs]
        if missing:
            raise KeyError(f"environment observation has no key {missing[0]!r}")
        vector = np.concatenate([np.asarray(obs[k], dtype=np.float32).reshape(-1) for k in self.keys])
        if not self.slices:
            return vector
        if len(vector) != self.recorded_dim:
            raise ValueError(f"the environment's observation has {len(vector)} values where the policy was "
                             f"trained on {self.recorded_dim}")
        return to_features(vector[None], self.slices)[0]

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()


def _policy_input(slots: list, image_keys: tuple[str, ...]) -> tuple[np.ndarray, dict | None]:
    """The batched observation windows of ``slots``: (B, T_o, D) vectors and {key: (B, T_o, H,
    W, 3)} images (None for a low-dim policy)."""
    obs = np.stack([np.stack([vector for vector, _ in s.history]) for s in slots])
    if not image_keys:
        return obs, None
    return obs, {key: np.stack([np.stack([images[key] for _, images in s.history]) for s in slots])
                 for key in image_keys}


def _render(env, size: int) -> np.ndarray:
    return np.asarray(env.sim.render(width=size, height=size, camera_name="agentview"))[::-1].copy()


def _write_gif(frames: list, path: Path, fps: int = 20) -> None:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


class _Slot:
    def __init__(self, episode: int, seed: int, env, obs: tuple, n_obs: int, record: bool, task: str):
        self.episode, self.env_seed, self.env = episode, seed, env
        self.phases = phases.EpisodeTracker(task, env)
        self.noise = None  # the episode's own torch.Generator (set by the worker)
        self.history = deque([obs] * n_obs, maxlen=n_obs)
        self.steps, self.success, self.done = 0, False, False
        self.frames: list | None = [] if record else None


def _start_episode(episode: int, job: dict, read_obs: _ObservationReader, n_obs_steps: int, idle_envs: list,
                   notes: list) -> _Slot:
    """An episode at its seeded initial state, in an idle environment or a new one (a rendering
    one when the episode is recorded; without a GL backend it runs unrecorded, with a note)."""
    seed = episode_env_seed(episode, job["seed"])
    record = episode in set(job.get("video_episodes", []))
    env = None
    if record:
        try:
            env = sim.make_env(job["env_args"], render=True)
            raw = sim.reset_to_seed(env, seed)
            _render(env, 8)
        except Exception as err:  # noqa: BLE001 - no GL backend: record without video
            notes.append(f"episode {episode}: no video ({type(err).__name__}: {str(err)[:120]})")
            record = False
            if env is not None:
                env.close()
            env = None
    if env is None:
        env = idle_envs.pop() if idle_envs else sim.make_env(job["env_args"])
        raw = sim.reset_to_seed(env, seed)
    slot = _Slot(episode, seed, env, read_obs(raw, env), n_obs_steps, record, job["task"])
    if slot.frames is not None:
        slot.frames.append(_render(env, job.get("video_size", 256)))
    return slot


def _run_chunk(slot: _Slot, chunk: np.ndarray, read_obs: _ObservationReader, job: dict) -> int:
    """Execute an action chunk until it ends, the task succeeds or the step cap; env steps taken."""
    taken = 0
    # only the chunk's last n_obs_steps frames condition the next inference: the others' images
    # are never looked at and not rendered
    seen_from = len(chunk) - slot.history.maxlen
    for index, action in enumerate(chunk):
        raw, _, _, _ = slot.env.step(action.astype(np.float64))
        slot.steps += 1
        taken += 1
        slot.phases.update(slot.env)
        slot.history.append(read_obs(raw, slot.env, images=index >= seen_from))
        if slot.frames is not None:
            slot.frames.append(_render(slot.env, job.get("video_size", 256)))
        if sim.is_success(slot.env):
            slot.success = slot.done = True
        elif slot.steps >= int(job["max_steps"]):
            slot.done = True
        if slot.done:
            break
    return taken


def _finish_episode(slot: _Slot, job: dict, idle_envs: list, notes: list) -> dict:
    """The episode's outcome entry; its environment goes back to the idle ones (a rendering one is closed)."""
    if slot.frames is None:
        idle_envs.append(slot.env)
    else:
        slot.env.close()
    entry = {"episode": slot.episode, "env_seed": slot.env_seed, "success": slot.success, "steps": slot.steps,
             **slot.phases.outcome(slot.success)}
    if slot.frames and job.get("video_dir"):
        video_dir = Path(job["video_dir"])
        video_dir.mkdir(parents=True, exist_ok=True)
        path = video_dir / f"episode_{slot.episode:04d}.gif"
        try:
            _write_gif(slot.frames, path)
            entry["video"] = str(path)
        except Exception as err:  # noqa: BLE001
            notes.append(f"episode {slot.episode}: video not written ({err})")
    return entry


def _load_diffusers_without_dynamo() -> None:
    """Import diffusers (the policy's schedulers) with ``torch._dynamo`` held back, if neither is loaded.

    diffusers' utilities import ``torch._dynamo``, a large part of an evaluation process's start
    (docs/operations.md), for a decorator of its models under ``torch.compile``, and fall back to a
    no-op one where it cannot be imported; the schedulers use neither, and no torch module loads
    in that time. Once diffusers is loaded, ``torch._dynamo`` imports as usual. (A training gains
    nothing from this: ``torch.optim`` imports ``torch._dynamo``.)
    """
    if "diffusers" in sys.modules or "torch._dynamo" in sys.modules:
        return
    sys.modules["torch._dynamo"] = None  # ``import torch._dynamo`` raises ImportError meanwhile
    try:
        importlib.import_module("diffusers.schedulers.scheduling_ddpm")
        importlib.import_module("diffusers.schedulers.scheduling_ddim")
    finally:
        del sys.modules["torch._dynamo"]


def run_episodes(job: dict) -> dict:
    """Worker entry point (module level, spawn-safe): roll out ``job['episodes']``.

    Up to ``job['envs_per_worker']`` episodes run in lockstep: one batched policy call gives every
    running episode its next action chunk; a finished episode's environment starts the next one.
    """
    import torch

    from policy.model import load_policy

    _load_diffusers_without_dynamo()
    threads = int(job.get("threads") or 0)
    if threads > 0:
        torch.set_num_threads(threads)
    policy, meta = load_policy(job["policy"], job.get("device", "auto"))
    image_keys = policy.cfg.image_keys
    read_obs = _ObservationReader(meta, image_keys, environments=int(job["envs_per_worker"]))

    pending = deque(job["episodes"])
    slots: list[_Slot] = []
    idle_envs: list = []  # environments of finished episodes, reused by the next ones
    results, notes = [], []
    t_policy = t_env = t_setup = 0.0
    env_steps = inference_calls = 0
    t_start = time.perf_counter()
    while pending or slots:
        t0 = time.perf_counter()
        while pending and len(slots) < job["envs_per_worker"]:
            slot = _start_episode(pending.popleft(), job, read_obs, policy.cfg.n_obs_steps, idle_envs, notes)
            slot.noise = torch.Generator(device=policy.device).manual_seed(slot.env_seed)
            slots.append(slot)
        t1 = time.perf_counter()
        obs, images = _policy_input(slots, image_keys)
        actions = policy.predict_action(torch.from_numpy(obs), generator=[s.noise for s in slots],
                                        num_inference_steps=job.get("num_inference_steps"),
                                        images=images).cpu().numpy()
        inference_calls += 1
        t2 = time.perf_counter()
        env_steps += sum(_run_chunk(slot, chunk, read_obs, job) for slot, chunk in zip(slots, actions))
        results += [_finish_episode(slot, job, idle_envs, notes) for slot in slots if slot.done]
        slots = [slot for slot in slots if not slot.done]
        t_setup += t1 - t0
        t_policy += t2 - t1
        t_env += time.perf_counter() - t2
    for env in idle_envs:
        env.close()
    read_obs.close()
    return {"results": results, "notes": notes, "policy_s": t_policy, "env_s": t_env, "setup_s": t_setup,
            "env_steps": env_steps, "inference_calls": inference_calls,
            "wall_s": time.perf_counter() - t_start}


def _worker_main(job: dict, conn, parent_pid: int) -> None:
    """Entry point of one evaluation process: its episodes' results, or the error, to ``conn``.

    Ctrl-C reaches the whole process group: the parent handles it and ends the workers.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
    try:
        message = (True, run_episodes(job))
    except BaseException as err:  # noqa: BLE001 - handed to the parent, which raises it
        message = (False, err)
    try:
        conn.send(message)
    except Exception:  # noqa: BLE001 - an exception that does not pickle
        conn.send((False, RuntimeError(f"{type(message[1]).__name__}: {message[1]}")))
    conn.close()


def run_in_processes(jobs: list[dict]) -> list[dict]:
    """:func:`run_episodes` of each job in its own spawned process, results in job order.

    Each process has its own pipe, so a process that dies (SIGKILL, or the SIGTERM a stopping
    workflow sends to every job process) cannot leave a shared queue locked: the parent sees
    the pipe close and stops with an error naming the worker. Whatever ends the parent's wait
    (a worker's error, SIGINT/SIGTERM as ``Interrupted``) kills the remaining workers first.
    Workers also end with the parent, even one killed by SIGKILL (tsdcore/interrupts.py).
    """
    from multiprocessing.connection import wait

    context = mp.get_context("spawn")
    processes, pipes = [], {}
    try:
        for index, job in enumerate(jobs):
            receive, send = context.Pipe(duplex=False)
            process = context.Process(target=_worker_main, args=(job, send, os.getpid()), daemon=True)
            process.start()
            send.close()
            processes.append(process)
            pipes[index] = receive
        parts: list = [None] * len(jobs)
        while pipes:
            ready = set(wait(list(pipes.values())))
            for index, pipe in list(pipes.items()):
                if pipe not in ready:
                    continue
                try:
                    ok, value = pipe.recv()
                except EOFError:
                    processes[index].join(timeout=5)
                    raise RuntimeError(f"evaluation worker {index} ended without a result "
                                       f"(exit code {processes[index].exitcode})") from None
                if not ok:
                    raise value
                parts[index] = value
                del pipes[index]
        return parts
    finally:
        for process in processes:
            if process.is_alive():
                process.kill()
        for process in processes:
            process.join(timeout=5)


def evaluate(policy_path: str | Path, data: str | Path, episodes: int, seed: int = 0, *,
             out: str | Path | None = None, workers: int = 1, envs_per_worker: int | None = None,
             max_steps: int | None = None, device: str = "auto", num_inference_steps: int | None = None,
             video_episodes: int = 0, video_dir: str | Path | None = None, threads: int = 1,
             tags: dict | None = None) -> dict:
    """Roll out ``episodes`` episodes; return (and write to ``out``) the evaluation summary.

    ``tags`` (e.g. ``{"dataset": "B2"}``) are copied into the summary for the tables.

    threads : torch CPU threads per worker. 1 by default: the batched network is small, and on
        cores shared with the simulators more threads made inference ~3x slower (measured).
    """
    from policy.model import policy_metadata

    if not 1 <= episodes <= EPISODES_PER_EVAL_SEED:
        raise ValueError(f"--episodes must be in [1, {EPISODES_PER_EVAL_SEED}], got {episodes}")
    if workers < 1:
        raise ValueError("--workers must be >= 1")
    env_args = robomimic_io.read_env_args(data)
    spec = sim.task_of_env_args(env_args)
    # the file checked before any worker starts; each worker (or the in-process run) builds the model
    meta = policy_metadata(policy_path)
    steps = int(max_steps) if max_steps else spec.max_steps
    workers, envs = worker_layout(episodes, workers, envs_per_worker)
    ids = list(range(episodes))
    chunks = [ids[w::workers] for w in range(workers)]
    if video_episodes and video_dir is None and out is not None:
        video_dir = Path(out).with_suffix("").parent / (Path(out).stem + "_videos")
    jobs = [{"policy": str(policy_path), "env_args": env_args, "task": spec.name, "episodes": c, "seed": seed,
             "max_steps": steps, "envs_per_worker": envs, "device": device, "threads": int(threads),
             "num_inference_steps": num_inference_steps,
             "video_episodes": list(range(video_episodes)), "video_dir": str(video_dir) if video_dir else None}
            for c in chunks]
    t0 = time.perf_counter()
    if workers == 1:
        parts = [run_episodes(jobs[0])]
    else:
        parts = run_in_processes(jobs)
    wall = time.perf_counter() - t0
    results = sorted((r for p in parts for r in p["results"]), key=lambda r: r["episode"])
    successes = sum(r["success"] for r in results)
    policy_s = sum(p["policy_s"] for p in parts)
    env_s = sum(p["env_s"] for p in parts)
    setup_s = sum(p["setup_s"] for p in parts)
    env_steps = sum(p["env_steps"] for p in parts)
    summary = {
        "task": spec.name,
        "policy": str(policy_path),
        "data": str(data),
        "eval_seed": int(seed),
        "train_seed": int(meta["config"]["seed"]),
        "episodes": len(results),
        "successes": int(successes),
        "success_rate": successes / len(results),
        "max_steps": steps,
        "phases": list(phases.phases_of(spec.name)),
        "failures": {name: sum(r["failure"] == name for r in results) for name in phases.FAILURE_CLASSES},
        "per_episode": results,
        "wall_s": wall,
        "env_steps": env_steps,
        "env_steps_per_s": env_steps / wall if wall > 0 else None,
        "env_steps_per_s_per_worker": env_steps / (policy_s + env_s) if policy_s + env_s > 0 else None,
        "policy_time_share": policy_s / (policy_s + env_s) if policy_s + env_s > 0 else None,
        "policy_over_env_time": policy_s / env_s if env_s > 0 else None,
        "policy_s": policy_s,
        "env_s": env_s,
        "env_setup_s": setup_s,
        "inference_calls": sum(p["inference_calls"] for p in parts),
        "workers": workers,
        "envs_per_worker": envs,
        "num_inference_steps": num_inference_steps or meta["config"]["num_inference_steps"],
        "training_step": meta.get("step"),
        "notes": [n for p in parts for n in p["notes"]],
        "tags": dict(tags or {}),
    }
    if out is not None:
        write_json(out, summary)
    return summary
