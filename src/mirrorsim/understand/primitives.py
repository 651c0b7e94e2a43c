"""The phase-indexed particle filter of recorded people's movements (issue 9, thesis 3.3.2).

Each label ``i`` is a phase-indexed movement primitive, the hub's coupled inverse-forward
pair :class:`~mirrorsim.models.primitives.PrimitivePair` (its latent state: component
``c``, phase ``s``, log speed ``l``, start offset ``d``, goal offset ``f`` and deviation
``r``; the hand ``x = mu_c(s) + (1 - b_c(s)) d + b_c(s) f + r``; see
:mod:`mirrorsim.models.primitives`), learned by :mod:`mirrorsim.understand.primitive_learning`.
Here the filter re-enacts the pairs (Table 3.1, Eq. 3.9) from the parameters they hand it
(:meth:`~mirrorsim.models.primitives.PrimitivePair.kernel_params`, packed in a
:class:`PrimitiveRepertoire`), with the observation ``z = x + v``,
``v ~ N(0, sigma_o^2 I)`` (or Student-t with ``dof`` degrees of freedom, for trackers with
outliers).

Given ``(c, s)`` the triple ``(d, f, r)`` is linear-Gaussian, so each particle carries its
Kalman mean (``(d, 3)``) and covariance (``3 x 3``, the same for every coordinate) of
``(d, f, r)`` (a Rao-Blackwellised particle filter): the likelihood of ``z_t`` is
``N(z_t | mu_c(s) + h m, (h C h^T + sigma_o^2) I)``, ``h = (1 - b, b, 1)``, never sharper
than the model's real errors. Only the discrete component, the phase and the speed are sampled.

The label posterior is tempered, ``p(i | z_1:t) ∝ p(i) p(z_1:t | i)^(1 / tau)``, with the
temperature ``tau`` chosen by cross-validation on the training demonstrations
(:func:`mirrorsim.understand.primitive_learning.cross_validated_temperature`; 1 is plain
Bayes).

A frame with a NaN observation ("not seen") is a prediction-only step; time steps may be
uneven; ``start="anywhere"`` draws the initial phase uniformly (recordings that start in
the middle of an action).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtri

from mirrorsim.models.primitives import (
    N_PHASE,
    PRIMITIVE_KINDS,
    PrimitiveModel,
    PrimitivePair,
    path_at,
    progress_at,
    stack_primitive_params,
)

__all__ = [
    "N_PHASE",
    "KINDS",
    "PrimitiveModel",
    "PrimitiveRepertoire",
    "PrimitiveConfig",
    "PrimitiveState",
    "primitive_repertoire",
    "init_primitive_state",
    "primitive_step",
    "run_primitive_filter",
    "label_log_evidence",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The model kinds (the hub's :data:`~mirrorsim.models.primitives.PRIMITIVE_KINDS`).
KINDS = PRIMITIVE_KINDS
_LOG2PI = math.log(2.0 * math.pi)


class PrimitiveRepertoire(NamedTuple):
    """``M`` phase-indexed internal models, their components packed for the filter.

    Attributes
    ----------
    models : tuple of PrimitiveModel, length M
    prior : ndarray, shape (M,)
        ``p(i | c)``.
    sigma_o : float
        Observation noise [m].
    start : ndarray, shape (d,)
        Mean start position of the demonstrations (for information and plots).
    means : ndarray, shape (C, P, d)
        All components' mean paths.
    comp_model : ndarray of int, shape (C,)
    comp_prior : ndarray, shape (C,)
        ``p(i) w_c``.
    log_rate_mean, log_rate_std, dev_gain, dev_q, dev_init, goal_std : ndarray, shape (C,)
    progress : ndarray, shape (C, P)
        ``b_c(s)``: fraction of the mean path's length covered (zeros for "in-place").
    temperature : float
        ``tau``: the label posterior is ``p(i | z_1:t) ∝ p(i) p(z_1:t | i)^(1 / tau)``, a
        tempered (power) likelihood that accounts for the models' own misfit; chosen by
        :func:`~mirrorsim.understand.primitive_learning.cross_validated_temperature` on the
        training demonstrations (1: plain Bayes).
        It changes how sure the posterior is, never which label leads under a uniform prior.
    q_scale : ndarray, shape (C, P), or None
        The deviation's diffusion along the phase as a factor of ``dev_q`` (None: ones).
    temperature_early : float or None
        The temperature up to 10 frames, moving to ``temperature`` at 100
        (:func:`~mirrorsim.understand.calibration.scheduled_temperature`); None: constant.
    """

    models: tuple[PrimitiveModel, ...]
    prior: Array
    sigma_o: float
    start: Array
    means: Array
    comp_model: IntArray
    comp_prior: Array
    log_rate_mean: Array
    log_rate_std: Array
    dev_gain: Array
    dev_q: Array
    dev_init: Array
    goal_std: Array
    progress: Array
    temperature: float = 1.0
    q_scale: Array | None = None
    temperature_early: float | None = None

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(m.label for m in self.models)

    @property
    def target(self) -> tuple[str | None, ...]:
        return tuple(m.target for m in self.models)

    @property
    def action(self) -> tuple[str, ...]:
        return tuple(m.action for m in self.models)

    @property
    def n_models(self) -> int:
        return len(self.models)

    @property
    def dim(self) -> int:
        return int(self.means.shape[2])

    @property
    def pairs(self) -> tuple:
        return ()

    def index(self, label: str) -> int:
        return self.labels.index(label)


def primitive_repertoire(
    models: Sequence[PrimitiveModel],
    prior: ArrayLike | None = None,
    *,
    sigma_o: float,
    start: ArrayLike | None = None,
    temperature: float = 1.0,
    temperature_early: float | None = None,
) -> PrimitiveRepertoire:
    """Pack phase-indexed models for the filter (prior normalised; uniform if omitted).

    ``temperature`` (> 0) tempers the label posterior, from its early value
    ``temperature_early`` (> 0; None: constant) over the first 100 frames (see
    :class:`PrimitiveRepertoire`).
    """
    models = tuple(models)
    if not models:
        raise ValueError("a repertoire needs at least one model")
    labels = [m.label for m in models]
    if len(set(labels)) != len(labels):
        raise ValueError("repertoire labels must be unique")
    dims = {m.means.shape[2] for m in models}
    if len(dims) != 1 or dims.pop() not in (2, 3):
        raise ValueError("every model must have the same dimension, 2 or 3")
    M = len(models)
    p = np.ones(M) if prior is None else np.asarray(prior, dtype=float).reshape(M)
    if np.any(p < 0) or not p.sum() > 0:
        raise ValueError("prior must be >= 0 with a positive sum")
    p = p / p.sum()
    if not sigma_o > 0:
        raise ValueError("sigma_o must be > 0")
    if not (math.isfinite(temperature) and temperature > 0):
        raise ValueError(f"temperature must be a finite number > 0, found {temperature!r}")
    if temperature_early is not None and not (
        math.isfinite(temperature_early) and temperature_early > 0
    ):
        raise ValueError(
            f"temperature_early must be a finite number > 0, found {temperature_early!r}"
        )
    P = max(m.means.shape[1] for m in models)
    arr = stack_primitive_params([PrimitivePair(m).kernel_params(P) for m in models])
    cp = p[arr.comp_model] * arr.weights
    mean_start = np.mean([mm.means[:, 0].mean(axis=0) for mm in models], axis=0)
    return PrimitiveRepertoire(
        models,
        p,
        float(sigma_o),
        np.asarray(start if start is not None else mean_start, dtype=float),
        arr.means,
        arr.comp_model,
        cp / np.sum(cp),
        arr.log_rate_mean,
        arr.log_rate_std,
        arr.dev_gain,
        arr.dev_q,
        arr.dev_init,
        arr.goal_std,
        arr.progress,
        float(temperature),
        None if np.all(arr.q_scale == 1.0) else arr.q_scale,
        None if temperature_early is None else float(temperature_early),
    )


# ------------------------------------------------------------------------ filtering


class PrimitiveConfig(NamedTuple):
    """Settings of the phase-indexed filter.

    Attributes
    ----------
    n_particles : int
    ess_fraction : float
        Resample (systematic) when the ESS falls below ``ess_fraction N``.
    rate_walk : float
        ``sigma_l``: random walk of the log speed [1/sqrt(s)]; people speed up and slow
        down within a movement.
    start : {"beginning", "anywhere"}
        Initial phase 0, or uniform on [0, 1) (a recording that starts mid-action).
    observation : {"gaussian", "student-t"}
    dof : float
        Degrees of freedom of the Student-t observation model.
    """

    n_particles: int = 1000
    ess_fraction: float = 0.5
    rate_walk: float = 0.3
    start: str = "beginning"
    observation: str = "gaussian"
    dof: float = 4.0

    def validate(self) -> PrimitiveConfig:
        if int(self.n_particles) != self.n_particles or self.n_particles < 1:
            raise ValueError(f"n_particles must be an integer >= 1, found {self.n_particles}")
        if not 0.0 <= self.ess_fraction <= 1.0:
            raise ValueError(f"ess_fraction must lie in [0, 1], found {self.ess_fraction}")
        if not self.rate_walk >= 0:
            raise ValueError("rate_walk must be >= 0")
        if self.start not in ("beginning", "anywhere"):
            raise ValueError(f"start must be 'beginning' or 'anywhere', found {self.start!r}")
        if self.observation not in ("gaussian", "student-t"):
            raise ValueError(
                f"observation must be 'gaussian' or 'student-t', found {self.observation!r}"
            )
        if not self.dof > 0:
            raise ValueError("dof must be > 0")
        return self


#: The default settings.
DEFAULT_PRIMITIVE_CONFIG = PrimitiveConfig()


class PrimitiveState(NamedTuple):
    """The particle set of the phase-indexed filter.

    Attributes
    ----------
    comp : ndarray of int, shape (N,)
        Component (and so model) of each particle.
    phase : ndarray, shape (N,)
    log_rate : ndarray, shape (N,)
    dev_mean : ndarray, shape (N, d, 3)
        Kalman mean of the start offset ``d``, the goal offset ``f`` and the deviation ``r``
        per coordinate.
    dev_cov : ndarray, shape (N, 3, 3)
        Their covariance (the same for every coordinate).
    logw : ndarray, shape (N,)
        Log weights, normalised within each model's particles.
    log_evidence : ndarray, shape (M,)
        ``log p(i) + log p(z_1:t | i) / tau_t``: the unnormalised log posterior over the
        models (``tau_t`` the repertoire's temperature after ``t`` frames, 1 by default).
    raw_evidence : ndarray, shape (M,)
        ``log p(z_1:t | i)``, untempered.
    n_frames : int
        Frames filtered (seen or not).
    """

    comp: IntArray
    phase: Array
    log_rate: Array
    dev_mean: Array
    dev_cov: Array
    logw: Array
    log_evidence: Array
    raw_evidence: Array
    n_frames: int = 0


def _systematic(w: Array, n: int, rng: np.random.Generator) -> IntArray:
    from mirrorsim.understand.filter import resample_indices

    return resample_indices(w, n, "systematic", rng)


def _stratified(groups: IntArray, rng: np.random.Generator) -> Array:
    """Uniform draws on (0, 1), stratified within each group: shape (N,).

    The ``n`` members of a group get one draw from each of ``[k/n, (k+1)/n)``, in random
    order, so each draw alone is uniform.
    """
    u = np.empty(len(groups))
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        n = idx.size
        u[idx] = (rng.permutation(n) + rng.random(n)) / n
    return np.clip(u, 1e-12, 1.0 - 1e-12)


def init_primitive_state(
    rep: PrimitiveRepertoire, config: PrimitiveConfig, rng: np.random.Generator
) -> PrimitiveState:
    """Particles from the prior: a bank of filters, one per internal model.

    Every model gets ``N / M`` particles (to within one), its components by their weights
    (systematic), so that no model is ever lost to resampling; the prior ``p(i)`` enters the
    log evidence. Phase 0 (or uniform), speed from the component's log-normal (both
    stratified within each component), start offset
    ``N(0, dev_init^2 I)``, goal offset ``N(0, goal_std^2 I)`` and deviation 0 (their Kalman
    prior).
    """
    config.validate()
    N = int(config.n_particles)
    M = rep.n_models
    if N < M:
        raise ValueError(f"n_particles must be >= the number of models ({M}), found {N}")
    counts = np.full(M, N // M) + (np.arange(M) < N % M)
    comps = []
    for i in range(M):
        idx = np.flatnonzero(rep.comp_model == i)
        w = rep.comp_prior[idx]
        comps.append(idx[_systematic(w / w.sum(), int(counts[i]), rng)])
    comp = np.concatenate(comps)
    # stratified draws within each component (each particle's marginal is the prior, the
    # set covers it evenly): less Monte Carlo noise in the models' evidence
    u_rate, u_phase = _stratified(comp, rng), _stratified(comp, rng)
    phase = np.zeros(N) if config.start == "beginning" else u_phase
    lr = rep.log_rate_mean[comp] + rep.log_rate_std[comp] * ndtri(u_rate)
    cov = np.zeros((N, 3, 3))
    cov[:, 0, 0] = rep.dev_init[comp] ** 2
    cov[:, 1, 1] = rep.goal_std[comp] ** 2
    with np.errstate(divide="ignore"):
        log_prior = np.log(rep.prior)
    return PrimitiveState(
        comp,
        phase,
        lr,
        np.zeros((N, rep.dim, 3)),
        cov,
        -np.log(counts[rep.comp_model[comp]]),
        log_prior,
        np.zeros(M),
        0,
    )


def primitive_step(
    rep: PrimitiveRepertoire,
    config: PrimitiveConfig,
    state: PrimitiveState,
    z: ArrayLike,
    dt: float,
    rng: np.random.Generator,
) -> tuple[PrimitiveState, Array, Array, float, float]:
    """One step: predict (phase, speed, deviation), weigh with ``z`` (skipped when NaN), resample.

    Returns
    -------
    state : PrimitiveState
    posterior : ndarray, shape (M,)
        ``p(i_t | z_1:t)``.
    mean : ndarray, shape (d,)
        Filtered hand position (weighted mean of ``mu_c(s) + h m``).
    ess : float
        Effective sample size of all particles' weights ``p(i | z) w_k``.
    loglik : float
        ``log p(z_t | z_1:t-1)`` (0 for a missing frame): the models' one-step predictive
        densities, untempered, mixed by the posterior before ``z_t``.

    The particles form a bank of filters, one per model (see :func:`init_primitive_state`):
    weights are normalised and resampled within each model, and the posterior over the
    models is ``p(i | z_1:t) ∝ p(i) p(z_1:t | i)`` from their evidences (Monte Carlo
    estimates, unbiased per model), so a model is never lost to impoverishment.
    """
    z = np.asarray(z, dtype=float).reshape(rep.dim)
    N, d, _ = state.dev_mean.shape
    M = rep.n_models
    comp, phase, lr, m, C = state.comp, state.phase, state.log_rate, state.dev_mean, state.dev_cov
    lab = rep.comp_model[comp]
    counts = np.bincount(lab, minlength=M)
    log_ev = state.log_evidence
    raw = state.raw_evidence
    if dt > 0:
        lr = lr + config.rate_walk * math.sqrt(dt) * rng.standard_normal(N)
        phase = np.minimum(phase + dt * np.exp(lr), 1.0)
        g = rep.dev_gain[comp]
        qd = rep.dev_q[comp]
        if rep.q_scale is not None:
            qd = qd * progress_at(rep.q_scale, comp, phase)
        a = np.exp(-g * dt)
        m = m.copy()
        m[:, :, 2] *= a[:, None]  # d and f stay, r decays
        C = C.copy()
        C[:, 2, :2] *= a[:, None]
        C[:, :2, 2] *= a[:, None]
        C[:, 2, 2] = a * a * C[:, 2, 2] + qd**2 * (1.0 - a * a) / (2.0 * g)
    mu = path_at(rep.means, comp, phase)
    b = progress_at(rep.progress, comp, phase)
    h = np.stack([1.0 - b, b, np.ones(N)], axis=1)  # (N, 3): x = mu + h . (d, f, r)
    hm = np.einsum("ndk,nk->nd", m, h)
    logw = state.logw
    loglik = 0.0
    seen = bool(np.all(np.isfinite(z)))
    if seen:
        Ch = np.einsum("nij,nj->ni", C, h)  # (N, 3)
        hCh = np.sum(h * Ch, axis=1)
        S = hCh + rep.sigma_o**2
        r = z - mu - hm
        q = np.sum(r * r, axis=1) / S
        if config.observation == "gaussian":
            ll = -0.5 * (q + d * (_LOG2PI + np.log(S)))
            scale = 1.0 / S
        else:
            nu = config.dof
            ll = (
                math.lgamma(0.5 * (nu + d))
                - math.lgamma(0.5 * nu)
                - 0.5 * d * (np.log(nu * math.pi * S))
                - 0.5 * (nu + d) * np.log1p(q / nu)
            )
            # the Student-t's EM weight, at most 1: an outlier moves the latent state less
            scale = np.minimum(1.0, (nu + d) / (nu + q)) / S
        K = Ch * scale[:, None]  # (N, 3)
        m = m + r[:, :, None] * K[:, None, :]
        C = C - K[:, :, None] * Ch[:, None, :]
        C = 0.5 * (C + np.swapaxes(C, 1, 2))
        lw = logw + ll
        if not np.isfinite(lw).any():  # every particle lost: start again from the prior here
            fresh = init_primitive_state(rep, config._replace(start="anywhere"), rng)
            fresh = fresh._replace(n_frames=state.n_frames)
            return primitive_step(rep, config, fresh, z, 0.0, rng)
        # per model: log p(z_t | z_1:t-1, i), the increment of its evidence
        mx = np.full(M, -np.inf)
        np.maximum.at(mx, lab, lw)
        ok = np.isfinite(mx)
        shift = np.where(ok, mx, 0.0)
        sums = np.bincount(lab, weights=np.exp(lw - shift[lab]), minlength=M)
        with np.errstate(divide="ignore"):
            lse = np.where(ok, shift + np.log(np.maximum(sums, 1e-300)), -np.inf)
        old = _logsumexp(log_ev)
        loglik = _logsumexp(log_ev + lse) - old
        raw = raw + lse
        # a model whose particles all underflowed keeps them, evenly weighted (its
        # evidence is -inf, its posterior 0)
        logw = np.where(ok[lab], lw - np.where(ok, lse, 0.0)[lab], -np.log(counts[lab]))
    n_frames = state.n_frames + 1
    with np.errstate(divide="ignore"):
        log_ev = np.log(rep.prior) + raw / _temperature(rep, n_frames)
    post = np.exp(log_ev - _logsumexp(log_ev))
    w_in = np.exp(logw)
    w = post[lab] * w_in
    w = w / w.sum()
    mean = w @ (mu + hm)
    ess = 1.0 / float(np.sum(w * w))
    # resampling within each model whose own ESS is low (the bank never mixes models)
    ess_in = 1.0 / np.bincount(lab, weights=w_in * w_in, minlength=M)
    low = np.flatnonzero(ess_in < config.ess_fraction * counts)
    if low.size:
        take = np.arange(N)
        logw = logw.copy()
        for i in low:
            sel = np.flatnonzero(lab == i)
            take[sel] = sel[_systematic(w_in[sel], sel.size, rng)]
            logw[sel] = -math.log(sel.size)
        comp, phase, lr, m, C = comp[take], phase[take], lr[take], m[take], C[take]
    out = PrimitiveState(comp, phase, lr, m, C, logw, log_ev, raw, n_frames)
    return out, post, mean, ess, loglik


def _temperature(rep: PrimitiveRepertoire, n_frames: int) -> float:
    """The repertoire's temperature after ``n_frames`` frames."""
    if rep.temperature_early is None:
        return rep.temperature
    from mirrorsim.understand.calibration import scheduled_temperature

    return float(scheduled_temperature([n_frames], rep.temperature, rep.temperature_early)[0])


