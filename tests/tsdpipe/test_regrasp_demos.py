"""benchmarks/regrasp_demos.py: a missed close inserted before robot1's grasp of the hammer."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import regrasp_demos  # noqa: E402


@pytest.mark.parametrize("share, missed", [(1.0, True), (0.0, False)])
def test_a_miss_closes_off_the_handle_then_approaches_as_the_expert_does(share, missed):
    from tsdcore import sim
    from tsdpipe.demos.scripted.tasks import TransportExpert

    env = sim.make_env(sim.env_args_for("transport"), seed=0)
    try:
        env.reset()
        expert = regrasp_demos.regrasp_expert(share)(env, np.random.default_rng(3))
        names = [p.name for p in expert.trackers[1].phases]
        plain = [p.name for p in TransportExpert(env, np.random.default_rng(3)).trackers[1].phases]
        at = plain.index("approach_handle")
        if not missed:
            assert names == plain
            return
        assert names == plain[:at] + ["approach_off", "close_off", "reopen", "rise"] + plain[at:]
        phases = dict(zip(names, expert.trackers[1].phases))
        off = phases["close_off"].target() - phases["approach_handle"].target()
        assert regrasp_demos.MISS_M[0] <= np.linalg.norm(off) <= regrasp_demos.MISS_M[1]
        assert phases["close_off"].grip > 0 > phases["reopen"].grip  # closes on nothing, then opens
    finally:
        env.close()
