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

One temperature cannot serve a whole recording where the models' misfit early on (an
ambiguous start) is worth less than their agreement late: :func:`scheduled_temperature`
lets ``tau`` move from an early value (up to ``SCHEDULE_FRAMES[0]`` frames) to a late one
(from ``SCHEDULE_FRAMES[1]`` frames), linearly in the log of the frames seen, and
:func:`fit_temperature_schedule` chooses both the same way (the constant schedules are
among the candidates). The frames seen are known online, the fraction of a recording is
not.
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
    "SCHEDULE_FRAMES",
    "scheduled_temperature",
    "fit_temperature_schedule",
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
    return _softmax_rows(a)


def _softmax_rows(a: Array) -> Array:
    """Rows of log weights normalised (a row of ``-inf`` only: uniform)."""
    mx = np.max(a, axis=1, keepdims=True)
    p = np.exp(a - np.where(np.isfinite(mx), mx, 0.0))
    tot = p.sum(axis=1, keepdims=True)
    out: Array = np.where(tot > 0, p / np.where(tot > 0, tot, 1.0), 1.0 / a.shape[1])
    return out


def _brier(p: Array, truth: Array) -> Array:
    """Brier score ``sum_i (p_i - [i = truth])^2`` of each row of ``p`` (R, M)."""
    out: Array = np.sum(p * p, axis=1) - 2.0 * p[np.arange(len(truth)), truth] + 1.0
    return out


def _scored_rows(
    log_evidences: Sequence[ArrayLike], true_index: ArrayLike, fractions: Sequence[float]
) -> tuple[Array, Array, Array]:
    """The frames ``ceil(f T) - 1`` of every recording: evidence (R, M), frames seen (R,)
    and true index (R,)."""
    y = np.asarray(true_index, dtype=np.int64)
    evs = [np.asarray(e, dtype=float) for e in log_evidences]
    if not evs or y.shape != (len(evs),):
        raise ValueError(f"expected one true index per recording, found {y.shape} for {len(evs)}")
    rows, frames, truth = [], [], []
    for e, k in zip(evs, y, strict=True):
        T = e.shape[0]
        idx = sorted({max(int(math.ceil(f * T)) - 1, 0) for f in fractions})
        rows.append(e[idx])
        frames.append(np.asarray(idx, dtype=float) + 1.0)
        truth.append(np.full(len(idx), int(k)))
    return np.concatenate(rows), np.concatenate(frames), np.concatenate(truth)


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
    ev, _, yy = _scored_rows(log_evidences, true_index, fractions)
    rows = np.arange(len(yy))
    scores: dict[float, float] = {}
    for tau in temperatures:
        p = tempered_posterior(ev, tau, log_prior)
        s = -np.log(np.maximum(p[rows, yy], 1e-12)) if score == "log" else _brier(p, yy)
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


#: Frames up to which a temperature schedule keeps its early value, and from which its late.
SCHEDULE_FRAMES = (10, 100)


def scheduled_temperature(
    n_frames: ArrayLike, temperature: float, early: float | None = None
) -> Array:
    """``tau`` after ``n`` frames: ``early`` up to 10, ``temperature`` from 100 frames.

    Parameters
    ----------
    n_frames : array_like of int, shape (T,)
        Frames filtered so far (1 after the first).
    temperature : float
        The late value (> 0).
    early : float, optional
        The early value (> 0); None: ``temperature`` throughout.

    Returns
    -------
    ndarray, shape (T,)
        Log-linear in ``log n`` between ``SCHEDULE_FRAMES``.
    """
    n = np.asarray(n_frames, dtype=float)
    if early is None:
        return np.full(n.shape, float(temperature))
    if not (temperature > 0 and early > 0):
        raise ValueError(f"temperatures must be > 0, found {temperature!r}, {early!r}")
    a, b = SCHEDULE_FRAMES
    w = np.clip(np.log(np.maximum(n, 1.0) / a) / math.log(b / a), 0.0, 1.0)
    out: Array = np.exp((1.0 - w) * math.log(early) + w * math.log(temperature))
    return out


def fit_temperature_schedule(
    log_evidences: Sequence[ArrayLike],
    true_index: ArrayLike,
    log_prior: ArrayLike | None = None,
    *,
    temperatures: Sequence[float] = TEMPERATURES,
    fractions: Sequence[float] = CALIBRATION_FRACTIONS,
) -> tuple[float, float, dict[tuple[float, float], float]]:
    """The (late, early) temperatures whose schedule has the best mean Brier score.

    As :func:`fit_temperature` (the same recordings, fractions and score), over every pair
    of ``temperatures``; the frame ``k`` of a recording (0-based) has seen ``k + 1`` frames.
    Ties go to the constant schedule, then to the least tempering.

    Returns
    -------
    temperature : float
        The late value.
    early : float
    scores : dict
        ``(late, early) -> mean Brier score``.
    """
    ev, n, yy = _scored_rows(log_evidences, true_index, fractions)
    lp = 0.0 if log_prior is None else np.asarray(log_prior, dtype=float)[None, :]
    scores: dict[tuple[float, float], float] = {}
    for late in temperatures:
        for early in temperatures:
            p = _softmax_rows(ev / scheduled_temperature(n, late, early)[:, None] + lp)
            scores[(float(late), float(early))] = float(np.mean(_brier(p, yy)))
    best = min(scores.values())
    ok = [k for k, v in scores.items() if v <= best + 1e-12]
    late, early = min(ok, key=lambda k: (k[0] != k[1], k[0], k[1]))
    return late, early, scores
