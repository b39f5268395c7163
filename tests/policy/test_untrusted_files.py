"""Policy and checkpoint files from elsewhere are read as tensors and JSON: a crafted pickle runs nothing."""

import json
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch

from policy import tensor_file
from helpers import tiny_config
from policy.model import POLICY_FORMAT, load_policy
from policy.train import CHECKPOINT_FORMAT, read_checkpoint, train
from tsdcore import integrity


class _CreatesMarker:
    """Unpickling this calls ``open(marker, "w")``: the file appears iff the pickle was loaded."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _old_style_payload(marker) -> dict:
    return {"format": "tsd-diffusion-policy/1", "config": {}, "state_dict": _CreatesMarker(marker)}


def _write_torch_save(path, marker):
    torch.save(_old_style_payload(marker), path)
    integrity.record(path)  # whoever can replace the file can replace its sidecar too
    return path


def _write_raw_pickle(path, marker):
    path.write_bytes(pickle.dumps(_old_style_payload(marker), protocol=2))
    integrity.record(path)
    return path


def _cli(*args, cwd):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "policy", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


def _one_error_line(proc) -> str:
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, proc.stderr[-2000:]
    return lines[0]


def test_the_crafted_files_do_run_code_when_unpickled(tmp_path):
    """Control: the payloads below are live, so their markers' absence later means something."""
    for write, load in ((_write_torch_save, lambda p: torch.load(p, weights_only=False)),
                        (_write_raw_pickle, lambda p: pickle.loads(p.read_bytes()))):
        marker = tmp_path / f"control_{write.__name__}"
        load(write(tmp_path / f"{write.__name__}.pt", marker))
        assert marker.exists()


TRAIN_SETS = ["--set", "down_dims=16,32", "--set", "diffusion_step_embed_dim=16", "--set", "batch_size=8",
              "--set", "num_threads=1", "--set", "device=cpu", "--set", "train_steps=1", "--set", "checkpoint_every=0"]


