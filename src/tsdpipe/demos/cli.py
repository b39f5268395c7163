"""Stage 1, demonstrations: ``python -m tsdpipe.demos <verb> ...``.

Verbs
-----
scripted   generate successful demos with the robosuite scripted expert (offline)
robomimic  download a Robomimic PH low-dim file (verified, resumable) and import it
validate   check any demo file: groups, keys, lengths, NaN/inf, action dimension
replay     replay recorded actions from recorded initial states; share that succeed

Every verb that writes a demo file validates it before it is renamed into place, and writes a
JSON of figures (counts, lengths, wall time) next to it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Sequence

from tsdcore import robomimic_io, sim
from tsdcore.cli_util import dispatch, write_json


def _cmd_scripted(args: argparse.Namespace) -> None:
    from tsdpipe.demos.scripted import generate_demos
    from tsdcore.validate import validate_demo_file

    start = time.perf_counter()
    demos, stats = generate_demos(args.task, args.n_demos, args.seed, progress=True)
    env_args = sim.env_args_for(args.task)
    robomimic_io.write_demos(
        args.out, demos, env_args,
        file_attrs={"source": "scripted", "expert_seed": args.seed, "task": args.task},
    )
    summary = validate_demo_file(args.out, task=args.task)
    stats.update(source="scripted", file=str(args.out), validation=summary,
                 wall_s=round(time.perf_counter() - start, 3))
    write_json(args.stats, stats)


def _cmd_robomimic(args: argparse.Namespace) -> None:
    from tsdpipe.demos.robomimic import fetch_robomimic, import_robomimic
    from tsdcore.validate import validate_demo_file

    start = time.perf_counter()
    raw = fetch_robomimic(args.task, version=args.version, data_dir=args.data_dir, base_url=args.base_url)
    import_robomimic(raw, args.out, args.task)
    summary = validate_demo_file(args.out, task=args.task)
    write_json(args.stats, {
        "task": args.task, "source": "robomimic", "version": args.version, "raw_file": str(raw),
        "file": str(args.out), "validation": summary, "wall_s": round(time.perf_counter() - start, 3),
    })


def _cmd_validate(args: argparse.Namespace) -> None:
    from tsdcore.validate import validate_demo_file

    summary = validate_demo_file(args.file, task=args.task)
    print(" ".join(f"{k}={v}" for k, v in summary.items()))


def _cmd_replay(args: argparse.Namespace) -> None:
    from tsdpipe.demos.scripted import replay_check
    from tsdcore.validate import validate_demo_file

    start = time.perf_counter()
    validate_demo_file(args.file)
    names = robomimic_io.list_demos(args.file)
    if args.n_demos:
        names = names[: args.n_demos]
    env_args = robomimic_io.read_env_args(args.file)
    with robomimic_io.open_file(args.file) as f:
        demos = [robomimic_io.read_demo(f, name, obs_keys=()) for name in names]
    report = replay_check(demos, env_args)
    report.update(file=str(args.file), demos=names, wall_s=round(time.perf_counter() - start, 3))
    write_json(args.out, report)
    print(f"replayed {len(names)} demos: {report['replay_success_share']:.1%} succeed")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.demos", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)

    p = verbs.add_parser("scripted", help="generate demos with the scripted expert")
    p.add_argument("--task", required=True, choices=sorted(sim.TASKS))
    p.add_argument("--n-demos", type=int, required=True, help="successful demos to keep")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="demo file (Robomimic HDF5)")
    p.add_argument("--stats", type=Path, required=True, help="JSON of generation figures")
    p.set_defaults(run=_cmd_scripted)

    p = verbs.add_parser("robomimic", help="download and import a Robomimic PH low-dim file")
    p.add_argument("--task", required=True, choices=sorted(sim.TASKS))
    p.add_argument("--version", default="v1.5", choices=["v1.5", "v1.4.1"])
    p.add_argument("--data-dir", type=Path, default=Path("data/robomimic"))
    p.add_argument("--base-url", default=None,
                   help="download host override (mirror, tests): Hub endpoint for v1.5, URL prefix for v1.4.1")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--stats", type=Path, required=True)
    p.set_defaults(run=_cmd_robomimic)

    p = verbs.add_parser("validate", help="validate a demo file")
    p.add_argument("file", type=Path)
    p.add_argument("--task", choices=sorted(sim.TASKS), default=None,
                   help="expected task (default: from env_args)")
    p.set_defaults(run=_cmd_validate)

    p = verbs.add_parser("replay", help="replay recorded actions from recorded initial states")
    p.add_argument("file", type=Path)
    p.add_argument("--out", type=Path, required=True, help="JSON report")
    p.add_argument("--n-demos", type=int, default=0, help="replay the first N demos (0 = all)")
    p.set_defaults(run=_cmd_replay)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return dispatch(build_parser(), argv)
