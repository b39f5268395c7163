"""LeRobot v3.0 datasets on disk: read their frames, write new ones (no LeRobot needed).

Layout (``codebase_version`` ``v3.0``)::

    meta/info.json                         fps, features {name: {dtype, shape, names}}, path templates
    meta/tasks.parquet                     task_index, task (the task's text as the index)
    meta/episodes/chunk-*/file-*.parquet   one row per episode: episode_index, length, tasks,
                                           data/chunk_index, data/file_index,
                                           dataset_from_index, dataset_to_index,
                                           videos/<key>/{chunk_index, file_index, from_timestamp,
                                           to_timestamp} for every video feature
    data/chunk-*/file-*.parquet            one row per frame: every non-video feature, timestamp,
                                           frame_index, episode_index, index, task_index
    videos/<key>/chunk-*/file-*.mp4        a camera stream shared by several episodes

Only ``pyarrow`` is used. Every problem with a dataset (a missing file or feature, an unknown
``codebase_version``, a truncated parquet file, NaN, an empty episode) is a ValueError naming
the file and the field.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

CODEBASE_VERSION = "v3.0"
INFO = "meta/info.json"
EPISODES_GLOB = "meta/episodes/chunk-*/file-*.parquet"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
# Columns every data file has besides the features; LeRobot lists them as features too.
FRAME_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass(frozen=True)
class FeatureSlice:
    """A feature of a recording and the columns of it that hold a quantity.

    ``observation.state:0:3`` is columns 0, 1, 2 of ``observation.state``; a bare name is the
    whole feature.
    """

    name: str
    start: int | None = None
    stop: int | None = None

    @classmethod
    def parse(cls, text: str) -> FeatureSlice:
        name, *bounds = text.rsplit(":", 2) if text.count(":") >= 2 else (text,)
        if not name:
            raise ValueError(f"feature {text!r}: no name (expected NAME or NAME:START:STOP)")
        if not bounds:
            return cls(name)
        try:
            start, stop = (int(b) for b in bounds)
        except ValueError:
            raise ValueError(f"feature {text!r}: START and STOP must be integers (NAME:START:STOP)") from None
        if not 0 <= start < stop:
            raise ValueError(f"feature {text!r}: needs 0 <= START < STOP")
        return cls(name, start, stop)

    def __str__(self) -> str:
        return self.name if self.start is None else f"{self.name}:{self.start}:{self.stop}"

    def take(self, values: np.ndarray, where: str) -> np.ndarray:
        """The sliced columns of a (T, D) array; ValueError naming ``where`` if D is too small."""
        values = np.asarray(values)
        if values.ndim == 1:
            values = values[:, None]
        if self.stop is not None and values.shape[1] < self.stop:
            raise ValueError(f"{where}: feature '{self.name}' has {values.shape[1]} columns, {self} needs {self.stop}")
        return values[:, self.start:self.stop]


@dataclass
class Episodes:
    """Frames of a recording, per episode.

    Attributes
    ----------
    names : ``episode_<index>`` per episode, in index order.
    index : the source's episode index of each.
    features : {feature name: list of (T_i, ...) arrays}, the features asked for.
    fps : frames per second (Hz).
    source_sha256 : sha256 over the files read (paths and bytes).
    frame_ranges : (N, 2) global frame indices ``[from, to)`` of each episode in the source.
    """

    names: list[str]
    index: list[int]
    features: dict[str, list[np.ndarray]]
    fps: float
    source_sha256: str
    frame_ranges: np.ndarray


def _fail(path: Path, message: str) -> ValueError:
    return ValueError(f"{path}: {message}")


def numeric_features(info: dict) -> list[str]:
    """Per-frame features stored in the data files, less the frame bookkeeping columns."""
    return [k for k, v in info["features"].items()
            if v.get("dtype") not in ("video", "image", "string") and k not in FRAME_COLUMNS]


def video_features(info: dict) -> list[str]:
    return [k for k, v in info["features"].items() if v.get("dtype") == "video"]


@dataclass(frozen=True)
class VideoRef:
    """Where an episode's frames of one camera are: a file of the dataset and a time range (s)."""

    chunk_index: int
    file_index: int
    from_timestamp: float
    to_timestamp: float


