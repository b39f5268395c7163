"""Files from elsewhere cannot make a reader open other files: HDF5 links and MJCF asset paths.

Demo files with external links, external storage or virtual datasets are covered stage by stage
in ``test_bad_input.py``; this file covers saliency files and the scene XML (``model_file``)
that replays and expansion load into MuJoCo.
"""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from tsdcore.saliency_file import FORMAT, read_arm, read_masks
from tsdcore import integrity, sim


def test_hdf5_external_storage_really_reads_another_file(tmp_path):
    """Control: without the check, HDF5 hands over another file's bytes as array data."""
    secret = tmp_path / "id_rsa"
    secret.write_bytes(b"PRIVATE KEY 0123456789")
    path = tmp_path / "demo.hdf5"
    with h5py.File(path, "w") as f:
        f.create_dataset("data/demo_0/actions", shape=(22,), dtype="u1", external=[(str(secret), 0, 22)])
    with h5py.File(path, "r") as f:
        assert bytes(f["data/demo_0/actions"][()]) == secret.read_bytes()
        with pytest.raises(integrity.ExternalReferenceError, match="demo.hdf5: data/demo_0/actions .*id_rsa"):
            integrity.check_self_contained(f, path)


def test_saliency_file_linking_elsewhere_is_refused(tmp_path):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["demos/demo_0/precise"] = np.zeros(3, np.uint8)
    path = tmp_path / "saliency.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = FORMAT
        f["demos"] = h5py.ExternalLink(str(other), "/demos")
        f["arms/robot0"] = h5py.ExternalLink(str(other), "/demos")
    for read in (read_masks, lambda p: read_arm(p, "robot0")):
        with pytest.raises(ValueError, match="saliency.h5: .* is an external link to .*other.h5"):
            read(path)


@pytest.fixture(scope="module")
def lift_scene():
    """A real Lift environment, its scene XML and initial state."""
    env = sim.make_env(sim.env_args_for("lift"), seed=0)
    env.reset()
    yield env, sim.model_xml(env), sim.sim_state(env)
    env.close()


def _with_first(xml: str, tag: str, attribute: str, value: str) -> str:
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    next(root.iter(tag)).set(attribute, value)
    return ET.tostring(root, encoding="unicode")


def test_recorded_scene_passes_and_outside_paths_are_refused(lift_scene, tmp_path):
    env, xml, state = lift_scene
    sim.check_scene_files(env.edit_model_xml(xml))  # every robosuite scene passes
    obs = sim.restore(env, xml, state)
    assert "object" in obs

    secret = tmp_path / "secret.stl"
    secret.write_bytes(b"solid x\nendsolid x\n")
    outside = {
        "absolute mesh": _with_first(xml, "mesh", "file", str(secret)),
        "escaping robosuite": _with_first(xml, "texture", "file", "/old/robosuite/../../../../../../etc/passwd"),
        "relative with meshdir": _with_first(_with_first(xml, "compiler", "meshdir", str(tmp_path)),
                                             "mesh", "file", "secret.stl"),
        "relative to cwd": _with_first(xml, "mesh", "file", os.path.relpath(secret)),
    }
    for name, crafted in outside.items():
        with pytest.raises(ValueError, match="model_file: <(mesh|texture) file=.*outside robosuite's package"):
            sim.check_scene_files(env.edit_model_xml(crafted))
    include = xml.replace("<asset>", f'<include file="{tmp_path / "more.xml"}"/><asset>', 1)
    with pytest.raises(ValueError, match="<include file="):
        sim.check_scene_files(env.edit_model_xml(include))
    # The check sits in the one path that loads recorded scenes (replay, expansion, the expert).
    with pytest.raises(ValueError, match="secret.stl.*outside robosuite"):
        sim.restore(env, outside["absolute mesh"], state)
