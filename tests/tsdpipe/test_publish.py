"""README.md's and docs/' result blocks are written from a results folder by `reports publish`."""

from __future__ import annotations

import json

import pytest

from tsdcore.cli_util import run_cli
from tsdpipe.reports import cli as reports_cli

EPISODES = 40
GLANCE = ("<!-- generated: glance (python -m tsdpipe.reports publish) -->\nold table\n"
          "<!-- end generated: glance -->\n")
DETAILS = ("<!-- generated: details (python -m tsdpipe.reports publish) -->\n\n"
           "<!-- end generated: details -->\n")


def _write_eval(path, dataset: str, seed: int, successes: int) -> str:
    """A Can evaluation: the first ``successes`` episodes placed, the rest lost after lifting."""
    per_episode = [{"episode": i, "success": i < successes, "steps": 10,
                    "phase": "placed" if i < successes else "lifted", "failure": None if i < successes else "lost"}
                   for i in range(EPISODES)]
    path.write_text(json.dumps({"task": "can", "train_seed": seed, "eval_seed": 0, "episodes": EPISODES,
                                "successes": successes, "success_rate": successes / EPISODES,
                                "per_episode": per_episode, "tags": {"dataset": dataset}}))
    return str(path)


@pytest.fixture
def run(tmp_path):
    """A results and a figures folder as the pipeline's report rules write them: B3 succeeds in
    36-38 of 40 episodes per seed, B2 and B1 in 18-21."""
    evals = tmp_path / "evals"
    evals.mkdir()
    paths = [_write_eval(evals / f"{name}_{seed}.json", name, seed, k)
             for name, counts in {"B1": (20, 18, 21), "B2": (19, 21, 20), "B3": (36, 38, 37)}.items()
             for seed, k in enumerate(counts)]
    tables, figures = tmp_path / "results" / "tables", tmp_path / "figures"
    tables.mkdir(parents=True)
    figures.mkdir()
    (tables / "frames.csv").write_text("task,dataset,frames\ncan,B1,750\ncan,B2,750\ncan,B3,1000\n")
    (tmp_path / "results" / "manifest.json").write_text(json.dumps({"code": {"commit": "abcdef0123", "dirty": False}}))
    for argv in (["success", *paths, "--csv", str(tables / "success.csv")],
                 ["comparisons", *paths, "--csv", str(tables / "comparisons.csv")],
                 ["failures", *paths, "--csv", str(tables / "failures.csv"),
                  "--comparisons-csv", str(tables / "failure_comparisons.csv")],
                 ["figures", "--frames", str(tables / "frames.csv"), "--success", str(tables / "success.csv"),
                  "--comparisons", str(tables / "comparisons.csv"), "--failures", str(tables / "failures.csv"),
                  *[arg for stem in ("success_vs_frames", "ablations", "expansion", "forest", "failure_bars")
                    for arg in (f"--{stem.replace('_', '-')}", str(figures / {"forest": "comparisons",
                                                                              "failure_bars": "failures"}.get(stem, stem)))]]):
        assert reports_cli.main(argv) == 0
    return tmp_path


def _publish(run, *documents) -> int:
    return run_cli(reports_cli.main, ["publish", *map(str, documents), "--results", str(run / "results"),
                                      "--figures", str(run / "figures"), "--figure-dir", str(run / "docs" / "figures")])


