"""Camera images added to a demo file by replaying its recorded states.

``python -m tsdpipe.datasets.images --demos IN --out OUT`` writes a copy of ``IN`` whose every
demo also holds ``obs/<camera>_image`` (``(T, size, size, 3)`` uint8, upright; one compressed
chunk per frame): the image each camera saw at each recorded state (:mod:`tsdcore.cameras`).
``next_obs/<camera>_image`` holds the image after each action, as Robomimic's image datasets do
(the next state's; after the last action, the simulator steps it from the last recorded state).
Everything else (actions, states, low-dim observations, masks, provenance) is copied unchanged, so
datasets built from the copy carry the images of their kept frames. The same demos and settings
give a byte-identical file.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Sequence

from tsdcore import cameras, integrity, robomimic_io
from tsdcore.cli_util import write_json


def _file_extras(path: Path) -> tuple[dict, dict]:
    """The ``data`` group's own attributes (env_args and total aside) and the filter keys."""
    with robomimic_io.open_file(path) as f:
        attrs = {k: v for k, v in f["data"].attrs.items() if k not in ("env_args", "total")}
        mask_keys = list(f["mask"].keys()) if "mask" in f else []
    return attrs, {key: robomimic_io.read_mask(path, key) for key in mask_keys}


def add_images(demos_path: str | Path, out: str | Path, settings: cameras.CameraSettings,
               progress: bool = False) -> dict:
    """Write ``out``: ``demos_path`` with every camera's images; return the cost report.

    ValueError naming the file and demo for a demo without recorded states or a scene, or one
    that already holds images of a requested camera.
    """
    from tqdm import tqdm

    demos_path, out = Path(demos_path), Path(out)
    env_args = robomimic_io.read_env_args(demos_path)
    names = robomimic_io.list_demos(demos_path)
    demos = dict(robomimic_io.iter_demos(demos_path))
    for name, demo in demos.items():
        if demo.states.shape[1] == 0 or not demo.model_file:
            raise ValueError(f"{demos_path}: data/{name} has no recorded states or model_file to render from")
        present = [key for key in settings.keys if key in demo.obs]
        if present:
            raise ValueError(f"{demos_path}: data/{name}/obs already has {present[0]!r}")
    frames = sum(d.num_samples for d in demos.values())
    bar = tqdm(total=frames, desc=f"render {demos_path.name}", unit="frame", disable=not progress)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    scenes = ((name, demos[name].model_file, demos[name].states, demos[name].actions[-1]) for name in names)
    for name, images, next_images in cameras.render_demos(scenes, env_args, settings,
                                                          progress=lambda _, n: bar.update(n)):
        demos[name].obs.update(images)
        demos[name].next_obs.update(next_images)
    bar.close()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    attrs, masks = _file_extras(demos_path)
    robomimic_io.write_demos(out, [demos[n] for n in names], env_args, masks=masks or None,
                             file_attrs={**attrs, "cameras": list(settings.cameras), "image_size": settings.size,
                                         robomimic_io.RENDERED_FROM: integrity.digest(demos_path)})
    return {"demos": len(names), "frames": frames, "cameras": list(settings.cameras), "image_size": settings.size,
            "render_wall_s": wall, "render_cpu_s": cpu, "render_ms_per_frame": 1000 * cpu / max(frames, 1),
            "bytes": out.stat().st_size}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.datasets.images", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", type=Path, required=True, help="demo file with recorded states")
    parser.add_argument("--out", type=Path, required=True, help="the copy with images")
    parser.add_argument("--cameras", nargs="+", default=list(cameras.CAMERAS))
    parser.add_argument("--size", type=int, default=cameras.DEFAULT_IMAGE_SIZE, help="pixels (square)")
    parser.add_argument("--report", type=Path, help="JSON: frames, render CPU time, file size")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.out.resolve() == args.demos.resolve():
        raise ValueError(f"--out {args.out} is the input file; the images go into a copy")
    report = add_images(args.demos, args.out, cameras.CameraSettings(tuple(args.cameras), args.size),
                        progress=not args.no_progress)
    if args.report is not None:
        write_json(args.report, report)
    return 0


if __name__ == "__main__":
    from tsdcore.cli_util import run_cli

    raise SystemExit(run_cli(main))