def video_refs(root: str | Path, rows: Sequence[dict], key: str) -> list[VideoRef]:
    """Each episode's :class:`VideoRef` for camera ``key`` from the episodes metadata rows."""
    names = [f"videos/{key}/{field}" for field in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")]
    missing = [n for n in names if n not in rows[0]]
    if missing:
        raise _fail(Path(root) / "meta" / "episodes", f"no column '{missing[0]}' for video feature '{key}'")
    return [VideoRef(int(r[names[0]]), int(r[names[1]]), float(r[names[2]]), float(r[names[3]])) for r in rows]


def read_info(root: str | Path) -> dict:
    """``meta/info.json``, checked: a v3.0 dataset with a positive fps and a features mapping."""
    path = Path(root) / INFO
    if not path.is_file():
        raise _fail(path, "no such file (a LeRobot v3.0 dataset has meta/info.json)")
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise _fail(path, f"not JSON ({err})") from None
    version = info.get("codebase_version") if isinstance(info, dict) else None
    if version != CODEBASE_VERSION:
        raise _fail(path, f"codebase_version {version!r} is not supported (expected {CODEBASE_VERSION!r}; "
                          "convert older datasets with LeRobot's own converter)")
    fps = info.get("fps")
    if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not fps > 0:
        raise _fail(path, f"fps {fps!r} is not a positive number")
    if not isinstance(info.get("features"), dict) or not info["features"]:
        raise _fail(path, "no 'features' mapping")
    return info


def _read_table(path: Path, columns: Sequence[str] | None = None):
    import pyarrow.parquet as pq
    from pyarrow import ArrowException

    if not path.is_file():
        raise _fail(path, "no such file (named by the episodes metadata)")
    try:
        return pq.read_table(path, columns=list(columns) if columns is not None else None)
    except (ArrowException, OSError) as err:
        raise _fail(path, f"cannot be read as parquet, truncated or damaged? ({err})") from None


def _column(table, name: str, path: Path) -> np.ndarray:
    """A column as an array: list columns (a vector feature) become (rows, D)."""
    if name not in table.column_names:
        raise _fail(path, f"no column '{name}' (columns: {', '.join(table.column_names)})")
    column = table.column(name)
    import pyarrow as pa

    if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type) or pa.types.is_large_list(column.type):
        values = column.combine_chunks()
        flat = np.asarray(values.flatten().to_numpy(zero_copy_only=False))
        return flat.reshape(len(values), -1) if len(values) else flat.reshape(0, 0)
    return np.asarray(column.to_numpy(zero_copy_only=False))


def read_tasks(root: str | Path) -> list[str]:
    """The task texts of a dataset in ``task_index`` order (``[""]`` if it has no tasks file)."""
    path = Path(root) / "meta" / "tasks.parquet"
    if not path.is_file():
        return [""]
    import pandas as pd

    table = pd.read_parquet(path)
    if "task_index" not in table.columns:
        raise _fail(path, "no column 'task_index'")
    return [str(t) for t in table.sort_values("task_index").index]


def read_episodes_table(root: str | Path) -> list[dict]:
    """One dict per episode (the episodes metadata, without its ``stats/`` columns), by index."""
    root = Path(root)
    paths = sorted(root.glob(EPISODES_GLOB))
    if not paths:
        raise _fail(root / "meta" / "episodes", "no episodes metadata (chunk-*/file-*.parquet)")
    rows = []
    for path in paths:
        table = _read_table(path)
        keep = [c for c in table.column_names if not c.startswith("stats/")]
        for needed in ("episode_index", "length", "data/chunk_index", "data/file_index"):
            if needed not in keep:
                raise _fail(path, f"no column '{needed}'")
        rows += table.select(keep).to_pylist()
    rows.sort(key=lambda r: r["episode_index"])
    return rows


