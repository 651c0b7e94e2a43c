"""The generative model of Table 3.1 run forward: a repertoire's motion and observations."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from mirrorsim.models.pairs import DT_REF
from mirrorsim.understand.repertoire_container import Array, Repertoire, field_velocity

__all__ = ["simulate"]


def simulate(
    rep: Repertoire,
    model: int | Sequence[int],
    n_steps: int,
    *,
    rng: np.random.Generator,
    dt: float = DT_REF,
    x0: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:
    """Run the generative model of Table 3.1 (for tests and the observer's own imagination).

    Parameters
    ----------
    rep : Repertoire
    model : int or sequence of int (length n_steps + 1)
        The active model per frame (a sequence switches models).
    n_steps : int
        Number of transitions; ``n_steps + 1`` frames are returned.
    rng : numpy.random.Generator
    dt : float
    x0 : array_like, shape (d,), optional
        Initial state; drawn from ``p(x_0)`` if omitted.

    Returns
    -------
    t : ndarray, shape (n_steps + 1,)
    x : ndarray, shape (n_steps + 1, d)
        Hidden states.
    z : ndarray, shape (n_steps + 1, d)
        Observations.
    """
    d = rep.dim
    models = np.broadcast_to(np.asarray(model, dtype=np.int64), (n_steps + 1,))
    x = np.empty((n_steps + 1, d))
    x[0] = rep.start + rep.start_std * rng.standard_normal(d) if x0 is None else x0
    pairs = dict(rep.pairs)
    for k in range(1, n_steps + 1):
        m = int(models[k])
        prev = x[k - 1][None]
        if m in pairs:
            u = np.asarray(pairs[m].inverse(prev), dtype=float)
            u = u + rep.sigma_i[m] * rng.standard_normal(u.shape)
            mean = pairs[m].forward(prev, u, dt)[0]
        else:
            u = field_velocity(rep, prev, [m]) + rep.sigma_i[m] * rng.standard_normal((1, d))
            mean = x[k - 1] + dt * u[0]
        x[k] = mean + rep.sigma_f[m] * np.sqrt(dt / DT_REF) * rng.standard_normal(d)
    z = x + rep.sigma_o * rng.standard_normal(x.shape)
    return dt * np.arange(n_steps + 1), x, z
