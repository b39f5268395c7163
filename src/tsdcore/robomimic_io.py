"""The one place that reads and writes Robomimic's HDF5 demonstration layout.

Layout (robomimic v0.3 / v1.5 datasets)::

    data/                      attrs: env_args (JSON str), total (int, sum of num_samples)
      demo_0/                  attrs: num_samples (int), model_file (MJCF XML str), + provenance
        actions   (T, A) float
        rewards   (T,)   float
        dones     (T,)   int
        states    (T, S) float   flattened MuJoCo state before each action
        obs/<key>       (T, ...)  observation before each action; camera images as
                                  obs/<camera>_image (T, H, W, 3) uint8, upright, one
                                  gzip-compressed chunk per frame
        next_obs/<key>  (T, ...)  observation after each action
      demo_1/ ...
    mask/train, mask/valid     arrays of demo names (bytes), robomimic "filter keys"

Demos are named ``demo_0 ... demo_{N-1}`` contiguously (diffusion_policy's loader iterates
them by index). Files are written atomically: a temporary file next to the target is renamed
into place only once it is complete, so a reader never sees a partial file.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import h5py
import numpy as np

from tsdcore import integrity

DEMO_NAME = re.compile(r"^demo_(\d+)$")


@dataclass
class Demo:
    """One demonstration: T (observation, action) samples.

    Attributes
    ----------
    actions : (T, A) array, controller inputs in [-1, 1].
    states : (T, S) array, flattened MuJoCo state before each action.
    obs, next_obs : dict of (T, ...) arrays keyed by observation name.
    rewards : (T,) array.
    dones : (T,) int array, 1 on the last sample.
    model_file : MJCF XML of the scene the demo was recorded in (recorded demos name robosuite's
        assets relative to the robosuite package: ``sim.model_xml``).
    attrs : extra per-demo HDF5 attributes (provenance: source demo, frame range, ...).
    train_anchors : (T,) bool array or None. Where given (``data/<demo>/train_anchors``), only
        these frames may anchor a training window (be its last observation): a condensed dataset
        stored as whole demos (``datasets.layout: whole_demos``). None: every frame may.
    source_frames : (T,) int array or None. Where given (``data/<demo>/source_frames``), the frame
        of the source demo each frame is (a condensed dataset whose kept frames are joined,
        ``datasets.layout: joined``); a join is where it steps by more than 1.
    """

    actions: np.ndarray
    states: np.ndarray
    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    rewards: np.ndarray
    dones: np.ndarray
    model_file: str = ""
    attrs: dict = field(default_factory=dict)
    train_anchors: np.ndarray | None = None
    source_frames: np.ndarray | None = None

    @property
    def num_samples(self) -> int:
        return int(len(self.actions))

    def joins(self) -> np.ndarray:
        """(T,) bool: True at a frame whose successor is not the next frame of the source demo
        (never for a demo without ``source_frames``)."""
        out = np.zeros(self.num_samples, dtype=bool)
        if self.source_frames is not None and self.num_samples > 1:
            out[:-1] = np.diff(np.asarray(self.source_frames, dtype=np.int64)) != 1
        return out


def open_file(path: str | Path, mode: str = "r") -> h5py.File:
    """Open an HDF5 file; a missing, non-HDF5 or corrupted file is an error naming the path.

    Read mode checks the file against its ``.sha256`` sidecar first and refuses one that links
    to other files (:mod:`tsdcore.integrity`).
    """
    path = Path(path)
    if mode == "r" and not path.is_file():
        raise FileNotFoundError(f"{path}: no such demo file")
    if mode == "r":
        integrity.verify(path)
    try:
        f = h5py.File(path, mode)
    except OSError as err:
        raise OSError(f"{path}: not a readable HDF5 file ({err})") from None
    if mode == "r":
        try:
            integrity.check_self_contained(f, path)
        except integrity.ExternalReferenceError:
            f.close()
            raise
    return f


def demo_index(name: str) -> int:
    """Integer index of a ``demo_<i>`` group name; ValueError otherwise."""
    match = DEMO_NAME.match(name)
    if match is None:
        raise ValueError(f"not a demo group name: {name!r} (expected 'demo_<int>')")
    return int(match.group(1))


def sorted_demo_names(names: Sequence[str]) -> list[str]:
    """Demo group names in numeric order (demo_2 before demo_10)."""
    return sorted(names, key=demo_index)


def list_demos(path: str | Path) -> list[str]:
    """Names of the demo groups under ``data/`` of a file, in numeric order."""
    with open_file(path) as f:
        if "data" not in f:
            raise KeyError(f"{path}: no 'data' group (not a Robomimic demonstration file)")
        return sorted_demo_names([k for k in f["data"].keys() if DEMO_NAME.match(k)])


def read_env_args(path: str | Path) -> dict:
    """The ``data`` attribute ``env_args`` decoded from JSON."""
    with open_file(path) as f:
        try:
            raw = f["data"].attrs["env_args"]
        except KeyError:
            raise KeyError(f"{path}: missing attribute data.attrs['env_args']") from None
    return json.loads(raw)


def _read_group(group: h5py.Group, keys: Sequence[str] | None) -> dict[str, np.ndarray]:
    names = list(group.keys()) if keys is None else list(keys)
    return {k: group[k][()] for k in names}


def read_demo(f: h5py.File, name: str, obs_keys: Sequence[str] | None = None) -> Demo:
    """Read one demo group of an open file (all obs keys unless ``obs_keys`` given)."""
    g = f["data"][name]
    attrs = {k: v for k, v in g.attrs.items() if k not in ("num_samples", "model_file")}
    return Demo(
        actions=g["actions"][()],
        states=g["states"][()] if "states" in g else np.zeros((len(g["actions"]), 0)),
        obs=_read_group(g["obs"], obs_keys),
        next_obs=_read_group(g["next_obs"], obs_keys) if "next_obs" in g else {},
        rewards=g["rewards"][()],
        dones=g["dones"][()],
        model_file=str(g.attrs.get("model_file", "")),
        attrs=attrs,
        train_anchors=g["train_anchors"][()].astype(bool) if "train_anchors" in g else None,
        source_frames=g["source_frames"][()].astype(np.int64) if "source_frames" in g else None,
    )


def iter_demos(path: str | Path, obs_keys: Sequence[str] | None = None) -> Iterator[tuple[str, Demo]]:
    """Yield ``(name, Demo)`` for every demo of a file in numeric order."""
    names = list_demos(path)
    with open_file(path) as f:
        for name in names:
            yield name, read_demo(f, name, obs_keys)


def read_obs_key(path: str | Path, key: str) -> list[np.ndarray]:
    """One observation key of every demo (e.g. ``robot0_eef_pos``), in demo order."""
    names = list_demos(path)
    out = []
    with open_file(path) as f:
        for name in names:
            obs = f["data"][name].get("obs")
            if obs is None or key not in obs:
                raise KeyError(f"{path}: data/{name}/obs has no key {key!r}")
            out.append(obs[key][()])
    return out


IMAGE_COMPRESSION_LEVEL = 4  # gzip level of camera images


def is_image(value: np.ndarray) -> bool:
    """Whether an observation array holds images: (T, H, W, 3) uint8, Robomimic's ``<camera>_image``."""
    return value.dtype == np.uint8 and value.ndim == 4 and value.shape[-1] == 3


