"""The saliency file: TSD masks and curves of one demonstration file, in HDF5.

Layout (``format = "tsd-saliency/1"``)::

    attrs: format, source_file, source_sha256 (of the demo file), hz, arms (JSON list),
           config (JSON of TSDConfig), combine ("or")
    demos/<demo_name>/precise, agile        (T,) uint8, combined over arms
    arms/<arm>/attrs: reference_index, reference_demo, valley_threshold, degenerate
    arms/<arm>/curves/<name>                 reference-timeline curves (entropy_raw, ...)
    arms/<arm>/demos/<demo_name>/<name>      per-demo arrays (precise, agile, speed, centripetal,
                                             warping_path, keypoints, centripetal_peaks, ...)

Two-arm tasks are detected per arm (each arm's end-effector trajectory is its own demo set);
a frame is precise (agile) if it is precise (agile) for either arm.

Written by ``python -m tsd detect``, read by the dataset builders and the plots. It lives in the
glue package, below the detector, so that a reader of masks does not import ``tsd`` (whose
package ``__init__`` loads the whole detector) and its cache key does not depend on it.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Sequence

import h5py
import numpy as np

from tsdcore import integrity

FORMAT = "tsd-saliency/1"
REFERENCE_CURVES = ("entropy_raw", "entropy_weighted", "rest_weight", "velocity_variance", "median_speed",
                    "boundary", "valley_indices", "valley_bounds")
PER_DEMO = ("precise", "agile", "warping_path", "precise_segments", "agile_segments", "keypoints",
            "tortuosity", "geometric_keypoints", "speed", "curvature", "centripetal",
            "centripetal_peaks", "peak_intervals")
# Saliency attribute names of the per-demo arrays (warping_path is stored singular).
_RESULT_FIELD = {"warping_path": "warping_paths"}


def write_saliency(path: str | Path, demo_names: Sequence[str], per_arm: dict, *, source_file: str,
                   source_sha256: str, hz: float) -> None:
    """Write per-arm :class:`tsd.Saliency` results and their combined masks, atomically."""
    arms = list(per_arm)
    first = per_arm[arms[0]]
    with integrity.written_hdf5(path) as f:
        f.attrs.update(format=FORMAT, source_file=str(source_file), source_sha256=source_sha256,
                       hz=float(hz), arms=json.dumps(arms), combine="or",
                       config=json.dumps(asdict(first.config), sort_keys=True, default=str))
        for i, name in enumerate(demo_names):
            g = f.create_group(f"demos/{name}")
            g["precise"] = np.any([per_arm[a].precise[i] for a in arms], axis=0).astype(np.uint8)
            g["agile"] = np.any([per_arm[a].agile[i] for a in arms], axis=0).astype(np.uint8)
        for arm, sal in per_arm.items():
            g = f.create_group(f"arms/{arm}")
            g.attrs.update(reference_index=int(sal.reference_index),
                           reference_demo=demo_names[sal.reference_index],
                           valley_threshold=float(sal.valley_threshold),
                           degenerate=sal.degenerate or "")
            for curve in REFERENCE_CURVES:
                value = np.asarray(getattr(sal, curve))
                g[f"curves/{curve}"] = value.astype(np.uint8) if value.dtype == bool else value
            for i, name in enumerate(demo_names):
                d = g.create_group(f"demos/{name}")
                for key in PER_DEMO:
                    value = np.asarray(getattr(sal, _RESULT_FIELD.get(key, key))[i])
                    d[key] = value.astype(np.uint8) if value.dtype == bool else value


def read_masks(path: str | Path) -> tuple[list[str], list[np.ndarray], list[np.ndarray], dict]:
    """Demo names, precise masks, agile masks (combined over arms) and file attributes."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such saliency file")
    integrity.verify(path)
    with h5py.File(path, "r") as f:
        integrity.check_self_contained(f, path)
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path}: not a TSD saliency file (format {f.attrs.get('format')!r}, expected {FORMAT!r})")
        names = sorted(f["demos"], key=lambda n: int(n.split("_")[-1]))
        precise = [f["demos"][n]["precise"][()].astype(bool) for n in names]
        agile = [f["demos"][n]["agile"][()].astype(bool) for n in names]
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    return names, precise, agile, attrs


def read_arm(path: str | Path, arm: str) -> dict:
    """Curves and per-demo arrays of one arm, for plots: {"attrs", "curves", "demos": {name: {...}}}."""
    integrity.verify(path)
    with h5py.File(path, "r") as f:
        integrity.check_self_contained(f, path)
        g = f[f"arms/{arm}"]
        return {
            "attrs": dict(g.attrs),
            "curves": {k: g["curves"][k][()] for k in g["curves"]},
            "demos": {n: {k: g["demos"][n][k][()] for k in g["demos"][n]} for n in g["demos"]},
        }
