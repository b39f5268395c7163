"""1-D temporal conditional UNet and the Diffusion Policy built on it.

Shapes: B batch, T_o = n_obs_steps, H = horizon, D observation features, A action features.
The network maps a noisy normalized action sequence (B, H, A), a diffusion step (B,) and a
global condition (B, T_o * (D + K * F)) to predicted noise (B, H, A), where an image policy adds
F features per frame for each of its K cameras (:mod:`policy.vision`; a low-dim policy has K = 0).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

from policy import vision
from policy.config import PolicyConfig


# ---------------------------------------------------------------------- building blocks
class SinusoidalStepEmbedding(nn.Module):
    """Transformer-style sin/cos embedding of the (integer) diffusion step."""

    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / max(half - 1, 1))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.float()[:, None] * self.freqs[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class ConvBlock(nn.Module):
    """Conv1d -> GroupNorm -> Mish."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2)
        self.norm = nn.GroupNorm(n_groups, c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.mish(self.norm(self.conv(x)))


class FiLMResidualBlock(nn.Module):
    """Two ConvBlocks; the first one's output is modulated by FiLM (scale, bias) from ``cond``."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.block1 = ConvBlock(c_in, c_out, kernel_size, n_groups)
        self.block2 = ConvBlock(c_out, c_out, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.c_out = c_out

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.block1(x)
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        h = self.block2(scale * h + bias)
        return h + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """UNet over the time axis with FiLM conditioning in every residual block."""

    def __init__(self, action_dim: int, global_cond_dim: int, down_dims=(64, 128, 256),
                 kernel_size: int = 5, n_groups: int = 8, step_embed_dim: int = 128):
        super().__init__()
        self.step_encoder = nn.Sequential(
            SinusoidalStepEmbedding(step_embed_dim),
            nn.Linear(step_embed_dim, 4 * step_embed_dim),
            nn.Mish(),
            nn.Linear(4 * step_embed_dim, step_embed_dim),
        )
        cond_dim = step_embed_dim + global_cond_dim
        dims = [action_dim, *down_dims]
        pairs = list(zip(dims[:-1], dims[1:]))
        block = lambda i, o: FiLMResidualBlock(i, o, cond_dim, kernel_size, n_groups)  # noqa: E731

        self.down = nn.ModuleList()
        for level, (c_in, c_out) in enumerate(pairs):
            last = level == len(pairs) - 1
            self.down.append(nn.ModuleList([
                block(c_in, c_out), block(c_out, c_out),
                nn.Conv1d(c_out, c_out, 3, stride=2, padding=1) if not last else nn.Identity(),
            ]))
        mid = down_dims[-1]
        self.mid = nn.ModuleList([block(mid, mid), block(mid, mid)])
        self.up = nn.ModuleList()
        # Every up level doubles the length back (one per down level but the last); the
        # finest level's skip is not concatenated.
        for c_in, c_out in reversed(pairs[1:]):
            self.up.append(nn.ModuleList([
                block(2 * c_out, c_in), block(c_in, c_in),
                nn.ConvTranspose1d(c_in, c_in, 4, stride=2, padding=1),
            ]))
        self.final = nn.Sequential(ConvBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
                                   nn.Conv1d(down_dims[0], action_dim, 1))

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        """sample (B, H, A), timestep (B,) or scalar, global_cond (B, C) -> (B, H, A)."""
        x = sample.transpose(1, 2)
        if timestep.dim() == 0:
            timestep = timestep.expand(x.shape[0])
        cond = torch.cat([self.step_encoder(timestep.to(x.device)), global_cond], dim=-1)
        skips = []
        for res1, res2, downsample in self.down:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = res(x, cond)
        for res1, res2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = res2(res1(x, cond), cond)
            x = upsample(x)
        return self.final(x).transpose(1, 2)


# ---------------------------------------------------------------------- normalizer
class MinMaxNormalizer(nn.Module):
    """Per-dimension affine map of the training range to [-1, 1]; stored as buffers.

    A dimension whose range is below ``eps`` (constant in the training set) maps to 0 at its
    training value, shifted without scaling.
    """

    def __init__(self, dim: int, eps: float = 1e-4):
        super().__init__()
        self.eps = eps
        self.register_buffer("scale", torch.ones(dim))
        self.register_buffer("offset", torch.zeros(dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def fit(self, data: np.ndarray | torch.Tensor) -> None:
        x = torch.as_tensor(np.asarray(data), dtype=torch.float64).reshape(-1, self.scale.numel())
        lo, hi = x.min(0).values, x.max(0).values
        span = hi - lo
        const = span < self.eps
        scale = torch.where(const, torch.ones_like(span), 2.0 / torch.where(const, torch.ones_like(span), span))
        offset = torch.where(const, -lo, -1.0 - scale * lo)
        self.scale.copy_(scale.float())
        self.offset.copy_(offset.float())
        self.fitted.fill_(True)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale + self.offset

    def unnormalize(self, y: torch.Tensor) -> torch.Tensor:
        return (y - self.offset) / self.scale


# ---------------------------------------------------------------------- policy
def _scheduler_kwargs(cfg: PolicyConfig) -> dict:
    return dict(num_train_timesteps=cfg.num_train_timesteps, beta_schedule=cfg.beta_schedule,
                clip_sample=cfg.clip_sample, prediction_type=cfg.prediction_type)


class DiffusionPolicy(nn.Module):
    """Normalizers + image encoders (image policies) + conditional UNet + DDPM training loss +
    DDIM sampling."""

    def __init__(self, cfg: PolicyConfig, obs_dim: int, action_dim: int):
        super().__init__()
        from diffusers import DDIMScheduler, DDPMScheduler

        self.cfg = cfg
        self.obs_dim = int(obs_dim)
        self.action_dim = int(action_dim)
        self.obs_normalizer = MinMaxNormalizer(obs_dim)
        self.action_normalizer = MinMaxNormalizer(action_dim)
        frame_features = obs_dim + len(cfg.image_keys) * cfg.image_features
        self.unet = ConditionalUnet1D(action_dim, frame_features * cfg.n_obs_steps, cfg.down_dims,
                                      cfg.kernel_size, cfg.n_groups, cfg.diffusion_step_embed_dim)
        # made after the UNet, so a low-dim policy draws its initial weights as before
        self.image_encoders = nn.ModuleDict(
            {key: vision.make_encoder(cfg.image_encoder, cfg.crop_size, cfg.image_features)
             for key in cfg.image_keys})
        self.train_scheduler = DDPMScheduler(**_scheduler_kwargs(cfg))
        self.sample_scheduler = DDIMScheduler(**_scheduler_kwargs(cfg), set_alpha_to_one=True, steps_offset=0)
        alphas = self.train_scheduler.alphas_cumprod.float()
        self.register_buffer("sqrt_alpha_bar", alphas.sqrt(), persistent=False)
        self.register_buffer("sqrt_one_minus_alpha_bar", (1.0 - alphas).sqrt(), persistent=False)

    @property
    def device(self) -> torch.device:
        return self.obs_normalizer.scale.device

    def fit_normalizers(self, obs: np.ndarray, actions: np.ndarray) -> None:
        self.obs_normalizer.fit(obs)
        self.action_normalizer.fit(actions)

    def _cond(self, obs: torch.Tensor, images: dict | None = None,
              crop_generator: torch.Generator | None = None) -> torch.Tensor:
        """Raw observations (B, >=T_o, D) and, for an image policy, ``images`` {key: (B, >=T_o, H,
        W, 3) uint8} -> the (B, T_o * (D + K * F)) flattened condition: per frame the normalized
        vector, then each camera's features. Crops are random where ``crop_generator`` is given."""
        obs = obs[:, : self.cfg.n_obs_steps]
        frames = [self.obs_normalizer.normalize(obs)]
        if self.image_encoders:
            missing = [key for key in self.image_encoders if images is None or key not in images]
            if missing:
                raise KeyError(f"an image policy needs the images {missing[0]!r}")
            for key, encoder in self.image_encoders.items():
                x = torch.as_tensor(images[key], device=self.device)[:, : self.cfg.n_obs_steps]
                x = vision.crop(vision.to_float(x), self.cfg.crop_size, crop_generator)
                frames.append(encoder(x).reshape(*obs.shape[:2], -1))
        return torch.cat(frames, dim=-1).reshape(obs.shape[0], -1)

    def compute_loss(self, batch: dict, generator: torch.Generator | None = None) -> torch.Tensor:
        """MSE of the predicted noise (or sample) for random diffusion steps.

        batch : {"obs": (B, T_o, D), "action": (B, H, A)} raw (unnormalized) tensors, and for an
            image policy "images": {key: (B, T_o, H, W, 3) uint8}.
        generator : source of the noise, the steps and the image crops (on the model's device).
        """
        obs = batch["obs"].to(self.device, torch.float32)
        action = self.action_normalizer.normalize(batch["action"].to(self.device, torch.float32))
        cond = self._cond(obs, batch.get("images"), generator)
        b = action.shape[0]
        noise = torch.randn(action.shape, generator=generator, device=self.device)
        t = torch.randint(0, self.cfg.num_train_timesteps, (b,), generator=generator, device=self.device)
        return self.denoising_loss(action, cond, noise, t)

    def denoising_loss(self, action: torch.Tensor, cond: torch.Tensor, noise: torch.Tensor,
                       t: torch.Tensor) -> torch.Tensor:
        """The loss of normalized actions (B, H, A) under condition ``cond``, noised with ``noise``
        (B, H, A) to diffusion steps ``t`` (B,): what :meth:`compute_loss` draws at random."""
        # Same as DDPMScheduler.add_noise, without its per-call dtype/device conversions.
        noisy = self.sqrt_alpha_bar[t, None, None] * action + self.sqrt_one_minus_alpha_bar[t, None, None] * noise
        pred = self.unet(noisy, t, cond)
        target = noise if self.cfg.prediction_type == "epsilon" else action
        return F.mse_loss(pred, target)

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, generator=None,
               num_inference_steps: int | None = None, images: dict | None = None) -> torch.Tensor:
        """DDIM-denoise a full (B, H, A) raw action sequence conditioned on ``obs`` (B, T_o, D)
        (and an image policy's ``images``, {key: (B, T_o, H, W, 3) uint8}, centre-cropped).

        generator : one ``torch.Generator`` for the whole batch, or a sequence of B generators,
            one per row, so that a row's noise does not depend on which other rows share the
            batch (rollouts batch a varying set of episodes).
        """
        obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        cond = self._cond(obs, images)
        sched = self.sample_scheduler
        sched.set_timesteps(num_inference_steps or self.cfg.num_inference_steps, device=self.device)
        shape = (obs.shape[0], self.cfg.horizon, self.action_dim)
        x = self._noise(shape, generator)
        for t in sched.timesteps:
            out = self.unet(x, t.to(self.device), cond)
            variance_noise = self._noise(shape, generator) if self.cfg.ddim_eta > 0 else None
            x = sched.step(out, t, x, eta=self.cfg.ddim_eta, variance_noise=variance_noise).prev_sample
        return self.action_normalizer.unnormalize(x)

    def _noise(self, shape: tuple, generator) -> torch.Tensor:
        if generator is None or isinstance(generator, torch.Generator):
            return torch.randn(shape, generator=generator, device=self.device)
        if len(generator) != shape[0]:
            raise ValueError(f"{len(generator)} generators for a batch of {shape[0]}")
        return torch.stack([torch.randn(shape[1:], generator=g, device=self.device) for g in generator])

    @torch.no_grad()
    def predict_action(self, obs_window, generator=None,
                       num_inference_steps: int | None = None, images: dict | None = None) -> torch.Tensor:
        """Actions to execute: (B, T_o, D) raw observation window (and ``images``, as for
        :meth:`sample`) -> (B, n_action_steps, A).

        The executed actions start at the current (last observed) step, index T_o - 1 of the
        predicted horizon.
        """
        seq = self.sample(obs_window, generator, num_inference_steps, images)
        start = self.cfg.n_obs_steps - 1
        return seq[:, start: start + self.cfg.n_action_steps]


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# ---------------------------------------------------------------------- files
POLICY_FORMAT = "tsd-diffusion-policy/2"  # /1 was a pickle (torch.save), no longer read
POLICY_FILE = "policy file"