def _write_demo(group: h5py.Group, demo: Demo) -> None:
    group.create_dataset("actions", data=np.asarray(demo.actions, dtype=np.float64))
    group.create_dataset("states", data=np.asarray(demo.states, dtype=np.float64))
    group.create_dataset("rewards", data=np.asarray(demo.rewards, dtype=np.float64))
    group.create_dataset("dones", data=np.asarray(demo.dones, dtype=np.int64))
    if demo.train_anchors is not None:
        anchors = np.asarray(demo.train_anchors, dtype=bool)
        if anchors.shape != (demo.num_samples,):
            raise ValueError(f"{group.name}: train_anchors has shape {anchors.shape}, expected ({demo.num_samples},)")
        group.create_dataset("train_anchors", data=anchors)
    if demo.source_frames is not None:
        frames = np.asarray(demo.source_frames, dtype=np.int64)
        if frames.shape != (demo.num_samples,):
            raise ValueError(f"{group.name}: source_frames has shape {frames.shape}, expected ({demo.num_samples},)")
        group.create_dataset("source_frames", data=frames)
    for sub, values in (("obs", demo.obs), ("next_obs", demo.next_obs)):
        g = group.create_group(sub)
        for key, value in values.items():
            value = np.asarray(value)
            if is_image(value):  # a frame per chunk, compressed: a window reads only its frames
                g.create_dataset(key, data=value, chunks=(1, *value.shape[1:]), compression="gzip",
                                 compression_opts=IMAGE_COMPRESSION_LEVEL, shuffle=False)
            else:
                g.create_dataset(key, data=value)
    group.attrs["num_samples"] = demo.num_samples
    group.attrs["model_file"] = demo.model_file
    for key, value in demo.attrs.items():
        group.attrs[key] = value


