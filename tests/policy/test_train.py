import json
import os
import subprocess
import sys

import pytest
import torch

from policy import tensor_file
from helpers import tiny_config
from policy.model import POLICY_FORMAT, load_policy
from policy.train import read_checkpoint, train


class Interrupt(Exception):
    pass


def _weights(path):
    return tensor_file.read(path, POLICY_FORMAT, "policy file")[0]


def test_training_is_deterministic(demo_file, tmp_path):
    cfg = tiny_config(train_steps=8, checkpoint_every=0)
    a = train(cfg, demo_file, tmp_path / "a", progress=False)
    b = train(cfg, demo_file, tmp_path / "b", progress=False)
    assert a["loss_curve"] == b["loss_curve"]
    wa, wb = _weights(tmp_path / "a" / "policy.pt"), _weights(tmp_path / "b" / "policy.pt")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    c = train(cfg.replace(seed=1), demo_file, tmp_path / "c", progress=False)
    assert c["loss_curve"] != a["loss_curve"]
    summary = json.loads((tmp_path / "a" / "train.json").read_text())
    for key in ("steps", "samples_per_s", "wall_s", "final_loss", "loss_curve", "config", "time_share"):
        assert key in summary
    assert summary["steps"] == 8 and summary["config"]["down_dims"] == [16, 32]
    # the CPU that made it (trainings are bit-identical on one kind only), left out of the
    # manifest's run-independent digest like the timings
    from tsdpipe.reports.tables import TIMING_KEYS
    assert summary["cpu"] and summary["cpu"] != "unknown" and "cpu" in TIMING_KEYS


def test_kill_and_resume_equals_uninterrupted(demo_file, tmp_path):
    cfg = tiny_config(train_steps=12, checkpoint_every=4)
    full = train(cfg, demo_file, tmp_path / "full", progress=False)

    def stop_after_6(step, loss):  # dies between checkpoints: steps 5-6 are redone on resume
        if step == 6:
            raise Interrupt

    with pytest.raises(Interrupt):
        train(cfg, demo_file, tmp_path / "cut", progress=False, step_callback=stop_after_6)
    assert not (tmp_path / "cut" / "policy.pt").exists()
    resumed = train(cfg, demo_file, tmp_path / "cut", resume=True, progress=False)
    assert resumed["resumed_from_step"] == 4
    assert resumed["loss_curve"] == full["loss_curve"]
    wf, wr = _weights(tmp_path / "full" / "policy.pt"), _weights(tmp_path / "cut" / "policy.pt")
    assert all(torch.equal(wf[k], wr[k]) for k in wf)
    cf = read_checkpoint(tmp_path / "full" / "checkpoint.pt")
    cr = read_checkpoint(tmp_path / "cut" / "checkpoint.pt")
    assert all(torch.equal(cf["model"][k], cr["model"][k]) for k in cf["model"])


def test_stop_at_step_snapshots_then_resumes_bit_exactly(demo_file, tmp_path):
    cfg = tiny_config(train_steps=10, checkpoint_every=0)
    full = train(cfg, demo_file, tmp_path / "full", progress=False)
    part = train(cfg, demo_file, tmp_path / "cut", progress=False, stop_at_step=4)
    assert part["steps"] == 4 and part["stopped_early"]
    _, snapshot = load_policy(tmp_path / "cut" / "policy.pt", "cpu")
    assert snapshot["step"] == 4
    assert train(cfg, demo_file, tmp_path / "cut", resume=True, progress=False, stop_at_step=4)["steps_this_run"] == 0
    resumed = train(cfg, demo_file, tmp_path / "cut", resume=True, progress=False)
    assert resumed["resumed_from_step"] == 4 and resumed["steps"] == 10
    assert resumed["loss_curve"] == full["loss_curve"]
    wf, wr = _weights(tmp_path / "full" / "policy.pt"), _weights(tmp_path / "cut" / "policy.pt")
    assert all(torch.equal(wf[k], wr[k]) for k in wf)


def test_resume_with_other_config_is_refused(demo_file, tmp_path):
    cfg = tiny_config(train_steps=4, checkpoint_every=2)
    train(cfg, demo_file, tmp_path / "r", progress=False)
    with pytest.raises(ValueError, match="lr"):
        train(cfg.replace(lr=1e-2), demo_file, tmp_path / "r", resume=True, progress=False)


def test_resumable_needs_the_same_config_and_data(demo_file, tmp_path):
    from helpers import write_random_demo_file
    from policy.train import resumable

    cfg = tiny_config(train_steps=4, checkpoint_every=2)
    assert resumable(tmp_path / "r", cfg, demo_file) == (False, "no checkpoint")
    train(cfg, demo_file, tmp_path / "r", progress=False)
    assert resumable(tmp_path / "r", cfg, demo_file)[0]
    ok, why = resumable(tmp_path / "r", cfg.replace(lr=1e-2), demo_file)
    assert not ok and "lr" in why
    other = write_random_demo_file(tmp_path / "other.hdf5", lengths=(20, 12), seed=5)
    ok, why = resumable(tmp_path / "r", cfg, other)
    assert not ok and "other data" in why
    with pytest.raises(ValueError, match="other data"):
        train(cfg, other, tmp_path / "r", resume=True, progress=False)


def _cli(*args, cwd):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "policy", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


