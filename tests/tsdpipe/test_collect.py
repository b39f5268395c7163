"""`reports collect` makes one publishable record from the records of several runs."""

from __future__ import annotations

import json

import pytest

from tsdcore.cli_util import run_cli
from tsdpipe.reports import cli as reports_cli

EPISODES = 30
GLANCE = ("<!-- generated: glance (python -m tsdpipe.reports publish) -->\nold\n"
          "<!-- end generated: glance -->\n")
# successes per training seed: Can's B sets in one run, Square's in another
RUNS = {"default": {"can": {"B1": (20, 22, 19), "B2": (15, 14, 17), "B3": (27, 28, 26)}},
        "five_tasks": {"square": {"B1": (18, 20, 21), "B2": (21, 19, 22), "B3": (25, 24, 26)},
                       "can": {"B2": (3, 4, 5)}}}  # a Can B2 of another run, not taken
FRAMES = {"B1": 750, "B2": 750, "B3": 1000}
LAST_PHASE = {"can": ("placed", "lifted"), "square": ("inserted", "grasped")}


def _write_run(results, tasks: dict) -> None:
    """A results folder as the pipeline leaves it: per policy an evaluation record and its
    train.json, per dataset its frame-count row."""
    for task, datasets in tasks.items():
        done, failed = LAST_PHASE[task]
        for name, counts in datasets.items():
            row = {"task": task, "dataset": name, "demos": 10, "segments": 10, "frames": FRAMES[name],
                   "frames_read": FRAMES[name], "dropped_segments": 0, "starts_kept": 10}
            (results / task / "datasets").mkdir(parents=True, exist_ok=True)
            (results / task / "datasets" / f"{name}.json").write_text(json.dumps(row))
            for seed, k in enumerate(counts):
                per_episode = [{"episode": i, "success": i < k, "steps": 10, "phase": done if i < k else failed,
                                "failure": None if i < k else "lost"} for i in range(EPISODES)]
                record = {"task": task, "train_seed": seed, "eval_seed": 0, "episodes": EPISODES, "successes": k,
                          "success_rate": k / EPISODES, "per_episode": per_episode, "tags": {"dataset": name},
                          "wall_s": 600.0, "workers": 2}
                (results / task / "eval" / name).mkdir(parents=True, exist_ok=True)
                (results / task / "eval" / name / f"seed{seed}.json").write_text(json.dumps(record))
                policy = results / task / "policies" / name / f"seed{seed}"
                policy.mkdir(parents=True)
                (policy / "train.json").write_text(json.dumps({"wall_s": 1800.0, "torch_threads": 1,
                                                               "steps": 5000, "cpu": "AMD EPYC"}))


@pytest.fixture
def runs(tmp_path):
    for name, tasks in RUNS.items():
        _write_run(tmp_path / name, tasks)
    (tmp_path / "five_tasks" / "manifest.json").write_text(json.dumps({"code": {"commit": "1234567abc"}}))
    return tmp_path


def _collect(runs, out, *extra, sources=(("default", "can"), ("five_tasks", "square"))) -> int:
    argv = ["collect", "--out", str(out), *extra]
    for folder, task in sources:
        argv += ["--source", str(runs / folder), task, "B1", "B2", "B3"]
    return run_cli(reports_cli.main, argv)


