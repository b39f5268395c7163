"""Robomimic PH (proficient-human) low-dim datasets: download, verify, import.

Versions
--------
``v1.5`` (default)
    Regenerated for robosuite 1.5, the simulator this pipeline runs. Hosted in the Hugging Face
    dataset repo ``robomimic/robomimic_datasets`` as ``v1.5/{task}/ph/low_dim_v15.hdf5``, fetched
    with ``huggingface_hub`` at the commit :data:`HF_REVISION`.
``v1.4.1``
    The robosuite 1.4 release:
    ``http://downloads.cs.stanford.edu/downloads/rt_benchmark/{task}/ph/low_dim_v141.hdf5``.
    Its ``env_args`` hold robosuite 1.4 part-controller configs (``{"type": "OSC_POSE", ...}``);
    :func:`import_robomimic` converts them to robosuite 1.5 composite configs with
    :func:`tsdcore.sim.convert_legacy_controller`, so the demos replay in robosuite 1.5.

    **Observations are not converted.** robosuite 1.5 changed how object observations are
    computed (object poses relative to the end effector, quaternion conventions, ...), so the
    ``obs/object`` (and related) vectors recorded in v1.4.1 files differ from what a robosuite
    1.5 environment returns in the same state. A policy trained on v1.4.1 observations is
    evaluated against robosuite 1.5 observations at your own risk; importing a v1.4.1 file
    emits a :class:`LegacyObservationWarning` and records ``obs_convention = robosuite-1.4``
    in the imported file's ``data`` attributes so later stages can warn as well.

Tasks: ``lift, can, square, tool_hang, transport`` (Robomimic's folder names, which are also the
pipeline's task ids, see :data:`tsdcore.sim.TASKS`).

Files land in ``{data_dir}/{version}/{task}/ph/<file>``; their sizes and sha256 are recorded in
``{data_dir}/downloads.lock.json`` on first download and checked on every later use
(:mod:`tsdpipe.demos.download`). That sha256 is what pins a file's content; :data:`HF_REVISION` pins
where v1.5 files are fetched from.
"""

from __future__ import annotations

import json
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from huggingface_hub import hf_hub_url

from tsdcore import integrity, robomimic_io, sim
from tsdpipe.demos import download
from tsdcore.validate import validate_demo_file


LOCK_FILE_NAME = "downloads.lock.json"
ROBOMIMIC_TASKS = ("lift", "can", "square", "tool_hang", "transport")


class LegacyObservationWarning(UserWarning):
    """Demos whose observations follow robosuite 1.4, not the robosuite 1.5 used for rollouts."""


# Commit of robomimic/robomimic_datasets that v1.5 files are fetched from (the one public
# scripts pin for these files; not re-checked against the Hub here). Set it to another commit
# sha to move, and delete the files' lock entries, whose sha256 is the real pin of the content.
# A branch name ("main") works too but pins nothing.
HF_REVISION = "74fa018461f479cd9fd15b924a16103012096203"


@dataclass(frozen=True)
class DatasetVersion:
    """One release of the Robomimic datasets.

    Attributes
    ----------
    name : version id (``v1.5``).
    file_name : low-dim file name inside each task's ``ph`` folder.
    obs_convention : simulator whose observation conventions the file follows.
    hf_repo : Hugging Face dataset repo holding ``{name}/{task}/ph/{file_name}``; or None.
    base_url : URL prefix of ``{task}/ph/{file_name}`` for a version outside the Hub; or None.
    """

    name: str
    file_name: str
    obs_convention: str
    hf_repo: str | None = None
    base_url: str | None = None


VERSIONS: dict[str, DatasetVersion] = {
    "v1.5": DatasetVersion("v1.5", "low_dim_v15.hdf5", "robosuite-1.5", hf_repo="robomimic/robomimic_datasets"),
    "v1.4.1": DatasetVersion("v1.4.1", "low_dim_v141.hdf5", "robosuite-1.4",
                             base_url="http://downloads.cs.stanford.edu/downloads/rt_benchmark"),
}


def dataset_version(version: str) -> DatasetVersion:
    """The DatasetVersion of a version id; ValueError naming the known ones otherwise."""
    try:
        return VERSIONS[version]
    except KeyError:
        raise ValueError(f"unknown Robomimic dataset version {version!r}; known: {sorted(VERSIONS)}") from None


def _check_task(task: str) -> None:
    if task not in ROBOMIMIC_TASKS:
        raise ValueError(f"Robomimic has no PH dataset for task {task!r}; tasks: {list(ROBOMIMIC_TASKS)}")


def _hub_file(task: str, spec: DatasetVersion) -> str:
    return f"{spec.name}/{task}/ph/{spec.file_name}"


