"""``envs/pipeline.yaml`` (the conda environment of every rule) derived from ``requirements.lock``.

The environment pins exactly the lock's versions of the packages the project's runtime
dependencies (``[project] dependencies`` of ``pyproject.toml``) need, transitively, as the
installed packages' metadata declares them: the linters and the SLURM plugins (optional extras,
which jobs do not run) stay out without a list kept by hand. ``python -m
tsdpipe.workflow.condaenv --check`` fails when the file differs from what the lock gives (a
test runs it); ``--write`` rewrites it (``make lock`` does, after re-resolving the lock).
"""

from __future__ import annotations

import argparse
import re
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Callable, Iterable, Sequence

# What `pip freeze` leaves out of a lock: the installer's own packages (conda's python brings them).
FREEZE_OMITS = frozenset({"pip", "setuptools", "wheel", "distribute"})
HEADER = """\
# Conda environment of every pipeline rule (--software-deployment-method conda). Generated from
# requirements.lock by `python -m tsdpipe.workflow.condaenv --write` (do not edit): the lock's pins
# of what pyproject.toml's runtime dependencies need; the project itself is installed from the repo.
name: tsd-repro
channels: [conda-forge, nodefaults]
dependencies:
  - python=3.11
  - pip
  - pip:
"""


def normalized(name: str) -> str:
    """A distribution name as PEP 503 compares it (``PyYAML`` -> ``pyyaml``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def lock_pins(text: str) -> dict[str, str]:
    """``{normalized name: "Name==version"}`` of a ``pip freeze`` style lock file."""
    pins = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            if not sep:
                raise ValueError(f"requirements.lock: {line!r} is not a 'name==version' pin")
            pins[normalized(name)] = f"{name.strip()}=={version.strip()}"
    return pins


def installed_requirements(name: str, extras: frozenset[str] = frozenset()) -> list[tuple[str, frozenset[str]]]:
    """What an installed distribution requires with ``extras`` asked for: (name, its extras) pairs,
    by the markers of this machine."""
    from packaging.requirements import Requirement

    needed = []
    for text in metadata.requires(name) or []:
        requirement = Requirement(text)
        marker = requirement.marker
        if marker is None or any(marker.evaluate({"extra": extra}) for extra in ("", *extras)):
            needed.append((requirement.name, frozenset(requirement.extras)))
    return needed


def closure(roots: Iterable[tuple[str, frozenset[str]]],
            requires: Callable[[str, frozenset[str]], Iterable[tuple[str, frozenset[str]]]]) -> set[str]:
    """Normalized names of ``roots`` and everything they require, transitively, extras followed."""
    seen, names, pending = set(), set(), [(normalized(n), frozenset(e)) for n, e in roots]
    while pending:
        name, extras = pending.pop()
        if (name, extras) not in seen:
            seen.add((name, extras))
            names.add(name)
            if name not in FREEZE_OMITS:
                pending += [(normalized(n), frozenset(e)) for n, e in requires(name, extras)]
    return names


def runtime_roots(pyproject_text: str) -> list[tuple[str, frozenset[str]]]:
    """(name, extras) of each entry of ``[project] dependencies`` in pyproject.toml."""
    from packaging.requirements import Requirement

    return [(req.name, frozenset(req.extras)) for req in map(Requirement, tomllib.loads(pyproject_text)["project"]["dependencies"])]


def environment_yaml(pins: dict[str, str], needed: set[str]) -> str:
    """The environment file: the lock's pins of ``needed``, in the lock's order."""
    missing = sorted(needed - set(pins) - FREEZE_OMITS)
    if missing:
        raise ValueError(f"requirements.lock has no pin for {', '.join(missing)} (needed by the runtime "
                         "dependencies): run `make lock`")
    lines = [f"      - {pin}" for name, pin in pins.items() if name in needed]
    return HEADER + "\n".join(lines) + "\n      - -e ../\n"


def expected(repo: Path) -> str:
    pins = lock_pins((repo / "requirements.lock").read_text())
    needed = closure(runtime_roots((repo / "pyproject.toml").read_text()), installed_requirements)
    return environment_yaml(pins, needed)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tsdpipe.workflow.condaenv", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repo", type=Path, default=Path("."))
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument("--check", action="store_true", help="exit 1 if envs/pipeline.yaml is out of date")
    action.add_argument("--write", action="store_true", help="rewrite envs/pipeline.yaml from the lock")
    args = parser.parse_args(argv)
    target, text = args.repo / "envs" / "pipeline.yaml", expected(args.repo)
    if args.write:
        target.write_text(text)
        return 0
    if target.read_text() != text:
        print(f"{target} differs from what requirements.lock gives: run "
              "`python -m tsdpipe.workflow.condaenv --write`")
        return 1
    return 0


if __name__ == "__main__":
    from tsdcore.cli_util import run_cli

    raise SystemExit(run_cli(main))
