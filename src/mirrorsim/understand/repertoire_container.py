"""The observer's repertoire as arrays: the :class:`Repertoire` container and its checks (3.4).

A :class:`Repertoire` holds the parameters of all ``M`` internal models of Table 3.1 in
arrays, so that the particle filter's step vectorises over particles and models at once;
the context prior ``p(i | c)`` (3.2.2, 3.4.2) is the ``prior`` field. Here: the container,
its one validation (:func:`check_repertoire`), the table top's field parameters
(:class:`FieldParams`, :data:`DEFAULT_FIELD`), and what reads or recombines a repertoire
(:func:`field_velocity`, :func:`with_prior`, :func:`concat_repertoires`,
:func:`target_marginal`). Building one is :mod:`mirrorsim.understand.repertoire_pairs` and
:mod:`mirrorsim.understand.repertoire_scene`; all are importable from
:mod:`mirrorsim.understand.repertoire`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.inverse import field_command
from mirrorsim.models.pairs import CoupledPair, KernelArrays, check_pair_indices

__all__ = [
    "FieldParams",
    "DEFAULT_FIELD",
    "Repertoire",
    "check_repertoire",
    "field_velocity",
    "with_prior",
    "concat_repertoires",
    "target_marginal",
]

Array = NDArray[np.float64]


class FieldParams(NamedTuple):
    """Parameters of the table-top potential fields and noises (3.4).

    The obstacle geometry was chosen so that the noise-free side approaches follow the
    paths of a person's minimum-jerk reach round a via point (``mirrorsim.sim.demonstrator``,
    thesis scene): it minimises the mean distance between the two paths (0.013 m against
    0.054 m for a first guess, obstacle offset kept >= 2 cm so the side is robust to noise).
    ``sigma_i`` is large (0.3 m/s) because a person's bell-shaped speed profile differs
    from a potential field's: the approaches must survive the slow start of a reach.

    Attributes
    ----------
    gain : float
        Attraction gain [1/s].
    max_speed : float
        Speed saturation [m/s].
    down_gain : float
        Gain of ``down`` (return to the start) [1/s].
    obstacle_front : float
        Distance of the imaginary obstacle before the target, along the start-target line
        [m]; at most 0.6 of the start-target distance.
    obstacle_offset : float
        Its sideways shift, away from the side of the approach [m].
    obstacle_gain : float
        Repulsion strength ``k`` [m/s].
    obstacle_radius : float
        Width ``rho`` of the repulsive bump [m].
    sigma_i : float
        Inverse-model (velocity) noise [m/s].
    sigma_f : float
        Forward-model noise per 25-fps frame [m].
    sigma_o : float
        Observation noise [m].
    start_std : float
        Spread of the initial state around the start, ``p(x_0)`` of Eq. 3.8 [m].
    still_sigma_i : float
        Velocity noise of ``stop`` and ``down`` [m/s]. Small: staying still (and going
        home) is done with little spare motion; with the approaches' noise these two
        fields, both near zero at the start, would track any slow movement and take the
        early posterior from the approaches.
    """

    gain: float = 3.0
    max_speed: float = 0.6
    down_gain: float = 3.0
    obstacle_front: float = 0.25
    obstacle_offset: float = 0.05
    obstacle_gain: float = 2.8
    obstacle_radius: float = 0.062
    sigma_i: float = 0.3
    sigma_f: float = 0.003
    sigma_o: float = 0.01
    start_std: float = 0.02
    still_sigma_i: float = 0.03


#: The table-top defaults.
DEFAULT_FIELD = FieldParams()


class Repertoire(NamedTuple):
    """``M`` coupled inverse-forward models in arrays (Table 3.1).

    Attributes
    ----------
    labels : tuple of str, length M
        ``"<target id>/<action>"`` for approaches, ``"stop"``, ``"down"`` (or any unique
        names for learned models).
    target : tuple of (str or None), length M
        The target id of each model (None for stop/down).
    action : tuple of str, length M
    goal : ndarray, shape (M, d)
    gain : ndarray, shape (M,)
        [1/s]; 0 for stop.
    max_speed : ndarray, shape (M,)
        [m/s]; ``inf`` for no saturation.
    obstacle : ndarray, shape (M, d)
    obstacle_gain : ndarray, shape (M,)
        [m/s]; 0 for no obstacle.
    obstacle_radius : ndarray, shape (M,)
        [m], > 0.
    sigma_i : ndarray, shape (M,)
        Inverse-model velocity noise [m/s].
    sigma_f : ndarray, shape (M,)
        Forward-model noise per 25-fps frame [m]; the per-step variance is
        ``sigma_f^2 dt / DT_REF``.
    prior : ndarray, shape (M,)
        ``p(i | c)``, sums to 1.
    sigma_o : float
        Observation noise [m].
    start : ndarray, shape (d,)
    start_std : float
        ``p(x_0) = N(start, start_std^2 I)`` (Eq. 3.8).
    pairs : tuple of (int, CoupledPair)
        User-supplied coupled pairs (see :func:`add_pair`) and the model index each one
        drives; their rows of the field arrays are unused placeholders.
    """

    labels: tuple[str, ...]
    target: tuple[str | None, ...]
    action: tuple[str, ...]
    goal: Array
    gain: Array
    max_speed: Array
    obstacle: Array
    obstacle_gain: Array
    obstacle_radius: Array
    sigma_i: Array
    sigma_f: Array
    prior: Array
    sigma_o: float
    start: Array
    start_std: float
    pairs: tuple[tuple[int, CoupledPair], ...] = ()

    @property
    def n_models(self) -> int:
        return len(self.labels)

    @property
    def dim(self) -> int:
        return int(self.goal.shape[1])

    def index(self, label: str) -> int:
        """The model index of ``label`` (ValueError if absent)."""
        return self.labels.index(label)


def check_repertoire(rep: Repertoire) -> Repertoire:
    """``rep`` if its arrays, prior and pairs are consistent (ValueError naming the field).

    Parameters
    ----------
    rep : Repertoire

    Returns
    -------
    Repertoire
        ``rep`` itself.
    """
    M = len(rep.labels)
    check_pair_indices(rep.pairs, M)
    if M == 0:
        raise ValueError("a repertoire needs at least one model")
    if len(set(rep.labels)) != M:
        raise ValueError("repertoire labels must be unique")
    if rep.goal.ndim != 2 or rep.goal.shape[0] != M or rep.goal.shape[1] not in (2, 3):
        raise ValueError(f"goal must have shape ({M}, 2 or 3), found {rep.goal.shape}")
    d = rep.goal.shape[1]
    for name in (*(f for f in KernelArrays._fields if f not in ("goal", "obstacle")), "prior"):
        a = getattr(rep, name)
        if a.shape != (M,):
            raise ValueError(f"{name} must have shape ({M},), found {a.shape}")
    if rep.obstacle.shape != (M, d) or rep.start.shape != (d,):
        raise ValueError("obstacle must be (M, d) and start (d,)")
    if np.any(rep.obstacle_radius <= 0) or np.any(rep.sigma_i < 0) or np.any(rep.sigma_f < 0):
        raise ValueError("obstacle_radius must be > 0 and sigma_i, sigma_f >= 0")
    if np.any(rep.max_speed <= 0):
        raise ValueError("max_speed must be > 0 (inf for no saturation)")
    if not (rep.sigma_o > 0) or not (rep.start_std >= 0):
        raise ValueError("sigma_o must be > 0 and start_std >= 0")
    if np.any(rep.prior < 0) or not np.isclose(rep.prior.sum(), 1.0):
        raise ValueError(f"prior must be >= 0 and sum to 1, found sum {rep.prior.sum():.6g}")
    return rep


def field_velocity(rep: Repertoire, x: ArrayLike, model: ArrayLike) -> Array:
    """The noise-free inverse model ``psi_i(x)`` (the mean of ``p(u | x, i)``), vectorised.

    Parameters
    ----------
    rep : Repertoire
    x : array_like, shape (n, d)
    model : array_like of int, shape (n,)

    Returns
    -------
    ndarray, shape (n, d)
        Velocities [m/s].
    """
    m = np.asarray(model, dtype=np.int64)
    return field_command(
        x,
        rep.goal[m],
        rep.gain[m],
        rep.max_speed[m],
        rep.obstacle[m],
        rep.obstacle_gain[m],
        rep.obstacle_radius[m],
    )


def with_prior(rep: Repertoire, prior: ArrayLike) -> Repertoire:
    """The same models under another ``p(i | c)`` (normalised here)."""
    p = np.asarray(prior, dtype=float).reshape(rep.n_models)
    if np.any(p < 0) or p.sum() <= 0:
        raise ValueError("prior must be >= 0 with a positive sum")
    return check_repertoire(rep._replace(prior=p / p.sum()))


def concat_repertoires(
    a: Repertoire, b: Repertoire, prior_weights: tuple[float, float] = (0.5, 0.5)
) -> Repertoire:
    """Join two repertoires (same dimension and observation model); priors are mixed."""
    if a.dim != b.dim:
        raise ValueError("repertoires must have the same dimension")
    wa, wb = prior_weights
    cat = {f: np.concatenate([getattr(a, f), getattr(b, f)]) for f in KernelArrays._fields}
    prior = np.concatenate([wa * a.prior, wb * b.prior])
    return check_repertoire(
        a._replace(
            labels=a.labels + b.labels,
            target=a.target + b.target,
            action=a.action + b.action,
            prior=prior / prior.sum(),
            pairs=a.pairs + tuple((i + a.n_models, p) for i, p in b.pairs),
            **cat,
        )
    )


def target_marginal(posterior: ArrayLike, rep: Repertoire) -> tuple[tuple[str, ...], Array]:
    """The posterior over goals: the model posterior summed per target (stop/down dropped).

    Parameters
    ----------
    posterior : array_like, shape (..., M)

    Returns
    -------
    ids : tuple of str, length n_targets
    marginal : ndarray, shape (..., n_targets)
    """
    post = np.asarray(posterior, dtype=float)
    ids = tuple(dict.fromkeys(t for t in rep.target if t is not None))
    out = np.zeros((*post.shape[:-1], len(ids)))
    for j, tid in enumerate(ids):
        cols = [k for k, t in enumerate(rep.target) if t == tid]
        out[..., j] = post[..., cols].sum(axis=-1)
    return ids, out
