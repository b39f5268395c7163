# Shared by every stage: configuration validation, paths, and the code digest that goes into
# the cache key of every cached rule.

import hashlib
import json
import os
import shlex
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

from tsdpipe.config import coerce_strings, config_errors, load_schema

REPO = Path(workflow.basedir)
SCHEMA = REPO / "schemas" / "config.schema.yaml"

# Stop before any job on an unknown key or a bad value, with one line per problem; then let
# Snakemake's validation fill the defaults.
_schema = load_schema(SCHEMA)
coerce_strings(config, _schema)
_config_problems = config_errors(config, _schema)
if _config_problems:
    raise WorkflowError("invalid configuration:\n  " + "\n  ".join(_config_problems))
validate(config, str(SCHEMA), set_default=True)

RESULTS = config["results_dir"]
TASKS = config["tasks"]

# Between-workflow cache (`cache: True` rules, activated with --cache by profiles/default).
# Default location inside the repo (git-ignored); set SNAKEMAKE_OUTPUT_CACHE to share one.
CACHE_DIR = os.environ.setdefault("SNAKEMAKE_OUTPUT_CACHE", str(REPO / ".cache" / "snakemake"))
Path(CACHE_DIR).mkdir(parents=True, exist_ok=True)


def code_digest(*paths):
    """sha256 over the Python sources (and the lock file) that produce a rule's output.

    Snakemake's cache key hashes a shell command's text, not the modules it runs: passing this
    digest as a param makes a code change recompute the rule, and reverting it hit the cache.
    """
    digest = hashlib.sha256()
    files = [REPO / "requirements.lock"]
    for rel in paths:
        path = REPO / rel
        if not path.exists():
            raise WorkflowError(f"code_digest: {rel} does not exist")
        files += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    for file in files:
        digest.update(str(file.relative_to(REPO)).encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()


def result(*parts):
    """A path under the results folder."""
    return str(Path(RESULTS, *parts))


def figure(*parts):
    """A path under the figures folder."""
    return str(Path(config["figures_dir"], *parts))


def log_path(*parts):
    return str(Path(RESULTS, "logs", *parts))


TSD_FIGURES = ("trajectories", "entropy", "centripetal")
DATASET_NAMES = config["datasets"]["names"]
FULL_DATASETS = ("A3", "B3")


def tsd_options():
    """Command-line options of `python -m tsd detect` from the config's tsd section."""
    options = ["--orientation"] if config["tsd"]["orientation"] else []
    return " ".join(options + set_options(config["tsd"]["params"]))


def set_options(values):
    """`--set key=value` options (values as JSON, which the CLIs read as YAML), shell-quoted."""
    return [f"--set {shlex.quote(f'{key}={json.dumps(value)}')}" for key, value in sorted(values.items())]


def dataset_options():
    """Command-line options of `python -m tsdpipe.datasets build` from the datasets section."""
    section = config["datasets"]
    keys = ("a_fraction", "budget_fraction", "margin", "chunk_frames", "min_segment_frames",
            "valid_fraction", "seed")
    return " ".join(
        f"--{key.replace('_', '-')} {'null' if section[key] is None else section[key]}" for key in keys
    )


def dataset_inputs(wildcards):
    """A dataset's inputs: the demos, plus the TSD masks unless it keeps whole trajectories."""
    inputs = {"demos": result(wildcards.task, "demos.hdf5")}
    if wildcards.name not in FULL_DATASETS:
        inputs["saliency"] = result(wildcards.task, "saliency.h5")
    return inputs


def tsd_targets():
    return expand(result("{task}", "{name}"), task=TASKS, name=("saliency.h5", "convergence.json")) + expand(
        figure("{task}", "tsd_{name}.{ext}"), task=TASKS, name=(*TSD_FIGURES, "convergence"), ext=("png", "pdf")
    )


def dataset_targets():
    return expand(result("{task}", "datasets", "{name}.hdf5"), task=TASKS, name=DATASET_NAMES) + [
        result("tables", "frames.csv"),
        result("tables", "frames.md"),
    ]


POLICY = config["policy"]
SEEDS = POLICY["seeds"]


def policy_options():
    """`--set key=value` options of `python -m policy train` from the policy section."""
    return " ".join(set_options(POLICY["params"]))


def policy_targets():
    return expand(
        result("{task}", "eval", "{name}", "seed{seed}.json"), task=TASKS, name=DATASET_NAMES, seed=SEEDS
    ) + [result("tables", "success.csv")]


def report_targets():
    return [result("summary.md"), result("manifest.json")] + expand(
        figure("{name}.{ext}"), name=("success_vs_frames", "ablations"), ext=("png", "pdf")
    )


def manifest_inputs():
    """Every artifact the manifest vouches for: all targets but the manifest itself."""
    return demo_targets() + tsd_targets() + dataset_targets() + policy_targets() + [
        result("summary.md")
    ] + expand(figure("{name}.{ext}"), name=("success_vs_frames", "ablations"), ext=("png", "pdf"))


def demo_targets():
    """Stage 1 outputs of every task: demo file and replay check."""
    return expand(result("{task}", "{name}"), task=TASKS, name=["demos.hdf5", "replay.json"])
