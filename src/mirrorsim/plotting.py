"""Figure helpers shared by the experiments, the studies and the command line.

The Agg backend, one style, atomic PNG saving.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mirrorsim.io import atomic_write  # noqa: E402

__all__ = ["plt", "new_figure", "save_figure"]


def new_figure(nrows: int = 1, ncols: int = 1, *, width: float = 6.0, height: float = 4.0, **kw):
    """A figure and its axes with the house style."""
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), **kw)
    return fig, axes


def save_figure(fig, path: Path, *, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG atomically, close it, and return the path."""
    path = Path(path)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    plt.close(fig)
    return path
