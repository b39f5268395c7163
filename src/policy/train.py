"""Training loop: deterministic for a seed on CPU, resumable exactly from its checkpoints.

Outputs in ``out_dir``:
  checkpoint.pt  every ``checkpoint_every`` steps (atomic): model, EMA, optimizer, LR schedule,
                 RNG states (torch, numpy, python, data and noise generators), step, losses
                 (safetensors + JSON, see ``write_checkpoint``; no pickle).
  policy.pt      the final EMA policy (safetensors + JSON, see ``model.save_policy``).
  train.json     steps, samples/s, wall time, final loss, loss curve, timing shares, config.
"""

from __future__ import annotations

import copy
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from policy.config import PolicyConfig
from policy.data import SequenceDataset, obs_keys_for
from policy import tensor_file
from policy.model import DiffusionPolicy, count_parameters, resolve_device, save_policy
from tsdcore import integrity, robomimic_io, sim
from tsdcore.cli_util import write_json

CHECKPOINT = "checkpoint.pt"
POLICY = "policy.pt"
TRAIN_JSON = "train.json"


class EMA:
    """Exponential moving average of a module's parameters (power-law warm-up decay)."""

    def __init__(self, model: torch.nn.Module, cfg: PolicyConfig):
        self.cfg = cfg
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay = 0.0

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int) -> None:
        self.decay = self.cfg.ema_decay(step)
        ema_params = list(self.model.parameters())
        params = [p.detach() for p in model.parameters()]
        if self.decay == 0.0:
            torch._foreach_copy_(ema_params, params)
        else:
            torch._foreach_lerp_(ema_params, params, 1.0 - self.decay)
        for eb, b in zip(self.model.buffers(), model.buffers()):
            eb.copy_(b)


def lr_lambda(cfg: PolicyConfig) -> Callable[[int], float]:
    """LR multiplier after ``step`` scheduler steps: linear warm-up, then cosine (or constant)."""
    warm, total = cfg.lr_warmup_steps, max(cfg.train_steps, 1)

    def f(step: int) -> float:
        if step < warm:
            return (step + 1) / warm  # first step is already non-zero
        if cfg.lr_schedule == "constant":
            return 1.0
        progress = (step - warm) / max(total - warm, 1)
        return max(0.0, 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0))))

    return f


CHECKPOINT_FORMAT = "tsd-diffusion-policy-checkpoint/1"
CHECKPOINT_FILE = "training checkpoint"


def write_checkpoint(path: Path, state: dict) -> None:
    """Write a checkpoint (safetensors): model, EMA, optimizer tensors and RNG byte states as
    tensors; config, step, losses, scheduler, optimizer groups and numpy/python RNG as JSON.

    ``state`` has the keys :func:`read_checkpoint` returns.
    """
    tensors = {**tensor_file.prefixed(state["model"], "model"), **tensor_file.prefixed(state["ema"], "ema")}
    optimizer_values = {}
    for index, entry in state["optimizer"]["state"].items():
        for name, value in entry.items():
            if torch.is_tensor(value):
                tensors[f"optimizer/{index}/{name}"] = value
            else:
                optimizer_values.setdefault(str(index), {})[name] = value
    rng = state["rng"]
    for name in ("torch", "data", "noise", "cuda"):
        if rng.get(name) is not None:
            tensors[f"rng/{name}"] = rng[name]
    numpy_name, numpy_keys, pos, has_gauss, cached_gaussian = rng["numpy"]
    version, python_state, gauss_next = rng["python"]
    meta = {
        **{k: state[k] for k in ("config", "data_sha256", "step", "losses", "wall_s", "scheduler")},
        "optimizer_param_groups": state["optimizer"]["param_groups"],
        "optimizer_values": optimizer_values,
        "rng": {"numpy": [numpy_name, numpy_keys.tolist(), int(pos), int(has_gauss), float(cached_gaussian)],
                "python": [version, list(python_state), gauss_next],
                "noise_device": rng["noise_device"]},
    }
    tensor_file.write(path, tensors, meta, CHECKPOINT_FORMAT)


