"""Content sidecars: every written artifact is checked by its sha256 before a stage reads it."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from tsdcore import integrity, robomimic_io
from tsdcore.sim import env_args_for


def _demo(n=5):
    rng = np.random.default_rng(0)
    return robomimic_io.Demo(actions=rng.normal(size=(n, 7)), states=rng.normal(size=(n, 4)),
                             obs={"robot0_eef_pos": rng.normal(size=(n, 3))},
                             next_obs={"robot0_eef_pos": rng.normal(size=(n, 3))},
                             rewards=np.zeros(n), dones=np.r_[np.zeros(n - 1), 1].astype(int))


def _flip_byte(path, at=None):
    data = bytearray(path.read_bytes())
    data[len(data) // 2 if at is None else at] ^= 0xFF
    path.write_bytes(bytes(data))


def test_writer_records_and_reader_verifies(tmp_path):
    path = tmp_path / "demos.hdf5"
    robomimic_io.write_demos(path, [_demo()], env_args_for("lift"))
    side = integrity.sidecar(path)
    digest, name = side.read_text().split()
    assert name == "demos.hdf5" and digest == integrity.verify(path)
    assert robomimic_io.list_demos(path) == ["demo_0"]
    _flip_byte(path)
    with pytest.raises(integrity.IntegrityError, match=r"demos\.hdf5: content sha256 .* corrupted"):
        robomimic_io.list_demos(path)


def test_no_sidecar_is_used_as_is_and_a_bad_sidecar_is_an_error(tmp_path):
    path = tmp_path / "x.bin"
    path.write_bytes(b"abc")
    assert integrity.verify(path) is None
    integrity.sidecar(path).write_text("not-a-digest  x.bin\n")
    with pytest.raises(integrity.IntegrityError, match=r"x\.bin\.sha256: not a sha256 sidecar"):
        integrity.verify(path)


def test_check_and_repair_remove_the_cache_entry_behind_a_symlink(tmp_path):
    cache, results = tmp_path / "cache", tmp_path / "results"
    cache.mkdir()
    (results / "lift").mkdir(parents=True)
    good, bad = results / "lift" / "good.hdf5", cache / "abc123.hdf5"
    for path in (good, bad):
        robomimic_io.write_demos(path, [_demo()], env_args_for("lift"))
    link = results / "lift" / "bad.hdf5"
    os.symlink(bad, link)
    os.symlink(integrity.sidecar(bad), integrity.sidecar(link))
    (integrity.sidecar(link)).resolve().write_text(integrity.sidecar(bad).read_text().replace("abc123", "bad"))
    assert integrity.check_tree(results)[1] == []
    _flip_byte(bad)
    ok, corrupted = integrity.check_tree(results)
    assert ok == [good] and [p for p, _ in corrupted] == [link]

    cli = [sys.executable, "-m", "tsdcore.integrity", "check", str(results)]
    plain = subprocess.run(cli, capture_output=True, text=True)
    assert plain.returncode == 1 and f"corrupted: {link}" in plain.stderr and bad.exists()
    repaired = subprocess.run(cli + ["--repair"], capture_output=True, text=True)
    assert repaired.returncode == 0, repaired.stderr
    assert not bad.exists() and not link.is_symlink() and not integrity.sidecar(bad).exists()
    assert good.exists() and integrity.check_tree(results) == ([good], [])


def test_stage_refuses_a_corrupted_input_and_writes_nothing(tmp_path):
    path = tmp_path / "demos.hdf5"
    robomimic_io.write_demos(path, [_demo(30), _demo(30)], env_args_for("lift"))
    _flip_byte(path, at=path.stat().st_size - 100)
    out = tmp_path / "saliency.h5"
    proc = subprocess.run([sys.executable, "-m", "tsd", "detect", str(path), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "demos.hdf5: content sha256" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
