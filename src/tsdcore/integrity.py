"""Content hashes of the pipeline's binary artifacts, so that corruption is caught before use.

Snakemake's output cache is keyed by provenance (code, params, upstream keys), not by content:
a cache entry damaged on disk (a flipped byte, a truncated copy) would be restored and consumed
silently. Every binary artifact the pipeline writes (demo and dataset HDF5 files, saliency
files, policies) therefore gets a sidecar ``<file>.sha256`` in ``sha256sum`` format, written by
the same code right after the file, cached with it as a declared output. Every stage checks
the sidecar of each input before reading it (:func:`verify`). ``python -m tsdcore.integrity
check RESULTS [--repair]`` checks a whole results tree; ``--repair`` deletes each corrupted
artifact, its sidecar and the cache entries they link to, so the next run rebuilds exactly
those (and what depends on them).

Files without a sidecar (a file made by hand, a download) are used as they are: downloads are
verified against ``downloads.lock.json`` instead (:mod:`tsdpipe.demos.download`).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import sys
from pathlib import Path
from typing import Iterator, Sequence

import h5py

from tsdcore.cli_util import run_cli

SUFFIX = ".sha256"

# Checked files of this process: (path, size, mtime_ns) -> digest; a stage opens a file many times.
_verified: dict[tuple[str, int, int], str] = {}

CHUNK_BYTES = 1 << 20


def sha256_of(path: str | Path) -> str:
    """Hex sha256 of a file's content, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(CHUNK_BYTES), b""):
            digest.update(chunk)
    return digest.hexdigest()


class IntegrityError(OSError):
    """A file's content does not match the sha256 recorded when it was written."""


def sidecar(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + SUFFIX)


def record(path: str | Path, digest: str | None = None) -> str:
    """Write ``<path>.sha256`` for a complete file (atomically); return the digest."""
    path = Path(path)
    digest = digest or sha256_of(path)
    _replace_atomically(sidecar(path), f"{digest}  {path.name}\n".encode())
    return digest


