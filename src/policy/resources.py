"""Resources an evaluation declares to its scheduler (Snakemake's ``mem_mb``), from measured costs.

A local run does not enforce them; a cluster does (SLURM kills a job over its memory), and a
local run given ``--resources mem_mb=N`` schedules by them.
"""

from __future__ import annotations

from policy.evaluate import worker_layout

# Resident memory one more environment adds to an evaluation worker (MB), per task: measured by
# ``benchmarks/env_memory.py`` (docs/operations.md, "Running on a cluster"), rounded up.
ENV_MEMORY_MB = {"lift": 130, "can": 130, "square": 130, "tool_hang": 130, "transport": 240}
# A worker before its environments: interpreter, torch, robosuite, the policy (MB).
WORKER_BASE_MB = 1000


def evaluation_memory_mb(task: str, episodes: int, workers: int) -> int:
    """Memory of one evaluation (MB): ``workers`` workers, each with its base and the environments
    of the episodes it runs in lockstep (:func:`policy.evaluate.worker_layout`, the evaluation's
    own split). Not imported by the evaluation itself, so its figures are not part of an
    evaluation's cache key."""
    if task not in ENV_MEMORY_MB:
        raise ValueError(f"no environment memory measured for task {task!r}; known: {sorted(ENV_MEMORY_MB)}")
    workers, envs = worker_layout(episodes, workers)
    return workers * (WORKER_BASE_MB + envs * ENV_MEMORY_MB[task])
