"""envs/pipeline.yaml is the lock's pins of what the runtime dependencies need (tsdpipe/workflow/condaenv.py)."""

from __future__ import annotations

import shutil

import pytest

from helpers import REPO
from tsdpipe.workflow import condaenv


def test_the_committed_environment_is_what_the_lock_gives():
    assert condaenv.main(["--check", "--repo", str(REPO)]) == 0
    text = (REPO / "envs" / "pipeline.yaml").read_text()
    assert "      - robosuite==1.5.2\n" in text and "      - quadprog==" in text  # through mink's qpsolvers[quadprog]
    assert "snakefmt" not in text and "slurm" not in text  # extras jobs do not run


def test_a_drifted_pin_is_found_and_rewritten(tmp_path, capsys):
    for name in ("requirements.lock", "pyproject.toml", "envs/pipeline.yaml"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / name, tmp_path / name)
    env = tmp_path / "envs" / "pipeline.yaml"
    env.write_text(env.read_text().replace("scipy==1.17.1", "scipy==1.16.0"))
    assert condaenv.main(["--check", "--repo", str(tmp_path)]) == 1
    assert "differs from what requirements.lock gives" in capsys.readouterr().out
    assert condaenv.main(["--write", "--repo", str(tmp_path)]) == 0
    assert env.read_text() == (REPO / "envs" / "pipeline.yaml").read_text()


def test_the_closure_follows_requirements_and_the_extras_asked_for():
    requires = {  # name -> [(requirement, its extras, the extra that asks for it or None)]
        "app": [("lib", {"fast"}, None), ("lint-tool", set(), "lint")],
        "lib": [("base", set(), None), ("speedup", set(), "fast"), ("docs-tool", set(), "docs")],
        "base": [], "speedup": [("base", set(), None)], "lint-tool": [], "docs-tool": [],
    }

    def lookup(name, extras):
        return [(n, frozenset(e)) for n, e, extra in requires[name] if extra is None or extra in extras]

    assert condaenv.closure([("App", frozenset())], lookup) == {"app", "lib", "base", "speedup"}


def test_a_needed_package_without_a_pin_is_named():
    with pytest.raises(ValueError, match="no pin for numpy"):
        condaenv.environment_yaml({"scipy": "scipy==1"}, {"scipy", "numpy", "setuptools"})
    assert condaenv.lock_pins("PyYAML==6.0.4  # c\n\n") == {"pyyaml": "PyYAML==6.0.4"}
