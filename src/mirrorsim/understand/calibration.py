"""Calibration of the label posterior: expected calibration error and reliability diagrams.

The posterior ``p(i | z_1:t)`` of the filter (thesis 3.3.1) is a probability, so it is
measured as one (issue 9): over held-out recordings, the frames at which the posterior's
largest entry is ``c`` should be right a fraction ``c`` of the time. With the confidences
``c_n = max_i p_n(i)`` and correctness ``a_n = [argmax_i p_n(i) = true_n]`` of ``n = 1..N``
predictions, binned by confidence into ``B`` equal-width bins,

    ECE = sum_b (|b| / N) |mean_{n in b} a_n - mean_{n in b} c_n|

(Guo et al. 2017, "On calibration of modern neural networks", Eq. 3).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Reliability", "reliability", "expected_calibration_error", "plot_reliability"]

Array = NDArray[np.float64]


class Reliability(NamedTuple):
    """A reliability diagram and its expected calibration error.

    Attributes
    ----------
    edges : ndarray, shape (B + 1,)
        Confidence bin edges, ``0 .. 1``.
    confidence : ndarray, shape (B,)
        Mean confidence per bin (NaN for an empty bin).
    accuracy : ndarray, shape (B,)
        Fraction right per bin (NaN for an empty bin).
    count : ndarray of int, shape (B,)
    ece : float
        Expected calibration error.
    accuracy_total : float
        Fraction of all predictions that are right.
    """

    edges: Array
    confidence: Array
    accuracy: Array
    count: NDArray[np.int64]
    ece: float
    accuracy_total: float

    def to_json(self) -> dict:
        def clean(a):
            return [None if not np.isfinite(v) else round(float(v), 6) for v in a]

        return {
            "ece": round(self.ece, 6),
            "accuracy": round(self.accuracy_total, 6),
            "bins": {
                "edges": [float(e) for e in self.edges],
                "confidence": clean(self.confidence),
                "accuracy": clean(self.accuracy),
                "count": [int(c) for c in self.count],
            },
        }


def reliability(probabilities: ArrayLike, true_index: ArrayLike, n_bins: int = 10) -> Reliability:
    """The reliability diagram of a set of categorical predictions.

    Parameters
    ----------
    probabilities : array_like, shape (N, M)
        One predictive distribution per row (rows sum to 1).
    true_index : array_like of int, shape (N,)
    n_bins : int
        Equal-width confidence bins over ``[0, 1]``.

    Returns
    -------
    Reliability
    """
    p = np.asarray(probabilities, dtype=float)
    y = np.asarray(true_index, dtype=np.int64)
    if p.ndim != 2 or y.shape != (p.shape[0],) or p.shape[0] == 0:
        raise ValueError(
            f"expected probabilities (N, M) and labels (N,), found {p.shape}, {y.shape}"
        )
    if n_bins < 1:
        raise ValueError("n_bins must be >= 1")
    conf = p.max(axis=1)
    right = (p.argmax(axis=1) == y).astype(float)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    b = np.clip(np.searchsorted(edges, conf, side="right") - 1, 0, n_bins - 1)
    count = np.bincount(b, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mc = np.bincount(b, weights=conf, minlength=n_bins) / count
        ma = np.bincount(b, weights=right, minlength=n_bins) / count
    filled = count > 0
    ece = float(np.sum(count[filled] / len(y) * np.abs(ma[filled] - mc[filled])))
    return Reliability(edges, mc, ma, count.astype(np.int64), ece, float(right.mean()))


def expected_calibration_error(
    probabilities: ArrayLike, true_index: ArrayLike, n_bins: int = 10
) -> float:
    """ECE of the predictions (see the module docstring)."""
    return reliability(probabilities, true_index, n_bins).ece


def plot_reliability(curves: dict[str, Reliability], path: str | Path, title: str = "") -> Path:
    """Reliability diagrams side by side (one panel per entry); returns the PNG path."""
    from mirrorsim.plotting import new_figure, save_figure

    n = len(curves)
    fig, axes = new_figure(ncols=n, width=3.0, height=3.2)
    axes = np.atleast_1d(axes)
    for ax, (name, r) in zip(axes, curves.items(), strict=True):
        centres = 0.5 * (r.edges[:-1] + r.edges[1:])
        width = r.edges[1] - r.edges[0]
        ok = r.count > 0
        ax.bar(centres[ok], r.accuracy[ok], width=0.9 * width, color="tab:blue", alpha=0.7)
        ax.plot([0, 1], [0, 1], "k--", lw=1)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("confidence")
        ax.set_title(f"{name}\nECE {r.ece:.3f}, acc {r.accuracy_total:.2f}", fontsize=8)
    axes[0].set_ylabel("accuracy")
    if title:
        fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)