def test_cli_train_sigkill_resume_and_bad_input(demo_file, tmp_path):
    """A real ``python -m policy train`` killed with SIGKILL resumes to the same result."""
    sets = ["--set", "down_dims=16,32", "--set", "diffusion_step_embed_dim=16", "--set", "batch_size=16",
            "--set", "lr_warmup_steps=3", "--set", "num_threads=1", "--set", "device=cpu",
            "--set", "log_every=1"]
    ref = _cli("train", "--data", str(demo_file), "--out", str(tmp_path / "ref"), "--no-progress",
               "--set", "train_steps=10", "--set", "checkpoint_every=5", *sets, cwd=tmp_path)
    assert ref.returncode == 0, ref.stderr[-2000:]
    # Interrupt: a run that stops hard at step 7 (SIGKILL from its own step callback).
    script = (
        "import os, signal, sys, torch\n"
        "from policy.config import load_config\nfrom tsdcore.settings import parse_assignments as parse_set\n"
        "from policy.train import train\n"
        "cfg = load_config(None, parse_set(sys.argv[3:]))\n"
        "def kill(step, loss):\n"
        "    if step == 7: os.kill(os.getpid(), signal.SIGKILL)\n"
        "train(cfg, sys.argv[1], sys.argv[2], progress=False, step_callback=kill)\n")
    kv = [s for s in sets if s != "--set"] + ["train_steps=10", "checkpoint_every=5"]
    killed = subprocess.run([sys.executable, "-c", script, str(demo_file), str(tmp_path / "cut"), *kv],
                            capture_output=True, text=True, timeout=120)
    assert killed.returncode == -9, killed.stderr[-2000:]
    res = _cli("train", "--data", str(demo_file), "--out", str(tmp_path / "cut"), "--no-progress", "--resume",
               "--set", "train_steps=10", "--set", "checkpoint_every=5", *sets, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    a = json.loads((tmp_path / "ref" / "train.json").read_text())
    b = json.loads((tmp_path / "cut" / "train.json").read_text())
    assert a["loss_curve"] == b["loss_curve"] and b["resumed_from_step"] == 5
    wa, wb = _weights(tmp_path / "ref" / "policy.pt"), _weights(tmp_path / "cut" / "policy.pt")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)

    # Bad input: one line on stderr, exit code 2, no traceback.
    for args, needle in (
        (["train", "--data", str(tmp_path / "missing.hdf5"), "--out", str(tmp_path / "x")], "missing.hdf5"),
        (["train", "--data", str(demo_file), "--out", str(tmp_path / "x"), "--set", "no_such_field=1"],
         "no_such_field"),
        (["train", "--data", str(demo_file), "--out", str(tmp_path / "x"), "--set", "obs_keys=object,nope_key"],
         "nope_key"),
        (["evaluate", "--policy", str(tmp_path / "none.pt"), "--data", str(demo_file), "--episodes", "1",
          "--out", str(tmp_path / "e.json")], "none.pt"),
    ):
        proc = _cli(*args, cwd=tmp_path)
        assert proc.returncode == 2, (args, proc.stderr[-2000:])
        lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
        assert len(lines) == 1 and needle in lines[0], proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr


def test_failed_write_raises_and_keeps_the_previous_file(tmp_path):
    """A write cut short (here by a file size limit, as by a full disk) names the file; the old one stays."""
    import errno
    import resource
    import signal

    path = tmp_path / "checkpoint.pt"
    tensor_file.write(path, {"w": torch.zeros(4)}, {"step": 1}, "test/1")
    before = path.read_bytes()
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, hard))
    try:
        with pytest.raises(OSError) as err:
            tensor_file.write(path, {"w": torch.zeros(100_000)}, {"step": 2}, "test/1")
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)
    assert err.value.errno == errno.EFBIG and str(path) in str(err.value) and "bytes free" in str(err.value)
    assert path.read_bytes() == before and not path.with_name(path.name + ".tmp").exists()


@pytest.mark.parametrize("schedule, diffusers_name", [("cosine", "cosine"), ("constant", "constant_with_warmup")])
def test_lr_schedule_is_diffusers_after_warm_up_and_never_zero_before(schedule, diffusers_name):
    """diffusers' get_scheduler gives the same multipliers after warm-up; during warm-up it lags ours by
    one step (its first step has LR 0, a wasted update), so ours is kept."""
    from diffusers.optimization import get_scheduler

    from policy.config import PolicyConfig
    from policy.train import lr_lambda

    cfg = PolicyConfig(train_steps=200, lr_warmup_steps=20, lr_schedule=schedule)
    optimizer = torch.optim.SGD([torch.zeros(1, requires_grad=True)], lr=1.0)
    reference = get_scheduler(diffusers_name, optimizer, num_warmup_steps=20, num_training_steps=200).lr_lambdas[0]
    ours = lr_lambda(cfg)
    for step in range(20, 201):
        assert ours(step) == pytest.approx(reference(step), abs=1e-12), step
    for step in range(20):
        assert ours(step) == pytest.approx(reference(step + 1)) and ours(step) > 0


def test_cpu_kind_names_family_and_model():
    """One model name ("AMD EPYC") covers CPUs whose trainings differ: the kind carries the numbers."""
    from policy.train import cpu_kind

    block = "processor\t: {i}\nvendor_id\t: AuthenticAMD\ncpu family\t: {family}\nmodel\t\t: 1\nmodel name\t: AMD EPYC\n"
    text = block.format(i=0, family=25) + "\n" + block.format(i=1, family=26)
    assert cpu_kind(text) == "AMD EPYC (family 25, model 1)"
    assert cpu_kind("model name\t: Intel(R) Xeon(R) Platinum 8481C\n") == "Intel(R) Xeon(R) Platinum 8481C"
    assert cpu_kind("processor\t: 0\n") is None
