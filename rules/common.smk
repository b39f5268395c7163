# Shared by every stage: configuration validation, paths, and the code digest that goes into
# the cache key of every cached rule.

import hashlib
import os
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

from tsdpipe.config import coerce_strings, config_errors, load_schema

REPO = Path(workflow.basedir)
SCHEMA = REPO / "schemas" / "config.schema.yaml"

# Stop before any job on an unknown key or a bad value, with one line per problem; then let
# Snakemake's validation fill the defaults.
coerce_strings(config, load_schema(SCHEMA))
_config_problems = config_errors(config, load_schema(SCHEMA))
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


def log_path(*parts):
    return str(Path(RESULTS, "logs", *parts))


def demo_targets():
    """Stage 1 outputs of every task: demo file and replay check."""
    return expand(result("{task}", "{name}"), task=TASKS, name=["demos.hdf5", "replay.json"])