def test_the_blocks_are_filled_from_the_tables_with_the_verdict_and_figures(run):
    readme, results_page = run / "README.md", run / "docs" / "results.md"
    readme.write_text("# title\n\n" + GLANCE + "\nafter\n")
    results_page.parent.mkdir()
    results_page.write_text("# Results\n\n" + DETAILS)
    assert _publish(run, readme, results_page) == 0

    text = readme.read_text()
    assert "old table" not in text and text.startswith("# title\n\n") and text.endswith("\nafter\n")
    assert "| task | B1 | B2 | B3 |" in text
    assert "| can | 49.2% [" in text and ", 3 seeds | 92.5% [" in text  # 59/120 and 111/120
    assert "results of commit abcdef0" in text and "evaluation seed 0, 40 episodes per policy" in text
    assert "**can**: In success, B2 − B3 -42.5 pp [" in text and "], resolved; B2 − B1 +0.8 pp [" in text
    assert "], not resolved: the TSD-condensed set is not shown better than the random set of the same size " \
           "and is below the full set" in text
    # every failure lost the can after lifting it (3 of Can's 6 phases): progress halves the differences
    assert "In progress through the phases, B2 − B3 -21." in text and "; B2 − B1 +0.4 pp [" in text
    assert "![paired differences of success and progress](docs/figures/comparisons.png)" in text
    # the claim's two differences in both measures, our frames beside the paper's
    row = next(line for line in text.splitlines() if line.startswith("| can | -42.5 ["))
    assert row.count("*") == 2 and "| 750 / 1000 | 13321 / 23207, 92.0% / 93.7% |" in row  # B2 − B3 resolved twice

    details = results_page.read_text()
    assert "#### can" in details and "| frames | 750 | 750 | 1000 |" in details
    assert "B2 − B3: success -42.5 pp" in details and "; progress -21." in details and "Failures (furthest phase reached" in details
    assert "![how episodes failed](figures/failures.png)" in details
    assert (run / "docs" / "figures" / "comparisons.png").read_bytes() == (run / "figures" / "comparisons.png").read_bytes()

    # a second publish from the same results changes nothing
    before = readme.read_text(), results_page.read_text()
    assert _publish(run, readme, results_page) == 0
    assert (readme.read_text(), results_page.read_text()) == before


def test_the_details_give_the_core_hours_per_task_where_the_run_has_a_cost_table(run):
    results_page = run / "docs" / "results.md"
    results_page.parent.mkdir()
    results_page.write_text(DETAILS)
    assert _publish(run, results_page) == 0
    assert "#### Cost" not in results_page.read_text()  # a run recorded before the cost table

    (run / "results" / "tables" / "cost.csv").write_text(
        "task,dataset,policies,train_steps,training_core_h,evaluation_core_h,core_h,cpus\n"
        "can,B2,3,10000,0.9,0.3,1.2,AMD EPYC\ncan,B3,3,10000,1.0,0.1,1.1,AMD EPYC\n")
    assert _publish(run, results_page) == 0
    details = results_page.read_text()
    assert "#### Cost" in details and "| can | 6 | 1.9 | 0.4 | 2.3 |" in details
    assert details.index("#### Cost") < details.index("![how episodes failed]")


def test_a_document_without_a_block_stops_before_anything_is_written(run, capsys):
    good, plain = run / "good.md", run / "plain.md"
    good.write_text(GLANCE)
    plain.write_text("# no markers here\n")
    assert _publish(run, good, plain) != 0
    err = capsys.readouterr().err
    assert "plain.md: no '<!-- generated: NAME" in err and "glance, details" in err
    assert good.read_text() == GLANCE and not (run / "docs").exists()


def test_an_unknown_block_name_is_named(run, capsys):
    doc = run / "doc.md"
    doc.write_text(GLANCE.replace("glance", "glimpse"))
    assert _publish(run, doc) != 0
    assert "unknown generated block(s) ['glimpse']" in capsys.readouterr().err


@pytest.mark.parametrize("full, rand, expected", [
    ((-0.26, -0.55, 0.0, False), (-0.29, -0.57, -0.06, True), "worse than the random set of the same size"),
    ((-0.08, -0.20, 0.01, False), (-0.07, -0.19, 0.01, False), "not shown better than the random set of the same "
                                                               "size: the claim's"),
    ((-0.10, -0.18, -0.02, True), (0.15, 0.05, 0.25, True), "beats the random one but is below the full set"),
    ((-0.02, -0.10, 0.06, False), (0.15, 0.05, 0.25, True), "not resolved from the full set: the claim holds"),
])
def test_the_verdict_counts_only_resolved_differences(full, rand, expected):
    import pandas as pd

    from tsdpipe.reports.publish import verdict

    rows = [{"task": "can", "dataset_a": "B2", "dataset_b": b, "metric": "success", "diff": d, "ci_low": lo,
             "ci_high": hi, "resolved": r} for b, (d, lo, hi, r) in (("B3", full), ("B1", rand))]
    text = verdict("can", pd.DataFrame(rows))
    assert expected in text and "level" not in text and "progress" not in text
    # the same differences in progress add a second sentence of the same form
    both = pd.DataFrame(rows + [{**row, "metric": "progress"} for row in rows])
    text = verdict("can", both)
    assert text.count(expected) == 2 and ". In progress through the phases, B2 − B3" in text


