"""profiles/default keeps the jobs running at once within the cores, whatever their threads.

An evaluation takes 2 threads (policy.eval_workers) and a training 1. Under Snakemake 9, a
profile that set ``cores: 2`` read with ``-j2`` on the command line ran two 2-thread jobs at once
(4 threads on 2 cores; two Transport evaluations then ran out of memory). A real Snakemake run of a
small workflow through the real profile, with and without ``-j``, records when each job ran.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from helpers import REPO

WORKFLOW = """
rule all:
    input: expand("wide{i}.txt", i=range(2)), expand("narrow{i}.txt", i=range(2))

rule wide:
    output: "wide{i}.txt"
    threads: 2
    shell: "date +%s.%N > {output}; sleep 1.5; date +%s.%N >> {output}"

rule narrow:
    output: "narrow{i}.txt"
    threads: 1
    shell: "date +%s.%N > {output}; sleep 1.5; date +%s.%N >> {output}"
"""


@pytest.mark.parametrize("jobs", [[], ["-j2"]], ids=["profile alone", "-j2"])
def test_jobs_running_at_once_never_take_more_threads_than_two_cores(tmp_path, jobs):
    (tmp_path / "Snakefile").write_text(WORKFLOW)
    # --cache without rules: the profile names the pipeline's cached rules, absent here
    command = [sys.executable, "-m", "snakemake", "all", "--profile", str(REPO / "profiles" / "default"),
               *jobs, "--cache"]
    proc = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    spans = {path.stem: tuple(float(t) for t in path.read_text().split())
             for path in tmp_path.glob("*.txt")}
    assert len(spans) == 4
    threads = {name: 2 if name.startswith("wide") else 1 for name in spans}
    moments = sorted(t for span in spans.values() for t in span)
    for moment in moments:
        running = [name for name, (start, end) in spans.items() if start <= moment < end]
        assert sum(threads[name] for name in running) <= 2, f"at once: {running}"
