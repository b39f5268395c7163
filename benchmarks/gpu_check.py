"""The paper-size image policy on a CUDA device: training speed, and a CUDA step against a CPU one.

    python benchmarks/gpu_check.py [--steps 300] [--data FILE] [--tolerance 1e-3]

The policy is ``PolicyConfig.paper()`` seeing both cameras through ResNet-18 encoders
(``observations: image``, ``image_encoder: resnet18``, 84-pixel images cropped to 76) at the image
Diffusion Policy's batch of 64. The data: ``--data`` (a demo file with camera images,
``python -m tsdpipe.datasets.images``), else a few random-action Lift demos recorded and rendered
here (MuJoCo's EGL backend: the GPU's driver where it has one, Mesa's software renderer otherwise).

1. **Agreement.** From the same initial weights, the same batch, noise and diffusion steps (centre
   crops), the loss and the gradient of one step are computed on the CPU and on CUDA (TF32 off);
   the check passes when the losses differ by at most ``--tolerance`` (relative) and the gradients'
   cosine similarity is at least ``1 - tolerance``.
2. **Speed.** ``--steps`` optimizer steps of the real training loop (:func:`policy.train.train`) on
   CUDA; prints steps/s and samples/s.

Exits 0 when the check passes, 1 when it fails, 2 where there is no CUDA device (nothing checked).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import torch

from policy.config import PolicyConfig
from policy.data import SequenceDataset, obs_keys_for
from policy.model import DiffusionPolicy
from tsdcore import robomimic_io

PROPRIO = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


def paper_image_config(**overrides) -> PolicyConfig:
    return PolicyConfig.paper(observations="image", image_encoder="resnet18", obs_keys=PROPRIO, crop_size=76,
                              batch_size=64, **overrides)


def _image_demos(folder: Path) -> Path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from helpers import write_random_demo_file  # the tests' random-action demo files

    from tsdcore.cameras import CameraSettings
    from tsdpipe.datasets.images import add_images

    demos = write_random_demo_file(folder / "lift.hdf5", lengths=(60, 60), seed=0)
    add_images(demos, folder / "lift_images.hdf5", CameraSettings(size=84))
    return folder / "lift_images.hdf5"


def _loss_and_gradient(policy: DiffusionPolicy, batch: dict, noise: torch.Tensor, t: torch.Tensor):
    device = policy.device
    policy.zero_grad(set_to_none=True)
    obs = batch["obs"].to(device)
    images = {k: v.to(device) for k, v in batch["images"].items()}
    action = policy.action_normalizer.normalize(batch["action"].to(device))
    loss = policy.denoising_loss(action, policy._cond(obs, images), noise.to(device), t.to(device))
    loss.backward()
    gradient = torch.cat([p.grad.reshape(-1).double().cpu() for p in policy.parameters() if p.grad is not None])
    return float(loss.detach().cpu()), gradient


def agreement(cfg: PolicyConfig, data: Path, device: str = "cuda") -> dict:
    """Loss and gradient of one step on the CPU and on ``device`` from the same weights and draws."""
    import copy

    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False
    dataset = SequenceDataset(data, obs_keys_for(cfg, robomimic_io.read_env_args(data)), cfg.horizon,
                              cfg.n_obs_steps, cfg.n_action_steps, image_keys=cfg.image_keys)
    torch.manual_seed(cfg.seed)
    cpu = DiffusionPolicy(cfg, dataset.obs_dim, dataset.action_dim)
    cpu.fit_normalizers(dataset.obs, dataset.actions)
    other = copy.deepcopy(cpu).to(device)
    generator = torch.Generator().manual_seed(0)
    batch = dataset.sample_batch(cfg.batch_size, generator)
    noise = torch.randn(batch["action"].shape, generator=generator)
    t = torch.randint(0, cfg.num_train_timesteps, (cfg.batch_size,), generator=generator)
    loss_cpu, grad_cpu = _loss_and_gradient(cpu, batch, noise, t)
    loss_other, grad_other = _loss_and_gradient(other, batch, noise, t)
    cosine = float(torch.nn.functional.cosine_similarity(grad_cpu, grad_other, dim=0))
    return {"loss_cpu": loss_cpu, f"loss_{torch.device(device).type}": loss_other,
            "loss_relative_difference": abs(loss_cpu - loss_other) / max(abs(loss_cpu), 1e-12),
            "gradient_cosine": cosine, "parameters": int(grad_cpu.numel())}


def speed(cfg: PolicyConfig, data: Path, steps: int, folder: Path) -> dict:
    from policy.train import train

    torch.backends.cuda.matmul.allow_tf32 = True
    torch.backends.cudnn.allow_tf32 = True
    summary = train(cfg.replace(train_steps=steps, checkpoint_every=0, log_every=max(1, steps // 10), device="cuda"),
                    data, folder / "speed", progress=False)
    return {key: summary[key] for key in ("steps", "steps_per_s", "samples_per_s", "final_loss", "parameters",
                                          "image_encoder_parameters", "device")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--data", type=Path)
    parser.add_argument("--tolerance", type=float, default=1e-3)
    args = parser.parse_args()
    if not torch.cuda.is_available():
        print("no CUDA device: nothing checked (run this where a GPU is)")
        return 2
    cfg = paper_image_config()
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or _image_demos(Path(tmp))
        report = {"device": torch.cuda.get_device_name(0), "torch": torch.__version__,
                  "agreement": agreement(cfg, data), "training": speed(cfg, data, args.steps, Path(tmp))}
    check = report["agreement"]
    report["passed"] = (check["loss_relative_difference"] <= args.tolerance
                        and check["gradient_cosine"] >= 1 - args.tolerance)
    print(json.dumps(report, indent=2))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
