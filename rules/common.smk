# Shared by every stage: configuration validation, paths, and the code digest that goes into
# the cache key of every cached rule.

import dataclasses
import json
import os
import shlex
import sys
import tempfile
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

from tsdcore import interrupts
from tsd.__main__ import FIGURES as TSD_FIGURES
from tsdcore.settings import schema_errors
from tsdpipe.datasets.registry import (
    EXPANSION_DATASETS,
    FULL_DATASETS,
    MASKED_DATASETS,
    SCHEMA_PATH,
    SLICED_DATASETS,
    ExpansionParams,
    config_schema,
)
from tsdpipe.workflow import codedigest, runlock
from tsdpipe.workflow.config import (
    coerce_strings,
    cross_field_errors,
    task_build_settings,
)

REPO = Path(workflow.basedir)


def stop_on(problems):
    if problems:
        raise WorkflowError("invalid configuration:\n  " + "\n  ".join(problems))


# Stop before any job on an unknown key or a bad value, with one line per problem; then let
# Snakemake's validation fill the defaults, and check what spans sections.
coerce_strings(config, config_schema())
stop_on(schema_errors(config, config_schema()))
validate(config, str(SCHEMA_PATH), set_default=True)
stop_on(cross_field_errors(config))

# The main process of a real run (not a dry run, not a job of a cluster run).
RUNNING = workflow.is_main_process and not workflow.output_settings.dryrun

# A kernel lock per working directory: a second live run stops here, and lock files left by a
# killed run are removed, so a rerun after SIGKILL needs no `--unlock` (tsdpipe/workflow/runlock.py).
if RUNNING:
    try:
        for _stale in runlock.claim(os.getcwd()):
            print(
                f"removed a stale lock left by a killed run: {_stale}", file=sys.stderr
            )
    except runlock.ConcurrentRunError as _err:
        raise WorkflowError(str(_err))


# Snakemake lets running jobs finish when interrupted: on Ctrl-C or SIGTERM, stop them and their
# worker processes at once (tsdcore/interrupts.py).
onstart:
    interrupts.stop_jobs_on_interrupt()


RESULTS = config["results_dir"]


# A task is one simulated task's name, a recording a name of config `recordings` (no slashes: a
# recording's outputs lie under results/recorded/<name>/, out of reach of the {task} rules).
wildcard_constraints:
    task="[a-z_]+",
    recording="[A-Za-z0-9_.-]+",


TASKS = config["tasks"]


def require_writable(key, folder, change):
    """Stop before any job if ``folder`` (setting ``key``) cannot be written, naming both."""
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise WorkflowError(
            f"{key}: cannot write to {os.path.abspath(folder)!r} ({err.strerror or err}); "
            f"choose a writable folder: {change}"
        ) from None


# Between-workflow cache (`cache: True` rules, activated with --cache by profiles/default).
# Default location inside the repo (git-ignored); set SNAKEMAKE_OUTPUT_CACHE to share one.
# Its keys hash a rule's params, not its formatted command: a cached rule's params hold no
# input or output path, so that a run into another results folder restores the same artifacts.
CACHE_DIR = os.environ.setdefault(
    "SNAKEMAKE_OUTPUT_CACHE", str(REPO / ".cache" / "snakemake")
)
if RUNNING:
    require_writable("results_dir", RESULTS, "--config results_dir=<folder>")
    require_writable(
        "figures_dir", config["figures_dir"], "--config figures_dir=<folder>"
    )
    require_writable(
        "SNAKEMAKE_OUTPUT_CACHE", CACHE_DIR, "export SNAKEMAKE_OUTPUT_CACHE=<folder>"
    )
else:
    Path(CACHE_DIR).mkdir(parents=True, exist_ok=True)


def code_digest(module):
    """The ``code`` param of a cached rule whose command is ``python -m <module> ...``.

    Snakemake's cache key hashes a shell command's text, not the modules it runs: this digest of
    every source file the module imports (transitively, found from its import statements) and
    of requirements.lock makes a code change recompute the rule, and reverting it hit the cache
    (tsdpipe/workflow/codedigest.py).
    """
    try:
        return codedigest.code_digest([module], REPO)
    except (ValueError, SyntaxError) as err:
        raise WorkflowError(f"code_digest: {err}") from None


def result(*parts):
    """A path under the results folder."""
    return str(Path(RESULTS, *parts))


