"""Result tables for README.md and docs/, written from a results folder, never typed.

``python -m tsdpipe.reports publish --results results --figures figures README.md docs/results.md``
replaces, in each file given, the text between a pair of markers

    <!-- generated: NAME (python -m tsdpipe.reports publish) -->
    ...
    <!-- end generated: NAME -->

with the block NAME made from the run's tables, and copies the figures the blocks show into
``docs/figures/``. Blocks:

``glance``
    per task, the pooled success of every trained dataset with its interval, one sentence on the
    paper's question (condensed B2 against full B3 and random B1) and a table of those two
    differences in success and in progress, with the frames of B2 and B3 beside the paper's
    (:data:`PAPER_RESULTS`), plus the forest plot.
``details``
    everything ``summary.md`` says (frames, success, every comparison, how episodes failed), the
    core-hours per task (``tables/cost.csv``, where the run has one), and the failure-class figure.

A file without any marker is an error (nothing is written), so a renamed heading cannot
silently stop the tables from being updated. Each block names the commit and config that made
the results (from ``manifest.json``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pandas as pd
import yaml

from tsdpipe.datasets.registry import DATASETS
from tsdpipe.reports.comparisons import difference_text, pp, read_comparisons
from tsdpipe.reports.cost import cost_markdown
from tsdpipe.reports.tables import pooled_success, read_failure_table, summary_markdown

BLOCKS = ("glance", "details")
# The paper's reported frames and success of B2 and B3, per task (where it reports them).
PAPER_RESULTS = yaml.safe_load((Path(__file__).with_name("paper_results.yaml")).read_text())
FIGURES = {"glance": "comparisons.png", "details": "failures.png"}
COST_NOTE = ("Core-hours held by the policies' jobs when they were computed (training wall time x threads, "
             "evaluation wall time x workers; demonstrations, TSD and datasets not included; `tables/cost.csv` "
             "per dataset, with the CPU kinds the trainings ran on):")
MARKER = re.compile(r"(<!-- generated: (?P<name>\w+) \(python -m tsdpipe\.reports publish\) -->\n)"
                    r"(?P<body>.*?)"
                    r"(<!-- end generated: (?P=name) -->)", re.S)


def _difference(row, a: str, b: str) -> str:
    """``B2 − B3 −17.3 pp [−28.2, −6.8], resolved`` from the comparisons.csv row of ``a - b``."""
    return f"{a} − {b} {difference_text(row)}"


def _claim(full, rand) -> str:
    """What the rows of B2 − B3 (``full``) and B2 − B1 (``rand``) of one measure say of the
    paper's claim; only resolved differences count."""
    below_full = bool(full.resolved and full["diff"] < 0)
    if rand.resolved and rand["diff"] < 0:
        return ("the TSD-condensed set is worse than the random set of the same size: the paper's "
                "claim (condensed ≈ full > random) is not reproduced")
    if not (rand.resolved and rand["diff"] > 0):
        return ("the TSD-condensed set is not shown better than the random set of the same size"
                + (" and is below the full set" if below_full else "")
                + ": the claim's \"better than random\" is not reproduced")
    if below_full:
        return ("the TSD-condensed set beats the random one but is below the full set: half the "
                "claim holds")
    return ("the TSD-condensed set beats the random one and is not resolved from the full set: the "
            "claim holds at this resolution")


def verdict(task: str, comparisons: pd.DataFrame) -> str:
    """One sentence on the paper's claim (condensed B2 ≈ full B3 > random B1) for ``task``, in
    success, then in progress through the phases where the table has it.

    Only resolved differences (intervals that exclude 0) count as evidence either way; an interval
    containing 0 is reported as not resolved, never as "level".
    """
    of_task = comparisons[comparisons["task"] == task]
    parts = []
    for measure, words in (("success", "In success"), ("progress", "In progress through the phases")):
        rows = of_task[of_task["metric"] == measure].set_index(["dataset_a", "dataset_b"])
        if ("B2", "B3") not in rows.index or ("B2", "B1") not in rows.index:
            continue
        full, rand = rows.loc[("B2", "B3")], rows.loc[("B2", "B1")]
        parts.append(f"{words}, {_difference(full, 'B2', 'B3')}; {_difference(rand, 'B2', 'B1')}: "
                     f"{_claim(full, rand)}.")
    if not parts or not parts[0].startswith("In success"):
        return f"**{task}**: B1, B2 and B3 were not all trained; no verdict."
    return f"**{task}**: " + " ".join(parts)


