"""`python -m tsd detect|plot` on real Robomimic-layout files; the saliency file feeds datasets."""

from __future__ import annotations

import numpy as np
import pytest

import tsd
from tsd.__main__ import main as tsd_main
from tsdcore.saliency_file import read_arm, read_masks
from tsd.synthetic import make_demos
from tsdcore import robomimic_io
from tsdpipe.datasets import build as datasets
from tsdpipe.demos import download
from tsdcore.cli_util import run_cli


def write_planted_file(path, arms: int = 1, n_demos: int = 12, seed: int = 0):
    """A demo file whose robot*_eef_pos are planted trajectories (arm k shifted by k metres)."""
    planted = make_demos(n_demos=n_demos, seed=seed)
    demos = []
    for pos, quat in zip(planted.positions, planted.orientations):
        obs = {}
        for arm in range(arms):
            obs[f"robot{arm}_eef_pos"] = pos + np.array([0.0, float(arm), 0.0])
            obs[f"robot{arm}_eef_quat"] = quat
        t = len(pos)
        demos.append(robomimic_io.Demo(
            actions=np.zeros((t, 7 * arms)), states=np.zeros((t, 4)), obs=obs,
            next_obs={k: np.vstack([v[1:], v[-1:]]) for k, v in obs.items()},
            rewards=np.zeros(t), dones=np.r_[np.zeros(t - 1), 1]))
    env_name = "TwoArmTransport" if arms == 2 else "Lift"
    robomimic_io.write_demos(path, demos, {"env_name": env_name, "env_kwargs": {"control_freq": 20}})
    return planted


def test_detect_writes_the_library_result_and_plots(tmp_path):
    demo_file = tmp_path / "demos.hdf5"
    planted = write_planted_file(demo_file)
    out = tmp_path / "saliency.h5"
    assert tsd_main(["detect", str(demo_file), "--out", str(out)]) == 0
    names, precise, agile, attrs = read_masks(out)
    expected = tsd.detect(planted.positions, hz=20.0)
    assert names == robomimic_io.list_demos(demo_file)
    assert all(np.array_equal(a, b) for a, b in zip(precise, expected.precise))
    assert all(np.array_equal(a, b) for a, b in zip(agile, expected.agile))
    assert attrs["source_sha256"] == download.sha256_of(demo_file) and float(attrs["hz"]) == 20.0
    arm = read_arm(out, "robot0")
    np.testing.assert_allclose(arm["curves"]["entropy_weighted"], expected.entropy_weighted)

    prefix = tmp_path / "fig" / "lift_"
    assert tsd_main(["plot", str(out), "--demos", str(demo_file), "--prefix", str(prefix)]) == 0
    for name in ("trajectories", "entropy", "centripetal"):
        assert (tmp_path / "fig" / f"lift_{name}.png").stat().st_size > 10_000
        assert (tmp_path / "fig" / f"lift_{name}.pdf").read_bytes()[:5] == b"%PDF-"


def test_convergence_curves_and_figure(tmp_path):
    import json

    demo_file = tmp_path / "demos.hdf5"
    write_planted_file(demo_file, n_demos=8)
    out = tmp_path / "convergence.json"
    assert tsd_main(["convergence", str(demo_file), "--out", str(out), "--figure", str(tmp_path / "conv")]) == 0
    curves = json.loads(out.read_text())["arms"]["robot0"]
    assert curves["n"] == list(range(1, 9)) and curves["delta_m"][0] is None
    assert all(v >= 0 for v in curves["delta_m"][1:]) and curves["delta_h"][-1] >= 0
    assert (tmp_path / "conv.png").stat().st_size > 10_000 and (tmp_path / "conv.pdf").exists()


def test_two_arms_are_detected_per_arm_and_combined_with_or(tmp_path):
    demo_file = tmp_path / "transport.hdf5"
    write_planted_file(demo_file, arms=2, n_demos=10)
    out = tmp_path / "saliency.h5"
    tsd_main(["detect", str(demo_file), "--out", str(out)])
    names, precise, agile, attrs = read_masks(out)
    arm0, arm1 = read_arm(out, "robot0"), read_arm(out, "robot1")
    for i, name in enumerate(names):
        expected_p = arm0["demos"][name]["precise"].astype(bool) | arm1["demos"][name]["precise"].astype(bool)
        expected_a = arm0["demos"][name]["agile"].astype(bool) | arm1["demos"][name]["agile"].astype(bool)
        assert np.array_equal(precise[i], expected_p) and np.array_equal(agile[i], expected_a)
    assert attrs["arms"] == '["robot0", "robot1"]'


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    demo_file = tmp_path / "demos.hdf5"
    write_planted_file(demo_file, n_demos=4)
    no_pos = tmp_path / "no_pos.hdf5"
    demos = [d for _, d in robomimic_io.iter_demos(demo_file)]
    for d in demos:
        d.obs = {"object": d.obs["robot0_eef_quat"]}
        d.next_obs = dict(d.obs)
    robomimic_io.write_demos(no_pos, demos, {"env_name": "Lift"})
    assert run_cli(tsd_main, ["detect", str(no_pos), "--out", str(tmp_path / "s.h5")]) == 2
    err = capsys.readouterr().err
    assert "no_pos.hdf5" in err and "robot0_eef_pos" in err and "Traceback" not in err
    assert not (tmp_path / "s.h5").exists()
    assert run_cli(tsd_main, ["detect", str(demo_file), "--out", str(tmp_path / "s.h5"), "--set", "knn=3"]) == 2
    assert "unknown TSD parameter(s) ['knn']" in capsys.readouterr().err


def test_datasets_refuse_masks_of_another_demo_file(tmp_path):
    a, b = tmp_path / "a.hdf5", tmp_path / "b.hdf5"
    write_planted_file(a, n_demos=6, seed=0)
    write_planted_file(b, n_demos=6, seed=1)
    tsd_main(["detect", str(a), "--out", str(tmp_path / "a_sal.h5")])
    with pytest.raises(ValueError, match="computed from a different demo file"):
        datasets.build(b, tmp_path / "a_sal.h5", "B2", tmp_path / "B2.hdf5", datasets.BuildParams())
    assert not (tmp_path / "B2.hdf5").exists()
