"""The camera path as a real Snakemake run (configs/smoke_images.yaml): Lift demos rendered from
two cameras, B3 built from them, an image policy trained a few steps and evaluated with its
cameras rendered in every rollout step."""

from __future__ import annotations

import json

import h5py
import pytest
import yaml

from helpers import REPO, run_snakemake
from policy.model import policy_metadata

pytestmark = pytest.mark.slow

CONFIG = REPO / "configs" / "smoke_images.yaml"


def test_the_image_smoke_run_renders_trains_and_evaluates_an_image_policy(tmp_path):
    settings = yaml.safe_load(CONFIG.read_text())
    size = settings["images"]["size"]
    results = tmp_path / settings["results_dir"]
    target = "/".join((settings["results_dir"], "lift", "eval", "B3", "seed0.json"))
    proc = run_snakemake(tmp_path, "-j2", "--configfile", str(CONFIG), "--", target, cache_dir=tmp_path / "cache")
    assert "demo_images" in proc.stdout + proc.stderr

    report = json.loads((results / "lift" / "demos_images.json").read_text())
    assert report["cameras"] == ["agentview", "robot0_eye_in_hand"] and report["image_size"] == size
    with h5py.File(results / "lift" / "datasets" / "B3.hdf5", "r") as f:
        demo = f["data/demo_0"]
        assert demo["obs/agentview_image"].shape == (demo.attrs["num_samples"], size, size, 3)
        assert "robot0_eye_in_hand_image" in demo["next_obs"]
    meta = policy_metadata(results / "lift" / "policies" / "B3" / "seed0" / "policy.pt")
    assert meta["image_size"] == size and meta["config"]["observations"] == "image"
    assert meta["obs_keys"] == settings["policy"]["params"]["obs_keys"]
    outcome = json.loads((tmp_path / target).read_text())
    assert outcome["episodes"] == settings["policy"]["episodes"]
    assert all(e["steps"] == settings["policy"]["eval_max_steps"] for e in outcome["per_episode"])
