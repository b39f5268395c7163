"""Image policies: per-camera encoders, crops, training, the policy file, rollouts that render."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from helpers import tiny_config
from policy import vision
from policy.config import PolicyConfig
from policy.data import SequenceDataset
from policy.model import DiffusionPolicy, load_policy, policy_metadata
from tsdcore import cameras

PROPRIO = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


def image_config(**overrides) -> PolicyConfig:
    values = dict(observations="image", obs_keys=PROPRIO, crop_size=28, image_features=8, train_steps=3,
                  checkpoint_every=0)
    values.update(overrides)
    return tiny_config(**values)


@pytest.fixture(scope="module")
def image_demo_file(tmp_path_factory):
    from helpers import write_random_demo_file
    from tsdpipe.datasets.images import add_images

    folder = tmp_path_factory.mktemp("image_demos")
    demos = write_random_demo_file(folder / "lift.hdf5", lengths=(20, 9), seed=0)
    add_images(demos, folder / "lift_images.hdf5", cameras.CameraSettings(size=32))
    return folder / "lift_images.hdf5"


def test_an_image_policy_trains_is_saved_and_rolls_out_rendering_its_cameras(image_demo_file, tmp_path):
    from policy.evaluate import evaluate
    from policy.train import train

    summary = train(image_config(), image_demo_file, tmp_path / "run", progress=False)
    assert summary["dataset"]["image_keys"] == ["agentview_image", "robot0_eye_in_hand_image"]
    assert summary["dataset"]["image_size"] == 32 and summary["image_encoder_parameters"] > 0
    assert np.isfinite(summary["final_loss"])
    meta = policy_metadata(tmp_path / "run" / "policy.pt")
    assert meta["image_size"] == 32
    policy, _ = load_policy(tmp_path / "run" / "policy.pt", "cpu")
    assert sorted(policy.image_encoders) == ["agentview_image", "robot0_eye_in_hand_image"]
    result = evaluate(tmp_path / "run" / "policy.pt", image_demo_file, episodes=2, seed=0,
                      out=tmp_path / "eval.json", max_steps=10)
    assert result["episodes"] == 2 and all(e["steps"] == 10 for e in result["per_episode"])
    assert json.loads((tmp_path / "eval.json").read_text())["env_steps"] == 20


def test_one_camera_policy_reads_and_renders_that_camera_only(image_demo_file, tmp_path):
    from policy.evaluate import evaluate
    from policy.train import train

    train(image_config(cameras=("robot0_eye_in_hand",)), image_demo_file, tmp_path / "run", progress=False)
    policy, _ = load_policy(tmp_path / "run" / "policy.pt", "cpu")
    assert list(policy.image_encoders) == ["robot0_eye_in_hand_image"]
    assert evaluate(tmp_path / "run" / "policy.pt", image_demo_file, episodes=1, max_steps=4)["episodes"] == 1


def test_the_same_seed_trains_the_same_image_policy(image_demo_file, tmp_path):
    from policy.train import train

    losses = [train(image_config(), image_demo_file, tmp_path / f"run{i}", progress=False)["loss_curve"]
              for i in range(2)]
    assert losses[0] == losses[1]
    assert (tmp_path / "run0" / "policy.pt").read_bytes() == (tmp_path / "run1" / "policy.pt").read_bytes()


def test_a_low_dim_policy_has_no_image_encoder_whatever_the_image_settings(demo_file):
    torch.manual_seed(0)
    plain = DiffusionPolicy(tiny_config(), 10, 7).state_dict()
    torch.manual_seed(0)
    other = DiffusionPolicy(tiny_config(cameras=("agentview",), crop_size=40, image_encoder="resnet18"), 10, 7)
    assert not any(key.startswith("image_encoders") for key in other.state_dict())
    assert all(torch.equal(plain[k], v) for k, v in other.state_dict().items()) and plain.keys() == other.state_dict().keys()


def test_a_file_without_the_images_is_an_error_naming_the_key(demo_file):
    with pytest.raises(KeyError, match="agentview_image"):
        SequenceDataset(demo_file, PROPRIO, 8, 2, 4, image_keys=("agentview_image",))


def test_the_crop_must_fit_the_images(image_demo_file, tmp_path):
    from policy.train import train

    with pytest.raises(ValueError, match="32 pixels wide, under crop_size 40"):
        train(image_config(crop_size=40), image_demo_file, tmp_path / "run", progress=False)


def test_random_crops_lie_inside_the_image_and_inference_crops_the_centre():
    images = torch.arange(4 * 10 * 10, dtype=torch.float32).reshape(4, 1, 10, 10)
    centre = vision.crop(images, 6)
    assert torch.equal(centre, images[:, :, 2:8, 2:8])
    generator = torch.Generator().manual_seed(0)
    crops = vision.crop(images[:1].expand(64, 1, 10, 10).contiguous(), 6, generator)
    offsets = set()
    for crop in crops:
        top, left = divmod(int(crop[0, 0, 0].item()), 10)
        assert top <= 4 and left <= 4
        assert torch.equal(crop[0], images[0, 0, top: top + 6, left: left + 6])
        offsets.add((top, left))
    assert len(offsets) > 10  # each image its own offset


@pytest.mark.parametrize("encoder, size", [("small_cnn", 28), ("resnet18", 76)])
def test_each_encoder_maps_images_to_its_features(encoder, size):
    torch.manual_seed(0)
    net = vision.make_encoder(encoder, size, 12)
    assert net(torch.rand(3, 3, size, size) * 2 - 1).shape == (3, 12)


def test_spatial_softmax_finds_a_bright_spot():
    pool = vision.SpatialSoftmax(1, 9, 9, keypoints=1)
    with torch.no_grad():
        pool.keypoints.weight.fill_(1.0)
        pool.keypoints.bias.zero_()
    maps = torch.zeros(1, 1, 9, 9)
    maps[0, 0, 2, 6] = 50.0  # row 2 of 9 (y = -0.5), column 6 (x = 0.5)
    np.testing.assert_allclose(pool(maps)[0].detach().numpy(), [0.5, -0.5], atol=1e-4)


@pytest.mark.parametrize("values, message", [
    (dict(observations="video"), "observations must be 'low_dim' or 'image'"),
    (dict(observations="image", cameras=()), "cameras must name at least one camera"),
    (dict(observations="image", image_encoder="vit"), "image_encoder must be one of"),
    (dict(observations="image", crop_size=8), "crop_size must be >= 16"),
])
def test_bad_image_settings_are_errors_naming_them(values, message):
    with pytest.raises(ValueError, match=message):
        PolicyConfig.from_dict(values)


def test_the_gpu_checks_comparison_of_two_devices_runs_and_agrees_with_itself_on_the_cpu(image_demo_file):
    # benchmarks/gpu_check.py compares a CPU and a CUDA step; here the same code with the CPU twice
    import importlib.util

    from helpers import REPO

    spec = importlib.util.spec_from_file_location("gpu_check", REPO / "benchmarks" / "gpu_check.py")
    gpu_check = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gpu_check)
    paper = gpu_check.paper_image_config()
    assert paper.image_encoder == "resnet18" and paper.down_dims == (256, 512, 1024) and paper.image_keys
    result = gpu_check.agreement(image_config(batch_size=4), image_demo_file, device="cpu")
    assert result["loss_relative_difference"] == 0.0 and result["gradient_cosine"] > 1 - 1e-9
    assert result["parameters"] > 0


def test_a_rollout_renders_only_the_frames_its_policy_looks_at(image_demo_file, tmp_path, monkeypatch):
    from policy import evaluate as evaluation
    from policy.train import train

    train(image_config(), image_demo_file, tmp_path / "run", progress=False)
    policy = tmp_path / "run" / "policy.pt"
    rendered = []
    original = evaluation._ObservationReader.__call__

    def counting(self, raw, env, images=True):
        rendered.append(images)
        return original(self, raw, env, images)

    monkeypatch.setattr(evaluation._ObservationReader, "__call__", counting)
    skipping = evaluation.evaluate(policy, image_demo_file, episodes=2, max_steps=24)["per_episode"]
    # n_action_steps 8, n_obs_steps 2: the first frame, then 2 of each chunk's 8
    assert sum(rendered) == 2 * (1 + 3 * 2) and len(rendered) == 2 * (1 + 24)

    monkeypatch.setattr(evaluation._ObservationReader, "__call__", lambda self, raw, env, images=True:
                        original(self, raw, env, True))
    assert evaluation.evaluate(policy, image_demo_file, episodes=2, max_steps=24)["per_episode"] == skipping