def _replace_atomically(path: Path, content: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(content)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def written_hdf5(path: str | Path) -> Iterator[h5py.File]:
    """Build an HDF5 file in memory; when the block succeeds, write it to ``path`` and its sidecar.

    The file appears complete or not at all (temporary file, then rename), and a previous
    version stays untouched if the block raises. Writing the bytes with plain file I/O also
    turns a full disk into an ordinary ``OSError(ENOSPC)`` naming the file: HDF5 itself can
    crash the process when a write fails mid-file.
    """
    path = Path(path)
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        yield f
    content = buffer.getvalue()
    path.parent.mkdir(parents=True, exist_ok=True)
    _replace_atomically(path, content)
    record(path, hashlib.sha256(content).hexdigest())


def recorded(path: str | Path) -> str | None:
    """The digest in ``<path>.sha256``; None if there is no sidecar. ValueError if unreadable."""
    side = sidecar(path)
    if not side.exists():
        return None
    text = side.read_text(errors="replace").split()
    if not text or len(text[0]) != 64 or any(c not in "0123456789abcdef" for c in text[0]):
        raise IntegrityError(f"{side}: not a sha256 sidecar (expected '<64 hex digits>  <name>')")
    return text[0]


def verify(path: str | Path) -> str | None:
    """Check ``path`` against its sidecar; return the digest (None without a sidecar).

    IntegrityError naming the file, both digests and the repair command on a mismatch.
    """
    path = Path(path)
    expected = recorded(path)
    if expected is None:
        return None
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    actual = _verified.get(key) or sha256_of(path)
    if actual != expected:
        raise IntegrityError(
            f"{path}: content sha256 {actual[:12]}... does not match {expected[:12]}... recorded in "
            f"{sidecar(path).name} when it was written: the file (or the cache entry it links to) is "
            f"corrupted. Run `python -m tsdcore.integrity check <results_dir> --repair`, then rerun "
            f"the pipeline to rebuild it.")
    _verified[key] = actual
    return actual


def digest(path: str | Path) -> str:
    """sha256 of a file's content, verified against its sidecar where it has one.

    Computed once per process for an unchanged file: the stages that check an input and then
    record its digest (provenance, resume checks) hash it once.
    """
    path = Path(path)
    verified = verify(path)
    if verified is not None:
        return verified
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _verified:
        _verified[key] = sha256_of(path)
    return _verified[key]


class ExternalReferenceError(ValueError):
    """An HDF5 file that would make its reader open other files."""


# Files found self-contained in this process: (path, size, mtime_ns).
_self_contained: set[tuple[str, int, int]] = set()


def check_self_contained(f: h5py.File, path: str | Path) -> None:
    """Refuse an HDF5 file whose reading would open files other than itself.

    External links, datasets kept in external raw files and virtual datasets make HDF5 read
    whatever file their author named (a private key as an observation array, then copied into
    a dataset that gets shared). The pipeline never writes them, so a file holding one is an
    ExternalReferenceError naming the file, the object and the file it points to.
    """
    path = Path(path)
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key in _self_contained:
        return
    found: list[str] = []

    def link(name: str, info) -> None:
        if not isinstance(info, (h5py.HardLink, h5py.SoftLink)):
            found.append(f"{name} is an external link to {getattr(info, 'filename', '?')}")

    def dataset(name: str, obj) -> None:
        if isinstance(obj, h5py.Dataset):
            plist = obj.id.get_create_plist()
            if plist.get_external_count():
                found.append(f"{name} keeps its data in the external file {plist.get_external(0)[0].decode()}")
            elif plist.get_layout() == h5py.h5d.VIRTUAL:
                found.append(f"{name} is a virtual dataset reading {plist.get_virtual_filename(0)}")

    f.visititems_links(link)
    if not found:
        f.visititems(dataset)
    if found:
        raise ExternalReferenceError(f"{path}: {found[0]}; not read, because a pipeline file must hold its own "
                                     f"data ({len(found)} such object(s) in the file)")
    _self_contained.add(key)


def check_tree(root: str | Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """Verify every artifact with a sidecar under ``root``; return (good, [(bad, reason)])."""
    good, bad = [], []
    for side in sorted(Path(root).rglob("*" + SUFFIX)):
        artifact = side.with_name(side.name[: -len(SUFFIX)])
        if not artifact.exists():
            bad.append((artifact, "missing (its sidecar exists)"))
            continue
        try:
            verify(artifact)
            good.append(artifact)
        except OSError as err:
            bad.append((artifact, str(err)))
    return good, bad


def remove_with_cache_entry(path: Path) -> list[Path]:
    """Delete ``path`` and, if it is a symlink into Snakemake's cache, the entry it points to."""
    removed = []
    if path.is_symlink():
        target = Path(os.path.realpath(path))
        if target.exists():
            target.unlink()
            removed.append(target)
    if path.exists() or path.is_symlink():
        path.unlink()
        removed.append(path)
    return removed


def _check(args) -> int:
    good, bad = check_tree(args.results)
    print(f"{len(good)} artifacts match their recorded sha256; {len(bad)} do not", file=sys.stderr)
    for artifact, reason in bad:
        print(f"corrupted: {artifact}\n  {reason}", file=sys.stderr)
        if args.repair:
            for removed in remove_with_cache_entry(artifact) + remove_with_cache_entry(sidecar(artifact)):
                print(f"  removed {removed}", file=sys.stderr)
    if bad and args.repair:
        print("rerun the pipeline to rebuild the removed artifacts", file=sys.stderr)
        return 0
    return 1 if bad else 0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tsdcore.integrity", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="verb", required=True)
    c = sub.add_parser("check", help="verify every artifact under a results folder against its sidecar")
    c.add_argument("results", type=Path)
    c.add_argument("--repair", action="store_true",
                   help="delete corrupted artifacts and their cache entries so a rerun rebuilds them")
    c.set_defaults(run=_check)

    def run(argv):
        args = p.parse_args(argv)
        if not args.results.is_dir():
            raise FileNotFoundError(f"{args.results}: no such results folder")
        return args.run(args)

    return run_cli(run, argv)


if __name__ == "__main__":
    sys.exit(main())
