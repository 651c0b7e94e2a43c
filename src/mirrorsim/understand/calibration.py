"""Calibration of the label posterior: expected calibration error and reliability diagrams.

The posterior ``p(i | z_1:t)`` of the filter (thesis 3.3.1) is a probability, so it is
measured as one (issue 9): over held-out recordings, the frames at which the posterior's
largest entry is ``c`` should be right a fraction ``c`` of the time. With the confidences
``c_n = max_i p_n(i)`` and correctness ``a_n = [argmax_i p_n(i) = true_n]`` of ``n = 1..N``
predictions, binned by confidence into ``B`` equal-width bins,

    ECE = sum_b (|b| / N) |mean_{n in b} a_n - mean_{n in b} c_n|

(Guo et al. 2017, "On calibration of modern neural networks", Eq. 3).

A posterior that is too sure of itself (the models' own misfit counted as evidence) is
tempered: ``p_tau(i | z_1:t) ∝ p(i) p(z_1:t | i)^(1 / tau)`` (a power likelihood, the
"temperature scaling" of Guo et al. applied to the log evidence). :func:`fit_temperature`
chooses ``tau`` on held-out recordings by the mean Brier score of the tempered posterior (a
proper score, bounded, so a few confident errors do not decide it alone as they do the log
score) at fixed fractions of each recording; the learner calls it on cross-validation folds
of the training demonstrations only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Reliability",
    "reliability",
    "expected_calibration_error",
    "plot_reliability",
    "TEMPERATURES",
    "CALIBRATION_FRACTIONS",
    "tempered_posterior",
    "fit_temperature",
]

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


#: Candidate temperatures of :func:`fit_temperature` (1 = plain Bayes).
TEMPERATURES = tuple(float(v) for v in np.geomspace(0.5, 128.0, 33))
#: Fractions of each recording at which :func:`fit_temperature` scores the posterior.
CALIBRATION_FRACTIONS = tuple(k / 10 for k in range(1, 11))


def tempered_posterior(
    log_evidence: ArrayLike, temperature: float, log_prior: ArrayLike | None = None
) -> Array:
    """``p(i | z_1:t) ∝ p(i) exp(log p(z_1:t | i) / tau)`` at every frame.

    Parameters
    ----------
    log_evidence : array_like, shape (T, M)
        ``log p(z_1:t | i)`` per frame and model (``-inf`` allowed: probability 0).
    temperature : float
        ``tau > 0``.
    log_prior : array_like, shape (M,), optional
        ``log p(i)``; uniform if omitted.

    Returns
    -------
    ndarray, shape (T, M)
        Rows sum to 1.
    """
    ev = np.asarray(log_evidence, dtype=float)
    if ev.ndim != 2 or not temperature > 0:
        raise ValueError(f"expected log_evidence (T, M) and temperature > 0, found {ev.shape}")
    a = ev / float(temperature)
    if log_prior is not None:
        a = a + np.asarray(log_prior, dtype=float)[None, :]
    mx = np.max(a, axis=1, keepdims=True)
    mx = np.where(np.isfinite(mx), mx, 0.0)
    p = np.exp(a - mx)
    tot = p.sum(axis=1, keepdims=True)
    return np.where(tot > 0, p / np.where(tot > 0, tot, 1.0), 1.0 / ev.shape[1])


def fit_temperature(
    log_evidences: Sequence[ArrayLike],
    true_index: ArrayLike,
    log_prior: ArrayLike | None = None,
    *,
    temperatures: Sequence[float] = TEMPERATURES,
    fractions: Sequence[float] = CALIBRATION_FRACTIONS,
    score: str = "brier",
) -> tuple[float, dict[float, float]]:
    """The temperature whose tempered posterior scores held-out recordings best.

    Parameters
    ----------
    log_evidences : sequence of array_like, each shape (T_n, M)
        ``log p(z_1:t | i)`` of held-out recording ``n`` at every frame (untempered).
    true_index : array_like of int, shape (n,)
    log_prior : array_like, shape (M,), optional
    temperatures : sequence of float
        Candidates; the smallest of those with the best score wins (ties: the least
        tempering).
    fractions : sequence of float in (0, 1]
        The frames ``ceil(f T_n) - 1`` scored.
    score : {"brier", "log"}
        ``sum_i (p_tau(i | z_1:t) - [i = true])^2``, or ``-log p_tau(true | z_1:t)`` (the
        probability floored at 1e-12).

    Returns
    -------
    temperature : float
    scores : dict
        ``tau -> mean score`` over the recordings and fractions.

    Notes
    -----
    On kinect-card (source split; the temperature from 3-fold cross-validation on trials
    1-544) the log score chose 4.8 and raised the held-out ECE at 25 % from 0.017 to 0.069;
    the Brier score chose 1.7 and kept 0.017.
    """
    if score not in ("brier", "log"):
        raise ValueError(f"score must be 'brier' or 'log', found {score!r}")
    y = np.asarray(true_index, dtype=np.int64)
    evs = [np.asarray(e, dtype=float) for e in log_evidences]
    if not evs or y.shape != (len(evs),):
        raise ValueError(f"expected one true index per recording, found {y.shape} for {len(evs)}")
    frames, truth = [], []
    for e, k in zip(evs, y, strict=True):
        T = e.shape[0]
        idx = sorted({max(int(math.ceil(f * T)) - 1, 0) for f in fractions})
        frames.append(e[idx])
        truth.append(np.full(len(idx), int(k)))
    ev, yy = np.concatenate(frames), np.concatenate(truth)
    rows = np.arange(len(yy))
    scores: dict[float, float] = {}
    for tau in temperatures:
        p = tempered_posterior(ev, tau, log_prior)
        if score == "log":
            s = -np.log(np.maximum(p[rows, yy], 1e-12))
        else:
            s = np.sum(p * p, axis=1) - 2.0 * p[rows, yy] + 1.0
        scores[float(tau)] = float(np.mean(s))
    best = min(scores.values())
    tau = min(t for t, v in scores.items() if v <= best + 1e-12)
    return tau, scores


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
