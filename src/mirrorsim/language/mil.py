"""Semantic clustering as multiple-instance learning (thesis 4.3.1, Eq. 4.1-4.2).

For one word and one feature channel the learner sees *bags*: the objects of each scene in
which the word was said, each object an instance ``x_ni`` with a salience prior ``phi_ni``
from joint attention. Two Gaussians are estimated:

* the **background** ``theta^- = (mu^-, Sigma^-)`` from negative bags (scenes where the word
  was not said), keeping only bags whose salience is concentrated on few objects, as the
  thesis asks, and weighting each instance by its salience (:func:`fit_background`);
* the **positive** category ``theta^+`` by EM over the hidden 1-of-I variable ``z`` that says
  which instance of each positive bag is the word's referent (:func:`fit_positive`).

ERRATA, Eq. 4.2 (confirmed): the printed factor ``1 - N(x_j | theta^-)`` is one minus a
*density*; it can be negative (a density may exceed 1), so the "likelihood" is not one. We
replace it by the posterior probability that ``x_j`` is *not* background,

    q_j = pi^+ N(x_j | theta^+) / (pi^+ N(x_j | theta^+) + pi^- N(x_j | theta^-)),

which lies in [0, 1] (``pi^- = background_prior``), so that

    log p(x | z_j) = log N(x_j | theta^+) + log q_j + sum_{i != j} log N(x_i | theta^-).

The Diverse-Density reading of the thesis is kept: an instance scores high when it is close
to the positive concept, far from the background, and the *other* instances of its bag look
like background.

ERRATA, the mu^+ / Sigma^+ updates (confirmed): the thesis uses per bag only the instance of
largest responsibility, weighted by that responsibility (``m_step="max"``, the default); the
covariance needs the outer product ``(x - mu)(x - mu)^T`` (the printed form drops the
transpose). ``m_step="soft"`` gives the ordinary EM update over all instances.

Because the thesis's M-step is a weighted hard assignment, the tracked objective
``sum_n log sum_j phi_nj p(x_n | z_j)`` is not guaranteed to rise at every step; EM stops when
its relative change falls below ``tol`` (``converged``) or after ``max_iter`` iterations.

:class:`MILGaussian` wraps the same EM as a scikit-learn style multiple-instance classifier
(bags in, bag labels out) so that it can be benchmarked on MUSK1.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_triangular
from scipy.optimize import minimize
from scipy.special import expit, log_expit

from mirrorsim.gaussian import Moment, cholesky, symmetrize

__all__ = [
    "COVARIANCE_TYPES",
    "MILFit",
    "PaddedBags",
    "pad_bags",
    "concentrated",
    "weighted_gaussian",
    "fit_background",
    "gaussian_logpdf_padded",
    "bag_log_likelihoods",
    "fit_positive",
    "attended_score",
    "held_out_lift",
    "diverse_density",
    "fit_positive_dd",
    "MILGaussian",
    "read_musk1",
]

Array = NDArray[np.float64]

COVARIANCE_TYPES = ("full", "diag", "shrunk", "spherical")


class PaddedBags(NamedTuple):
    """Bags of different sizes stacked into one padded array (for vectorised EM).

    Attributes
    ----------
    x : ndarray, shape (n_bags, max_size, d)
        Instances; padded slots hold zeros.
    mask : ndarray of bool, shape (n_bags, max_size)
        True where an instance exists.
    log_prior : ndarray, shape (n_bags, max_size)
        ``log phi_ni`` (the salience prior, normalised per bag); ``-inf`` on padding.
    """

    x: Array
    mask: NDArray[np.bool_]
    log_prior: Array


class MILFit(NamedTuple):
    """Result of :func:`fit_positive`.

    Attributes
    ----------
    positive : Moment
        The positive Gaussian ``theta^+``.
    responsibilities : ndarray, shape (n_bags, max_size)
        ``gamma(z_ni)`` of the last E-step (zeros on padding).
    n_iter : int
    converged : bool
    objective : ndarray, shape (n_iter,)
        ``sum_n log sum_j phi_nj p(x_n | z_j)`` after each E-step.
    """

    positive: Moment
    responsibilities: Array
    n_iter: int
    converged: bool
    objective: Array


def pad_bags(bags: Sequence[ArrayLike], priors: Sequence[ArrayLike] | None = None) -> PaddedBags:
    """Stack bags of instances (each (n_i, d)) with their priors (each (n_i,)).

    Priors are normalised per bag; ``None`` means uniform. A bag with an all-zero prior
    gets a uniform one.
    """
    arrs = [np.atleast_2d(np.asarray(b, dtype=float)) for b in bags]
    if not arrs:
        raise ValueError("expected at least one bag, found none")
    d = arrs[0].shape[1]
    for i, a in enumerate(arrs):
        if a.ndim != 2 or a.shape[1] != d or a.shape[0] == 0:
            raise ValueError(
                f"bag {i}: expected a non-empty array of shape (n, {d}), found {a.shape}"
            )
    size = max(a.shape[0] for a in arrs)
    n = len(arrs)
    x = np.zeros((n, size, d))
    mask = np.zeros((n, size), dtype=bool)
    log_prior = np.full((n, size), -np.inf)
    for i, a in enumerate(arrs):
        k = a.shape[0]
        x[i, :k] = a
        mask[i, :k] = True
        p = (
            np.full(k, 1.0 / k)
            if priors is None
            else np.asarray(priors[i], dtype=float).reshape(-1)
        )
        if p.shape != (k,):
            raise ValueError(f"bag {i}: expected a prior of shape ({k},), found {p.shape}")
        if np.any(p < 0) or not np.all(np.isfinite(p)):
            raise ValueError(f"bag {i}: expected a finite non-negative prior, found {p.tolist()}")
        s = p.sum()
        p = p / s if s > 0 else np.full(k, 1.0 / k)
        with np.errstate(divide="ignore"):
            log_prior[i, :k] = np.log(p)
    return PaddedBags(x, mask, log_prior)


def concentrated(salience: ArrayLike, top_k: int = 2, mass: float = 0.8) -> bool:
    """Whether a bag's salience is concentrated on few objects (thesis 4.3.1, negative bags).

    True when the ``top_k`` most salient objects carry at least ``mass`` of the salience.
    """
    s = np.sort(np.asarray(salience, dtype=float).reshape(-1))[::-1]
    tot = s.sum()
    if tot <= 0:
        return False
    return bool(s[:top_k].sum() / tot >= mass)


def _regularise(cov: Array, covariance_type: str, reg_covar: float, shrinkage: float) -> Array:
    d = cov.shape[0]
    if covariance_type == "diag":
        cov = np.diag(np.diagonal(cov))
    elif covariance_type == "spherical":
        cov = np.eye(d) * (np.trace(cov) / d)
    elif covariance_type == "shrunk":
        # Shrink toward the diagonal (a Ledoit-Wolf style target with a fixed intensity).
        cov = (1.0 - shrinkage) * cov + shrinkage * np.diag(np.diagonal(cov))
    return symmetrize(cov + reg_covar * np.eye(d))


def weighted_gaussian(
    x: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    covariance_type: str = "full",
    reg_covar: float = 1e-6,
    shrinkage: float = 0.1,
) -> Moment:
    """Weighted maximum-likelihood Gaussian (thesis 4.3.1, background and positive updates).

    ``mu = sum_n w_n x_n / N``, ``Sigma = sum_n w_n (x_n - mu)(x_n - mu)^T / N + reg I``,
    ``N = sum_n w_n``.

    Parameters
    ----------
    x : array_like, shape (n, d)
    weights : array_like, shape (n,), optional
        Non-negative; uniform when omitted.
    covariance_type : {"full", "diag", "shrunk", "spherical"}
    reg_covar : float
        Added to the diagonal so the covariance stays positive definite.
    shrinkage : float
        Intensity toward the diagonal for ``"shrunk"``.
    """
    xa = np.atleast_2d(np.asarray(x, dtype=float))
    w = np.ones(len(xa)) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    tot = float(w.sum())
    if len(xa) == 0 or tot <= 0:
        raise ValueError("weighted_gaussian: expected at least one instance with positive weight")
    mu = w @ xa / tot
    diff = xa - mu
    cov = (w[:, None] * diff).T @ diff / tot  # ERRATA: the outer product needs the transpose.
    return Moment(mu, _regularise(cov, covariance_type, reg_covar, shrinkage))


def fit_background(
    bags: Sequence[ArrayLike],
    saliences: Sequence[ArrayLike] | None = None,
    *,
    top_k: int = 2,
    mass: float = 0.8,
    weight_by_salience: bool = True,
    covariance_type: str = "full",
    reg_covar: float = 1e-6,
    shrinkage: float = 0.1,
) -> Moment:
    """Background Gaussian ``theta^-`` from negative bags (thesis 4.3.1).

    Only bags whose salience is :func:`concentrated` are used (the thesis: "select examples
    where the degree of salience is concentrated on few objects only"); if none qualifies,
    all bags are used. With ``weight_by_salience`` each instance counts with its salience
    (the background then models what *other* descriptions referred to); without it every
    instance counts once, the thesis's plain ML formula.

    Parameters
    ----------
    bags : sequence of array_like, each (n_i, d)
    saliences : sequence of array_like, each (n_i,), optional
    """
    if len(bags) == 0:
        raise ValueError("fit_background: expected at least one negative bag, found none")
    if saliences is None:
        saliences = [np.full(len(b), 1.0 / len(b)) for b in bags]
    keep = [i for i, s in enumerate(saliences) if concentrated(s, top_k, mass)]
    if not keep:
        keep = list(range(len(bags)))
    xs = np.concatenate([np.atleast_2d(np.asarray(bags[i], dtype=float)) for i in keep])
    if weight_by_salience:
        ws = np.concatenate(
            [np.asarray(saliences[i], dtype=float) / np.sum(saliences[i]) for i in keep]
        )
    else:
        ws = np.ones(len(xs))
    return weighted_gaussian(
        xs, ws, covariance_type=covariance_type, reg_covar=reg_covar, shrinkage=shrinkage
    )


def gaussian_logpdf_padded(x: Array, g: Moment) -> Array:
    """``log N(x | g)`` for x of shape (..., d), any leading shape."""
    d = g.mean.shape[0]
    flat = x.reshape(-1, d)
    var = np.diagonal(g.cov)
    if np.count_nonzero(g.cov - np.diag(var)) == 0:
        # Diagonal covariance: elementwise, no factorisation (MUSK1's 166 features).
        z2 = np.sum((flat - g.mean) ** 2 / var, axis=1)
        out = -0.5 * (z2 + d * np.log(2.0 * np.pi) + np.sum(np.log(var)))
        return out.reshape(x.shape[:-1])
    try:
        L = np.linalg.cholesky(g.cov)
    except np.linalg.LinAlgError:
        L = cholesky(g.cov)  # symmetrised, with jitter
    # A plain solve: for d <= 4 it is several times faster than scipy's triangular solve.
    z = (
        np.linalg.solve(L, (flat - g.mean).T)
        if d <= 8
        else solve_triangular(L, (flat - g.mean).T, lower=True)
    )
    out = -0.5 * (np.sum(z * z, axis=0) + d * np.log(2.0 * np.pi)) - np.sum(np.log(np.diagonal(L)))
    return out.reshape(x.shape[:-1])


def bag_log_likelihoods(
    bags: PaddedBags, positive: Moment, background: Moment, background_prior: float = 0.5
) -> Array:
    """``log p(x_n | z_nj)`` of the well-defined Eq. 4.2, shape (n_bags, max_size).

    ``log N(x_j|+) + log q_j + sum_{i != j} log N(x_i|-)``, with ``q_j`` the posterior
    probability that ``x_j`` is not background (see the module docstring); ``-inf`` on
    padding.
    """
    lp = gaussian_logpdf_padded(bags.x, positive)
    lb = gaussian_logpdf_padded(bags.x, background)
    log_pos = np.log1p(-background_prior) + lp
    log_bg = np.log(background_prior) + lb
    log_q = log_pos - np.logaddexp(log_pos, log_bg)
    lb_sum = np.sum(np.where(bags.mask, lb, 0.0), axis=1, keepdims=True)
    out = lp + log_q - lb + lb_sum
    return np.where(bags.mask, out, -np.inf)


def _logsumexp_rows(a: Array) -> Array:
    """``log sum exp`` over the last axis of a 2-D array, shape (n, 1) (``-inf`` entries
    allowed); what ``scipy.special.logsumexp(a, axis=1, keepdims=True)`` computes, without
    its per-call overhead (a third of the learner's time on small bags)."""
    m = np.max(a, axis=1, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(a - m), axis=1, keepdims=True)) + m


def _e_step(
    bags: PaddedBags, positive: Moment, background: Moment, background_prior: float
) -> tuple[Array, float]:
    ll = bag_log_likelihoods(bags, positive, background, background_prior)
    joint = bags.log_prior + ll
    norm = _logsumexp_rows(joint)
    gamma = np.where(bags.mask, np.exp(joint - norm), 0.0)
    return gamma, float(np.sum(norm))


def _m_step(bags: PaddedBags, gamma: Array, m_step: str, cov_kw: dict) -> Moment:
    if m_step == "max":
        best = np.argmax(gamma, axis=1)
        rows = np.arange(len(best))
        return weighted_gaussian(bags.x[rows, best], gamma[rows, best], **cov_kw)
    d = bags.x.shape[2]
    return weighted_gaussian(bags.x.reshape(-1, d), gamma.reshape(-1), **cov_kw)


def fit_positive(
    bags: PaddedBags,
    background: Moment,
    *,
    init: Moment | None = None,
    background_prior: float = 0.5,
    m_step: str = "max",
    max_iter: int = 100,
    tol: float = 1e-6,
    covariance_type: str = "full",
    reg_covar: float = 1e-6,
    shrinkage: float = 0.1,
) -> MILFit:
    """EM for the positive Gaussian over which instance of each bag is positive (4.3.1).

    E-step: ``gamma(z_ni) = phi_ni p(x_n | z_ni) / sum_j phi_nj p(x_n | z_nj)`` with the
    well-defined Eq. 4.2 (:func:`bag_log_likelihoods`), in log space.
    M-step (``"max"``, the thesis): per bag the instance ``i* = argmax_i gamma(z_ni)``,
    weighted by ``gamma(z_ni*)``: ``mu^+ = sum_n g_n x_ni* / N``,
    ``Sigma^+ = sum_n g_n (x_ni* - mu^+)(x_ni* - mu^+)^T / N``, ``N = sum_n g_n``.

    Parameters
    ----------
    bags : PaddedBags
        Positive bags with their salience priors.
    background : Moment
        ``theta^-`` from :func:`fit_background`.
    init : Moment, optional
        Starting ``theta^+``; by default the first M-step uses ``gamma = phi`` (the
        salience alone).
    """
    cov_kw = {"covariance_type": covariance_type, "reg_covar": reg_covar, "shrinkage": shrinkage}
    positive = init if init is not None else _m_step(bags, np.exp(bags.log_prior), m_step, cov_kw)
    objective: list[float] = []
    converged = False
    gamma = np.exp(bags.log_prior)
    for _ in range(max_iter):
        gamma, obj = _e_step(bags, positive, background, background_prior)
        objective.append(obj)
        if len(objective) > 1 and abs(objective[-1] - objective[-2]) <= tol * max(
            1.0, abs(objective[-1])
        ):
            converged = True
            break
        positive = _m_step(bags, gamma, m_step, cov_kw)
    return MILFit(positive, gamma, len(objective), converged, np.asarray(objective))


def attended_score(
    bags: PaddedBags, positive: Moment, background: Moment, background_prior: float = 0.5
) -> Array:
    """Per bag, the probability that the *attended* instance fits the positive concept.

    ``s_n = sum_i phi_ni q_ni`` with ``q = pi+ N(x|+) / (pi+ N(x|+) + pi- N(x|-))`` (the
    well-defined factor of Eq. 4.2) and ``phi`` the salience prior; shape (n_bags,).
    """
    q = 1.0 / (
        1.0 + np.exp(-np.clip(_log_odds(bags.x, positive, background, background_prior), -50, 50))
    )
    return np.sum(np.where(bags.mask, np.exp(bags.log_prior) * q, 0.0), axis=1)


def held_out_lift(
    positive_bags: PaddedBags,
    negative_bags: PaddedBags | None,
    background: Moment,
    init: Moment,
    *,
    within: bool = True,
    n_folds: int = 5,
    background_prior: float = 0.5,
    max_iter: int = 50,
    tol: float = 1e-6,
    reg_covar: float = 1e-6,
) -> tuple[float, float]:
    """Whether the objects pointed at when a word is said fit its concept more than others.

    Cross-situational evidence that does not depend on the phrasing. A word that names a
    category of the channel is said when the attended object is of that category; a
    function word is said whatever the attended object is. The MIL EM finds a tight concept
    for *any* word whose bags all hold some object of a category (with 3-6 objects a bag,
    almost every word), so the concept is fitted on some of the word's bags and tested on
    the others: the positive bags are split in ``n_folds`` folds (alternately, in order);
    each fold is scored with the concept :func:`fit_positive` fits to the other folds
    (started at ``init``, the fit on all bags), so the EM's own choice of the best instance
    in each bag does not count.

    ``within=True`` (the default): per held-out bag, the attended score
    (:func:`attended_score`, the salience-weighted ``q``) minus the bag's mean ``q`` over
    all its objects, a paired test inside each scene: with no pointing the salience is
    uniform and the difference 0 (such bags, and bags of one object, are left out). It
    needs no negative bags, so a word said only sometimes ("big" for some of the big
    objects) is not weakened by the unnamed objects of its category elsewhere.
    ``within=False``: the held-out attended scores of the positive bags against those of
    ``negative_bags`` (scored with every fold's concept, averaged).

    Returns
    -------
    lift : float
        The mean difference.
    z : float
        ``within``: ``lift / (sd / sqrt(n))`` over the informative bags; otherwise
        ``lift / sqrt(s^2 (1 / n+ + 1 / n-))`` with ``s^2`` the pooled variance. 0 with
        fewer than 4 informative positive bags (or 2 negative bags).
    """
    prior = np.exp(positive_bags.log_prior)
    n_obj = positive_bags.mask.sum(axis=1)
    spread = np.where(positive_bags.mask, prior, np.nan)
    informative = (n_obj > 1) & (np.nanmax(spread, axis=1) - np.nanmin(spread, axis=1) > 1e-9)
    n_pos = len(positive_bags.x)
    if within and informative.sum() < 4:
        return 0.0, 0.0
    if not within and (n_pos < 2 or negative_bags is None or len(negative_bags.x) < 2):
        return 0.0, 0.0
    k = int(max(2, min(n_folds, n_pos)))
    fold = np.arange(n_pos) % k
    held = np.zeros(n_pos)
    neg = None if within or negative_bags is None else np.zeros(len(negative_bags.x))
    for f in range(k):
        a, b = np.flatnonzero(fold != f), np.flatnonzero(fold == f)
        if not len(b):
            continue
        part = PaddedBags(positive_bags.x[a], positive_bags.mask[a], positive_bags.log_prior[a])
        other = PaddedBags(positive_bags.x[b], positive_bags.mask[b], positive_bags.log_prior[b])
        fit = fit_positive(
            part,
            background,
            init=init,
            background_prior=background_prior,
            max_iter=max_iter,
            tol=tol,
            reg_covar=reg_covar,
        )
        held[b] = attended_score(other, fit.positive, background, background_prior)
        if within:
            q = 1.0 / (
                1.0
                + np.exp(
                    -np.clip(
                        _log_odds(other.x, fit.positive, background, background_prior), -50, 50
                    )
                )
            )
            held[b] -= np.sum(np.where(other.mask, q, 0.0), axis=1) / np.maximum(n_obj[b], 1)
        elif neg is not None:
            neg += attended_score(negative_bags, fit.positive, background, background_prior) / k
    if within:
        d = held[informative]
        lift = float(d.mean())
        sd = float(d.std(ddof=1))
        return lift, float(lift / max(sd / np.sqrt(len(d)), 1e-12))
    assert neg is not None
    lift = float(held.mean() - neg.mean())
    s2 = float(np.var(np.concatenate([held, neg])))
    z = lift / np.sqrt(max(s2, 1e-12) * (1.0 / n_pos + 1.0 / len(neg)))
    return lift, float(z)


def _log1m_exp(a: Array) -> Array:
    """``log(1 - exp(a))`` for ``a <= 0``, accurate at both ends."""
    a = np.minimum(a, -1e-300)
    return np.where(a > -np.log(2.0), np.log(-np.expm1(a)), np.log1p(-np.exp(a)))


def _log_odds(x: Array, positive: Moment, background: Moment, background_prior: float) -> Array:
    """Instance log-odds ``f = log pi^+ N(x|+) - log pi^- N(x|-)``; ``q = sigmoid(f)``."""
    return (
        np.log1p(-background_prior)
        - np.log(background_prior)
        + gaussian_logpdf_padded(x, positive)
        - gaussian_logpdf_padded(x, background)
    )


def diverse_density(
    positive_bags: PaddedBags,
    negative_bags: PaddedBags,
    positive: Moment,
    background: Moment,
    background_prior: float = 0.5,
) -> float:
    """Noisy-or Diverse Density of a Gaussian concept (Maron and Lozano-Perez 1998).

    With ``q_ni`` the posterior probability that instance ``x_ni`` is not background (the
    well-defined factor of Eq. 4.2), a bag is positive with probability
    ``1 - prod_i (1 - q_ni)``; the returned log-likelihood of the bag labels is

        sum_{n in +} log(1 - prod_i (1 - q_ni)) + sum_{n in -} sum_i log(1 - q_ni).

    It is the criterion that picks among EM restarts in ``MILGaussian(m_step="dd")``.
    """
    fp = _log_odds(positive_bags.x, positive, background, background_prior)
    fn = _log_odds(negative_bags.x, positive, background, background_prior)
    log_all_neg = np.sum(np.where(positive_bags.mask, log_expit(-fp), 0.0), axis=1)
    return float(
        np.sum(_log1m_exp(log_all_neg)) + np.sum(np.where(negative_bags.mask, log_expit(-fn), 0.0))
    )


def _dd_negative_objective(theta: Array, x: Array, const: Array, n_pos: int) -> tuple[float, Array]:
    """Minus the single-instance Diverse Density and its gradient (EM-DD's M-step).

    ``theta = (mu^+, log diag Sigma^+)``; the first ``n_pos`` rows of ``x`` are the chosen
    positive instances, the rest negative; ``const`` holds ``log(pi^+/pi^-) - d/2 log 2 pi
    - log N(x|-)`` per row, so the log-odds are ``f = const - (|x - mu|^2_Sigma + log|Sigma|)/2``
    and the objective ``sum_+ log sigmoid(f) + sum_- log sigmoid(-f)``.
    """
    d = x.shape[1]
    mu, lv = theta[:d], theta[d:]
    var = np.exp(lv)
    diff = x - mu
    z2 = diff * diff / var
    f = const - 0.5 * (np.sum(z2, axis=1) + np.sum(lv))
    obj = np.sum(log_expit(f[:n_pos])) + np.sum(log_expit(-f[n_pos:]))
    gf = np.concatenate([expit(-f[:n_pos]), -expit(f[n_pos:])])
    g_mu = gf @ (diff / var)
    g_lv = 0.5 * (gf @ (z2 - 1.0))
    return -float(obj), -np.concatenate([g_mu, g_lv])


def _dd_m_step(
    xp: Array,
    xn: Array,
    lb_p: Array,
    lb_n: Array,
    mean: Array,
    log_var: Array,
    log_prior_odds: float,
    max_iter: int,
) -> tuple[Array, Array]:
    """Maximise the single-instance Diverse Density over a diagonal Gaussian concept.

    ``sum_n log q(x_n*) + sum_{negative i} log(1 - q(x_i))`` over ``(mu^+, log diag Sigma^+)``
    by L-BFGS with the analytic gradient (EM-DD's M-step, Zhang and Goldman 2001, with the
    Gaussian concept and background of 4.3.1 in place of DD's exponential kernel).
    """
    d = mean.shape[0]
    x = np.concatenate([xp, xn])
    const = log_prior_odds - 0.5 * d * np.log(2.0 * np.pi) - np.concatenate([lb_p, lb_n])
    bounds = [(None, None)] * d + [(-10.0, 10.0)] * d
    res = minimize(
        _dd_negative_objective,
        np.concatenate([mean, np.clip(log_var, -10.0, 10.0)]),
        args=(x, const, len(xp)),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": max_iter},
    )
    return res.x[:d], res.x[d:]


def fit_positive_dd(
    positive_bags: PaddedBags,
    negative_bags: PaddedBags,
    background: Moment,
    init: Moment,
    *,
    background_prior: float = 0.5,
    n_rounds: int = 3,
    max_iter: int = 100,
) -> MILFit:
    """EM-DD for a diagonal Gaussian concept against the background (4.3.1 with labels).

    E-step: the thesis's responsibilities ``gamma(z_ni)`` from the well-defined Eq. 4.2
    (:func:`bag_log_likelihoods`) and, per positive bag, the instance of largest
    responsibility (the thesis's "max" assignment).
    M-step: instead of the weighted ML Gaussian, the concept ``(mu^+, diag Sigma^+)``
    that best separates the chosen positive instances from *all* negative instances
    under ``q = P(not background | x)`` (:func:`_dd_m_step`): Diverse Density's point
    concept with learned per-feature scales, here the positive Gaussian's mean and
    variances. Uses the negative bags, so it serves the labelled MIL task (MUSK1);
    the lexicon keeps :func:`fit_positive`.

    Parameters
    ----------
    positive_bags, negative_bags : PaddedBags
    background : Moment
        ``theta^-``, fixed.
    init : Moment
        Starting concept (its covariance's diagonal is used).
    n_rounds : int
        E/M alternations (EM-DD converges in a few).
    max_iter : int
        L-BFGS iterations per M-step.

    Returns
    -------
    MILFit
        ``objective`` holds :func:`diverse_density` after each round.
    """
    mean = np.asarray(init.mean, dtype=float).copy()
    log_var = np.log(np.maximum(np.diagonal(init.cov), 1e-300))
    lb_p = gaussian_logpdf_padded(positive_bags.x, background)
    lb_n = gaussian_logpdf_padded(negative_bags.x, background)
    xn = negative_bags.x[negative_bags.mask]
    rows = np.arange(positive_bags.x.shape[0])
    log_prior_odds = float(np.log1p(-background_prior) - np.log(background_prior))
    objective: list[float] = []
    picked = np.full(len(rows), -1)
    converged = False
    gamma = np.exp(positive_bags.log_prior)
    for _ in range(n_rounds):
        positive = Moment(mean, np.diag(np.exp(log_var)))
        gamma, _obj = _e_step(positive_bags, positive, background, background_prior)
        best = np.argmax(gamma, axis=1)
        if np.array_equal(best, picked):
            converged = True
            break
        picked = best
        mean, log_var = _dd_m_step(
            positive_bags.x[rows, best],
            xn,
            lb_p[rows, best],
            lb_n[negative_bags.mask],
            mean,
            log_var,
            log_prior_odds,
            max_iter,
        )
        positive = Moment(mean, np.diag(np.exp(log_var)))
        objective.append(
            diverse_density(positive_bags, negative_bags, positive, background, background_prior)
        )
    positive = Moment(mean, np.diag(np.exp(log_var)))
    if not objective:
        objective.append(
            diverse_density(positive_bags, negative_bags, positive, background, background_prior)
        )
    return MILFit(positive, gamma, len(objective), converged, np.asarray(objective))


def _as_bags(bags: object, name: str = "bags") -> list[Array]:
    """Validate MIL input: a sequence of 2-D arrays, or a 2-D array of singleton bags."""
    if isinstance(bags, np.ndarray) and bags.ndim == 2 and bags.dtype != object:
        arr = np.asarray(bags, dtype=float)
        out = [arr[i : i + 1] for i in range(arr.shape[0])]
    else:
        try:
            out = [np.atleast_2d(np.asarray(b, dtype=float)) for b in bags]  # type: ignore[union-attr]
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{name}: expected a sequence of arrays of shape (n_i, d): {exc}"
            ) from exc
    if not out:
        raise ValueError(f"{name}: expected at least one bag, found 0")
    d = out[0].shape[1]
    for i, b in enumerate(out):
        if b.ndim != 2 or b.shape[1] != d or b.shape[0] == 0:
            raise ValueError(
                f"{name}[{i}]: expected a non-empty array of shape (n, {d}), found {b.shape}"
            )
        if not np.all(np.isfinite(b)):
            raise ValueError(f"{name}[{i}]: expected finite values (found NaN or inf)")
    return out


