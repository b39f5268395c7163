"""Result figures across datasets (the paper's success-vs-data and ablation views).

Inputs are the pooled success table of :func:`tsdpipe.reports.tables.pooled_success` merged with
frame counts; every function returns a matplotlib Figure.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from tsdcore.figure_file import save  # noqa: E402  (one way to write a figure: PNG + PDF)
from tsdcore.phases import PHASES  # noqa: E402
from tsdpipe.reports.comparisons import read_comparisons  # noqa: E402
from tsdpipe.reports.failures import pooled_classes  # noqa: E402
from tsdpipe.reports.tables import pooled_success, read_failure_table  # noqa: E402

# One colour per dataset family: full (3), TSD-condensed (2), random (1), ablations, expansion.
DATASET_STYLE = {
    "A3": ("#495057", "o"), "B3": ("#212529", "o"),
    "A2": ("#74b0f4", "s"), "B2": ("#1f6fd1", "s"),
    "A1": ("#ffa94d", "^"), "B1": ("#e8590c", "^"),
    "B2_no_agile": ("#9775fa", "D"), "B2_no_precise": ("#e64980", "D"),
    "A3_expand_full": ("#8ce99a", "P"), "A3_expand_salient": ("#2b8a3e", "P"),
}
ABLATIONS = ("B3", "B2", "B2_no_agile", "B2_no_precise")
EXPANSION = ("A3", "A3_expand_full", "A3_expand_salient")


def _errors(rows: pd.DataFrame) -> np.ndarray:
    return 100 * np.vstack([rows["success_rate"] - rows["ci_low"], rows["ci_high"] - rows["success_rate"]])


def _dodge(frames: pd.Series, step_pt: float = 9.0) -> dict:
    """Horizontal offset (points) per row so that datasets of (nearly) equal frame count sit side by
    side instead of on top of each other (B1 matches B2's count, the ablations share its budget)."""
    offsets, groups = {}, []
    for index, value in frames.sort_values().items():
        if groups and abs(value - groups[-1][-1][1]) <= 0.01 * max(value, 1):
            groups[-1].append((index, value))
        else:
            groups.append([(index, value)])
    for group in groups:
        for i, (index, _) in enumerate(group):
            offsets[index] = (i - (len(group) - 1) / 2) * step_pt
    return offsets


def success_vs_frames(pooled: pd.DataFrame):
    """Success (%, 95% interval) against dataset frames, one panel per task, one legend entry per dataset.

    Datasets with about the same frame count are drawn a few points apart, so none hides another.
    """
    from matplotlib.transforms import offset_copy

    tasks = sorted(pooled["task"].unique())
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.4 * len(tasks), 4.2), squeeze=False)
    handles = {}
    for ax, task in zip(axes[0], tasks):
        rows = pooled[pooled["task"] == task]
        offsets = _dodge(rows["frames"])
        for index, row in rows.iterrows():
            colour, marker = DATASET_STYLE.get(row["dataset"], ("gray", "o"))
            shifted = offset_copy(ax.transData, fig=fig, x=offsets[index], y=0, units="points")
            handles[row["dataset"]] = ax.errorbar(
                row["frames"], 100 * row["success_rate"], yerr=_errors(rows.loc[[index]]), fmt=marker,
                color=colour, capsize=3, ms=7, label=row["dataset"], transform=shifted)
        ax.set_title(task)
        ax.set_xlabel("frames in the training set")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(-5, 105)
        low, high = float(rows["frames"].min()), float(rows["frames"].max())
        pad = 0.12 * (high - low) if high > low else 0.1 * max(high, 1.0)
        ax.set_xlim(low - pad, high + pad)  # the shifted markers do not enter autoscaling
        ax.grid(alpha=0.3)
    order = [name for name in DATASET_STYLE if name in handles] + [n for n in handles if n not in DATASET_STYLE]
    fig.legend([handles[n] for n in order], order, loc="lower center", ncol=min(len(order), 5), frameon=False,
               fontsize=9)
    fig.suptitle("Success vs dataset size (95% Wilson intervals over evaluation episodes)")
    fig.tight_layout(rect=(0, 0.06 + 0.045 * ((len(order) - 1) // 5), 1, 1))
    return fig


def dataset_bars(pooled: pd.DataFrame, names, title: str):
    """Success (%) of the named datasets side by side per task, with 95% intervals.

    ``names`` in plotting order; those without results are left out, and a run with none of them
    gets a figure that says so. Used for the ablations (:data:`ABLATIONS`) and the dataset
    expansion (:data:`EXPANSION`).
    """
    order = [n for n in names if n in set(pooled["dataset"])]
    tasks = sorted(pooled["task"].unique())
    fig, ax = plt.subplots(figsize=(max(5.0, 1.8 * len(tasks) * max(1, len(order)) / 2), 3.8))
    width = 0.8 / max(1, len(order))
    for i, name in enumerate(order):
        rows = pooled[pooled["dataset"] == name].set_index("task").reindex(tasks)
        x = np.arange(len(tasks)) + (i - (len(order) - 1) / 2) * width
        colour = DATASET_STYLE.get(name, ("gray", "o"))[0]
        ax.bar(x, 100 * rows["success_rate"], width, color=colour, label=name,
               yerr=_errors(rows.fillna(0)), capsize=3)
        for xi, rate in zip(x, rows["success_rate"]):
            if np.isfinite(rate):  # the value at the bar's foot, clear of the error bar; 0% is visible too
                ax.annotate(f"{100 * rate:.0f}%", (xi, 0), textcoords="offset points", xytext=(0, 3), ha="center",
                            fontsize=7, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    ax.set_xticks(np.arange(len(tasks)), tasks)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    if order:
        ax.legend(frameon=False, ncol=len(order), loc="upper center", bbox_to_anchor=(0.5, -0.12))
    else:
        ax.text(0.5, 0.5, f"none of {', '.join(names)} in this run", transform=ax.transAxes, ha="center",
                va="center", color="gray")
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig



# Marker and vertical offset of each measure in comparison_forest (tsdpipe.reports.comparisons.METRICS).
METRIC_STYLE = {"success": ("o", -0.17), "progress": ("s", 0.17)}


def comparison_forest(comparisons: pd.DataFrame):
    """Paired differences (percentage points, 95% interval) per comparison, one panel per task:
    success (circles) and progress through the phases (squares) side by side.

    ``comparisons`` is the table of :func:`tsdpipe.reports.comparisons.comparison_table`; a point is
    filled where the interval excludes 0 (resolved) and hollow where it does not.
    """
    tasks = sorted(comparisons["task"].unique()) or ["(no comparisons)"]
    labels = list(dict.fromkeys(f"{a} − {b}" for a, b in zip(comparisons["dataset_a"], comparisons["dataset_b"])))
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(7.0, 4.6 * len(tasks)), 0.55 * max(3, len(labels)) + 1.9),
                             squeeze=False, sharey=True)
    for ax, task in zip(axes[0], tasks):
        rows = comparisons[comparisons["task"] == task]
        for _, row in rows.iterrows():
            marker, offset = METRIC_STYLE[row["metric"]]
            y = labels.index(f"{row['dataset_a']} − {row['dataset_b']}") + offset
            colour = DATASET_STYLE.get(row["dataset_a"], ("gray", "o"))[0]
            ax.errorbar(100 * row["diff"], y, xerr=[[100 * (row["diff"] - row["ci_low"])],
                                                    [100 * (row["ci_high"] - row["diff"])]],
                        fmt=marker, color=colour, mfc=colour if row["resolved"] else "white", capsize=3, ms=6)
        ax.axvline(0, color="black", lw=0.8)
        # at least +-10 pp, so that a degenerate interval is not drawn on a +-0.05 pp axis
        span = max([10.0, *(100 * rows[["ci_low", "ci_high"]].abs().to_numpy().ravel() + 5)])
        ax.set_xlim(-span, span)
        ax.set_yticks(range(len(labels)), labels)
        ax.set_ylim(len(labels) - 0.5, -0.5)
        ax.set_xlabel("difference (percentage points)")
        ax.set_title(task)
        ax.grid(alpha=0.3, axis="x")
    handles = [plt.Line2D([], [], color="#495057", marker=marker, ls="", mfc="white", label=label)
               for marker, label in ((METRIC_STYLE["success"][0], "success"),
                                     (METRIC_STYLE["progress"][0], "progress (share of phases completed)"))]
    fig.legend(handles=handles, loc="lower center", ncol=2, frameon=False, fontsize=8, borderaxespad=0.2)
    fig.suptitle("Paired comparisons, a − b\n(95% bootstrap intervals over seeds and episodes; filled = excludes 0)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


# Hatches of the failure classes in failure_bars (tsdcore.phases.FAILURE_CLASSES).
FAILURE_HATCH = {"lost": "////", "stalled": "....", "moving": ""}


def failure_bars(pooled: pd.DataFrame, phases: dict):
    """Share of episodes (%) per dataset by outcome, stacked, one panel per task.

    ``pooled`` is :func:`tsdpipe.reports.failures.pooled_classes`; ``phases`` maps a task to its
    ordered phases (:data:`tsdcore.phases.PHASES`). A failed episode's colour is the phase it got
    no further than (light: early, dark: late), its hatch how it ended (lost, stalled, moving);
    successes are green, on top.
    """
    from tsdpipe.reports.failures import START, SUCCESS, UNCLASSIFIED
    from tsdpipe.datasets.registry import DATASETS

    tasks = sorted(pooled["task"].unique()) or ["(no evaluations)"]
    # a panel 5.2 in wide up to six bars, wider beyond (0.65 in a bar)
    widths = [max(5.2, 1.3 + 0.65 * pooled.loc[pooled["task"] == t, "dataset"].nunique()) for t in tasks]
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(6.0, sum(widths)), 6.2), squeeze=False,
                             gridspec_kw={"width_ratios": widths})
    for ax, task in zip(axes[0], tasks):
        handles: dict = {}
        rows = pooled[pooled["task"] == task]
        datasets = [n for n in DATASETS if n in set(rows["dataset"])]  # the paper's order, then others
        datasets += [n for n in dict.fromkeys(rows["dataset"]) if n not in datasets]
        stops = [START, *phases.get(task, ())]
        colours = plt.cm.YlOrRd(np.linspace(0.15, 0.95, len(stops)))
        bottom = np.zeros(len(datasets))
        segments = [(UNCLASSIFIED, "#adb5bd", "xx", "unclassified")]
        names = [f"failed before {stops[1]}" if p == START else f"failed after {p}" for p in stops]
        segments += [(f"{p}: {h}", colours[i], FAILURE_HATCH[h], names[i])
                     for i, p in enumerate(stops) for h in FAILURE_HATCH]
        segments += [(SUCCESS, "#2f9e44", "", "success")]
        for name, colour, hatch, label in segments:
            share = np.array([rows[(rows["dataset"] == d) & (rows["class"] == name)]["share"].sum() for d in datasets])
            if not share.any():
                continue
            ax.bar(range(len(datasets)), 100 * share, 0.7, bottom=100 * bottom, color=colour, hatch=hatch,
                   edgecolor="white" if not hatch else "#343a40", linewidth=0.4)
            handles.setdefault(label, plt.Rectangle((0, 0), 1, 1, facecolor=colour, edgecolor="#343a40",
                                                    hatch="xx" if name == UNCLASSIFIED else "", linewidth=0.4))
            bottom += share
        for x, d in enumerate(datasets):
            n = int(rows[rows["dataset"] == d]["episodes"].iloc[0])
            ax.annotate(f"n={n}", (x, 100), textcoords="offset points", xytext=(0, 3), ha="center", fontsize=7)
        # names longer than a bar is wide (B2_no_precise, B2_decimated_joined) slant so none overlaps
        slanted = max(map(len, datasets), default=0) > 3
        ax.set_xticks(range(len(datasets)), datasets, rotation=30 if slanted else 0,
                      ha="right" if slanted else "center", rotation_mode="anchor")
        ax.set_xlim(-0.6, max(len(datasets), 3) - 0.4)  # a lone bar as wide as one of three
        ax.set_ylabel("share of episodes (%)")
        ax.set_ylim(0, 108)
        ax.set_title(task)
        for hatch_name, hatch in FAILURE_HATCH.items():
            handles[f"ended {hatch_name}"] = plt.Rectangle((0, 0), 1, 1, facecolor="white", edgecolor="#343a40",
                                                           hatch=hatch, linewidth=0.4)
        ax.legend(list(handles.values()), list(handles), loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2,
                  frameon=False, fontsize=8)
    fig.suptitle("How episodes end: the furthest phase of each failure (colour)\nand how it ended (hatch)",
                 fontsize=10)
    fig.tight_layout()
    renderer = fig.canvas.get_renderer()
    for ax in axes[0]:  # each legend just below its (perhaps slanted) names
        lowest = min((t.get_window_extent(renderer).y0 for t in ax.get_xticklabels()), default=None)
        if lowest is not None and ax.get_legend() is not None:
            below = ax.transAxes.inverted().transform((0, lowest))[1]
            ax.get_legend().set_bbox_to_anchor((0.5, min(-0.08, below - 0.02)))
    fig.tight_layout()
    return fig


def result_figures(frames, success, comparisons, failures, stems: dict) -> None:
    """Write the run's result figures (PNG + PDF at each stem of ``stems``: ``success_vs_frames``,
    ``ablations``, ``expansion``, ``forest``, ``failure_bars``) from the paths of its frames,
    success, comparisons and failures tables."""
    frames, success = pd.read_csv(frames), pd.read_csv(success)
    pooled = pooled_success(success).merge(frames[["task", "dataset", "frames"]], on=["task", "dataset"])
    save(success_vs_frames(pooled), stems["success_vs_frames"])
    save(dataset_bars(pooled, ABLATIONS, "Ablations: TSD-condensed B2 without agile / without precise segments"),
         stems["ablations"])
    save(dataset_bars(pooled, EXPANSION, "Expansion: base A3 + salient intervals vs + as many frames of full demos"),
         stems["expansion"])
    save(comparison_forest(read_comparisons(comparisons)), stems["forest"])
    save(failure_bars(pooled_classes(read_failure_table(failures)), PHASES), stems["failure_bars"])
