"""Policy and checkpoint files: safetensors containers of tensors plus JSON metadata.

A file holds named tensors and one metadata string, ``tsd``: a JSON object with ``format`` (what
kind of file it is, e.g. ``tsd-diffusion-policy/2``) and ``meta`` (the file's other contents). Reading parses only the safetensors
header (JSON) and raw tensor bytes, so a file received from elsewhere can hold wrong numbers but
cannot run code. Files written by ``torch.save`` (pickles, the format before this one) are
refused, unopened, with a message saying so.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import torch

METADATA_KEY = "tsd"
# First bytes of pickled files: torch.save's zip archive, and a pickle of protocol 2 or later.
_ZIP_MAGIC = b"PK\x03\x04"
_PICKLE_MAGIC = b"\x80"
# A safetensors file starts with its header's length (8 bytes, little-endian), then the header,
# a JSON object: its first byte may be 0x80 too (a header of 128 + 256 k bytes).
_SAFETENSORS_HEADER_START = 8


def _is_safetensors_start(head: bytes, file_size: int) -> bool:
    """Whether ``head`` (the first 9 bytes or more) opens a safetensors file of ``file_size`` bytes."""
    start = _SAFETENSORS_HEADER_START
    header_size = int.from_bytes(head[:start], "little")
    return len(head) > start and head[start:start + 1] == b"{" and start + header_size <= file_size


def write(path: str | Path, tensors: dict[str, torch.Tensor], meta: dict, file_format: str) -> None:
    """Write ``tensors`` and the JSON-serializable ``meta`` to ``path`` atomically.

    Tensors are copied to the CPU as they are (dtype and values bit for bit). A full disk is an
    ``OSError`` naming the file and the free space; a previous version stays in place.
    """
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import save_file

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        # One metadata entry: safetensors writes several in a per-process hash order, which
        # would make the bytes (and sha256) of the same policy differ between runs.
        header = json.dumps({"format": file_format, "meta": meta}, sort_keys=True)
        save_file({name: t.detach().cpu().contiguous() for name, t in tensors.items()}, str(tmp),
                  metadata={METADATA_KEY: header})
        with safe_open(str(tmp), framework="pt"):
            pass  # a short write leaves a file whose header names bytes it does not hold
        os.replace(tmp, path)
    except (OSError, SafetensorError) as err:
        tmp.unlink(missing_ok=True)
        # safetensors reports an I/O failure as text ending in "(os error <errno>)"
        found = re.search(r"os error (\d+)", str(err))
        code = err.errno if isinstance(err, OSError) else int(found.group(1)) if found else None
        try:
            where = f"{shutil.disk_usage(path.parent).free} bytes free on its disk"
        except OSError:
            where = "its folder is not accessible"
        message = f"{path}: not written ({err}); {where}"
        raise (OSError(code, message, str(path)) if code else OSError(message)) from None


def read(path: str | Path, file_format: str, what: str) -> tuple[dict[str, torch.Tensor], dict]:
    """The tensors (on the CPU) and metadata of a file written by :func:`write` as ``file_format``.

    ``what`` names the expected kind in errors ("policy file", "training checkpoint"). A missing
    file is a FileNotFoundError; a pickle, another kind of file or a safetensors file of another
    format is a ValueError naming the file and what was expected. Nothing in the file is executed.
    """
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}")
    expected = f"a {what} ({file_format}: safetensors with JSON metadata)"
    with open(path, "rb") as f:
        head = f.read(_SAFETENSORS_HEADER_START + 1)
    if not _is_safetensors_start(head, path.stat().st_size) and (head.startswith(_ZIP_MAGIC)
                                                                  or head.startswith(_PICKLE_MAGIC)):
        raise ValueError(f"{path}: a pickle (torch.save) file, as policies and checkpoints were written before "
                         f"{file_format}; not opened, because unpickling can run code that the file names. "
                         f"Expected {expected}: rebuild it with `python -m policy train`")
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            try:
                header = json.loads((f.metadata() or {}).get(METADATA_KEY, "{}"))
            except json.JSONDecodeError as err:
                raise ValueError(f"{path}: its {METADATA_KEY!r} metadata is not valid JSON ({err}); "
                                 f"expected {expected}") from None
            found = header.get("format") if isinstance(header, dict) else None
            if found != file_format:
                raise ValueError(f"{path}: a safetensors file of format {found!r}; expected {expected}")
            tensors = {name: f.get_tensor(name) for name in f.keys()}
    except ValueError:
        raise
    except Exception as err:  # noqa: BLE001 - safetensors' own error type for a malformed file
        raise ValueError(f"{path}: not {expected} ({type(err).__name__}: {err})") from None
    meta = header.get("meta")
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its {METADATA_KEY!r} metadata has no 'meta' object; expected {expected}")
    return tensors, meta


def prefixed(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """``{"a": t}`` -> ``{"<prefix>/a": t}``: several state dicts in one file."""
    return {f"{prefix}/{name}": t for name, t in tensors.items()}


def unprefixed(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The entries of ``tensors`` under ``<prefix>/``, with the prefix removed."""
    start = prefix + "/"
    return {name[len(start):]: t for name, t in tensors.items() if name.startswith(start)}