def resolve_device(name: str = "auto") -> torch.device:
    """"auto" -> CUDA when available, else CPU; anything else as torch spells it."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device {name!r} requested but CUDA is not available")
    return device


def save_policy(path, policy: DiffusionPolicy, obs_keys, env_args: dict | None, step: int,
                quaternion_slices=(), recorded_obs_dim: int | None = None, image_size: int | None = None) -> None:
    """Write a policy file (safetensors): the weights as tensors, everything else as JSON.

    ``quaternion_slices`` (ranges in the vector of recorded observation values, whose length is
    ``recorded_obs_dim``) are the quaternions the policy sees as 6-D rotations
    (:mod:`policy.rotations`); written only where there are any. ``image_size`` (pixels) is the
    side of the images an image policy was trained on, which its rollouts render.
    """
    from policy import tensor_file

    meta = {
        "config": policy.cfg.to_dict(),
        "obs_keys": list(obs_keys),
        "obs_dim": policy.obs_dim,
        "action_dim": policy.action_dim,
        "env_args": env_args,
        "step": int(step),
    }
    if quaternion_slices:
        meta["quaternion_slices"] = [[int(lo), int(hi)] for lo, hi in quaternion_slices]
        meta["recorded_obs_dim"] = int(recorded_obs_dim)
    if policy.image_encoders:
        meta["image_size"] = int(image_size)
    tensor_file.write(path, policy.state_dict(), meta, POLICY_FORMAT)


def _read_policy_file(path) -> tuple[dict, dict, PolicyConfig]:
    """A policy file's tensors, metadata and config, checked up to building the model."""
    from pathlib import Path

    from policy import tensor_file
    from tsdcore import integrity

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such policy file")
    integrity.verify(path)
    state_dict, meta = tensor_file.read(path, POLICY_FORMAT, POLICY_FILE)
    try:
        cfg = PolicyConfig.from_dict(meta["config"])
        int(meta["obs_dim"]), int(meta["action_dim"])
        if not isinstance(meta["obs_keys"], list):
            raise TypeError(f"obs_keys is {type(meta['obs_keys']).__name__}, not a list")
        slices = meta.get("quaternion_slices", [])
        if not (isinstance(slices, list) and all(isinstance(r, list) and len(r) == 2 and
                                                 all(isinstance(i, int) for i in r) for r in slices)):
            raise TypeError("quaternion_slices is not a list of [start, stop] integer pairs")
        if slices:
            int(meta["recorded_obs_dim"])
        if cfg.image_keys:
            int(meta["image_size"])
    except (KeyError, TypeError, ValueError) as err:
        raise _invalid(path, err) from None
    return state_dict, {"format": POLICY_FORMAT, **meta}, cfg


