"""The ``code`` part of every cached rule's key covers exactly the sources its command imports.

The probe, with real Snakemake: copy the tracked files to a temporary clone, load the
workflow with Snakemake's API under configs/smoke.yaml (dry run) and record each cached rule's
params; then append a comment line to one module at a time, reload, and see which rules' params
changed. The modules a rule needs are found independently of :mod:`tsdpipe.workflow.codedigest`, by the
standard library's :mod:`modulefinder` run on the module of the rule's ``python -m MODULE``.
"""

from __future__ import annotations

import inspect
import modulefinder
import re
from pathlib import Path

import pytest

from helpers import copy_repository
from tsdpipe.workflow.codedigest import code_digest, module_files


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)


def test_module_files_follow_relative_lazy_and_submodule_imports_and_package_inits(tmp_path):
    _write(tmp_path, {
        "app/__init__.py": "",
        "app/__main__.py": "def main():\n    from app import verbs\n",
        "app/verbs.py": "from .helpers import h\nimport numpy\n",
        "app/helpers.py": "from lib.sub import leaf\n",
        "lib/__init__.py": "from . import base\n",
        "lib/base.py": "",
        "lib/sub/__init__.py": "",
        "lib/sub/leaf.py": "",
        "lib/unused.py": "",
        "other/__init__.py": "",
    })
    found = {p.relative_to(tmp_path).as_posix() for p in module_files("app", tmp_path)}
    assert found == {"app/__init__.py", "app/__main__.py", "app/verbs.py", "app/helpers.py", "lib/__init__.py",
                     "lib/base.py", "lib/sub/__init__.py", "lib/sub/leaf.py"}
    found = {p.relative_to(tmp_path).as_posix() for p in module_files("lib.sub.leaf", tmp_path)}
    assert found == {"lib/__init__.py", "lib/base.py", "lib/sub/__init__.py", "lib/sub/leaf.py"}
    with pytest.raises(ValueError, match="'nothing' is not a module under"):
        module_files("nothing", tmp_path)


def test_a_computed_dynamic_import_is_an_error_naming_the_file(tmp_path):
    _write(tmp_path, {"src/app.py": "import importlib\n\ndef f(n):\n    return importlib.import_module(n)\n",
                      "requirements.lock": ""})
    with pytest.raises(ValueError, match=r"app\.py:4: import_module\(\) with a computed module name"):
        code_digest(["app"], tmp_path)
    (tmp_path / "src" / "app.py").write_text("import importlib\nimportlib.import_module('helper')\n")
    (tmp_path / "src" / "helper.py").write_text("")
    assert module_files("app", tmp_path / "src") == [tmp_path / "src" / "app.py", tmp_path / "src" / "helper.py"]


def test_the_digest_does_not_depend_on_where_the_clone_lives(tmp_path):
    files = {"src/app.py": "import lib\n", "src/lib.py": "", "requirements.lock": "numpy==1\n"}
    _write(tmp_path / "one", files)
    _write(tmp_path / "elsewhere" / "two", files)
    digest = code_digest(["app"], tmp_path / "one")
    assert digest.startswith("app:") and digest == code_digest(["app"], tmp_path / "elsewhere" / "two")
    (tmp_path / "one" / "requirements.lock").write_text("numpy==2\n")
    assert code_digest(["app"], tmp_path / "one") != digest


# --- the probe, with real Snakemake -----------------------------------------------------------


def _cached_rules(clone: Path) -> dict[str, dict]:
    """{rule: {"params": its plain params, "module": the M of its `python -m M`, "path_params": its
    params computed from its input or output paths}} of cached rules."""
    from snakemake.api import SnakemakeApi
    from snakemake.settings.types import ConfigSettings, OutputSettings, Quietness, ResourceSettings

    with SnakemakeApi(OutputSettings(dryrun=True, quiet={Quietness.ALL})) as api:
        workflow = api.workflow(snakefile=clone / "Snakefile", workdir=clone,
                                config_settings=ConfigSettings(configfiles=[clone / "configs" / "smoke.yaml"]),
                                resource_settings=ResourceSettings(cores=1))._workflow
        rules = {}
        for rule in workflow.rules:
            if rule.cache.flag:  # `cache: True`
                params = {k: v for k, v in rule.params.items() if not callable(v)}
                module = re.match(r"python -m (\S+) ", rule.shellcmd).group(1)
                path_params = sorted(k for k, v in rule.params.items()
                                     if callable(v) and {"input", "output"} & set(inspect.signature(v).parameters))
                rules[rule.name] = {"params": params, "module": module, "path_params": path_params}
    return rules


