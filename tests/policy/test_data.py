import numpy as np
import torch

from policy.data import SequenceDataset
from tsdcore import robomimic_io

KEYS = ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]


def brute_force_windows(path, keys, horizon, n_obs, n_act):
    """Pad each episode explicitly (first frame before, last after) and slide a window."""
    out_obs, out_act = [], []
    for _, demo in robomimic_io.iter_demos(path, keys):
        obs = np.concatenate([demo.obs[k].reshape(demo.num_samples, -1) for k in keys], axis=1)
        act = demo.actions
        before, after = n_obs - 1, n_act - 1
        extra = max(0, horizon - (len(act) + before + after))
        po = np.concatenate([obs[:1]] * before + [obs] + [obs[-1:]] * (after + extra))
        pa = np.concatenate([act[:1]] * before + [act] + [act[-1:]] * (after + extra))
        for i in range(len(pa) - horizon + 1):
            out_obs.append(po[i:i + n_obs])
            out_act.append(pa[i:i + horizon])
    return np.array(out_obs, dtype=np.float32), np.array(out_act, dtype=np.float32)


def test_windows_match_brute_force(demo_file):
    for horizon, n_obs, n_act in ((16, 2, 8), (8, 3, 4), (16, 1, 1)):
        ds = SequenceDataset(demo_file, KEYS, horizon, n_obs, n_act)
        ref_obs, ref_act = brute_force_windows(demo_file, KEYS, horizon, n_obs, n_act)
        got = ds.get(np.arange(len(ds)))
        assert got["obs"].shape == ref_obs.shape and got["action"].shape == ref_act.shape
        np.testing.assert_array_equal(got["obs"], ref_obs)
        np.testing.assert_array_equal(got["action"], ref_act)


def test_short_episodes_counted(demo_file):
    ds = SequenceDataset(demo_file, KEYS, 16, 2, 8)
    # lengths 40, 9, 5: a window needs L >= horizon - pad_before - pad_after = 8 frames
    assert ds.n_short_episodes == 1
    assert ds.summary()["episodes"] == 3
    assert ds.obs_dim == 10 + 3 + 4 + 2 and ds.action_dim == 7


def test_sample_batch_is_seeded_and_matches_get(demo_file):
    ds = SequenceDataset(demo_file, KEYS, 16, 2, 8)
    a = ds.sample_batch(32, torch.Generator().manual_seed(5))
    b = ds.sample_batch(32, torch.Generator().manual_seed(5))
    assert torch.equal(a["obs"], b["obs"]) and torch.equal(a["action"], b["action"])
    ids = torch.randint(0, len(ds), (32,), generator=torch.Generator().manual_seed(5)).numpy()
    ref = ds.get(ids)
    np.testing.assert_array_equal(a["obs"].numpy(), ref["obs"])
    np.testing.assert_array_equal(a["action"].numpy(), ref["action"])
    assert a["obs"].shape == (32, 2, ds.obs_dim) and a["action"].shape == (32, 16, ds.action_dim)


def test_missing_obs_key_is_clear(demo_file):
    import pytest

    with pytest.raises(KeyError, match="no_such_key"):
        SequenceDataset(demo_file, KEYS + ["no_such_key"], 16, 2, 8)
