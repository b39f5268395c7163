import json

from policy.evaluate import episode_env_seed, evaluate
from helpers import tiny_config
from policy.train import train


def test_evaluate_real_robosuite_rollouts(demo_file, tmp_path):
    train(tiny_config(train_steps=2, checkpoint_every=0), demo_file, tmp_path / "run", progress=False)
    out = tmp_path / "eval.json"
    summary = evaluate(tmp_path / "run" / "policy.pt", demo_file, episodes=3, seed=1, out=out,
                       workers=1, envs_per_worker=2, max_steps=10)
    written = json.loads(out.read_text())
    assert written["episodes"] == 3 == len(written["per_episode"])
    for i, ep in enumerate(written["per_episode"]):
        assert ep["episode"] == i and ep["env_seed"] == episode_env_seed(i, 1) == 10_000 + i + 1000
        assert 1 <= ep["steps"] <= 10 and isinstance(ep["success"], bool)
    assert written["success_rate"] == written["successes"] / 3
    for key in ("wall_s", "env_steps_per_s", "policy_time_share"):
        assert written[key] is not None
    # lockstep batching: 2 envs, then 1, each needing ceil(10 / 8) = 2 chunks
    assert summary["inference_calls"] == 4


def test_evaluate_with_worker_processes(demo_file, tmp_path):
    train(tiny_config(train_steps=1, checkpoint_every=0), demo_file, tmp_path / "run", progress=False)
    summary = evaluate(tmp_path / "run" / "policy.pt", demo_file, episodes=2, seed=0,
                       out=tmp_path / "e.json", workers=2, max_steps=3)
    assert [e["episode"] for e in summary["per_episode"]] == [0, 1]
    assert summary["workers"] == 2 and all(e["steps"] == 3 for e in summary["per_episode"])


def test_an_evaluation_process_loads_diffusers_without_torch_dynamo_and_can_import_it_after(demo_file, tmp_path):
    import subprocess
    import sys

    train(tiny_config(train_steps=1, checkpoint_every=0), demo_file, tmp_path / "run", progress=False)
    code = ("import sys, json\n"
            "from policy.evaluate import evaluate\n"
            f"summary = evaluate({str(tmp_path / 'run' / 'policy.pt')!r}, {str(demo_file)!r}, episodes=1, max_steps=3)\n"
            "held_back = 'torch._dynamo' not in sys.modules and 'diffusers' in sys.modules\n"
            "import torch._dynamo\n"  # diffusers' fallback did not leave it unimportable
            "print(json.dumps([held_back, summary['episodes'], callable(torch._dynamo.allow_in_graph)]))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == [True, 1, True]


def test_a_worker_error_reaches_the_parent_and_no_worker_is_left(tmp_path):
    import multiprocessing as mp

    import pytest

    from policy.evaluate import run_in_processes

    jobs = [{"policy": str(tmp_path / f"missing{i}.pt")} for i in range(2)]
    with pytest.raises(FileNotFoundError, match="missing0.pt|missing1.pt"):
        run_in_processes(jobs)
    assert mp.active_children() == []


def test_every_episode_records_its_phases_and_a_zero_action_policy_stalls(demo_file, tmp_path):
    # a real policy file whose network and action scaling are zeroed: with sample prediction and
    # DDIM's last step at alpha 1, every action it returns is exactly 0, so the hand holds still
    import torch

    from policy.model import load_policy, save_policy
    from tsdcore import phases

    train(tiny_config(train_steps=1, checkpoint_every=0, prediction_type="sample"), demo_file, tmp_path / "run",
          progress=False)
    policy, meta = load_policy(tmp_path / "run" / "policy.pt", "cpu")
    with torch.no_grad():
        for parameter in policy.unet.parameters():
            parameter.zero_()
        policy.action_normalizer.scale.fill_(1.0)
        policy.action_normalizer.offset.zero_()
    save_policy(tmp_path / "zero.pt", policy, meta["obs_keys"], meta.get("env_args"), meta.get("step", 0))
    steps = phases.STALL_WINDOW_STEPS + 10
    summary = evaluate(tmp_path / "zero.pt", demo_file, episodes=2, seed=0, workers=1, max_steps=steps)
    assert summary["phases"] == list(phases.PHASES["lift"])
    assert summary["failures"] == {"lost": 0, "stalled": 2, "moving": 0}
    for episode in summary["per_episode"]:
        assert not episode["success"] and episode["steps"] == steps
        assert episode["phase"] == phases.START and episode["failure"] == "stalled"
        assert set(episode["phase_steps"]) == set(phases.PHASES["lift"]) and episode["hand_spread_m"] < 1e-3


def test_workers_end_when_the_evaluation_process_is_killed(demo_file, tmp_path):
    # SIGKILL leaves the evaluation no chance to end its workers: they must end by themselves
    import os
    import signal
    import subprocess
    import sys
    import time

    import psutil

    train(tiny_config(train_steps=1, checkpoint_every=0), demo_file, tmp_path / "run", progress=False)
    command = [sys.executable, "-m", "policy.evaluate_cli", "--policy", str(tmp_path / "run" / "policy.pt"),
               "--data", str(demo_file), "--episodes", "2", "--workers", "2", "--max-steps", "100000",
               "--out", str(tmp_path / "e.json")]
    run = subprocess.Popen(command, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            assert run.poll() is None and time.monotonic() < deadline, "the workers never started"
            below = psutil.Process(run.pid).children(recursive=True)
            if sum("spawn_main" in " ".join(p.cmdline()) for p in below) == 2:
                break
            time.sleep(0.2)
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
        _, alive = psutil.wait_procs(below, timeout=10)
        assert alive == [], f"still running after the evaluation was killed: {alive}"
    finally:  # whatever failed: nothing of the evaluation's session left running
        try:
            os.killpg(run.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
