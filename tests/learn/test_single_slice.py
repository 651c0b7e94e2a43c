"""Single-slice MAP learning (Eq. 2.10-2.14) against exact references (2.3.1, 2.3.3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy import optimize

from mirrorsim.gaussian import Moment
from mirrorsim.learn.single_slice import (
    learn_sequence,
    prior_from_learning_rate,
    single_slice_update,
    single_slice_update_information,
    slice_learner,
)
from mirrorsim.models.base import ForwardModelBase, numerical_jacobian
from mirrorsim.models.linear import LinearModel, mbk_to_params, msd_model
from mirrorsim.sim.msd import MassSpringDamper, simulate

RTOL = 1e-8
ATOL = 1e-10


def _spd(rng, d, scale=1.0):
    a = rng.normal(size=(d, d))
    return scale * (a @ a.T / d + 0.5 * np.eye(d))


def _random_linear(rng, n, m, p):
    fa = rng.random((n, n)) < 0.6
    fb = rng.random((n, m)) < 0.6
    fa[0, 0] = True
    return LinearModel.from_mask(
        rng.normal(size=(n, n)), rng.normal(size=(n, m)), fa, fb, rng.normal(size=(p, n))
    )


def _kalman_oracle(model, prior, x, u, y, C, Q):
    """Condition the explicit joint Gaussian of (w, x_t, y_t) on y_t (no library code)."""
    Jf = model.jac_w(x, u, prior.mean)
    offset = model.step(x, u, np.zeros(model.param_dim))  # f is affine in w
    Co = model.C_out
    P = prior.cov
    Ey = Co @ (offset + Jf @ prior.mean)
    Syy = Co @ (Jf @ P @ Jf.T + C) @ Co.T + Q
    Swy = P @ Jf.T @ Co.T
    mean = prior.mean + Swy @ np.linalg.solve(Syy, y - Ey)
    cov = P - Swy @ np.linalg.solve(Syy, Swy.T)
    return mean, cov


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 4),
    m=st.integers(1, 2),
    p=st.integers(1, 4),
    output_at=st.sampled_from(["previous", "predicted"]),
)
def test_equals_kalman_update_on_linear_gaussian_model(seed, n, m, p, output_at):
    rng = np.random.default_rng(seed)
    model = _random_linear(rng, n, m, p)
    s = model.param_dim
    prior = Moment(rng.normal(size=s), _spd(rng, s))
    x, u, y = rng.normal(size=n), rng.normal(size=m), rng.normal(size=p)
    C, Q = _spd(rng, n, 0.3), _spd(rng, p, 0.2)
    upd = single_slice_update(model, prior, x, u, y, C, Q, output_at=output_at)
    mean, cov = _kalman_oracle(model, prior, x, u, y, C, Q)
    assert_allclose(upd.belief.mean, mean, rtol=RTOL, atol=ATOL)
    assert_allclose(upd.belief.cov, cov, rtol=RTOL, atol=ATOL)
    # The information form (Eq. 2.10) and the moment form (Eq. 2.12, Woodbury 2.11) agree.
    H = np.linalg.inv(prior.cov)
    info = single_slice_update_information(model, prior.mean, H, x, u, y, C, Q, output_at=output_at)
    assert_allclose(info.belief.mean, mean, rtol=1e-7, atol=1e-9)
    assert_allclose(info.belief.cov, cov, rtol=1e-7, atol=1e-9)
    assert_allclose(info.gain, upd.gain, rtol=1e-7, atol=1e-9)


def test_absolute_linearisation_is_eq_2_14_and_identity_2_13(rng):
    model = _random_linear(rng, 3, 1, 2)
    s = model.param_dim
    H = _spd(rng, s, 2.0)
    prior = prior_from_learning_rate(rng.normal(size=s), H)
    x, u, y = rng.normal(size=3), rng.normal(size=1), rng.normal(size=2)
    C, Q = 0.1, 0.2
    delta = single_slice_update(model, prior, x, u, y, C, Q)
    absolute = single_slice_update(model, prior, x, u, y, C, Q, linearisation="absolute")
    Jg = model.C_out
    J = Jg @ model.jac_w(x, u, prior.mean)
    A = Jg @ (C * np.eye(3)) @ Jg.T + Q * np.eye(2)
    Jsharp = delta.gain
    # Eq. 2.11: (J^T A^-1 J + H)^-1 J^T A^-1 = H^-1 J^T (J H^-1 J^T + A)^-1.
    lhs = np.linalg.solve(J.T @ np.linalg.solve(A, J) + H, J.T @ np.linalg.inv(A))
    assert_allclose(lhs, Jsharp, rtol=RTOL, atol=ATOL)
    # Eq. 2.13: (J^T A^-1 J + H)^-1 H = I - J# J.
    assert_allclose(
        np.linalg.solve(J.T @ np.linalg.solve(A, J) + H, H),
        np.eye(s) - Jsharp @ J,
        rtol=1e-7,
        atol=1e-9,
    )
    y_hat = Jg @ model.step(x, u, prior.mean)
    expected = (np.eye(s) - Jsharp @ J) @ prior.mean + Jsharp @ (y - y_hat)  # Eq. 2.14
    assert_allclose(absolute.belief.mean, expected, rtol=RTOL, atol=ATOL)
    assert_allclose(absolute.belief.cov, delta.belief.cov, rtol=RTOL, atol=ATOL)


class _Bent(ForwardModelBase):
    """A model nonlinear in its 2 parameters, 4 states observed directly (J_g = I)."""

    state_dim, control_dim, param_dim, output_dim = 4, 1, 2, 4

    def step(self, x, u, w):
        return np.array(
            [
                w[0] * x[0] + np.sin(w[1] * u[0]),
                np.exp(0.3 * w[0]) * x[1],
                w[0] * w[1] + x[2],
                w[1] ** 2 * x[3] + u[0],
            ]
        )


def test_gauss_newton_limit_c_identity_h_zero(rng):
    """C = I, Q = 0, H = 0: one step is Gauss-Newton; iterated it reaches least_squares."""
    model = _Bent()
    x, u = rng.normal(size=4), np.array([0.8])
    w_true = np.array([0.7, -1.1])
    y = model.step(x, u, w_true) + 0.05 * rng.normal(size=4)
    w = np.array([0.3, -0.6])
    J = numerical_jacobian(lambda v: model.step(x, u, v), w)
    gn = w + np.linalg.lstsq(J, y - model.step(x, u, w), rcond=None)[0]
    upd = single_slice_update_information(model, w, 0.0, x, u, y, np.eye(4), 0.0)
    assert_allclose(upd.belief.mean, gn, rtol=1e-6)
    # A "tiny" learning rate in moment form approaches the same step.
    tiny = single_slice_update(model, prior_from_learning_rate(w, 1e-9), x, u, y, np.eye(4), 0.0)
    assert_allclose(tiny.belief.mean, gn, rtol=1e-5)
    for _ in range(30):
        w = single_slice_update_information(model, w, 0.0, x, u, y, np.eye(4), 0.0).belief.mean
    ref = optimize.least_squares(
        lambda v: model.step(x, u, v) - y, np.array([0.3, -0.6]), xtol=1e-14, ftol=1e-14, gtol=1e-14
    )
    assert_allclose(w, ref.x, rtol=1e-7)


@pytest.mark.parametrize("lam", [1e-3, 0.1, 10.0])
def test_levenberg_step_h_lambda_identity(rng, lam):
    model = _Bent()
    x, u = rng.normal(size=4), np.array([-0.4])
    w = np.array([0.5, 0.9])
    y = rng.normal(size=4)
    J = model.jac_w(x, u, w)
    r = y - model.step(x, u, w)
    # Levenberg: argmin ||r - J d||^2 + lam ||d||^2, by least squares on the stacked system.
    d = np.linalg.lstsq(
        np.vstack([J, np.sqrt(lam) * np.eye(2)]), np.concatenate([r, np.zeros(2)]), rcond=None
    )[0]
    upd = single_slice_update(model, prior_from_learning_rate(w, lam), x, u, y, np.eye(4), 0.0)
    assert_allclose(upd.belief.mean, w + d, rtol=RTOL, atol=ATOL)


def test_covariance_is_fisher_recursion_eq_2_24_and_corrected_2_25(rng):
    """C = I, Q = 0, J_g = I: precision grows by J_f^T J_f each slice (Eq. 2.24)."""
    model = _random_linear(rng, 3, 2, 3)
    model = LinearModel(model.A0, model.B0, model.EA, model.EB, np.eye(3))
    s = model.param_dim
    H = _spd(rng, s, 3.0)
    belief = prior_from_learning_rate(rng.normal(size=s), H)
    fisher = H.copy()
    for t in range(6):
        x, u, y = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3)
        Jf = model.jac_w(x, u, belief.mean)
        if t == 0:
            Hi = np.linalg.inv(H)
            corrected = Hi - Hi @ Jf.T @ np.linalg.inv(np.eye(3) + Jf @ Hi @ Jf.T) @ Jf @ Hi
            printed = Hi - Hi @ Jf.T @ np.linalg.inv(np.eye(3) - Jf @ Hi @ Jf.T) @ Jf @ Hi
        belief = single_slice_update(model, belief, x, u, y, np.eye(3), 0.0).belief
        fisher = fisher + Jf.T @ Jf
        if t == 0:
            assert_allclose(belief.cov, np.linalg.inv(H + Jf.T @ Jf), rtol=RTOL, atol=ATOL)
            assert_allclose(belief.cov, corrected, rtol=RTOL, atol=ATOL)  # ERRATA 2.25 fixed
            assert not np.allclose(belief.cov, printed, rtol=1e-3)  # the printed form is wrong
    assert_allclose(np.linalg.inv(belief.cov), fisher, rtol=1e-7)


def test_learn_sequence_recovers_msd_weights_from_clean_data(rng):
    plant = MassSpringDamper(1.5, 2.0, 6.0)
    model = msd_model(plant.dt)
    u = 5.0 * np.sin(np.arange(400) * 0.07) + rng.normal(size=400)
    sim = simulate(plant, u, np.array([0.2, 0.0]))
    prior = prior_from_learning_rate(mbk_to_params(1.0, 1.0, 1.0), 100.0)
    for state in ("joint", "filter", "output"):
        res = learn_sequence(
            model, prior, sim.controls, sim.outputs[1:], sim.states[0], 1e-8, 1e-8, state=state
        )
        assert_allclose(res.belief.mean, plant.weights(), rtol=1e-5, atol=1e-7)
        assert res.means.shape == (400, 3) and res.states.shape == (401, 2)


def test_slice_learner_with_noise_moves_towards_truth(rng):
    plant = MassSpringDamper(1.0, 2.0, 8.0, output_noise_var=1e-4)
    model = msd_model(plant.dt)
    u = 10.0 * np.sin(np.arange(500) * 0.05) + 3.0 * rng.normal(size=500)
    sim = simulate(plant, u, rng=rng)
    prior = prior_from_learning_rate(mbk_to_params(2.0, 1.0, 3.0), 100.0)
    learner = slice_learner(1e-6, 1e-4)
    post = learner(model, prior, sim.controls, sim.outputs[1:], sim.states[0])
    before = np.abs(prior.mean - plant.weights())
    after = np.abs(post.mean - plant.weights())
    assert np.all(after < 0.2 * before)


def test_bad_shapes_are_named(rng):
    model = msd_model()
    prior = prior_from_learning_rate(np.zeros(3) + 0.01, 1.0)
    with pytest.raises(ValueError, match="C must have shape"):
        single_slice_update(model, prior, np.zeros(2), [0.0], np.zeros(2), np.eye(3), 0.1)
    with pytest.raises(ValueError, match="same length"):
        learn_sequence(model, prior, np.zeros((3, 1)), np.zeros((4, 2)), np.zeros(2), 0.1, 0.1)
    with pytest.raises(ValueError, match="linearisation"):
        single_slice_update(
            model, prior, np.zeros(2), [0.0], np.zeros(2), 0.1, 0.1, linearisation="x"
        )


class _Wrapped(ForwardModelBase):
    """Delegates to a LinearModel but is not one, so the generic loop runs."""

    def __init__(self, inner):
        self.inner = inner
        self.state_dim, self.control_dim = inner.state_dim, inner.control_dim
        self.param_dim, self.output_dim = inner.param_dim, inner.output_dim

    def step(self, x, u, w):
        return self.inner.step(x, u, w)

    def output(self, x):
        return self.inner.output(x)

    def jac_x(self, x, u, w):
        return self.inner.jac_x(x, u, w)

    def jac_w(self, x, u, w):
        return self.inner.jac_w(x, u, w)

    def jac_g(self, x):
        return self.inner.jac_g(x)


@pytest.mark.parametrize(
    "state, linearisation",
    [
        ("filter", "delta"),
        ("filter", "absolute"),
        ("output", "delta"),
        ("output", "absolute"),
        ("joint", "delta"),
    ],
)
def test_linear_fast_path_equals_generic_loop(rng, state, linearisation):
    model = _random_linear(rng, 3, 2, 3)
    s = model.param_dim
    prior = Moment(rng.normal(size=s), _spd(rng, s, 0.5))
    us, ys = rng.normal(size=(40, 2)), rng.normal(size=(40, 3))
    C, Q = _spd(rng, 3, 0.1), _spd(rng, 3, 0.3)
    kw = dict(state=state, linearisation=linearisation, x0_cov=0.01 * np.eye(3))
    fast = learn_sequence(model, prior, us, ys, np.ones(3), C, Q, **kw)
    slow = learn_sequence(_Wrapped(model), prior, us, ys, np.ones(3), C, Q, **kw)
    assert_allclose(fast.means, slow.means, rtol=1e-7, atol=1e-9)
    assert_allclose(fast.belief.cov, slow.belief.cov, rtol=1e-7, atol=1e-10)
    assert_allclose(fast.states, slow.states, rtol=1e-7, atol=1e-9)


def test_joint_slice_with_known_state_is_the_single_slice_update(rng):
    model = _random_linear(rng, 3, 2, 2)
    s = model.param_dim
    prior = Moment(rng.normal(size=s), _spd(rng, s))
    x, u, y = rng.normal(size=3), rng.normal(size=2), rng.normal(size=2)
    C, Q = _spd(rng, 3, 0.3), _spd(rng, 2, 0.2)
    ref = single_slice_update(model, prior, x, u, y, C, Q)
    for m in (model, _Wrapped(model)):
        joint = learn_sequence(m, prior, u[None], y[None], x, C, Q, state="joint")
        assert_allclose(joint.belief.mean, ref.belief.mean, rtol=RTOL, atol=ATOL)
        assert_allclose(joint.belief.cov, ref.belief.cov, rtol=RTOL, atol=ATOL)


def test_joint_with_known_parameters_is_the_kalman_filter(rng):
    model = _random_linear(rng, 3, 1, 2)
    w = rng.normal(size=model.param_dim)
    A, B, Co = model.A(w), model.B(w), model.C_out
    A = A / max(1.0, np.max(np.abs(np.linalg.eigvals(A))))
    model = LinearModel(A, B, np.zeros((0, 3, 3)), np.zeros((0, 3, 1)), Co)
    prior = Moment(np.zeros(0), np.zeros((0, 0)))
    us, ys = rng.normal(size=(25, 1)), rng.normal(size=(25, 2))
    C, Q, x0, P0 = _spd(rng, 3, 0.2), _spd(rng, 2, 0.5), rng.normal(size=3), _spd(rng, 3, 0.1)
    res = learn_sequence(model, prior, us, ys, x0, C, Q, state="joint", x0_cov=P0)
    x, P = x0, P0
    for t in range(25):  # a textbook Kalman filter
        x, P = A @ x + B @ us[t], A @ P @ A.T + C
        S = Co @ P @ Co.T + Q
        K = P @ Co.T @ np.linalg.inv(S)
        x, P = x + K @ (ys[t] - Co @ x), P - K @ S @ K.T
        assert_allclose(res.states[t + 1], x, rtol=RTOL, atol=ATOL)


def test_slice_inputs_are_checked():
    model = msd_model()
    prior = prior_from_learning_rate(np.array([0.0, 1.0, 0.01]), 1.0)
    with pytest.raises(ValueError, match="y must have shape"):
        single_slice_update(model, prior, np.zeros(2), [0.0], np.zeros(3), 0.1, 0.1)
    with pytest.raises(ValueError, match="x_prev must be finite"):
        single_slice_update(model, prior, [np.nan, 0.0], [0.0], np.zeros(2), 0.1, 0.1)


def test_direct_state_observation_is_eq_2_23(rng):
    """J_g = I: w_MAP = w + (J_f^T (C + Q)^-1 J_f + H)^-1 J_f^T (C + Q)^-1 (y - y_hat)."""
    model = _Bent()
    x, u, y = rng.normal(size=4), np.array([0.3]), rng.normal(size=4)
    w = np.array([0.2, 0.4])
    C, Q, H = _spd(rng, 4, 0.2), _spd(rng, 4, 0.1), _spd(rng, 2, 1.5)
    Jf = model.jac_w(x, u, w)
    S = C + Q
    expected = w + np.linalg.solve(
        Jf.T @ np.linalg.solve(S, Jf) + H, Jf.T @ np.linalg.solve(S, y - model.step(x, u, w))
    )
    upd = single_slice_update(model, prior_from_learning_rate(w, H), x, u, y, C, Q)
    assert_allclose(upd.belief.mean, expected, rtol=RTOL, atol=ATOL)
