"""Sequence windows over a Robomimic-format demonstration file, held in memory.

Every demo (or segment, in files of segments) is one episode. A window is ``horizon``
consecutive steps of actions whose first ``n_obs_steps`` observations condition the policy.
Windows may start up to ``pad_before = n_obs_steps - 1`` steps before an episode and end up to
``pad_after = n_action_steps - 1`` steps after it; those steps repeat the episode's first /
last frame (diffusion_policy's SequenceSampler). An episode too short for even one such window
still yields one window (start ``-pad_before``, padded at the end) and is counted in
``n_short_episodes``.

An episode stored with ``train_anchors`` (a condensed dataset kept as whole demos) keeps only
the windows whose anchor, their last observation (``start + pad_before``), is an anchor frame;
the others serve as context and action targets only. Those without any such window are counted
in ``n_unanchored_episodes``.

An episode stored with ``source_frames`` (a condensed dataset's kept frames joined into one demo)
is one episode like any other: windows run across its joins, their observation history and
action targets joining frames that were not consecutive in the source. ``summary()`` counts those
windows (``windows_across_joins``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from policy.rotations import quaternion_slices, to_features
from tsdcore import robomimic_io, sim


def obs_keys_for(cfg, env_args: dict | None) -> list[str]:
    """The config's observation keys resolved for the task's number of arms."""
    n_arms = 1
    if env_args is not None:
        try:
            n_arms = len(sim.task_of_env_args(env_args).robots)
        except ValueError:
            n_arms = 1
    return cfg.resolved_obs_keys(n_arms)


class SequenceDataset:
    """All windows of a demo file.

    Attributes
    ----------
    obs : (N, D) float32, concatenated observations of every frame of every episode.
    actions : (N, A) float32.
    episode_starts, episode_lengths : (E,) int64 offsets into ``obs`` / ``actions``.
    windows : (W, 3) int64 rows ``(episode_start, episode_length, start)``, ``start`` relative
        to the episode (may be negative: padding before).
    images : {key: (N, H, W, 3) uint8} camera images of every frame (the ``image_keys`` asked for).
    """

    def __init__(self, path: str | Path, obs_keys: Sequence[str], horizon: int, n_obs_steps: int,
                 n_action_steps: int, demo_names: Sequence[str] | None = None, rotations: str = "quaternion",
                 object_layout: Sequence[tuple[str, int]] = (), image_keys: Sequence[str] = ()):
        self.path = Path(path)
        self.obs_keys = list(obs_keys)
        self.horizon = int(horizon)
        self.n_obs_steps = int(n_obs_steps)
        self.n_action_steps = int(n_action_steps)
        self.env_args = robomimic_io.read_env_args(path)
        wanted = set(demo_names) if demo_names is not None else None

        self.image_keys = list(image_keys)
        obs_parts, act_parts, lengths, names, anchors, joins = [], [], [], [], [], []
        image_parts: dict[str, list[np.ndarray]] = {key: [] for key in self.image_keys}
        self.key_dims: dict[str, int] = {}
        self.n_empty_episodes = 0
        for name, demo in robomimic_io.iter_demos(path):
            if wanted is not None and name not in wanted:
                continue
            missing = [k for k in [*self.obs_keys, *self.image_keys] if k not in demo.obs]
            if missing:
                raise KeyError(f"{self.path}: data/{name}/obs has no key {missing[0]!r} "
                               f"(has: {', '.join(sorted(demo.obs))})")
            if demo.num_samples == 0:
                self.n_empty_episodes += 1
                continue
            parts = []
            for k in self.obs_keys:
                v = np.asarray(demo.obs[k], dtype=np.float32).reshape(demo.num_samples, -1)
                if self.key_dims.setdefault(k, v.shape[1]) != v.shape[1]:
                    raise ValueError(f"{self.path}: data/{name}/obs/{k} has {v.shape[1]} features, "
                                     f"other demos {self.key_dims[k]}")
                parts.append(v)
            obs_parts.append(np.concatenate(parts, axis=1))
            for key in self.image_keys:
                image = np.asarray(demo.obs[key])
                first = image_parts[key][0].shape[1:] if image_parts[key] else image.shape[1:]
                if not robomimic_io.is_image(image) or image.shape[1:] != first or first[0] != first[1]:
                    raise ValueError(f"{self.path}: data/{name}/obs/{key} is {image.dtype} {image.shape}, not "
                                     "(T, S, S, 3) uint8 square images of one size")
                image_parts[key].append(image)
            act_parts.append(np.asarray(demo.actions, dtype=np.float32).reshape(demo.num_samples, -1))
            lengths.append(demo.num_samples)
            names.append(name)
            anchors.append(demo.train_anchors)
            joins.append(demo.joins())
        if not lengths:
            raise ValueError(f"{self.path}: no non-empty demos to train on")
        self.demo_names = names
        self.obs = np.concatenate(obs_parts, axis=0)
        # where the recorded quaternions are (policy.rotations); replaced by 6-D rotations if asked
        self.recorded_obs_dim = int(self.obs.shape[1])
        self.quaternion_slices = (quaternion_slices(self.obs_keys, self.key_dims, object_layout)
                                  if rotations == "rotation_6d" else [])
        self.obs = to_features(self.obs, self.quaternion_slices)
        self.actions = np.concatenate(act_parts, axis=0)
        self.images = {key: np.concatenate(parts, axis=0) for key, parts in image_parts.items()}
        sides = {images.shape[1] for images in self.images.values()}
        if len(sides) > 1:
            raise ValueError(f"{self.path}: the cameras' images differ in size ({sorted(sides)} pixels)")
        self.image_size = sides.pop() if sides else None
        self.episode_lengths = np.asarray(lengths, dtype=np.int64)
        self.episode_starts = np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]]).astype(np.int64)
        self.windows, self.n_short_episodes, self.n_unanchored_episodes = self._make_windows(anchors)
        self.joins = np.concatenate(joins)
        self._torch_cache: dict = {}

    # ------------------------------------------------------------------ windows
    @property
    def pad_before(self) -> int:
        return self.n_obs_steps - 1

    @property
    def pad_after(self) -> int:
        return self.n_action_steps - 1

    @property
    def obs_dim(self) -> int:
        return int(self.obs.shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])

    def __len__(self) -> int:
        return int(len(self.windows))

    def _make_windows(self, anchors: Sequence[np.ndarray | None]) -> tuple[np.ndarray, int, int]:
        rows, short, unanchored = [], 0, 0
        for start, length, anchor in zip(self.episode_starts, self.episode_lengths, anchors):
            first = -self.pad_before
            last = int(length) - self.horizon + self.pad_after
            if last < first:
                short += 1
                last = first
            s = np.arange(first, last + 1, dtype=np.int64)
            if anchor is not None:
                s = s[anchor[np.minimum(s + self.pad_before, int(length) - 1)]]
                if not len(s):
                    unanchored += 1
                    continue
            rows.append(np.stack([np.full_like(s, start), np.full_like(s, length), s], axis=1))
        if not rows:
            raise ValueError(f"{self.path}: no training window is anchored at a train_anchors frame")
        return np.concatenate(rows, axis=0), short, unanchored

    def windows_across_joins(self) -> int:
        """Windows whose frames (padding aside) include a join: two frames not consecutive in the
        source demo (:meth:`tsdcore.robomimic_io.Demo.joins`)."""
        if not self.joins.any():
            return 0
        before = np.concatenate([[0], np.cumsum(self.joins)])  # joins before global frame i
        start, length, rel = self.windows.T
        first = start + np.maximum(rel, 0)
        last = start + np.minimum(rel + self.horizon - 1, length - 1)
        return int(np.count_nonzero(before[last] - before[first] > 0))

    def frame_indices(self, window_ids: np.ndarray) -> np.ndarray:
        """(B, horizon) global frame indices of windows, edges repeated."""
        w = self.windows[np.asarray(window_ids, dtype=np.int64)]
        t = w[:, 2:3] + np.arange(self.horizon)[None, :]
        t = np.clip(t, 0, w[:, 1:2] - 1)
        return t + w[:, 0:1]

    def get(self, window_ids) -> dict[str, np.ndarray]:
        """Numpy windows: {"obs": (B, n_obs_steps, D), "action": (B, horizon, A)}, and where the
        dataset has images "images": {key: (B, n_obs_steps, H, W, 3) uint8}."""
        idx = self.frame_indices(np.atleast_1d(window_ids))
        batch = {"obs": self.obs[idx[:, : self.n_obs_steps]], "action": self.actions[idx]}
        if self.images:
            batch["images"] = {key: images[idx[:, : self.n_obs_steps]] for key, images in self.images.items()}
        return batch

    # ------------------------------------------------------------------ fast torch sampling
    def _tensors(self, device: torch.device):
        key = str(device)
        if key not in self._torch_cache:
            self._torch_cache[key] = (
                torch.as_tensor(self.obs, device=device),
                torch.as_tensor(self.actions, device=device),
                torch.as_tensor(self.windows, device=device),
                torch.arange(self.horizon, device=device),
                {name: torch.as_tensor(images, device=device) for name, images in self.images.items()},
            )
        return self._torch_cache[key]

    def sample_batch(self, batch_size: int, generator: torch.Generator,
                     device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        """A batch of windows drawn uniformly (with replacement) by a CPU ``generator``.

        The draw happens on the CPU generator (so it is the same on any device); the gather
        runs on ``device`` where the data is cached.
        """
        device = torch.device(device)
        obs, actions, windows, steps, images = self._tensors(device)
        ids = torch.randint(0, len(self.windows), (batch_size,), generator=generator).to(device)
        w = windows[ids]
        t = torch.minimum(torch.clamp(w[:, 2:3] + steps[None, :], min=0), w[:, 1:2] - 1) + w[:, 0:1]
        batch = {"obs": obs[t[:, : self.n_obs_steps]], "action": actions[t]}
        if images:
            batch["images"] = {key: frames[t[:, : self.n_obs_steps]] for key, frames in images.items()}
        return batch

    def summary(self) -> dict:
        return {
            "path": str(self.path),
            "episodes": int(len(self.episode_lengths)),
            "frames": int(len(self.obs)),
            "windows": int(len(self.windows)),
            "short_episodes": int(self.n_short_episodes),
            "unanchored_episodes": int(self.n_unanchored_episodes),
            "windows_across_joins": self.windows_across_joins(),
            "empty_episodes": int(self.n_empty_episodes),
            "obs_keys": self.obs_keys,
            "quaternions_as_rotation_6d": len(self.quaternion_slices),
            "image_keys": self.image_keys,
            "image_size": self.image_size,
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
        }
