# One command for the main job, one for the tests; both set up .venv first if needed.
#   make all      snakemake -j2 all on config.yaml      (CONFIG=..., JOBS=... to change)
#   make test     the test suite on 2 workers            (PYTEST_ARGS=..., TEST_WORKERS=...; sets up
#                 .venv-lerobot, LeRobot's loader, first)
#   make smoke    the whole pipeline on configs/smoke.yaml
#   make slurm-test  the smoke run through profiles/slurm on a local SLURM cluster (root, Debian)
#   make lint     snakemake --lint and snakefmt --check;  make report: the smoke run's HTML report
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
LEROBOT_VENV := .venv-lerobot
LEROBOT_STAMP := $(LEROBOT_VENV)/.installed
CONFIG ?= config.yaml
JOBS ?= 2
PYTEST_ARGS ?=
# Test workers (pytest-xdist): whole test files go to one worker, the smoke run is made once.
TEST_WORKERS ?= 2
SNAKEMAKE_ARGS ?=

# Rules run `python -m ...`: the project's venv must come first on PATH.
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
export MUJOCO_GL ?= egl

.PHONY: venv all smoke test slurm-test lint report lock clean-results

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
	@# robomimic 0.3.0 only for its SequenceDataset (compatibility tests): its own pins would pull
	@# mujoco_py-era packages and a CUDA torch, so it is installed without dependencies.
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps robomimic==0.3.0
	@touch $@

all: venv
	snakemake -j$(JOBS) all --configfile $(CONFIG) $(SNAKEMAKE_ARGS)

smoke: venv
	snakemake -j$(JOBS) all --configfile configs/smoke.yaml $(SNAKEMAKE_ARGS)

# LeRobot's own dataset loader, for the compatibility test of condensed recordings (PyPI needed the
# first time; tests/tsdpipe/test_recorded_datasets.py runs this recipe where it is missing). The
# stamp holds the lock's sha256, which the test compares.
$(LEROBOT_STAMP): tests/lerobot_compat/requirements.lock
	$(PYTHON) -m venv --clear $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r $<
	@sha256sum $< | cut -d' ' -f1 | tr -d '\n' > $@

test: venv $(LEROBOT_STAMP)
	.ci/gl-libs
	python -m pytest -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder $(PYTEST_ARGS)

# Starts SLURM daemons on 127.0.0.1 (installing them with apt if missing), stops them at the end.
slurm-test: venv
	.ci/slurm-smoke

lint: venv
	snakemake --lint
	snakefmt --check Snakefile rules/

# Snakemake's HTML report of the smoke run (runs it first if needed; CI builds it).
report: smoke
	snakemake --configfile configs/smoke.yaml --report results/smoke/report.html

# Re-resolve the full dependency set after changing pyproject.toml, and the conda environment
# from it (then commit both).
lock: venv
	$(VENV)/bin/python -m pip freeze --exclude-editable | grep -v '^robomimic==' | sed 's/^torch==2.13.0+cpu$$/torch==2.13.0/' > requirements.lock
	$(VENV)/bin/python -m tsdpipe.workflow.condaenv --write

clean-results:
	rm -rf results/* figures/*