def _logsumexp(a: Array) -> float:
    mx = float(np.max(a))
    if not math.isfinite(mx):
        return mx
    return mx + math.log(float(np.sum(np.exp(a - mx))))


def run_primitive_filter(
    rep: PrimitiveRepertoire,
    z: ArrayLike,
    t: ArrayLike,
    config: PrimitiveConfig = DEFAULT_PRIMITIVE_CONFIG,
    *,
    rng: np.random.Generator,
) -> tuple[Array, Array, Array, Array]:
    """Filter a whole recording.

    Parameters
    ----------
    rep : PrimitiveRepertoire
    z : array_like, shape (T, d)
        NaN rows are frames where the hand was not seen.
    t : array_like, shape (T,)
        Strictly increasing times [s], any spacing.
    config : PrimitiveConfig
    rng : numpy.random.Generator

    Returns
    -------
    posterior : ndarray, shape (T, M)
    mean : ndarray, shape (T, d)
    ess : ndarray, shape (T,)
    loglik : ndarray, shape (T,)
        ``log p(z_t | z_1:t-1)``; the sum is the log evidence.
    """
    z = np.asarray(z, dtype=float)
    T = z.shape[0]
    post = np.empty((T, rep.n_models))
    mean = np.empty((T, rep.dim))
    ess = np.empty(T)
    ll = np.empty(T)
    for f, step in enumerate(_steps(rep, z, t, config, rng)):
        _, post[f], mean[f], ess[f], ll[f] = step
    return post, mean, ess, ll


