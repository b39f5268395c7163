"""What a run's policies cost, read from its training and evaluation records."""

from __future__ import annotations

import json

import pytest

from tsdcore.cli_util import run_cli
from tsdpipe.reports import cli as reports_cli
from tsdpipe.reports.cost import cost_markdown, cost_table, task_totals


def _write_training(results, task, dataset, seed, wall_s, threads=1, steps=1000, cpu="AMD EPYC"):
    path = results / task / "policies" / dataset / f"seed{seed}" / "train.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"wall_s": wall_s, "torch_threads": threads, "steps": steps, "cpu": cpu,
                                "loss_curve": [1.0, 0.5]}))
    return path


def _write_evaluation(results, task, dataset, seed, wall_s, workers=2):
    path = results / task / "eval" / dataset / f"seed{seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"task": task, "train_seed": seed, "eval_seed": 0, "episodes": 2, "successes": 1,
                                "success_rate": 0.5, "per_episode": [], "tags": {"dataset": dataset},
                                "wall_s": wall_s, "workers": workers}))
    return path


@pytest.fixture
def records(tmp_path):
    """Can's B3 (two seeds, one trained on another CPU kind) and B2 (one seed), Lift's B3."""
    results = tmp_path / "results"
    trainings = [_write_training(results, "can", "B3", 0, 3600), _write_training(results, "can", "B3", 1, 1800,
                                                                                    cpu="Intel Xeon"),
                 _write_training(results, "can", "B2", 0, 900, threads=2, steps=500),
                 _write_training(results, "lift", "B3", 0, 360, steps=1500)]
    evaluations = [_write_evaluation(results, "can", "B3", 0, 600), _write_evaluation(results, "can", "B3", 1, 300),
                   _write_evaluation(results, "can", "B2", 0, 900, workers=1),
                   _write_evaluation(results, "lift", "B3", 0, 180)]
    return trainings, evaluations


def test_core_hours_are_wall_time_times_threads_and_workers_per_dataset(records):
    table = cost_table(*records).set_index(["task", "dataset"])
    assert list(table.index) == [("can", "B2"), ("can", "B3"), ("lift", "B3")]  # paper order within a task
    b3 = table.loc[("can", "B3")]
    assert b3.policies == 2 and b3.train_steps == "1000" and b3.cpus == "AMD EPYC;Intel Xeon"
    assert b3.training_core_h == pytest.approx(1.5) and b3.evaluation_core_h == pytest.approx((600 + 300) * 2 / 3600)
    b2 = table.loc[("can", "B2")]
    assert b2.training_core_h == pytest.approx(0.5) and b2.evaluation_core_h == pytest.approx(0.25)
    assert b2.core_h == pytest.approx(0.75)

    totals = task_totals(cost_table(*records)).set_index("task")
    assert totals.loc["can", "policies"] == 3 and totals.loc["can", "core_h"] == pytest.approx((1.5 + 0.5) + 0.75)
    assert "| lift | 1 | 0.1 | 0.1 | 0.2 |" in cost_markdown(cost_table(*records))


def test_the_cli_writes_the_table(records, tmp_path):
    trainings, evaluations = records
    out = tmp_path / "tables" / "cost.csv"
    assert run_cli(reports_cli.main, ["cost", "--trainings", *map(str, trainings),
                                      "--evaluations", *map(str, evaluations), "--csv", str(out)]) == 0
    assert out.read_text().splitlines()[0] == ("task,dataset,policies,train_steps,training_core_h,"
                                               "evaluation_core_h,core_h,cpus")


def test_a_record_out_of_place_or_without_its_timings_is_named(records, tmp_path, capsys):
    trainings, evaluations = records
    stray = tmp_path / "train.json"
    stray.write_text(trainings[0].read_text())
    with pytest.raises(ValueError, match="train.json: not a training record at <task>/policies/<dataset>/seed<s>"):
        cost_table([stray], evaluations)
    trainings[0].write_text(json.dumps({"steps": 10}))
    with pytest.raises(ValueError, match="can/policies/B3/seed0/train.json: not a training summary "
                                         "\\(missing wall_s, torch_threads, cpu\\)"):
        cost_table(trainings, evaluations)
