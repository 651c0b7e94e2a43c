"""Repertoires from the hub's coupled pairs (:mod:`mirrorsim.models.pairs`, Table 3.1).

:func:`repertoire_from_pairs` compiles :class:`~mirrorsim.models.pairs.FieldPair` s into the
arrays the particle filter's kernels read and keeps any other
:class:`~mirrorsim.models.pairs.CoupledPair` (a forward model learned in chapter 2 with its
inverse model, for one) as a pair that the filter calls once per step; :func:`add_pair`
appends one more. What a pair hands the kernels, and its checks, are the hub's
(:func:`~mirrorsim.models.pairs.pair_kernel_row`): this module only places the rows in a
:class:`~mirrorsim.understand.repertoire_container.Repertoire`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from mirrorsim.models.pairs import CoupledPair, pair_kernel_row, stack_kernel_params
from mirrorsim.understand.repertoire_container import (
    DEFAULT_FIELD,
    Repertoire,
    check_repertoire,
)

__all__ = ["repertoire_from_pairs", "add_pair"]


def repertoire_from_pairs(
    labels: Sequence[str],
    pairs: Sequence[CoupledPair],
    *,
    start: ArrayLike,
    sigma_o: float = DEFAULT_FIELD.sigma_o,
    start_std: float = DEFAULT_FIELD.start_std,
    prior: ArrayLike | None = None,
    target: Sequence[str | None] | None = None,
    action: Sequence[str] | None = None,
) -> Repertoire:
    """A repertoire of ``M`` coupled pairs from the hub, :mod:`mirrorsim.models.pairs`.

    Field pairs (:class:`~mirrorsim.models.pairs.FieldPair`) become rows of the arrays
    that the filter's compiled kernels read; any other :class:`CoupledPair` (for example
    :func:`~mirrorsim.models.pairs.pair_from_forward_model` of a model learned in chapter
    2 and its inverse model) is kept in ``pairs`` and called by the filter once per step
    on its particles. Its noises are its ``sigma_i`` and ``sigma_f`` attributes
    (``sigma_f`` defaults to the table top's).

    Parameters
    ----------
    labels : sequence of str, length M
        Unique.
    pairs : sequence of CoupledPair, length M
    start : array_like, shape (d,)
        ``p(x_0)`` is ``N(start, start_std^2 I)`` (Eq. 3.8).
    sigma_o, start_std : float
        Observation noise; the spread of the initial state.
    prior : array_like, shape (M,), optional
        ``p(i | c)``, summing to 1; uniform if omitted.
    target, action : optional per-model annotations (default: None and the label).

    Returns
    -------
    Repertoire
    """
    labels = tuple(labels)
    M = len(labels)
    if len(pairs) != M:
        raise ValueError(f"{M} labels but {len(pairs)} pairs")
    if M == 0:
        raise ValueError("a repertoire needs at least one model")
    x0 = np.asarray(start, dtype=float).reshape(-1)
    rows, python = [], []
    for k, pair in enumerate(pairs):
        row, is_python = pair_kernel_row(
            pair, x0, label=labels[k], default_sigma_f=DEFAULT_FIELD.sigma_f
        )
        rows.append(row)
        if is_python:
            python.append((k, pair))
    arr = stack_kernel_params(rows)
    p = np.full(M, 1.0 / M) if prior is None else np.asarray(prior, dtype=float).reshape(M)
    rep = Repertoire(
        labels=labels,
        target=tuple(target) if target is not None else (None,) * M,
        action=tuple(action) if action is not None else labels,
        **arr._asdict(),
        prior=p,
        sigma_o=float(sigma_o),
        start=x0,
        start_std=float(start_std),
        pairs=tuple(python),
    )
    return check_repertoire(rep)


def add_pair(
    rep: Repertoire,
    label: str,
    pair: CoupledPair,
    *,
    sigma_i: float | None = None,
    sigma_f: float | None = None,
    prior_weight: float | None = None,
    target: str | None = None,
    action: str | None = None,
) -> Repertoire:
    """Append a coupled pair of :mod:`mirrorsim.models.pairs` as one more internal model.

    A :class:`~mirrorsim.models.pairs.FieldPair` joins the compiled arrays; any other pair
    is called by the filter once per step on its particles.

    Parameters
    ----------
    rep : Repertoire
    label : str
        Its (unique) label.
    pair : CoupledPair
        Batched ``inverse(x)`` and ``forward(x, u, dt)``.
    sigma_i, sigma_f : float, optional
        Command noise and state noise per 25-fps frame added around a Python pair; by
        default its ``sigma_i`` / ``sigma_f`` attributes (``sigma_f``: the table top's).
        A field pair carries its own.
    prior_weight : float, optional
        Its prior mass after the addition (the others are scaled by ``1 - prior_weight``);
        default ``1 / (M + 1)``.
    target, action : optional annotations (default None and the label).
    """
    M = rep.n_models
    w = 1.0 / (M + 1) if prior_weight is None else float(prior_weight)
    if not 0 < w < 1:
        raise ValueError("prior_weight must lie in (0, 1)")
    row, is_python = pair_kernel_row(
        pair,
        rep.start,
        label=label,
        default_sigma_f=DEFAULT_FIELD.sigma_f,
        sigma_i=sigma_i,
        sigma_f=sigma_f,
    )
    arr = stack_kernel_params([row])
    return check_repertoire(
        rep._replace(
            labels=(*rep.labels, label),
            target=(*rep.target, target),
            action=(*rep.action, action if action is not None else label),
            **{f: np.concatenate([getattr(rep, f), v]) for f, v in arr._asdict().items()},
            prior=np.concatenate([(1 - w) * rep.prior, [w]]),
            pairs=(*rep.pairs, (M, pair)) if is_python else rep.pairs,
        )
    )
