"""The code part of a cached rule's key: the sources that ``python -m MODULE`` can import.

Snakemake's cache key hashes a rule's shell command as text, not the code it runs. Each cached
rule therefore passes ``code=<digest>`` as a param, where the digest covers every source file
under ``src/`` that its ``python -m MODULE`` imports, directly or transitively, plus
``requirements.lock`` (the third-party code). The file set is derived here from the import
statements (static analysis with :mod:`ast`), never kept by hand:

- every ``import`` / ``from ... import`` anywhere in a file counts, also those inside functions
  (a CLI imports its verbs lazily) and under ``if TYPE_CHECKING``: a superset of what one run
  loads, so a change can recompute too much but never too little;
- importing ``a.b.c`` runs ``a/__init__.py`` and ``a/b/__init__.py`` first: they count, with
  what they import;
- ``from pkg import name`` counts ``pkg/name.py`` where that file exists (a submodule);
- modules outside ``src/`` (numpy, robosuite, the standard library) are left to the lock file;
- an ``importlib.import_module`` / ``__import__`` call whose argument is not a string literal
  cannot be followed and is an error naming the file and line.

Only the standard library is imported here: the workflow calls this at parse time.
"""

from __future__ import annotations

import ast
import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Iterable

LOCK_FILE = "requirements.lock"


def module_path(name: str, src: Path) -> Path | None:
    """The file that defines module ``name`` under ``src`` (``pkg/__init__.py`` for a package).

    None if it is not defined there (a third-party or standard-library module).
    """
    base = src.joinpath(*name.split("."))
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _package_of(name: str, path: Path) -> str:
    """The package a module's relative imports start from (itself if it is a package)."""
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def _with_parents(name: str) -> list[str]:
    """``a.b.c`` -> ``[a, a.b, a.b.c]``: importing a module runs its packages' ``__init__`` first."""
    parts = name.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


def _dynamic_import_target(call: ast.Call, path: Path) -> str | None:
    """The module named by ``import_module("x")`` / ``__import__("x")``; error if not a literal."""
    func = call.func
    called = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
    if called not in ("import_module", "__import__"):
        return None
    if call.args and isinstance(call.args[0], ast.Constant) and isinstance(call.args[0].value, str):
        return call.args[0].value
    raise ValueError(f"{path}:{call.lineno}: {called}() with a computed module name: the code digest "
                     "cannot follow it; import the module by name")


@lru_cache(maxsize=None)
def _imports_in(path: Path, name: str, mtime_ns: int, size: int) -> tuple[str, ...]:
    """Absolute names of the modules a file imports (and candidate submodules ``pkg.name``)."""
    tree = ast.parse(path.read_bytes(), filename=str(path))
    package = _package_of(name, path)
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module
            found.append(base)
            found += [f"{base}.{alias.name}" for alias in node.names if alias.name != "*"]
        elif isinstance(node, ast.Call):
            target = _dynamic_import_target(node, path)
            if target is not None:
                found.append(target)
    return tuple(found)


def module_files(entry: str, src: str | Path) -> list[Path]:
    """Every file under ``src`` that ``python -m entry`` may import, sorted.

    Parameters
    ----------
    entry : the module a rule runs, e.g. ``tsdpipe.demos`` or ``policy`` (a package runs its
        ``__init__.py``, then its ``__main__.py``).
    src : the folder holding the project's packages.

    Raises
    ------
    ValueError : ``entry`` is not a module under ``src``.
    """
    src = Path(src)
    if module_path(entry, src) is None:
        raise ValueError(f"code digest: {entry!r} is not a module under {src}")
    pending = _with_parents(entry)
    if module_path(entry, src).name == "__init__.py":
        pending.append(f"{entry}.__main__")
    seen: dict[str, Path] = {}
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        path = module_path(name, src)
        if path is None:
            continue
        seen[name] = path
        stat = path.stat()
        for imported in _imports_in(path, name, stat.st_mtime_ns, stat.st_size):
            pending += [n for n in _with_parents(imported) if n not in seen]
    return sorted(set(seen.values()))


def code_digest(entries: Iterable[str], repo: str | Path, src: str = "src") -> str:
    """sha256 over the files ``python -m <entry>`` imports, for each entry, and the lock file.

    Each file enters with its path relative to ``repo`` (the key is the same wherever the clone
    lives) and its bytes. Returns ``"<entry>[+<entry>...]:<hex digest>"``, so that the param
    shown in a cache key names what it covers.
    """
    repo = Path(repo)
    entries = list(entries)
    files = sorted({f for entry in entries for f in module_files(entry, repo / src)})
    digest = hashlib.sha256()
    for file in [repo / LOCK_FILE, *files]:
        content = file.read_bytes()
        digest.update(f"{file.relative_to(repo).as_posix()}\0{len(content)}\0".encode())
        digest.update(content)
    return f"{'+'.join(entries)}:{digest.hexdigest()}"
