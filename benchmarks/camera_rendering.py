"""What camera images cost: offscreen rendering of recorded states and an image policy's training step.

Renders the recorded states of a demo file (default: scripted Lift demos made here) with
:class:`tsdcore.cameras.CameraRenderer` (no MSAA, shadows or reflections, a buffer the image's size)
and, for comparison, with ``mujoco.Renderer`` at the scene's own quality (robosuite's camera
observations), and prints ms per frame of each camera, the per-demo scene setup, and what rendering
100 demos of the file's mean length would cost in CPU-minutes. With ``--train-steps`` it also times
the image policy's training step (the config's encoder, batch 64 by default) beside the low-dim one.

    python benchmarks/camera_rendering.py [--demos FILE] [--n-demos 3] [--size 84] [--train-steps 20]

CPU time counts every thread of the process (Mesa's software renderer may use several).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from tsdcore import cameras, robomimic_io, sim


def _scripted_demos(folder: Path, n_demos: int) -> Path:
    import subprocess
    import sys

    out = folder / "lift.hdf5"
    subprocess.run([sys.executable, "-m", "tsdpipe.demos", "scripted", "--task", "lift", "--n-demos", str(n_demos),
                    "--seed", "0", "--out", str(out), "--stats", str(folder / "stats.json")],
                   check=True, capture_output=True)
    return out


def _model_quality_ms(env, states, camera: str, size: int) -> float:
    """ms per frame of ``mujoco.Renderer`` with the scene's own quality settings."""
    import mujoco

    renderer = mujoco.Renderer(env.sim.model._model, size, size)
    try:
        start = time.process_time()
        for state in states:
            env.sim.set_state_from_flattened(state)
            env.sim.forward()
            renderer.update_scene(env.sim.data._data, camera=camera)
            renderer.render()
        return 1000 * (time.process_time() - start) / len(states)
    finally:
        renderer.close()


def rendering(path: Path, size: int) -> dict:
    env_args = robomimic_io.read_env_args(path)
    demos = list(robomimic_io.iter_demos(path))
    env = sim.make_env(env_args, seed=0)
    out: dict = {"demos": len(demos), "frames": int(sum(d.num_samples for _, d in demos)), "size": size}
    try:
        setup, per_camera = [], {c: [] for c in cameras.CAMERAS}  # setup: one camera's render context
        for _, demo in demos:
            sim.restore(env, demo.model_file, demo.states[0])
            for camera in cameras.CAMERAS:
                with cameras.CameraRenderer(cameras.CameraSettings((camera,), size)) as renderer:
                    start = time.process_time()
                    renderer.render(env)  # the scene's render context
                    setup.append(time.process_time() - start)
                    start = time.process_time()
                    for state in demo.states:
                        env.sim.set_state_from_flattened(state)
                        renderer.render(env)
                    per_camera[camera].append(1000 * (time.process_time() - start) / demo.num_samples)
        out["ms_per_frame"] = {c: float(np.mean(v)) for c, v in per_camera.items()}
        out["scene_setup_s"] = float(np.mean(setup))  # one context serves every camera of a scene
        last = demos[-1][1]
        sim.restore(env, last.model_file, last.states[0])
        out["model_quality_ms_per_frame"] = {c: _model_quality_ms(env, last.states, c, size) for c in cameras.CAMERAS}
    finally:
        env.close()
    mean_length = out["frames"] / out["demos"]
    both = sum(out["ms_per_frame"].values())
    out["projected_cpu_min_100_demos"] = 100 * (mean_length * both / 1000 + out["scene_setup_s"]) / 60
    return out


def training(path: Path, size: int, steps: int, batch: int) -> dict:
    import torch

    from policy.config import PolicyConfig
    from policy.train import train
    from tsdpipe.datasets.images import add_images

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        images = Path(tmp) / "images.hdf5"
        add_images(path, images, cameras.CameraSettings(size=size))
        base = dict(train_steps=steps, batch_size=batch, checkpoint_every=0, log_every=steps, num_threads=1)
        arms = {"low_dim": dict(base),
                "image small_cnn": dict(base, observations="image", crop_size=size - size // 10,
                                        obs_keys=("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"))}
        out = {}
        for _ in range(2):  # alternated, best of two
            for name, values in arms.items():
                summary = train(PolicyConfig.from_dict(values), images, Path(tmp) / name.replace(" ", "_"),
                                progress=False)
                ms = 1000 / summary["steps_per_s"]
                out[name] = min(out.get(name, ms), ms)
        return {"step_ms": out, "batch_size": batch}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", type=Path, help="demo file (default: scripted Lift demos made now)")
    parser.add_argument("--n-demos", type=int, default=3)
    parser.add_argument("--size", type=int, default=cameras.DEFAULT_IMAGE_SIZE)
    parser.add_argument("--train-steps", type=int, default=0, help="also time the training step (0: no)")
    parser.add_argument("--batch-size", type=int, default=64)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.demos or _scripted_demos(Path(tmp), args.n_demos)
        report = {"rendering": rendering(path, args.size)}
        if args.train_steps:
            report["training"] = training(path, args.size, args.train_steps, args.batch_size)
    report["cpu"] = __import__("policy.train", fromlist=["cpu_model"]).cpu_model()
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
