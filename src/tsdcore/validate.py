"""Validation of demonstration files (Robomimic HDF5 layout), whatever their source.

Scripted demos and imported Robomimic files go through the same checks before any later stage
reads them, so a broken input stops the pipeline with one message that names the file, the
demo and the key -- not with a shape error deep inside training.

Checks, in order: the file opens as HDF5; ``data`` group; ``data.attrs['env_args']`` present,
valid JSON object, naming a supported environment (and the expected task's, when given);
at least one demo; every group under ``data`` is named ``demo_<int>``; per demo: the groups
and datasets ``actions, rewards, dones, states, obs, next_obs`` exist; ``obs`` has
``robot0_eef_pos`` and ``next_obs`` has the same keys as ``obs``; numeric dtypes; non-zero
length; one length T shared by actions, rewards, dones, states and every obs/next_obs key;
``num_samples`` attribute equal to T; actions of shape (T, task action dim); no NaN/inf in
actions, rewards, states, obs, next_obs; finally ``data.attrs['total']`` (if present) equal to
the sum of lengths and ``mask/*`` filter keys naming only existing demos.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from tsdcore import integrity, robomimic_io, sim

REQUIRED_DATASETS = ("actions", "rewards", "dones", "states")
REQUIRED_GROUPS = ("obs", "next_obs")
REQUIRED_OBS_KEYS = ("robot0_eef_pos",)
# Arrays a policy or the saliency detector consumes: NaN/inf anywhere in them is fatal.
FINITE_DATASETS = ("actions", "rewards", "states")


class DemoFileError(ValueError):
    """A demo file breaks the layout; the message names file, demo and key.

    Attributes
    ----------
    path : the file.
    demo : demo group name, or None for file-level problems.
    key : dataset, group or attribute concerned (e.g. ``obs/robot0_eef_pos``).
    """

    def __init__(self, path: str | Path, demo: str | None, key: str, problem: str):
        self.path, self.demo, self.key, self.problem = Path(path), demo, key, problem
        where = key if demo is None else (f"data/{demo}/{key}" if key else f"data/{demo}")
        super().__init__(f"{path}: {where}: {problem}")


def _load_env_args(path: Path, data: h5py.Group) -> dict:
    key = "data.attrs['env_args']"
    if "env_args" not in data.attrs:
        raise DemoFileError(path, None, key, "missing (robomimic environment description)")
    raw = data.attrs["env_args"]
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", errors="replace")
    try:
        env_args = json.loads(raw)
    except (TypeError, json.JSONDecodeError) as exc:
        raise DemoFileError(path, None, key, f"not valid JSON ({exc})") from None
    if not isinstance(env_args, dict):
        raise DemoFileError(path, None, key, f"JSON is a {type(env_args).__name__}, expected an object")
    return env_args


def _resolve_task(path: Path, env_args: dict, task: str | None) -> sim.TaskSpec:
    """The expected task: the argument if given (it must agree with env_args), else env_args'."""
    key = "data.attrs['env_args']['env_name']"
    try:
        from_file = sim.task_of_env_args(env_args)
    except ValueError as exc:
        raise DemoFileError(path, None, key, str(exc)) from None
    if task is None:
        return from_file
    spec = sim.task_spec(task)
    if from_file.name != spec.name:
        raise DemoFileError(
            path, None, key,
            f"environment {env_args.get('env_name')!r} is task {from_file.name!r}, expected task {task!r}",
        )
    return spec


def _demo_names(path: Path, data: h5py.Group) -> list[str]:
    names = list(data.keys())
    for name in names:
        if robomimic_io.DEMO_NAME.match(name) is None:
            raise DemoFileError(path, name, "", "group name is not of the form 'demo_<int>'")
        if not isinstance(data[name], h5py.Group):
            raise DemoFileError(path, name, "", "is a dataset, expected a demo group")
    if not names:
        raise DemoFileError(path, None, "data", "contains no demos")
    return robomimic_io.sorted_demo_names(names)


def _numeric_dataset(path: Path, demo: str, group: h5py.Group, key: str, full_key: str) -> h5py.Dataset:
    if key not in group:
        raise DemoFileError(path, demo, full_key, "missing")
    node = group[key]
    if not isinstance(node, h5py.Dataset):
        raise DemoFileError(path, demo, full_key, "is a group, expected a dataset")
    if node.dtype.kind not in "biuf":
        raise DemoFileError(path, demo, full_key, f"dtype {node.dtype} is not numeric")
    return node


def _check_finite(path: Path, demo: str, key: str, values: np.ndarray) -> None:
    if values.dtype.kind == "f" and not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[0]
        kind = "NaN" if np.isnan(values[tuple(bad)]) else "inf"
        raise DemoFileError(path, demo, key, f"contains {kind} (first at sample {int(bad[0])})")


