"""Shared test fixtures."""

from __future__ import annotations

import os

import pytest

from pipeline_helpers import run_snakemake

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def snakemake_run():
    return run_snakemake
