"""Control by inference: Eq. 2.19-2.22 and the horizon planner against LQR (2.3.2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy import linalg

from mirrorsim.learn.control import plan, plan_lq, single_slice_control
from mirrorsim.models.base import ForwardModelBase
from mirrorsim.models.linear import LinearModel, mbk_to_params, msd_model

RTOL = 1e-8
ATOL = 1e-9


def _spd(rng, d, scale=1.0):
    a = rng.normal(size=(d, d))
    return scale * (a @ a.T / d + 0.5 * np.eye(d))


def _problem(rng, n, m, p, T):
    A = rng.normal(size=(n, n))
    A = 0.95 * A / max(1.0, np.max(np.abs(np.linalg.eigvals(A))))
    return dict(
        A=A,
        B=rng.normal(size=(n, m)),
        a=rng.normal(size=n) * 0.1,
        Cout=rng.normal(size=(p, n)),
        c=rng.normal(size=p) * 0.1,
        x0=rng.normal(size=n),
        y_star=rng.normal(size=(T, p)),
        Qs=_spd(rng, p, 0.5),
        K=_spd(rng, m, 0.3),
        u_bar=rng.normal(size=(T, m)) * 0.2,
    )


def _batch_lqr(A, B, a, Cout, c, x0, y_star, Qs, K, u_bar):
    """Minimise the tracking cost over all controls at once (least squares, no recursion)."""
    T, p = y_star.shape
    n, m = B.shape
    # x_t = Phi_t x0 + sum_{s<t} A^{t-1-s} (B u_s + a); stack y_1..y_T as G u + h.
    G = np.zeros((T * p, T * m))
    h = np.zeros(T * p)
    for t in range(1, T + 1):
        x_free = np.linalg.matrix_power(A, t) @ x0
        for s in range(t):
            Ap = np.linalg.matrix_power(A, t - 1 - s)
            G[(t - 1) * p : t * p, s * m : (s + 1) * m] = Cout @ Ap @ B
            x_free = x_free + Ap @ a
        h[(t - 1) * p : t * p] = Cout @ x_free + c
    Rh = linalg.sqrtm(np.linalg.inv(Qs)).real
    Kh = linalg.sqrtm(K).real
    W = np.kron(np.eye(T), Rh)
    Wk = np.kron(np.eye(T), Kh)
    lhs = np.vstack([W @ G, Wk])
    rhs = np.concatenate([W @ (y_star.ravel() - h), Wk @ u_bar.ravel()])
    return np.linalg.lstsq(lhs, rhs, rcond=None)[0].reshape(T, m)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 4),
    m=st.integers(1, 3),
    p=st.integers(1, 3),
    T=st.integers(1, 8),
)
def test_horizon_control_equals_lqr_batch_solution(seed, n, m, p, T):
    rng = np.random.default_rng(seed)
    pr = _problem(rng, n, m, p, T)
    res = plan_lq(
        pr["A"],
        pr["B"],
        pr["x0"],
        pr["y_star"],
        pr["Qs"],
        pr["K"],
        a=pr["a"],
        Cout=pr["Cout"],
        c=pr["c"],
        u_bar=pr["u_bar"],
    )
    ref = _batch_lqr(**pr)
    assert_allclose(res.controls, ref, rtol=RTOL, atol=ATOL)
    # Without process noise the posterior means are the plan itself.
    assert_allclose(res.state_means, res.states, rtol=1e-7, atol=1e-8)
    assert_allclose(res.control_means, res.controls, rtol=1e-7, atol=1e-8)


def test_stationary_gain_equals_discrete_riccati(rng):
    n, m, p, T = 3, 2, 2, 300
    pr = _problem(rng, n, m, p, T)
    Cout, Qs, K = pr["Cout"], pr["Qs"], pr["K"]
    res = plan_lq(pr["A"], pr["B"], pr["x0"], np.zeros((T, p)), Qs, K, Cout=Cout)
    Qx = Cout.T @ np.linalg.inv(Qs) @ Cout
    P = linalg.solve_discrete_are(pr["A"], pr["B"], Qx, K)
    gain = np.linalg.solve(K + pr["B"].T @ P @ pr["B"], pr["B"].T @ P @ pr["A"])
    assert_allclose(res.feedback[0], -gain, rtol=1e-8, atol=1e-10)
    assert_allclose(res.backward_prec[1], P, rtol=1e-8, atol=1e-10)


def _riccati_gains(A, B, Qx, K, T):
    """Finite-horizon LQR by the Riccati recursion: gains L_0..L_{T-1} of u_t = L_t x_t.

    Cost sum_{t=1..T} x_t' Qx x_t + sum_{t=0..T-1} u_t' K u_t (terminal weight Qx).
    """
    P = Qx
    gains = [None] * T
    for t in range(T - 1, -1, -1):
        L = -np.linalg.solve(K + B.T @ P @ B, B.T @ P @ A)
        gains[t] = L
        P = Qx + A.T @ P @ (A + B @ L)
    return np.array(gains)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_lqr_policy_as_a_linear_feedback_is_the_riccati_solution(seed):
    from mirrorsim.models.inverse import InverseModel, LinearFeedback

    rng = np.random.default_rng(seed)
    n, m, p, T = 3, 2, 2, 12
    pr = _problem(rng, n, m, p, T)
    Cout, Qs, K = pr["Cout"], pr["Qs"], pr["K"]
    res = plan_lq(pr["A"], pr["B"], pr["x0"], np.zeros((T, p)), Qs, K, Cout=Cout)
    gains = _riccati_gains(pr["A"], pr["B"], Cout.T @ np.linalg.inv(Qs) @ Cout, K, T)
    policies = res.policies()
    assert len(policies) == T
    x = rng.normal(size=(5, n))
    for t, law in enumerate(policies):
        assert isinstance(law, LinearFeedback) and isinstance(law, InverseModel)
        assert_allclose(law.feedback, gains[t], rtol=1e-8, atol=1e-10)
        assert_allclose(law.offset, 0.0, atol=1e-10)
        assert_allclose(law.command(x), x @ gains[t].T, rtol=1e-8, atol=1e-10)
        # the plan's own controls are its policy applied along its states
        assert_allclose(law.command(res.states[t][None])[0], res.controls[t], rtol=1e-9, atol=1e-12)
    with pytest.raises(IndexError, match="horizon"):
        res.policy(T)


def test_the_random_walk_policy_returns_the_control_itself(rng):
    from mirrorsim.learn.control import plan_lq_random_walk

    pr = _problem(rng, 2, 1, 2, 6)
    u_prev = np.array([0.4])
    res = plan_lq_random_walk(
        pr["A"], pr["B"], pr["x0"], pr["y_star"], pr["Qs"], pr["K"], u_prev=u_prev
    )
    prev = u_prev
    for t, law in enumerate(res.policies()):
        z = np.concatenate([res.states[t], prev])[None]
        assert_allclose(law.command(z)[0], res.controls[t], rtol=1e-9, atol=1e-12)
        prev = res.controls[t]


def _joint_oracle(pr, C):
    """Posterior marginals of (u_t, x_t) from the explicit joint Gaussian (x0 known)."""
    A, B, a, Cout, c, x0 = pr["A"], pr["B"], pr["a"], pr["Cout"], pr["c"], pr["x0"]
    T, p = pr["y_star"].shape
    n, m = B.shape
    Ki = np.linalg.inv(pr["K"])
    # z = [u_0..u_{T-1}, e_1..e_T]; x_t = mean_t + sum_s (...) z.
    dz = T * m + T * n
    mz = np.concatenate([pr["u_bar"].ravel(), np.zeros(T * n)])
    Sz = linalg.block_diag(*([Ki] * T + [C] * T))
    X = np.zeros((T + 1, n, dz))
    xo = np.zeros((T + 1, n))
    xo[0] = x0
    for t in range(T):
        X[t + 1] = A @ X[t]
        X[t + 1][:, t * m : (t + 1) * m] += B
        X[t + 1][:, T * m + t * n : T * m + (t + 1) * n] += np.eye(n)
        xo[t + 1] = A @ xo[t] + a
    Hy = np.concatenate([Cout @ X[t + 1] for t in range(T)])
    hy = np.concatenate([Cout @ xo[t + 1] + c for t in range(T)])
    Ey = Hy @ mz + hy
    Syy = Hy @ Sz @ Hy.T + np.kron(np.eye(T), pr["Qs"])
    gain = Sz @ Hy.T @ np.linalg.inv(Syy)
    pm = mz + gain @ (pr["y_star"].ravel() - Ey)
    pc = Sz - gain @ Hy @ Sz
    xm = np.array([X[t] @ pm + xo[t] for t in range(T + 1)])
    xc = np.array([X[t] @ pc @ X[t].T for t in range(T + 1)])
    um = pm[: T * m].reshape(T, m)
    uc = np.array([pc[t * m : (t + 1) * m, t * m : (t + 1) * m] for t in range(T)])
    return xm, xc, um, uc


def test_marginals_with_process_noise_equal_joint_gaussian(rng):
    pr = _problem(rng, 3, 2, 2, 6)
    C = _spd(rng, 3, 0.2)
    res = plan_lq(
        pr["A"],
        pr["B"],
        pr["x0"],
        pr["y_star"],
        pr["Qs"],
        pr["K"],
        a=pr["a"],
        Cout=pr["Cout"],
        c=pr["c"],
        u_bar=pr["u_bar"],
        C=C,
    )
    xm, xc, um, uc = _joint_oracle(pr, C)
    assert_allclose(res.state_means, xm, rtol=1e-7, atol=1e-8)
    assert_allclose(res.state_covs, xc, rtol=1e-7, atol=1e-8)
    assert_allclose(res.control_means, um, rtol=1e-7, atol=1e-8)
    assert_allclose(res.control_covs, uc, rtol=1e-7, atol=1e-8)


def test_nan_targets_drop_components(rng):
    pr = _problem(rng, 2, 1, 2, 5)
    y = pr["y_star"].copy()
    y[:, 1] = np.nan
    Qs = np.diag([0.3, 0.7])
    res = plan_lq(pr["A"], pr["B"], pr["x0"], y, Qs, pr["K"], Cout=pr["Cout"])
    one = plan_lq(pr["A"], pr["B"], pr["x0"], y[:, :1], 0.3, pr["K"], Cout=pr["Cout"][:1])
    assert_allclose(res.controls, one.controls, rtol=RTOL, atol=ATOL)


def test_single_slice_control_is_conditioned_joint_gaussian_errata_2_20_2_21(rng):
    """Eq. 2.19 with the corrected 2.20 (inverse) and 2.21 (A = J_g C J_g^T + Q)."""
    n, m, p = 3, 2, 3
    model = LinearModel(
        rng.normal(size=(n, n)),
        rng.normal(size=(n, m)),
        np.zeros((0, n, n)),
        np.zeros((0, n, m)),
        rng.normal(size=(p, n)),
    )
    w = np.zeros(0)
    x, u_prev, y_star = rng.normal(size=n), rng.normal(size=m), rng.normal(size=p)
    C, Q, K, k = _spd(rng, n, 0.4), _spd(rng, p, 0.1), _spd(rng, m, 2.0), rng.normal(size=m)
    post = single_slice_control(model, w, x, u_prev, y_star, C, Q, K=K, k=k)
    # Oracle: u ~ N(u_prev + k, K^-1), x_t = A x + B u + N(0, C), y* = Cout x_t + N(0, Q).
    Ki = np.linalg.inv(K)
    Bm, Co = model.B0, model.C_out
    Ey = Co @ (model.A0 @ x + Bm @ (u_prev + k))
    Syy = Co @ (Bm @ Ki @ Bm.T + C) @ Co.T + Q
    Suy = Ki @ Bm.T @ Co.T
    mean = u_prev + k + Suy @ np.linalg.solve(Syy, y_star - Ey)
    cov = Ki - Suy @ np.linalg.solve(Syy, Suy.T)
    assert_allclose(post.mean, mean, rtol=RTOL, atol=ATOL)
    assert_allclose(post.cov, cov, rtol=RTOL, atol=ATOL)
    # Eq. 2.19 term by term with the corrected J#.
    J = Co @ Bm
    A_ok = Co @ C @ Co.T + Q
    Jsharp = Ki @ J.T @ np.linalg.inv(J @ Ki @ J.T + A_ok)
    y_hat = Co @ model.step(x, u_prev, w)
    assert_allclose(post.gain, Jsharp, rtol=RTOL, atol=ATOL)
    assert_allclose(
        post.mean, u_prev + Jsharp @ (y_star - y_hat) + (np.eye(m) - Jsharp @ J) @ k, rtol=RTOL
    )
    # The printed forms do not give it.
    printed_2_20 = Ki @ J.T @ (J @ Ki @ J.T + A_ok)
    assert not np.allclose(u_prev + printed_2_20 @ (y_star - y_hat), post.mean, rtol=1e-3)
    A_printed = Co @ Q @ Co.T + C
    Js2 = Ki @ J.T @ np.linalg.inv(J @ Ki @ J.T + A_printed)
    assert not np.allclose(Js2, post.gain, rtol=1e-3)


def test_single_slice_equals_horizon_of_one(rng):
    model = msd_model(0.01)
    w = mbk_to_params(1.2, 0.8, 5.0)
    x, y_star = np.array([0.1, -0.2]), np.array([0.15, 0.3])
    C, Q, K = 1e-3 * np.eye(2), np.diag([1e-2, 5e-2]), 0.5
    ss = single_slice_control(model, w, x, np.zeros(1), y_star, C, Q, K=K)
    hz = plan(model, w, x, y_star[None, :], Q, K, C=C)
    assert_allclose(hz.controls[0], ss.mean, rtol=RTOL, atol=ATOL)
    assert_allclose(hz.control_cov[0], ss.cov, rtol=RTOL, atol=ATOL)


class _Pendulum(ForwardModelBase):
    state_dim, control_dim, param_dim, output_dim = 2, 1, 1, 1

    def step(self, x, u, w):
        dt = 0.05
        return np.array([x[0] + dt * x[1], x[1] + dt * (-w[0] * np.sin(x[0]) + u[0])])

    def output(self, x):
        return np.array([x[0]])


def test_iterated_plan_on_nonlinear_model_is_a_stationary_point(rng):
    model = _Pendulum()
    w = np.array([9.8])
    T = 40
    y_star = np.linspace(0, 1.0, T)[:, None]
    res = plan(model, w, np.zeros(2), y_star, 1e-2, 1e-3, n_iter=50, tol=1e-12)
    # The plan's predicted outputs are those of the true model under its controls, and
    # re-planning about it changes nothing (a fixed point of the iteration).
    roll = model.rollout(np.zeros(2), res.controls, w)
    assert_allclose(res.outputs[:, 0], roll[:, 0], atol=1e-6)
    again = plan(model, w, np.zeros(2), y_star, 1e-2, 1e-3, u_init=res.controls)
    assert_allclose(again.controls, res.controls, atol=1e-6)
    assert np.mean((roll[:, 0] - y_star[:, 0]) ** 2) < 1e-2


def test_msd_tracking_is_accurate_with_the_true_model():
    from mirrorsim.sim.msd import MassSpringDamper, simulate, sum_of_sinusoids

    plant = MassSpringDamper(1.0, 2.0, 8.0)
    traj = sum_of_sinusoids(500, plant.dt, np.random.default_rng(0))
    res = plan(msd_model(plant.dt), plant.weights(), traj[0], traj[1:], np.diag([1e-4, 1e-2]), 1e-4)
    sim = simulate(plant, res.controls, traj[0])
    assert np.mean((sim.states[1:, 0] - traj[1:, 0]) ** 2) < 1e-5


def test_bad_shapes_are_named(rng):
    with pytest.raises(ValueError, match="K must have shape"):
        plan_lq(np.eye(2), np.ones((2, 1)), np.zeros(2), np.zeros((3, 2)), 1.0, np.eye(2))
    with pytest.raises(ValueError, match="columns"):
        plan(msd_model(), mbk_to_params(1, 1, 1), np.zeros(2), np.zeros((3, 3)), 1.0, 1.0)


def test_slice_controls_track_the_velocity_target_greedily():
    from mirrorsim.learn.control import slice_controls
    from mirrorsim.sim.msd import MassSpringDamper, simulate, sum_of_sinusoids

    plant = MassSpringDamper(1.0, 2.0, 8.0)
    traj = sum_of_sinusoids(300, plant.dt, np.random.default_rng(1))
    model = msd_model(plant.dt)
    us, xs = slice_controls(
        model, plant.weights(), traj[0], traj[1:], 1e-8, np.diag([1e-2, 1e-4]), K=1e-4
    )
    sim = simulate(plant, us, traj[0])
    assert_allclose(sim.states, xs, rtol=1e-10, atol=1e-12)
    # The control reaches the plant's velocity only (B = [0, dt/M]): velocity is met, and
    # each step's control is the single-slice MAP given the previous one.
    assert np.mean((sim.states[1:, 1] - traj[1:, 1]) ** 2) < 1e-8
    ss = single_slice_control(
        model, plant.weights(), xs[5], us[4], traj[6], 1e-8, np.diag([1e-2, 1e-4]), K=1e-4
    )
    assert_allclose(us[5], ss.mean, rtol=RTOL, atol=ATOL)


def _batch_random_walk(A, B, a, Cout, c, x0, y_star, Qs, K, u_prev, k):
    """Least squares over all controls with the cost sum |u_t - u_{t-1} - k|^2_K."""
    T, p = y_star.shape
    n, m = B.shape
    G = np.zeros((T * p, T * m))
    h = np.zeros(T * p)
    for t in range(1, T + 1):
        x_free = np.linalg.matrix_power(A, t) @ x0
        for s in range(t):
            Ap = np.linalg.matrix_power(A, t - 1 - s)
            G[(t - 1) * p : t * p, s * m : (s + 1) * m] = Cout @ Ap @ B
            x_free = x_free + Ap @ a
        h[(t - 1) * p : t * p] = Cout @ x_free + c
    D = np.eye(T * m) - np.eye(T * m, k=-m)  # (D u)_t = u_t - u_{t-1}
    d = np.tile(k, T)
    d[:m] += u_prev
    Rh = linalg.sqrtm(np.linalg.inv(Qs)).real
    Kh = linalg.sqrtm(K).real
    W, Wk = np.kron(np.eye(T), Rh), np.kron(np.eye(T), Kh)
    lhs = np.vstack([W @ G, Wk @ D])
    rhs = np.concatenate([W @ (y_star.ravel() - h), Wk @ d])
    return np.linalg.lstsq(lhs, rhs, rcond=None)[0].reshape(T, m)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), T=st.integers(1, 7))
def test_random_walk_prior_over_horizon_equals_batch_solution(seed, T):
    rng = np.random.default_rng(seed)
    pr = _problem(rng, 3, 2, 2, T)
    u_prev, k = rng.normal(size=2), 0.1 * rng.normal(size=2)
    from mirrorsim.learn.control import plan_lq_random_walk

    res = plan_lq_random_walk(
        pr["A"], pr["B"], pr["x0"], pr["y_star"], pr["Qs"], pr["K"], u_prev=u_prev, k=k,
        a=pr["a"], Cout=pr["Cout"], c=pr["c"],
    )  # fmt: skip
    ref = _batch_random_walk(
        pr["A"], pr["B"], pr["a"], pr["Cout"], pr["c"], pr["x0"], pr["y_star"], pr["Qs"], pr["K"],
        u_prev, k,
    )  # fmt: skip
    assert_allclose(res.controls, ref, rtol=RTOL, atol=ATOL)
    assert_allclose(res.control_means, res.controls, rtol=1e-7, atol=1e-8)
    assert res.states.shape == (T + 1, 3)


def test_random_walk_horizon_of_one_is_eq_2_19(rng):
    model = msd_model(0.01)
    w = mbk_to_params(1.2, 0.8, 5.0)
    x, y_star, u_prev, k = (
        np.array([0.1, -0.2]),
        np.array([0.15, 0.3]),
        np.array([0.4]),
        np.array([0.05]),
    )
    C, Q, K = 1e-3 * np.eye(2), np.diag([1e-2, 5e-2]), 0.5
    ss = single_slice_control(model, w, x, u_prev, y_star, C, Q, K=K, k=k)
    hz = plan(
        model, w, x, y_star[None, :], Q, K, C=C, control_prior="random_walk", u_prev=u_prev, k=k
    )
    assert_allclose(hz.controls[0], ss.mean, rtol=RTOL, atol=ATOL)
    assert_allclose(hz.control_covs[0], ss.cov, rtol=1e-7, atol=1e-10)
    with pytest.raises(ValueError, match="control_prior"):
        plan(model, w, x, y_star[None, :], Q, K, control_prior="x")
