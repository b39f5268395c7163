"""benchmarks/construction_study.py's verdict per construction, from a study's paired differences."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import construction_study  # noqa: E402


def differences(rows):
    return pd.DataFrame([{"dataset_a": a, "dataset_b": b, "metric": m, "mean_a": mean, "diff": d,
                          "ci_low": d - 0.1, "ci_high": d + 0.1, "resolved": abs(d) > 0.1}
                         for a, b, m, mean, d in rows])


def test_each_construction_pairs_its_condensed_arm_with_b3_and_its_own_random_arm():
    table = construction_study.construction_table(
        differences([("B2", "B3", "success", 0.6, -0.2), ("B2", "B3", "progress", 0.6, -0.05),
                     ("B2", "B1", "success", 0.6, -0.15), ("B2", "B1", "progress", 0.6, -0.12),
                     ("B2_decimated_joined", "B3", "success", 0.7, -0.08),
                     ("B2_decimated_joined", "B1_joined", "success", 0.7, 0.3),
                     # a pair of two random arms says nothing about a construction's verdict
                     ("B1_joined", "B3", "success", 0.4, -0.4)]),
        {"B2": {"frames": 16006, "frames_read": 16006, "segments": 327},
         "B2_decimated_joined": {"frames": 16006, "frames_read": 16006, "segments": 100}})
    assert list(table["construction"]) == ["segments", "decimated, joined"]  # the others were not measured
    segments, decimated = (row for _, row in table.iterrows())
    assert (segments["vs_full_success"], segments["vs_random_progress"], segments["success"]) == (-0.2, -0.12, 0.6)
    assert segments["vs_full_success_resolved"] and not segments["vs_full_progress_resolved"]
    assert decimated["random"] == "B1_joined" and decimated["vs_random_success"] == 0.3
    assert pd.isna(decimated["vs_full_progress"])

    text = construction_study.construction_markdown(table, eval_seed=1000)
    lines = text.splitlines()
    assert lines[2].startswith("| segments (B2 / B1) | 60.0% | 16006 (16006) | -20.0 [-30.0, -10.0]* | -5.0 [-15.0, +5.0] |")
    assert "| decimated, joined (B2_decimated_joined / B1_joined) | 70.0% |" in lines[3]
    assert "+30.0 [+20.0, +40.0]*" in lines[3] and "not measured" in lines[3]
    assert "Evaluation seed 1000" in text


def test_recorded_evaluations_carry_the_study_without_training(tmp_path):
    """Arms whose evaluations lie in ``--records`` are read, not trained: the study's tables come
    from the records alone and nothing is trained into ``--work``."""
    import json

    import failure_study

    records = tmp_path / "records" / "can" / "eval" / "seed1000_n20"
    for arm, failing in (("B3", 2), ("B2_joined", 12)):
        for seed in range(3):
            per_episode = [{"episode": i, "success": i >= failing, "steps": 10,
                            "phase": "placed" if i >= failing else "start",
                            "failure": None if i >= failing else "moving"} for i in range(20)]
            path = records / arm / f"seed{seed}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"task": "can", "train_seed": seed, "eval_seed": 1000, "episodes": 20,
                                        "successes": 20 - failing, "success_rate": (20 - failing) / 20,
                                        "per_episode": per_episode, "tags": {"dataset": arm}}))
    work, out = tmp_path / "work", tmp_path / "out"
    status = failure_study.main(["--task", "can", "--data", str(tmp_path / "absent_B3.hdf5"), "--variants", "",
                                 "--episodes", "20", "--work", str(work), "--records", str(tmp_path / "records"),
                                 "--out", str(out), "--reference", "B3",
                                 f"--data-variant=B3={tmp_path / 'absent_B3.hdf5'}",
                                 f"--data-variant=B2_joined={tmp_path / 'absent_joined.hdf5'}"])
    assert status == 0 and not work.exists()
    table = construction_study.construction_table(
        pd.read_csv(out / "failure_study_seed1000_differences.csv"), {})
    joined = table.set_index("construction").loc["joined"]
    assert joined["vs_full_success"] == pytest.approx(-0.5) and joined["vs_full_success_resolved"]
    assert pd.isna(joined["vs_random_success"])  # B1_joined was not among the records


def test_a_runs_config_file_sets_the_recipe_the_study_trains():
    """Square's arms train with the recipe of the run that built them: configs/five_tasks.yaml's
    (10000 steps, 6-D rotations) over config.yaml's (5000 steps, the default rotations)."""
    import failure_study

    repo = Path(__file__).resolve().parents[2]
    variant = failure_study.Variant("B2", repo / "B2.hdf5", data_name="B2")
    default = failure_study.training_config("square", variant, seed=1)
    five_tasks = failure_study.training_config("square", variant, seed=1,
                                               config_files=[repo / "configs" / "five_tasks.yaml"])
    assert (default.train_steps, five_tasks.train_steps) == (5000, 10000)
    assert five_tasks.rotations == "rotation_6d" != default.rotations
    assert five_tasks.seed == 1 and five_tasks.num_threads == 1


def test_the_thinned_arm_spaces_its_frames_evenly_through_every_demo():
    """B3_thinned_whole keeps B2's number of frames, at most one frame dropped in a row when it
    keeps more than half, each demo's share within a frame of the whole's."""
    import numpy as np

    lengths = (30, 25, 41)
    masks = construction_study.thinned_masks(lengths, 72)
    assert [len(m) for m in masks] == list(lengths) and sum(int(m.sum()) for m in masks) == 72
    flat = np.concatenate(masks)
    assert not (~flat[:-1] & ~flat[1:]).any()  # no two dropped frames side by side
    for n, mask in zip(lengths, masks):
        assert abs(int(mask.sum()) - n * 72 / sum(lengths)) <= 1


def test_every_arm_has_one_way_to_be_built():
    """ARMS (the study's order) names each of the run's arms, rebuilt arms and arms built here once."""
    parts = (construction_study.RUN_ARMS, tuple(construction_study.REBUILT), tuple(construction_study.BUILT_HERE))
    assert sorted(construction_study.ARMS) == sorted(name for part in parts for name in part)
