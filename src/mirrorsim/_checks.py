"""Checks of public functions' array arguments, written once (STYLE.md point 9).

The single-slice learner and control by inference take the same vectors and covariances
(a state, a control, an output; ``C``, ``Q``, ``K`` as a matrix or a scalar); these helpers
check them at the edge, with messages that name the argument, the expected shape and the
shape found, so that the numerical code inside can trust its arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["check_square", "check_vector"]

Array = NDArray[np.float64]


def check_vector(v: ArrayLike, d: int, name: str) -> Array:
    """``v`` as a finite float vector of shape (d,) (a scalar is taken for d = 1).

    Raises
    ------
    ValueError
        Naming ``name``, the expected shape and the shape found, or that it is not finite.
    """
    a = np.atleast_1d(np.asarray(v, dtype=float))
    if a.shape != (d,):
        raise ValueError(f"{name} must have shape ({d},), found {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def check_square(a: ArrayLike | None, d: int, name: str, default: float = 0.0) -> Array:
    """``a`` as a (d, d) float matrix: a scalar ``c`` stands for ``c I``, None for ``default I``.

    Raises
    ------
    ValueError
        Naming ``name``, the expected shape and the shape found.
    """
    if a is None:
        return default * np.eye(d)
    m = np.asarray(a, dtype=float)
    if m.ndim == 0:
        return float(m) * np.eye(d)
    if m.shape != (d, d):
        raise ValueError(f"{name} must have shape ({d}, {d}) or be a scalar, found {m.shape}")
    return m
