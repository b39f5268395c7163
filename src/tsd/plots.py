"""Figures of one task's saliency: what a roboticist checks before trusting the masks.

* :func:`plot_trajectories` -- 3-D end-effector paths coloured by label.
* :func:`plot_entropy` -- raw and weighted entropy on the reference timeline, threshold, valleys.
* :func:`plot_centripetal` -- centripetal acceleration of a few demos with peaks and agile intervals.

Inputs are plain arrays (as :func:`tsdcore.saliency_file.read_arm` returns them); every function
returns the matplotlib Figure and saves nothing.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

COLOURS = {"transitional": "#b0b0b0", "precise": "#1f6fd1", "agile": "#e8590c", "both": "#8e44ad"}


def frame_labels(precise: np.ndarray, agile: np.ndarray) -> np.ndarray:
    """Per-frame label names: transitional, precise, agile or both."""
    labels = np.full(len(precise), "transitional", dtype=object)
    labels[precise & ~agile] = "precise"
    labels[agile & ~precise] = "agile"
    labels[precise & agile] = "both"
    return labels


def plot_trajectories(arms: dict[str, tuple], *, title: str, max_demos: int = 30):
    """End-effector paths (m) in 3-D, each segment coloured by its frame's label.

    ``arms`` maps an arm name to ``(positions, precise, agile)``, lists with one array per demo;
    two-arm tasks draw both arms in the same axes.
    """
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    every = []
    n_total = 0
    for positions, precise, agile in arms.values():
        n_total = len(positions)
        for pos, p, a in list(zip(positions, precise, agile))[:max_demos]:
            labels = frame_labels(np.asarray(p, bool), np.asarray(a, bool))
            segs = np.stack([pos[:-1], pos[1:]], axis=1)
            colours = [COLOURS[label] for label in labels[:-1]]
            widths = [0.8 if label == "transitional" else 2.2 for label in labels[:-1]]
            ax.add_collection3d(Line3DCollection(segs, colors=colours, linewidths=widths, alpha=0.9))
            every.append(pos)
    every = np.concatenate(every)
    lo, hi = every.min(axis=0), every.max(axis=0)
    centre, half = (lo + hi) / 2, max((hi - lo).max() / 2, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))  # fewer ticks: the labels of a 3-D box collide
    ax.set_xlabel("x (m)", labelpad=10)
    ax.set_ylabel("y (m)", labelpad=10)
    ax.set_zlabel("z (m)", labelpad=10)
    handles = [plt.Line2D([], [], color=c, lw=3, label=k) for k, c in COLOURS.items()]
    ax.legend(handles=handles, loc="upper left", frameon=False)
    shown = min(n_total, max_demos)
    arms_note = f", arms {', '.join(arms)}" if len(arms) > 1 else ""
    ax.set_title(f"{title}: end-effector paths by TSD label ({shown} of {n_total} demos{arms_note})")
    fig.tight_layout()
    return fig


# Marker colours of the dips under the threshold that are not precise, by reason
# (:data:`tsd.precise.REJECTED_REASONS`).
REJECTED_COLOURS = {"start/end zone": "#5c940d", "too fast (speed anchor)": "#d9480f",
                    "too little prominence": "#868e96"}


def plot_entropy(arms: dict[str, tuple[dict, float, list]], hz: float, *, title: str):
    """Raw and weighted kNN entropy (nats) vs reference time (s), valleys shaded, per arm.

    ``arms`` maps an arm name to ``(curves, valley_threshold, rejected)``: ``rejected`` lists the
    dips under the threshold that are not precise as ``(frame, reason)``
    (:func:`tsd.precise.rejected_dips`); each is marked with its reason, and the leading and
    trailing rest (``curves["boundary"]``, never searched) is shaded, so the detector's choices
    can be checked by eye.
    """
    ratios = [3, 1] * len(arms)
    fig, axes = plt.subplots(2 * len(arms), 1, figsize=(9, 5.5 * len(arms)), sharex=True,
                             gridspec_kw={"height_ratios": ratios}, squeeze=False)
    for row, (arm, (curves, threshold, rejected)) in enumerate(arms.items()):
        ax, ax_rest = axes[2 * row, 0], axes[2 * row + 1, 0]
        raw, weighted = curves["entropy_raw"], curves["entropy_weighted"]
        t = np.arange(len(weighted)) / hz
        ax.plot(t, raw, color="#888888", lw=1.2, label="entropy (raw)")
        ax.plot(t, weighted, color="black", lw=1.8, label="weighted entropy")
        if np.isfinite(threshold):
            ax.axhline(threshold, color=COLOURS["precise"], ls="--", lw=1, label="valley threshold")
        for k, (start, stop) in enumerate(np.asarray(curves["valley_bounds"]).reshape(-1, 2)):
            ax.axvspan(start / hz, stop / hz, color=COLOURS["precise"], alpha=0.18,
                       label="precise valley" if k == 0 else None)
        boundary = np.asarray(curves.get("boundary", np.zeros(len(weighted))), bool)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], boundary.astype(np.int8), [0]])))
        for k, (start, stop) in enumerate(edges.reshape(-1, 2)):
            ax.axvspan(start / hz, stop / hz, color=REJECTED_COLOURS["start/end zone"], alpha=0.10,
                       label="start/end rest (not searched)" if k == 0 else None)
        minima = np.asarray(curves["valley_indices"], dtype=int)
        if len(minima):
            ax.plot(minima / hz, weighted[minima], "v", color=COLOURS["precise"], ms=8)
        for reason in REJECTED_COLOURS:
            frames = np.array([f for f, r in rejected if r == reason], int)
            if len(frames):
                ax.plot(frames / hz, weighted[frames], "X", color=REJECTED_COLOURS[reason], ms=8,
                        markeredgecolor="white", label=f"not precise: {reason}")
        ax.set_ylabel("entropy (nats)")
        arm_note = f" ({arm})" if len(arms) > 1 else ""
        ax.set_title(f"{title}{arm_note}: spatial entropy across demos on the reference timeline")
        ax.legend(loc="best", frameon=False, ncol=2, fontsize=8)
        ax.grid(alpha=0.3)
        ax_rest.plot(t, curves["rest_weight"], color="#2b8a3e", lw=1.2)
        ax_rest.set_ylabel("rest weight")
        ax_rest.set_ylim(-0.05, 1.05)
        ax_rest.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("reference time (s)")
    fig.tight_layout()
    return fig


def plot_centripetal(rows: list[tuple[str, dict]], hz: float, *, title: str):
    """Centripetal acceleration v²κ (m/s²) vs time (s): one row per (label, demo arrays)."""
    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 1.9 * len(rows) + 0.8), sharex=True, squeeze=False)
    for ax, (label, demo) in zip(axes[:, 0], rows):
        acc = demo["centripetal"]
        t = np.arange(len(acc)) / hz
        ax.plot(t, acc, color="black", lw=1.1)
        peaks = np.asarray(demo["centripetal_peaks"], dtype=int)
        ax.plot(peaks / hz, acc[peaks], "o", color=COLOURS["agile"], ms=4, label="v²κ peak")
        for k, (start, stop) in enumerate(np.asarray(demo["agile_segments"]).reshape(-1, 2)):
            ax.axvspan(start / hz, stop / hz, color=COLOURS["agile"], alpha=0.2, label="agile" if k == 0 else None)
        ax.set_ylabel(f"{label}\nv²κ (m/s²)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", frameon=False)
    axes[0, 0].set_title(f"{title}: centripetal acceleration per demo")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def plot_convergence(arms: dict[str, dict], *, title: str):
    """ΔM (agile consensus change) and ΔH (entropy-curve change, nats) vs number of demos.

    ``arms`` maps an arm name to ``{"n": [...], "delta_m": [...], "delta_h": [...]}``.
    """
    fig, (ax_m, ax_h) = plt.subplots(1, 2, figsize=(10, 3.8))
    for arm, curves in arms.items():
        label = arm if len(arms) > 1 else None
        n = np.asarray(curves["n"], float)
        ax_m.plot(n, np.asarray(curves["delta_m"], float), marker=".", lw=1.2, label=label)
        ax_h.plot(n, np.asarray(curves["delta_h"], float), marker=".", lw=1.2, label=label)
    ax_m.set_ylabel("ΔM = mean |Mₙ − Mₙ₋₁|")
    ax_h.set_ylabel("ΔH (nats)")
    ax_m.set_title("agile consensus curve")
    ax_h.set_title("entropy curve")
    from matplotlib.ticker import MaxNLocator

    for ax in (ax_m, ax_h):
        ax.set_xlabel("number of demos n")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # demo counts are whole
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        if len(arms) > 1:
            ax.legend(frameon=False)
    fig.suptitle(f"{title}: convergence of TSD as demos are added")
    fig.tight_layout()
    return fig
