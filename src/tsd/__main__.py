"""``python -m tsd``: the detector on demonstrations and recordings.

Inputs: a Robomimic HDF5 file (``robot*_eef_pos``), a LeRobot v3.0 dataset folder, a NumPy
``.npz`` or a CSV file (:mod:`tsdcore.recordings`; for the last three ``--position`` names the
end-effector position, e.g. ``observation.state:0:3`` or ``ee_x,ee_y,ee_z``).

Verbs
-----
detect       masks and curves of every demo -> saliency file (tsdcore.saliency_file)
plot         the task's saliency figures (trajectories, entropy valleys, v²κ peaks), PNG and PDF
convergence  ΔM and ΔH as demos are added one at a time -> JSON and a figure
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Sequence

import yaml

from tsd.config import TSDConfig


def make_config(path: Path | None, overrides: dict) -> TSDConfig:
    """TSDConfig from an optional YAML mapping plus ``--set`` overrides; unknown keys are named."""
    from tsdcore.settings import from_mapping

    values = {}
    if path is not None:
        loaded = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(loaded, dict):
            raise ValueError(f"{path}: expected a mapping of TSDConfig fields")
        values.update(loaded)
    values.update(overrides)
    return from_mapping(TSDConfig, values, what="TSD")


def read_input(args: argparse.Namespace, path: Path):
    """The trajectories (:class:`tsdcore.recordings.Trajectories`) at ``path`` by the reader options
    (orientations only where the verb has the options for them)."""
    from tsdcore.recordings import read_trajectories

    return read_trajectories(path, position=args.position, quaternion=getattr(args, "quaternion", None),
                             orientation=getattr(args, "orientation", False), episode_column=args.episode_column,
                             fps=args.fps, default_hz=args.hz)


def detect_file(args: argparse.Namespace) -> tuple:
    """Detect every arm of an input: (trajectories, {arm: Saliency})."""
    from tsd.detect import detect
    from tsdcore.settings import parse_assignments

    config = make_config(args.config, parse_assignments(args.set))
    recording = read_input(args, args.input)
    per_arm = {arm: detect(positions, hz=recording.hz, orientations=recording.orientations.get(arm), config=config)
               for arm, positions in recording.positions.items()}
    return recording, per_arm


def _cmd_detect(args: argparse.Namespace) -> None:
    from tsdcore.saliency_file import write_saliency

    start = time.perf_counter()
    recording, per_arm = detect_file(args)
    names = recording.names
    seconds = time.perf_counter() - start
    write_saliency(args.out, names, per_arm, source_file=str(args.input),
                   source_sha256=recording.source_sha256, hz=recording.hz)
    precise = sum(int(m.sum()) for s in per_arm.values() for m in s.precise)
    agile = sum(int(m.sum()) for s in per_arm.values() for m in s.agile)
    total = sum(len(m) for s in per_arm.values() for m in s.precise)
    summary = {"demos": len(names), "arms": list(per_arm), "frames": total // len(per_arm),
               "precise_share": precise / total, "agile_share": agile / total, "detect_s": round(seconds, 3)}
    if args.summary:
        args.summary.parent.mkdir(parents=True, exist_ok=True)
        args.summary.write_text(json.dumps(summary, indent=2) + "\n")
    print(" ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items()))


def _cmd_convergence(args: argparse.Namespace) -> None:
    import numpy as np

    from tsd import plots
    from tsd.convergence import convergence
    from tsdcore.figure_file import save
    from tsdcore.cli_util import write_json

    recording, per_arm = detect_file(args)
    result = {"demos": len(recording.names), "max_demos": args.max_demos, "arms": {}}
    for arm, sal in per_arm.items():
        curves = convergence(recording.positions[arm], sal, max_demos=args.max_demos)
        # NaN (undefined at n = 1) is written as null
        as_list = lambda a: [None if not np.isfinite(v) else float(v) for v in a]  # noqa: E731
        result["arms"][arm] = {"n": curves.n.tolist(), "delta_m": as_list(curves.delta_m),
                               "delta_h": as_list(curves.delta_h)}
    write_json(args.out, result)
    title = args.title or Path(args.input).parent.name
    save(plots.plot_convergence(result["arms"], title=title), args.figure)


FIGURES = ("trajectories", "entropy", "centripetal")


def _cmd_plot(args: argparse.Namespace) -> None:
    from tsd import plots
    from tsd.precise import rejected_dips
    from tsdcore.figure_file import save
    from tsdcore.saliency_file import read_arm, read_masks

    names, _, _, attrs = read_masks(args.saliency)
    hz = float(attrs["hz"])
    recording = read_input(args, args.demos)
    if recording.names != names:
        raise ValueError(f"{args.demos}: its episodes are not those of {args.saliency} "
                         f"({len(recording.names)} against {len(names)})")
    title = args.title or Path(args.demos).parent.name
    arms = {arm: read_arm(args.saliency, arm) for arm in json.loads(attrs["arms"])}
    config = json.loads(attrs["config"])
    paths, entropy, centripetal = {}, {}, []
    for arm, data in arms.items():
        positions = recording.positions[arm]
        demos = data["demos"]
        paths[arm] = (positions, [demos[n]["precise"].astype(bool) for n in names],
                      [demos[n]["agile"].astype(bool) for n in names])
        curves, threshold = data["curves"], float(data["attrs"]["valley_threshold"])
        rejected = rejected_dips(curves["entropy_weighted"], threshold, curves["valley_bounds"],
                                 curves["boundary"].astype(bool), curves["median_speed"],
                                 config["precise_max_speed_mps"], config["valley_min_frames"])
        entropy[arm] = (curves, threshold, rejected)
        # the reference demo and the demos with the most agile frames show the peaks best
        ranked = sorted(names, key=lambda n: -int(demos[n]["agile"].sum()))
        shown = list(dict.fromkeys([str(data["attrs"]["reference_demo"]), *ranked]))[: max(2, 4 // len(arms))]
        prefix = f"{arm} " if len(arms) > 1 else ""
        centripetal += [(f"{prefix}{n}", demos[n]) for n in shown]
    Path(args.prefix).parent.mkdir(parents=True, exist_ok=True)
    figures = {
        "trajectories": plots.plot_trajectories(paths, title=title, max_demos=args.max_demos),
        "entropy": plots.plot_entropy(entropy, hz, title=title),
        "centripetal": plots.plot_centripetal(centripetal, hz, title=title),
    }
    for name in FIGURES:
        save(figures[name], f"{args.prefix}{name}")


def _add_reader_options(p: argparse.ArgumentParser) -> None:
    """How a recording's trajectories are found (LeRobot, npz, CSV inputs)."""
    p.add_argument("--position", default=None, metavar="FEATURE",
                   help="end-effector position of a recording: NAME[:START:STOP] (LeRobot, npz) or "
                        "three CSV columns x,y,z (m)")
    p.add_argument("--episode-column", default=None,
                   help="episode ids of an npz / CSV file (default episode_index / episode)")
    p.add_argument("--fps", type=float, default=None, help="frame rate of an npz / CSV file that does not record it")
    p.add_argument("--hz", type=float, default=20.0, help="rate of a Robomimic file whose env_args has no control_freq")


