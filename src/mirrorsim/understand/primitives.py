"""Phase-indexed movement primitives as internal models, learned from recorded people (issue 9).

The linear attractor of Table 3.1 is a poor generative model of a recorded person: a
bell-shaped speed profile, a motion in place (drawing, cutting) or a short move do not
follow ``u = gain (goal - x)`` (thesis 1.2: the robot learns its repertoire by watching).
Here each label ``i`` is a *phase-indexed movement primitive* in the spirit of ProMPs and
DMPs (Paraschos et al. 2013; Ijspeert et al. 2013), still a coupled inverse-forward pair
that the filter re-enacts (Table 3.1, Eq. 3.9):

* latent state of a particle: the component ``c`` of the label's mixture (a typical way of
  doing the action: ``K_i`` mean paths ``mu_c(s)`` on ``P`` phase points), the phase
  ``s in [0, 1]``, the log speed ``l = log(ds/dt)``, the person's start offset ``d`` (where
  this hand starts, relative to the typical path's start: people start from different
  places), the goal offset ``f`` (where it ends, relative to the typical end: goals vary
  between people and trials) and the deviation ``r`` from the path;
* the hand ``x = mu_c(s) + (1 - b_c(s)) d + b_c(s) f + r``, with ``b_c(s)`` the fraction of
  the mean path's length covered at phase ``s`` (0 at the start, 1 at the end: the start
  offset fades and the goal offset grows as the hand homes on the goal, as in a DMP, whose
  transformation system goes from any start to any goal; ``b = 0`` for a motion in place,
  whose place offset ``d`` persists);
* inverse model: the motor act that follows the primitive and pulls the deviation back,
  ``u = exp(l) (mu_c'(s) + b_c'(s) (f - d)) - g_c r``; forward model: ``x' = x + dt u + noise``,
  ``s' = min(s + dt exp(l), 1)``, ``l' = l + sigma_l sqrt(dt) n``; written for the
  deviation, an Ornstein-Uhlenbeck process ``r' = a r + w``, ``a = exp(-g_c dt)``,
  ``Var w = q_c^2 (1 - a^2) / (2 g_c)``, ``d' = d``, ``f' = f``;
* observation ``z = x + v``, ``v ~ N(0, sigma_o^2 I)`` (or Student-t with ``dof`` degrees
  of freedom, for trackers with outliers).

Given ``(c, s)`` the triple ``(d, f, r)`` is linear-Gaussian, so each particle carries its
Kalman mean (``(d, 3)``) and covariance (``3 x 3``, the same for every coordinate) of
``(d, f, r)`` (a Rao-Blackwellised particle filter): the likelihood of ``z_t`` is
``N(z_t | mu_c(s) + h m, (h C h^T + sigma_o^2) I)``, ``h = (1 - b, b, 1)``, never sharper
than the model's real errors. Only the discrete component, the phase and the speed are sampled.

Model kinds, chosen per label by held-out likelihood on the demonstrations
(:func:`fit_label`): ``"primitive"`` with ``K = 1, 2, 4, 8`` components (k-means over the
demonstrations resampled to ``P`` phase points) and ``"in-place"`` (one place, the mean of the
positions, and the deviation's drift around it: drawing, cutting, gluing, writing). The
noises are learned from the residuals of the demonstrations about their component (the AR(1)
fit of the deviation), the speeds from their durations (log-normal per component).

The label posterior is tempered, ``p(i | z_1:t) ∝ p(i) p(z_1:t | i)^(1 / tau)``, with the
temperature ``tau`` chosen by cross-validation on the training demonstrations
(:func:`cross_validated_temperature`; 1 is plain Bayes): the models' own misfit to a new
recording is evidence the plain posterior counts in full.

A frame with a NaN observation ("not seen") is a prediction-only step; time steps may be
uneven; ``start="anywhere"`` draws the initial phase uniformly (recordings that start in
the middle of an action).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtri

__all__ = [
    "N_PHASE",
    "KINDS",
    "PrimitiveModel",
    "PrimitiveRepertoire",
    "PrimitiveConfig",
    "PrimitiveState",
    "fit_component_model",
    "fit_label",
    "primitive_repertoire",
    "init_primitive_state",
    "primitive_step",
    "run_primitive_filter",
    "label_log_evidence",
    "cross_validated_temperature",
    "model_from_dict",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Phase points of a mean path.
N_PHASE = 50
#: The model kinds of this module.
KINDS = ("primitive", "in-place")
#: Candidate numbers of components of a "primitive" label (held-out likelihood picks one).
COMPONENTS = (1, 2, 4, 8)
_LOG2PI = math.log(2.0 * math.pi)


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

    def to_dict(self) -> dict[str, Any]:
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
                }
                for w, lm, ls, mu in zip(
                    self.weights, self.log_rate_mean, self.log_rate_std, self.means, strict=True
                )
            ],
            "deviation": {
                "gain": float(self.dev_gain),
                "q": float(self.dev_q),
                "initial_std": float(self.dev_init),
                "goal_std": float(self.goal_std),
            },
            "heldout_loglik": None
            if not math.isfinite(self.heldout_loglik)
            else float(self.heldout_loglik),
            "candidates": {k: float(v) for k, v in self.candidates.items()},
            "n_trials": int(self.n_trials),
            "n_frames": int(self.n_frames),
        }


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
        :func:`cross_validated_temperature` on the training demonstrations (1: plain Bayes).
        It changes how sure the posterior is, never which label leads under a uniform prior.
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
) -> PrimitiveRepertoire:
    """Pack phase-indexed models for the filter (prior normalised; uniform if omitted).

    ``temperature`` (> 0) tempers the label posterior (see :class:`PrimitiveRepertoire`).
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
    P = max(m.means.shape[1] for m in models)
    means, cm, cp, lm, ls, g, q, e0, gs, prog = [], [], [], [], [], [], [], [], [], []
    for i, m in enumerate(models):
        for k in range(m.means.shape[0]):
            mu = m.means[k]
            if mu.shape[0] != P:  # resample to the common phase grid
                s0 = np.linspace(0, 1, mu.shape[0])
                mu = np.stack(
                    [np.interp(np.linspace(0, 1, P), s0, mu[:, j]) for j in range(mu.shape[1])], 1
                )
            means.append(mu)
            prog.append(np.zeros(P) if m.kind == "in-place" else _progress(mu))
            cm.append(i)
            cp.append(p[i] * m.weights[k])
            lm.append(m.log_rate_mean[k])
            ls.append(m.log_rate_std[k])
            g.append(m.dev_gain)
            q.append(m.dev_q)
            e0.append(m.dev_init)
            gs.append(m.goal_std)
    mean_start = np.mean([mm.means[:, 0].mean(axis=0) for mm in models], axis=0)
    return PrimitiveRepertoire(
        models,
        p,
        float(sigma_o),
        np.asarray(start if start is not None else mean_start, dtype=float),
        np.stack(means),
        np.asarray(cm, dtype=np.int64),
        np.asarray(cp) / np.sum(cp),
        np.asarray(lm, dtype=float),
        np.asarray(ls, dtype=float),
        np.asarray(g, dtype=float),
        np.asarray(q, dtype=float),
        np.asarray(e0, dtype=float),
        np.asarray(gs, dtype=float),
        np.stack(prog),
        float(temperature),
    )


