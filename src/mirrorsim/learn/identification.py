"""Identifying the object of Eq. 2.75 so that the answer is right or refused (thesis 2.4, 2.6.1).

:func:`identify_object` wraps the trajectory learner (:func:`mirrorsim.learn.trajectory.
learn_trajectory`, thesis 2.4.3) on the mass-spring-damper model of Eq. 2.75-2.76 with what
a user's recordings need before its M, B, K can be believed:

1. **A consistent start.** Ordinary least squares of the velocity row
   ``ydot_{t+1} = w0 y_t + w1 ydot_t + w2 u_t`` on the noisy outputs is biased (errors in
   variables: the regressors ``y_t, ydot_t`` carry the output noise). Two consistent
   starts replace it: the bias-compensated least squares
   ``w = (X^T X - N diag(q_y, q_v, 0))^-1 X^T ydot_+`` with the noise variances estimated
   from the data (:func:`estimate_output_noise`), and instrumental variables with the
   lagged outputs ``y_{t-1}, ydot_{t-1}`` (independent of the noise at ``t`` and ``t+1``)
   and ``u_t`` as instruments. OLS is kept as a third start.
2. **Several starts, convergence monitored.** The learner runs from the first start; the
   others are tried when the first answer is suspicious (not converged, non-physical,
   innovations that the model does not explain); the fit with the largest log posterior
   (``log p(y | w) + log P(w)``, one common prior) is kept. Whether the objective ever
   decreased along the passes is reported (``monotone``).
3. **The checks** (:mod:`mirrorsim.learn.object_checks`, re-exported here): the innovations'
   whiteness and NIS, what the data determine (excitation), physical values, and the
   :func:`verdict` that refuses or accepts.

The command line (``mirrorsim learn object``) maps a refusal of kind ``"data"`` to exit
code 2 and the other problems to exit code 3 (docs/object-learning.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.gaussian import Moment
from mirrorsim.learn.object_checks import (
    EXCITATION_MAX_COND,
    MIN_EQUATIONS_PER_UNKNOWN,
    POOR_REL_STD,
    UNCERTAIN_KINDS,
    InnovationDiagnostics,
    NotExcited,
    Problem,
    check_data,
    excitation,
    excitation_order,
    innovation_diagnostics,
    judge_estimate,
    problems_of,
    verdict,
)

__all__ = [
    "NotExcited",
    "Problem",
    "InnovationDiagnostics",
    "ObjectFit",
    "estimate_output_noise",
    "consistent_starts",
    "innovation_diagnostics",
    "check_data",
    "excitation",
    "excitation_order",
    "problems_of",
    "identify_object",
    "MODELS",
    "EXCITATION_MAX_COND",
    "MIN_EQUATIONS_PER_UNKNOWN",
    "POOR_REL_STD",
    "UNCERTAIN_KINDS",
    "verdict",
]

Array = NDArray[np.float64]

#: The models ``identify_object`` fits: the zero-order-hold discretisation of the
#: continuous object (the default) and the thesis's Euler model of Eq. 2.75.
MODELS = ("zoh", "euler")


@dataclass(frozen=True)
class ObjectFit:
    """M, B, K learned from recorded trials, with everything needed to judge them.

    Attributes
    ----------
    M, B, K : float
        Estimates (``M = dt / w2``, ``B = (1 - w1) / w2``, ``K = -w0 / w2``; may be
        non-physical, see ``problems``).
    std : ndarray, shape (3,)
        Posterior standard deviations of (M, B, K) (delta method); NaN (with ``cov``) where
        the ``zoh`` fit's Hessian is not positive definite (no maximum, no std).
    cov : ndarray, shape (3, 3)
    weights : ndarray, shape (3,)
        ``w = [-K/M dt, 1 - B/M dt, dt/M]`` of Eq. 2.75.
    weights_cov : ndarray, shape (3, 3)
    output_noise_var : ndarray, shape (2,)
        ``Q`` diagonal used (y, ydot).
    converged : bool
    n_iter : int
        Passes of the kept start.
    monotone : bool
        The log posterior never decreased between accepted passes of the kept start.
    log_posterior : float
        ``log p(y | w) + log P(w)`` at the estimate.
    starts : tuple of str
        The starts tried, in order; ``start`` is the one kept.
    start : str
    diagnostics : InnovationDiagnostics
    relative_cond : float
        Condition number of the information matrix of (log M, log B, log K).
    relative_std : ndarray, shape (3,)
        ``std / |estimate|``.
    problems : tuple of Problem
    model : str
        ``"euler"`` (Eq. 2.75, the trajectory learner) or ``"zoh"`` (the continuous object
        sampled exactly, :mod:`mirrorsim.learn.continuous`; then ``weights`` are M, B, K).
    """

    M: float
    B: float
    K: float
    std: Array
    cov: Array
    weights: Array
    weights_cov: Array
    output_noise_var: Array
    converged: bool
    n_iter: int
    monotone: bool
    log_posterior: float
    starts: tuple[str, ...]
    start: str
    diagnostics: InnovationDiagnostics
    relative_cond: float
    relative_std: Array
    problems: tuple[Problem, ...]
    model: str = "euler"

    def __post_init__(self) -> None:
        for name in ("std", "cov", "weights", "weights_cov", "output_noise_var", "relative_std"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def physical(self) -> bool:
        return not any(p.kind == "nonphysical" for p in self.problems)

    @property
    def undetermined(self) -> tuple[str, ...]:
        return tuple(n for p in self.problems if p.kind == "undetermined" for n in p.parameters)


# --------------------------------------------------------------------------- inputs


def _as_trials(
    controls: Sequence[ArrayLike], outputs: Sequence[ArrayLike]
) -> list[tuple[Array, Array]]:
    if len(controls) != len(outputs):
        raise ValueError(f"{len(controls)} control sequences for {len(outputs)} output sequences")
    out = []
    for k, (u, y) in enumerate(zip(controls, outputs, strict=True)):
        u = np.asarray(u, dtype=float).reshape(-1)
        y = np.asarray(y, dtype=float)
        if y.ndim != 2 or y.shape[1] != 2 or y.shape[0] != u.shape[0] + 1:
            raise ValueError(
                f"trial {k}: T controls need outputs of shape (T + 1, 2) (y, ydot); found "
                f"{u.shape[0]} controls and outputs {y.shape}"
            )
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
            raise ValueError(f"trial {k}: controls and outputs must be finite")
        out.append((u, y))
    if not out:
        raise ValueError("at least one trial is needed")
    return out


def _prepared(
    controls: Sequence[ArrayLike],
    outputs: Sequence[ArrayLike],
    dt: float,
    output_var: ArrayLike | None,
) -> tuple[list[tuple[Array, Array]], Array, bool]:
    """Checked trials, the noise variances (2,) (given, or estimated) and whether given.

    Raises :class:`NotExcited` (:func:`check_data`) or ``ValueError`` (malformed input).
    """
    trials = _as_trials(controls, outputs)
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds, found {dt}")
    check_data(trials, dt)
    if output_var is None:
        return trials, estimate_output_noise(trials, dt), False
    q = np.broadcast_to(np.asarray(output_var, dtype=float), (2,)).copy()
    if not np.all(q > 0):
        raise ValueError(f"output_var must be positive, found {q}")
    return trials, q, True


def estimate_output_noise(trials: Sequence[tuple[Array, Array]], dt: float) -> Array:
    """Output noise variances ``(q_y, q_v)`` (2,) from the data alone.

    ``q_y`` from the kinematic row of Eq. 2.75, which has no unknown:
    ``r_t = y_{t+1} - y_t - dt ydot_t`` has variance ``2 q_y + dt^2 q_v`` (exact for the
    Euler object). ``q_v`` from the residual of the velocity row at the instrumental-variable
    weights ``w`` (consistent whatever the noise): ``e_t = ydot_{t+1} - w . (y_t, ydot_t,
    u_t)`` has variance ``q_v (1 + w1^2) + w0^2 q_y``; when that is not available, from the
    second differences of ``ydot`` (variance ``6 q_v`` plus the motion's own: an
    over-estimate for forces that jump). :func:`identify_object` refines both by EM.
    """
    d2 = [np.diff(y[:, 1], n=2) for _, y in trials if y.shape[0] >= 3]
    qv = float(np.mean(np.concatenate(d2) ** 2) / 6.0) if d2 else 0.0
    r_all = np.concatenate([y[1:, 0] - y[:-1, 0] - dt * y[:-1, 1] for _, y in trials])
    qy = max(float((np.mean(r_all**2) - dt * dt * qv) / 2.0), 0.0)
    iv = _iv(trials)
    if iv is not None:
        X, target = _regression(trials)[::2]
        e = target - X @ iv
        qv_iv = (float(np.mean(e * e)) - iv[0] ** 2 * qy) / (1.0 + iv[1] ** 2)
        if 0.0 < qv_iv < qv:
            qv = qv_iv
            qy = max(float((np.mean(r_all**2) - dt * dt * qv) / 2.0), 0.0)
    floor = 1e-12
    return np.array([max(qy, floor), max(qv, floor)])


def _iv(trials: Sequence[tuple[Array, Array]]) -> Array | None:
    """Instrumental-variable weights (3,) of the velocity row, or None."""
    iv = _regression(trials, lag=1)
    if iv is None:
        return None
    Xl, Z, tl = iv
    try:
        w = np.linalg.solve(Z.T @ Xl, Z.T @ tl)
    except np.linalg.LinAlgError:
        return None
    return w if np.all(np.isfinite(w)) else None


def _regression(trials: Sequence[tuple[Array, Array]], lag: int = 0):
    X, Z, target = [], [], []
    for u, y in trials:
        T = u.shape[0]
        if T <= lag:
            continue
        X.append(np.column_stack([y[lag:T, 0], y[lag:T, 1], u[lag:]]))
        target.append(y[lag + 1 :, 1])
        if lag:
            Z.append(np.column_stack([y[: T - lag, 0], y[: T - lag, 1], u[lag:]]))
    if not X:
        return None
    return (
        np.concatenate(X),
        np.concatenate(Z) if Z else None,
        np.concatenate(target),
    )


def consistent_starts(trials: Sequence[tuple[Array, Array]], q: Array) -> dict[str, Array]:
    """Starting weights (3,) for the learner: bias-compensated LS, instrumental variables, OLS.

    Parameters
    ----------
    trials : sequence of (u (T,), y (T + 1, 2))
    q : ndarray, shape (2,)
        Output noise variances of ``y`` and ``ydot``.

    Returns
    -------
    dict
        ``{"bcls": w, "iv": w, "ols": w}`` in that order, leaving out the ones that are
        not defined (singular systems, or no positive ``dt/M``).
    """
    starts: dict[str, Array] = {}
    reg = _regression(trials)
    if reg is None:
        return starts
    X, _, target = reg
    N = X.shape[0]
    XtX = X.T @ X
    Xty = X.T @ target
    try:
        w = np.linalg.solve(XtX - N * np.diag([q[0], q[1], 0.0]), Xty)
        starts["bcls"] = w
    except np.linalg.LinAlgError:
        pass
    iv = _iv(trials)
    if iv is not None:
        starts["iv"] = iv
    try:
        starts["ols"] = np.linalg.lstsq(X, target, rcond=None)[0]
    except np.linalg.LinAlgError:
        pass
    return {k: v for k, v in starts.items() if np.all(np.isfinite(v)) and v[2] > 0}


def _innovations(model, w, data, noise):
    """One state sweep at ``w``: innovations, their covariances and ``log p(y | w)``."""
    from mirrorsim.learn.trajectory import linearise, state_sweeps

    lins = [linearise(model, w, tr, noise) for tr in data]
    es, Ss, ll = [], [], 0.0
    groups: dict[int, list[int]] = {}
    for k, tr in enumerate(data):
        groups.setdefault(tr.controls.shape[0], []).append(k)
    for idx in groups.values():
        swept = state_sweeps([data[k] for k in idx], noise, [lins[k] for k in idx])
        for k, (beliefs, msgs) in zip(idx, swept, strict=True):
            lin, tr = lins[k], data[k]
            obs = ~np.isnan(tr.outputs).any(axis=1)
            pred = np.einsum("tij,tj->ti", lin.Jg, msgs.pred_means) + lin.y_off
            es.append((tr.outputs - pred)[obs])
            Ss.append(msgs.innov_covs[obs])
            ll += beliefs.log_likelihood
    return es, Ss, ll


# --------------------------------------------------------------------------- the fit


class _Run(NamedTuple):
    name: str
    fit: object
    w: Array
    W: Array
    log_post: float
    diag: InnovationDiagnostics
    monotone: bool


def _mbk(w: Array, dt: float, W: Array) -> tuple[Array, Array, Array]:
    from mirrorsim.models.linear import params_to_mbk

    m = params_to_mbk(w, dt, W, require_positive_mass=False)
    return np.array([m.M, m.B, m.K]), m.std, m.cov


def _suspicious(run: _Run, dt: float) -> bool:
    """Worth trying the other starts: not converged, non-physical or undetermined, or
    innovations the model does not explain (Ljung-Box p < 0.001 or NIS outside its interval)."""
    mbk, std, _ = _mbk(run.w, dt, run.W)
    bad = [p for p in problems_of(mbk, std, True, 0) if p.kind != "poorly-determined"]
    return bool(not run.fit.converged or bad or run.diag.ljung_box_p < 1e-3 or not run.diag.nis_ok)


def identify_object(
    controls: Sequence[ArrayLike],
    outputs: Sequence[ArrayLike],
    dt: float,
    *,
    output_var: ArrayLike | None = None,
    state_var: float = 1e-6,
    max_iter: int = 100,
    multistart: bool | None = None,
    noise_updates: int = 3,
    model: str = "zoh",
) -> ObjectFit:
    """Learn M, B, K of Eq. 2.75 from recorded trials, with the checks of this module.

    Parameters
    ----------
    controls : sequence of array_like, shape (T_k,)
        Forces ``u_0 .. u_{T-1}`` of each trial (``u_t`` acts from ``t`` to ``t + dt``).
    outputs : sequence of array_like, shape (T_k + 1, 2)
        Observed ``(y, ydot)`` at ``t = 0 .. T``.
    dt : float
    output_var : array_like, shape (2,) or scalar, optional
        Noise variances of ``y`` and ``ydot``; when not given they are estimated
        (:func:`estimate_output_noise`) and refined by up to ``noise_updates`` EM updates
        ``Q = mean_t E[(y_t - x_t)^2]`` under the smoothed states.
    state_var : float
        The forward model's covariance ``C`` (times the identity, Eq. 2.7).
    max_iter : int
        Passes of the learner per start.
    multistart : bool, optional
        Always (True) or never (False) try every start; by default (None) the other starts
        are tried only when the first answer is suspicious.
    noise_updates : int
    model : {"zoh", "euler"}
        ``"zoh"`` (the default): the physical, continuous-time M, B, K of the object sampled
        exactly with the force held from ``t`` to ``t + dt`` (zero-order hold), fitted by
        maximum likelihood (:func:`mirrorsim.learn.continuous.identify_zoh`, started from
        this function's consistent starts). ``"euler"``: the thesis's model, Eq. 2.75, fitted
        by the trajectory learner (2.4.3); its weights map to M, B, K exactly only when the
        data obey Eq. 2.75.

    Returns
    -------
    ObjectFit

    Raises
    ------
    NotExcited
        The data cannot determine M, B, K (:func:`check_data`, :func:`excitation`).
    ValueError
        Malformed arrays.
    """
    from mirrorsim.learn.trajectory import Noise, learn_trajectory, make_trial
    from mirrorsim.models.linear import msd_model

    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, found {model!r}")
    if model == "zoh":
        from mirrorsim.learn.continuous import identify_zoh

        return identify_zoh(
            controls, outputs, dt, output_var=output_var, state_var=state_var, max_iter=max_iter
        )
    trials, q, fixed_q = _prepared(controls, outputs, dt, output_var)
    model = msd_model(dt)
    starts = consistent_starts(trials, q)
    if not starts:
        starts = {"unit": np.array([-dt, 1.0 - dt, dt])}  # M = B = K = 1
    first = next(iter(starts.values()))
    # One prior for every start (so that their log posteriors compare): vague, centred on
    # the first consistent start, ten times its magnitude wide.
    s = 10.0 * np.maximum(np.abs(first), 0.1)
    prior = Moment(first, np.diag(s * s))

    def fit_from(name: str, w0: Array, Q: Array) -> _Run:
        noise = Noise(state_var * np.eye(2), np.diag(Q))
        data = [
            make_trial(u[:, None], y, Moment(y[0], 100.0 * np.diag(Q) + 1e-9 * np.eye(2)))
            for u, y in trials
        ]
        fit = learn_trajectory(
            model,
            prior,
            data,
            noise,
            max_iter=max_iter,
            init=Moment(w0, prior.cov),
            warn=False,
        )
        w, W = fit.posterior
        es, Ss, ll = _innovations(model, w, data, noise)
        d = w - prior.mean
        log_post = ll - 0.5 * float(d @ np.linalg.solve(prior.cov, d))
        lls = fit.log_likelihoods
        monotone = bool(np.all(np.diff(np.maximum.accumulate(lls)) >= 0))
        return _Run(name, fit, w, W, log_post, innovation_diagnostics(es, Ss), monotone)

    def smoothed_noise(run: _Run) -> Array:
        qs = np.zeros(2)
        cnt = 0
        for (_u, y), st in zip(trials, run.fit.states, strict=True):
            r = y - st.means
            qs += np.sum(r * r, axis=0) + np.einsum("tii->i", st.covs)
            cnt += y.shape[0]
        return np.maximum(qs / cnt, 1e-12)

    names = list(starts)
    runs = [fit_from(names[0], starts[names[0]], q)]
    if not fixed_q:
        for _ in range(noise_updates):
            q_new = smoothed_noise(runs[-1])
            if np.all(np.abs(q_new / q - 1.0) < 0.05):
                break
            q = q_new
            runs[-1] = fit_from(names[0], runs[-1].w, q)
    do_all = multistart if multistart is not None else _suspicious(runs[0], dt)
    if do_all:
        for name in names[1:]:
            runs.append(fit_from(name, starts[name], q))
        # and a physical start: the first one with |B| and |K| reflected to be positive
        mbk0, _, _ = _mbk(runs[0].w, dt, runs[0].W)
        if mbk0[0] > 0:
            from mirrorsim.models.linear import mbk_to_params

            phys = mbk_to_params(mbk0[0], abs(mbk0[1]), abs(mbk0[2]) + 1e-3, dt)
            runs.append(fit_from("physical", phys, q))
    best = max(runs, key=lambda r: r.log_post if np.isfinite(r.log_post) else -np.inf)
    mbk, std, cov = _mbk(best.w, dt, best.W)
    problems, cond, rel = judge_estimate(
        mbk, std, cov, bool(best.fit.converged), int(best.fit.n_iter), trials, dt
    )
    return ObjectFit(
        float(mbk[0]),
        float(mbk[1]),
        float(mbk[2]),
        std,
        cov,
        best.w,
        best.W,
        q,
        bool(best.fit.converged),
        int(best.fit.n_iter),
        best.monotone,
        float(best.log_post),
        tuple(r.name for r in runs),
        best.name,
        best.diag,
        cond,
        rel,
        tuple(problems),
    )
