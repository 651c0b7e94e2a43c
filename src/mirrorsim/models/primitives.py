"""Phase-indexed movement primitives as coupled inverse-forward pairs (thesis 3.3, Table 3.1; issue 9).

The linear attractor of Table 3.1 is a poor generative model of a recorded person (a
bell-shaped speed profile, a motion in place, a short move). A label's internal model here
is a *phase-indexed movement primitive* in the spirit of ProMPs and DMPs (Paraschos et al.
2013; Ijspeert et al. 2013), still a coupled inverse-forward pair (Table 3.1, Eq. 3.9):

* latent state: the component ``c`` of the label's mixture (``K`` mean paths ``mu_c(s)`` on
  ``P`` phase points), the phase ``s in [0, 1]``, the log speed ``l = log(ds/dt)``, the start
  offset ``d`` (where this hand starts, relative to the typical path's start), the goal offset
  ``f`` (where it ends, relative to the typical end) and the deviation ``r`` from the path;
* the hand ``x = mu_c(s) + (1 - b_c(s)) d + b_c(s) f + r``, ``b_c(s)`` the fraction of the
  mean path's length covered at phase ``s`` (:func:`progress_of`; 0 at the start, 1 at the
  end, ``b = 0`` for a motion in place, whose place offset ``d`` persists);
* inverse model: ``u = exp(l) (mu_c'(s) + b_c'(s) (f - d)) - g_c r``, the motor act that
  follows the primitive and pulls the deviation back; forward model ``x' = x + dt u``,
  ``s' = min(s + dt exp(l), 1)``; written for the deviation, an Ornstein-Uhlenbeck process
  ``r' = a r + w``, ``a = exp(-g_c dt)``, ``Var w = q_c^2 (1 - a^2) / (2 g_c)``, ``d' = d``,
  ``f' = f``; the log speed walks, ``l' = l + sigma_l sqrt(dt) n`` (the filter's setting).

:class:`PrimitiveModel` holds one label's parameters (what REPERTOIRE.json version 2
stores, :meth:`PrimitiveModel.to_dict`); :class:`PrimitivePair` is the model as a
:class:`~mirrorsim.models.pairs.CoupledPair` on the latent state packed in rows
(:func:`pack_latent`) and hands the phase-indexed particle filter
(:mod:`mirrorsim.understand.primitives`, Rao-Blackwellised over ``(d, f, r)``) its
parameters (:meth:`PrimitivePair.kernel_params`, stacked over labels by
:func:`stack_primitive_params`); :func:`path_at` and :func:`progress_at` are the
interpolation that filter and the learner (:mod:`mirrorsim.understand.primitive_learning`)
share.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "N_PHASE",
    "PRIMITIVE_KINDS",
    "PrimitiveModel",
    "PrimitiveParams",
    "PrimitivePair",
    "progress_of",
    "path_at",
    "progress_at",
    "pack_latent",
    "stack_primitive_params",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Phase points of a mean path.
N_PHASE = 50
#: The kinds of phase-indexed model: a primitive (K mean paths) or a motion in place.
PRIMITIVE_KINDS = ("primitive", "in-place")


class PrimitiveModel(NamedTuple):
    """One label's internal model: a mixture of phase-indexed mean paths and its noises.

    Attributes
    ----------
    label, target, action : str, str or None, str
    kind : {"primitive", "in-place"}
    means : ndarray, shape (K, P, d)
        Mean paths ``mu_c(s)`` at ``s = 0, 1/(P-1), ..., 1`` [m].
    weights : ndarray, shape (K,)
        Mixture weights, sum 1.
    log_rate_mean, log_rate_std : ndarray, shape (K,)
        Log-normal speed ``ds/dt`` [1/s] (1 / duration).
    dev_gain : float
        Pull ``g`` of the deviation back to the path [1/s].
    dev_q : float
        Diffusion ``q`` of the deviation [m / sqrt(s)].
    dev_init : float
        Std of the start offset ``d`` [m].
    goal_std : float
        Std of the goal offset ``f`` [m] (0 for a motion in place).
    heldout_loglik : float
        Mean held-out log-likelihood per frame of the chosen kind (NaN if not measured).
    candidates : dict
        ``"kind/K" -> held-out log-likelihood per frame`` of every candidate tried.
    n_trials, n_frames : int
    q_scale : ndarray, shape (P,), or None
        The deviation's diffusion along the phase, as a factor of ``dev_q`` (the per-phase
        spread of a ProMP, on the motor noise): ``q(s) = dev_q q_scale(s)``. None: constant
        (files before session 6).
    progress : ndarray, shape (K, P), or None
        ``b_c(s)`` learned from the recordings (how much of the start offset has given way
        to the goal offset at each phase point); None: the fraction of the mean path's
        length covered (:func:`progress_of`, files before session 6).
    """

    label: str
    target: str | None
    action: str
    kind: str
    means: Array
    weights: Array
    log_rate_mean: Array
    log_rate_std: Array
    dev_gain: float
    dev_q: float
    dev_init: float
    goal_std: float = 0.0
    heldout_loglik: float = math.nan
    candidates: Mapping[str, float] = {}
    n_trials: int = 0
    n_frames: int = 0
    q_scale: Array | None = None
    progress: Array | None = None

    def to_dict(self) -> dict[str, Any]:
        """The model as a REPERTOIRE.json (version 2) ``models`` entry (means rounded to 1 um)."""
        return {
            "label": self.label,
            "target": self.target,
            "action": self.action,
            "kind": self.kind,
            "components": [
                {
                    "weight": float(w),
                    "log_rate_mean": float(lm),
                    "log_rate_std": float(ls),
                    "mean": np.round(mu, 6).tolist(),
                    **({} if self.progress is None else {"progress": np.round(b, 4).tolist()}),
                }
                for w, lm, ls, mu, b in zip(
                    self.weights,
                    self.log_rate_mean,
                    self.log_rate_std,
                    self.means,
                    self.progress if self.progress is not None else self.means,
                    strict=True,
                )
            ],
            "deviation": {
                "gain": float(self.dev_gain),
                "q": float(self.dev_q),
                "initial_std": float(self.dev_init),
                "goal_std": float(self.goal_std),
                **(
                    {}
                    if self.q_scale is None
                    else {"q_scale": np.round(np.asarray(self.q_scale), 4).tolist()}
                ),
            },
            "heldout_loglik": None
            if not math.isfinite(self.heldout_loglik)
            else float(self.heldout_loglik),
            "candidates": {k: float(v) for k, v in self.candidates.items()},
            "n_trials": int(self.n_trials),
            "n_frames": int(self.n_frames),
        }


def progress_of(mu: Array) -> Array:
    """``b(s)``: the fraction of a path's length covered at each phase point.

    Parameters
    ----------
    mu : ndarray, shape (P, d)

    Returns
    -------
    ndarray, shape (P,)
        From 0 to 1; zeros if the path stays within 1 nm.
    """
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(mu, axis=0), axis=1))])
    out: Array = arc / arc[-1] if arc[-1] > 1e-9 else np.zeros(len(mu))
    return out


def _grid(phase: Array, P: int) -> tuple[IntArray, Array]:
    """Segment index ``k`` (0 .. P-2) and position ``a in [0, 1]`` in it of each phase."""
    f = np.clip(phase, 0.0, 1.0) * (P - 1)
    k = np.minimum(f.astype(np.int64), P - 2)
    return k, f - k


def path_at(means: Array, comp: IntArray, phase: Array) -> Array:
    """``mu_c(s)`` by linear interpolation on the phase grid.

    Parameters
    ----------
    means : ndarray, shape (C, P, d)
    comp : ndarray of int, shape (N,)
    phase : ndarray, shape (N,)
        Clipped to [0, 1].

    Returns
    -------
    ndarray, shape (N, d)
    """
    k, a = _grid(phase, means.shape[1])
    out: Array = (1.0 - a[:, None]) * means[comp, k] + a[:, None] * means[comp, k + 1]
    return out


def progress_at(progress: Array, comp: IntArray, phase: Array) -> Array:
    """``b_c(s)`` by linear interpolation on the phase grid.

    Parameters
    ----------
    progress : ndarray, shape (C, P)
    comp : ndarray of int, shape (N,)
    phase : ndarray, shape (N,)

    Returns
    -------
    ndarray, shape (N,)
    """
    k, a = _grid(phase, progress.shape[1])
    out: Array = (1.0 - a) * progress[comp, k] + a * progress[comp, k + 1]
    return out


class PrimitiveParams(NamedTuple):
    """What :class:`PrimitivePair` s hand the phase-indexed filter: their components.

    One pair's ``K`` components (:meth:`PrimitivePair.kernel_params`, ``comp_model`` all 0),
    or ``M`` pairs' ``C`` components stacked (:func:`stack_primitive_params`).

    Attributes
    ----------
    means : ndarray, shape (K, P, d)
        Mean paths on the filter's phase grid.
    progress : ndarray, shape (K, P)
        ``b_c(s)`` (zeros for a motion in place).
    comp_model : ndarray of int, shape (K,)
        The model (label) of each component.
    weights : ndarray, shape (K,)
        Mixture weights within each model (each model's sum 1).
    log_rate_mean, log_rate_std : ndarray, shape (K,)
    dev_gain, dev_q, dev_init, goal_std : ndarray, shape (K,)
        The model's deviation process, one entry per component.
    q_scale : ndarray, shape (K, P)
        ``q(s) / dev_q`` on the phase grid (ones where the model has none).
    """

    means: Array
    progress: Array
    comp_model: IntArray
    weights: Array
    log_rate_mean: Array
    log_rate_std: Array
    dev_gain: Array
    dev_q: Array
    dev_init: Array
    goal_std: Array
    q_scale: Array


def stack_primitive_params(params: Sequence[PrimitiveParams]) -> PrimitiveParams:
    """The parameters of ``M >= 1`` models stacked, ``comp_model`` the model's index.

    ValueError on none or on mean paths of different ``(P, d)`` grids.
    """
    if not params:
        raise ValueError("stack_primitive_params needs at least one model")
    grids = {p.means.shape[1:] for p in params}
    if len(grids) != 1:
        raise ValueError(f"the models' mean paths must share one (P, d) grid, found {grids}")
    comp_model = np.concatenate(
        [np.full(p.means.shape[0], i, dtype=np.int64) for i, p in enumerate(params)]
    )

    def cat(name: str) -> Array:
        out: Array = np.concatenate([np.asarray(getattr(p, name), dtype=float) for p in params])
        return out

    return PrimitiveParams(
        np.concatenate([p.means for p in params]),
        np.concatenate([p.progress for p in params]),
        comp_model,
        *(cat(f) for f in PrimitiveParams._fields[3:]),
    )


def pack_latent(comp: Any, phase: Any, log_rate: Any, offsets: Any) -> Array:
    """Latent states in the rows :class:`PrimitivePair` reads.

    Parameters
    ----------
    comp : array_like of int, shape (n,)
        Component within the label.
    phase, log_rate : array_like, shape (n,)
    offsets : array_like, shape (n, d, 3)
        ``d``, ``f`` and ``r`` per coordinate (the phase-indexed filter's Kalman means).

    Returns
    -------
    ndarray, shape (n, 3 + 3 d)
        ``[c, s, l, d_1..d_d, f_1..f_d, r_1..r_d]``.
    """
    off = np.asarray(offsets, dtype=float)
    n, d, _ = off.shape
    cols = [np.asarray(v, dtype=float).reshape(n, 1) for v in (comp, phase, log_rate)]
    return np.concatenate([*cols, *(off[:, :, j] for j in range(3))], axis=1)


@dataclass(frozen=True)
class PrimitivePair:
    """A phase-indexed movement primitive as a coupled inverse-forward pair (Table 3.1).

    A :class:`~mirrorsim.models.pairs.CoupledPair` on latent rows (:func:`pack_latent`,
    width ``3 + 3 d``): :meth:`inverse` is the primitive's motor command, :meth:`forward`
    the velocity forward model ``x' = x + dt u`` with the phase advanced and the hand
    re-expressed in the latent coordinates. The phase-indexed filter does not call them per
    particle: it reads :meth:`kernel_params` and propagates the offsets in closed form (the
    deviation's exact Ornstein-Uhlenbeck step, of which :meth:`forward` with
    ``u = inverse(x)`` is the Euler step; tested).

    Parameters
    ----------
    model : PrimitiveModel
    """

    model: PrimitiveModel

    @property
    def dim(self) -> int:
        """The hand's dimension ``d``."""
        return int(self.model.means.shape[2])

    def _unpack(self, x: Array) -> tuple[IntArray, Array, Array, Array, Array, Array]:
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        d = self.dim
        if xa.shape[1] != 3 + 3 * d:
            raise ValueError(f"latent rows must have {3 + 3 * d} columns, found {xa.shape[1]}")
        comp = xa[:, 0].astype(np.int64)
        K = self.model.means.shape[0]
        if np.any((comp < 0) | (comp >= K)):
            raise ValueError(f"latent components must lie in 0..{K - 1}")
        return (
            comp,
            xa[:, 1],
            xa[:, 2],
            xa[:, 3 : 3 + d],
            xa[:, 3 + d : 3 + 2 * d],
            xa[:, 3 + 2 * d :],
        )

    def _progress(self) -> Array:
        m = self.model
        if m.kind == "in-place":
            return np.zeros(m.means.shape[:2])
        if m.progress is not None:
            return np.asarray(m.progress, dtype=float)
        return np.stack([progress_of(mu) for mu in m.means])

    def hand(self, x: Array) -> Array:
        """The hand ``mu_c(s) + (1 - b_c(s)) d + b_c(s) f + r``, shape (n, d)."""
        comp, s, _, d0, f0, r = self._unpack(x)
        b = progress_at(self._progress(), comp, s)[:, None]
        out: Array = path_at(self.model.means, comp, s) + (1.0 - b) * d0 + b * f0 + r
        return out

    def inverse(self, x: Array) -> Array:
        """``u = exp(l) (mu_c'(s) + b_c'(s) (f - d)) - g r``, shape (n, d) (0 speed at ``s = 1``)."""
        comp, s, lr, d0, f0, r = self._unpack(x)
        means, prog = self.model.means, self._progress()
        P = means.shape[1]
        k, _ = _grid(s, P)
        dmu = (means[comp, k + 1] - means[comp, k]) * (P - 1)
        db = (prog[comp, k + 1] - prog[comp, k]) * (P - 1)
        rate = np.where(s < 1.0, np.exp(lr), 0.0)[:, None]
        out: Array = rate * (dmu + db[:, None] * (f0 - d0)) - self.model.dev_gain * r
        return out

    def forward(self, x: Array, u: Array, dt: float) -> Array:
        """The next latent rows: ``s' = min(s + dt exp(l), 1)``, the hand moved by ``dt u``.

        ``c``, ``l``, ``d`` and ``f`` stay; ``r'`` is what puts the hand at ``x + dt u``.
        Shape (n, 3 + 3 d).
        """
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        comp, s, lr, d0, f0, _ = self._unpack(xa)
        moved = self.hand(xa) + dt * np.asarray(u, dtype=float)
        s1 = np.minimum(s + dt * np.exp(lr), 1.0)
        b = progress_at(self._progress(), comp, s1)[:, None]
        r1 = moved - path_at(self.model.means, comp, s1) - (1.0 - b) * d0 - b * f0
        out: Array = np.concatenate([xa[:, :1], s1[:, None], xa[:, 2:3], d0, f0, r1], axis=1)
        return out

    def kernel_params(self, n_phase: int | None = None) -> PrimitiveParams:
        """The parameters of this pair in the phase-indexed filter's terms.

        Parameters
        ----------
        n_phase : int, optional
            The filter's phase grid ``P``; mean paths on another grid are resampled to it
            (linear interpolation). Default: the model's own.
        """
        m = self.model
        K, P0, _ = m.means.shape
        P = P0 if n_phase is None else int(n_phase)
        means = []
        for mu in m.means:
            if mu.shape[0] != P:  # resample to the common phase grid
                s0 = np.linspace(0, 1, mu.shape[0])
                mu = np.stack(
                    [np.interp(np.linspace(0, 1, P), s0, mu[:, j]) for j in range(mu.shape[1])], 1
                )
            means.append(mu)
        mus = np.stack(means)
        if m.kind == "in-place":
            prog = np.zeros((K, P))
        elif m.progress is not None:
            s0 = np.linspace(0, 1, np.shape(m.progress)[1])
            prog = np.stack([np.interp(np.linspace(0, 1, P), s0, b) for b in m.progress])
        else:
            prog = np.stack([progress_of(mu) for mu in mus])

        def each(v: float) -> Array:
            return np.full(K, v, dtype=float)

        return PrimitiveParams(
            mus,
            prog,
            np.zeros(K, dtype=np.int64),
            np.asarray(m.weights, dtype=float),
            np.asarray(m.log_rate_mean, dtype=float),
            np.asarray(m.log_rate_std, dtype=float),
            each(m.dev_gain),
            each(m.dev_q),
            each(m.dev_init),
            each(m.goal_std),
            np.ones((K, P))
            if m.q_scale is None
            else np.broadcast_to(
                np.interp(
                    np.linspace(0, 1, P), np.linspace(0, 1, len(m.q_scale)), np.asarray(m.q_scale)
                ),
                (K, P),
            ).copy(),
        )