def dataset_url(task: str, version: str = "v1.5", base_url: str | None = None) -> str:
    """Download URL of a task's PH low-dim file.

    ``base_url`` replaces the official host of the version (a mirror, or a local test
    server). For a Hub version (v1.5) it is the Hub endpoint, as ``HF_ENDPOINT`` would be: the
    URL is ``{base_url}/datasets/{hf_repo}/resolve/{HF_REVISION}/{version}/{task}/ph/{file_name}``.
    For v1.4.1 it is the URL prefix: ``{base_url}/{task}/ph/{file_name}``.
    """
    _check_task(task)
    spec = dataset_version(version)
    if spec.hf_repo:
        endpoint = base_url.rstrip("/") if base_url else None
        return hf_hub_url(spec.hf_repo, _hub_file(task, spec), repo_type="dataset", revision=HF_REVISION,
                          endpoint=endpoint)
    return f"{(base_url or spec.base_url).rstrip('/')}/{task}/ph/{spec.file_name}"


def dataset_path(task: str, version: str = "v1.5", data_dir: str | Path = "data/robomimic") -> Path:
    """Local path of a task's PH low-dim file: ``{data_dir}/{version}/{task}/ph/{file_name}``."""
    _check_task(task)
    return Path(data_dir) / version / task / "ph" / dataset_version(version).file_name


def fetch_robomimic(
    task: str,
    version: str = "v1.5",
    data_dir: str | Path = "data/robomimic",
    base_url: str | None = None,
    *,
    force: bool = False,
    progress: bool | None = None,
    **download_options,
) -> Path:
    """Download (once) and verify a Robomimic PH low-dim file; its local path.

    Parameters
    ----------
    task : ``lift, can, square, tool_hang`` or ``transport``.
    version : ``v1.5`` (robosuite 1.5) or ``v1.4.1`` (robosuite 1.4).
    data_dir : root of downloads; the lock file is ``{data_dir}/downloads.lock.json``.
    base_url : override of the version's official host (mirror, tests): the Hub endpoint for
        v1.5, the URL prefix for v1.4.1 (see :func:`dataset_url`).
    force : download again even if the file is present (it must still match the lock).
    progress : tqdm bar; None shows it only on a terminal.
    download_options : passed to :func:`tsdpipe.demos.download.hub_download` (v1.5) or
        :func:`tsdpipe.demos.download.download` (v1.4.1): timeouts, retries.

    Raises
    ------
    tsdpipe.demos.download.OfflineError : no network; the message says how to use scripted demos.
    tsdpipe.demos.download.IntegrityError : the local file or the download differs from the lock.
    """
    spec = dataset_version(version)
    dest = dataset_path(task, version, data_dir)
    options = {"lock_path": Path(data_dir) / LOCK_FILE_NAME, "force": force, "progress": progress,
               **download_options}
    if spec.hf_repo:
        return download.hub_download(spec.hf_repo, _hub_file(task, spec), dest, revision=HF_REVISION,
                                     endpoint=base_url, **options)
    return download.download(dataset_url(task, version, base_url), dest, **options)


# --------------------------------------------------------------------------------------
# Import
# --------------------------------------------------------------------------------------


def _infer_version(src: Path, env_args: dict) -> str:
    """Dataset version from the file's robosuite version, else from its file name."""
    env_version = str(env_args.get("env_version", ""))
    if env_version.startswith("1.4"):
        return "v1.4.1"
    if env_version.startswith("1.5"):
        return "v1.5"
    for spec in VERSIONS.values():
        if src.name == spec.file_name:
            return spec.name
    if "controller_configs" in env_args.get("env_kwargs", {}):
        legacy = "body_parts" not in env_args["env_kwargs"]["controller_configs"]
        return "v1.4.1" if legacy else "v1.5"
    return "v1.5"


def _find_lock(src: Path) -> Path | None:
    """The download lock file above ``src`` (``{data_dir}/downloads.lock.json``), if any."""
    for folder in src.resolve().parents:
        candidate = folder / LOCK_FILE_NAME
        if candidate.exists():
            return candidate
    return None


def _provenance(src: Path, lock_path: Path | None) -> tuple[str, str]:
    """``(url, sha256)`` of a local file; verified against its lock entry when it has one."""
    lock_path = lock_path or _find_lock(src)
    if lock_path is not None:
        entry = download.read_lock_entry(lock_path, download.lock_key(src, lock_path))
        if entry is not None:
            download.verify_file(src, entry, lock_path=lock_path)
            return entry.url, entry.sha256
    sha256 = integrity.sha256_of(src)
    found = download.find_lock_entry(lock_path, sha256) if lock_path is not None else None
    return (found[1].url if found else f"file://{src.resolve()}"), sha256


