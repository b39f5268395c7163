"""The configuration is validated before any job: unknown keys and bad values stop the run."""

from __future__ import annotations

import yaml

from helpers import REPO
from tsdcore.settings import schema_errors
from tsdpipe.datasets.registry import config_schema

SCHEMA = config_schema()


def test_shipped_configs_are_valid():
    for path in [REPO / "config.yaml", *sorted((REPO / "configs").glob("*.yaml"))]:
        assert schema_errors(yaml.safe_load(path.read_text()), SCHEMA) == [], path


def test_unknown_key_is_named_with_the_allowed_ones():
    (problem,) = schema_errors({"demos": {"n_demo": 3}}, SCHEMA)
    assert "demos" in problem and "'n_demo'" in problem and "n_demos" in problem


def test_bad_values_are_named():
    problems = schema_errors({"tasks": ["lift", "pour"], "demos": {"source": "web", "n_demos": 1}}, SCHEMA)
    text = "\n".join(problems)
    assert "tasks.1: 'pour' is not allowed" in text
    assert "demos.source: 'web' is not allowed" in text
    assert "demos.n_demos: 1 violates minimum 2" in text


def test_snakemake_stops_before_any_job_and_fills_defaults(tmp_path, snakemake_run):
    bad = tmp_path / "bad.yaml"
    bad.write_text("demos:\n  n_demo: 3\n")
    proc = snakemake_run(tmp_path, "-n", "--configfile", str(bad), check=False)
    assert proc.returncode != 0
    out = proc.stdout + proc.stderr
    assert "unknown key(s) 'n_demo'" in out
    assert "rule demos" not in out and not (tmp_path / "results").exists()

    # A config that sets almost nothing gets every default from the schema.
    minimal = tmp_path / "minimal.yaml"
    minimal.write_text("tasks: [can]\n")
    proc = snakemake_run(tmp_path, "-n", "--configfile", str(minimal), "--printshellcmds")
    assert "--task can --n-demos 100 --seed 0" in proc.stdout


def test_command_line_strings_become_the_types_the_schema_wants():
    from tsdpipe.workflow.config import coerce_strings

    config = {"demos": {"n_demos": "5", "source": "scripted", "robomimic": {"base_url": "7"}}, "tasks": ["lift"]}
    coerce_strings(config, SCHEMA)
    # integers become integers; a string-typed key stays a string
    assert config["demos"]["n_demos"] == 5 and config["demos"]["robomimic"]["base_url"] == "7"
    bad = {"demos": {"n_demos": "five"}}
    coerce_strings(bad, SCHEMA)
    assert schema_errors(bad, SCHEMA) == ["demos.n_demos: 'five' should be of type integer"]


def test_schema_lists_exactly_the_datasets_the_code_builds():
    from tsdpipe.datasets.build import DATASETS

    names = SCHEMA["properties"]["datasets"]["properties"]["names"]
    assert names["items"]["enum"] == list(DATASETS)
    assert set(names["default"]) <= set(DATASETS)


def test_expansion_with_downloaded_demos_is_refused_by_name(tmp_path, snakemake_run):
    bad = tmp_path / "bad.yaml"
    bad.write_text("demos: {source: robomimic}\ndatasets: {names: [A3, A3_expand_salient]}\n")
    proc = snakemake_run(tmp_path, "-n", "--configfile", str(bad), check=False)
    assert proc.returncode != 0
    assert "datasets.names: A3_expand_salient re-record demos with the scripted expert" in proc.stdout + proc.stderr


def test_settings_that_conflict_are_refused_before_any_job(tmp_path, snakemake_run):
    proc = snakemake_run(tmp_path, "-n", "--config", "datasets={transitional: decimated}", check=False)
    assert proc.returncode != 0
    assert "datasets: transitional 'decimated' keeps single frames" in proc.stdout + proc.stderr
    ok = snakemake_run(tmp_path, "-n", "--config", "datasets={transitional: decimated, layout: joined}", check=False)
    assert ok.returncode == 0, ok.stderr


def test_the_default_profile_caches_exactly_the_rules_marked_cache():
    import re

    marked = set()
    for smk in (REPO / "rules").glob("*.smk"):
        blocks = re.split(r"^\s*rule (\w+):", smk.read_text(), flags=re.M)
        marked |= {name for name, body in zip(blocks[1::2], blocks[2::2]) if re.search(r"^\s+cache: True", body, re.M)}
    profile = yaml.safe_load((REPO / "profiles" / "default" / "config.yaml").read_text())
    assert marked and set(profile["cache"]) == marked