def test_no_verdict_without_success_rows_of_both_comparisons():
    import pandas as pd

    from tsdpipe.reports.publish import verdict

    rows = pd.DataFrame([{"task": "can", "dataset_a": "B2", "dataset_b": "B3", "metric": "success", "diff": 0.0,
                          "ci_low": -0.1, "ci_high": 0.1, "resolved": False}])
    assert "no verdict" in verdict("can", rows)


def test_a_record_archived_from_a_run_republishes_the_same_documents(run, capsys):
    results = run / "results"
    (results / "can" / "eval" / "B3").mkdir(parents=True)
    for path in sorted((run / "evals").glob("B3_*.json")):  # the run's own layout of evaluation records
        (results / "can" / "eval" / "B3" / f"seed{path.stem[-1]}.json").write_bytes(path.read_bytes())
    readme = run / "README.md"
    readme.write_text(GLANCE)
    assert _publish(run, readme) == 0
    from_run = readme.read_text()

    record = run / "runs" / "default"
    archive = ["archive", "--results", str(results), "--figures", str(run / "figures"), "--out", str(record)]
    assert run_cli(reports_cli.main, archive) == 0
    assert (record / "can" / "eval" / "B3" / "seed2.json").is_file()
    assert (record / "figures" / "comparisons.png").is_file() and (record / "manifest.json").is_file()
    readme.write_text(GLANCE)
    assert run_cli(reports_cli.main, ["publish", str(readme), "--results", str(record), "--figures",
                                      str(record / "figures"), "--figure-dir", str(run / "docs" / "figures")]) == 0
    assert readme.read_text() == from_run
    # the record's evaluation records rebuild its tables
    rebuilt = run / "rebuilt.csv"
    assert reports_cli.main(["success", *map(str, sorted(record.glob("*/eval/*/seed*.json"))), "--csv",
                             str(rebuilt)]) == 0
    assert len(rebuilt.read_text().splitlines()) == 1 + 3
    # an existing record is kept unless replaced
    assert run_cli(reports_cli.main, archive) != 0
    assert "already holds a record; pass --replace" in capsys.readouterr().err
    assert run_cli(reports_cli.main, [*archive, "--replace"]) == 0
    (results / "manifest.json").unlink()
    assert run_cli(reports_cli.main, [*archive[:-1], str(run / "other")]) != 0
    assert "missing" in capsys.readouterr().err and not (run / "other").exists()


def test_the_committed_documents_hold_what_publish_writes_from_the_committed_record(tmp_path):
    """README.md's and docs/results.md's generated blocks, and the figures they show, are those
    `reports publish` writes from runs/verdict: nothing in them was typed or left stale."""
    from pathlib import Path

    from tsdpipe.reports.publish import FIGURES

    repo = Path(__file__).resolve().parents[2]
    record = repo / "runs" / "verdict"
    copies = {name: tmp_path / name for name in ("README.md", "docs/results.md")}
    for name, copy in copies.items():
        copy.parent.mkdir(parents=True, exist_ok=True)
        copy.write_text((repo / name).read_text())
    assert run_cli(reports_cli.main, ["publish", *map(str, copies.values()), "--results", str(record),
                                      "--figures", str(record / "figures"),
                                      "--figure-dir", str(tmp_path / "docs" / "figures")]) == 0
    for name, copy in copies.items():
        assert copy.read_text() == (repo / name).read_text(), f"{name}: rerun reports publish (runs/verdict)"
    for figure in FIGURES.values():
        assert (repo / "docs" / "figures" / figure).read_bytes() == (record / "figures" / figure).read_bytes()