def _invalid(path, err: Exception) -> ValueError:
    return ValueError(f"{path}: not a valid {POLICY_FORMAT} {POLICY_FILE} ({type(err).__name__}: {err})")


def policy_metadata(path) -> dict:
    """A policy file's metadata (config, observation keys, ...), checked as by :func:`load_policy`
    except for the weights' shapes, without building the model (nor importing the schedulers)."""
    return _read_policy_file(path)[1]


def load_policy(path, device: str | torch.device = "auto") -> tuple[DiffusionPolicy, dict]:
    """A trained policy (eval mode, on ``device``) and its file's metadata.

    The file is checked against its ``.sha256`` sidecar (if any), then read as tensors and JSON
    only (:mod:`policy.tensor_file`): a crafted file cannot run code. ValueError naming the file
    for a file of another kind, an old pickle policy, or weights that do not fit the config.
    """
    state_dict, meta, cfg = _read_policy_file(path)
    try:
        policy = DiffusionPolicy(cfg, int(meta["obs_dim"]), int(meta["action_dim"]))
        policy.load_state_dict(state_dict)
    except (KeyError, TypeError, RuntimeError, ValueError) as err:
        raise _invalid(path, err) from None
    policy.to(resolve_device(device) if isinstance(device, str) else device).eval()
    return policy, meta