def _progress(mu: Array) -> Array:
    """Fraction of a path's length covered at each phase point, shape (P,) (0 if it stays)."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(mu, axis=0), axis=1))])
    return arc / arc[-1] if arc[-1] > 1e-9 else np.zeros(len(mu))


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
        ``log p(i) + log p(z_1:t | i) / tau``: the unnormalised log posterior over the
        models (``tau`` the repertoire's temperature, 1 by default).
    """

    comp: IntArray
    phase: Array
    log_rate: Array
    dev_mean: Array
    dev_cov: Array
    logw: Array
    log_evidence: Array


def _path_at(means: Array, comp: IntArray, phase: Array) -> Array:
    """``mu_c(s)`` by linear interpolation on the phase grid, shape (N, d)."""
    P = means.shape[1]
    f = np.clip(phase, 0.0, 1.0) * (P - 1)
    k = np.minimum(f.astype(np.int64), P - 2)
    a = (f - k)[:, None]
    return (1.0 - a) * means[comp, k] + a * means[comp, k + 1]


def _progress_at(progress: Array, comp: IntArray, phase: Array) -> Array:
    """``b_c(s)`` by linear interpolation, shape (N,)."""
    P = progress.shape[1]
    f = np.clip(phase, 0.0, 1.0) * (P - 1)
    k = np.minimum(f.astype(np.int64), P - 2)
    a = f - k
    return (1.0 - a) * progress[comp, k] + a * progress[comp, k + 1]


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
    if dt > 0:
        lr = lr + config.rate_walk * math.sqrt(dt) * rng.standard_normal(N)
        phase = np.minimum(phase + dt * np.exp(lr), 1.0)
        g = rep.dev_gain[comp]
        a = np.exp(-g * dt)
        m = m.copy()
        m[:, :, 2] *= a[:, None]  # d and f stay, r decays
        C = C.copy()
        C[:, 2, :2] *= a[:, None]
        C[:, :2, 2] *= a[:, None]
        C[:, 2, 2] = a * a * C[:, 2, 2] + rep.dev_q[comp] ** 2 * (1.0 - a * a) / (2.0 * g)
    mu = _path_at(rep.means, comp, phase)
    b = _progress_at(rep.progress, comp, phase)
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
        log_ev = log_ev + lse / rep.temperature
        # a model whose particles all underflowed keeps them, evenly weighted (its
        # evidence is -inf, its posterior 0)
        logw = np.where(ok[lab], lw - np.where(ok, lse, 0.0)[lab], -np.log(counts[lab]))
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
    return PrimitiveState(comp, phase, lr, m, C, logw, log_ev), post, mean, ess, loglik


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
        out[f] = (state.log_evidence - log_prior) * rep.temperature
    out[:, ~np.isfinite(log_prior)] = -np.inf  # models of prior 0 (never weighed)
    return out