def _imported_files(module: str, src: Path) -> set[Path]:
    """Files under ``src`` that ``python -m module`` imports, by modulefinder (standard library)."""
    finder = modulefinder.ModuleFinder(path=[str(src)])
    finder.import_hook(module)
    if (src / module.replace(".", "/") / "__init__.py").is_file():
        finder.import_hook(f"{module}.__main__")
    return {Path(m.__file__) for m in finder.modules.values()
            if m.__file__ and Path(m.__file__).is_relative_to(src)}


@pytest.fixture
def clone(tmp_path, monkeypatch):
    monkeypatch.setenv("SNAKEMAKE_OUTPUT_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "clone").mkdir()
    return copy_repository(tmp_path / "clone")


def test_no_cached_rule_keys_the_paths_of_its_own_files(clone):
    # Snakemake hashes params, not the formatted command: a param made from a rule's input or
    # output paths would put the results folder into its key (and every key below it)
    rules = _cached_rules(clone)
    assert {name: info["path_params"] for name, info in rules.items() if info["path_params"]} == {}


def test_editing_any_imported_module_changes_exactly_the_keys_of_the_rules_that_import_it(clone):
    src = clone / "src"
    before = _cached_rules(clone)
    assert set(before) == {"demos", "demo_images", "replay_check", "tsd_detect", "tsd_figures", "tsd_convergence",
                           "full_dataset", "dataset", "expansion_datasets", "train_policy", "evaluate_policy",
                           "recording_saliency", "recording_figures", "recording_convergence",
                           "recording_full_dataset", "recording_dataset"}
    needs = {rule: _imported_files(info["module"], src) for rule, info in before.items()}
    for rule, info in before.items():
        # the param names the module the command runs (so a renamed command cannot keep a stale key)
        assert info["params"]["code"].startswith(f"{info['module']}:"), (rule, info)
        assert needs[rule] and needs[rule] <= set(module_files(info["module"], src)), rule

    probed, misses, extra = 0, [], []
    for module in sorted(set().union(*needs.values())):
        original = module.read_bytes()
        module.write_bytes(original + b"\n# probe: a change that must reach the cache key\n")
        try:
            after = _cached_rules(clone)
        finally:
            module.write_bytes(original)
        changed = {rule for rule in before if after[rule]["params"] != before[rule]["params"]}
        expected = {rule for rule in before if module in needs[rule]}
        probed += len(expected)
        misses += [(rule, module.relative_to(src).as_posix()) for rule in expected - changed]
        extra += [(rule, module.relative_to(src).as_posix()) for rule in changed - expected]
    print(f"probe: {probed} (rule, imported module) pairs, {len(misses)} misses, {len(extra)} extra")
    assert probed >= 80 and misses == [] and extra == []
    assert _cached_rules(clone) == before  # reverted: the same keys again (cache hits)

    # narrow keys: the demos do not import the policy, the datasets do not import the detector
    assert not any(p.is_relative_to(src / "policy") for p in needs["demos"] | needs["dataset"] | needs["demo_images"])
    assert src / "tsdcore" / "cameras.py" in needs["demo_images"]
    assert not any(p.is_relative_to(src / "tsd") for p in needs["dataset"] | needs["expansion_datasets"])
    assert src / "tsdcore" / "saliency_file.py" in needs["dataset"]
    # a training's key leaves out the evaluation code, an evaluation's the training loop
    assert src / "policy" / "evaluate.py" not in needs["train_policy"]
    assert src / "policy" / "train.py" not in needs["evaluate_policy"]
    assert src / "policy" / "model.py" in needs["train_policy"] & needs["evaluate_policy"]

    lock = clone / "requirements.lock"
    lock.write_text(lock.read_text() + "# probe\n")
    assert all(rule["params"] != before[name]["params"] for name, rule in _cached_rules(clone).items())
