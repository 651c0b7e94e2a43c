"""Linear forward model and the mass-spring-damper network of Eq. 2.75."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.models.base import ForwardModel, check_jacobians, numerical_jacobian
from mirrorsim.models.linear import (
    LinearModel,
    mbk_to_params,
    msd_model,
    params_to_mbk,
)

RTOL = 1e-10
ATOL = 1e-12


def test_msd_model_is_eq_2_75():
    dt = 0.01
    M, B, K = 2.0, 3.0, 5.0
    model = msd_model(dt)
    w = mbk_to_params(M, B, K, dt)
    assert isinstance(model, ForwardModel)
    assert (model.state_dim, model.control_dim, model.param_dim, model.output_dim) == (2, 1, 3, 2)
    assert_allclose(model.A(w), [[1, dt], [-K / M * dt, 1 - B / M * dt]], rtol=RTOL, atol=ATOL)
    assert_allclose(model.B(w), [[0], [dt / M]], rtol=RTOL, atol=ATOL)
    x, u = np.array([0.3, -1.2]), np.array([0.7])
    assert_allclose(model.step(x, u, w), model.A(w) @ x + model.B(w) @ u, rtol=RTOL)
    assert_allclose(model.output(x), x)


def test_mbk_round_trip():
    w = mbk_to_params(1.7, 0.4, 9.0, 0.02)
    mbk = params_to_mbk(w, 0.02)
    assert_allclose([mbk.M, mbk.B, mbk.K], [1.7, 0.4, 9.0], rtol=1e-12)
    assert_allclose(mbk.std, 0.0)


def test_delta_method_matches_numerical_jacobian_and_monte_carlo(rng):
    dt = 0.01
    w = mbk_to_params(1.5, 2.0, 4.0, dt)
    cov = np.diag([1e-8, 1e-8, 1e-9])
    mbk = params_to_mbk(w, dt, cov)
    G = numerical_jacobian(lambda v: np.array(params_to_mbk(v, dt)[:3]), w, eps=1e-7)
    assert_allclose(mbk.cov, G @ cov @ G.T, rtol=1e-5)
    samples = rng.multivariate_normal(w, cov, size=20000)
    mc = np.array([params_to_mbk(s, dt)[:3] for s in samples])
    assert_allclose(mc.std(axis=0), mbk.std, rtol=0.05)


def test_params_to_mbk_rejects_non_physical_mass():
    with pytest.raises(ValueError, match="dt/M"):
        params_to_mbk([0.0, 1.0, -0.1])


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 4),
    m=st.integers(1, 3),
    p=st.integers(1, 4),
)
def test_jacobians_match_finite_differences(seed, n, m, p):
    rng = np.random.default_rng(seed)
    free_A = rng.random((n, n)) < 0.5
    free_B = rng.random((n, m)) < 0.5
    model = LinearModel.from_mask(
        rng.normal(size=(n, n)), rng.normal(size=(n, m)), free_A, free_B, rng.normal(size=(p, n))
    )
    x, u, w = rng.normal(size=n), rng.normal(size=m), rng.normal(size=model.param_dim)
    check_jacobians(model, x, u, w, rtol=1e-6, atol=1e-8)
    # J_w is linear in (x, u): J_w(a x1 + x2, a u1 + u2) = a J_w(x1, u1) + J_w(x2, u2).
    x2, u2 = rng.normal(size=n), rng.normal(size=m)
    assert_allclose(
        model.jac_w(2.5 * x + x2, 2.5 * u + u2, w),
        2.5 * model.jac_w(x, u, w) + model.jac_w(x2, u2, w),
        rtol=1e-10,
        atol=1e-12,
    )


def test_from_mask_params_of_round_trip(rng):
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    fa, fb = rng.random((3, 3)) < 0.5, rng.random((3, 2)) < 0.5
    model = LinearModel.from_mask(A, B, fa, fb)
    w = model.params_of(A, B)
    assert_allclose(model.A(w), A, rtol=RTOL, atol=ATOL)
    assert_allclose(model.B(w), B, rtol=RTOL, atol=ATOL)


def test_rollout_matches_base_rollout(rng):
    model = msd_model()
    w = mbk_to_params(1.0, 2.0, 8.0)
    us = rng.normal(size=(50, 1))
    x0 = np.array([0.1, 0.0])
    ref = []
    x = x0
    for u in us:
        x = model.step(x, u, w)
        ref.append(x)
    assert_allclose(model.rollout(x0, us, w), np.array(ref), rtol=RTOL, atol=ATOL)


def test_bad_shapes_are_named():
    with pytest.raises(ValueError, match="A0"):
        LinearModel(
            np.zeros((2, 3)), np.zeros((2, 1)), np.zeros((0, 2, 2)), np.zeros((0, 2, 1)), np.eye(2)
        )
    with pytest.raises(ValueError, match="C_out"):
        LinearModel.from_mask(np.eye(2), np.zeros((2, 1)), C_out=np.eye(3))
    with pytest.raises(ValueError, match="dt"):
        msd_model(0.0)