def _check_demo(path: Path, name: str, demo: h5py.Group, spec: sim.TaskSpec) -> tuple[int, list[str]]:
    """Check one demo group; its length T and obs keys."""
    for key in REQUIRED_GROUPS:
        if key not in demo:
            raise DemoFileError(path, name, key, "missing group")
        if not isinstance(demo[key], h5py.Group):
            raise DemoFileError(path, name, key, "is a dataset, expected a group")
    arrays = {key: _numeric_dataset(path, name, demo, key, key) for key in REQUIRED_DATASETS}
    obs_keys = sorted(demo["obs"].keys())
    for key in REQUIRED_OBS_KEYS:
        if key not in demo["obs"]:
            raise DemoFileError(path, name, f"obs/{key}", "missing (required observation key)")
    next_keys = sorted(demo["next_obs"].keys())
    if next_keys != obs_keys:
        missing = sorted(set(obs_keys) ^ set(next_keys))
        raise DemoFileError(path, name, f"next_obs/{missing[0]}", "obs and next_obs have different keys")
    for sub in REQUIRED_GROUPS:
        for key in obs_keys:
            arrays[f"{sub}/{key}"] = _numeric_dataset(path, name, demo[sub], key, f"{sub}/{key}")

    length = arrays["actions"].shape[0] if arrays["actions"].ndim else 0
    if length == 0:
        raise DemoFileError(path, name, "actions", "zero-length demo (no samples)")
    for key, dataset in arrays.items():
        if dataset.ndim == 0 or dataset.shape[0] != length:
            got = dataset.shape[0] if dataset.ndim else "scalar"
            raise DemoFileError(path, name, key, f"length {got} differs from actions' {length} samples")
    actions = arrays["actions"]
    if actions.ndim != 2 or actions.shape[1] != spec.action_dim:
        raise DemoFileError(
            path, name, "actions",
            f"shape {actions.shape}, expected (T, {spec.action_dim}) for task {spec.name!r}",
        )
    if "num_samples" not in demo.attrs:
        raise DemoFileError(path, name, "attrs['num_samples']", "missing")
    if int(demo.attrs["num_samples"]) != length:
        raise DemoFileError(
            path, name, "attrs['num_samples']",
            f"is {int(demo.attrs['num_samples'])} but the demo has {length} samples",
        )
    for key, dataset in arrays.items():
        if key in FINITE_DATASETS or key.startswith(("obs/", "next_obs/")):
            _check_finite(path, name, key, dataset[()])
    return length, obs_keys


def _check_file_attrs(path: Path, f: h5py.File, names: list[str], total: int) -> None:
    data = f["data"]
    if "total" in data.attrs and int(data.attrs["total"]) != total:
        raise DemoFileError(path, None, "data.attrs['total']",
                            f"is {int(data.attrs['total'])} but the demos hold {total} samples")
    if "mask" not in f:
        return
    known = set(names)
    for key, members in f["mask"].items():
        for member in members[()]:
            member = member.decode() if isinstance(member, bytes) else str(member)
            if member not in known:
                raise DemoFileError(path, None, f"mask/{key}", f"names demo {member!r}, which is not in the file")


def validate_demo_file(path: str | Path, task: str | None = None) -> dict:
    """Check a demo file against the Robomimic layout; a summary of what it holds.

    Parameters
    ----------
    path : demo file (HDF5).
    task : expected task id (``lift``, ...); default: the task of ``env_args['env_name']``.

    Returns
    -------
    dict with ``task``, ``num_demos``, ``total_samples`` (frames at 20 Hz), ``mean_length``
    (samples per demo), ``action_dim`` and ``obs_keys`` (those of the first demo).

    Raises
    ------
    DemoFileError : the first problem found, naming file, demo and key.
    """
    path = Path(path)
    if not path.exists():
        raise DemoFileError(path, None, "file", "does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DemoFileError(path, None, "file", f"cannot be opened as HDF5 ({exc})") from None
    with f:
        integrity.check_self_contained(f, path)
        if "data" not in f or not isinstance(f["data"], h5py.Group):
            raise DemoFileError(path, None, "data", "missing group (not a Robomimic demonstration file)")
        data = f["data"]
        env_args = _load_env_args(path, data)
        spec = _resolve_task(path, env_args, task)
        names = _demo_names(path, data)
        lengths, first_obs_keys = [], None
        for name in names:
            length, obs_keys = _check_demo(path, name, data[name], spec)
            lengths.append(length)
            first_obs_keys = obs_keys if first_obs_keys is None else first_obs_keys
        _check_file_attrs(path, f, names, int(sum(lengths)))
    return {
        "task": spec.name,
        "num_demos": len(names),
        "total_samples": int(sum(lengths)),
        "mean_length": round(float(np.mean(lengths)), 3),
        "action_dim": spec.action_dim,
        "obs_keys": first_obs_keys,
    }