def cross_validated_temperature(
    recordings: Mapping[str, Sequence[tuple[Array, Array]]],
    models: Sequence[PrimitiveModel],
    *,
    sigma_o: float,
    prior: ArrayLike | None,
    rng: np.random.Generator,
    n_folds: int = 3,
    max_scored: int = 6,
    n_particles: int = 500,
) -> tuple[float, dict[float, float]]:
    """The label posterior's temperature, by cross-validation over the demonstrations.

    The recordings of every label are dealt into ``n_folds`` folds (seeded shuffle); for
    each fold every label's model is refitted on the other folds (of the kind and number
    of components already chosen, :func:`fit_component_model`) and the bank of filters
    (``n_particles``, untempered) run on at most ``max_scored`` held-out recordings per
    label. :func:`mirrorsim.understand.calibration.fit_temperature` then picks the
    temperature whose tempered posterior has the best mean Brier score at 10 %, 20 %, ...,
    100 % of each recording. Only training demonstrations are used.

    Parameters
    ----------
    recordings : mapping label -> sequence of (t (T,), z (T, d))
    models : sequence of PrimitiveModel
        The models fitted on all recordings (their kinds and ``K`` are kept).
    sigma_o : float
    prior : array_like, shape (M,), or None (uniform)
    rng : numpy.random.Generator

    Returns
    -------
    temperature : float
        1.0 when a label has fewer than ``n_folds`` recordings (nothing to hold out).
    scores : dict
        ``tau -> mean Brier score of the tempered posterior`` (empty when not fitted).
    """
    from mirrorsim.understand.calibration import fit_temperature

    models = list(models)
    labels = [m.label for m in models]
    recs = {lab: list(recordings[lab]) for lab in labels}
    if n_folds < 2 or any(len(r) < n_folds for r in recs.values()):
        return 1.0, {}
    fold_of = {lab: rng.permutation(len(r)) % n_folds for lab, r in recs.items()}
    cfg = PrimitiveConfig(n_particles=max(int(n_particles), len(models)))
    evs, truth = [], []
    for j in range(n_folds):
        fold_models = [
            fit_component_model(
                m.label,
                [r for r, f in zip(recs[m.label], fold_of[m.label], strict=True) if f != j],
                m.kind,
                len(m.weights),
                rng,
            )
            for m in models
        ]
        rep = primitive_repertoire(fold_models, prior, sigma_o=sigma_o)
        for i, lab in enumerate(labels):
            held = [r for r, f in zip(recs[lab], fold_of[lab], strict=True) if f == j]
            for t, z in held[:max_scored]:
                evs.append(label_log_evidence(rep, z, t, cfg, rng=rng))
                truth.append(i)
    with np.errstate(divide="ignore"):
        log_prior = np.log(primitive_repertoire(models, prior, sigma_o=sigma_o).prior)
    return fit_temperature(evs, np.asarray(truth), log_prior)


