"""benchmarks/trace_episodes.py replays an evaluator's episode with the evaluator's own code."""

from __future__ import annotations

import sys
from pathlib import Path

from helpers import tiny_config
from policy.train import train

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import trace_episodes  # noqa: E402


def test_an_episode_is_replayed_to_its_outcome(demo_file, tmp_path, capsys):
    train(tiny_config(train_steps=2, checkpoint_every=0), demo_file, tmp_path / "run", progress=False)
    assert trace_episodes.main(["--policy", str(tmp_path / "run" / "policy.pt"), "--data", str(demo_file),
                                "--seed", "1", "--episodes", "0", "--max-steps", "12"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("episode 0: ") and " after 12 steps\n" in out  # a 2-step policy lifts nothing
    assert "final object position [" in out