def read_checkpoint(path: str | Path) -> dict:
    """A checkpoint written by :func:`write_checkpoint`, as the dict it was written from.

    ValueError naming the file for a file of another kind (an old pickle checkpoint included:
    it is refused unopened) or one with missing entries.
    """
    tensors, meta = tensor_file.read(path, CHECKPOINT_FORMAT, CHECKPOINT_FILE)
    try:
        optimizer_state: dict[int, dict] = {}
        for key, value in tensor_file.unprefixed(tensors, "optimizer").items():
            index, name = key.split("/", 1)
            optimizer_state.setdefault(int(index), {})[name] = value
        for index, values in meta["optimizer_values"].items():
            optimizer_state.setdefault(int(index), {}).update(values)
        groups = [{**g, "betas": tuple(g["betas"])} if "betas" in g else g for g in meta["optimizer_param_groups"]]
        numpy_name, numpy_keys, pos, has_gauss, cached_gaussian = meta["rng"]["numpy"]
        version, python_state, gauss_next = meta["rng"]["python"]
        rng = {name: tensors.get(f"rng/{name}") for name in ("torch", "data", "noise", "cuda")}
        rng.update(numpy=(str(numpy_name), np.asarray(numpy_keys, dtype=np.uint32), int(pos), int(has_gauss),
                          float(cached_gaussian)),
                   python=(int(version), tuple(int(v) for v in python_state), gauss_next),
                   noise_device=str(meta["rng"]["noise_device"]))
        missing = [name for name in ("torch", "data", "noise") if rng[name] is None]
        if missing:
            raise KeyError(f"rng/{missing[0]}")
        return {
            **{k: meta[k] for k in ("config", "data_sha256", "step", "losses", "wall_s", "scheduler")},
            "model": tensor_file.unprefixed(tensors, "model"),
            "ema": tensor_file.unprefixed(tensors, "ema"),
            "optimizer": {"state": optimizer_state, "param_groups": groups},
            "rng": rng,
        }
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: not a complete {CHECKPOINT_FORMAT} {CHECKPOINT_FILE} "
                         f"(missing or malformed {err})") from None


def _config_diff(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def resumable(out_dir: str | Path, cfg: PolicyConfig, data: str | Path) -> tuple[bool, str]:
    """Whether ``out_dir`` holds a checkpoint of this very config and data file, and why not."""
    ckpt_path = Path(out_dir) / CHECKPOINT
    if not ckpt_path.is_file():
        return False, "no checkpoint"
    try:
        checkpoint = read_checkpoint(ckpt_path)
    except ValueError as err:
        return False, f"checkpoint not usable: {err}"
    diff = _config_diff(checkpoint["config"], cfg.to_dict())
    if diff:
        return False, f"checkpoint config differs in {', '.join(diff)}"
    if checkpoint.get("data_sha256") != integrity.digest(data):
        return False, f"checkpoint was trained on other data than {data}"
    return True, f"resuming from step {checkpoint['step']}"


@dataclass
class TrainingState:
    """Everything a training step changes, and so everything a checkpoint holds."""

    policy: DiffusionPolicy
    ema: EMA
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    data_gen: torch.Generator
    noise_gen: torch.Generator
    device: torch.device
    step: int = 0
    losses: list[float] = field(default_factory=list)
    wall_before_s: float = 0.0


@dataclass
class StepTimes:
    """Seconds spent per part of the training steps of this run."""

    data: float = 0.0
    forward_backward: float = 0.0
    optimizer_ema: float = 0.0

    def shares(self) -> dict:
        timed = self.data + self.forward_backward + self.optimizer_ema
        share = (lambda t: t / timed if timed else None)
        return {"data": share(self.data), "forward_backward": share(self.forward_backward),
                "optimizer_ema": share(self.optimizer_ema),
                "outside_forward_backward": share(self.data + self.optimizer_ema)}


def _resume_checkpoint(ckpt_path: Path, cfg: PolicyConfig, data: str | Path) -> dict:
    """The checkpoint to resume from; an error unless it is of this config and data file."""
    if not ckpt_path.is_file():
        raise FileNotFoundError(f"{ckpt_path}: no checkpoint to resume from")
    checkpoint = read_checkpoint(ckpt_path)
    diff = _config_diff(checkpoint["config"], cfg.to_dict())
    if diff:
        raise ValueError(f"--resume with a config that differs from the checkpoint's in: {', '.join(diff)}")
    if checkpoint.get("data_sha256") != integrity.digest(data):
        raise ValueError(f"--resume: {ckpt_path} was trained on other data than {data}")
    return checkpoint


def _fresh_state(cfg: PolicyConfig, dataset: SequenceDataset, device: torch.device) -> TrainingState:
    """Seeded model, EMA, optimizer, LR schedule and generators at step 0."""
    random.seed(cfg.seed)
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    policy = DiffusionPolicy(cfg, dataset.obs_dim, dataset.action_dim)
    policy.fit_normalizers(dataset.obs, dataset.actions)
    policy.to(device).train()
    ema = EMA(policy, cfg)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=cfg.lr, betas=tuple(cfg.betas),
                                  weight_decay=cfg.weight_decay, fused=True)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_lambda(cfg))
    return TrainingState(policy, ema, optimizer, scheduler, data_gen=torch.Generator().manual_seed(cfg.seed),
                         noise_gen=torch.Generator(device=device).manual_seed(cfg.seed + 1), device=device)


