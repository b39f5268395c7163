"""Run in LeRobot's own venv (not this project's): open a source dataset and a dataset made from
it with LeRobot's loader, and check that every frame of the second is the source's frame it came
from, as LeRobot returns them.

    python check_dataset.py SOURCE MADE MAP.npz

MAP holds, per frame of MADE in index order, ``source_index`` (the frame of SOURCE it must equal),
``episode_index`` and ``frame_index`` (its own numbering). Every other key of an item (numeric
features, the task, camera frames) must be equal. Prints one JSON line: frames checked, the video
decoder used and the first mismatches; exit 1 on any.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import torch

# The torchvision wheel served next to the CPU torch is a CUDA build whose compiled ops do not
# load; LeRobot needs only its Python transforms. Declaring the schemas of the two ops that
# torchvision registers fake implementations for lets it import.
for op in ("nms", "qnms"):
    try:
        torch.library.define(f"torchvision::{op}", "(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    except RuntimeError:
        pass  # already defined: the ops did load

import ledataset.datasets.lerobot_dataset as lerobot_dataset  # noqa: E402
from ledataset.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402

DECODER = "LeRobot's own"


def decode_with_pyav(video_path, timestamps, tolerance_s, backend=None):
    """LeRobot's decoding contract with PyAV doing the decoding: the frames nearest each timestamp,
    (N, C, H, W) float32 in [0, 1], an error beyond ``tolerance_s``.

    Used only where LeRobot's backends cannot run here: its PyAV backend calls
    ``torchvision.io.VideoReader``, which torchvision 0.28 no longer has, and torchcodec needs the
    system's FFmpeg libraries. Which file and timestamps are decoded is still LeRobot's choice.
    """
    import av

    with av.open(str(video_path)) as container:
        stream = container.streams.video[0]
        decoded = [(float(frame.pts * stream.time_base), frame.to_ndarray(format="rgb24"))
                   for frame in container.decode(stream)]
    times = np.array([t for t, _ in decoded])
    frames = []
    for ts in timestamps:
        nearest = int(np.argmin(np.abs(times - ts)))
        if abs(times[nearest] - ts) >= tolerance_s:
            raise ValueError(f"{video_path}: no frame within {tolerance_s} s of {ts} s (nearest {times[nearest]} s)")
        frames.append(torch.from_numpy(decoded[nearest][1]).permute(2, 0, 1).float() / 255.0)
    return torch.stack(frames)


try:
    import torchcodec  # noqa: F401
except ImportError:
    import torchvision.io

    if not hasattr(torchvision.io, "VideoReader"):
        lerobot_dataset.decode_video_frames = decode_with_pyav
        DECODER = "PyAV in LeRobot's place (its backends cannot run here)"


OWN_NUMBERING = ("index", "episode_index", "frame_index", "timestamp")


def _equal(a, b) -> bool:
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return a.dtype == b.dtype and a.shape == b.shape and bool(torch.equal(a, b))
    return a == b


def main(source_root: str, made_root: str, map_path: str) -> int:
    mapping = np.load(map_path, allow_pickle=False)
    source = LeRobotDataset("local/source", root=source_root)
    made = LeRobotDataset("local/made", root=made_root)
    mismatches = []
    if len(made) != len(mapping["source_index"]):
        mismatches.append(f"{len(made)} frames, expected {len(mapping['source_index'])}")
    for i in range(min(len(made), len(mapping["source_index"]))):
        item, original = made[i], source[int(mapping["source_index"][i])]
        if set(item) != set(original):
            mismatches.append(f"frame {i}: keys {sorted(item)} != {sorted(original)}")
        for key in sorted(set(item) & set(original) - set(OWN_NUMBERING)):
            if not _equal(item[key], original[key]):
                mismatches.append(f"frame {i}: {key} differs from source frame {int(mapping['source_index'][i])}")
        for key in ("episode_index", "frame_index"):
            if int(item[key]) != int(mapping[key][i]):
                mismatches.append(f"frame {i}: {key} {int(item[key])} != {int(mapping[key][i])}")
        if len(mismatches) > 20:
            break
    print(json.dumps({"frames": len(made), "decoder": DECODER, "mismatches": mismatches[:20]}))
    return 1 if mismatches else 0


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:]))
