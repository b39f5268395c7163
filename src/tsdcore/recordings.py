"""End-effector trajectories for the detector from any recording: Robomimic HDF5, a LeRobot v3.0
dataset, a NumPy ``.npz`` file or a CSV file.

:func:`read_trajectories` picks the reader from the path (a folder with ``meta/info.json`` is a
LeRobot dataset; ``.npz``, ``.csv``; anything else is read as Robomimic HDF5) and returns
:class:`Trajectories`: per arm, one (T_i, 3) array of positions (m) per episode, optionally
(T_i, 4) quaternions (x, y, z, w), and the frame rate.

Which columns hold the position is the caller's choice for recorded data (``position``, e.g.
``observation.state:0:3`` for LeRobot and npz, ``ee_x,ee_y,ee_z`` for CSV): a recording says
what it measured, not whether it is Cartesian. Robomimic files name theirs (``robot*_eef_pos``).

Layouts
-------
npz
    one array per quantity with a row per frame, plus an integer array of episode ids
    (``episode_column``, default ``episode_index``) and optionally a scalar ``fps``; rows of an
    episode are in time order. Read without pickles.
CSV
    one row per frame, a column of episode ids (``episode_column``, default ``episode``) and a
    column per coordinate; the frame rate is ``fps`` or, if absent, one over the median step of a
    ``timestamp`` column (seconds), to 6 significant digits.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tsdcore.lerobot_io import FeatureSlice


@dataclass
class Trajectories:
    """Positions (and orientations) per arm and episode, from one recording.

    Attributes
    ----------
    names : episode names (``demo_<i>`` for Robomimic, ``episode_<index>`` otherwise).
    hz : frames per second.
    positions : {arm: list of (T_i, 3) float64 arrays (m)}.
    orientations : {arm: list of (T_i, 4) quaternions (x, y, z, w)} where asked for, else {}.
    source : the path read.
    source_sha256 : sha256 of what was read (the file, or a LeRobot dataset's metadata and data files).
    """

    names: list[str]
    hz: float
    positions: dict[str, list[np.ndarray]]
    orientations: dict[str, list[np.ndarray]]
    source: str
    source_sha256: str


HUB_ID = r"[A-Za-z0-9][\w.-]*/[\w.-]+"


def hub_folder(repo_id: str) -> Path:
    """Where a Hub dataset is kept locally: ``$TSD_RECORDINGS`` (default ~/.cache/tsd-repro/recordings)."""
    import os

    root = Path(os.environ.get("TSD_RECORDINGS", Path.home() / ".cache" / "tsd-repro" / "recordings"))
    return root / repo_id.replace("/", "--")


def resolve(path: str | Path) -> Path:
    """A local recording as it is; a Hugging Face Hub dataset id (``org/name``) that is not a local
    path, downloaded to :func:`hub_folder` first (:func:`tsdcore.lerobot_io.fetch_from_hub`)."""
    import re

    if Path(path).exists() or not re.fullmatch(HUB_ID, str(path)):
        return Path(path)
    from tsdcore.lerobot_io import fetch_from_hub

    try:
        return fetch_from_hub(str(path), hub_folder(str(path)), videos=False)
    except ValueError:
        raise
    except Exception as err:  # the Hub client's errors: offline, not found, refused
        raise ValueError(f"{path}: no such file or folder, and fetching it as a Hugging Face Hub dataset failed "
                         f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from None


def recording_format(path: str | Path) -> str:
    """``lerobot``, ``npz``, ``csv`` or ``robomimic``, from the path."""
    path = Path(path)
    if path.is_dir():
        if (path / "meta" / "info.json").is_file():
            return "lerobot"
        raise ValueError(f"{path}: a folder without meta/info.json is not a LeRobot v3.0 dataset")
    return {".npz": "npz", ".csv": "csv"}.get(path.suffix.lower(), "robomimic")


def _checked(positions: list[np.ndarray], names: list[str], source: str, what: str, width: int) -> list[np.ndarray]:
    out = []
    for name, array in zip(names, positions):
        array = np.ascontiguousarray(array, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != width:
            raise ValueError(f"{source}: {what} of {name} has shape {array.shape}, expected (frames, {width})")
        if len(array) == 0:
            raise ValueError(f"{source}: {name} is empty")
        bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
        if len(bad):
            raise ValueError(f"{source}: {what} of {name}, frame {int(bad[0])}: NaN or infinite value")
        out.append(array)
    return out


def _joint_hint(info_feature: dict | None) -> str:
    names = (info_feature or {}).get("names")
    flat = names if isinstance(names, list) else sum(names.values(), []) if isinstance(names, dict) else []
    if any("joint" in str(n).lower() or str(n).endswith(".pos") for n in flat):
        return (f" (its columns are named {', '.join(map(str, flat[:6]))}{', ...' if len(flat) > 6 else ''}: joint "
                "positions? TSD needs Cartesian end-effector positions in metres; compute them with the robot's "
                "forward kinematics first)")
    return ""


def from_lerobot(root: str | Path, position: FeatureSlice, quaternion: FeatureSlice | None) -> Trajectories:
    from tsdcore import lerobot_io

    root = Path(root)
    info = lerobot_io.read_info(root)
    names = [position.name] + ([quaternion.name] if quaternion and quaternion.name != position.name else [])
    episodes = lerobot_io.read_lerobot(root, names)
    where = str(root / lerobot_io.INFO)
    hint = _joint_hint(info["features"].get(position.name))
    if position.start is None and info["features"][position.name].get("shape", [0])[-1] != 3:
        raise ValueError(f"{where}: feature '{position.name}' has shape {info['features'][position.name]['shape']}, "
                         f"not 3 coordinates; name the columns of the end-effector position "
                         f"('{position.name}:START:STOP'){hint}")
    positions = [position.take(a, where) for a in episodes.features[position.name]]
    if positions and positions[0].shape[1] != 3:
        raise ValueError(f"{where}: {position} selects {positions[0].shape[1]} columns, an end-effector position "
                         f"needs 3{hint}")
    quats = {}
    if quaternion is not None:
        quats = {"robot0": _checked([quaternion.take(a, where) for a in episodes.features[quaternion.name]],
                                    episodes.names, str(root), str(quaternion), 4)}
    return Trajectories(episodes.names, episodes.fps,
                        {"robot0": _checked(positions, episodes.names, str(root), str(position), 3)},
                        quats, str(root), episodes.source_sha256)


def _split_episodes(ids: np.ndarray, source: str, column: str) -> tuple[list[str], list[np.ndarray]]:
    """Names and row indices of each episode, episodes in order of first appearance."""
    if ids.ndim != 1:
        raise ValueError(f"{source}: episode ids '{column}' must be one value per frame, got shape {ids.shape}")
    if ids.dtype.kind == "f":
        if not np.isfinite(ids).all() or not np.all(ids == np.round(ids)):
            raise ValueError(f"{source}: episode ids '{column}' must be whole numbers")
        ids = ids.astype(np.int64)
    if ids.dtype.kind not in "iu":
        raise ValueError(f"{source}: episode ids '{column}' must be integers, got {ids.dtype}")
    order, first = np.unique(ids, return_index=True)
    order = order[np.argsort(first)]
    rows = [np.flatnonzero(ids == ep) for ep in order]
    for ep, r in zip(order, rows):
        if np.any(np.diff(r) != 1):
            raise ValueError(f"{source}: the frames of episode {int(ep)} are not contiguous rows")
    return [f"episode_{int(ep)}" for ep in order], rows


def _fps(value, source: str) -> float:
    try:
        fps = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: fps {value!r} is not a number") from None
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"{source}: fps {value!r} is not a positive number")
    return fps


def from_npz(path: str | Path, position: FeatureSlice, quaternion: FeatureSlice | None,
             episode_column: str = "episode_index", fps: float | None = None) -> Trajectories:
    from tsdcore.integrity import sha256_of

    path = Path(path)
    try:
        arrays = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as err:
        raise ValueError(f"{path}: not a readable .npz file ({err})") from None
    with arrays:
        keys = list(arrays.keys())
        for key in (position.name, episode_column, *([quaternion.name] if quaternion else [])):
            if key not in keys:
                raise ValueError(f"{path}: no array '{key}' (arrays: {', '.join(keys)})")
        names, rows = _split_episodes(arrays[episode_column], str(path), episode_column)
        if fps is None:
            if "fps" not in keys:
                raise ValueError(f"{path}: no 'fps' array; pass the frame rate (--fps)")
            fps = arrays["fps"].item() if arrays["fps"].size == 1 else arrays["fps"]
        hz = _fps(fps, str(path))
        data = position.take(arrays[position.name], f"{path}, array '{position.name}'")
        quats = quaternion.take(arrays[quaternion.name], f"{path}, array '{quaternion.name}'") if quaternion else None
    if len(data) != sum(len(r) for r in rows):
        raise ValueError(f"{path}: '{position.name}' has {len(data)} rows, '{episode_column}' {sum(len(r) for r in rows)}")
    orientations = {"robot0": _checked([quats[r] for r in rows], names, str(path), str(quaternion), 4)} if quaternion else {}
    return Trajectories(names, hz, {"robot0": _checked([data[r] for r in rows], names, str(path), str(position), 3)},
                        orientations, str(path), sha256_of(path))


def from_csv(path: str | Path, position: list[str], quaternion: list[str] | None,
             episode_column: str = "episode", fps: float | None = None) -> Trajectories:
    import pandas as pd

    from tsdcore.integrity import sha256_of

    path = Path(path)
    try:
        table = pd.read_csv(path)
    except (ValueError, OSError, pd.errors.ParserError) as err:
        raise ValueError(f"{path}: not a readable CSV file ({err})") from None
    for column in (episode_column, *position, *(quaternion or [])):
        if column not in table.columns:
            raise ValueError(f"{path}: no column '{column}' (columns: {', '.join(map(str, table.columns))})")
    if len(position) != 3:
        raise ValueError(f"{path}: an end-effector position needs 3 columns, got {position}")
    names, rows = _split_episodes(table[episode_column].to_numpy(), str(path), episode_column)
    if fps is None:
        if "timestamp" not in table.columns:
            raise ValueError(f"{path}: no 'timestamp' column to take the frame rate from; pass it (--fps)")
        steps = np.concatenate([np.diff(table["timestamp"].to_numpy(float)[r]) for r in rows])
        if len(steps) == 0 or not np.all(steps > 0):
            raise ValueError(f"{path}: 'timestamp' must increase within every episode")
        fps = float(f"{1.0 / float(np.median(steps)):.6g}")  # 6 digits: 1 / 0.05 s is 20 Hz, not 20.000000000000004
    hz = _fps(fps, str(path))
    values = table[position].to_numpy(float)
    orientations = {}
    if quaternion:
        quats = table[quaternion].to_numpy(float)
        orientations = {"robot0": _checked([quats[r] for r in rows], names, str(path), ",".join(quaternion), 4)}
    return Trajectories(names, hz, {"robot0": _checked([values[r] for r in rows], names, str(path), ",".join(position), 3)},
                        orientations, str(path), sha256_of(path))


def from_robomimic(path: str | Path, orientation: bool, default_hz: float) -> Trajectories:
    from tsdcore import integrity, robomimic_io
    from tsdcore.validate import validate_demo_file

    validate_demo_file(path)
    names = robomimic_io.list_demos(path)
    if not names:
        raise ValueError(f"{path}: no demos")
    with robomimic_io.open_file(path) as f:
        obs = f["data"][names[0]].get("obs")
        keys = sorted(obs.keys()) if obs is not None else []
    arms = [k[: -len("eef_pos")] for k in keys if k.startswith("robot") and k.endswith("_eef_pos")]
    if not arms:
        raise KeyError(f"{path}: data/{names[0]}/obs has no robot*_eef_pos key (end-effector positions)")
    env_args = robomimic_io.read_env_args(path)
    hz = float(env_args.get("env_kwargs", {}).get("control_freq", default_hz))
    positions = {arm.rstrip("_"): robomimic_io.read_obs_key(path, f"{arm}eef_pos") for arm in arms}
    quats = {arm.rstrip("_"): robomimic_io.read_obs_key(path, f"{arm}eef_quat") for arm in arms} if orientation else {}
    return Trajectories(names, hz, positions, quats, str(path), integrity.digest(path))


def read_trajectories(path: str | Path, *, position: str | None = None, quaternion: str | None = None,
                      orientation: bool = False, episode_column: str | None = None, fps: float | None = None,
                      default_hz: float = 20.0) -> Trajectories:
    """Trajectories from any supported recording (see the module docstring).

    Parameters
    ----------
    path : a file or folder, or a Hugging Face Hub dataset id (``org/name``, LeRobot v3.0; fetched
        once, see :func:`resolve`).
    position : where the end-effector position is: ``NAME[:START:STOP]`` (LeRobot, npz) or three
        comma-separated column names (CSV). Required for those, unused for Robomimic files.
    quaternion : the same for an orientation quaternion (x, y, z, w); Robomimic files use
        ``robot*_eef_quat`` when ``orientation`` is true.
    episode_column : the episode ids of npz and CSV files (defaults ``episode_index`` / ``episode``).
    fps : frame rate of npz and CSV files that do not record it (Hz).
    default_hz : rate of a Robomimic file whose ``env_args`` has no ``control_freq``.
    """
    path = resolve(path)
    kind = recording_format(path)
    if kind == "robomimic":
        return from_robomimic(path, orientation, default_hz)
    if position is None:
        raise ValueError(f"{path}: a {kind} recording needs the feature that holds the end-effector position "
                         "(--position, e.g. observation.state:0:3 or, for CSV, ee_x,ee_y,ee_z)")
    if kind == "csv":
        return from_csv(path, [c.strip() for c in position.split(",")],
                        [c.strip() for c in quaternion.split(",")] if quaternion else None,
                        episode_column or "episode", fps)
    slices = FeatureSlice.parse(position), FeatureSlice.parse(quaternion) if quaternion else None
    if kind == "npz":
        return from_npz(path, *slices, episode_column or "episode_index", fps)
    return from_lerobot(path, *slices)
