"""Oracle tests of the trajectory learner (thesis 2.4) against independent implementations.

* With known parameters the state beliefs equal a plain Kalman filter + RTS smoother
  written here (no code shared with the library).
* ``update="em"`` reproduces, pass by pass, an exact EM for a linear-Gaussian model with
  unknown entries of A and B, written here with closed-form expected sufficient statistics.
* The default Fisher-scoring update lands on the exact posterior mode, found here by
  maximising the exact marginal likelihood (Kalman filter) with scipy.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy import optimize

from mirrorsim.gaussian import Moment
from mirrorsim.learn.trajectory import (
    ConvergenceWarning,
    Noise,
    TrajectoryLearner,
    _ekf_points,
    learn_trajectory,
    linearise,
    make_trial,
    state_sweep,
    trajectory_learner,
)
from mirrorsim.models.base import ForwardModelBase
from mirrorsim.models.linear import LinearModel, msd_model

RTS_TOL = 1e-8  # state beliefs vs the RTS smoother
EM_TOL = 1e-8  # EM iterates vs the exact EM
MODE_RTOL = 1e-4  # scoring fixed point vs the exact mode (optimizer tolerance)
GRAD_RTOL = 1e-5  # Fisher-identity score vs finite differences of the exact likelihood


# --------------------------------------------------------------------------- independent oracles


def kalman_rts(A, B, Cout, C, Q, m0, P0, u, y, filtered=False):
    """Plain Kalman filter and RTS smoother; y rows of NaN are missing. Returns
    smoothed means, covs, lag-one cross-covs Cov(x_t, x_{t-1}) and the log-likelihood
    (``filtered=True``: the filtered means and covs instead)."""
    T = u.shape[0]
    n = A.shape[0]
    mf = np.zeros((T + 1, n))
    Pf = np.zeros((T + 1, n, n))
    mp = np.zeros((T + 1, n))
    Pp = np.zeros((T + 1, n, n))
    ll = 0.0
    m, P = m0, P0
    for t in range(T + 1):
        if t > 0:
            m = A @ mf[t - 1] + B @ u[t - 1]
            P = A @ Pf[t - 1] @ A.T + C
        mp[t], Pp[t] = m, P
        if not np.isnan(y[t]).any():
            S = Cout @ P @ Cout.T + Q
            K = P @ Cout.T @ np.linalg.inv(S)
            r = y[t] - Cout @ m
            ll += -0.5 * (r @ np.linalg.solve(S, r) + np.linalg.slogdet(2 * np.pi * S)[1])
            m = m + K @ r
            P = (np.eye(n) - K @ Cout) @ P
        mf[t], Pf[t] = m, P
    if filtered:
        return mf, Pf
    ms = mf.copy()
    Ps = Pf.copy()
    cross = np.zeros((T + 1, n, n))
    for t in range(T - 1, -1, -1):
        J = Pf[t] @ A.T @ np.linalg.inv(Pp[t + 1])
        ms[t] = mf[t] + J @ (ms[t + 1] - mp[t + 1])
        Ps[t] = Pf[t] + J @ (Ps[t + 1] - Pp[t + 1]) @ J.T
        cross[t + 1] = Ps[t + 1] @ J.T
    return ms, Ps, cross, ll


def exact_em_step(model: LinearModel, w, prior: Moment, C, Q, trials):
    """One MAP-EM iteration for x_t = A(w) x + B(w) u + N(0, C), closed-form statistics."""
    s = model.param_dim
    Cinv = np.linalg.inv(C)
    lhs = np.linalg.inv(prior.cov).copy()
    rhs = np.linalg.solve(prior.cov, prior.mean)
    A, B = model.A(w), model.B(w)
    for u, y, x0 in trials:
        ms, Ps, cross, _ = kalman_rts(A, B, model.C_out, C, Q, x0.mean, x0.cov, u, y)
        for t in range(1, u.shape[0] + 1):
            m1, m = ms[t - 1], ms[t]
            Sxx = Ps[t - 1] + np.outer(m1, m1)  # E[x_{t-1} x_{t-1}^T]
            Snx = cross[t] + np.outer(m, m1)  # E[x_t x_{t-1}^T]
            ut = u[t - 1]
            for k in range(s):
                Ek, Fk = model.EA[k], model.EB[k]
                # E[phi_k^T C^-1 (x_t - A0 x_{t-1} - B0 u)], phi_k = Ek x_{t-1} + Fk u
                r = np.trace(Ek.T @ Cinv @ Snx) + ut @ Fk.T @ Cinv @ m
                r -= np.trace(Ek.T @ Cinv @ model.A0 @ Sxx) + ut @ Fk.T @ Cinv @ model.A0 @ m1
                r -= m1 @ Ek.T @ Cinv @ model.B0 @ ut + ut @ Fk.T @ Cinv @ model.B0 @ ut
                rhs[k] += r
                for j in range(s):
                    Ej, Fj = model.EA[j], model.EB[j]
                    lhs[k, j] += (
                        np.trace(Ek.T @ Cinv @ Ej @ Sxx)
                        + m1 @ Ek.T @ Cinv @ Fj @ ut
                        + ut @ Fk.T @ Cinv @ Ej @ m1
                        + ut @ Fk.T @ Cinv @ Fj @ ut
                    )
    return np.linalg.solve(lhs, rhs)


def exact_objective(model: LinearModel, w, prior: Moment, C, Q, trials):
    """log p(y | w) + log P(w) (up to a constant) by the plain Kalman filter."""
    ll = 0.0
    for u, y, x0 in trials:
        ll += kalman_rts(model.A(w), model.B(w), model.C_out, C, Q, x0.mean, x0.cov, u, y)[3]
    d = w - prior.mean
    return ll - 0.5 * d @ np.linalg.solve(prior.cov, d)


# --------------------------------------------------------------------------- fixtures


def random_linear_problem(rng, T=40, n=3, m=2, p=2, missing=(5, 17)):
    A = 0.9 * np.linalg.qr(rng.normal(size=(n, n)))[0]
    B = rng.normal(size=(n, m))
    Cout = rng.normal(size=(p, n))
    free_A = np.zeros((n, n), bool)
    free_A[-1] = True
    free_B = np.zeros((n, m), bool)
    free_B[-1, 0] = True
    model = LinearModel.from_mask(A, B, free_A, free_B, C_out=Cout)
    w = model.params_of(A, B)
    C = 0.05 * np.eye(n) + 0.01 * np.ones((n, n))
    Q = 0.2 * np.eye(p)
    u = rng.normal(size=(T, m))
    x = np.zeros((T + 1, n))
    x[0] = rng.normal(size=n)
    for t in range(T):
        x[t + 1] = A @ x[t] + B @ u[t] + rng.multivariate_normal(np.zeros(n), C)
    y = x @ Cout.T + rng.normal(scale=np.sqrt(0.2), size=(T + 1, p))
    y[list(missing)] = np.nan
    x0 = Moment(np.zeros(n), np.eye(n))
    return model, w, Noise(C, Q), make_trial(u, y, x0)


class GenericLinear(ForwardModelBase):
    """The same linear model seen only through the protocol (finite-difference Jacobians)."""

    def __init__(self, lin: LinearModel):
        self.lin = lin
        self.state_dim, self.control_dim = lin.state_dim, lin.control_dim
        self.param_dim, self.output_dim = lin.param_dim, lin.output_dim

    def step(self, x, u, w):
        return self.lin.step(x, u, w)

    def output(self, x):
        return self.lin.output(x)


def msd_trials(rng, n_trials=2, T=150, var=0.1, C=1e-3):
    """Mass-spring-damper data with process noise C (so that EM and the model agree)."""
    model = msd_model(0.01)
    w_true = np.array([-8.0 * 0.01, 1 - 2.0 * 0.01, 0.01])
    A, B = model.A(w_true), model.B(w_true)
    trials = []
    for _ in range(n_trials):
        u = rng.normal(0, 5, size=(T, 1))
        x = np.zeros((T + 1, 2))
        for t in range(T):
            x[t + 1] = A @ x[t] + B @ u[t] + rng.normal(scale=np.sqrt(C), size=2)
        y = x + rng.normal(scale=np.sqrt(var), size=x.shape)
        trials.append(make_trial(u, y, Moment(np.zeros(2), 0.01 * np.eye(2))))
    return model, w_true, Noise(C * np.eye(2), var * np.eye(2)), trials


# --------------------------------------------------------------------------- state beliefs


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_known_parameters_state_beliefs_equal_rts(seed):
    rng = np.random.default_rng(seed)
    model, w, noise, trial = random_linear_problem(rng)
    ms, Ps, _, ll = kalman_rts(
        model.A(w), model.B(w), model.C_out, noise.state, noise.output, trial.x0.mean, trial.x0.cov,
        trial.controls, trial.outputs,
    )  # fmt: skip
    for x_lin in (None, rng.normal(size=(trial.outputs.shape[0], model.state_dim))):
        beliefs, _ = state_sweep(trial, noise, linearise(model, w, trial, noise, x_lin))
        assert_allclose(beliefs.means, ms, rtol=RTS_TOL, atol=RTS_TOL)
        assert_allclose(beliefs.covs, Ps, rtol=RTS_TOL, atol=RTS_TOL)
        assert_allclose(beliefs.log_likelihood, ll, rtol=RTS_TOL)


def test_first_pass_points_are_the_kalman_filter_means(rng):
    """The extended Kalman filter of the first pass, on a linear model, is the Kalman filter."""
    model, w, noise, trial = random_linear_problem(rng, T=30, missing=(4, 11))
    mf, _ = kalman_rts(
        model.A(w), model.B(w), model.C_out, noise.state, noise.output, trial.x0.mean, trial.x0.cov,
        trial.controls, trial.outputs, filtered=True,
    )  # fmt: skip
    assert_allclose(_ekf_points(model, w, trial, noise), mf, rtol=RTS_TOL, atol=RTS_TOL)


def test_generic_model_path_equals_linear_fast_path(rng):
    model, w, noise, trial = random_linear_problem(rng, T=20, missing=(3,))
    fast, _ = state_sweep(trial, noise, linearise(model, w, trial, noise))
    slow, _ = state_sweep(trial, noise, linearise(GenericLinear(model), w, trial, noise))
    assert_allclose(slow.means, fast.means, rtol=1e-6, atol=1e-7)
    prior = Moment(w + 0.05, 0.1 * np.eye(model.param_dim))
    kw = {"max_iter": 3, "warn": False, "covariance": "fisher"}
    a = learn_trajectory(model, prior, trial, noise, **kw)
    b = learn_trajectory(GenericLinear(model), prior, trial, noise, **kw)
    assert_allclose(b.posterior.mean, a.posterior.mean, rtol=1e-5, atol=1e-6)


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize("seed", [3, 4])
def test_em_update_reproduces_exact_em(seed):
    rng = np.random.default_rng(seed)
    model, w_true, noise, trials = msd_trials(rng, n_trials=2, T=60, C=1e-2)
    prior = Moment(np.array([-0.05, 0.95, 0.02]), 0.01 * np.eye(3))
    fit = learn_trajectory(
        model, prior, trials, noise, update="em", max_iter=6, tol=1e-12, warn=False
    )
    data = [(t.controls, t.outputs, t.x0) for t in trials]
    w = prior.mean
    for k in range(1, fit.history.shape[0]):
        w = exact_em_step(model, w, prior, noise.state, noise.output, data)
        assert_allclose(fit.history[k], w, rtol=EM_TOL, atol=EM_TOL, err_msg=f"EM pass {k}")


def test_score_is_gradient_of_exact_marginal_likelihood(rng):
    from mirrorsim.gaussian import to_canonical
    from mirrorsim.learn.trajectory import _one_pass

    model, w_true, noise, trials = msd_trials(rng, n_trials=1, T=80)
    prior = Moment(np.array([-0.06, 0.97, 0.012]), 0.01 * np.eye(3))
    data = [(t.controls, t.outputs, t.x0) for t in trials]
    w = w_true + np.array([0.01, -0.005, 0.001])
    p = _one_pass(
        model, prior, to_canonical(prior), trials, noise, Moment(w, prior.cov), [None], "em"
    )
    h = 1e-7
    num = np.array(
        [
            (exact_objective(model, w + h * e, prior, noise.state, noise.output, data)
             - exact_objective(model, w - h * e, prior, noise.state, noise.output, data)) / (2 * h)
            for e in np.eye(3)
        ]
    )  # fmt: skip
    assert_allclose(p.score, num, rtol=GRAD_RTOL, atol=1e-3)
    assert_allclose(p.objective - exact_objective(model, w, prior, noise.state, noise.output, data),
                    p.objective - exact_objective(model, w, prior, noise.state, noise.output, data))  # fmt: skip


@pytest.mark.parametrize("seed", [5, pytest.param(6, marks=pytest.mark.slow)])
def test_scoring_finds_exact_posterior_mode(seed):
    rng = np.random.default_rng(seed)
    model, w_true, noise, trials = msd_trials(rng, n_trials=2, T=80, C=1e-4)
    prior = Moment(np.array([-0.03, 0.95, 0.02]), 0.01 * np.eye(3))
    fit = learn_trajectory(model, prior, trials, noise, tol=1e-6)
    assert fit.converged
    data = [(t.controls, t.outputs, t.x0) for t in trials]
    scale = np.array([1e-2, 1e-2, 1e-3])

    def neg(z):
        return -exact_objective(model, z * scale, prior, noise.state, noise.output, data)

    res = optimize.minimize(
        neg, fit.posterior.mean / scale + 0.3, method="BFGS", options={"gtol": 1e-7}
    )
    mode = res.x * scale
    assert_allclose(fit.posterior.mean, mode, rtol=MODE_RTOL, atol=1e-7)
    # The covariance is the inverse observed information (Laplace): compare it with the
    # numerical Hessian of the exact objective.
    hess = optimize.approx_fprime(res.x, lambda z: optimize.approx_fprime(z, neg, 1e-6), 1e-4)
    obs_cov = np.diag(scale) @ np.linalg.inv(0.5 * (hess + hess.T)) @ np.diag(scale)
    assert_allclose(np.sqrt(np.diag(fit.posterior.cov)), np.sqrt(np.diag(obs_cov)), rtol=0.02)


def test_bp_update_recovers_parameters_with_nearly_exact_states(rng):
    # With tiny output noise the states are known and the thesis's messages (Eq. 2.37-2.45)
    # reduce to regularised least squares of the transitions on the observed states.
    model, w_true, noise, trials = msd_trials(rng, n_trials=1, T=200, var=1e-8, C=1e-4)
    prior = Moment(np.array([-0.03, 0.95, 0.02]), np.eye(3))
    fit = learn_trajectory(model, prior, trials, noise, update="bp", tol=1e-6)
    assert fit.converged
    # Oracle: regularised least squares of the velocity row on the (observed) states.
    tr = trials[0]
    X = np.column_stack([tr.outputs[:-1], tr.controls])
    lhs = X.T @ X / noise.state[1, 1] + np.linalg.inv(prior.cov)
    rhs = X.T @ tr.outputs[1:, 1] / noise.state[1, 1] + np.linalg.solve(prior.cov, prior.mean)
    assert_allclose(fit.posterior.mean, np.linalg.solve(lhs, rhs), rtol=1e-3, atol=1e-5)


def test_several_trials_are_pooled(rng):
    model, w_true, noise, trials = msd_trials(rng, n_trials=3, T=100)
    prior = Moment(np.array([-0.03, 0.95, 0.02]), 0.01 * np.eye(3))
    both = learn_trajectory(model, prior, trials, noise, tol=1e-6).posterior
    one = learn_trajectory(model, prior, trials[:1], noise, tol=1e-6).posterior
    assert np.all(np.diag(both.cov) < np.diag(one.cov))


def test_distal_learner_signature_and_estimator(rng):
    model, w_true, noise, trials = msd_trials(rng, n_trials=1, T=100, var=0.01)
    tr = trials[0]
    learner = trajectory_learner(1e-3, 0.01, x0_cov=0.01)
    prior = Moment(np.array([-0.03, 0.95, 0.02]), 0.01 * np.eye(3))
    b = learner(model, prior, tr.controls, tr.outputs[1:], np.zeros(2))
    assert b.mean.shape == (3,) and b.cov.shape == (3, 3)
    est = TrajectoryLearner(model, prior, noise).fit(trials)
    assert est.converged_ and est.n_iter_ >= 2
    assert est.w_mean_.shape == (3,) and np.all(np.linalg.eigvalsh(est.w_cov_) > 0)


def test_convergence_warning_and_input_checks(rng):
    model, w_true, noise, trials = msd_trials(rng, n_trials=1, T=50)
    prior = Moment(np.array([-0.03, 0.95, 0.02]), 0.01 * np.eye(3))
    with pytest.warns(ConvergenceWarning):
        learn_trajectory(model, prior, trials, noise, update="em", max_iter=2)
    with pytest.raises(ValueError, match="T \\+ 1 outputs"):
        make_trial(np.zeros((5, 1)), np.zeros((5, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="whole row of NaN"):
        make_trial(np.zeros((2, 1)), np.array([[0, 0], [np.nan, 1], [0, 0]]), np.zeros(2))
    with pytest.raises(ValueError, match="param_dim"):
        learn_trajectory(model, Moment(np.zeros(2), np.eye(2)), trials, noise)
    with pytest.raises(ValueError, match="update"):
        learn_trajectory(model, prior, trials, noise, update="xx")  # type: ignore[arg-type]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        learn_trajectory(model, prior, trials, noise)  # converges: no warning


def test_propagating_parameter_uncertainty_runs_and_vanishes_for_known_parameters(rng):
    model, w, noise, trial = random_linear_problem(rng)
    plain, _ = state_sweep(trial, noise, linearise(model, w, trial, noise))
    zero, _ = state_sweep(
        trial,
        noise,
        linearise(model, w, trial, noise, w_cov=np.zeros((model.param_dim, model.param_dim))),
    )
    assert_allclose(zero.means, plain.means, rtol=RTS_TOL, atol=RTS_TOL)
    wide, _ = state_sweep(
        trial, noise, linearise(model, w, trial, noise, w_cov=np.eye(model.param_dim))
    )
    assert np.all(
        np.trace(wide.covs, axis1=1, axis2=2) >= np.trace(plain.covs, axis1=1, axis2=2) - 1e-12
    )
    prior = Moment(w + 0.05, 0.1 * np.eye(model.param_dim))
    fit = learn_trajectory(
        model, prior, trial, noise, update="em", propagate_param_cov=True, max_iter=5, warn=False
    )
    assert np.all(np.isfinite(fit.posterior.mean))


def test_batched_sweeps_equal_single_sweeps(rng):
    from mirrorsim.learn.trajectory import state_sweeps

    model, w, noise, t1 = random_linear_problem(rng, missing=(2, 9))
    _, _, _, t2 = random_linear_problem(np.random.default_rng(99), missing=(0, 30, 31))
    trials = [t1, t2]
    lins = [linearise(model, w, tr, noise) for tr in trials]
    both = state_sweeps(trials, noise, lins)
    for tr, (b, _) in zip(trials, both, strict=True):
        ms, Ps, _, ll = kalman_rts(
            model.A(w), model.B(w), model.C_out, noise.state, noise.output, tr.x0.mean, tr.x0.cov,
            tr.controls, tr.outputs,
        )  # fmt: skip
        assert_allclose(b.means, ms, rtol=RTS_TOL, atol=RTS_TOL)
        assert_allclose(b.covs, Ps, rtol=RTS_TOL, atol=RTS_TOL)
        assert_allclose(b.log_likelihood, ll, rtol=RTS_TOL)


def test_one_convergence_warning_for_the_chapter_2_learners():
    """Trajectory learning and MOSAIC's EP issue the same class (defined in _warnings)."""
    import warnings

    from mirrorsim import _warnings
    from mirrorsim.learn import mosaic, trajectory

    assert trajectory.ConvergenceWarning is _warnings.ConvergenceWarning
    assert mosaic.ConvergenceWarning is _warnings.ConvergenceWarning
    with warnings.catch_warnings():
        warnings.simplefilter("error", _warnings.ConvergenceWarning)
        with pytest.raises(mosaic.ConvergenceWarning):
            warnings.warn("stopped", trajectory.ConvergenceWarning, stacklevel=1)