def test_a_collected_record_holds_the_sources_tables_and_publishes(runs):
    record = runs / "runs" / "verdict"
    assert _collect(runs, record) == 0

    # the tables are those of the report verbs on the sources' own records
    evals = [str(runs / folder / task / "eval" / name / f"seed{s}.json") for folder, task in
             (("default", "can"), ("five_tasks", "square")) for name in ("B1", "B2", "B3") for s in range(3)]
    direct = runs / "direct.csv"
    assert reports_cli.main(["comparisons", *evals, "--csv", str(direct)]) == 0
    assert (record / "tables" / "comparisons.csv").read_text() == direct.read_text()
    success = (record / "tables" / "success.csv").read_text()
    assert "can,B2,1,0,30,14," in success and "square,B3,2,0,30,26," in success and "can,B2,0,0,30,3," not in success
    assert "| can    |  750 |  750 | 1000 |" in (record / "tables" / "frames.md").read_text()
    assert "square,B3,3,5000,1.5,1.0,2.5,AMD EPYC" in (record / "tables" / "cost.csv").read_text()
    assert {p.name for p in (record / "figures").glob("*.png")} >= {"comparisons.png", "failures.png"}
    assert "## square" in (record / "summary.md").read_text()

    manifest = json.loads((record / "manifest.json").read_text())
    assert [(s["task"], s["datasets"], s["code"]) for s in manifest["collected_from"]] == [
        ("can", ["B1", "B2", "B3"], None), ("square", ["B1", "B2", "B3"], {"commit": "1234567abc"})]
    assert "square/eval/B2/seed1.json" in manifest["artifacts"] and "tables/success.csv" in manifest["artifacts"]
    assert not list(record.parent.glob(".verdict.*"))  # no staging folder left

    readme = runs / "README.md"
    readme.write_text(GLANCE)
    assert run_cli(reports_cli.main, ["publish", str(readme), "--results", str(record), "--figures",
                                      str(record / "figures"), "--figure-dir", str(runs / "docs" / "figures")]) == 0
    text = readme.read_text()
    assert f"the records of can B1, B2, B3 in `{runs / 'default'}`; square B1, B2, B3 in `{runs / 'five_tasks'}`, " \
           "collected at commit" in text
    assert "| square | 65.6% [" in text and "**square**: In success, B2 − B3" in text


def test_a_dataset_taken_twice_or_an_incomplete_source_is_named_and_nothing_is_written(runs, capsys):
    out = runs / "record"
    assert _collect(runs, out, sources=(("default", "can"), ("five_tasks", "can"))) != 0
    assert "can B1 is taken from" in capsys.readouterr().err and not out.exists()

    (runs / "five_tasks" / "square" / "policies" / "B2" / "seed1" / "train.json").unlink()
    assert _collect(runs, out) != 0
    assert "square/eval/B2/seed1.json: its training summary" in capsys.readouterr().err and not out.exists()

    record = runs / "default" / "can" / "eval" / "B3" / "seed0.json"
    data = json.loads(record.read_text())
    record.write_text(json.dumps({**data, "tags": {"dataset": "B1"}}))
    assert _collect(runs, out, sources=(("default", "can"),)) != 0
    assert "can/eval/B3/seed0.json: the record of ('can', 'B1'), not of ('can', 'B3')" in capsys.readouterr().err

    assert run_cli(reports_cli.main, ["collect", "--out", str(out), "--source", str(runs / "default"), "can"]) != 0
    assert "give a results folder, a task and at least one dataset" in capsys.readouterr().err
    assert not out.exists()


def test_an_existing_record_is_kept_unless_replaced_and_a_failed_collect_leaves_it(runs, capsys):
    out = runs / "record"
    assert _collect(runs, out) == 0
    before = (out / "tables" / "success.csv").read_text()
    assert _collect(runs, out) != 0
    assert "already holds a record; pass --replace" in capsys.readouterr().err

    # a frame-count row that is not one fails the tables' step: the old record stays whole
    row = runs / "default" / "can" / "datasets" / "B1.json"
    row.write_text(json.dumps({"task": "can", "dataset": "B1"}))
    assert _collect(runs, out, "--replace") != 0
    assert "B1.json: not a frame-count row" in capsys.readouterr().err
    assert (out / "tables" / "success.csv").read_text() == before and not list(runs.glob(".record.*"))


def test_a_record_is_collected_again_from_its_own_sources_with_more(runs, capsys):
    record = runs / "record"
    assert _collect(runs, record, sources=(("default", "can"),)) == 0
    more = ["collect", "--out", str(record), "--replace", "--sources-of", str(record),
            "--source", str(runs / "five_tasks"), "square", "B1", "B2", "B3"]
    assert run_cli(reports_cli.main, more) == 0
    success = (record / "tables" / "success.csv").read_text()
    assert "can,B3,0,0,30,27," in success and "square,B3,0,0,30,25," in success
    assert [s["task"] for s in json.loads((record / "manifest.json").read_text())["collected_from"]] == ["can", "square"]

    assert run_cli(reports_cli.main, ["collect", "--out", str(runs / "x"), "--sources-of", str(runs / "default")]) != 0
    assert "not a collected record" in capsys.readouterr().err
    assert run_cli(reports_cli.main, ["collect", "--out", str(runs / "x")]) != 0
    assert "give --source RESULTS TASK DATASET... or --sources-of RECORD" in capsys.readouterr().err