try:  # scikit-learn is a dependency of the package, but keep the module importable without it.
    from sklearn.base import BaseEstimator, ClassifierMixin
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.utils.validation import check_is_fitted, check_random_state
except ImportError:  # pragma: no cover
    BaseEstimator = object  # type: ignore[misc,assignment]
    ClassifierMixin = object  # type: ignore[misc,assignment]

    class ConvergenceWarning(UserWarning):  # type: ignore[no-redef]
        pass


class MILGaussian(ClassifierMixin, BaseEstimator):
    """Multiple-instance classifier: one positive and one background Gaussian (4.3.1).

    ``fit(bags, y)`` estimates the background from the instances of the negative bags and
    the positive concept by the EM of :func:`fit_positive` over the positive bags (uniform
    priors, or the ``priors`` passed to fit). A bag's score is the largest instance log-odds
    ``max_i [log pi^+ N(x_i|+) - log pi^- N(x_i|-)]``; the bag is positive when the score
    exceeds ``threshold_``.

    Parameters
    ----------
    covariance_type : {"full", "diag", "shrunk", "spherical"}, default "diag"
        For MUSK1 (166 features, 47 positive bags) a full covariance is singular: use
        "diag" or "shrunk".
    shrinkage : float, default 0.1
        Intensity toward the diagonal for "shrunk".
    reg_covar : float, default 1e-3
        Added to the covariance diagonal (in standardised units when ``standardize``).
    standardize : bool, default True
        Scale every feature to zero mean and unit variance over the training instances.
    background_prior : float, default 0.5
        ``pi^-`` of the well-defined Eq. 4.2.
    m_step : {"max", "soft", "dd"}, default "max"
        "max": the thesis's update (largest-responsibility instance per bag). "soft": the
        ordinary EM update. "dd": EM-DD (:func:`fit_positive_dd`): the thesis's E-step
        picks each positive bag's instance, the M-step fits a *diagonal* positive Gaussian
        (DD's point concept with per-feature scales) that separates those instances from
        all negative instances under the well-defined Eq. 4.2 posterior; restarts are
        compared by :func:`diverse_density`. Best on MUSK1 (see docs/lexicon-learning.md).
    n_init : int, default 10
        Restarts. "max"/"soft": one start from the uniform prior, the others at a random
        instance of a random positive bag (with the background covariance), the best Eq.
        4.2 objective kept. "dd": ``n_init`` distinct positive instances (EM-DD's starts),
        the best Diverse Density kept.
    max_iter : int, default 100
        EM iterations ("max"/"soft"), or L-BFGS iterations per M-step ("dd").
    tol : float, default 1e-6
    threshold : "auto" or float, default "auto"
        "auto": the score threshold with the best training bag accuracy.
    random_state : int, Generator, RandomState or None
    dd_rounds : int, default 3
        E/M alternations of EM-DD (only for ``m_step="dd"``).

    Attributes
    ----------
    classes_ : ndarray, shape (2,)
    means_ : ndarray, shape (2, d)
        Background (row 0) and positive (row 1) means, in the input units.
    covariances_ : ndarray, shape (2, d, d)
    n_iter_ : int
    converged_ : bool
    lower_bounds_ : ndarray
        The EM objective after each E-step of the kept run.
    threshold_ : float
    n_features_in_ : int
    """

    def __init__(
        self,
        covariance_type: str = "diag",
        shrinkage: float = 0.1,
        reg_covar: float = 1e-3,
        standardize: bool = True,
        background_prior: float = 0.5,
        m_step: str = "max",
        n_init: int = 10,
        max_iter: int = 100,
        tol: float = 1e-6,
        threshold: str | float = "auto",
        random_state: int | np.random.Generator | None = None,
        dd_rounds: int = 3,
    ) -> None:
        self.covariance_type = covariance_type
        self.shrinkage = shrinkage
        self.reg_covar = reg_covar
        self.standardize = standardize
        self.background_prior = background_prior
        self.m_step = m_step
        self.n_init = n_init
        self.max_iter = max_iter
        self.tol = tol
        self.threshold = threshold
        self.random_state = random_state
        self.dd_rounds = dd_rounds

    # -- validation ---------------------------------------------------------------------
    def _validate_params(self) -> None:  # type: ignore[override]
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(
                f"covariance_type: expected one of {COVARIANCE_TYPES}, found {self.covariance_type!r}"
            )
        if self.m_step not in ("max", "soft", "dd"):
            raise ValueError(f"m_step: expected 'max', 'soft' or 'dd', found {self.m_step!r}")
        if not 0.0 < float(self.background_prior) < 1.0:
            raise ValueError(
                f"background_prior: expected a value in (0, 1), found {self.background_prior}"
            )
        if not 0.0 <= float(self.shrinkage) <= 1.0:
            raise ValueError(f"shrinkage: expected a value in [0, 1], found {self.shrinkage}")
        if float(self.reg_covar) < 0:
            raise ValueError(f"reg_covar: expected >= 0, found {self.reg_covar}")
        for name in ("n_init", "max_iter", "dd_rounds"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: expected an integer >= 1, found {v!r}")
        if float(self.tol) < 0:
            raise ValueError(f"tol: expected >= 0, found {self.tol}")
        if not (self.threshold == "auto" or isinstance(self.threshold, (int, float, np.floating))):
            raise ValueError(f"threshold: expected 'auto' or a number, found {self.threshold!r}")

    def _rng(self) -> np.random.Generator:
        rs = self.random_state
        if isinstance(rs, np.random.Generator):
            return rs
        return np.random.default_rng(check_random_state(rs).randint(0, 2**31 - 1))

    def _scale(self, bags: list[Array]) -> list[Array]:
        return [(b - self._shift_) / self._scale_ for b in bags]

    # -- fitting --------------------------------------------------------------------------
    def fit(self, bags, y, priors=None):  # noqa: ANN001, ANN201 - scikit-learn signature
        """Fit on bags (sequence of (n_i, d) arrays, or a 2-D array of singleton bags).

        Parameters
        ----------
        bags : sequence of array_like, each (n_i, d)
        y : array_like, shape (n_bags,)
            Bag labels, two classes; the larger label (or ``True`` / 1) is positive.
        priors : sequence of array_like, each (n_i,), optional
            Instance priors (salience) for the positive bags; uniform when omitted.

        Returns
        -------
        self
        """
        self._validate_params()
        bl = _as_bags(bags)
        ya = np.asarray(y)
        if ya.ndim != 1 or len(ya) != len(bl):
            raise ValueError(f"y: expected shape ({len(bl)},), found {ya.shape}")
        classes = np.unique(ya)
        if len(classes) != 2:
            raise ValueError(
                f"y: expected exactly two classes (negative and positive bags), found {classes.tolist()}"
            )
        self.classes_ = classes
        pos = ya == classes[1]
        d = bl[0].shape[1]
        self.n_features_in_ = d
        allx = np.concatenate(bl)
        if self.standardize:
            self._shift_ = allx.mean(axis=0)
            sd = allx.std(axis=0)
            self._scale_ = np.where(sd > 1e-12, sd, 1.0)
        else:
            self._shift_ = np.zeros(d)
            self._scale_ = np.ones(d)
        sb = self._scale(bl)
        kw = {
            "covariance_type": self.covariance_type,
            "reg_covar": float(self.reg_covar),
            "shrinkage": float(self.shrinkage),
        }
        neg_x = np.concatenate([b for b, p in zip(sb, pos, strict=True) if not p])
        background = weighted_gaussian(neg_x, None, **kw)
        pos_bags = [b for b, p in zip(sb, pos, strict=True) if p]
        pos_priors = (
            None if priors is None else [pr for pr, p in zip(priors, pos, strict=True) if p]
        )
        padded = pad_bags(pos_bags, pos_priors)
        rng = self._rng()
        if self.m_step == "dd":
            best = self._fit_dd(sb, pos, padded, background, rng)
        else:
            best = self._fit_em(pos_bags, padded, background, rng, kw)
        self._background_ = background
        self._positive_ = best.positive
        self.n_iter_ = best.n_iter
        self.converged_ = best.converged
        self.lower_bounds_ = best.objective
        self.responsibilities_ = best.responsibilities
        sc = self._scale_
        self.means_ = np.stack(
            [background.mean * sc + self._shift_, best.positive.mean * sc + self._shift_]
        )
        self.covariances_ = np.stack(
            [background.cov * np.outer(sc, sc), best.positive.cov * np.outer(sc, sc)]
        )
        scores = self._scores(sb)
        if self.threshold == "auto":
            self.threshold_ = _best_threshold(scores, pos)
        else:
            self.threshold_ = float(self.threshold)
        return self

    def _fit_em(self, pos_bags, padded, background, rng, kw) -> MILFit:  # noqa: ANN001
        """The thesis's EM (:func:`fit_positive`): one start from the prior, the rest from
        random positive instances; the best Eq. 4.2 objective is kept."""
        starts: list[Moment | None] = [None]
        for _ in range(self.n_init - 1):
            b = pos_bags[rng.integers(len(pos_bags))]
            starts.append(Moment(b[rng.integers(len(b))].copy(), background.cov))
        best: MILFit | None = None
        for init in starts:
            fit = fit_positive(
                padded,
                background,
                init=init,
                background_prior=float(self.background_prior),
                m_step=self.m_step,
                max_iter=self.max_iter,
                tol=float(self.tol),
                **kw,
            )
            if best is None or fit.objective[-1] > best.objective[-1]:
                best = fit
        assert best is not None
        if not best.converged:
            warnings.warn(
                f"MILGaussian: EM did not converge in max_iter={self.max_iter} iterations "
                f"(last relative change above tol={self.tol}); increase max_iter or tol",
                ConvergenceWarning,
                stacklevel=3,
            )
        return best

    def _fit_dd(self, sb, pos, padded, background, rng) -> MILFit:  # noqa: ANN001
        """EM-DD (:func:`fit_positive_dd`) from ``n_init`` distinct positive instances, each
        with the background's variances; the largest :func:`diverse_density` is kept."""
        negative = pad_bags([b for b, p in zip(sb, pos, strict=True) if not p])
        inst = padded.x[padded.mask]
        picks = rng.choice(len(inst), size=min(self.n_init, len(inst)), replace=False)
        bg_var = np.diag(np.diagonal(background.cov))
        best: MILFit | None = None
        for k in picks:
            fit = fit_positive_dd(
                padded,
                negative,
                background,
                Moment(inst[k].copy(), bg_var),
                background_prior=float(self.background_prior),
                n_rounds=self.dd_rounds,
                max_iter=self.max_iter,
            )
            if best is None or fit.objective[-1] > best.objective[-1]:
                best = fit
        assert best is not None
        return best

    def _scores(self, scaled_bags: list[Array]) -> Array:
        padded = pad_bags(scaled_bags)
        lp = gaussian_logpdf_padded(padded.x, self._positive_)
        lb = gaussian_logpdf_padded(padded.x, self._background_)
        odds = np.log1p(-self.background_prior) + lp - np.log(self.background_prior) - lb
        return np.max(np.where(padded.mask, odds, -np.inf), axis=1)

    def decision_function(self, bags) -> Array:  # noqa: ANN001
        """Bag score minus the threshold, shape (n_bags,); > 0 means positive."""
        check_is_fitted(self, "threshold_")
        bl = _as_bags(bags)
        if bl[0].shape[1] != self.n_features_in_:
            raise ValueError(
                f"bags: expected {self.n_features_in_} features, found {bl[0].shape[1]}"
            )
        return self._scores(self._scale(bl)) - self.threshold_

    def predict_proba(self, bags) -> Array:  # noqa: ANN001
        """Probabilities ``[P(negative), P(positive)]`` per bag, shape (n_bags, 2).

        ``P(positive) = sigmoid(decision_function)``: the most positive instance's log-odds
        shifted by the fitted threshold.
        """
        s = self.decision_function(bags)
        p = 0.5 * (1.0 + np.tanh(0.5 * s))
        return np.stack([1.0 - p, p], axis=1)

    def predict(self, bags) -> NDArray:  # noqa: ANN001
        """Bag labels, shape (n_bags,)."""
        check_is_fitted(self, "threshold_")
        return self.classes_[(self.decision_function(bags) > 0).astype(int)]

    def predict_instances(self, bags) -> list[Array]:  # noqa: ANN001
        """Instance log-odds of being positive, one (n_i,) array per bag."""
        check_is_fitted(self, "threshold_")
        out = []
        for b in self._scale(_as_bags(bags)):
            lp = gaussian_logpdf_padded(b, self._positive_)
            lb = gaussian_logpdf_padded(b, self._background_)
            out.append(np.log1p(-self.background_prior) + lp - np.log(self.background_prior) - lb)
        return out

    def __sklearn_tags__(self):  # noqa: ANN204
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = True
        tags.classifier_tags.multi_class = False
        return tags


def _best_threshold(scores: Array, positive: NDArray[np.bool_]) -> float:
    """Midpoint threshold with the best training accuracy (ties: the median candidate)."""
    s = np.sort(np.unique(scores))
    if len(s) == 1:
        return float(s[0] - 1.0)
    cands = np.concatenate([[s[0] - 1.0], 0.5 * (s[1:] + s[:-1]), [s[-1] + 1.0]])
    acc = np.array([np.mean((scores > c) == positive) for c in cands])
    best = np.flatnonzero(acc == acc.max())
    return float(cands[best[len(best) // 2]])


def read_musk1(path: str | Path) -> tuple[list[Array], NDArray[np.int_], list[str]]:
    """Read the MUSK "clean1" file (C4.5 format) into bags.

    Each line is ``molecule,conformation,f1,...,f166,label`` with label ``1.`` or ``0.``.

    Returns
    -------
    bags : list of ndarray, each (n_i, 166)
    y : ndarray of int, shape (n_bags,)
    names : list of str
    """
    from mirrorsim.io import InputError

    path = Path(path)
    if not path.is_file():
        raise InputError("MUSK1 data file not found", path=path)
    rows: dict[str, list[Array]] = {}
    labels: dict[str, int] = {}
    width: int | None = None
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.strip().rstrip(".").split(",")
        if width is None:
            width = len(parts)
        if len(parts) != width or len(parts) < 4:
            raise InputError(
                f"expected {width} comma-separated fields, found {len(parts)}",
                path=path,
                line=lineno,
            )
        try:
            feats = np.array([float(v) for v in parts[2:-1]])
            lab = int(float(parts[-1]))
        except ValueError as exc:
            raise InputError(f"expected numbers: {exc}", path=path, line=lineno) from exc
        if lab not in (0, 1):
            raise InputError(
                f"expected label 1. or 0., found {parts[-1]!r}",
                path=path,
                line=lineno,
                field="label",
            )
        name = parts[0]
        rows.setdefault(name, []).append(feats)
        if labels.setdefault(name, lab) != lab:
            raise InputError(
                f"molecule {name} has conflicting labels", path=path, line=lineno, field="label"
            )
    names = list(rows)
    return [np.stack(rows[n]) for n in names], np.array([labels[n] for n in names]), names