def test_cli_refuses_crafted_pickles_as_policy_and_checkpoint(demo_file, tmp_path):
    marker = tmp_path / "code_ran"

    policy = _write_torch_save(tmp_path / "policy.pt", marker)
    line = _one_error_line(_cli("evaluate", "--policy", str(policy), "--data", str(demo_file), "--episodes", "1",
                                "--out", str(tmp_path / "eval.json"), cwd=tmp_path))
    assert str(policy) in line and "pickle" in line and POLICY_FORMAT in line, line
    assert not (tmp_path / "eval.json").exists()

    out = tmp_path / "run"
    out.mkdir()
    checkpoint = _write_torch_save(out / "checkpoint.pt", marker)
    line = _one_error_line(_cli("train", "--data", str(demo_file), "--out", str(out), "--resume", "--no-progress",
                                *TRAIN_SETS, cwd=tmp_path))
    assert str(checkpoint) in line and "pickle" in line and CHECKPOINT_FORMAT in line, line
    assert not (out / "policy.pt").exists()

    # The pipeline's --auto-resume: an unusable checkpoint is reported and training starts afresh.
    _write_raw_pickle(out / "checkpoint.pt", marker)
    proc = _cli("train", "--data", str(demo_file), "--out", str(out), "--auto-resume", "--no-progress",
                *TRAIN_SETS, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "checkpoint not usable" in proc.stderr and "pickle" in proc.stderr and "starting afresh" in proc.stderr
    assert read_checkpoint(out / "checkpoint.pt")["step"] == 1
    assert not marker.exists()


def test_loaders_refuse_every_other_kind_of_file(demo_file, tmp_path):
    marker = tmp_path / "code_ran"
    run = tmp_path / "run"
    train(tiny_config(train_steps=2, checkpoint_every=0), demo_file, run, progress=False)
    cases = {
        "raw pickle": (_write_raw_pickle(tmp_path / "raw.pt", marker), "pickle"),
        "torch.save": (_write_torch_save(tmp_path / "zip.pt", marker), "pickle"),
        "text": (tmp_path / "notes.pt", "not a policy file"),
        "empty": (tmp_path / "empty.pt", "not a policy file"),
        "checkpoint as policy": (run / "checkpoint.pt", f"format '{CHECKPOINT_FORMAT}'"),
    }
    cases["text"][0].write_text("not a policy\n")
    cases["empty"][0].write_bytes(b"")
    for name, (path, needle) in cases.items():
        with pytest.raises(ValueError) as err:
            load_policy(path, "cpu")
        assert str(path) in str(err.value) and needle in str(err.value) and POLICY_FORMAT in str(err.value), name
    with pytest.raises(ValueError, match=f"format '{POLICY_FORMAT}'.*expected a training checkpoint"):
        read_checkpoint(run / "policy.pt")
    with pytest.raises(ValueError, match="pickle"):
        read_checkpoint(tmp_path / "raw.pt")
    assert not marker.exists()

    # A safetensors policy whose metadata is not what the loader needs: an error, not a crash.
    weights, meta = tensor_file.read(run / "policy.pt", POLICY_FORMAT, "policy file")
    tensor_file.write(tmp_path / "short.pt", weights, {k: v for k, v in meta.items() if k != "obs_dim"}, POLICY_FORMAT)
    with pytest.raises(ValueError, match="short.pt: not a valid .*obs_dim"):
        load_policy(tmp_path / "short.pt", "cpu")


def test_a_file_whose_header_length_starts_like_a_pickle_is_read(tmp_path):
    """A safetensors file opens with its header's length: 0x80 as its first byte (the opcode a
    pickle starts with) for a header of 128 + 256 k bytes, as a Transport policy had."""
    tensors = {"w": torch.arange(6, dtype=torch.float32)}
    path = tmp_path / "policy.pt"
    for pad in range(0, 512, 8):
        tensor_file.write(path, tensors, {"pad": "x" * pad}, POLICY_FORMAT)
        if path.read_bytes()[0] == 0x80:
            break
    assert path.read_bytes()[0] == 0x80
    read, meta = tensor_file.read(path, POLICY_FORMAT, "policy file")
    assert torch.equal(read["w"], tensors["w"]) and meta == {"pad": "x" * pad}


def test_policy_file_holds_tensors_and_json_only(demo_file, tmp_path):
    """The written files are plain safetensors; the sidecar still guards the policy."""
    from safetensors import safe_open

    run = tmp_path / "run"
    train(tiny_config(train_steps=3, checkpoint_every=0), demo_file, run, progress=False)
    with safe_open(str(run / "policy.pt"), framework="pt") as f:
        header = json.loads(f.metadata()[tensor_file.METADATA_KEY])
        meta = header["meta"]
        assert header["format"] == POLICY_FORMAT and meta["step"] == 3
        assert "unet.final.1.weight" in f.keys()
    policy, loaded_meta = load_policy(run / "policy.pt", "cpu")
    assert loaded_meta["obs_keys"] == meta["obs_keys"] and loaded_meta["env_args"]["env_name"] == "Lift"
    content = bytearray((run / "policy.pt").read_bytes())
    content[-1] ^= 1
    (run / "policy.pt").write_bytes(bytes(content))
    with pytest.raises(integrity.IntegrityError):
        load_policy(run / "policy.pt", "cpu")


def test_checkpoint_restores_every_rng_state_exactly(tmp_path):
    import random

    from policy.train import write_checkpoint

    random.seed(3)
    np.random.seed(4)
    np.random.standard_normal()  # leaves a cached Gaussian in numpy's state
    model = torch.nn.Linear(2, 3)
    optimizer = torch.optim.AdamW(model.parameters())
    model(torch.ones(1, 2)).sum().backward()
    optimizer.step()
    state = {
        "config": {"seed": 0}, "data_sha256": "0" * 64, "step": 7, "losses": [0.5, float("nan")], "wall_s": 1.5,
        "scheduler": {"last_epoch": 7, "lr_lambdas": [None]}, "model": model.state_dict(),
        "ema": {k: v.clone() for k, v in model.state_dict().items()},
        "optimizer": optimizer.state_dict(),
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
                "data": torch.Generator().manual_seed(5).get_state(), "noise": torch.Generator().get_state(),
                "noise_device": "cpu", "cuda": None},
    }
    write_checkpoint(tmp_path / "checkpoint.pt", state)
    back = read_checkpoint(tmp_path / "checkpoint.pt")
    assert back["rng"]["python"] == random.getstate()
    numpy_state = np.random.get_state()
    assert back["rng"]["numpy"][0] == numpy_state[0] and back["rng"]["numpy"][2:] == numpy_state[2:]
    np.testing.assert_array_equal(back["rng"]["numpy"][1], numpy_state[1])
    assert torch.equal(back["rng"]["torch"], state["rng"]["torch"]) and back["rng"]["cuda"] is None
    assert back["step"] == 7 and back["losses"][0] == 0.5 and np.isnan(back["losses"][1])
    restored = torch.optim.AdamW(torch.nn.Linear(2, 3).parameters())
    restored.load_state_dict(back["optimizer"])
    assert restored.param_groups[0]["betas"] == optimizer.param_groups[0]["betas"]
    for a, b in zip(restored.state.values(), optimizer.state.values()):
        assert all(torch.equal(a[k], b[k]) for k in b)


def test_the_same_contents_give_the_same_bytes_in_every_process(tmp_path):
    """The file's sha256 is part of cache keys and manifests: no per-process ordering inside."""
    script = ("import sys, torch; from policy import tensor_file; "
              "tensor_file.write(sys.argv[1], {'b': torch.ones(2), 'a': torch.zeros(3)}, "
              "{'z': 1, 'step': 2, 'obs_keys': ['x']}, 'test-format/1')")
    paths = [tmp_path / f"file{i}.pt" for i in range(6)]
    for path in paths:
        subprocess.run([sys.executable, "-c", script, str(path)], check=True)
    assert len({path.read_bytes() for path in paths}) == 1
