"""Network Jacobians against finite differences; layout, init and adaptor contracts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.models.base import ForwardModel, check_jacobians, numerical_jacobian
from mirrorsim.models.network import (
    NetworkModel,
    NetworkOutput,
    NetworkSpec,
    forward,
    forward_and_jac_weights,
    init_weights,
    jac_input,
    jac_weights,
    output_and_jac_compiled,
    pack,
    unpack,
)

RTOL = 1e-5
ATOL = 1e-7

SPECS = [
    NetworkSpec(3, (50,), 2),
    NetworkSpec(3, (7, 5), 2),
    NetworkSpec(2, (), 4),
    NetworkSpec(5, (4, 3, 6), 1),
]


@pytest.mark.parametrize("spec", SPECS, ids=str)
def test_weight_jacobian_matches_finite_differences(spec, rng):
    w = init_weights(spec, rng, scale=1.0)
    X = rng.normal(size=(6, spec.in_dim))
    J = jac_weights(spec, w, X)
    assert J.shape == (6, spec.out_dim, spec.n_params)
    for n in range(X.shape[0]):
        num = numerical_jacobian(lambda v, n=n: forward(spec, v, X[n]), w)
        assert_allclose(J[n], num, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("spec", SPECS, ids=str)
def test_input_jacobian_matches_finite_differences(spec, rng):
    w = init_weights(spec, rng, scale=1.0)
    X = rng.normal(size=(6, spec.in_dim))
    J = jac_input(spec, w, X)
    assert J.shape == (6, spec.out_dim, spec.in_dim)
    for n in range(X.shape[0]):
        assert_allclose(
            J[n], numerical_jacobian(lambda v: forward(spec, w, v), X[n]), rtol=RTOL, atol=ATOL
        )


@settings(max_examples=25, deadline=None)
@given(
    st.integers(1, 4),
    st.lists(st.integers(1, 6), min_size=0, max_size=3),
    st.integers(1, 3),
    st.integers(0, 2**31 - 1),
)
def test_jacobians_property(in_dim, hidden, out_dim, seed):
    spec = NetworkSpec(in_dim, tuple(hidden), out_dim)
    rng = np.random.default_rng(seed)
    w = rng.normal(size=spec.n_params)
    x = rng.normal(size=in_dim)
    y, Jw = forward_and_jac_weights(spec, w, x)
    assert_allclose(y, forward(spec, w, x))
    assert_allclose(Jw, numerical_jacobian(lambda v: forward(spec, v, x), w), rtol=1e-4, atol=1e-6)
    assert_allclose(
        jac_input(spec, w, x),
        numerical_jacobian(lambda v: forward(spec, w, v), x),
        rtol=1e-4,
        atol=1e-6,
    )


def test_layout_and_single_hidden_layer_closed_form(rng):
    spec = NetworkSpec(3, (50,), 2)
    assert spec.n_params == 3 * 50 + 50 + 50 * 2 + 2
    w = init_weights(spec, rng)
    (W1, b1), (W2, b2) = unpack(spec, w)
    assert W1.shape == (50, 3) and W2.shape == (2, 50)
    assert_allclose(pack(unpack(spec, w)), w)
    x = rng.normal(size=3)
    expected = W2 @ (1.0 / (1.0 + np.exp(-(W1 @ x + b1)))) + b2
    assert_allclose(forward(spec, w, x), expected, rtol=1e-12)


def test_init_uniform_in_half_unit_interval(rng):
    w = init_weights(NetworkSpec(3, (50,), 2), rng)
    assert np.all(np.abs(w) <= 0.5)
    assert w.std() == pytest.approx(1.0 / np.sqrt(12.0), rel=0.1)  # uniform on [-0.5, 0.5]
    assert not np.array_equal(w, init_weights(NetworkSpec(3, (50,), 2), np.random.default_rng(1)))


def test_batch_equals_loop(rng):
    spec = NetworkSpec(3, (8, 4), 2)
    w = init_weights(spec, rng)
    X = rng.normal(size=(5, 3))
    Y = forward(spec, w, X)
    for n in range(5):
        assert_allclose(Y[n], forward(spec, w, X[n]), rtol=1e-13)


def test_bad_shapes_are_explained():
    spec = NetworkSpec(3, (4,), 2)
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        forward(spec, np.zeros(spec.n_params), np.zeros(4))
    with pytest.raises(ValueError, match="weights must have shape"):
        forward(spec, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="positive"):
        NetworkSpec(0, (4,), 2)


@pytest.mark.parametrize("inputs", ["u", "xu"])
def test_forward_model_adaptor(inputs, rng):
    if inputs == "u":
        model = NetworkModel(NetworkSpec(3, (6,), 2))
    else:
        model = NetworkModel(NetworkSpec(5, (6,), 2), inputs="xu", control_dim=3)
    assert isinstance(model, ForwardModel)
    w = init_weights(model.spec, rng, scale=1.0)
    x, u = rng.normal(size=model.state_dim), rng.normal(size=model.control_dim)
    check_jacobians(model, x, u, w)


def test_output_adaptor(rng):
    spec = NetworkSpec(3, (6,), 2)
    g = NetworkOutput(spec, init_weights(spec, rng))
    q = rng.normal(size=3)
    assert_allclose(g.jac_g(q), numerical_jacobian(g.output, q), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("spec", [*SPECS, NetworkSpec(2, (), 3)], ids=str)
def test_the_compiled_pass_equals_forward_and_jac_input(spec, rng):
    w = init_weights(spec, rng, scale=2.0)  # large weights: saturated sigmoids too
    q = rng.normal(0.0, 2.0, (11, spec.in_dim))
    y, J = output_and_jac_compiled(spec, w, q)
    assert y.shape == (11, spec.out_dim) and J.shape == (11, spec.out_dim, spec.in_dim)
    assert_allclose(y, forward(spec, w, q), rtol=1e-12, atol=1e-12)
    assert_allclose(J, jac_input(spec, w, q), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="weights must have shape"):
        output_and_jac_compiled(spec, w[:-1], q)
