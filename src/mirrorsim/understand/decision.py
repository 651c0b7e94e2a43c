"""Decisions on a posterior sequence: the rule of 3.4.1, response times, threshold curves
(Fig. 3.2, 3.8) and segmentation into ordered actions (3.5.2).

All functions take a posterior over ``M`` models per frame, shape ``(T, M)``, with frame
times ``t`` of shape ``(T,)``; they are pure and vectorised over frames.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "HOLD",
    "THRESHOLD",
    "THRESHOLDS",
    "Decision",
    "Segment",
    "ThresholdCurve",
    "held_above",
    "decide",
    "response_time",
    "threshold_sensitivity",
    "segment",
    "pool",
]

Array = NDArray[np.float64]


#: The decision rule of 3.4.1: a model is recognised once its posterior has stayed above
#: THRESHOLD for HOLD consecutive frames (200 ms at 25 fps). Every caller names these.
THRESHOLD = 0.7
HOLD = 5

#: Default thresholds of the sensitivity curves (Fig. 3.2, 3.8).
THRESHOLDS = tuple(np.round(np.linspace(0.5, 0.95, 10), 3))


class Decision(NamedTuple):
    """The winning model (3.4.1).

    Attributes
    ----------
    label : str
    index : int
        Model index.
    frame : int
        The frame at which the posterior has been above the threshold for ``hold``
        consecutive frames (the hold is complete).
    t : float
        ``t[frame]``, the response time.
    """

    label: str
    index: int
    frame: int
    t: float

    def to_json(self) -> dict:
        return {"label": self.label, "frame": int(self.frame), "t": float(self.t)}


class Segment(NamedTuple):
    """One action of a sequence (3.5.2): the model, and the times it was the recognised one.

    Attributes
    ----------
    label : str
    index : int
    start_frame, end_frame : int
        Inclusive frame range.
    start_t, end_t : float
    """

    label: str
    index: int
    start_frame: int
    end_frame: int
    start_t: float
    end_t: float

    def to_json(self) -> dict:
        return {"label": self.label, "start_t": float(self.start_t), "end_t": float(self.end_t)}


class ThresholdCurve(NamedTuple):
    """Recognition against the decision threshold (Fig. 3.2, 3.8).

    Attributes
    ----------
    thresholds : ndarray, shape (K,)
    accuracy : ndarray, shape (K,)
        Fraction of recordings whose decision is the true model.
    decided : ndarray, shape (K,)
        Fraction of recordings with any decision.
    wrong : ndarray, shape (K,)
        Fraction with a wrong decision.
    mean_response_time : ndarray, shape (K,)
        Mean response time of the correct decisions (NaN where there are none) [s].
    """

    thresholds: Array
    accuracy: Array
    decided: Array
    wrong: Array
    mean_response_time: Array


def _check(posterior: ArrayLike, t: ArrayLike) -> tuple[Array, Array]:
    post = np.asarray(posterior, dtype=float)
    tt = np.asarray(t, dtype=float)
    if post.ndim != 2 or tt.shape != (post.shape[0],):
        raise ValueError(f"posterior must be (T, M) and t (T,), found {post.shape} and {tt.shape}")
    return post, tt


def _check_rule(threshold: float, hold: int) -> None:
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must lie in (0, 1), found {threshold}")
    if int(hold) != hold or hold < 1:
        raise ValueError(f"hold must be an integer >= 1, found {hold}")


def held_above(posterior: ArrayLike, threshold: float, hold: int) -> NDArray[np.bool_]:
    """``h[f, m]``: model ``m`` has been above ``threshold`` at frames ``f-hold+1 .. f``.

    Parameters
    ----------
    posterior : array_like, shape (T, M)
    threshold : float
    hold : int

    Returns
    -------
    ndarray of bool, shape (T, M)
    """
    above = np.asarray(posterior, dtype=float) > threshold
    # run length of consecutive True values ending at each frame
    T = above.shape[0]
    idx = np.arange(T)[:, None]
    last_false = np.where(~above, idx, -1)
    last_false = np.maximum.accumulate(last_false, axis=0)
    run = idx - last_false
    return run >= hold


def decide(
    posterior: ArrayLike,
    t: ArrayLike,
    labels: Sequence[str],
    threshold: float = THRESHOLD,
    hold: int = HOLD,
) -> Decision | None:
    """The decision rule of 3.4.1: the first model above ``threshold`` for ``hold`` frames.

    With ``threshold >= 0.5`` at most one model can be above it in a frame.

    Parameters
    ----------
    posterior : array_like, shape (T, M)
    t : array_like, shape (T,)
    labels : sequence of str, length M
    threshold : float
        0.7 in the thesis.
    hold : int
        5 frames (200 ms at 25 fps) in the thesis.

    Returns
    -------
    Decision or None
    """
    post, tt = _check(posterior, t)
    _check_rule(threshold, hold)
    h = held_above(post, threshold, hold)
    frames = np.flatnonzero(h.any(axis=1))
    if frames.size == 0:
        return None
    f = int(frames[0])
    m = int(np.argmax(np.where(h[f], post[f], -np.inf)))
    return Decision(labels[m], m, f, float(tt[f]))


def response_time(
    posterior: ArrayLike,
    t: ArrayLike,
    index: int,
    threshold: float = THRESHOLD,
    hold: int = HOLD,
) -> float:
    """Time at which model ``index`` has been above ``threshold`` for ``hold`` frames.

    This is the system's response time of Table 3.2. NaN if it never is.
    """
    post, tt = _check(posterior, t)
    _check_rule(threshold, hold)
    h = held_above(post[:, [index]], threshold, hold)[:, 0]
    f = np.flatnonzero(h)
    return float(tt[f[0]]) if f.size else float("nan")


def threshold_sensitivity(
    posteriors: Sequence[ArrayLike],
    ts: Sequence[ArrayLike],
    true_indices: Sequence[int],
    thresholds: ArrayLike = THRESHOLDS,
    hold: int = HOLD,
) -> ThresholdCurve:
    """Accuracy and response time against the decision threshold (Fig. 3.2 and 3.8).

    Parameters
    ----------
    posteriors : sequence of arrays, each (T_r, M)
        One posterior sequence per recording.
    ts : sequence of arrays, each (T_r,)
    true_indices : sequence of int
        The demonstrated model of each recording (for switching recordings, the final one).
    thresholds : array_like, shape (K,)
    hold : int
    """
    thr = np.asarray(thresholds, dtype=float)
    R = len(posteriors)
    if R == 0 or len(ts) != R or len(true_indices) != R:
        raise ValueError("need the same positive number of posteriors, times and true indices")
    acc = np.zeros(thr.shape[0])
    dec = np.zeros(thr.shape[0])
    wrong = np.zeros(thr.shape[0])
    mrt = np.full(thr.shape[0], np.nan)
    for k, th in enumerate(thr):
        times = []
        for post, tt, true in zip(posteriors, ts, true_indices, strict=True):
            labels = [str(j) for j in range(np.shape(post)[1])]
            d = decide(post, tt, labels, threshold=float(th), hold=hold)
            if d is None:
                continue
            dec[k] += 1
            if d.index == true:
                acc[k] += 1
                times.append(d.t)
            else:
                wrong[k] += 1
        if times:
            mrt[k] = float(np.mean(times))
    return ThresholdCurve(thr, acc / R, dec / R, wrong / R, mrt)


def pool(
    posterior: ArrayLike, labels: Sequence[str], key: Callable[[str], str]
) -> tuple[tuple[str, ...], Array]:
    """Sum the posterior of the models that share ``key(label)`` (e.g. a goal, 3.4.1).

    Deciding on a coarser question ("which object?") pools the models that answer it the
    same way: the approaches to one cup become one column, ``stop`` and ``down`` stay
    their own.

    Parameters
    ----------
    posterior : array_like, shape (..., M)
    labels : sequence of str, length M
    key : callable, label -> group name

    Returns
    -------
    names : tuple of str
        The groups, in the order of their first model.
    pooled : ndarray, shape (..., len(names))
    """
    post = np.asarray(posterior, dtype=float)
    if post.shape[-1] != len(labels):
        raise ValueError(f"posterior has {post.shape[-1]} models but {len(labels)} labels")
    groups = [key(lab) for lab in labels]
    names = tuple(dict.fromkeys(groups))
    index = np.array([names.index(g) for g in groups], dtype=np.int64)
    pooled = np.zeros((*post.shape[:-1], len(names)))
    for j in range(len(names)):
        pooled[..., j] = post[..., index == j].sum(axis=-1)
    return names, pooled


def segment(
    posterior: ArrayLike,
    t: ArrayLike,
    labels: Sequence[str],
    threshold: float = 0.5,
    hold: int = HOLD,
) -> list[Segment]:
    """Split a posterior sequence into ordered, non-overlapping action segments (3.5.2).

    A segment of model ``m`` starts at the first frame of a run of ``hold`` frames in which
    ``m`` is above ``threshold`` (and is the most probable model), and lasts until the next
    segment starts (or the recording ends). Frames before the first such run belong to no
    segment. Consecutive runs of the same model form one segment.

    Parameters
    ----------
    posterior : array_like, shape (T, M)
    t : array_like, shape (T,)
    labels : sequence of str, length M
    threshold : float
    hold : int

    Returns
    -------
    list of Segment, in time order
    """
    post, tt = _check(posterior, t)
    _check_rule(threshold, hold)
    T = post.shape[0]
    best = np.argmax(post, axis=1)
    ok = post[np.arange(T), best] > threshold
    starts: list[tuple[int, int]] = []  # (frame, model)
    current = -1
    run_model, run_len = -1, 0
    for f in range(T):
        m = int(best[f]) if ok[f] else -1
        if m >= 0 and m == run_model:
            run_len += 1
        else:
            run_model, run_len = m, 1 if m >= 0 else 0
        if run_model >= 0 and run_len == hold and run_model != current:
            starts.append((f - hold + 1, run_model))
            current = run_model
    segs: list[Segment] = []
    for k, (f0, m) in enumerate(starts):
        f1 = starts[k + 1][0] - 1 if k + 1 < len(starts) else T - 1
        segs.append(Segment(labels[m], m, f0, f1, float(tt[f0]), float(tt[f1])))
    return segs
