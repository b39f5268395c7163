"""Memory an evaluation declares to its scheduler (policy.resources)."""

import pytest

from tsdcore import sim
from policy.resources import ENV_MEMORY_MB, WORKER_BASE_MB, evaluation_memory_mb


def test_every_task_has_a_measured_environment_memory():
    assert set(ENV_MEMORY_MB) == set(sim.TASKS)


def test_an_evaluation_holds_each_workers_lockstep_environments():
    # Transport, 50 episodes over 2 workers: 25 environments each (a run measured 6.6 GB a worker,
    # where the rule had declared 4000 MB for both)
    assert evaluation_memory_mb("transport", 50, 2) == 2 * (WORKER_BASE_MB + 25 * ENV_MEMORY_MB["transport"])
    assert evaluation_memory_mb("transport", 50, 2) > 2 * 6600
    # at most 32 environments in lockstep a worker; never more workers than episodes
    assert evaluation_memory_mb("lift", 100, 1) == WORKER_BASE_MB + 32 * ENV_MEMORY_MB["lift"]
    assert evaluation_memory_mb("can", 1, 4) == WORKER_BASE_MB + ENV_MEMORY_MB["can"]


def test_a_task_without_a_measurement_is_named():
    with pytest.raises(ValueError, match="'stack'"):
        evaluation_memory_mb("stack", 10, 1)
