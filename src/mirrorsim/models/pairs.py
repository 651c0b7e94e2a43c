"""Coupled inverse-forward pairs: the internal models of Table 3.1, batched (thesis 2.5, 3.3).

Internal model ``i`` is an inverse model ``p(u | x, i) = N(pi_i(x), sigma_i^2 I)`` coupled
with a forward model ``p(x_t | x_{t-1}, u, i) = N(f_i(x_{t-1}, u), sigma_f^2 dt/DT_REF I)``.
A :class:`CoupledPair` gives the two means for a batch of states, one call for all the
particles (or samples) it drives: ``inverse(x)`` (n, d) -> (n, c) and
``forward(x, u, dt)`` -> (n, d). Where they come from:

* :class:`FieldPair`: a :class:`~mirrorsim.models.inverse.PotentialField` with the
  velocity forward model ``x + dt u``: the table-top actions of 3.4. It hands the
  particle filter's compiled kernels its parameters (:meth:`FieldPair.kernel_params`), so
  a repertoire of field pairs never calls Python per step.
* :class:`ModelPair`: any :class:`~mirrorsim.models.base.ForwardModel` with its
  parameters (for example the posterior mean of a model learned in chapter 2) and any
  inverse model (:mod:`mirrorsim.models.inverse`, or a callable): the filter calls it once
  per step on its particles (:func:`propagate_pairs`).

Every wing reaches the internal models through this module and its neighbours:
``understand.repertoire`` compiles its arrays from field pairs and keeps other pairs as
they are; ``learn.mosaic.mosaic_pairs`` makes MOSAIC's modules model pairs (the learned
forward model with :class:`~mirrorsim.models.inverse.ForwardInversion`), and
``learn.control.LQPlan.policy`` hands back an LQ plan's law as a
:class:`~mirrorsim.models.inverse.LinearFeedback`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.base import (
    JACOBIANS,
    ForwardModel,
    Linearisation,
    linearise_batch,
    step_batch,
)
from mirrorsim.models.inverse import InverseModel, PotentialField

__all__ = [
    "DT_REF",
    "CoupledPair",
    "KernelParams",
    "KernelArrays",
    "FieldPair",
    "ModelPair",
    "pair_from_forward_model",
    "linearise_pairs",
    "stack_kernel_params",
    "pair_kernel_row",
    "check_pair_indices",
    "propagate_pairs",
]

Array = NDArray[np.float64]

#: The frame interval at which ``sigma_f`` is specified (25 fps, 3.4.1) [s].
DT_REF = 0.04


@runtime_checkable
class CoupledPair(Protocol):
    """Any coupled inverse-forward pair, batched over states (pluggable models).

    ``inverse(x)`` is the mean motor command ``E[u | x, i]`` for states ``x`` of shape
    (n, d), shape (n, c); ``forward(x, u, dt)`` the mean next state, shape (n, d). The
    filter adds the model's noises (``sigma_i`` to the command, ``sigma_f`` to the state)
    around them and calls each pair once per step on all of its particles.
    """

    def inverse(self, x: Array) -> Array: ...

    def forward(self, x: Array, u: Array, dt: float) -> Array: ...


class KernelParams(NamedTuple):
    """What a :class:`FieldPair` hands the particle filter's compiled kernels (one model).

    Attributes
    ----------
    goal, obstacle : ndarray, shape (d,)
    gain, max_speed, obstacle_gain, obstacle_radius : float
        The field (:class:`~mirrorsim.models.inverse.PotentialField`).
    sigma_i : float
        Command noise [m/s].
    sigma_f : float
        State noise per :data:`DT_REF` frame [m].
    """

    goal: Array
    gain: float
    max_speed: float
    obstacle: Array
    obstacle_gain: float
    obstacle_radius: float
    sigma_i: float
    sigma_f: float


@dataclass(frozen=True)
class FieldPair:
    """A potential field with the velocity forward model ``x' = x + dt u`` (Table 3.1, 3.4).

    Parameters
    ----------
    field : PotentialField
        The inverse model.
    sigma_i : float
        Command (velocity) noise [m/s].
    sigma_f : float
        Forward-model noise per :data:`DT_REF` frame [m].
    """

    field: PotentialField
    sigma_i: float
    sigma_f: float

    def __post_init__(self) -> None:
        if not (self.sigma_i >= 0 and self.sigma_f >= 0):
            raise ValueError(
                f"FieldPair.sigma_i and sigma_f must be >= 0, found {self.sigma_i}, {self.sigma_f}"
            )

    def inverse(self, x: Array) -> Array:
        """``psi(x)``, shape (n, d)."""
        return self.field.command(x)

    def forward(self, x: Array, u: Array, dt: float) -> Array:
        """``x + dt u``, shape (n, d)."""
        out: Array = np.asarray(x, dtype=float) + dt * np.asarray(u, dtype=float)
        return out

    def kernel_params(self) -> KernelParams:
        """The parameters of this pair in the compiled kernels' terms.

        Raises
        ------
        ValueError
            For a field of dimension 3 that repels in the plane only
            (``PotentialField.repel_in_plane``): the kernels repel in all coordinates.
        """
        f = self.field
        if f.repel_in_plane and f.dim > 2:
            raise ValueError(
                "the filter's kernels repel in all coordinates: a 3-D field with "
                "repel_in_plane=True has no kernel parameters"
            )
        obstacle = f.goal if f.obstacle is None else f.obstacle
        return KernelParams(
            f.goal,
            f.gain,
            f.max_speed,
            obstacle,
            f.obstacle_gain,
            f.obstacle_radius,
            float(self.sigma_i),
            float(self.sigma_f),
        )


class KernelArrays(NamedTuple):
    """The :class:`KernelParams` of ``M`` models stacked, the compiled kernels' arrays.

    Attributes
    ----------
    goal, obstacle : ndarray, shape (M, d)
    gain, max_speed, obstacle_gain, obstacle_radius, sigma_i, sigma_f : ndarray, shape (M,)
    """

    goal: Array
    gain: Array
    max_speed: Array
    obstacle: Array
    obstacle_gain: Array
    obstacle_radius: Array
    sigma_i: Array
    sigma_f: Array


def stack_kernel_params(params: Sequence[KernelParams]) -> KernelArrays:
    """The kernel parameters of ``M >= 1`` models stacked (ValueError on none or mixed ``d``)."""
    if not params:
        raise ValueError("stack_kernel_params needs at least one model")
    dims = {p.goal.shape for p in params} | {p.obstacle.shape for p in params}
    if len(dims) != 1:
        raise ValueError(f"the models' goals and obstacles must share one shape, found {dims}")
    cols = list(zip(*params, strict=True))
    return KernelArrays(*(np.array(c, dtype=float) for c in cols))


def pair_kernel_row(
    pair: object,
    start: Array,
    *,
    label: str,
    default_sigma_f: float,
    sigma_i: float | None = None,
    sigma_f: float | None = None,
) -> tuple[KernelParams, bool]:
    """What one coupled pair hands the filter's compiled kernels, and whether it runs in Python.

    A :class:`FieldPair` hands over its own :meth:`FieldPair.kernel_params` (its field must
    have the repertoire's dimension). Any other :class:`CoupledPair` gets a placeholder row
    (no field: goal and obstacle at ``start``, zero gains) with its noises, ``sigma_i`` /
    ``sigma_f`` as given, else the pair's attributes of those names, else (``sigma_f``
    only) ``default_sigma_f``; the filter calls such a pair once per step
    (:func:`propagate_pairs`).

    Parameters
    ----------
    pair : CoupledPair
    start : ndarray, shape (d,)
        The repertoire's start (its dimension ``d``; the placeholder's goal and obstacle).
    label : str
        The model's label, named in the errors.
    default_sigma_f : float
        State noise per :data:`DT_REF` frame of a Python pair that carries none [m].
    sigma_i, sigma_f : float, optional
        Noises of a Python pair, overriding its attributes (ignored for a field pair).

    Returns
    -------
    row : KernelParams
    is_python : bool
        True for a pair the filter calls in Python.

    Raises
    ------
    ValueError
        For a pair that is not a :class:`CoupledPair`, a field of another dimension, or a
        Python pair with no ``sigma_i``.
    """
    if isinstance(pair, FieldPair):
        if pair.field.dim != start.shape[0]:
            raise ValueError(
                f"model {label!r}: its field has dimension {pair.field.dim}, "
                f"the repertoire {start.shape[0]}"
            )
        return pair.kernel_params(), False
    if not isinstance(pair, CoupledPair):
        raise ValueError(
            f"model {label!r} must be a CoupledPair (inverse(x), forward(x, u, dt)), "
            f"found {type(pair).__name__}"
        )
    si = getattr(pair, "sigma_i", None) if sigma_i is None else sigma_i
    sf = getattr(pair, "sigma_f", None) if sigma_f is None else sigma_f
    if si is None:
        raise ValueError(f"model {label!r}: sigma_i must be given (or be an attribute of its pair)")
    sf = default_sigma_f if sf is None else sf
    return KernelParams(start, 0.0, np.inf, start, 0.0, 1.0, float(si), float(sf)), True


def check_pair_indices(pairs: Sequence[tuple[int, object]], n_models: int) -> None:
    """Check the ``(index, pair)`` entries of a repertoire's Python pairs.

    Parameters
    ----------
    pairs : sequence of (int, CoupledPair)
    n_models : int
        ``M``, the repertoire's number of models.

    Raises
    ------
    ValueError
        Naming the first entry whose index is outside ``[0, M)`` or whose pair is not a
        :class:`CoupledPair`.
    """
    for idx, pair in pairs:
        if not 0 <= idx < n_models or not isinstance(pair, CoupledPair):
            raise ValueError(
                f"pair for model {idx} must be a CoupledPair with 0 <= index < {n_models}"
            )


@dataclass(frozen=True)
class ModelPair:
    """A forward model of :mod:`mirrorsim.models` coupled with an inverse model.

    The forward model's own step is used, so its step interval must equal the frame
    interval (``dt`` is ignored); its state is the observed quantity. ``step_batch`` is
    used where the model has one (every model in :mod:`mirrorsim.models` does), else one
    call per state.

    Parameters
    ----------
    model : ForwardModel
        ``state_dim`` = the observation's dimension.
    weights : ndarray, shape (param_dim,)
        Its parameters (the posterior mean of a learned model).
    controller : InverseModel or callable, (n, d) -> (n, control_dim)
        The paired inverse model.
    sigma_i, sigma_f : float, optional
        The pair's noises (command, state per :data:`DT_REF` frame), used where whoever
        adds the pair to a repertoire gives none.
    weight_cov : ndarray, shape (param_dim, param_dim), optional
        The covariance of the belief over ``weights`` (a learned model's posterior), for
        whoever weighs the pair by its evidence (MOSAIC's responsibilities, Eq. 2.65).
    """

    model: ForwardModel
    weights: Array
    controller: InverseModel | Callable[[Array], Array]
    sigma_i: float | None = None
    sigma_f: float | None = None
    weight_cov: Array | None = None

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=float).reshape(-1)
        p = self.model.param_dim
        if w.shape != (p,):
            raise ValueError(
                f"ModelPair.weights must have shape ({p},) for "
                f"{type(self.model).__name__}, found {w.shape}"
            )
        object.__setattr__(self, "weights", w)
        if self.weight_cov is not None:
            cov = np.asarray(self.weight_cov, dtype=float)
            if cov.shape != (p, p):
                raise ValueError(
                    f"ModelPair.weight_cov must have shape ({p}, {p}), found {cov.shape}"
                )
            object.__setattr__(self, "weight_cov", cov)

    def inverse(self, x: Array) -> Array:
        """The controller's command, shape (n, control_dim)."""
        c = self.controller
        u = c.command(x) if isinstance(c, InverseModel) else c(x)
        return np.asarray(u, dtype=float)

    def forward(self, x: Array, u: Array, dt: float) -> Array:
        """The model's next state ``f(x, u, w)``, shape (n, state_dim)."""
        return step_batch(self.model, x, u, self.weights)


def pair_from_forward_model(
    model: ForwardModel,
    w: ArrayLike,
    inverse: InverseModel | Callable[[Array], Array],
    *,
    sigma_i: float | None = None,
    sigma_f: float | None = None,
) -> ModelPair:
    """Couple a forward model (e.g. one learned in chapter 2) with an inverse model.

    Parameters
    ----------
    model : ForwardModel
    w : array_like, shape (param_dim,)
    inverse : InverseModel or callable, (n, d) -> (n, control_dim)
    sigma_i, sigma_f : float, optional
        See :class:`ModelPair`.

    Returns
    -------
    ModelPair
    """
    return ModelPair(model, np.asarray(w, dtype=float), inverse, sigma_i, sigma_f)


def linearise_pairs(
    pairs: Sequence[ModelPair],
    x: ArrayLike,
    u: ArrayLike,
    *,
    wrt: tuple[str, ...] = JACOBIANS,
) -> Linearisation:
    """Every pair's forward model linearised at every point ``(x_k, u_k)``, batched.

    Pairs that share one forward model (MOSAIC's modules) are linearised in one
    :func:`~mirrorsim.models.base.linearise_batch` over their stacked weights; pairs of
    different models one model at a time, in the pairs' order.

    Parameters
    ----------
    pairs : sequence of N ModelPair
    x : array_like, shape (K, state_dim)
    u : array_like, shape (K, control_dim)
    wrt : tuple of {"x", "u", "w"}
        The Jacobians wanted.

    Returns
    -------
    Linearisation
        Shapes (K, N, ...): column ``i`` is pair ``i``.
    """
    if not pairs:
        raise ValueError("linearise_pairs needs at least one pair")
    model = pairs[0].model
    if all(p.model is model for p in pairs):
        return linearise_batch(model, x, u, np.stack([p.weights for p in pairs]), wrt=wrt)
    parts = [linearise_batch(p.model, x, u, p.weights[None], wrt=wrt) for p in pairs]

    def joined(arrays: list[Array | None]) -> Array | None:
        present = [a for a in arrays if a is not None]
        return np.concatenate(present, axis=1) if len(present) == len(arrays) else None

    return Linearisation(
        np.concatenate([q.f0 for q in parts], axis=1),
        joined([q.jac_x for q in parts]),
        joined([q.jac_u for q in parts]),
        joined([q.jac_w for q in parts]),
    )


def propagate_pairs(
    pairs: Sequence[tuple[int, CoupledPair]],
    sigma_i: Array,
    sigma_f: Array,
    x_prev: Array,
    model: NDArray[np.int64],
    x_new: Array,
    dt: float,
    rng: np.random.Generator,
) -> None:
    """Overwrite ``x_new`` for the particles driven by Python pairs (in place, for the filter).

    For each ``(index, pair)``, its particles (``model == index``) get
    ``u = inverse(x) + sigma_i e1`` and ``x' = forward(x, u, dt) + sigma_f sqrt(dt / DT_REF) e2``
    (Eq. 3.9), ``e1``, ``e2`` standard normal of the command's and the state's shapes.

    Parameters
    ----------
    pairs : sequence of (int, CoupledPair)
    sigma_i, sigma_f : ndarray, shape (M,)
        The noises of all ``M`` models.
    x_prev : ndarray, shape (N, d)
    model : ndarray of int64, shape (N,)
    x_new : ndarray, shape (N, d)
        Changed in place on the pairs' rows.
    dt : float
    rng : numpy.random.Generator
    """
    for idx, pair in pairs:
        sel = np.flatnonzero(model == idx)
        if sel.size == 0:
            continue
        xp = x_prev[sel]
        u = np.asarray(pair.inverse(xp), dtype=float)
        u = u + sigma_i[idx] * rng.standard_normal(u.shape)
        noise = sigma_f[idx] * np.sqrt(dt / DT_REF) * rng.standard_normal(xp.shape)
        x_new[sel] = pair.forward(xp, u, dt) + noise
