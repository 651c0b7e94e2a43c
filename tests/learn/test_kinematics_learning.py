"""The forward-kinematics learner and inverse kinematics by inference against exact references."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import linalg

from mirrorsim.gaussian import Moment
from mirrorsim.learn.kinematics import (
    InverseConfig,
    LearnerConfig,
    fit_forward_kinematics,
    fit_sequential,
    infer_joint_trajectory,
    map_update,
    output_layer_update,
    rms_error,
)
from mirrorsim.models.base import numerical_jacobian
from mirrorsim.models.kinematics import (
    THESIS_ARM,
    PlanarChain,
    forward_kinematics,
    jacobian,
    jacobian_lengths,
    sample_configurations,
    within_limits,
)
from mirrorsim.models.network import NetworkModel, NetworkSpec, forward, init_weights, jac_weights

RTOL = 1e-7
ATOL = 1e-8

SMALL = NetworkSpec(3, (5,), 2)


def _data(rng, n=40):
    Q = sample_configurations(THESIS_ARM, n, rng)
    return Q, forward_kinematics(THESIS_ARM, Q) / 10.0


def _stacked_fd_jacobian(spec, w, Q):
    """Finite-difference Jacobian of all outputs, stacked (N*out, P): independent of J_w code."""
    return numerical_jacobian(lambda v: forward(spec, v, Q).reshape(-1), w, eps=1e-7)


def test_map_update_with_C_I_H_0_is_gauss_newton(rng):
    Q, X = _data(rng)
    w = init_weights(SMALL, rng)
    upd = map_update(SMALL, w, Q, X, A=1.0, H=0.0)
    J = _stacked_fd_jacobian(SMALL, w, Q)
    r = (X - forward(SMALL, w, Q)).reshape(-1)
    gn_step = linalg.lstsq(J, r)[0]  # argmin |r - J dw|: the Gauss-Newton step
    # The step itself is ill-conditioned (cond(J) ~ 2e5), so finite-difference error is
    # amplified in it; its image J dw (the predicted output change) is well conditioned.
    assert_allclose(J @ (upd.mean - w), J @ gn_step, rtol=1e-5, atol=1e-5)
    assert_allclose(upd.mean - w, gn_step, rtol=0, atol=1e-3 * np.abs(gn_step).max())
    assert_allclose(upd.information, J.T @ J, rtol=1e-5, atol=1e-6)


def test_map_update_with_H_lambda_is_levenberg_and_keeps_the_covariance(rng):
    Q, X = _data(rng)
    w = init_weights(SMALL, rng)
    lam, a = 0.3, 0.5
    upd = map_update(SMALL, w, Q, X, A=a * np.eye(2), H=lam)
    J = _stacked_fd_jacobian(SMALL, w, Q)
    r = (X - forward(SMALL, w, Q)).reshape(-1)
    P = J.T @ J / a + lam * np.eye(SMALL.n_params)
    assert_allclose(upd.mean, w + np.linalg.solve(P, J.T @ r / a), rtol=1e-5, atol=1e-6)
    assert_allclose(upd.precision, P, rtol=1e-5, atol=1e-6)


def test_one_sample_equals_the_single_slice_update_of_eq_2_10(rng):
    single_slice = pytest.importorskip("mirrorsim.learn.single_slice")
    spec = NetworkSpec(3, (4,), 2)
    model = NetworkModel(spec)
    w = init_weights(spec, rng)
    q = sample_configurations(THESIS_ARM, 1, rng)
    x = forward_kinematics(THESIS_ARM, q) / 10.0
    H = 2.0 * np.eye(spec.n_params)
    C, Qn = 0.7 * np.eye(2), 0.2 * np.eye(2)
    ours = map_update(spec, w, q, x, A=C + Qn, H=H)
    theirs = single_slice.single_slice_update_information(
        model, w, H, np.zeros(2), q[0], x[0], C, Qn
    )
    assert_allclose(ours.mean, theirs.belief.mean, rtol=RTOL, atol=ATOL)
    assert_allclose(np.linalg.inv(ours.precision), theirs.belief.cov, rtol=1e-6, atol=ATOL)


def test_sequential_equals_batch_on_a_linear_network(rng):
    # For a linear map the linearisation is exact, so recursive Bayes = the batch posterior.
    spec = NetworkSpec(3, (), 2)
    Q, X = _data(rng, n=30)
    w0 = init_weights(spec, rng)
    prior_var, noise_var = 5.0, 0.3
    seq = fit_sequential(spec, Q, X, w0, prior_var=prior_var, noise_var=noise_var, epochs=1)
    batch = map_update(spec, w0, Q, X, A=noise_var, H=1.0 / prior_var)
    assert_allclose(seq.belief.mean, batch.mean, rtol=1e-6, atol=1e-8)
    assert_allclose(seq.belief.cov, np.linalg.inv(batch.precision), rtol=1e-6, atol=1e-10)


def test_learning_reduces_the_error(rng):
    spec = NetworkSpec(3, (20,), 2)
    Q = sample_configurations(THESIS_ARM, 300, rng)
    X = forward_kinematics(THESIS_ARM, Q)
    fit = fit_forward_kinematics(spec, Q, X, init_weights(spec, rng), LearnerConfig(max_iter=15))
    assert fit.rms[0] > 25.0  # the untrained network is about as far off as the thesis's 31.66
    assert fit.rms[-1] < fit.rms[0] / 10.0
    assert np.all(np.diff(fit.rms) <= 0)  # Levenberg never accepts a step that raises the error
    assert_allclose(fit.rms[-1], rms_error(spec, fit.belief.mean, Q, X), rtol=1e-10)
    # kept covariance: symmetric positive definite, shape (P, P)
    assert fit.belief.cov.shape == (spec.n_params,) * 2
    assert np.all(np.linalg.eigvalsh(fit.belief.cov) > 0)
    Qt = sample_configurations(THESIS_ARM, 300, rng)
    assert (
        rms_error(spec, fit.belief.mean, Qt, forward_kinematics(THESIS_ARM, Qt)) < fit.rms[0] / 5.0
    )


def test_fixed_learning_rate_takes_every_step(rng):
    Q, X = _data(rng)
    cfg = LearnerConfig(adaptive=False, lam=1.0, max_iter=3)
    fit = fit_forward_kinematics(SMALL, Q, X, init_weights(SMALL, rng), cfg)
    assert fit.n_iter == 3 and fit.n_rejected == 0 and fit.rms.shape == (4,)


def test_learner_input_validation(rng):
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        map_update(SMALL, np.zeros(SMALL.n_params), np.zeros((4, 2)), np.zeros((4, 2)), 1.0, 0.0)
    with pytest.raises(ValueError, match="targets must have shape"):
        map_update(SMALL, np.zeros(SMALL.n_params), np.zeros((4, 3)), np.zeros((3, 2)), 1.0, 0.0)
    with pytest.raises(ValueError, match="noise_var"):
        LearnerConfig(noise_var=0.0)


# --------------------------------------------------------------------------- inverse kinematics


def test_one_sweep_on_a_linear_model_is_the_exact_map_path(rng):
    """With g linear the posterior is Gaussian: one forward-backward sweep must equal the
    solution of the full (T n x T n) normal equations of the chain."""
    chain = PlanarChain((1.0, 1.0, 1.0), (-10.0,) * 3, (10.0,) * 3)
    M = rng.normal(size=(2, 3))
    c = rng.normal(size=2)
    T, n = 8, 3
    targets = rng.normal(size=(T, 2))
    q0 = rng.normal(size=3)
    cfg = InverseConfig(joint_var=0.2, task_var=0.05, start_var=1e-3, damping=0.0, iterations=1)
    res = infer_joint_trajectory(
        lambda q: q @ M.T + c,
        lambda q: np.broadcast_to(M, (q.shape[0], 2, 3)),
        targets,
        q0,
        chain,
        cfg,
    )
    # exact: minimise sum_t |q_t - q_{t-1}|^2 / jv + |M q_t + c - x_t|^2 / tv, q_0 ~ N(q0, sv)
    # q_0 is integrated out exactly: q_1 ~ N(q0, (sv + jv) I).
    K = np.zeros((T * n, T * n))
    h = np.zeros(T * n)
    jv, tv = cfg.joint_var, cfg.task_var
    for t in range(T):
        s = slice(t * n, (t + 1) * n)
        K[s, s] += M.T @ M / tv
        h[s] += M.T @ (targets[t] - c) / tv
        if t == 0:
            K[s, s] += np.eye(n) / (cfg.start_var + jv)
            h[s] += q0 / (cfg.start_var + jv)
        else:
            p = slice((t - 1) * n, t * n)
            K[s, s] += np.eye(n) / jv
            K[p, p] += np.eye(n) / jv
            K[s, p] -= np.eye(n) / jv
            K[p, s] -= np.eye(n) / jv
    exact = np.linalg.solve(K, h).reshape(T, n)
    assert_allclose(res.q, exact, rtol=1e-8, atol=1e-9)
    cov = np.linalg.inv(K)
    for t in range(T):
        s = slice(t * n, (t + 1) * n)
        assert_allclose(res.cov[t], cov[s, s], rtol=1e-7, atol=1e-10)


def test_tracks_a_reachable_path_with_the_true_kinematics_and_respects_limits(rng):
    T = 30
    s = np.linspace(0.0, 1.0, T)
    targets = np.array([25.0, 30.0]) + np.stack(
        [12 * np.cos(2 * np.pi * s), 8 * np.sin(2 * np.pi * s)], 1
    )
    q0 = np.array([0.3, 1.2, 0.8])
    fk = lambda q: forward_kinematics(THESIS_ARM, q)  # noqa: E731
    res = infer_joint_trajectory(
        fk, lambda q: jacobian(THESIS_ARM, q), targets, q0, THESIS_ARM, true_kinematics=fk
    )
    assert res.q_history.shape == (13, T, 3) and res.model_error.shape == (13,)
    assert res.true_error[-1] < 0.05  # cm; the path starts 20 cm from the hand
    assert res.true_error[-1] < res.true_error[0] / 100
    assert within_limits(THESIS_ARM, res.q_history).all()


def test_limits_hold_when_the_path_asks_for_more():
    # Ask for positions that need q1 < -pi/2 (below the shoulder): the path must stay inside.
    T = 20
    targets = np.stack([np.linspace(30.0, 5.0, T), np.linspace(-20.0, -60.0, T)], 1)
    q0 = np.array([-0.5, 0.5, 0.5])
    fk = lambda q: forward_kinematics(THESIS_ARM, q)  # noqa: E731
    res = infer_joint_trajectory(fk, lambda q: jacobian(THESIS_ARM, q), targets, q0, THESIS_ARM)
    assert within_limits(THESIS_ARM, res.q).all()
    assert np.isfinite(res.model_error).all()


def test_inverse_validation():
    fk = lambda q: forward_kinematics(THESIS_ARM, q)  # noqa: E731
    with pytest.raises(ValueError, match=r"q0 must have shape \(3,\)"):
        infer_joint_trajectory(fk, fk, np.zeros((3, 2)), np.zeros(2), THESIS_ARM)
    with pytest.raises(ValueError, match="joint_var"):
        InverseConfig(joint_var=-1.0)


def test_output_layer_update_is_exact_least_squares(rng):
    spec = NetworkSpec(3, (6,), 2)
    Q, X = _data(rng)
    w = init_weights(spec, rng)
    w1 = output_layer_update(spec, w, Q, X, lam=0.0)
    # from any starting output layer the block update lands on the same least-squares fit
    w_other = w.copy()
    w_other[3 * 6 + 6 :] = rng.normal(size=6 * 2 + 2)
    assert_allclose(output_layer_update(spec, w_other, Q, X, lam=0.0), w1, rtol=1e-8, atol=1e-9)
    # and a Gauss-Newton step restricted to those weights changes nothing more
    k = 3 * 6 + 6
    J = jac_weights(spec, w1, Q)[:, :, k:].reshape(-1, spec.n_params - k)
    r = (X - forward(spec, w1, Q)).reshape(-1)
    assert_allclose(J.T @ r, 0.0, atol=1e-8)
    assert_allclose(w1[:k], w[:k])


def test_separable_learner_reaches_a_small_error_in_few_iterations(rng):
    spec = NetworkSpec(3, (30,), 2)
    Q = sample_configurations(THESIS_ARM, 400, rng)
    X = forward_kinematics(THESIS_ARM, Q)
    w0 = init_weights(spec, rng)
    sep = fit_forward_kinematics(spec, Q, X, w0, LearnerConfig(max_iter=8))
    plain = fit_forward_kinematics(spec, Q, X, w0, LearnerConfig(max_iter=8, separable=False))
    assert sep.rms[-1] < 1.0  # cm, from about 37
    assert sep.rms[-1] < plain.rms[-1] / 3


def test_errata_2_25_woodbury_form_of_the_kept_covariance(rng):
    """ERRATA Eq. 2.25 CONFIRMED: with C = I and no output noise the kept covariance
    (J^T J + H)^-1 equals H^-1 - H^-1 J^T (I + J H^-1 J^T)^-1 J H^-1 (plus sign, J throughout);
    the printed minus sign inside the bracket gives a different matrix."""
    Q, X = _data(rng, n=6)
    w = init_weights(SMALL, rng)
    lam = 0.7
    upd = map_update(SMALL, w, Q, X, A=1.0, H=lam)
    J = jac_weights(SMALL, w, Q).reshape(-1, SMALL.n_params)
    Hi = np.eye(SMALL.n_params) / lam
    I = np.eye(J.shape[0])
    corrected = Hi - Hi @ J.T @ np.linalg.solve(I + J @ Hi @ J.T, J @ Hi)
    printed = Hi - Hi @ J.T @ np.linalg.solve(I - J @ Hi @ J.T, J @ Hi)
    cov = np.linalg.inv(upd.precision)
    assert_allclose(cov, corrected, rtol=1e-7, atol=1e-10)
    assert not np.allclose(cov, printed, rtol=1e-3)


def test_errata_2_20_one_step_control_uses_the_inverse(rng):
    """ERRATA Eq. 2.20 CONFIRMED: for one step with a linear g, the inferred q_1 is
    u_MAP = q_0 + J# (y* - y^) with J# = K^-1 J^T (J K^-1 J^T + A)^-1 (Eq. 2.19, k = 0); the
    printed J# without the inverse does not give the posterior mean."""
    chain = PlanarChain((1.0, 1.0, 1.0), (-10.0,) * 3, (10.0,) * 3)
    M = rng.normal(size=(2, 3))
    c = rng.normal(size=2)
    q0 = rng.normal(size=3)
    target = rng.normal(size=(1, 2))
    cfg = InverseConfig(joint_var=0.3, task_var=0.2, start_var=1e-12, damping=0.0, iterations=1)
    res = infer_joint_trajectory(
        lambda q: q @ M.T + c,
        lambda q: np.broadcast_to(M, (q.shape[0], 2, 3)),
        target,
        q0,
        chain,
        cfg,
    )
    Kinv = (cfg.joint_var + cfg.start_var) * np.eye(3)
    A = cfg.task_var * np.eye(2)
    y_hat = M @ q0 + c
    J_sharp = Kinv @ M.T @ np.linalg.inv(M @ Kinv @ M.T + A)
    assert_allclose(res.q[0], q0 + J_sharp @ (target[0] - y_hat), rtol=1e-9, atol=1e-10)
    printed = Kinv @ M.T @ (M @ Kinv @ M.T + A)
    assert not np.allclose(res.q[0], q0 + printed @ (target[0] - y_hat), rtol=1e-3)