def _add_detector_options(p: argparse.ArgumentParser) -> None:
    """Input and detector options shared by the verbs that run the detector."""
    p.add_argument("input", type=Path,
                   help="Robomimic HDF5 (obs/robot*_eef_pos), LeRobot v3.0 folder, .npz or .csv")
    _add_reader_options(p)
    p.add_argument("--orientation", action="store_true",
                   help="use robot*_eef_quat (Robomimic) in the DTW distance (needs orientation_weight_m_per_rad > 0)")
    p.add_argument("--quaternion", default=None, metavar="FEATURE",
                   help="orientation of a recording (x, y, z, w), as --position; for the DTW distance")
    p.add_argument("--config", type=Path, default=None, help="YAML mapping of TSDConfig fields")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TSDConfig field")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m tsd", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("detect", help="masks and curves of every demo or episode")
    _add_detector_options(p)
    p.add_argument("--out", type=Path, required=True, help="saliency file (HDF5)")
    p.add_argument("--summary", type=Path, default=None, help="JSON of label shares and timing")
    p.set_defaults(run=_cmd_detect)
    p = verbs.add_parser("convergence", help="ΔM and ΔH vs number of demos")
    _add_detector_options(p)
    p.add_argument("--out", type=Path, required=True, help="JSON of n, ΔM, ΔH per arm")
    p.add_argument("--figure", required=True, help="figure path stem: writes <stem>.png and <stem>.pdf")
    p.add_argument("--max-demos", type=int, default=None, help="evaluate n = 1..MAX only")
    p.add_argument("--title", default=None)
    p.set_defaults(run=_cmd_convergence)
    p = verbs.add_parser("plot", help="saliency figures of a task")
    p.add_argument("saliency", type=Path)
    p.add_argument("--demos", type=Path, required=True, help="the demos or recording the saliency came from")
    _add_reader_options(p)
    p.add_argument("--prefix", required=True, help="path prefix: writes <prefix>trajectories.png|pdf, ...")
    p.add_argument("--title", default=None)
    p.add_argument("--max-demos", type=int, default=30)
    p.set_defaults(run=_cmd_plot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from tsdcore.cli_util import dispatch

    return dispatch(build_parser(), argv)


if __name__ == "__main__":
    from tsdcore.cli_util import run_cli

    sys.exit(run_cli(main))