def write_demos(
    path: str | Path,
    demos: Sequence[Demo],
    env_args: Mapping,
    *,
    masks: Mapping[str, Sequence[str]] | None = None,
    file_attrs: Mapping | None = None,
) -> None:
    """Write demos as ``data/demo_0 ... demo_{N-1}`` atomically.

    Parameters
    ----------
    path : target file; replaced only when the new file is complete.
    demos : the demos, in order.
    env_args : robomimic ``env_args`` (env_name, type, env_kwargs), stored as JSON.
    masks : filter keys, name -> demo names (e.g. {"train": [...], "valid": [...]}).
        Default: all demos in ``train``, none in ``valid``.
    file_attrs : extra attributes of the ``data`` group (provenance).
    """
    names = [f"demo_{i}" for i in range(len(demos))]
    if masks is None:
        masks = {"train": names, "valid": []}
    with integrity.written_hdf5(path) as f:
        data = f.create_group("data")
        for name, demo in zip(names, demos):
            _write_demo(data.create_group(name), demo)
        data.attrs["env_args"] = json.dumps(dict(env_args), sort_keys=True)
        data.attrs["total"] = int(sum(d.num_samples for d in demos))
        for key, value in (file_attrs or {}).items():
            data.attrs[key] = value
        mask = f.create_group("mask")
        for key, members in masks.items():
            unknown = set(members) - set(names)
            if unknown:
                raise ValueError(f"mask {key!r} names demos not in the file: {sorted(unknown)[:5]}")
            mask.create_dataset(key, data=np.array(list(members), dtype="S"))


def read_mask(path: str | Path, key: str) -> list[str]:
    """Demo names of the filter key ``mask/<key>``."""
    with open_file(path) as f:
        if "mask" not in f or key not in f["mask"]:
            raise KeyError(f"{path}: no filter key mask/{key}")
        return [n.decode() if isinstance(n, bytes) else str(n) for n in f["mask"][key][()]]


RENDERED_FROM = "rendered_from_sha256"  # data attribute of a copy with camera images: its source's sha256


def kinematic_source_sha256(path: str | Path) -> str:
    """The sha256 of the demo file whose recorded states ``path`` holds: that of the file it is a
    copy of with camera images added (:mod:`tsdpipe.datasets.images`), else its own. TSD masks
    computed from one hold for the other."""
    with open_file(path) as f:
        source = f["data"].attrs.get(RENDERED_FROM)
    return str(source) if source else integrity.digest(path)


def total_samples(path: str | Path) -> int:
    """Sum of ``num_samples`` over the demos of a file (the frame count)."""
    with open_file(path) as f:
        return int(sum(int(f["data"][n].attrs["num_samples"]) for n in f["data"] if DEMO_NAME.match(n)))