def glance_table(success: pd.DataFrame) -> list[str]:
    """Markdown rows: task x dataset, pooled success % [95% interval] and seeds."""
    pooled = pooled_success(success)
    names = [n for n in DATASETS if n in set(pooled["dataset"])]
    lines = ["| task | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for task, group in pooled.groupby("task", sort=True):
        cells = group.set_index("dataset")
        row = []
        for name in names:
            if name not in cells.index:
                row.append("–")
                continue
            r = cells.loc[name]
            seeds = f", {int(r.seeds)} seeds" if r.seeds > 1 else ""
            row.append(f"{100 * r.success_rate:.1f}% [{100 * r.ci_low:.0f}, {100 * r.ci_high:.0f}]{seeds}")
        lines.append(f"| {task} | " + " | ".join(row) + " |")
    return lines


def claim_table(comparisons: pd.DataFrame, frames: pd.DataFrame) -> list[str]:
    """Markdown rows: per task with B1, B2 and B3 compared, B2 − B3 and B2 − B1 in success and in
    progress (pp, 95% interval, * where resolved), and the frames of B2 and B3, ours and the paper's."""
    def cell(rows, a, b, metric):
        hit = rows[(rows["dataset_a"] == a) & (rows["dataset_b"] == b) & (rows["metric"] == metric)]
        if hit.empty:
            return "–"
        r = hit.iloc[0]
        return f"{pp(r['diff'])} [{pp(r.ci_low)}, {pp(r.ci_high)}]" + ("*" if r.resolved else "")

    lines = ["| task | B2 − B3 success | B2 − B3 progress | B2 − B1 success | B2 − B1 progress | frames B2 / B3 "
             "| paper: frames B2 / B3, success B2 / B3 |", "|---|---|---|---|---|---|---|"]
    for task in sorted(comparisons["task"].unique()):
        rows = comparisons[comparisons["task"] == task]
        counts = frames[frames["task"] == task].set_index("dataset")["frames"]
        ours = " / ".join(str(int(counts[n])) if n in counts.index else "–" for n in ("B2", "B3"))
        paper = PAPER_RESULTS.get(task)
        theirs = (f"{paper['B2']['frames']} / {paper['B3']['frames']}, {paper['B2']['success']:.1f}% / "
                  f"{paper['B3']['success']:.1f}%" if paper else "not reported per dataset")
        cells = [cell(rows, a, b, m) for a, b in (("B2", "B3"), ("B2", "B1")) for m in ("success", "progress")]
        if cells[0] == "–" and cells[2] == "–":
            continue
        lines.append(f"| {task} | " + " | ".join(cells) + f" | {ours} | {theirs} |")
    return lines + ["", "*Differences in percentage points with 95% paired intervals; * resolved (the interval "
                        "excludes 0).*"]


def _source_text(source: dict) -> str:
    """``can B1, B2, B3 in `results` `` for one entry of a collected record's ``collected_from``."""
    return f"{source['task']} {', '.join(source['datasets'])} in `{source['results']}`"


def provenance(manifest: dict | None, success: pd.DataFrame) -> str:
    seeds = ", ".join(str(s) for s in sorted(success["eval_seed"].unique()))
    episodes = ", ".join(str(e) for e in sorted(success["episodes"].unique()))
    where = "results of an unrecorded commit"
    if manifest is not None and manifest.get("code", {}).get("commit"):
        code = manifest["code"]
        commit = f"commit {code['commit'][:7]}" + (" (with local changes)" if code.get("dirty") else "")
        sources = manifest.get("collected_from")
        where = (f"the records of {'; '.join(_source_text(s) for s in sources)}, collected at {commit}"
                 if sources else f"results of {commit}")
    return (f"*Generated from {where}; evaluation seed {seeds}, {episodes} episodes per policy; success pooled "
            "over training seeds with its 95% Wilson interval.*")


def read_run(results: Path) -> dict:
    """The tables a run's blocks are made of, from ``results/tables`` and ``results/manifest.json``."""
    tables = results / "tables"
    manifest_path = results / "manifest.json"
    return {"frames": pd.read_csv(tables / "frames.csv"), "success": pd.read_csv(tables / "success.csv"),
            "comparisons": read_comparisons(tables / "comparisons.csv"),
            "failures": read_failure_table(tables / "failures.csv"),
            "failure_comparisons": pd.read_csv(tables / "failure_comparisons.csv"),
            # runs recorded before the cost table was made have none
            "cost": pd.read_csv(tables / "cost.csv") if (tables / "cost.csv").exists() else None,
            "manifest": json.loads(manifest_path.read_text()) if manifest_path.exists() else None}


def blocks(run: dict, figure_link: str) -> dict[str, str]:
    """The Markdown of every block from a run's tables (:func:`read_run`); figures linked from
    ``figure_link``."""
    success, comparisons = run["success"], run["comparisons"]
    note = provenance(run["manifest"], success)
    glance = [note, "", *glance_table(success), ""]
    glance += [f"- {verdict(task, comparisons)}" for task in sorted(success["task"].unique())]
    glance += ["", *claim_table(comparisons, run["frames"])]
    glance += ["", f"![paired differences of success and progress]({figure_link}/{FIGURES['glance']})"]
    summary = summary_markdown(run["frames"], success, comparisons, run["failures"], run["failure_comparisons"])
    summary = re.sub(r"^# Summary\n\n", "", summary).replace("\n## ", "\n#### ")
    details = [note, "", summary.strip(), ""]
    if run.get("cost") is not None:
        details += ["#### Cost", "", COST_NOTE, "", cost_markdown(run["cost"])]
    details += [f"![how episodes failed]({figure_link}/{FIGURES['details']})"]
    return {"glance": "\n".join(glance) + "\n", "details": "\n".join(details) + "\n"}


def fill(text: str, made: dict[str, str], where: str) -> str:
    """``text`` with every marked block replaced; ValueError naming ``where`` if none is marked
    or a marker names an unknown block."""
    found = [m["name"] for m in MARKER.finditer(text)]
    if not found:
        raise ValueError(f"{where}: no '<!-- generated: NAME (python -m tsdpipe.reports publish) -->' "
                         f"block (NAME one of {', '.join(BLOCKS)})")
    unknown = sorted(set(found) - set(made))
    if unknown:
        raise ValueError(f"{where}: unknown generated block(s) {unknown}; known: {', '.join(BLOCKS)}")
    return MARKER.sub(lambda m: m.group(1) + made[m["name"]] + m.group(4), text)


def publish(results: Path, figures: Path, documents: list[Path], figure_dir: Path) -> None:
    """Fill the marked blocks of ``documents`` and copy the figures they show into ``figure_dir``.

    Every document is checked before any is written, so a bad one leaves all of them as they were.
    """
    run = read_run(results)
    filled = {}
    for document in documents:
        link = Path(os.path.relpath(figure_dir, document.parent)).as_posix()
        filled[document] = fill(document.read_text(), blocks(run, link), str(document))
    missing = [figures / name for name in FIGURES.values() if not (figures / name).is_file()]
    if missing:
        raise ValueError(f"figure(s) missing: {', '.join(map(str, missing))} (run the result_figures rule)")
    figure_dir.mkdir(parents=True, exist_ok=True)
    for name in FIGURES.values():
        shutil.copyfile(figures / name, figure_dir / name)
    for document, text in filled.items():
        document.write_text(text)