def _steps(rep: PrimitiveRepertoire, z: Array, t: ArrayLike, config: PrimitiveConfig, rng):
    """:func:`primitive_step` over a recording, frame by frame (state, posterior, ...)."""
    t = np.asarray(t, dtype=float)
    state = init_primitive_state(rep, config, rng)
    for f in range(z.shape[0]):
        dt = 0.0 if f == 0 else float(t[f] - t[f - 1])
        out = primitive_step(rep, config, state, z[f], dt, rng)
        state = out[0]
        yield out


def label_log_evidence(
    rep: PrimitiveRepertoire,
    z: ArrayLike,
    t: ArrayLike,
    config: PrimitiveConfig = DEFAULT_PRIMITIVE_CONFIG,
    *,
    rng: np.random.Generator,
) -> Array:
    """``log p(z_1:t | i)`` of every model at every frame, untempered, shape (T, M).

    The bank of filters' evidence estimates (see :func:`primitive_step`); with the
    repertoire's temperature ``tau`` and prior the posterior is
    :func:`mirrorsim.understand.calibration.tempered_posterior` of it.
    """
    z = np.asarray(z, dtype=float)
    with np.errstate(divide="ignore"):
        log_prior = np.log(rep.prior)
    out = np.empty((z.shape[0], rep.n_models))
    for f, (state, *_) in enumerate(_steps(rep, z, t, config, rng)):
        out[f] = state.raw_evidence
    out[:, ~np.isfinite(log_prior)] = -np.inf  # models of prior 0 (never weighed)
    return out