def _digest(root: Path, files: Sequence[Path]) -> str:
    digest = hashlib.sha256()
    for path in sorted(set(files)):
        content = path.read_bytes()
        digest.update(f"{path.relative_to(root).as_posix()}\0{len(content)}\0".encode())
        digest.update(content)
    return digest.hexdigest()


def read_lerobot(root: str | Path, features: Sequence[str]) -> Episodes:
    """The frames of ``features`` (names in ``meta/info.json``) of every episode, in frame order.

    Raises
    ------
    ValueError : a feature is absent (the message lists those present), a video feature is asked
        for, a value is NaN or infinite, an episode has no frames or not its recorded length, or
        a file is missing or unreadable; each names the file and the field.
    """
    root = Path(root)
    info = read_info(root)
    declared = info["features"]
    for name in features:
        if name not in declared:
            numeric = [k for k, v in declared.items() if v.get("dtype") not in ("video", "image", "string")
                       and k not in FRAME_COLUMNS]
            raise _fail(root / INFO, f"no feature '{name}'; numeric features: {', '.join(numeric) or 'none'}")
        if declared[name].get("dtype") in ("video", "image"):
            raise _fail(root / INFO, f"feature '{name}' is a camera stream, not a trajectory")
    episodes = read_episodes_table(root)
    template = info.get("data_path", DATA_PATH)
    by_file: dict[Path, list[dict]] = {}
    for row in episodes:
        path = root / template.format(chunk_index=row["data/chunk_index"], file_index=row["data/file_index"])
        by_file.setdefault(path, []).append(row)
    values: dict[str, dict[int, np.ndarray]] = {name: {} for name in features}
    ranges: dict[int, tuple[int, int]] = {}
    for path, rows in by_file.items():
        table = _read_table(path, [*features, "episode_index", "frame_index", "index"])
        episode_of = _column(table, "episode_index", path)
        frame_of = _column(table, "frame_index", path)
        index_of = _column(table, "index", path)
        columns = {name: _column(table, name, path) for name in features}
        for row in rows:
            ep = int(row["episode_index"])
            rows_of = np.flatnonzero(episode_of == ep)
            if len(rows_of) == 0:
                raise _fail(path, f"episode {ep}: no frames (its metadata says length {row['length']})")
            if len(rows_of) != int(row["length"]):
                raise _fail(path, f"episode {ep}: {len(rows_of)} frames, its metadata says length {row['length']}")
            rows_of = rows_of[np.argsort(frame_of[rows_of], kind="stable")]
            ranges[ep] = (int(index_of[rows_of].min()), int(index_of[rows_of].max()) + 1)
            for name in features:
                array = columns[name][rows_of]
                if array.dtype.kind == "f" and not np.isfinite(array).all():
                    frame = int(frame_of[rows_of][np.flatnonzero(~np.isfinite(array).reshape(len(array), -1).all(1))[0]])
                    raise _fail(path, f"feature '{name}', episode {ep}, frame {frame}: NaN or infinite value")
                values[name][ep] = array
    order = [int(r["episode_index"]) for r in episodes]
    files = [root / INFO, *sorted(root.glob(EPISODES_GLOB)), *by_file]
    return Episodes(names=[f"episode_{ep}" for ep in order], index=order,
                    features={name: [values[name][ep] for ep in order] for name in features},
                    fps=float(info["fps"]), source_sha256=_digest(root, files),
                    frame_ranges=np.array([ranges[ep] for ep in order], int).reshape(-1, 2))


def _feature_spec(array: np.ndarray) -> dict:
    shape = list(array.shape[1:]) or [1]
    return {"dtype": str(array.dtype), "shape": shape, "names": None}