def test_linear_sweep_equals_engineer_b1s_lq_planner(rng):
    """An independent implementation: control by inference over a horizon (learn.control)
    with x_t = q_t, x_t = x_{t-1} + u_{t-1}, u ~ N(0, K^-1) is the same chain."""
    control = pytest.importorskip("mirrorsim.learn.control")
    chain = PlanarChain((1.0, 1.0, 1.0), (-10.0,) * 3, (10.0,) * 3)
    M = rng.normal(size=(2, 3))
    c = rng.normal(size=2)
    T = 10
    targets = rng.normal(size=(T, 2))
    q0 = rng.normal(size=3)
    cfg = InverseConfig(joint_var=0.2, task_var=0.05, start_var=1e-12, damping=0.0, iterations=1)
    ours = infer_joint_trajectory(
        lambda q: q @ M.T + c,
        lambda q: np.broadcast_to(M, (q.shape[0], 2, 3)),
        targets,
        q0,
        chain,
        cfg,
    )
    theirs = control.plan_lq(
        np.eye(3), np.eye(3), q0, targets, cfg.task_var, 1.0 / cfg.joint_var, Cout=M, c=c
    )
    assert_allclose(ours.q, theirs.state_means[1:], rtol=1e-7, atol=1e-8)
    assert_allclose(ours.cov, theirs.state_covs[1:], rtol=1e-6, atol=1e-9)


