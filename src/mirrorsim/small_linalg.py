"""Compiled linear algebra for the small matrices inside numba kernels.

numpy's ``linalg`` cannot be called cheaply from a compiled loop (and costs tens of
microseconds a call from Python for a 2 x 2 or 8 x 8 matrix), so the kernels that need a
Cholesky factor of a small symmetric positive definite matrix share these.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["cholesky_small", "solve_spd_small"]


@njit(cache=True)
def cholesky_small(a, floor):  # pragma: no cover - compiled
    """The lower Cholesky factor of a small SPD matrix ``a``.

    Each pivot is raised to at least ``floor`` before its square root: ``floor=-inf``
    leaves a NaN where ``a`` is not positive definite, a tiny positive floor keeps a
    nearly singular system solvable.
    """
    d = a.shape[0]
    low = np.zeros((d, d))
    for i in range(d):
        for j in range(i + 1):
            t = a[i, j]
            for k in range(j):
                t -= low[i, k] * low[j, k]
            low[i, j] = np.sqrt(max(t, floor)) if i == j else t / low[j, j]
    return low


@njit(cache=True)
def solve_spd_small(m, rhs, floor):  # pragma: no cover - compiled
    """``m^-1 rhs`` by :func:`cholesky_small` and two triangular solves."""
    low = cholesky_small(m, floor)
    n = m.shape[0]
    y = np.empty(n)
    for i in range(n):
        acc = rhs[i]
        for k in range(i):
            acc -= low[i, k] * y[k]
        y[i] = acc / low[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= low[k, i] * x[k]
        x[i] = acc / low[i, i]
    return x