def write_lerobot(root: str | Path, episodes: Sequence[Mapping[str, np.ndarray]], fps: float, *,
                  tasks: Sequence[str] = ("",), robot_type: str | None = None,
                  episode_metadata: Sequence[Mapping] | None = None,
                  videos: Mapping[str, tuple[dict, Sequence[VideoRef]]] | None = None,
                  video_source: str | Path | None = None, video_path: str = VIDEO_PATH) -> None:
    """A LeRobot v3.0 dataset of numeric features, all episodes in one data file.

    ``episodes``: per episode {feature name: (T, ...) array}, the same features in every one; a
    ``task_index`` array, if given, indexes ``tasks`` (default: task 0 for every frame).
    ``episode_metadata``: extra columns of each episode's metadata row (e.g. its source episode
    and frame range). ``videos``: {camera key: (its feature spec, one :class:`VideoRef`
    per episode)}; the referenced files are taken from the dataset at ``video_source`` (same
    relative paths, ``video_path``) and linked or copied, never re-encoded.
    ``root`` must not exist yet (nothing is overwritten); it is written under a temporary name
    and renamed when complete.
    """
    import os
    import shutil
    import tempfile

    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    if root.exists():
        raise _fail(root, "exists already; a dataset is never written over")
    if not episodes:
        raise ValueError(f"{root}: no episodes to write")
    names = [k for k in episodes[0] if k != "task_index"]
    tasks = list(tasks)
    lengths = [len(next(iter(ep.values()))) for ep in episodes]
    for i, ep in enumerate(episodes):
        if [k for k in ep if k != "task_index"] != names:
            raise ValueError(f"{root}: episode {i} has features {list(ep)}, episode 0 {names}")
        if lengths[i] == 0:
            raise ValueError(f"{root}: episode {i} is empty")
        for name, array in ep.items():
            if len(array) != lengths[i]:
                raise ValueError(f"{root}: episode {i}, feature '{name}': {len(array)} frames, expected {lengths[i]}")
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    try:
        starts = np.concatenate([[0], np.cumsum(lengths)])
        frames = {name: np.concatenate([np.asarray(ep[name]) for ep in episodes]) for name in names}
        columns = {}
        for name, array in frames.items():
            flat = array.reshape(len(array), -1)
            columns[name] = (pa.FixedSizeListArray.from_arrays(pa.array(flat.ravel()), flat.shape[1])
                             if array.ndim > 1 else pa.array(array))
        n = int(starts[-1])
        columns["timestamp"] = pa.array(np.concatenate([np.arange(t) / fps for t in lengths]).astype(np.float32))
        columns["frame_index"] = pa.array(np.concatenate([np.arange(t) for t in lengths]).astype(np.int64))
        columns["episode_index"] = pa.array(np.repeat(np.arange(len(episodes)), lengths).astype(np.int64))
        columns["index"] = pa.array(np.arange(n, dtype=np.int64))
        task_index = np.concatenate([np.asarray(ep.get("task_index", np.zeros(t)), np.int64)
                                     for ep, t in zip(episodes, lengths)])
        if task_index.min() < 0 or task_index.max() >= len(tasks):
            raise ValueError(f"{root}: task_index outside the {len(tasks)} task(s)")
        columns["task_index"] = pa.array(task_index)
        data = tmp / DATA_PATH.format(chunk_index=0, file_index=0)
        data.parent.mkdir(parents=True)
        pq.write_table(pa.table(columns), data)
        meta = tmp / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
        meta.parent.mkdir(parents=True)
        per_episode = {
            "episode_index": pa.array(np.arange(len(episodes), dtype=np.int64)),
            "tasks": pa.array([sorted({tasks[k] for k in np.unique(task_index[a:b])})
                               for a, b in zip(starts[:-1], starts[1:])], pa.list_(pa.string())),
            "length": pa.array(np.asarray(lengths, np.int64)),
            "data/chunk_index": pa.array(np.zeros(len(episodes), np.int64)),
            "data/file_index": pa.array(np.zeros(len(episodes), np.int64)),
            "dataset_from_index": pa.array(starts[:-1].astype(np.int64)),
            "dataset_to_index": pa.array(starts[1:].astype(np.int64)),
            "meta/episodes/chunk_index": pa.array(np.zeros(len(episodes), np.int64)),
            "meta/episodes/file_index": pa.array(np.zeros(len(episodes), np.int64)),
        }
        for key, (_, refs) in (videos or {}).items():
            if len(refs) != len(episodes):
                raise ValueError(f"{root}: {len(refs)} video references of '{key}' for {len(episodes)} episodes")
            per_episode[f"videos/{key}/chunk_index"] = pa.array([r.chunk_index for r in refs], pa.int64())
            per_episode[f"videos/{key}/file_index"] = pa.array([r.file_index for r in refs], pa.int64())
            per_episode[f"videos/{key}/from_timestamp"] = pa.array([r.from_timestamp for r in refs], pa.float64())
            per_episode[f"videos/{key}/to_timestamp"] = pa.array([r.to_timestamp for r in refs], pa.float64())
            for chunk, file in sorted({(r.chunk_index, r.file_index) for r in refs}):
                rel = video_path.format(video_key=key, chunk_index=chunk, file_index=file)
                _link_or_copy(Path(video_source) / rel, tmp / rel)
        for column in (episode_metadata[0] if episode_metadata else {}):
            per_episode[column] = pa.array([m[column] for m in episode_metadata])
        pq.write_table(pa.table(per_episode), meta)
        import pandas as pd

        # LeRobot reads the tasks with pandas, the task's text as the index
        pd.DataFrame({"task_index": np.arange(len(tasks), dtype=np.int64)}, index=list(tasks)).to_parquet(
            tmp / "meta" / "tasks.parquet")
        features = {name: _feature_spec(np.asarray(episodes[0][name])) for name in names}
        features.update({key: dict(spec) for key, (spec, _) in (videos or {}).items()})
        features.update({
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            **{c: {"dtype": "int64", "shape": [1], "names": None} for c in FRAME_COLUMNS[1:]},
        })
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type, "total_episodes": len(episodes),
                "total_frames": n, "total_tasks": len(tasks), "chunks_size": 1000, "data_files_size_in_mb": 100,
                "video_files_size_in_mb": 200, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
                "data_path": DATA_PATH, "video_path": video_path if videos else None, "features": features}
        (tmp / INFO).write_text(json.dumps(info, indent=4) + "\n")
        os.replace(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _link_or_copy(source: Path, dest: Path) -> None:
    """A hard link where the file system allows one (the bytes are shared), else a copy."""
    import os
    import shutil

    if not source.is_file():
        raise _fail(source, "no such video file (named by the episodes metadata)")
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, dest)
    except OSError:
        shutil.copyfile(source, dest)