# ------------------------------------------------------------------------ learning


def _resample_path(t: Array, z: Array, P: int) -> Array:
    """A recording on ``P`` phase points of its normalised time (NaN frames skipped)."""
    ok = np.all(np.isfinite(z), axis=1)
    tt, zz = t[ok], z[ok]
    s = (tt - t[0]) / max(t[-1] - t[0], 1e-9)
    grid = np.linspace(0.0, 1.0, P)
    return np.stack([np.interp(grid, s, zz[:, j]) for j in range(z.shape[1])], axis=1)


def _kmeans(X: Array, K: int, rng: np.random.Generator, iters: int = 30) -> IntArray:
    """k-means (k-means++ start) on the rows of X; returns the assignment."""
    n = X.shape[0]
    centres = [X[rng.integers(n)]]
    for _ in range(1, K):
        d2 = np.min([np.sum((X - c) ** 2, axis=1) for c in centres], axis=0)
        centres.append(X[rng.choice(n, p=d2 / d2.sum())] if d2.sum() > 0 else X[rng.integers(n)])
    C = np.stack(centres)
    assign = np.zeros(n, dtype=np.int64)
    for _ in range(iters):
        new = np.argmin(((X[:, None, :] - C[None]) ** 2).sum(axis=2), axis=1)
        if _ > 0 and np.array_equal(new, assign):
            break
        assign = new
        for k in range(K):
            if np.any(assign == k):
                C[k] = X[assign == k].mean(axis=0)
    return assign


