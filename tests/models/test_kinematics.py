"""Planar chain kinematics (Eq. 2.77): closed form, Jacobians, limits."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.models.base import ForwardModel, check_jacobians, numerical_jacobian
from mirrorsim.models.kinematics import (
    THESIS_ARM,
    KinematicChainModel,
    PlanarChain,
    clip_to_limits,
    forward_kinematics,
    jacobian,
    jacobian_lengths,
    joint_positions,
    sample_configurations,
    within_limits,
)

RTOL = 1e-7
ATOL = 1e-7


def test_eq_2_77_written_out(rng):
    l1, l2, l3 = THESIS_ARM.lengths
    for q in sample_configurations(THESIS_ARM, 20, rng):
        q1, q2, q3 = q
        expected = [
            l1 * np.cos(q1) + l2 * np.cos(q1 + q2) + l3 * np.cos(q1 + q2 + q3),
            l1 * np.sin(q1) + l2 * np.sin(q1 + q2) + l3 * np.sin(q1 + q2 + q3),
        ]
        assert_allclose(forward_kinematics(THESIS_ARM, q), expected, rtol=1e-13, atol=1e-12)


def test_known_poses():
    assert_allclose(forward_kinematics(THESIS_ARM, [0.0, 0.0, 0.0]), [70.0, 0.0], atol=1e-12)
    assert_allclose(forward_kinematics(THESIS_ARM, [np.pi / 2, 0.0, 0.0]), [0.0, 70.0], atol=1e-12)
    assert_allclose(
        forward_kinematics(THESIS_ARM, [0.0, np.pi, 0.0]), [30.0 - 40.0, 0.0], atol=1e-12
    )


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_jacobians_match_finite_differences(n, rng):
    chain = PlanarChain(tuple(rng.uniform(0.5, 2.0, n)), (-np.pi,) * n, (np.pi,) * n)
    for q in sample_configurations(chain, 10, rng):
        assert_allclose(
            jacobian(chain, q),
            numerical_jacobian(lambda v: forward_kinematics(chain, v), q),
            rtol=RTOL,
            atol=ATOL,
        )
        L = np.array(chain.lengths)
        assert_allclose(
            jacobian_lengths(chain, q),
            numerical_jacobian(lambda v, q=q: forward_kinematics(chain, q, v), L),
            rtol=RTOL,
            atol=ATOL,
        )


def test_vectorised_over_batch_axes(rng):
    Q = sample_configurations(THESIS_ARM, 12, rng).reshape(3, 4, 3)
    X = forward_kinematics(THESIS_ARM, Q)
    J = jacobian(THESIS_ARM, Q)
    assert X.shape == (3, 4, 2) and J.shape == (3, 4, 2, 3)
    assert_allclose(J[1, 2], jacobian(THESIS_ARM, Q[1, 2]))
    P = joint_positions(THESIS_ARM, Q)
    assert P.shape == (3, 4, 4, 2)
    assert_allclose(P[..., -1, :], X, atol=1e-12)
    assert_allclose(
        np.linalg.norm(np.diff(P, axis=-2), axis=-1), np.broadcast_to(THESIS_ARM.lengths, (3, 4, 3))
    )


def test_limits(rng):
    Q = sample_configurations(THESIS_ARM, 500, rng)
    assert within_limits(THESIS_ARM, Q).all()
    assert (Q[:, 0] >= -np.pi / 2).all() and (Q[:, 1:] >= 0).all() and (Q[:, 1:] <= np.pi).all()
    bad = np.array([2.0, -0.1, 4.0])
    assert not within_limits(THESIS_ARM, bad)
    assert_allclose(clip_to_limits(THESIS_ARM, bad), [np.pi / 2, 0.0, np.pi])
    assert THESIS_ARM.reach == pytest.approx(70.0)


def test_chain_forward_model(rng):
    model = KinematicChainModel(THESIS_ARM)
    assert isinstance(model, ForwardModel)
    check_jacobians(
        model,
        np.zeros(2),
        sample_configurations(THESIS_ARM, 1, rng)[0],
        np.array(THESIS_ARM.lengths),
    )


def test_bad_input_is_explained():
    with pytest.raises(ValueError, match="last axis 3"):
        forward_kinematics(THESIS_ARM, np.zeros(2))
    with pytest.raises(ValueError, match="positive"):
        PlanarChain((1.0, -1.0), (0, 0), (1, 1))
    with pytest.raises(ValueError, match="one limit per joint"):
        PlanarChain((1.0, 1.0), (0,), (1, 1))
