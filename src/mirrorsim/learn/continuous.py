"""The physical (continuous-time) M, B, K of a recorded object (issue 10, session 6).

A real object obeys ``M x'' + B x' + K x = u`` in continuous time. Recorded at ``dt`` with
the force ``u_t`` held from ``t`` to ``t + dt`` (zero-order hold), its sampled states obey
exactly ``x_{t+1} = A x_t + b u_t`` with ``[[A, b], [0, 1]] = expm([[Ac, bc], [0, 0]] dt)``
(:func:`mirrorsim.sim.msd.zoh_matrices`). The thesis's Euler model (Eq. 2.75) is the first
order of that expansion: fine while ``omega dt`` is small, but at 100 Hz an object with
``K/M = 1000`` (``omega dt = 0.32``) is far from it and the Euler weights map to biased
M, B, K. :func:`identify_zoh` estimates M, B, K of the exact model:

1. **Starts** from the consistent (bias-compensated) least squares of
   :mod:`mirrorsim.learn.identification`: of both rows of the exact model, turned into
   ``Ac`` by the matrix logarithm (``"zoh-bcls"``), and the Euler starts (bias-compensated,
   instrumental variables, OLS) read as M, B, K. The start of largest likelihood is
   refined first.
2. **Maximum likelihood**: the exact-model Kalman log-likelihood of the outputs
   (:func:`zoh_log_likelihood`; state noise ``C = state_var I``, each trial's initial state
   ``N(y_0, 100 Q + 1e-9 I)`` as for the Euler learner) maximised by
   :func:`scipy.optimize.minimize` (BFGS) over ``(log |M|, B / s_B, K / s_K)`` (``s`` the
   start's magnitudes: B and K may come out negative, so that a non-physical object is
   reported, not hidden by the parametrisation) and, when the noise is not given, over
   ``log q_y, log q_v`` too.
3. **Posterior covariance** from the Hessian of the negative log-likelihood (central
   differences), the noise's block marginalised; ``converged`` when the Newton step left
   is below 1 % of a posterior std (``g^T H^-1 g < 1e-4``). A Hessian that is not positive
   definite has no posterior std: the covariance and std are NaN (``null`` in JSON), the
   fit is ``"not-converged"`` with the smallest eigenvalue named (issue 10's fit that
   printed a std of 0), and the determination and excitation checks, which need a
   covariance, are skipped.
4. **The same checks and verdict** as the Euler learner (:mod:`mirrorsim.learn.object_checks`)
   with the exact model's innovations, and one more: innovations that are not white
   (Ljung-Box p below :data:`~mirrorsim.learn.object_checks.MISFIT_P`) are a ``"misfit"``,
   refused (exit 3); the other starts are refined too when the first
   answer is suspicious, and the fit of largest likelihood is kept.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import linalg, optimize

from mirrorsim.learn.object_checks import (
    Problem,
    innovation_diagnostics,
    judge_estimate,
    misfit_problem,
    problems_of,
)
from mirrorsim.sim.msd import zoh_matrices, zoh_responses

__all__ = ["zoh_log_likelihood", "zoh_start", "zoh_cramer_rao", "identify_zoh"]

Array = NDArray[np.float64]
_LOG2PI = math.log(2.0 * math.pi)


def zoh_log_likelihood(
    mbk: ArrayLike,
    trials: Sequence[tuple[Array, Array]],
    dt: float,
    q: ArrayLike,
    state_var: float = 1e-6,
    *,
    innovations: bool = False,
):
    """Kalman log-likelihood ``log p(y | M, B, K)`` of the zero-order-hold object.

    Model: ``x_{t+1} = A x_t + b u_t + N(0, state_var I)``, ``y_t = x_t + N(0, diag(q))``
    with ``(A, b)`` of :func:`mirrorsim.sim.msd.zoh_matrices`; each trial's initial state
    ``N(y_0, 100 diag(q) + 1e-9 I)`` (as for the Euler learner). The covariance recursion
    does not depend on the data and is run once for the longest trial; the means are a
    loop over scalars (no per-step array overhead).

    Parameters
    ----------
    mbk : array_like, shape (3,)
        M (non-zero), B, K.
    trials : sequence of (u (T,), y (T + 1, 2))
    dt : float
    q : array_like, shape (2,)
        Output noise variances of ``y`` and ``ydot``.
    state_var : float
    innovations : bool
        Also return the innovations and their covariances.

    Returns
    -------
    ll : float
        ``-inf`` where the model is not finite.
    es, Ss : list of ndarray, shapes (T_k + 1, 2) and (T_k + 1, 2, 2)
        Only with ``innovations``.
    """
    M, Bd, K = (float(v) for v in mbk)
    qy, qv = (float(v) for v in q)
    A, b = zoh_matrices(M, Bd, K, dt)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return (-np.inf, [], []) if innovations else -np.inf
    a00, a01, a10, a11 = (float(v) for v in A.ravel())
    b0, b1 = float(b[0]), float(b[1])
    c = float(state_var)
    T = max(y.shape[0] for _, y in trials)
    # covariance recursion, shared by all trials: per step gain, S^-1 and log det S
    gains = []
    pp00, pp01, pp11 = 100.0 * qy + 1e-9, 0.0, 100.0 * qv + 1e-9
    p00 = p01 = p11 = 0.0  # the posterior covariance after each step
    for t in range(T):
        if t:
            # predict P = A P A^T + c I from the posterior (p00, p01, p11)
            t00 = a00 * p00 + a01 * p01
            t01 = a00 * p01 + a01 * p11
            t10 = a10 * p00 + a11 * p01
            t11 = a10 * p01 + a11 * p11
            pp00 = t00 * a00 + t01 * a01 + c
            pp01 = t00 * a10 + t01 * a11
            pp11 = t10 * a10 + t11 * a11 + c
        s00, s11 = pp00 + qy, pp11 + qv
        det = s00 * s11 - pp01 * pp01
        if not det > 0:
            return (-np.inf, [], []) if innovations else -np.inf
        i00, i01, i11 = s11 / det, -pp01 / det, s00 / det
        k00 = pp00 * i00 + pp01 * i01
        k01 = pp00 * i01 + pp01 * i11
        k10 = pp01 * i00 + pp11 * i01
        k11 = pp01 * i01 + pp11 * i11
        p00 = pp00 - (k00 * pp00 + k01 * pp01)
        p01 = pp01 - (k00 * pp01 + k01 * pp11)
        p11 = pp11 - (k10 * pp01 + k11 * pp11)
        gains.append((k00, k01, k10, k11, i00, i01, i11, math.log(det), s00, pp01, s11))
    ll = 0.0
    es, Ss = [], []
    for u, y in trials:
        n = y.shape[0]
        uu = u.tolist()
        y0s = y[:, 0].tolist()
        y1s = y[:, 1].tolist()
        m0, m1 = y0s[0], y1s[0]  # the prior mean of x_0
        quad = 0.0
        e_list = [] if innovations else None
        for t in range(n):
            g = gains[t]
            if t:
                ut = uu[t - 1]
                m0, m1 = a00 * m0 + a01 * m1 + b0 * ut, a10 * m0 + a11 * m1 + b1 * ut
            e0 = y0s[t] - m0
            e1 = y1s[t] - m1
            quad += e0 * (g[4] * e0 + g[5] * e1) + e1 * (g[5] * e0 + g[6] * e1)
            m0 += g[0] * e0 + g[1] * e1
            m1 += g[2] * e0 + g[3] * e1
            if e_list is not None:
                e_list.append((e0, e1))
        logdet = sum(g[7] for g in gains[:n])
        ll += -0.5 * (quad + logdet + 2 * n * _LOG2PI)
        if innovations:
            es.append(np.array(e_list))
            G = np.array(gains[:n])
            Ss.append(np.stack([G[:, 8], G[:, 9], G[:, 9], G[:, 10]], axis=1).reshape(n, 2, 2))
    if not math.isfinite(ll):
        ll = -np.inf
    return (ll, es, Ss) if innovations else ll


def zoh_start(trials: Sequence[tuple[Array, Array]], q: ArrayLike, dt: float) -> Array | None:
    """M, B, K (3,) from the bias-compensated least squares of the exact model's two rows.

    ``[y_{t+1}, ydot_{t+1}] = [y_t, ydot_t, u_t] W`` with ``W = (X^T X - N diag(q_y, q_v, 0))^-1
    X^T Y`` (consistent when the outputs carry noise: errors in variables), then
    ``Ac = logm(A) / dt`` gives ``K/M = -Ac[1, 0]`` and ``B/M = -Ac[1, 1]``, and ``M`` is the
    least-squares scale of ``b`` against the ``b`` of a unit mass. ``None`` when the
    regression is singular or the logarithm is not real.
    """
    X = np.concatenate([np.column_stack([y[:-1], u]) for u, y in trials])
    Y = np.concatenate([y[1:] for _, y in trials])
    N = X.shape[0]
    qq = np.asarray(q, dtype=float)
    try:
        W = np.linalg.solve(X.T @ X - N * np.diag([qq[0], qq[1], 0.0]), X.T @ Y)
    except np.linalg.LinAlgError:
        return None
    A, b = W[:2].T, W[2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            L = linalg.logm(A)
        except (ValueError, np.linalg.LinAlgError):
            return None
    if not np.all(np.isfinite(L)) or np.max(np.abs(np.imag(L))) > 1e-8 * max(
        1.0, float(np.max(np.abs(L)))
    ):
        return None
    Ac = np.real(L) / dt
    k_m, b_m = -Ac[1, 0], -Ac[1, 1]
    _, b_unit = zoh_matrices(1.0, b_m, k_m, dt)
    inv_m = float(b_unit @ b) / float(b_unit @ b_unit)
    if not (np.isfinite(inv_m) and inv_m != 0):
        return None
    M = 1.0 / inv_m
    return np.array([M, b_m * M, k_m * M])


def zoh_cramer_rao(mbk: ArrayLike, controls: Sequence[ArrayLike], q: ArrayLike, dt: float) -> Array:
    """Relative Cramer-Rao std (3,) of M, B, K of the zero-order-hold object (output error).

    The outputs' sensitivities to ``log M, log B, log K`` (central differences of
    :func:`mirrorsim.sim.msd.zoh_responses`, step 1e-5) from rest (the trials start at
    rest), the initial state of every trial a nuisance (Schur complement of its
    information, from the free responses); the std of a log is the relative std. ``inf``
    where the information is singular.

    Parameters
    ----------
    mbk : array_like, shape (3,)
        The true M, B, K (positive).
    controls : sequence of array_like, shape (T_k,)
    q : array_like, shape (2,)
        Output noise variances.
    dt : float
    """
    true = np.asarray(mbk, dtype=float)
    qi = 1.0 / np.asarray(q, dtype=float)
    info = np.zeros((3, 3))
    h = 1e-5
    for u in controls:
        sens = []
        for j in range(3):
            up, dn = true.copy(), true.copy()
            up[j] *= math.exp(h)
            dn[j] *= math.exp(-h)
            sens.append((zoh_responses(*up, u, dt)[0] - zoh_responses(*dn, u, dt)[0]) / (2 * h))
        s = np.stack(sens)
        free = zoh_responses(*true, u, dt)[1]
        Iww = np.einsum("jti,i,kti->jk", s, qi, s)
        Iwx = np.einsum("jti,i,kti->jk", s, qi, free)
        Ixx = np.einsum("jti,i,kti->jk", free, qi, free)
        info += Iww - Iwx @ np.linalg.solve(Ixx, Iwx.T)
    try:
        return np.sqrt(np.clip(np.diag(np.linalg.inv(info)), 0, None))
    except np.linalg.LinAlgError:
        return np.full(3, np.inf)


def _derivatives(f, x: Array, h: Array) -> tuple[Array, Array]:
    """Central-difference Hessian (n, n) and gradient (n,) of a scalar function at ``x``
    with steps ``h``, from the same evaluations."""
    n = x.shape[0]
    H = np.zeros((n, n))
    g = np.zeros(n)
    f0 = f(x)
    for i in range(n):
        ei = np.zeros(n)
        ei[i] = h[i]
        fp, fm = f(x + ei), f(x - ei)
        g[i] = (fp - fm) / (2 * h[i])
        H[i, i] = (fp - 2 * f0 + fm) / (h[i] * h[i])
        for j in range(i):
            ej = np.zeros(n)
            ej[j] = h[j]
            H[i, j] = H[j, i] = (
                f(x + ei + ej) - f(x + ei - ej) - f(x - ei + ej) + f(x - ei - ej)
            ) / (4 * h[i] * h[j])
    return H, g


class _Fit:
    """One maximum-likelihood refinement from a start (internal)."""

    def __init__(self, name, mbk, q, cov, ll, converged, n_iter, monotone, min_eig):
        self.name, self.mbk, self.q, self.cov = name, mbk, q, cov
        self.ll, self.converged, self.n_iter, self.monotone = ll, converged, n_iter, monotone
        self.min_eig = min_eig  # smallest eigenvalue of the Hessian of the nll at mbk


def _std_of(cov: Array) -> Array:
    """Standard deviations (3,) from a covariance's diagonal; NaN where it is negative
    (no std: a Hessian that is not positive definite), ``inf`` stays ``inf``."""
    d = np.diag(cov)
    with np.errstate(invalid="ignore"):
        return np.where(d >= 0, np.sqrt(np.abs(d)), np.where(np.isposinf(d), np.inf, np.nan))


def _refine(name, start, trials, dt, q0, fixed_q, state_var, max_iter) -> _Fit:
    sign = 1.0 if start[0] > 0 else -1.0
    sB = max(abs(float(start[1])), 1e-3 * abs(float(start[0])), 1e-9)
    sK = max(abs(float(start[2])), 1e-3 * abs(float(start[0])), 1e-9)

    def unpack(x):
        mbk = np.array([sign * math.exp(x[0]), sB * x[1], sK * x[2]])
        q = q0 if fixed_q else np.exp(x[3:5])
        return mbk, q

    seen: dict[bytes, float] = {}  # the last values (BFGS's callback asks again)

    def nll(x):
        key = np.asarray(x, float).tobytes()
        if key in seen:
            return seen[key]
        if not np.all(np.isfinite(x)) or abs(x[0]) > 700 or np.any(np.abs(x[3:5]) > 700):
            return np.inf
        mbk, q = unpack(x)
        val = -zoh_log_likelihood(mbk, trials, dt, q, state_var)
        if len(seen) > 64:
            seen.clear()
        seen[key] = val if np.isfinite(val) else np.inf
        return seen[key]

    x0 = [math.log(abs(float(start[0]))), float(start[1]) / sB, float(start[2]) / sK]
    if not fixed_q:
        x0 += list(np.log(q0))
    x0 = np.array(x0)
    trace: list[float] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimize.minimize(
            nll,
            x0,
            method="BFGS",
            callback=lambda xk: trace.append(nll(xk)),
            options={"maxiter": max_iter, "gtol": 1e-6},
        )
    x = res.x
    h = np.full(x.shape[0], 1e-4)
    H, g = _derivatives(nll, x, h)
    converged = False
    try:
        Hi = np.linalg.inv(H)
        dec = float(g @ Hi @ g)
        if np.isfinite(dec) and dec > 1e-4 and np.all(np.linalg.eigvalsh(H) > 0):
            # one Newton step from where BFGS stopped, kept if it improves
            xn = x - Hi @ g
            if nll(xn) < nll(x):
                x = xn
                H, g = _derivatives(nll, x, h)
                Hi = np.linalg.inv(H)
                dec = float(g @ Hi @ g)
        converged = bool(np.isfinite(dec) and dec < 1e-4 and np.all(np.linalg.eigvalsh(H) > 0))
    except np.linalg.LinAlgError:
        Hi = np.full(H.shape, np.inf)
    min_eig = float(np.linalg.eigvalsh(H)[0]) if np.all(np.isfinite(H)) else math.nan
    mbk, q = unpack(x)
    J = np.diag([abs(mbk[0]), sB, sK])  # d(M, B, K) / d(x_0..2)
    with np.errstate(invalid="ignore", over="ignore"):
        cov = J @ Hi[:3, :3] @ J
    if not converged:
        cov = np.where(np.isfinite(cov), cov, np.inf)
    if not min_eig > 0 and np.all(np.isfinite(Hi)):
        # not a maximum: H^-1 is no covariance (a clipped negative variance read as std 0)
        cov = np.full((3, 3), np.nan)
    objective = [float(nll(x0)), *trace]
    monotone = bool(np.all(np.diff(objective) <= 1e-9 * max(1.0, abs(objective[0]))))
    return _Fit(
        name, mbk, np.asarray(q, float), cov, -nll(x), converged, int(res.nit), monotone, min_eig
    )


def _hessian_problems(fit: _Fit) -> tuple[Problem, ...]:
    """The problems of a fit whose Hessian is not positive definite (no posterior std).

    The non-physical check of :func:`problems_of` still applies; ``undetermined`` and
    ``poorly-determined`` need a std and are left out; ``not-converged`` names the Hessian.
    """
    return (
        *problems_of(fit.mbk, np.zeros(3), True, fit.n_iter),  # std 0: only "nonphysical"
        Problem(
            "not-converged",
            f"the learner stopped after {fit.n_iter} passes at a point that is not a maximum "
            "of the likelihood: the Hessian of the negative log-likelihood there is not "
            f"positive definite (smallest eigenvalue {fit.min_eig:.3g}), so M, B and K have "
            "no posterior std (reported as nan; null in JSON)",
        ),
    )


def identify_zoh(
    controls: Sequence[ArrayLike],
    outputs: Sequence[ArrayLike],
    dt: float,
    *,
    output_var: ArrayLike | None = None,
    state_var: float = 1e-6,
    max_iter: int = 100,
):
    """Learn the physical M, B, K of the zero-order-hold object, with the checks.

    Parameters
    ----------
    controls : sequence of array_like, shape (T_k,)
        Forces ``u_0 .. u_{T-1}``, ``u_t`` held from ``t`` to ``t + dt``.
    outputs : sequence of array_like, shape (T_k + 1, 2)
        Observed ``(y, ydot)`` at ``t = 0 .. T``.
    dt : float
    output_var : array_like, shape (2,) or scalar, optional
        Noise variances of ``y`` and ``ydot``; estimated with M, B, K when not given
        (started from :func:`mirrorsim.learn.identification.estimate_output_noise`).
    state_var : float
        State noise ``C`` of the model (times the identity).
    max_iter : int
        BFGS iterations per start.

    Returns
    -------
    mirrorsim.learn.identification.ObjectFit
        With ``model = "zoh"``; ``weights`` are (M, B, K) and ``weights_cov`` their
        covariance; ``log_posterior`` is the log-likelihood (no prior); ``n_iter`` the
        BFGS iterations of the kept start.

    Raises
    ------
    NotExcited
        The data cannot determine M, B, K.
    ValueError
        Malformed arrays.
    """
    from mirrorsim.learn.identification import ObjectFit, _prepared, consistent_starts

    if not (state_var > 0 and np.isfinite(state_var)):
        raise ValueError(f"state_var must be positive, found {state_var}")
    trials, q, fixed_q = _prepared(controls, outputs, dt, output_var)
    starts: dict[str, Array] = {}
    z = zoh_start(trials, q, dt)
    if z is not None and np.all(np.isfinite(z)):
        starts["zoh-bcls"] = z
    for name, w in consistent_starts(trials, q).items():
        starts[name] = np.array([dt / w[2], (1.0 - w[1]) / w[2], -w[0] / w[2]])
    starts = {k: v for k, v in starts.items() if np.all(np.isfinite(v)) and v[0] != 0}
    if not starts:
        starts = {"unit": np.array([1.0, 1.0, 1.0])}
    order = sorted(starts, key=lambda k: -zoh_log_likelihood(starts[k], trials, dt, q, state_var))
    fits = [_refine(order[0], starts[order[0]], trials, dt, q, fixed_q, state_var, max_iter)]

    def suspicious(f: _Fit) -> bool:
        bad = [
            p for p in problems_of(f.mbk, _std_of(f.cov), True, 0) if p.kind != "poorly-determined"
        ]
        return bool(not f.converged or bad)

    if suspicious(fits[0]):
        for name in order[1:]:
            fits.append(_refine(name, starts[name], trials, dt, q, fixed_q, state_var, max_iter))
        if fits[0].mbk[0] > 0:  # a physical start: the first answer with |B|, |K|
            phys = np.abs(fits[0].mbk) + np.array([0.0, 1e-3, 1e-3]) * abs(fits[0].mbk[0])
            fits.append(_refine("physical", phys, trials, dt, q, fixed_q, state_var, max_iter))
    best = max(fits, key=lambda f: f.ll if np.isfinite(f.ll) else -np.inf)
    mbk, cov = best.mbk, best.cov
    std = _std_of(cov)
    ll, es, Ss = zoh_log_likelihood(mbk, trials, dt, best.q, state_var, innovations=True)
    diag = innovation_diagnostics(es, Ss)
    if np.all(np.isnan(cov)):  # Hessian not positive definite: no covariance to judge
        problems, cond, rel = _hessian_problems(best), math.nan, np.full(3, np.nan)
    else:
        problems, cond, rel = judge_estimate(mbk, std, cov, best.converged, best.n_iter, trials, dt)
    misfit = misfit_problem(diag)
    if misfit is not None:
        problems = (*problems, misfit)
    return ObjectFit(
        float(mbk[0]),
        float(mbk[1]),
        float(mbk[2]),
        std,
        cov,
        mbk,
        cov,
        best.q,
        best.converged,
        best.n_iter,
        best.monotone,
        float(ll),
        tuple(f.name for f in fits),
        best.name,
        diag,
        cond,
        rel,
        tuple(problems),
        "zoh",
    )