def test_per_task_settings_and_per_dataset_seeds_reach_the_commands(tmp_path, snakemake_run):
    policy = ("{seeds_by_dataset: {B2: [0, 1, 2]}, eval_seed: 4,"
              " tasks: {lift: {params: {train_steps: 7}, episodes: '3'}}}")
    proc = snakemake_run(tmp_path, "-n", "--printshellcmds", "--configfile", str(REPO / "configs" / "smoke.yaml"),
                         "--config", f"policy={policy}")
    lines = [line.removeprefix("Shell command: ") for line in (proc.stdout + proc.stderr).splitlines()]
    trains = [line for line in lines if line.startswith("python -m policy.train_cli")]
    evals = [line for line in lines if line.startswith("python -m policy.evaluate_cli")]
    b2 = sorted(line.split("--set seed=")[1].split()[0] for line in trains if "/B2/" in line)
    assert b2 == ["0", "1", "2"]
    assert sum("/B1/" in line for line in trains) == 1  # datasets not named keep policy.seeds
    # --config delivers nested values as strings; they reach the CLI as the bare value
    assert trains and all("--set train_steps=7 " in line for line in trains)
    # every policy, whatever its training seed, runs the same episodes: paired comparisons
    assert evals and all("--episodes 3 --seed 4 " in line for line in evals)
    assert any("tsdpipe.reports comparisons" in line for line in lines)


def test_episode_bounds_agree_with_the_evaluation_seed_spacing():
    from policy.evaluate import EPISODES_PER_EVAL_SEED

    assert SCHEMA["$defs"]["episodes"]["maximum"] == EPISODES_PER_EVAL_SEED
    too_many = {"policy": {"episodes": EPISODES_PER_EVAL_SEED + 1, "tasks": {"can": {"episodes": 0}}}}
    problems = schema_errors(too_many, SCHEMA)
    assert any("policy.episodes" in p for p in problems) and any("policy.tasks.can.episodes" in p for p in problems)


def test_policy_datasets_limit_the_trainings_not_the_datasets(tmp_path, snakemake_run):
    def trained_and_built(policy):
        proc = snakemake_run(tmp_path, "-n", "--printshellcmds", "--configfile", str(REPO / "configs" / "smoke.yaml"),
                             "--config", f"policy={policy}")
        lines = [line.removeprefix("Shell command: ") for line in (proc.stdout + proc.stderr).splitlines()]
        trained = {line.split("/policies/")[1].split("/")[0] for line in lines if line.startswith("python -m policy.train_cli")}
        built = {line.split("--name ")[1].split()[0] for line in lines if line.startswith("python -m tsdpipe.datasets build")}
        return trained, built

    trained, built = trained_and_built("{datasets: [B2, B1]}")
    assert trained == {"B1", "B2"} and {"A3", "B1", "B2"} <= built
    # a listed dataset that the run does not build gets no policy (B3 is not among smoke's datasets)
    trained, _ = trained_and_built("{datasets: [B3, B2]}")
    assert trained == {"B2"}
    # a task's own list replaces policy.datasets for it; [] trains none of its datasets
    trained, built = trained_and_built("{datasets: [B2, B1], tasks: {lift: {datasets: [B1]}}}")
    assert trained == {"B1"} and {"B1", "B2"} <= built
    trained, built = trained_and_built("{tasks: {lift: {datasets: []}}}")
    assert trained == set() and {"B1", "B2"} <= built


def test_a_task_s_own_build_settings_reach_its_datasets_only(tmp_path, snakemake_run):
    def build_commands(datasets):
        proc = snakemake_run(tmp_path, "-n", "--printshellcmds", "--configfile", str(REPO / "configs" / "smoke.yaml"),
                             "--config", "tasks=[lift,can]", f"datasets={datasets}", check=False)
        lines = [line.removeprefix("Shell command: ") for line in (proc.stdout + proc.stderr).splitlines()]
        builds = [line for line in lines if line.startswith("python -m tsdpipe.datasets")]
        return proc, {task: [line for line in builds if f"--task {task} " in line] for task in ("lift", "can")}

    proc, builds = build_commands("{tasks: {can: {budget_fraction: 0.6, layout: joined}}}")
    assert proc.returncode == 0, proc.stderr
    assert builds["can"] and all("--set budget_fraction=0.6 " in line and "--set layout=joined " in line
                                 for line in builds["can"])
    assert builds["lift"] and all("--set budget_fraction=0.75 " in line and "--set layout=segments " in line
                                  for line in builds["lift"])
    # an unknown setting, a value out of bounds, and settings that conflict once merged are named
    for override, named in [("{can: {budget: 0.6}}", "datasets.tasks.can: unknown setting(s) ['budget']"),
                            ("{can: {budget_fraction: 1.5}}", "datasets.tasks.can: budget_fraction: 1.5 violates"),
                            ("{can: {transitional: decimated}}", "datasets.tasks.can: transitional 'decimated'")]:
        proc, _ = build_commands(f"{{tasks: {override}}}")
        assert proc.returncode != 0 and named in proc.stdout + proc.stderr, (override, proc.stderr[-2000:])