def convert_env_args(env_args: dict) -> tuple[dict, bool]:
    """``env_args`` with a robosuite 1.4 controller config converted; and whether it was."""
    kwargs = dict(env_args.get("env_kwargs", {}))
    controller = kwargs.get("controller_configs")
    if not controller:
        return dict(env_args), False
    converted = sim.convert_legacy_controller(controller)
    kwargs["controller_configs"] = converted
    return {**env_args, "env_kwargs": kwargs}, converted != controller


def _renumber_demos(f: h5py.File) -> None:
    """Rename demos to ``demo_0 .. demo_{N-1}`` in numeric order, updating ``mask/*``.

    The pipeline (like diffusion_policy's loader) iterates demos by contiguous index.
    """
    data = f["data"]
    names = robomimic_io.sorted_demo_names([k for k in data if robomimic_io.DEMO_NAME.match(k)])
    mapping = {old: f"demo_{i}" for i, old in enumerate(names)}
    if all(old == new for old, new in mapping.items()):
        return
    for i, old in enumerate(names):  # two passes: a new name may be another demo's old one
        data.move(old, f"renumber_{i}")
    for i, old in enumerate(names):
        data.move(f"renumber_{i}", mapping[old])
        data[mapping[old]].attrs["source_demo"] = old
    for key in list(f.get("mask", {})):
        members = [m.decode() if isinstance(m, bytes) else str(m) for m in f["mask"][key][()]]
        del f["mask"][key]
        f["mask"].create_dataset(key, data=np.array([mapping.get(m, m) for m in members], dtype="S"))


def import_robomimic(
    src: str | Path,
    dest: str | Path,
    task: str,
    *,
    version: str | None = None,
    lock_path: str | Path | None = None,
) -> dict:
    """Validate a Robomimic file and write it, converted, as a pipeline demo file at ``dest``.

    The HDF5 is copied (demos, masks and all attributes kept) to a temporary file next to
    ``dest``, edited there and renamed into place only once it validates, so ``dest`` never
    holds a partial file. Edits: robosuite 1.4 controller configs in ``env_args`` become 1.5
    composite ones (the original ``env_args`` is kept as ``data.attrs['source_env_args']``);
    demos are renumbered contiguously if needed; ``data`` attributes record the provenance
    (``source``, ``source_url``, ``source_version``, ``source_sha256``, ``obs_convention``).

    Parameters
    ----------
    src : downloaded Robomimic low-dim HDF5.
    dest : pipeline demo file to write.
    task : pipeline task id; the file's environment and action dimension must match it.
    version : dataset version (default: inferred from env_args' robosuite version / file name).
    lock_path : download lock file to verify ``src`` against (default: the first
        ``downloads.lock.json`` in a folder above ``src``).

    Returns
    -------
    The validation summary of ``dest`` plus the provenance fields.

    Raises
    ------
    tsdcore.validate.DemoFileError : ``src`` breaks the demo layout.
    tsdpipe.demos.download.IntegrityError : ``src`` no longer matches its lock entry.
    """
    src, dest = Path(src), Path(dest)
    _check_task(task)
    validate_demo_file(src, task=task)
    env_args = robomimic_io.read_env_args(src)
    version = version or _infer_version(src, env_args)
    spec = dataset_version(version)
    url, sha256 = _provenance(src, Path(lock_path) if lock_path else None)
    converted_args, converted = convert_env_args(env_args)
    if spec.obs_convention != "robosuite-1.5":
        message = (
            f"{src}: Robomimic {version} observations follow {spec.obs_convention}; robosuite 1.5 "
            "computes object observations differently, so policies trained on them are evaluated "
            "against robosuite 1.5 observations at your own risk"
        )
        warnings.warn(message, LegacyObservationWarning, stacklevel=2)

    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + ".tmp")
    try:
        shutil.copyfile(src, tmp)
        with h5py.File(tmp, "r+") as f:
            data = f["data"]
            data.attrs["env_args"] = json.dumps(converted_args, sort_keys=True)
            if converted:
                data.attrs["source_env_args"] = json.dumps(env_args, sort_keys=True)
            data.attrs.update({
                "source": "robomimic", "source_url": url, "source_version": version,
                "source_sha256": sha256, "source_file": src.name, "task": task,
                "obs_convention": spec.obs_convention, "controller_converted": bool(converted),
            })
            _renumber_demos(f)
        summary = validate_demo_file(tmp, task=task)
        os.replace(tmp, dest)
        integrity.record(dest)
    finally:
        if tmp.exists():
            tmp.unlink()
    return {**summary, "source_url": url, "source_version": version, "source_sha256": sha256,
            "controller_converted": bool(converted), "obs_convention": spec.obs_convention}