def test_link_lengths_learned_by_the_single_slice_learner_equal_bayesian_regression(rng):
    """The chain as a ForwardModel whose parameters are the link lengths is linear in them,
    so engineer B1's sequential single-slice learner must give the exact Bayesian linear
    regression posterior."""
    single_slice = pytest.importorskip("mirrorsim.learn.single_slice")
    from mirrorsim.models.kinematics import KinematicChainModel

    model = KinematicChainModel(THESIS_ARM)
    q = sample_configurations(THESIS_ARM, 50, rng)
    noise = 0.5
    x = forward_kinematics(THESIS_ARM, q) + np.sqrt(noise) * rng.normal(size=(50, 2))
    prior = Moment(np.full(3, 20.0), 100.0 * np.eye(3))
    res = single_slice.learn_sequence(model, prior, q, x, np.zeros(2), 1e-12, noise, state="output")
    Phi = jacobian_lengths(THESIS_ARM, q).reshape(-1, 3)  # x = Phi l, exactly (Eq. 2.77)
    prec = Phi.T @ Phi / noise + np.eye(3) / 100.0
    mean = np.linalg.solve(prec, Phi.T @ x.reshape(-1) / noise + prior.mean / 100.0)
    assert_allclose(res.belief.mean, mean, rtol=1e-6)
    assert_allclose(res.belief.cov, np.linalg.inv(prec), rtol=1e-5, atol=1e-12)
    assert_allclose(res.belief.mean, THESIS_ARM.lengths, atol=0.5)
