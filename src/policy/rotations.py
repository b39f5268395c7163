"""Orientations in the observation vector as continuous features: quaternions to 6-D rotations.

A unit quaternion and its negative are the same rotation, and robosuite computes some of its
quaternion observations from rotation matrices, picking one of the two signs per step. Where the
rotation is near a half turn about a horizontal axis (an object's orientation relative to a hand
pointing down: ``SquareNut_to_robot0_eef_quat``, ``Can_to_robot0_eef_quat``), the sign flips from
one step to the next while the object hardly moves: 19 times per demo on average in 100 scripted
Square demos. A policy sees those features jump between +1 and -1.

``PolicyConfig.rotations: rotation_6d`` replaces every quaternion of the observation vector by the
first two columns of its rotation matrix (Zhou et al., 2019: continuous, and the same for q and
-q). The quaternions are the observation keys named ``*_quat`` (4 values) and the ``*_quat``
observables inside ``object`` (:func:`tsdcore.sim.object_layout`). Their positions in the vector
of recorded values are stored in the policy file (``quaternion_slices``), so evaluation converts
exactly what training did.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

QUATERNION_SIZE = 4


def quaternion_slices(keys: Sequence[str], key_dims: Mapping[str, int],
                      object_layout: Sequence[tuple[str, int]] = ()) -> list[tuple[int, int]]:
    """Half-open ranges of the quaternions in the concatenation of ``keys``.

    Parameters
    ----------
    keys : observation keys in concatenation order.
    key_dims : features of each key.
    object_layout : ``(observable, size)`` of the ``object`` key's parts, in order
        (:func:`tsdcore.sim.object_layout`); needed only where ``object`` is among ``keys``.
    """
    slices, offset = [], 0
    for key in keys:
        if key == "object":
            if sum(size for _, size in object_layout) != key_dims[key]:
                raise ValueError(f"object has {key_dims[key]} features, its layout "
                                 f"{[name for name, _ in object_layout]} {sum(s for _, s in object_layout)}")
            inner = offset
            for name, size in object_layout:
                if name.endswith("_quat") and size == QUATERNION_SIZE:
                    slices.append((inner, inner + size))
                inner += size
        elif key.endswith("_quat") and key_dims[key] == QUATERNION_SIZE:
            slices.append((offset, offset + QUATERNION_SIZE))
        offset += key_dims[key]
    return slices


def rotation_6d(quaternions: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w; robosuite's order) to (..., 6): the first two columns of
    their rotation matrices, column by column. Quaternions need not be normalised; an all-zero
    one (robosuite's value where it has none) gives zeros."""
    q = np.asarray(quaternions, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.divide(q, norm, out=np.zeros_like(q), where=norm > 0)
    x, y, z, w = np.moveaxis(q, -1, 0)
    first = [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)]
    second = [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)]
    return np.where(norm > 0, np.stack(first + second, axis=-1), 0.0)


def to_features(values: np.ndarray, slices: Sequence[tuple[int, int]]) -> np.ndarray:
    """(N, D) recorded observation vectors with each quaternion range of ``slices`` replaced, in
    place in the order, by its 6-D rotation: (N, D + 2 * len(slices)), float32."""
    values = np.asarray(values)
    if not slices:
        return values.astype(np.float32, copy=False)
    parts, start = [], 0
    for lo, hi in sorted(slices):
        parts += [values[:, start:lo], rotation_6d(values[:, lo:hi])]
        start = hi
    parts.append(values[:, start:])
    return np.concatenate(parts, axis=1).astype(np.float32)