def _restore(state: TrainingState, checkpoint: dict, cfg: PolicyConfig) -> None:
    """Load a checkpoint into ``state`` (and the global RNGs), so the next step is the one it stopped before."""
    state.policy.load_state_dict(checkpoint["model"])
    state.ema.model.load_state_dict(checkpoint["ema"])
    state.optimizer.load_state_dict(checkpoint["optimizer"])
    state.scheduler.load_state_dict(checkpoint["scheduler"])
    rng = checkpoint["rng"]
    torch.set_rng_state(rng["torch"])
    np.random.set_state(rng["numpy"])
    random.setstate(rng["python"])
    state.data_gen.set_state(rng["data"])
    if rng.get("noise_device") == str(state.device):
        state.noise_gen.set_state(rng["noise"])
    else:  # resumed on another device kind: continue, but no longer bit-exact
        state.noise_gen.manual_seed(cfg.seed + 1 + checkpoint["step"])
    if state.device.type == "cuda" and rng.get("cuda") is not None:
        torch.cuda.set_rng_state(rng["cuda"], state.device)
    state.step = int(checkpoint["step"])
    state.losses = list(checkpoint["losses"])
    state.wall_before_s = float(checkpoint.get("wall_s", 0.0))


def _checkpoint_of(state: TrainingState, cfg: PolicyConfig, data_sha256: str, wall_s: float) -> dict:
    """The dict :func:`write_checkpoint` writes, from the current state."""
    device = state.device
    return {
        "config": cfg.to_dict(),
        "data_sha256": data_sha256,
        "step": state.step,
        "model": state.policy.state_dict(),
        "ema": state.ema.model.state_dict(),
        "optimizer": state.optimizer.state_dict(),
        "scheduler": state.scheduler.state_dict(),
        "rng": {
            "torch": torch.get_rng_state(),
            "numpy": np.random.get_state(),
            "python": random.getstate(),
            "data": state.data_gen.get_state(),
            "noise": state.noise_gen.get_state(),
            "noise_device": str(device),
            "cuda": torch.cuda.get_rng_state(device) if device.type == "cuda" else None,
        },
        "losses": state.losses,
        "wall_s": wall_s,
    }


def _step(state: TrainingState, cfg: PolicyConfig, dataset: SequenceDataset, times: StepTimes) -> float:
    """One optimizer step on a fresh batch, then the EMA update; returns the batch loss."""
    sync = (lambda: torch.cuda.synchronize(state.device)) if state.device.type == "cuda" else (lambda: None)
    t0 = time.perf_counter()
    batch = dataset.sample_batch(cfg.batch_size, state.data_gen, state.device)
    sync()
    t1 = time.perf_counter()
    loss = state.policy.compute_loss(batch, state.noise_gen)
    state.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    sync()
    t2 = time.perf_counter()
    if cfg.grad_clip_norm > 0:
        torch.nn.utils.clip_grad_norm_(state.policy.parameters(), cfg.grad_clip_norm)
    state.optimizer.step()
    state.scheduler.step()
    state.step += 1
    state.ema.update(state.policy, state.step)
    value = float(loss.detach())
    t3 = time.perf_counter()
    times.data += t1 - t0
    times.forward_backward += t2 - t1
    times.optimizer_ema += t3 - t2
    state.losses.append(value)
    return value


def cpu_kind(cpuinfo: str) -> str | None:
    """The first processor's model name with its family and model numbers from ``/proc/cpuinfo``'s
    text (e.g. ``AMD EPYC (family 25, model 1)``): one model name may cover several kinds of CPU.
    None where the text names no model."""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if not key and fields:
            break  # the first processor's block is enough
        fields.setdefault(key, value.strip())
    if "model name" not in fields:
        return None
    numbers = [f"{name} {fields[key]}" for name, key in (("family", "cpu family"), ("model", "model")) if key in fields]
    return fields["model name"] + (f" ({', '.join(numbers)})" if numbers else "")


def cpu_model() -> str:
    """This machine's :func:`cpu_kind` (``platform.processor()`` where there is no
    ``/proc/cpuinfo``): trainings are bit-identical for a seed on one kind of CPU only, so
    train.json says which one made it."""
    import platform

    try:
        kind = cpu_kind(Path("/proc/cpuinfo").read_text())
    except OSError:
        kind = None
    return kind or platform.processor() or "unknown"


def _loss_curve(losses: list[float], every: int) -> list[list[float]]:
    """[[last step of each block of ``every`` steps, mean loss of the block], ...]."""
    return [[min(i + every, len(losses)), float(np.mean(losses[i:i + every]))] for i in range(0, len(losses), every)]