def fit_component_model(
    label: str,
    recordings: Sequence[tuple[Array, Array]],
    kind: str,
    n_components: int,
    rng: np.random.Generator,
    *,
    n_phase: int = N_PHASE,
    target: str | None = None,
    action: str | None = None,
) -> PrimitiveModel:
    """Fit one label's model of the given kind and number of components.

    Parameters
    ----------
    label : str
    recordings : sequence of (t (T,), z (T, d))
        The label's demonstrations (NaN rows: not seen).
    kind : {"primitive", "in-place"}
    n_components : int
        ``K`` (capped by the number of recordings); 1 for "in-place".
    rng : numpy.random.Generator
        For the k-means start.

    Returns
    -------
    PrimitiveModel
        Deviation noise from the residuals of the recordings about their component's path
        (an AR(1) fit, ``e_{k+1} = a e_k + w`` with ``a = exp(-g dt)``).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, found {kind!r}")
    recs = [(np.asarray(t, float), np.asarray(z, float)) for t, z in recordings]
    recs = [r for r in recs if len(r[0]) >= 2 and np.sum(np.all(np.isfinite(r[1]), axis=1)) >= 2]
    if not recs:
        raise ValueError(f"label {label!r}: no recording with two or more seen frames")
    d = recs[0][1].shape[1]
    paths = np.stack([_resample_path(t, z, n_phase) for t, z in recs])  # (n, P, d)
    n = len(recs)
    if kind == "in-place":
        K = 1
        allpos = np.concatenate([z[np.all(np.isfinite(z), axis=1)] for _, z in recs])
        means = np.broadcast_to(allpos.mean(axis=0), (1, n_phase, d)).copy()
        assign = np.zeros(n, dtype=np.int64)
    else:
        # start offsets removed (faded along the mean path) before clustering and averaging
        mean0 = paths.mean(axis=0)
        fade0 = 1.0 - _progress(mean0)
        aligned = paths - fade0[None, :, None] * (paths[:, :1, :] - mean0[0])
        K = max(1, min(int(n_components), n))
        assign = _kmeans(aligned.reshape(n, -1), K, rng) if K > 1 else np.zeros(n, np.int64)
        used = np.unique(assign)
        assign = np.searchsorted(used, assign)
        K = len(used)
        means = np.stack([aligned[assign == k].mean(axis=0) for k in range(K)])
    weights = np.bincount(assign, minlength=K) / n
    lrate = np.array([-math.log(max(t[-1] - t[0], 1e-3)) for t, _ in recs])
    pooled_std = float(np.std(lrate)) if n > 1 else 0.3
    lm, ls = np.empty(K), np.empty(K)
    for k in range(K):
        r = lrate[assign == k]
        lm[k] = r.mean()
        ls[k] = max(float(np.std(r)) if len(r) > 2 else pooled_std, 0.1)
    # residuals about the component's path: the start offset d (the first seen frame's;
    # for a motion in place the recording's mean offset), the goal offset f (the last seen
    # frame's, faded in along the path) and the deviation r_t, AR(1)
    prog = (
        np.zeros((K, n_phase)) if kind == "in-place" else np.stack([_progress(mu) for mu in means])
    )
    e_prev, e_next, dts, firsts, lasts = [], [], [], [], []
    for (t, z), c in zip(recs, assign, strict=True):
        s = (t - t[0]) / max(t[-1] - t[0], 1e-9)
        cc = np.full(len(t), c)
        e = z - _path_at(means, cc, s)
        ok = np.all(np.isfinite(e), axis=1)
        d0 = e[ok].mean(axis=0) if kind == "in-place" else e[ok][0]
        f0 = np.zeros(d) if kind == "in-place" else e[ok][-1]
        firsts.append(d0)
        lasts.append(f0)
        b = _progress_at(prog, cc, s)[:, None]
        e = e - (1.0 - b) * d0 - b * f0
        both = ok[1:] & ok[:-1]
        e_prev.append(e[:-1][both])
        e_next.append(e[1:][both])
        dts.append(np.diff(t)[both])
    ep, en = np.concatenate(e_prev), np.concatenate(e_next)
    dt = float(np.median(np.concatenate(dts))) if len(ep) else 0.05
    if len(ep) >= 3:
        a = float(np.sum(ep * en) / max(np.sum(ep * ep), 1e-18))
        a = float(np.clip(a, 0.05, math.exp(-0.05 * dt)))
        innov = float(np.mean((en - a * ep) ** 2))
    else:
        a, innov = math.exp(-1.0 * dt), float(np.mean(np.concatenate([f for f in firsts])) ** 2)
    g = -math.log(a) / dt
    q = math.sqrt(max(innov, 1e-10) * 2.0 * g / (1.0 - a * a))
    e0 = float(np.sqrt(np.mean(np.square(firsts)))) if firsts else q / math.sqrt(2 * g)
    gstd = 0.0 if kind == "in-place" else float(np.sqrt(np.mean(np.square(lasts))))
    tgt, act = (label.partition("/")[0], label.partition("/")[2]) if "/" in label else (None, label)
    return PrimitiveModel(
        label,
        target if target is not None else tgt,
        action if action is not None else act,
        kind,
        means,
        weights,
        lm,
        ls,
        g,
        q,
        max(e0, 1e-3),
        gstd,
        n_trials=n,
        n_frames=int(sum(len(t) for t, _ in recs)),
    )


def fit_label(
    label: str,
    recordings: Sequence[tuple[Array, Array]],
    *,
    sigma_o: float,
    rng: np.random.Generator,
    kinds: Sequence[str] = KINDS,
    components: Sequence[int] = COMPONENTS,
    n_particles: int = 64,
    max_scored: int = 8,
) -> PrimitiveModel:
    """The label's model, its kind and number of components chosen by held-out likelihood.

    Every candidate (``"primitive"`` with each ``K`` of ``components`` that leaves at least
    two recordings per component, and ``"in-place"``) is fitted on half of the label's
    recordings and scored by the filter's log evidence of the other half (and the other way
    round; at most ``max_scored`` recordings of each half are scored, with ``n_particles``);
    the best mean log-likelihood per frame wins and is refitted on all recordings.
    With fewer than 4 recordings the one-component primitive is taken unscored.
    """
    recs = list(recordings)
    n = len(recs)
    cands: list[tuple[str, int]] = []
    for kind in kinds:
        if kind == "in-place":
            cands.append(("in-place", 1))
        elif kind == "primitive":
            cands.extend(("primitive", K) for K in components if K == 1 or 2 * K <= n // 2)
        else:
            raise ValueError(f"kind must be one of {KINDS}, found {kind!r}")
    if n < 4 or len(cands) == 1:
        kind, K = cands[0] if cands else ("primitive", 1)
        return fit_component_model(label, recs, kind, K, rng)
    order = rng.permutation(n)
    halves = (order[::2], order[1::2])
    cfg = PrimitiveConfig(n_particles=n_particles)
    scores: dict[str, float] = {}
    for kind, K in cands:
        total, frames = 0.0, 0
        for a, b in (halves, halves[::-1]):
            model = fit_component_model(label, [recs[i] for i in a], kind, K, rng)
            rep = primitive_repertoire([model], sigma_o=sigma_o)
            for i in b[:max_scored]:
                t, z = recs[i]
                _, _, _, ll = run_primitive_filter(rep, z, t, cfg, rng=rng)
                total += float(ll.sum())
                frames += int(np.sum(np.all(np.isfinite(z), axis=1)))
        scores[f"{kind}/{K}"] = total / max(frames, 1)
    best = max(scores, key=scores.get)
    kind, _, k = best.partition("/")
    model = fit_component_model(label, recs, kind, int(k), rng)
    return model._replace(heldout_loglik=scores[best], candidates=scores)


# ------------------------------------------------------------------------ reading


def _nonneg(v: float, path: Any, where: str) -> float:
    from mirrorsim.io import InputError

    if v < 0:
        raise InputError(
            f"expected a non-negative number, found {v!r}",
            path=path,
            field=f"{where}.deviation.goal_std",
        )
    return v


def model_from_dict(m: Mapping[str, Any], dim: int, path: Any, where: str) -> PrimitiveModel:
    """Validate one REPERTOIRE.json (version 2) model of kind "primitive" or "in-place"."""
    from mirrorsim.io import InputError

    def num(obj: Any, key: str, field: str, positive: bool = True) -> float:
        v = obj.get(key) if isinstance(obj, Mapping) else None
        if (
            not isinstance(v, (int, float))
            or isinstance(v, bool)
            or not math.isfinite(v)
            or (positive and v <= 0)
        ):
            want = "a positive number" if positive else "a finite number"
            raise InputError(f"expected {want}, found {v!r}", path=path, field=f"{field}.{key}")
        return float(v)

    kind = m.get("kind")
    comps = m.get("components")
    if not isinstance(comps, list) or not comps:
        raise InputError(
            "expected a non-empty list of components", path=path, field=f"{where}.components"
        )
    means, w, lm, ls = [], [], [], []
    for k, c in enumerate(comps):
        cw = f"{where}.components[{k}]"
        if not isinstance(c, Mapping):
            raise InputError("expected an object", path=path, field=cw)
        w.append(num(c, "weight", cw))
        lm.append(num(c, "log_rate_mean", cw, positive=False))
        ls.append(num(c, "log_rate_std", cw))
        mu = c.get("mean")
        try:
            arr = np.asarray(mu, dtype=float)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.ndim != 2 or arr.shape[1] != dim or arr.shape[0] < 2 or not np.isfinite(arr).all():
            raise InputError(
                f"expected a list of 2 or more [{dim} numbers] phase points",
                path=path,
                field=f"{cw}.mean",
            )
        means.append(arr)
    if len({a.shape[0] for a in means}) != 1:
        raise InputError(
            "every component needs the same number of phase points",
            path=path,
            field=f"{where}.components",
        )
    dev = m.get("deviation")
    if not isinstance(dev, Mapping):
        raise InputError("expected an object", path=path, field=f"{where}.deviation")
    weights = np.asarray(w)
    label = m["label"]
    tgt, act = (label.partition("/")[0], label.partition("/")[2]) if "/" in label else (None, label)
    h = m.get("heldout_loglik")
    return PrimitiveModel(
        label,
        m.get("target", tgt),
        m.get("action", act),
        str(kind),
        np.stack(means),
        weights / weights.sum(),
        np.asarray(lm),
        np.asarray(ls),
        num(dev, "gain", f"{where}.deviation"),
        num(dev, "q", f"{where}.deviation"),
        num(dev, "initial_std", f"{where}.deviation"),
        _nonneg(num(dev, "goal_std", f"{where}.deviation", positive=False), path, where)
        if "goal_std" in dev
        else 0.0,
        float(h) if isinstance(h, (int, float)) and not isinstance(h, bool) else math.nan,
        dict(m.get("candidates") or {}),
        int(m.get("n_trials", 0) or 0),
        int(m.get("n_frames", 0) or 0),
    )
