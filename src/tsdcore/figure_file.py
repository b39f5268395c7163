"""Writing a figure: one way for every stage, so that equal figures have equal bytes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save(fig, stem: str) -> list[str]:
    """Save a figure as ``<stem>.png`` (150 dpi) and ``<stem>.pdf``; return the paths.

    The PDF has no creation time: a figure's bytes depend only on what it shows, so two runs
    that computed the same thing list the same sha256 in the manifest.
    """
    paths = [f"{stem}.png", f"{stem}.pdf"]
    for path in paths:
        metadata = {"CreationDate": None} if path.endswith(".pdf") else None
        fig.savefig(path, dpi=150, bbox_inches="tight", metadata=metadata)
    plt.close(fig)
    return paths


def save_png(fig, path: str | Path, dpi: int = 130) -> Path:
    """Save a benchmark's figure as one PNG at ``path`` (parent folders made); return the path."""
    path = Path(path)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
