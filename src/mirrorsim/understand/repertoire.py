"""The observer's repertoire of coupled inverse-forward models (thesis Table 3.1, 3.4).

Each internal model ``i`` is a goal-directed inverse model ``p(u | x, i)`` (a potential
field with noise ``sigma_i``) coupled with the shared velocity forward model
``p(x_t | x_{t-1}, u, i) = N(x_{t-1} + dt u, sigma_f)``; the observation model is
``p(z | x) = N(x, sigma_o)``. A :class:`Repertoire` holds the parameters of all ``M`` models
in arrays, so that the particle filter's step vectorises over particles and models at
once; the context prior ``p(i | c)`` (3.2.2, 3.4.2) is the ``prior`` field.

The potential field of model ``i`` at the state ``x`` (``d`` = 2 or 3)::

    a(x)   = gain_i (goal_i - x) + k_i exp(-|x - o_i|^2 / (2 rho_i^2)) (x - o_i) / rho_i
    psi(x) = a(x) min(1, vmax_i / |a(x)|)

a saturated attraction to the goal and a Gaussian-bump repulsion from an imaginary
obstacle ``o_i`` placed in front of the target to force the side of the approach (3.4.2).
``stop`` has ``gain = k = 0``; ``down`` is attracted by the start position. Any
goal-directed model (goal, gain, noise), for example one learned from demonstrations,
fits the same arrays through :func:`goal_directed_repertoire`.

The internal models themselves live in :mod:`mirrorsim.models` (the hub): each model is a
coupled pair (:mod:`mirrorsim.models.pairs`), and what a pair hands the particle filter's
kernels, with its checks, is the hub's (:func:`~mirrorsim.models.pairs.pair_kernel_row`).
:func:`repertoire_from_pairs` compiles :class:`~mirrorsim.models.pairs.FieldPair` s into the
arrays the kernels read and keeps any other :class:`~mirrorsim.models.pairs.CoupledPair`
(a forward model learned in chapter 2 with its inverse model, for one) as a pair that the
filter calls once per step; :func:`build_repertoire`, :func:`goal_directed_repertoire` and
:func:`add_pair` all go through it.

This module gathers the names of four, split by concern, and re-exports them:

* :mod:`~mirrorsim.understand.repertoire_container`: the :class:`Repertoire` container, its
  check (:func:`check_repertoire`), the table top's :class:`FieldParams`, and what reads or
  recombines a repertoire (:func:`field_velocity`, :func:`with_prior`,
  :func:`concat_repertoires`, :func:`target_marginal`);
* :mod:`~mirrorsim.understand.repertoire_pairs`: :func:`repertoire_from_pairs`,
  :func:`add_pair`;
* :mod:`~mirrorsim.understand.repertoire_scene`: :func:`build_repertoire` from a scene
  (:func:`context_prior`, :func:`scene_field`) and :func:`goal_directed_repertoire`;
* :mod:`~mirrorsim.understand.repertoire_simulate`: :func:`simulate`.
"""

from __future__ import annotations

from mirrorsim.models.pairs import DT_REF, CoupledPair, FieldPair, KernelArrays, KernelParams
from mirrorsim.understand.repertoire_container import (
    DEFAULT_FIELD,
    FieldParams,
    Repertoire,
    check_repertoire,
    concat_repertoires,
    field_velocity,
    target_marginal,
    with_prior,
)
from mirrorsim.understand.repertoire_pairs import add_pair, repertoire_from_pairs
from mirrorsim.understand.repertoire_scene import (
    build_repertoire,
    context_prior,
    goal_directed_repertoire,
    scene_field,
)
from mirrorsim.understand.repertoire_simulate import simulate

__all__ = [
    "DT_REF",
    "DEFAULT_FIELD",
    "FieldParams",
    "Repertoire",
    "check_repertoire",
    "build_repertoire",
    "scene_field",
    "goal_directed_repertoire",
    "context_prior",
    "concat_repertoires",
    "with_prior",
    "field_velocity",
    "target_marginal",
    "simulate",
    "repertoire_from_pairs",
    "add_pair",
    "CoupledPair",
    "FieldPair",
    "KernelArrays",
    "KernelParams",
]
