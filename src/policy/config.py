"""Every hyperparameter of the CNN Diffusion Policy, in one dataclass.

``PolicyConfig()`` is the CPU default: the recipe that ``benchmarks/recipe_study.py`` found best per
CPU-minute (a 32/64/128 UNet predicting the clean action sequence, batch 64, lr 1e-3 with a short
warm-up; docs/studies.md, "Recipe study"); ``PolicyConfig.paper()`` is the
configuration of Chi et al. (2023) for low-dimensional observations. ``from_dict`` / ``to_dict``
make any field overridable from YAML or ``--set key=value``; an unknown field is an error that
names it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from tsdcore.cameras import CAMERAS, image_key

DEFAULT_OBS_KEYS = ("object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")

@dataclass
class PolicyConfig:
    """Hyperparameters of training and inference.

    Observation / action windows (all lengths in control steps at 20 Hz)
    ---------------------------------------------------------------------
    obs_keys : low-dim observation keys concatenated (in this order) into the observation
        vector. For two-arm tasks the ``robot1_`` equivalents of every ``robot0_`` key are added
        (see ``resolved_obs_keys``).
    horizon : length of the predicted action sequence (steps).
    n_obs_steps : observation frames the policy is conditioned on (the current one and
        ``n_obs_steps - 1`` before it).
    n_action_steps : actions executed per inference, starting at the current step.
    rotations : how orientations enter the observation vector: ``"quaternion"`` as recorded, or
        ``"rotation_6d"``, every quaternion replaced by the first two columns of its rotation
        matrix (continuous where robosuite's quaternion signs flip; :mod:`policy.rotations`).

    Observations
    ------------
    observations : ``"low_dim"`` (the ``obs_keys`` vector only) or ``"image"`` (the ``obs_keys``
        vector and, per frame, the features of each camera's image; the demo file must hold
        ``obs/<camera>_image``, :mod:`tsdpipe.datasets.images`).
    cameras : the cameras an image policy sees, one encoder each (ignored for ``low_dim``).
    image_encoder : ``"small_cnn"`` (CPU runs) or ``"resnet18"`` (ResNet-18 with GroupNorm, the
        paper's), both ending in a spatial softmax (:mod:`policy.vision`).
    crop_size : side of the image crop the encoder sees (pixels): random in training, centred in
        rollouts.
    image_features : features per camera and frame, concatenated to the observation vector.

    Network (1-D temporal conditional UNet)
    ---------------------------------------
    down_dims : channels of each UNet level (the sequence is halved between levels).
    kernel_size : temporal convolution kernel (steps).
    n_groups : GroupNorm groups.
    diffusion_step_embed_dim : width of the sinusoidal diffusion-step embedding (features).
    Conditioning: FiLM (per-channel scale and bias) from [step embedding ⊕ flattened
    normalized observation window of ``n_obs_steps`` frames] ("global conditioning").

    Diffusion
    ---------
    num_train_timesteps : DDPM noise levels used in training.
    beta_schedule : diffusers beta schedule name.
    prediction_type : what the network predicts ("epsilon" or "sample").
    clip_sample : clip the denoised sample to [-1, 1] (the normalized action range).
    num_inference_steps : DDIM denoising steps at inference.
    ddim_eta : DDIM stochasticity (0 = deterministic given the initial noise).

    EMA (power-law warm-up: decay = 1 - (1 + step / ema_inv_gamma) ** -ema_power,
    clamped to [ema_min_decay, ema_max_decay])
    ---------------------------------------------------------------------------------
    ema_power, ema_inv_gamma, ema_min_decay, ema_max_decay : as in the formula (unitless).
    ema_update_after_step : optimizer steps before the EMA starts averaging (it copies until then).

    Optimisation
    ------------
    lr : peak AdamW learning rate (per step).
    weight_decay : AdamW decoupled weight decay.
    betas : AdamW (beta1, beta2).
    lr_warmup_steps : linear warm-up from 0 to ``lr`` (optimizer steps).
    lr_schedule : "cosine" (to 0 at ``train_steps``) or "constant" (after warm-up).
    batch_size : windows per optimizer step.
    train_steps : optimizer steps in total.
    grad_clip_norm : gradient-norm clip (0 = none).

    Bookkeeping
    -----------
    checkpoint_every : optimizer steps between resumable checkpoints (0 = only at the end).
    log_every : steps per point of the loss curve (mean loss over those steps).
    seed : seed of initialisation, data sampling and diffusion noise.
    device : "auto" (CUDA when present, else CPU), "cpu", "cuda", "cuda:1"...
    num_threads : torch CPU threads (0 = leave torch's default).
    """

    obs_keys: tuple[str, ...] = DEFAULT_OBS_KEYS
    horizon: int = 16
    n_obs_steps: int = 2
    n_action_steps: int = 8
    rotations: str = "quaternion"
    observations: str = "low_dim"
    cameras: tuple[str, ...] = CAMERAS
    image_encoder: str = "small_cnn"
    crop_size: int = 76
    image_features: int = 64

    down_dims: tuple[int, ...] = (32, 64, 128)
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int = 128

    num_train_timesteps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "sample"
    clip_sample: bool = True
    num_inference_steps: int = 10
    ddim_eta: float = 0.0

    ema_power: float = 0.75
    ema_inv_gamma: float = 1.0
    ema_min_decay: float = 0.0
    ema_max_decay: float = 0.9999
    ema_update_after_step: int = 0

    lr: float = 1e-3
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.95, 0.999)
    lr_warmup_steps: int = 50
    lr_schedule: str = "cosine"
    batch_size: int = 64
    train_steps: int = 1500
    grad_clip_norm: float = 0.0

    checkpoint_every: int = 500
    log_every: int = 50
    seed: int = 0
    device: str = "auto"
    num_threads: int = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def paper(cls, **overrides: Any) -> "PolicyConfig":
        """Chi et al. (2023) low-dim CNN settings: 256/512/1024 UNet, lr 1e-4, batch 256."""
        base = dict(down_dims=(256, 512, 1024), prediction_type="epsilon", diffusion_step_embed_dim=256, lr=1e-4,
                    lr_warmup_steps=500, batch_size=256, train_steps=500_000,
                    checkpoint_every=10_000, log_every=500, num_inference_steps=100)
        base.update(overrides)
        return cls.from_dict(base)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, values: Mapping[str, Any] | None, base: "PolicyConfig | None" = None) -> "PolicyConfig":
        """A config from ``base`` (default: CPU defaults) with ``values`` overriding fields.

        ValueError naming the key for an unknown field or a value of the wrong kind.
        """
        values = dict(values or {})
        if "preset" in values:
            preset = values.pop("preset")
            if preset == "paper":
                base = cls.paper()
            elif preset in ("cpu", "default"):
                base = cls()
            else:
                raise ValueError(f"unknown config preset {preset!r} (known: 'cpu', 'paper')")
        from tsdcore.settings import from_mapping

        cfg = from_mapping(cls, values, what="policy config", base=base if base is not None else cls())
        cfg.validate()
        return cfg

    def replace(self, **values: Any) -> "PolicyConfig":
        return type(self).from_dict(values, base=self)

    def to_dict(self) -> dict[str, Any]:
        """JSON/YAML-friendly dict (tuples become lists)."""
        out = {}
        for k, v in dataclasses.asdict(self).items():
            out[k] = list(v) if isinstance(v, tuple) else v
        return out

    def validate(self) -> None:
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ValueError(f"policy config: {msg}")

        need(len(self.obs_keys) > 0, "obs_keys must not be empty")
        need(self.n_obs_steps >= 1, "n_obs_steps must be >= 1")
        need(self.n_action_steps >= 1, "n_action_steps must be >= 1")
        need(self.n_obs_steps - 1 + self.n_action_steps <= self.horizon,
             "n_obs_steps - 1 + n_action_steps must be <= horizon")
        need(len(self.down_dims) >= 1, "down_dims must not be empty")
        need(self.horizon % (2 ** (len(self.down_dims) - 1)) == 0,
             f"horizon ({self.horizon}) must be divisible by 2**(len(down_dims)-1)")
        need(all(d % self.n_groups == 0 for d in self.down_dims), "down_dims must be multiples of n_groups")
        need(self.kernel_size % 2 == 1, "kernel_size must be odd")
        need(self.diffusion_step_embed_dim % 2 == 0, "diffusion_step_embed_dim must be even")
        need(self.prediction_type in ("epsilon", "sample"), "prediction_type must be 'epsilon' or 'sample'")
        need(1 <= self.num_inference_steps <= self.num_train_timesteps,
             "num_inference_steps must be in [1, num_train_timesteps]")
        need(self.lr_schedule in ("cosine", "constant"), "lr_schedule must be 'cosine' or 'constant'")
        need(self.rotations in ("quaternion", "rotation_6d"), "rotations must be 'quaternion' or 'rotation_6d'")
        need(self.observations in ("low_dim", "image"), "observations must be 'low_dim' or 'image'")
        if self.observations == "image":
            from policy.vision import ENCODERS

            need(len(self.cameras) > 0 and len(set(self.cameras)) == len(self.cameras),
                 "cameras must name at least one camera, each once")
            need(self.image_encoder in ENCODERS, f"image_encoder must be one of {ENCODERS}")
            need(self.crop_size >= 16, "crop_size must be >= 16 pixels")
            need(self.image_features >= 1, "image_features must be >= 1")
        need(self.batch_size >= 1 and self.train_steps >= 0, "batch_size >= 1 and train_steps >= 0")
        need(self.log_every >= 1, "log_every must be >= 1")
        need(self.checkpoint_every >= 0, "checkpoint_every must be >= 0")
        need(0.0 <= self.ema_min_decay <= self.ema_max_decay <= 1.0, "0 <= ema_min_decay <= ema_max_decay <= 1")
        need(len(self.betas) == 2, "betas must have two values")

    # ------------------------------------------------------------------ helpers
    @property
    def image_keys(self) -> tuple[str, ...]:
        """The demo file's image observations an image policy reads (none for ``low_dim``)."""
        return tuple(image_key(camera) for camera in self.cameras) if self.observations == "image" else ()

    def resolved_obs_keys(self, n_arms: int = 1) -> list[str]:
        """``obs_keys`` plus, for each further arm, the ``robotN_`` equivalents of ``robot0_`` keys."""
        keys = list(self.obs_keys)
        for arm in range(1, n_arms):
            for k in self.obs_keys:
                if k.startswith("robot0_"):
                    extra = f"robot{arm}_" + k[len("robot0_"):]
                    if extra not in keys:
                        keys.append(extra)
        return keys

    def ema_decay(self, step: int) -> float:
        """EMA decay after ``step`` optimizer steps (power-law warm-up)."""
        step = step - self.ema_update_after_step - 1
        if step <= 0:
            return 0.0
        value = 1.0 - (1.0 + step / self.ema_inv_gamma) ** -self.ema_power
        return float(min(max(value, self.ema_min_decay), self.ema_max_decay))


def load_config(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> PolicyConfig:
    """CPU defaults, then a YAML file's keys, then ``overrides`` (``--set``)."""
    values: dict[str, Any] = {}
    if path is not None:
        import yaml

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such config file")
        loaded = yaml.safe_load(path.read_text()) or {}
        if not isinstance(loaded, dict):
            raise ValueError(f"{path}: a policy config must be a mapping of keys to values")
        values.update(loaded)
    cfg = PolicyConfig.from_dict(values)
    if overrides:
        cfg = PolicyConfig.from_dict(dict(overrides), base=cfg)
    return cfg
