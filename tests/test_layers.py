"""The packages form layers: ``tsdcore`` at the bottom, ``tsd``, ``policy`` and ``tsdpipe`` above it.

No import arrow runs back up or sideways, checked on every import statement of every source
file (nested and lazy ones included), and at run time for the detector. Inside ``tsdpipe`` the
subpackages form layers too (``demos`` < ``datasets`` < ``reports``, ``workflow`` on top), and no
two modules import each other, directly or around a circle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = ("tsdcore", "tsd", "policy", "tsdpipe")
# What each package may import, itself included.
ALLOWED = {
    "tsdcore": {"tsdcore"},
    "tsd": {"tsd", "tsdcore"},
    "policy": {"policy", "tsdcore"},
    "tsdpipe": {"tsdpipe", "tsdcore"},
}


# What each subpackage of tsdpipe may import, itself included.
PIPELINE_ALLOWED = {
    "demos": {"demos"},
    "datasets": {"datasets", "demos"},
    "reports": {"reports", "datasets"},
    "workflow": {"workflow", "datasets"},
}


def imported_modules(path: Path) -> set[str]:
    """Dotted names a file imports: ``import a.b`` -> ``a.b``; ``from a import b`` -> ``a`` and ``a.b``.

    Relative imports are not used in this project and are not followed.
    """
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level:
            found |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
    return found


def project_imports(path: Path) -> set[str]:
    """Top-level project packages that a file imports."""
    return {name.split(".")[0] for name in imported_modules(path)} & set(PACKAGES)


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """{module: project modules it imports} over every source file (a package is its ``__init__``)."""
    modules = {module_name(path): path for package in PACKAGES for path in (SRC / package).rglob("*.py")}
    return {name: {m for m in imported_modules(path) if m in modules and m != name}
            for name, path in modules.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return groups


@pytest.mark.parametrize("package", PACKAGES)
def test_a_package_imports_only_its_own_layer_and_below(package):
    wrong = {
        str(path.relative_to(SRC)): sorted(project_imports(path) - ALLOWED[package])
        for path in sorted((SRC / package).rglob("*.py"))
    }
    assert {file: names for file, names in wrong.items() if names} == {}


def test_pipeline_subpackages_import_only_their_own_layer_and_below():
    wrong = {}
    for path in sorted((SRC / "tsdpipe").rglob("*.py")):
        parts = path.relative_to(SRC / "tsdpipe").parts
        if len(parts) == 1:
            continue  # tsdpipe/__init__.py
        used = {name.split(".")[1] for name in imported_modules(path)
                if name.startswith("tsdpipe.") and name.split(".")[1] in PIPELINE_ALLOWED}
        if used - PIPELINE_ALLOWED[parts[0]]:
            wrong[str(path.relative_to(SRC))] = sorted(used - PIPELINE_ALLOWED[parts[0]])
    assert wrong == {}
    assert {p.name for p in (SRC / "tsdpipe").iterdir() if p.is_dir() and (p / "__init__.py").exists()} == set(
        PIPELINE_ALLOWED)


def test_no_module_imports_itself_around_a_circle():
    assert circles(import_graph()) == []


def test_the_circle_finder_sees_a_circle_through_three_modules():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert circles(graph) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_the_checker_sees_a_lazy_import_inside_a_function(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from tsdpipe.datasets.build import DATASETS\n    import tsd.detect\n")
    assert project_imports(probe) == {"tsdpipe", "tsd"}
    assert imported_modules(probe) == {"tsdpipe.datasets.build", "tsdpipe.datasets.build.DATASETS", "tsd.detect"}


def test_running_the_detector_loads_no_pipeline_module():
    code = ("import sys, tsd; from tsd.synthetic import make_demos; "
            "tsd.detect(make_demos(n_demos=4, seed=0).positions); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('tsdpipe', 'policy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
