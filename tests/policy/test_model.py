import numpy as np
import pytest
import torch

from policy.config import PolicyConfig, load_config
from tsdcore.settings import parse_assignments as parse_set
from policy.model import ConditionalUnet1D, DiffusionPolicy, MinMaxNormalizer

from helpers import tiny_config


def test_unet_shapes():
    net = ConditionalUnet1D(action_dim=7, global_cond_dim=38, down_dims=(16, 32, 64), step_embed_dim=16)
    x = torch.randn(5, 16, 7)
    out = net(x, torch.randint(0, 100, (5,)), torch.randn(5, 38))
    assert out.shape == x.shape
    out = net(x, torch.tensor(3), torch.randn(5, 38))  # scalar step broadcasts
    assert out.shape == x.shape


def test_policy_loss_and_predict_shapes():
    cfg = tiny_config()
    policy = DiffusionPolicy(cfg, obs_dim=19, action_dim=7)
    policy.fit_normalizers(np.random.randn(100, 19), np.random.uniform(-1, 1, (100, 7)))
    batch = {"obs": torch.randn(4, cfg.n_obs_steps, 19), "action": torch.rand(4, cfg.horizon, 7)}
    loss = policy.compute_loss(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    act = policy.eval().predict_action(torch.randn(3, cfg.n_obs_steps, 19))
    assert act.shape == (3, cfg.n_action_steps, 7)
    seq = policy.sample(torch.randn(2, cfg.n_obs_steps, 19))
    assert seq.shape == (2, cfg.horizon, 7)
    # clip_sample keeps normalized actions in [-1, 1]: raw actions stay in the training range
    assert float(seq.abs().max()) <= 1.0 + 1e-4


def test_normalizer_round_trip_and_constant_dims():
    rng = np.random.default_rng(0)
    data = np.column_stack([rng.uniform(-3, 5, 200), np.full(200, 0.7), rng.normal(10, 0.01, 200)])
    norm = MinMaxNormalizer(3)
    norm.fit(data)
    x = torch.as_tensor(data, dtype=torch.float32)
    y = norm.normalize(x)
    assert torch.allclose(y[:, [0, 2]].min(0).values, torch.tensor([-1.0, -1.0]), atol=1e-5)
    assert torch.allclose(y[:, [0, 2]].max(0).values, torch.tensor([1.0, 1.0]), atol=1e-5)
    assert torch.allclose(y[:, 1], torch.zeros(200))  # constant dim -> 0, no blow-up
    assert torch.allclose(norm.unnormalize(y), x, atol=1e-4)
    # stored in the state dict
    other = MinMaxNormalizer(3)
    other.load_state_dict(norm.state_dict())
    assert torch.equal(other.scale, norm.scale) and bool(other.fitted)


def test_config_round_trip_and_errors(tmp_path):
    cfg = PolicyConfig()
    assert PolicyConfig.from_dict(cfg.to_dict()) == cfg
    paper = PolicyConfig.paper()
    assert paper.down_dims == (256, 512, 1024)
    assert PolicyConfig.from_dict({"preset": "paper"}) == paper
    with pytest.raises(ValueError, match="bogus_key"):
        PolicyConfig.from_dict({"bogus_key": 1})
    with pytest.raises(ValueError, match="lr"):
        PolicyConfig.from_dict({"lr": "fast"})
    got = load_config(None, parse_set(["down_dims=32,64", "lr=3e-4", "clip_sample=false", "train_steps=1e3"]))
    assert got.down_dims == (32, 64) and got.lr == 3e-4 and got.clip_sample is False and got.train_steps == 1000
    yaml_file = tmp_path / "c.yaml"
    yaml_file.write_text("preset: paper\nbatch_size: 64\n")
    got = load_config(yaml_file, {"seed": "3"})
    assert got.down_dims == (256, 512, 1024) and got.batch_size == 64 and got.seed == 3
    assert PolicyConfig().resolved_obs_keys(2)[-3:] == ["robot1_eef_pos", "robot1_eef_quat", "robot1_gripper_qpos"]


def test_ema_decay_schedule():
    cfg = PolicyConfig()
    decays = [cfg.ema_decay(s) for s in (1, 2, 10, 100, 10_000, 10**9)]
    assert decays[0] == 0.0
    assert all(a <= b for a, b in zip(decays, decays[1:]))
    assert decays[-1] == cfg.ema_max_decay


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_per_row_generators_make_a_row_independent_of_its_batch(eta):
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_config(ddim_eta=eta), obs_dim=5, action_dim=3).eval()
    policy.fit_normalizers(np.random.default_rng(0).normal(size=(50, 5)),
                           np.random.default_rng(1).normal(size=(50, 3)))
    obs = torch.randn(3, 2, 5)

    def gens(*seeds):
        return [torch.Generator().manual_seed(s) for s in seeds]

    batch = policy.sample(obs, gens(7, 8, 9))
    alone = policy.sample(obs[1:2], gens(8))
    torch.testing.assert_close(batch[1:2], alone, rtol=1e-5, atol=1e-5)
    other = policy.sample(obs[1:2], gens(123))
    assert not torch.allclose(alone, other)
    with pytest.raises(ValueError, match="2 generators for a batch of 3"):
        policy.sample(obs, gens(1, 2))
