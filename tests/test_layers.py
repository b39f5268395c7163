"""The packages form layers: ``tsdcore`` at the bottom, ``tsd``, ``policy`` and ``tsdpipe`` above it.

No import arrow runs back up or sideways, checked on every import statement of every source
file (nested and lazy ones included), and at run time for the detector.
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


def project_imports(path: Path) -> set[str]:
    """Top-level project packages that a file imports (relative imports stay in its package)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module]
        else:
            continue
        found |= {name.split(".")[0] for name in names if name.split(".")[0] in PACKAGES}
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_a_package_imports_only_its_own_layer_and_below(package):
    wrong = {
        str(path.relative_to(SRC)): sorted(project_imports(path) - ALLOWED[package])
        for path in sorted((SRC / package).rglob("*.py"))
    }
    assert {file: names for file, names in wrong.items() if names} == {}


def test_the_checker_sees_a_lazy_import_inside_a_function(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from tsdpipe.datasets import DATASETS\n    import tsd.detect\n")
    assert project_imports(probe) == {"tsdpipe", "tsd"}


def test_running_the_detector_loads_no_pipeline_module():
    code = ("import sys, tsd; from tsd.synthetic import make_demos; "
            "tsd.detect(make_demos(n_demos=4, seed=0).positions); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('tsdpipe', 'policy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