def figure(*parts):
    """A path under the figures folder."""
    return str(Path(config["figures_dir"], *parts))


def log_path(*parts):
    return str(Path(RESULTS, "logs", *parts))


# `python -m tsd plot --prefix P` writes P<name>.png|pdf for each of its figures.
TSD_FIGURE_PREFIX = "tsd_"
RESULT_FIGURES = (
    "success_vs_frames",
    "ablations",
    "expansion",
    "comparisons",
    "failures",
)
DATASET_NAMES = config["datasets"]["names"]


def tsd_options():
    """Command-line options of `python -m tsd detect` from the config's tsd section."""
    options = ["--orientation"] if config["tsd"]["orientation"] else []
    return " ".join(options + set_options(config["tsd"]["params"]))


def set_options(values):
    """`--set key=value` options, shell-quoted: strings as they are (``--config`` delivers nested
    numbers as strings, which each CLI converts to its field's type), other values as JSON.
    """
    return [
        f"--set {shlex.quote(f'{key}={value if isinstance(value, str) else json.dumps(value)}')}"
        for key, value in sorted(values.items())
    ]


def settings_options(section, settings_class):
    """`--set` options for the fields of a settings class (tsdpipe/datasets/registry.py) from a config section."""
    return " ".join(
        set_options(
            {f.name: section[f.name] for f in dataclasses.fields(settings_class)}
        )
    )


def dataset_options(task=None):
    """Options of `python -m tsdpipe.datasets build`: the build settings of a task's datasets
    (datasets.tasks.<task> over the datasets section's); the section's alone for recordings.
    """
    return " ".join(set_options(task_build_settings(config, task)))


def expansion_options():
    """The expansion budget options of `python -m tsdpipe.datasets.expansion build`."""
    return settings_options(config["datasets"]["expansion"], ExpansionParams)


def task_policy_config(task):
    """The PolicyConfig of a task's trainings (policy.params, then the task's params)."""
    from policy.config import PolicyConfig

    task_params = lookup(dpath=f"policy/tasks/{task}/params", within=config, default={})
    return PolicyConfig.from_dict({**config["policy"]["params"], **task_params})


def task_episodes(task):
    """Evaluation episodes per (dataset, seed) of a task: its own setting, else policy.episodes."""
    return lookup(
        dpath=f"policy/tasks/{task}/episodes",
        within=config,
        default=config["policy"]["episodes"],
    )


def evaluation_memory_mb(task):
    """Memory (MB) of one evaluation of a task's policy: its workers and their lockstep environments."""
    from policy.resources import evaluation_memory_mb as memory_mb

    return memory_mb(task, task_episodes(task), config["policy"]["eval_workers"])


def task_cameras(task):
    """The cameras whose images a task's datasets carry: its policies' (none for low-dim ones)."""
    policy = task_policy_config(task)
    return list(policy.cameras) if policy.observations == "image" else []


def task_demos(task):
    """The demo file a task's datasets are built from: with camera images where its policies see them."""
    making = rules.demo_images if task_cameras(task) else rules.demos
    return making.output.demos.format(task=task)


# Recorded LeRobot datasets (rules/recordings.smk), by name, and the datasets each gets: those of
# datasets.names built from masks alone (expansion re-records with the simulator).
RECORDINGS = config["recordings"]
RECORDED_DATASET_NAMES = [n for n in DATASET_NAMES if n in SLICED_DATASETS]


def recording_setting(name, key):
    return RECORDINGS[name].get(key)


def recording_reader(name, orientation=True):
    """`python -m tsd` options that find a recording's end-effector position (and orientation)."""
    options = f"--position {shlex.quote(RECORDINGS[name]['position'])}"
    quaternion = RECORDINGS[name].get("quaternion")
    if orientation and quaternion:
        options += f" --quaternion {shlex.quote(quaternion)}"
    return options


def recording_files(name, videos):
    """The files of a recording that its rules read, so that their content keys the cache: the
    metadata and data files, and with ``videos`` the camera streams a dataset links to.
    """
    root = Path(RECORDINGS[name]["path"])
    if not (root / "meta" / "info.json").is_file():
        raise WorkflowError(
            f"recordings.{name}.path: {root} has no meta/info.json (not a LeRobot v3.0 dataset)"
        )
    patterns = ["meta/info.json", "meta/tasks.parquet", "meta/episodes/*/*.parquet"]
    patterns += ["data/*/*.parquet"] + (["videos/*/*/*.mp4"] if videos else [])
    return sorted(str(p) for pattern in patterns for p in root.glob(pattern))


