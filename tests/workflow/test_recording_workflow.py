"""A recorded LeRobot dataset through the workflow (config `recordings`, rules/recordings.smk), with
real Snakemake runs: saliency, figures, convergence and its datasets as LeRobot datasets, cached by
the recording's content."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from helpers import (RECORDING_LENGTHS, SMOKE_CONFIG, SMOKE_DATASETS, computed, restored, run_snakemake,
                     write_synthetic_recording)
from tsd.__main__ import FIGURES as TSD_FIGURES
from tsdcore import lerobot_io
from tsdpipe.datasets.registry import SLICED_DATASETS

# The smoke config's datasets that a recording gets (expansion needs the simulator).
NAMES = [n for n in SMOKE_DATASETS if n in SLICED_DATASETS]


def _config(path) -> list[str]:
    return ["--configfile", str(SMOKE_CONFIG), "--config",
            f"recordings={{arm: {{path: {path}, position: 'observation.state:0:3'}}}}"]


@pytest.mark.slow
def test_a_recording_gets_saliency_figures_datasets_and_a_frame_table_cached_by_its_content(tmp_path):
    recording = write_synthetic_recording(tmp_path)
    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    cache.mkdir()

    def run():
        proc = run_snakemake(work, "-j2", "recordings", *_config(recording), cache_dir=cache)
        return proc.stdout + proc.stderr

    first = run()
    res, figures = "results/smoke/recorded/arm", "figures/smoke/recorded/arm"
    saliency = {f"{res}/saliency.h5", f"{res}/saliency.h5.sha256", f"{res}/saliency.json"}
    convergence = {f"{res}/convergence.json", f"{figures}/tsd_convergence.png", f"{figures}/tsd_convergence.pdf"}
    plots = {f"{figures}/tsd_{n}.{e}" for n in TSD_FIGURES for e in ("png", "pdf")}
    datasets = {f"{res}/datasets/{n}{e}" for n in NAMES for e in ("", ".json")}
    assert computed(first) == saliency | convergence | plots | datasets
    assert {p.name for p in (work / figures).glob("tsd_*.png")} == {
        f"tsd_{n}.png" for n in (*TSD_FIGURES, "convergence")}
    table = pd.read_csv(work / "results/smoke/tables/frames_recorded.csv").set_index("dataset")
    assert sorted(table.index) == sorted(NAMES) and set(table["task"]) == {"arm"}
    assert table.loc["B1", "frames"] == table.loc["B2", "frames"]
    for name in NAMES:
        rows = lerobot_io.read_episodes_table(work / res / "datasets" / name)
        assert sum(r["length"] for r in rows) == table.loc[name, "frames"]
        assert json.loads((work / res / "datasets" / f"{name}.json").read_text())["segments"] == len(rows)
    if "B3" in table.index:
        assert table.loc["B3", "frames"] == sum(RECORDING_LENGTHS)

    # without results, everything comes from the cache
    shutil.rmtree(work / "results")
    shutil.rmtree(work / "figures")
    second = run()
    back = restored(second)  # a dataset folder comes back as its subfolders' links
    assert computed(second) == set()
    assert all(p in back or any(r.startswith(f"{p}/") for r in back) for p in computed(first))
    episodes = lerobot_io.read_lerobot(work / res / "datasets" / "B2", ["observation.state"])
    assert len(episodes.names) == table.loc["B2", "segments"]

    # a changed recording (one value of its data file): recomputed, not restored
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = recording / "data/chunk-000/file-000.parquet"
    frame = pq.read_table(data)
    action = lerobot_io._column(frame, "action", data).copy()
    action[5, 0] += 1.0
    column = pa.FixedSizeListArray.from_arrays(pa.array(action.ravel()), action.shape[1])
    pq.write_table(frame.set_column(frame.column_names.index("action"), "action", column), data)
    third = run()
    assert saliency | datasets <= computed(third)
    b2 = lerobot_io.read_episodes_table(work / res / "datasets" / "B2")
    kept = [r for r in b2 if r["source_episode_index"] == 0 and r["source_from_frame"] <= 5 < r["source_to_frame"]]
    if kept:  # the changed frame is in B2: the new value is there
        new = lerobot_io.read_lerobot(work / res / "datasets" / "B2", ["action"])
        k = b2.index(kept[0])
        assert new.features["action"][k][5 - kept[0]["source_from_frame"], 0] == np.float32(action[5, 0])


def test_a_recording_that_is_not_a_lerobot_dataset_stops_the_run_naming_the_setting(tmp_path):
    (tmp_path / "empty").mkdir()
    proc = run_snakemake(tmp_path, "-n", "recordings", *_config(tmp_path / "empty"), check=False)
    assert proc.returncode != 0
    assert "recordings.arm.path" in proc.stdout + proc.stderr and "meta/info.json" in proc.stdout + proc.stderr
    proc = run_snakemake(tmp_path, "-n", "recordings", "--configfile", str(SMOKE_CONFIG), "--config",
                         f"recordings={{arm: {{path: {tmp_path}}}}}", check=False)
    assert proc.returncode != 0 and "position" in proc.stdout + proc.stderr