def encode_video(path: str | Path, frames: np.ndarray, fps: float) -> dict:
    """Encode (N, H, W, 3) uint8 RGB frames as an H.264 MP4 (4:4:4 chroma, lossless quantiser: a
    decoded frame differs from its source only by the RGB/YUV conversion's rounding); return its
    LeRobot feature spec."""
    import fractions

    import av

    frames = np.asarray(frames)
    height, width = frames.shape[1:3]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=fractions.Fraction(fps).limit_denominator(1000))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv444p"
        stream.options = {"crf": "0"}
        stream.thread_count = 1  # one encoder thread: the same bytes for the same frames
        for image in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return {"dtype": "video", "shape": [int(height), int(width), 3], "names": ["height", "width", "channels"],
            "info": {"video.fps": float(fps), "video.codec": "h264", "video.pix_fmt": "yuv444p"}}


def from_robomimic(demo_file: str | Path, root: str | Path) -> None:
    """A LeRobot v3.0 dataset of a Robomimic file: every low-dim observation as
    ``observation.<key>`` and the actions as ``action``, values and dtypes unchanged, one
    episode per demo in demo order; camera images (``obs/<camera>_image``) as the camera streams
    ``observation.images.<camera>``, every episode's frames in one MP4 per camera
    (:func:`encode_video`); the fps is the file's control frequency (20 if unset)."""
    import shutil
    import tempfile

    from tsdcore import robomimic_io
    from tsdcore.cameras import camera_of_key

    env_args = robomimic_io.read_env_args(demo_file)
    fps = float(env_args.get("env_kwargs", {}).get("control_freq", 20.0))
    episodes, images = [], {}
    for _, demo in robomimic_io.iter_demos(demo_file):
        episode = {}
        for key, value in sorted(demo.obs.items()):
            value = np.asarray(value)
            if robomimic_io.is_image(value):
                images.setdefault(f"observation.images.{camera_of_key(key)}", []).append(value)
            else:
                episode[f"observation.{key}"] = value
        episode["action"] = np.asarray(demo.actions)
        episodes.append(episode)
    starts = np.cumsum([0, *(len(ep["action"]) for ep in episodes)]) / fps
    refs = [VideoRef(0, 0, float(a), float(b)) for a, b in zip(starts[:-1], starts[1:])]
    Path(root).parent.mkdir(parents=True, exist_ok=True)
    source = Path(tempfile.mkdtemp(prefix=".videos.", dir=Path(root).parent))
    try:
        videos = {key: (encode_video(source / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0),
                                     np.concatenate(parts), fps), refs)
                  for key, parts in images.items()}
        write_lerobot(root, episodes, fps, tasks=[str(env_args.get("env_name", ""))], videos=videos or None,
                      video_source=source)
    finally:
        shutil.rmtree(source, ignore_errors=True)


