"""Acting with all the models (2.5.3): online responsibilities and the gated command (Eq. 2.71-2.74)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.gaussian import (
    Moment,
    batch_condition_linear,
    batch_logpdf,
    moment_match,
    symmetrize,
)
from mirrorsim.learn.mosaic.factor import _logsumexp
from mirrorsim.models.base import ForwardModel

Array = NDArray[np.float64]


# --------------------------------------------------------------------------- online use


class Responsibilities(NamedTuple):
    """Online responsibilities of one step (Eq. 2.64-2.67).

    Attributes
    ----------
    responsibilities : ndarray, shape (N,)
        ``lambda_{t-1}^i``.
    log_weights : ndarray, shape (N,)
        ``log pbar_i + log N(xbar_t | xbar_{i,t}, Lambda^i)``.
    predictions : ndarray, shape (N, d)
        ``xbar_{i,t}`` (Eq. 2.64).
    innovations_cov : ndarray, shape (N, d, d)
        ``Lambda^i`` (Eq. 2.65).
    """

    responsibilities: Array
    log_weights: Array
    predictions: Array
    innovations_cov: Array


def filter_responsibilities(
    model: ForwardModel,
    weights: Sequence[Moment],
    x_prev: Moment,
    u: ArrayLike,
    x_next: Moment,
    log_prior: ArrayLike,
    C: ArrayLike,
) -> Responsibilities:
    """Online responsibilities of one step from its two state estimates (Eq. 2.64-2.67).

    ``lambda_i ∝ pbar_i N(xbar_t | xbar_{i,t}, Lambda^i)`` with ``xbar_{i,t} =
    f(xbar_{t-1}, u, wbar_i)`` and ``Lambda^i = C + J_x L_{t-1} J_x^T + J_w L_w J_w^T +
    L_t``, written directly and batched over the models (the same numbers as
    :func:`tilted_components` with these beliefs as cavities; tested). This is what a
    controller that cannot wait for EP uses: ``x_prev``, ``x_next`` are e.g. the observed
    outputs with their noise; the next step's prior is ``lambda A`` for a sticky chain.
    """
    u = np.atleast_1d(np.asarray(u, dtype=float))
    C = np.asarray(C, dtype=float)
    log_prior = np.asarray(log_prior, dtype=float)
    preds = np.stack([np.asarray(model.step(x_prev.mean, u, w.mean), float) for w in weights])
    jx = np.stack([np.asarray(model.jac_x(x_prev.mean, u, w.mean), float) for w in weights])
    jw = np.stack([np.asarray(model.jac_w(x_prev.mean, u, w.mean), float) for w in weights])
    wc = np.stack([w.cov for w in weights])
    lam_cov = symmetrize(
        C
        + jx @ x_prev.cov @ np.swapaxes(jx, -1, -2)
        + jw @ wc @ np.swapaxes(jw, -1, -2)
        + x_next.cov
    )
    log_z = batch_logpdf(x_next.mean, preds, lam_cov)
    log_w = log_prior + log_z
    return Responsibilities(np.exp(log_w - _logsumexp(log_w)), log_w, preds, lam_cov)


class Command(NamedTuple):
    """The command of all the models together (Eq. 2.74).

    Attributes
    ----------
    u : Moment
        Moment-matched posterior over the command; ``u.mean`` is what is sent.
    responsibilities : ndarray, shape (N,)
        ``lambda_i`` that gated each inverse model's contribution.
    commands : ndarray, shape (N, m)
        What each paired inverse model alone would command.
    """

    u: Moment
    responsibilities: Array
    commands: Array


def mosaic_command(
    model: ForwardModel,
    weights: Sequence[ArrayLike],
    log_prior: ArrayLike,
    x: Moment,
    u_prior: Moment,
    target: Moment,
    C: ArrayLike,
) -> Command:
    """Control with all the models: the responsibility-weighted command (Eq. 2.71-2.74).

    For each model ``i`` the next state, linearised in ``u`` about the prior mean
    ``ubar`` (Eq. 2.72), is ``xbar_{i,t} = f(x^, ubar, w_i) + J_{i,u} (u - ubar)`` with
    covariance ``Lambda^i = C + J_x Lambda_x J_x^T + J_u Lambda_u J_u^T + Lambda_{x_t}``
    (Eq. 2.73), ``Lambda_{x_t}`` the covariance of the desired state. Conditioning
    ``u ~ N(ubar, Lambda_u)`` on the desired state gives each inverse model's command
    ``u_i = ubar + Lambda_u J_u^T (Lambda^i)^-1 (x*_t - xbar_{i,t})`` (the step of
    :func:`mirrorsim.gaussian.condition_linear`, batched over the models; tested); the responsibilities
    ``lambda_i ∝ pbar_i N(x*_t | xbar_{i,t}, Lambda^i)`` weight them, and the moment-matched
    mixture has mean ``ubar + sum_i lambda_i (u_i - ubar)``: Eq. 2.74 with its sign
    corrected (see the module notes).

    Parameters
    ----------
    model : ForwardModel
    weights : sequence of N arrays, shape (p,)
        Parameter means of the models.
    log_prior : array_like, shape (N,)
        ``log pbar_i``: the current context belief (e.g. the filtered responsibilities
        pushed through the sticky chain).
    x : Moment, dimension d
        Belief over the current state ``x_{t-1}``.
    u_prior : Moment, dimension m
        Control prior ``N(ubar, Lambda_u)`` (Eq. 2.71), e.g. ``ubar = u_{t-2}`` (Eq. 2.15).
    target : Moment, dimension d
        Desired next state ``x*_t`` with its tolerance ``Lambda_{x_t}``.
    C : array_like, shape (d, d)

    Returns
    -------
    Command
    """
    C = np.asarray(C, dtype=float)
    log_prior = np.asarray(log_prior, dtype=float)
    ws = [np.asarray(w, dtype=float) for w in weights]
    ub = u_prior.mean
    f0 = np.stack([np.asarray(model.step(x.mean, ub, w), float) for w in ws])  # (N, d)
    jx = np.stack([np.asarray(model.jac_x(x.mean, ub, w), float) for w in ws])
    ju = np.stack([np.asarray(model.jac_u(x.mean, ub, w), float) for w in ws])  # (N, d, m)
    # Lambda^i (Eq. 2.73) and the gain Lambda_u J_u^T (Lambda^i)^-1 of each inverse model:
    # u ~ N(ubar, Lambda_u) conditioned on x*_t = f0 + J_u (u - ubar) + noise, batched over
    # the models (the Kalman step of mirrorsim.gaussian.condition_linear).
    noise = C + jx @ x.cov @ np.swapaxes(jx, -1, -2) + target.cov
    ub_n = np.broadcast_to(ub, (len(ws), ub.shape[0]))
    step = batch_condition_linear(
        ub_n, u_prior.cov, ju, f0 - np.einsum("idm,m->id", ju, ub), noise, target.mean
    )
    cmds, covs, log_z = step.mean, step.cov, step.log_likelihood
    log_w = log_prior + log_z
    lam = np.exp(log_w - _logsumexp(log_w))
    posts = [Moment(cmds[i], covs[i]) for i in range(len(ws))]
    return Command(moment_match(lam, posts), lam, cmds)