def policy_seeds(name):
    """Training seeds of dataset ``name``."""
    return config["policy"]["seeds_by_dataset"].get(name, config["policy"]["seeds"])


def policy_options(task):
    """`--set key=value` options of `python -m policy.train_cli`: policy.params, then the task's."""
    task_params = lookup(dpath=f"policy/tasks/{task}/params", within=config, default={})
    return " ".join(set_options({**config["policy"]["params"], **task_params}))


# Targets: the outputs of the rules below, expanded over the configuration (called once every
# rule is defined, from rule all and rule manifest).


def demo_targets():
    """Stage 1 outputs of every task: demo file and replay check."""
    return expand(
        [rules.demos.output.demos, rules.replay_check.output.replay], task=TASKS
    )


def tsd_targets():
    return expand(
        [
            rules.tsd_detect.output.saliency,
            rules.tsd_convergence.output.curves,
            rules.tsd_convergence.output.png,
            rules.tsd_convergence.output.pdf,
            *rules.tsd_figures.output.figures,
        ],
        task=TASKS,
    )


def dataset_targets():
    expansion = (
        expand(rules.expansion_datasets.output.report, task=TASKS)
        if any(n in EXPANSION_DATASETS for n in DATASET_NAMES)
        else []
    )
    return (
        expand(rules.dataset.output.data, task=TASKS, name=DATASET_NAMES)
        + expansion
        + [
            rules.frames_table.output.csv,
            rules.frames_table.output.md,
        ]
    )


def policy_datasets(task):
    """Built datasets of ``task`` that get policies: those of datasets.names in the task's
    policy.tasks.<task>.datasets where given, else in policy.datasets (null: all)."""
    wanted = lookup(
        dpath=f"policy/tasks/{task}/datasets",
        within=config,
        default=config["policy"]["datasets"],
    )
    return [name for name in DATASET_NAMES if wanted is None or name in wanted]


def policy_jobs():
    """(task, dataset, seed) of every policy: per task, dataset with policies and its training seeds."""
    return [
        (task, name, seed)
        for task in TASKS
        for name in policy_datasets(task)
        for seed in policy_seeds(name)
    ]


def eval_targets():
    """Every evaluation JSON (one per policy)."""
    return [
        rules.evaluate_policy.output.outcomes.format(task=task, name=name, seed=seed)
        for task, name, seed in policy_jobs()
    ]


def train_summaries():
    """The training record (train.json) of every policy."""
    return [
        rules.train_policy.output.summary.format(task=task, name=name, seed=seed)
        for task, name, seed in policy_jobs()
    ]


def has_policies():
    """Whether the run trains any policy (policy.datasets may leave none)."""
    return bool(eval_targets())


def policy_targets():
    """Evaluations and the tables made from them; none in a run without policies."""
    evals = eval_targets()
    if not evals:
        return []
    return evals + [
        rules.success_table.output.csv,
        rules.comparisons.output.csv,
        rules.failures.output.csv,
        rules.failures.output.comparisons,
        rules.cost_table.output.csv,
    ]


def recording_targets():
    """Every output of every recording (none without recordings)."""
    if not RECORDINGS:
        return []
    per_recording = [
        rules.recording_saliency.output.saliency,
        rules.recording_convergence.output.curves,
        rules.recording_convergence.output.png,
        rules.recording_convergence.output.pdf,
        *rules.recording_figures.output.figures,
    ]
    return (
        expand(per_recording, recording=RECORDINGS)
        + expand(
            rules.recording_dataset.output.data,
            recording=RECORDINGS,
            name=RECORDED_DATASET_NAMES,
        )
        + [rules.recording_frames_table.output.csv]
    )


def figure_targets():
    """Success, ablation, expansion and comparison figures (they need policies)."""
    if not has_policies():
        return []
    return [
        path for name in RESULT_FIGURES for path in rules.result_figures.output[name]
    ]


def summary_targets():
    return [rules.summary.output.md] if has_policies() else []


def report_targets():
    return summary_targets() + [rules.manifest.output.manifest] + figure_targets()


def manifest_inputs():
    """Every artifact the manifest vouches for: all targets but the manifest itself."""
    return (
        demo_targets()
        + tsd_targets()
        + dataset_targets()
        + policy_targets()
        + summary_targets()
        + figure_targets()
    )
