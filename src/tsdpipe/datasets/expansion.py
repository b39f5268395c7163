"""Dataset expansion (paper section 4): from a small base set, extra data around salient intervals.

``python -m tsdpipe.datasets.expansion build`` writes two datasets of a task, each a standalone Robomimic
file written by :func:`tsdpipe.datasets.build.write_segments` like every other dataset:

``A3_expand_salient``
    ``A3`` (the base subset A, whole trajectories) plus *new recordings of salient intervals*.
    The held-out demos (B minus A) are the collection sessions: each one's salient intervals
    (precise or agile, widened by ``datasets.margin``; runs shorter than
    ``datasets.min_segment_frames`` dropped, as for every dataset) are re-recorded in the
    simulator. The scripted expert is rebuilt from the held-out demo's scene, initial state and
    ``expert_seed`` and replayed to the interval's start (checked bit for bit against the
    recording: any difference is an error, it means the expert or the simulator changed); its
    random generator is then reseeded from ``(task, datasets.seed, demo, start)`` and exactly the
    interval's length of samples is recorded from there. The expert runs on to check that the
    task still succeeds; intervals whose continuation fails are dropped and counted.
``A3_expand_full``
    ``A3`` plus the same number of frames of *whole held-out demos*: taken in a seeded order (the
    same order in which held-out demos give their intervals), the last one cut to a prefix so
    that the added frame counts of both datasets are equal exactly. (Should the remainder be
    shorter than ``min_segment_frames``, the previous demo gives up a few frames to it.)

What a new recording is, honestly: its first state is the held-out demo's state at the interval
start, bit for bit; from the first action on it is a new realisation of the expert's step noise
and phase-start choices (Square's nut-turn goal). The plan the expert drew when it was built
(phase durations, via points, grasp offsets, its tempo) stays that of the held-out demo, so the
recording follows the same plan with a different tremor — ``max_eef_deviation_m`` in each
segment's attrs and the report says how far it strays. The intervals come from the TSD masks of
``saliency.h5``, i.e. TSD run on the whole set B (held-out demos included), not on A alone.

Segment attrs: every segment has ``source_demo``, ``source_start``, ``source_end`` (half-open
frame range of the source demo). New recordings also carry ``new_recording = 1``,
``continuation_seed``, ``source_expert_seed``, ``continuation_success_step`` and
``max_eef_deviation_m``; their frames are *not* the source demo's frames.

Budget (config ``datasets.expansion``): ``held_out_share`` of the held-out demos (seeded order)
give intervals; ``max_new_frames`` caps the added frames (intervals that would exceed it are
skipped). Cost: one replay from the demo start per interval plus the continuation to success,
about one demo's worth of simulation per interval.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from tsdcore import robomimic_io
from tsdcore.validate import validate_demo_file
from tsdpipe.datasets import build as dataset_build
from tsdpipe.datasets import selection
from tsdpipe.datasets.registry import BuildParams, ExpansionParams, dataset_spec, settings_from_args

SALIENT = "A3_expand_salient"
FULL = "A3_expand_full"
EXPANSION_NAMES = (SALIENT, FULL)


@dataclass(frozen=True)
class Interval:
    """A salient interval ``[start, end)`` of demo number ``demo`` (index in the demo file)."""

    demo: int
    start: int
    end: int

    @property
    def length(self) -> int:
        return self.end - self.start


# ---------------------------------------------------------------------------------------------
# Planning (pure)


def held_out_indices(n_demos: int, a_fraction: float, seed: int) -> np.ndarray:
    """Sorted indices of the demos not in the base subset A; ValueError if there are none."""
    base = selection.subset_indices(n_demos, a_fraction, seed)
    held = np.setdiff1d(np.arange(n_demos), base)
    if len(held) == 0:
        raise ValueError(
            f"datasets.a_fraction={a_fraction} puts all {n_demos} demos in the base subset A, leaving no "
            "held-out demos for dataset expansion; lower datasets.a_fraction (e.g. 0.5)")
    return held


def held_out_order(held_out: Sequence[int], share: float, seed: int) -> np.ndarray:
    """The held-out demos in a seeded order, the first ``round(share * n)`` (at least one)."""
    if not 0.0 < share <= 1.0:
        raise ValueError(f"datasets.expansion.held_out_share must be in (0, 1], got {share}")
    order = np.random.default_rng([seed, 0xF]).permutation(np.asarray(held_out))
    return order[: max(1, int(round(share * len(order))))]


def salient_intervals(precise: np.ndarray, agile: np.ndarray, margin: int,
                      min_frames: int) -> tuple[list[tuple[int, int]], int]:
    """Runs of ``precise | agile`` widened by ``margin``; runs shorter than ``min_frames`` are
    dropped. Returns the ``(start, end)`` runs and the number dropped."""
    mask = selection.dilate(np.asarray(precise, dtype=bool) | np.asarray(agile, dtype=bool), margin)
    kept, dropped = selection.drop_short_runs([mask], min_frames)
    return selection.segments(kept[0]), dropped


def plan_intervals(order: Sequence[int], precise: Sequence[np.ndarray], agile: Sequence[np.ndarray],
                   margin: int, min_frames: int) -> tuple[list[Interval], int]:
    """Intervals to re-record: demos in ``order``, each one's intervals in time order.

    ``precise`` / ``agile`` are indexed by demo number. Returns the plan and the number of runs
    dropped as too short.
    """
    plan, dropped = [], 0
    for demo in order:
        runs, d = salient_intervals(precise[demo], agile[demo], margin, min_frames)
        dropped += d
        plan += [Interval(int(demo), s, e) for s, e in runs]
    return plan, dropped


def full_masks(lengths: Sequence[int], n_frames: int, min_frames: int) -> list[np.ndarray]:
    """Exactly ``n_frames`` frames of whole demos taken in order, the last one cut to a prefix.

    Demos shorter than ``min_frames`` are passed over. If the last prefix would be shorter than
    ``min_frames``, the previous demo is shortened so that both are at least ``min_frames``.
    """
    masks = [np.zeros(int(n), dtype=bool) for n in lengths]
    remaining, taken = int(n_frames), []
    for i, n in enumerate(int(n) for n in lengths):
        if remaining == 0:
            break
        if n < min_frames:
            continue
        if n <= remaining:
            masks[i][:] = True
            remaining -= n
            taken.append(i)
        elif remaining >= min_frames:
            masks[i][:remaining] = True
            remaining = 0
        elif taken and lengths[taken[-1]] - (min_frames - remaining) >= min_frames:
            masks[taken[-1]][lengths[taken[-1]] - (min_frames - remaining):] = False
            masks[i][:min_frames] = True
            remaining = 0
        else:
            break
    if remaining:
        raise ValueError(f"whole held-out demos cannot give exactly {n_frames} frames in runs of at least "
                         f"datasets.min_segment_frames={min_frames} (lengths {list(lengths)[:10]}...)")
    return masks


# ---------------------------------------------------------------------------------------------
# Recording and writing


def _check_scripted(f, demo_file, names: Sequence[str]) -> None:
    for name in names:
        if "expert_seed" not in f["data"][name].attrs:
            raise ValueError(
                f"{demo_file}: {name} has no 'expert_seed' attribute. Dataset expansion re-records "
                "salient intervals with the scripted expert, rebuilt from each held-out demo's seed, so it "
                "needs demos recorded by it (demos.source: scripted); demos from another source, e.g. "
                "downloaded Robomimic human data, cannot be re-recorded")


def record_plan(demo_file: str | Path, task: str, plan: Sequence[Interval], seed: int,
                max_new_frames: int | None, min_frames: int, *, progress: bool = False):
    """Re-record the planned intervals on one environment; return segments, sources and stats.

    Intervals that would take the added frames past ``max_new_frames`` are skipped; those whose
    continuation never succeeds are dropped. Both are counted in the stats.
    """
    from tqdm import tqdm

    from tsdcore import sim
    from tsdpipe.demos import scripted

    env_args = robomimic_io.read_env_args(demo_file)
    names = robomimic_io.list_demos(demo_file)
    if sim.task_of_env_args(env_args).name != task:
        raise ValueError(f"{demo_file} holds {env_args.get('env_name')} demos, not task {task!r}")
    with robomimic_io.open_file(demo_file) as f:
        _check_scripted(f, demo_file, sorted({names[iv.demo] for iv in plan}, key=robomimic_io.demo_index))
    env = sim.make_env(env_args, seed=0)
    segments_out, sources, failed, skipped, deviations = [], [], [], 0, []
    added = steps = 0
    start_time = time.perf_counter()
    bar = tqdm(total=len(plan), desc=f"expansion {task}", unit="interval", disable=not progress)
    try:
        with robomimic_io.open_file(demo_file) as f:
            cache: dict[int, robomimic_io.Demo] = {}
            for iv in plan:
                bar.update(1)
                if max_new_frames is not None:
                    if max_new_frames - added < min_frames:
                        break
                    if added + iv.length > max_new_frames:
                        skipped += 1
                        continue
                if iv.demo not in cache:
                    cache.clear()
                    cache[iv.demo] = robomimic_io.read_demo(f, names[iv.demo])
                cseed = scripted.continuation_seed(task, seed, iv.demo, iv.start)
                new, info = scripted.record_interval(env, task, cache[iv.demo], iv.start, iv.end, cseed)
                steps += info["steps"]
                if new is None:
                    failed.append([names[iv.demo], iv.start, iv.end])
                    continue
                new.attrs.update(source_demo=names[iv.demo], source_start=iv.start, source_end=iv.end,
                                 new_recording=1, max_eef_deviation_m=info["max_eef_deviation_m"])
                deviations.append(info["max_eef_deviation_m"])
                segments_out.append(new)
                sources.append(names[iv.demo])
                added += iv.length
    finally:
        bar.close()
        env.close()
    stats = {
        "planned_intervals": len(plan),
        "planned_frames": int(sum(iv.length for iv in plan)),
        "recorded_intervals": len(segments_out),
        "failed_intervals": failed,
        "skipped_over_budget": skipped,
        "new_frames": added,
        "sim_steps": steps,
        "sim_seconds": round(time.perf_counter() - start_time, 3),
        "max_eef_deviation_m": {"mean": float(np.mean(deviations)) if deviations else 0.0,
                                "max": float(np.max(deviations)) if deviations else 0.0},
    }
    return segments_out, sources, stats


def build(demo_file: str | Path, saliency_file: str | Path, task: str, out_salient: str | Path,
          out_full: str | Path, params: BuildParams, expansion: ExpansionParams,
          *, progress: bool = False) -> dict:
    """Build both expansion datasets of a task; return the report (rows of both under ``rows``)."""
    start_time = time.perf_counter()
    names, lengths, precise, agile, source_sha, saliency_sha = dataset_build.read_source(demo_file, saliency_file)
    if expansion.max_new_frames is not None and expansion.max_new_frames < 1:
        raise ValueError(f"datasets.expansion.max_new_frames must be >= 1 or null, got {expansion.max_new_frames}")
    base = selection.subset_indices(len(names), params.a_fraction, params.seed)
    held = held_out_indices(len(names), params.a_fraction, params.seed)
    order_all = held_out_order(held, 1.0, params.seed)
    order = held_out_order(held, expansion.held_out_share, params.seed)
    plan, dropped = plan_intervals(order, precise, agile, params.margin, params.min_segment_frames)
    if not plan:
        raise ValueError(f"{saliency_file}: the {len(order)} held-out demos used have no salient interval of at "
                         f"least datasets.min_segment_frames={params.min_segment_frames} frames")
    new_segments, new_sources, stats = record_plan(demo_file, task, plan, params.seed, expansion.max_new_frames,
                                                   params.min_segment_frames, progress=progress)
    if not new_segments:
        raise RuntimeError(f"{task}: no salient interval was re-recorded ({len(stats['failed_intervals'])} "
                           f"continuations failed, {stats['skipped_over_budget']} over budget)")
    n_new = stats["new_frames"]

    base_names = [names[i] for i in base]
    base_keep, base_dropped = selection.kept_masks(dataset_spec("A3"), [lengths[i] for i in base],
                                                  [precise[i] for i in base], [agile[i] for i in base], params)
    base_segments, base_sources = dataset_build.kept_segments(demo_file, base_names, base_keep)
    n_base = int(sum(d.num_samples for d in base_segments))
    full_keep = full_masks([lengths[i] for i in order_all], n_new, params.min_segment_frames)
    full_segments, full_sources = dataset_build.kept_segments(demo_file, [names[i] for i in order_all], full_keep)
    n_full = int(sum(d.num_samples for d in full_segments))
    if n_full != n_new:  # full_masks guarantees it; a mismatch is a bug, not bad input
        raise AssertionError(f"full expansion adds {n_full} frames, salient expansion {n_new}")

    env_args = robomimic_io.read_env_args(demo_file)
    common = {"source_sha256": source_sha, "saliency_sha256": saliency_sha, "build_params": repr(params),
              "expansion_params": repr(expansion), "base_frames": n_base, "added_frames": n_new}
    rows = {}
    for name, extra, extra_sources, out, dropped_here in (
            (SALIENT, new_segments, new_sources, out_salient, base_dropped + dropped),
            (FULL, full_segments, full_sources, out_full, base_dropped)):
        row = dataset_build.write_segments(out, [*base_segments, *extra], [*base_sources, *extra_sources], env_args,
                                      params=params, file_attrs={"dataset": name, **common}, dropped=dropped_here)
        rows[name] = {"task": task, "dataset": name, **row, "base_frames": n_base, "added_frames": n_new,
                      "added_segments": len(extra)}
    rows[SALIENT]["failed_intervals"] = len(stats["failed_intervals"])
    report = {
        "task": task,
        "params": asdict(params),
        "expansion": asdict(expansion),
        "base_demos": len(base),
        "held_out_demos": len(held),
        "held_out_demos_used": len(order),
        "full_demos_used": int(sum(bool(m.any()) for m in full_keep)),
        "dropped_short_intervals": dropped,
        **stats,
        "sim_seconds_per_held_out_demo": round(stats["sim_seconds"] / len(order), 3),
        "wall_s": round(time.perf_counter() - start_time, 3),
        "rows": rows,
    }
    return report


def plan_summary(demo_file: str | Path, saliency_file: str | Path, params: BuildParams,
                 expansion: ExpansionParams) -> dict:
    """What ``build`` would re-record, without the simulator: demos, intervals, frames."""
    names, lengths, precise, agile, _, _ = dataset_build.read_source(demo_file, saliency_file)
    held = held_out_indices(len(names), params.a_fraction, params.seed)
    order = held_out_order(held, expansion.held_out_share, params.seed)
    plan, dropped = plan_intervals(order, precise, agile, params.margin, params.min_segment_frames)
    return {"held_out_demos": len(held), "held_out_demos_used": len(order), "intervals": len(plan),
            "frames": int(sum(iv.length for iv in plan)), "dropped_short_intervals": dropped,
            "replay_steps": int(sum(iv.start for iv in plan)),
            "plan": [[names[iv.demo], iv.start, iv.end] for iv in plan]}


# ---------------------------------------------------------------------------------------------
# CLI


def _cmd_build(args) -> None:
    from tsdcore.cli_util import write_json

    validate_demo_file(args.demos, task=args.task)
    report = build(args.demos, args.saliency, args.task, args.out_salient, args.out_full,
                   *settings_from_args(args.set, BuildParams, ExpansionParams), progress=not args.no_progress)
    write_json(args.row_salient, report["rows"][SALIENT])
    write_json(args.row_full, report["rows"][FULL])
    write_json(args.report, report)
    for name in EXPANSION_NAMES:
        row = report["rows"][name]
        print(f"{args.task} {name}: {row['demos']} demos, {row['segments']} segments, {row['frames']} frames "
              f"({row['base_frames']} base + {row['added_frames']} added)")
    print(f"{args.task}: {report['recorded_intervals']} intervals re-recorded, "
          f"{len(report['failed_intervals'])} failed, {report['sim_seconds']} s of simulation")


def _cmd_plan(args) -> None:
    import json

    validate_demo_file(args.demos)
    print(json.dumps(plan_summary(args.demos, args.saliency,
                                  *settings_from_args(args.set, BuildParams, ExpansionParams)), indent=2))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.datasets.expansion", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    for verb, helptext, run in (("build", "build A3_expand_salient and A3_expand_full of a task", _cmd_build),
                                ("plan", "print the intervals build would re-record (no simulation)", _cmd_plan)):
        p = verbs.add_parser(verb, help=helptext)
        p.add_argument("--demos", type=Path, required=True)
        p.add_argument("--saliency", type=Path, required=True)
        dataset_build.add_settings_argument(p, BuildParams, ExpansionParams)
        p.set_defaults(run=run)
        if verb == "build":
            p.add_argument("--task", required=True)
            p.add_argument("--out-salient", type=Path, required=True)
            p.add_argument("--row-salient", type=Path, required=True)
            p.add_argument("--out-full", type=Path, required=True)
            p.add_argument("--row-full", type=Path, required=True)
            p.add_argument("--report", type=Path, required=True, help="JSON: plan, failures, simulation cost")
            p.add_argument("--no-progress", action="store_true")
    from tsdcore.cli_util import dispatch

    return dispatch(parser, argv)


if __name__ == "__main__":
    from tsdcore.cli_util import run_cli

    raise SystemExit(run_cli(main))
