"""The paper's datasets of a recorded LeRobot v3.0 dataset, written as LeRobot v3.0 datasets.

``python -m tsdpipe.datasets.recorded build --recording DIR --saliency S --name B2 --out DIR``
keeps the frames the dataset's rule keeps (:func:`tsdpipe.datasets.selection.kept_masks`, the
same rule and settings as for the simulated tasks, in the ``segments`` layout whatever
``datasets.layout`` says) and writes every kept run of frames as an episode of a new LeRobot
dataset:

- every per-frame feature of the recording is carried over, values and dtypes unchanged, with
  the frame's task; ``timestamp`` and ``frame_index`` restart at 0 in each new episode;
- each episode's metadata row records where it came from: ``source_episode_index`` and the
  half-open frame range ``source_from_frame`` / ``source_to_frame``;
- camera streams are not re-encoded: each new episode refers to the source's MP4 file with the
  time range of its frames (``from_timestamp`` shifted by ``source_from_frame / fps``), and the
  files are hard-linked (copied where links are not possible) into the new dataset.

The saliency file must have been computed from this very recording (its sha256 is checked).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np

from tsdcore import lerobot_io
from tsdpipe.datasets.registry import BuildParams, dataset_spec, settings_from_args
from tsdpipe.datasets.selection import kept_masks, segments, subset_indices


def read_recording_masks(recording: Path, saliency: Path | None, episodes: lerobot_io.Episodes):
    """Precise and agile masks of every episode (all False without a saliency file)."""
    lengths = [len(next(iter(episodes.features.values()))[i]) for i in range(len(episodes.names))]
    if saliency is None:
        return lengths, [np.zeros(n, bool) for n in lengths], [np.zeros(n, bool) for n in lengths], ""
    from tsdcore import integrity
    from tsdpipe.datasets.build import masks_of_source

    precise, agile = masks_of_source(saliency, recording, "recording", episodes.source_sha256, episodes.names)
    return lengths, precise, agile, integrity.digest(saliency)


def build(recording: str | Path, saliency: str | Path | None, name: str, out: str | Path,
          params: BuildParams) -> dict:
    """Build dataset ``name`` of a recording as a LeRobot dataset at ``out``; its frame-count row."""
    recording, out = Path(recording), Path(out)
    spec = dataset_spec(name)
    if spec.kind == "expansion":
        raise ValueError(f"{name}: dataset expansion re-records demos with the simulator; a recording has none")
    if spec.kind != "full" and saliency is None:
        raise ValueError(f"{name} needs a saliency file (--saliency)")
    info = lerobot_io.read_info(recording)
    features = lerobot_io.numeric_features(info)
    episodes = lerobot_io.read_lerobot(recording, [*features, "task_index"] if "task_index" in info["features"]
                                       else features)
    lengths, precise, agile, saliency_sha = read_recording_masks(
        recording, None if spec.kind == "full" else Path(saliency), episodes)
    n = len(episodes.names)
    chosen = np.arange(n) if spec.subset == "B" else subset_indices(n, params.a_fraction, params.seed)
    keep, dropped = kept_masks(spec, [lengths[i] for i in chosen], [precise[i] for i in chosen],
                               [agile[i] for i in chosen], dataclasses.replace(params, layout="segments"))
    rows = lerobot_io.read_episodes_table(recording)
    cameras = {key: lerobot_io.video_refs(recording, rows, key) for key in lerobot_io.video_features(info)}
    new_episodes, metadata, refs = [], [], {key: [] for key in cameras}
    for i, mask in zip(chosen, keep):
        for start, stop in segments(mask):
            new_episodes.append({f: episodes.features[f][i][start:stop] for f in episodes.features})
            metadata.append({"source_episode_index": int(episodes.index[i]), "source_from_frame": start,
                             "source_to_frame": stop})
            for key, source in cameras.items():
                ref = source[i]
                refs[key].append(lerobot_io.VideoRef(ref.chunk_index, ref.file_index,
                                                     ref.from_timestamp + start / episodes.fps,
                                                     ref.from_timestamp + stop / episodes.fps))
    if not new_episodes:
        raise ValueError(f"{out}: no segment of at least datasets.min_segment_frames={params.min_segment_frames} "
                         "frames is kept")
    tasks = lerobot_io.read_tasks(recording)
    lerobot_io.write_lerobot(out, new_episodes, episodes.fps, tasks=tasks, robot_type=info.get("robot_type"),
                             episode_metadata=metadata,
                             videos={key: (info["features"][key], refs[key]) for key in cameras},
                             video_source=recording, video_path=info.get("video_path") or lerobot_io.VIDEO_PATH)
    sources = {m["source_episode_index"] for m in metadata}
    frames = int(sum(m["source_to_frame"] - m["source_from_frame"] for m in metadata))
    return {"dataset": name, "demos": len(sources),
            "starts_kept": len({m["source_episode_index"] for m in metadata if m["source_from_frame"] == 0}),
            "segments": len(new_episodes), "frames": frames, "frames_read": frames,
            "dropped_segments": dropped, "source_sha256": episodes.source_sha256, "saliency_sha256": saliency_sha}


def main(argv: Sequence[str] | None = None) -> int:
    from tsdcore.cli_util import dispatch, write_json
    from tsdpipe.datasets.build import add_settings_argument

    def run(args):
        (params,) = settings_from_args(args.set, BuildParams)
        write_json(args.row, {"task": args.task, **build(args.recording, args.saliency, args.name, args.out, params)})

    parser = argparse.ArgumentParser(prog="python -m tsdpipe.datasets.recorded", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("build", help="one dataset of a recording, as a LeRobot v3.0 dataset")
    p.add_argument("--recording", type=Path, required=True, help="the LeRobot v3.0 dataset folder")
    p.add_argument("--task", default="recording", help="the recording's name in the frame-count row")
    p.add_argument("--saliency", type=Path, default=None, help="its saliency file (python -m tsd detect)")
    p.add_argument("--name", required=True, help="A1-A3, B1-B3, B2_no_agile, B2_no_precise")
    p.add_argument("--out", type=Path, required=True, help="the new dataset's folder (must not exist)")
    p.add_argument("--row", type=Path, required=True, help="JSON of its frame counts")
    add_settings_argument(p)
    p.set_defaults(run=run)
    return dispatch(parser, argv)


if __name__ == "__main__":
    from tsdcore.cli_util import run_cli

    raise SystemExit(run_cli(main))
