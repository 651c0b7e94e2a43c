"""Resampling of the particle filter (3.3.2): the four schemes and the fused systematic one.

:func:`resample_indices` draws ancestors by systematic, stratified, residual or
multinomial sampling (all unbiased); the fused step of :mod:`.kernels` resamples
systematically per chunk with :func:`systematic_plan` and :func:`systematic_serial` /
:func:`systematic_parallel`, which pick exactly the ancestors of ``resample_indices``
(tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from mirrorsim.understand.filter.impoverishment import COV_FLOOR

__all__ = [
    "RESAMPLING",
    "resample_indices",
    "effective_sample_size",
    "sorted_inverse_cdf",
    "draw_models",
    "draw_gaussian",
    "systematic_plan",
    "systematic_serial",
    "systematic_parallel",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

RESAMPLING = ("systematic", "stratified", "residual", "multinomial")


@njit(cache=True)
def sorted_inverse_cdf(weights, u):  # pragma: no cover - compiled
    """Indices ``idx[n] = min{k : cumsum(w)[k] > u[n]}`` for sorted ``u`` in [0, 1), O(N)."""
    N = weights.shape[0]
    n_out = u.shape[0]
    idx = np.empty(n_out, dtype=np.int64)
    total = 0.0
    for k in range(N):
        total += weights[k]
    k = 0
    c = weights[0] / total
    for n in range(n_out):
        while u[n] >= c and k < N - 1:
            k += 1
            c += weights[k] / total
        idx[n] = k
    return idx


@njit(cache=True)
def _systematic_chunk(p, plan, c):  # pragma: no cover - compiled
    """Outputs ``n_lo:n_hi`` of systematic resampling, all falling in chunk ``lo:hi``.

    Output ``i`` copies the particle whose cumulative weight first exceeds
    ``(u0 + i) / N * total`` (the chunk's weights times ``f[c]`` are on the common scale;
    ``start[c]`` is the common-scale mass before the chunk). Without branches on the
    weights: particle ``k`` owns outputs ``[e_{k-1}, e_k)``, ``e_k = ceil(C_k N / total - u0)``,
    so each particle marks ``e_{k-1}`` (a later particle with the same ``e`` overwrites
    the mark of one that owns nothing) and a running maximum over the marks spreads the
    owners; a loop that walks the cumulative sum mispredicts about once a particle and
    took three times as long. ``p = (w, x, model, bounds, x_res, m_res)``, ``plan`` from
    :func:`systematic_plan`.
    """
    w, x, model, bounds, x_res, m_res = p
    start, first, total, f, u0 = plan
    lo, hi, n_lo, n_hi = bounds[c], bounds[c + 1], first[c], first[c + 1]
    if n_lo == n_hi:
        return
    n, d = x_res.shape
    a = n / total * f[c]
    b = start[c] * n / total - u0
    for i in range(n_lo, n_hi):
        m_res[i] = -1
    cum = 0.0
    e = n_lo
    for k in range(lo, hi):
        if e < n_hi:
            m_res[e] = k
        cum += w[k]
        e = min(max(math.ceil(cum * a + b), e), n_hi)
    k = lo
    for i in range(n_lo, n_hi):
        k = max(k, m_res[i])
        m_res[i] = model[k]
        for j in range(d):
            x_res[i, j] = x[k, j]


@njit(cache=True)
def systematic_plan(mass, f, u0, n):  # pragma: no cover - compiled
    """Each chunk's mass before it, its first output index (``n`` outputs in all), the total."""
    nc = mass.shape[0]
    start = np.zeros(nc + 1)
    for c in range(nc):
        start[c + 1] = start[c] + mass[c]
    total = start[nc]
    first = np.empty(nc + 1, dtype=np.int64)
    first[0] = 0
    first[nc] = n
    for c in range(1, nc):
        v = math.ceil(start[c] / total * n - u0)
        first[c] = min(max(v, first[c - 1]), n)
    return start, first, total, f, u0


@njit(parallel=True, cache=True)
def systematic_parallel(p, plan):  # pragma: no cover - compiled
    """Systematic resampling of the fused step and the copy of the survivors, on all threads."""
    for c in prange(plan[3].shape[0]):
        _systematic_chunk(p, plan, c)


@njit(cache=True)
def systematic_serial(p, plan):  # pragma: no cover - compiled
    """The serial twin of :func:`systematic_parallel`."""
    for c in range(plan[3].shape[0]):
        _systematic_chunk(p, plan, c)


def resample_indices(weights: ArrayLike, n: int, method: str, rng: np.random.Generator) -> IntArray:
    """Ancestor indices drawn according to ``weights`` (normalised here).

    Parameters
    ----------
    weights : array_like, shape (N,)
        Non-negative, positive sum.
    n : int
        Number of indices to draw.
    method : str
        ``"systematic"`` (one uniform, ``u_n = (U + n) / n``), ``"stratified"`` (one uniform
        per stratum), ``"multinomial"`` (sorted i.i.d. uniforms) or ``"residual"``
        (``floor(n w)`` copies, then multinomial on the residuals). All are unbiased:
        ``E[count_k] = n w_k``.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int64, shape (n,), sorted
    """
    w = np.ascontiguousarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0 or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError("weights must be a non-empty 1-D array, finite, >= 0, positive sum")
    w = w / w.sum()
    if method == "systematic":
        u = (rng.random() + np.arange(n)) / n
    elif method == "stratified":
        u = (rng.random(n) + np.arange(n)) / n
    elif method == "multinomial":
        u = np.sort(rng.random(n))
    elif method == "residual":
        nw = n * w
        counts = np.floor(nw).astype(np.int64)
        rest = int(n - counts.sum())
        if rest > 0:
            resid = nw - counts
            extra = sorted_inverse_cdf(resid, np.sort(rng.random(rest)))
            counts += np.bincount(extra, minlength=w.size)
        return np.repeat(np.arange(w.size, dtype=np.int64), counts)
    else:
        raise ValueError(f"method must be one of {RESAMPLING}, found {method!r}")
    return sorted_inverse_cdf(w, u)


def effective_sample_size(weights: ArrayLike) -> float:
    """``1 / sum w^2`` of normalised weights."""
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    return float(1.0 / np.sum(w * w))


def draw_models(prior: Array, n: int, rng: np.random.Generator, *, systematic: bool) -> IntArray:
    """``n`` model indices from ``p(i | c)``; systematic draws give counts within 1 of n p_i."""
    if systematic:
        idx = sorted_inverse_cdf(prior, (rng.random() + np.arange(n)) / n)
        return rng.permutation(idx)
    return sorted_inverse_cdf(prior, np.sort(rng.random(n)))[rng.permutation(n)]


def draw_gaussian(mean: Array, cov: Array, n: int, rng: np.random.Generator) -> Array:
    """``n`` draws of ``N(mean, cov + COV_FLOOR I)`` (the injected particles of 3.5), shape (n, d)."""
    d = mean.shape[0]
    c = 0.5 * (cov + cov.T) + COV_FLOOR * np.eye(d)
    w, V = np.linalg.eigh(c)
    root = V * np.sqrt(np.clip(w, 0.0, None))
    return mean + rng.standard_normal((n, d)) @ root.T