def fetch_from_hub(repo_id: str, dest: str | Path, *, revision: str = "main", endpoint: str | None = None,
                   videos: bool = True) -> Path:
    """A LeRobot v3.0 dataset of the Hugging Face Hub, downloaded to the folder ``dest``.

    Only what the dataset's own metadata names is fetched, no repository listing: ``meta/info.json``,
    ``meta/tasks.parquet``, the episodes metadata files (``chunk-c/file-f`` in order until one is
    missing), then the data files and (with ``videos``) the camera files its episodes refer to.
    Files already in ``dest`` with the Hub's content are not fetched again (``huggingface_hub``).
    ``endpoint``: a Hub mirror (default ``HF_ENDPOINT`` or huggingface.co).
    """
    import os

    from huggingface_hub import hf_hub_download
    from huggingface_hub.errors import RemoteEntryNotFoundError

    dest = Path(dest)
    endpoint = endpoint or os.environ.get("HF_ENDPOINT") or None

    def get(name: str, required: bool = True) -> bool:
        try:
            hf_hub_download(repo_id, name, repo_type="dataset", revision=revision, local_dir=dest,
                            endpoint=endpoint)
        except RemoteEntryNotFoundError:  # the Hub answered: no such file (not: unreachable)
            if required:
                raise ValueError(f"hub dataset {repo_id}@{revision}: no file {name} (named by its metadata)") from None
            return False
        return True

    get(INFO)
    info = read_info(dest)
    get("meta/tasks.parquet", required=False)
    chunk = 0
    while True:
        file = 0
        while get(f"meta/episodes/chunk-{chunk:03d}/file-{file:03d}.parquet", required=chunk == file == 0):
            file += 1
        if file == 0:
            break
        chunk += 1
    rows = read_episodes_table(dest)
    template = info.get("data_path", DATA_PATH)
    for chunk_index, file_index in sorted({(r["data/chunk_index"], r["data/file_index"]) for r in rows}):
        get(template.format(chunk_index=chunk_index, file_index=file_index))
    if videos:
        video_template = info.get("video_path") or VIDEO_PATH
        for key in video_features(info):
            for ref in sorted({(r.chunk_index, r.file_index) for r in video_refs(dest, rows, key)}):
                get(video_template.format(video_key=key, chunk_index=ref[0], file_index=ref[1]))
    return dest