def train(cfg: PolicyConfig, data: str | Path, out_dir: str | Path, *, resume: bool = False,
          progress: bool = True, step_callback: Callable[[int, float], None] | None = None,
          stop_after_s: float | None = None, stop_at_step: int | None = None) -> dict:
    """Train a policy on a demo file; return the train.json summary.

    stop_at_step : stop cleanly once ``stop_at_step`` optimizer steps are done, writing
        checkpoint.pt and policy.pt (the EMA policy at that step); ``resume=True`` later continues
        bit-exactly towards ``cfg.train_steps`` (benchmarks/recipe_study.py snapshots this way).

    step_callback : called as ``f(step, loss)`` after every completed optimizer step (after the
        step's checkpoint, if any) - tests use it to interrupt a run.
    """
    from tqdm import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = out_dir / CHECKPOINT
    checkpoint = _resume_checkpoint(ckpt_path, cfg, data) if resume else None

    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    device = resolve_device(cfg.device)
    env_args = robomimic_io.read_env_args(data)
    obs_keys = obs_keys_for(cfg, env_args)
    # the object observation's parts, from robosuite, where its quaternions are to be converted
    layout = (sim.object_layout_for(env_args) if cfg.rotations == "rotation_6d" and "object" in obs_keys
              else ())
    dataset = SequenceDataset(data, obs_keys, cfg.horizon, cfg.n_obs_steps, cfg.n_action_steps,
                              rotations=cfg.rotations, object_layout=layout, image_keys=cfg.image_keys)
    if dataset.image_size is not None and dataset.image_size < cfg.crop_size:
        raise ValueError(f"{data}: its images are {dataset.image_size} pixels wide, under crop_size {cfg.crop_size}")
    state = _fresh_state(cfg, dataset, device)
    if checkpoint is not None:
        _restore(state, checkpoint, cfg)
    data_sha256 = integrity.digest(data)
    last_step = cfg.train_steps if stop_at_step is None else min(cfg.train_steps, stop_at_step)

    times, first_step = StepTimes(), state.step
    bar = tqdm(total=cfg.train_steps, initial=state.step, desc="train", unit="step", disable=not progress,
               mininterval=1.0, dynamic_ncols=True)
    t_start = time.perf_counter()
    elapsed = (lambda: state.wall_before_s + (time.perf_counter() - t_start))
    try:
        while state.step < last_step:
            value = _step(state, cfg, dataset, times)
            step = state.step
            if step % cfg.log_every == 0 or step == cfg.train_steps:
                recent = state.losses[-cfg.log_every:]
                bar.set_postfix(loss=f"{sum(recent) / len(recent):.4f}", lr=f"{state.scheduler.get_last_lr()[0]:.2e}")
            bar.update(1)
            if cfg.checkpoint_every and step % cfg.checkpoint_every == 0 and step < cfg.train_steps:
                write_checkpoint(ckpt_path, _checkpoint_of(state, cfg, data_sha256, elapsed()))
            if step_callback is not None:
                step_callback(step, value)
            if stop_after_s is not None and time.perf_counter() - t_start >= stop_after_s:
                break
    finally:
        bar.close()
    loop_s = time.perf_counter() - t_start
    write_checkpoint(ckpt_path, _checkpoint_of(state, cfg, data_sha256, elapsed()))
    save_policy(out_dir / POLICY, state.ema.model, obs_keys, env_args, state.step,
                quaternion_slices=dataset.quaternion_slices, recorded_obs_dim=dataset.recorded_obs_dim,
                image_size=dataset.image_size)
    integrity.record(out_dir / POLICY)

    steps_this_run = state.step - first_step
    rate = (lambda n: n / loop_s if steps_this_run > 0 and loop_s > 0 else None)
    curve = _loss_curve(state.losses, cfg.log_every)
    summary = {
        "steps": state.step,
        "steps_this_run": steps_this_run,
        "stopped_early": state.step < cfg.train_steps,
        "resumed_from_step": int(checkpoint["step"]) if checkpoint is not None else None,
        "batch_size": cfg.batch_size,
        "samples_per_s": rate(steps_this_run * cfg.batch_size),
        "steps_per_s": rate(steps_this_run),
        "wall_s": state.wall_before_s + loop_s,
        "wall_s_this_run": loop_s,
        "time_share": times.shares(),
        "final_loss": curve[-1][1] if curve else None,
        "loss_curve": curve,
        "loss_curve_every": cfg.log_every,
        "ema_decay_final": state.ema.decay,
        "device": str(device),
        "cpu": cpu_model(),
        "torch_threads": torch.get_num_threads(),
        "parameters": count_parameters(state.policy.unet),
        "image_encoder_parameters": count_parameters(state.policy.image_encoders),
        "dataset": dataset.summary(),
        "config": cfg.to_dict(),
    }
    write_json(out_dir / TRAIN_JSON, summary)
    return summary
