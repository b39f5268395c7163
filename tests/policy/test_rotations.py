"""Quaternions as 6-D rotations: the conversion, where the quaternions are, a real Square demo
whose relative quaternion flips sign, and a policy trained and evaluated on the converted vector."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from policy.rotations import quaternion_slices, rotation_6d, to_features


def test_rotation_6d_is_the_first_two_matrix_columns_and_the_same_for_q_and_minus_q():
    q = Rotation.random(50, random_state=0).as_quat()  # x, y, z, w
    matrices = Rotation.from_quat(q).as_matrix()
    expected = np.concatenate([matrices[:, :, 0], matrices[:, :, 1]], axis=1)
    np.testing.assert_allclose(rotation_6d(q), expected, atol=1e-12)
    np.testing.assert_allclose(rotation_6d(-q), expected, atol=1e-12)
    np.testing.assert_allclose(rotation_6d(3 * q), expected, atol=1e-12)  # not normalised
    assert not rotation_6d(np.zeros((2, 4))).any()  # robosuite's zeros where it has no value


def test_quaternions_are_found_in_keys_and_inside_object():
    layout = [("Can_to_robot0_eef_pos", 3), ("Can_to_robot0_eef_quat", 4), ("Can_pos", 3), ("Can_quat", 4)]
    keys = ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]
    dims = {"object": 14, "robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2}
    assert quaternion_slices(keys, dims, layout) == [(3, 7), (10, 14), (17, 21)]
    assert quaternion_slices(["robot0_eef_pos", "robot0_eef_quat"], dims) == [(3, 7)]  # no object: no layout
    with pytest.raises(ValueError, match="object has 14 features, its layout"):
        quaternion_slices(keys, dims, layout[:2])


def test_to_features_replaces_each_quaternion_in_place():
    rng = np.random.default_rng(0)
    q1, q2 = Rotation.random(2, random_state=1).as_quat()
    row = np.concatenate([[1.0, 2.0], q1, [3.0], q2, [4.0, 5.0]])
    values = np.stack([row, row])
    out = to_features(values, [(2, 6), (7, 11)])
    assert out.shape == (2, 13 - 8 + 12) and out.dtype == np.float32
    np.testing.assert_allclose(out[0], np.concatenate([[1, 2], rotation_6d(q1), [3], rotation_6d(q2), [4, 5]]),
                               rtol=1e-6)
    plain = rng.random((3, 5))
    np.testing.assert_array_equal(to_features(plain, []), plain.astype(np.float32))


@pytest.fixture(scope="module")
def square_demo():
    from tsdpipe.demos.scripted import generate_demos

    demos, _ = generate_demos("square", 1, 5, progress=False)
    return demos[0]


def test_a_square_demo_flips_the_nut_to_hand_quaternion_and_its_rotation_is_continuous(square_demo):
    from tsdcore import sim

    layout = sim.object_layout_for(sim.env_args_for("square"))
    assert [name for name, _ in layout] == ["SquareNut_to_robot0_eef_pos", "SquareNut_to_robot0_eef_quat",
                                           "SquareNut_pos", "SquareNut_quat"]
    obs = square_demo.obs["object"]
    (lo, hi), _ = quaternion_slices(["object"], {"object": obs.shape[1]}, layout)
    q = obs[:, lo:hi]
    steps = np.sum(q[1:] * q[:-1], axis=1)
    assert (steps < 0).sum() >= 3  # the recorded quaternion jumps to its negative, again and again
    assert np.abs(np.diff(q, axis=0)).max() > 1.5
    assert np.abs(np.diff(rotation_6d(q), axis=0)).max() < 0.3  # the rotation itself moves smoothly


def test_a_policy_trained_on_6d_rotations_evaluates_with_the_same_conversion(demo_file, tmp_path):
    from helpers import tiny_config
    from policy.evaluate import evaluate
    from policy.model import load_policy
    from policy.train import train

    summary = train(tiny_config(train_steps=2, checkpoint_every=0, rotations="rotation_6d"), demo_file,
                    tmp_path / "run", progress=False)
    plain = train(tiny_config(train_steps=2, checkpoint_every=0), demo_file, tmp_path / "plain", progress=False)
    policy, meta = load_policy(tmp_path / "run" / "policy.pt", "cpu")
    # Lift: cube_quat inside object (cube_pos 3, cube_quat 4, gripper_to_cube_pos 3), then robot0_eef_quat
    assert meta["quaternion_slices"] == [[3, 7], [13, 17]] and meta["recorded_obs_dim"] == 19
    assert meta["obs_dim"] == 19 + 2 * 2 == plain["dataset"]["obs_dim"] + 4
    assert summary["dataset"]["quaternions_as_rotation_6d"] == 2
    assert "quaternion_slices" not in load_policy(tmp_path / "plain" / "policy.pt", "cpu")[1]
    result = evaluate(tmp_path / "run" / "policy.pt", demo_file, episodes=1, seed=0, out=tmp_path / "e.json",
                      workers=1, max_steps=4)
    assert result["per_episode"][0]["steps"] == 4
