"""The mass-spring-damper plant, its registry and the desired trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy import signal

from mirrorsim.models.linear import mbk_to_params, msd_model, params_to_mbk
from mirrorsim.sim.msd import (
    OBJECTS,
    MassSpringDamper,
    make_object,
    minimum_jerk,
    mosaic_objects,
    simulate,
    sum_of_sinusoids,
)

RTOL = 1e-10
ATOL = 1e-12


def _names():
    return sorted(OBJECTS)


@pytest.mark.parametrize("name", _names())
def test_registry_contract(name):
    """Every registered object: shapes, finiteness, determinism for a seed, stability."""
    plant = make_object(name, np.random.default_rng(1), output_noise_var=0.1)
    u = np.sin(np.arange(500) * 0.05)
    a = simulate(plant, u, rng=np.random.default_rng(7))
    b = simulate(plant, u, rng=np.random.default_rng(7))
    assert (
        a.states.shape == (501, 2) and a.outputs.shape == (501, 2) and a.controls.shape == (500, 1)
    )
    assert np.all(np.isfinite(a.outputs))
    assert_allclose(a.outputs, b.outputs)
    assert np.max(np.abs(np.linalg.eigvals(plant.matrices()[0]))) < 1.0


def test_random_objects_vary_across_seeds():
    a = make_object("random", np.random.default_rng(1))
    b = make_object("random", np.random.default_rng(2))
    assert (a.M, a.B, a.K) != (b.M, b.B, b.K)


def test_plant_equals_forward_model_with_true_weights(rng):
    plant = MassSpringDamper(1.3, 0.7, 6.0)
    u = rng.normal(size=(200, 1))
    x0 = np.array([0.2, -0.1])
    sim = simulate(plant, u, x0)
    assert_allclose(
        sim.states[1:], msd_model(plant.dt).rollout(x0, u, plant.weights()), rtol=RTOL, atol=ATOL
    )
    assert_allclose(sim.outputs, sim.states)


def test_exact_discretisation_matches_scipy_zoh(rng):
    plant = MassSpringDamper(2.0, 1.0, 3.0, dt=0.05, discretisation="exact")
    Ac = np.array([[0.0, 1.0], [-1.5, -0.5]])
    Ad, Bd, *_ = signal.cont2discrete(
        (Ac, np.array([[0.0], [0.5]]), np.eye(2), np.zeros((2, 1))), 0.05, "zoh"
    )
    A, B = plant.matrices()
    assert_allclose(A, Ad, rtol=1e-10)
    assert_allclose(B, Bd, rtol=1e-10)


def test_output_noise_has_the_stated_variance():
    plant = MassSpringDamper(output_noise_var=0.3)
    sim = simulate(plant, np.zeros(20000), np.array([1.0, 0.0]), rng=np.random.default_rng(3))
    noise = sim.outputs - sim.states
    assert_allclose(noise.var(axis=0), [0.3, 0.3], rtol=0.05)
    assert_allclose(noise.mean(axis=0), [0.0, 0.0], atol=0.02)


def test_mosaic_objects_differ_in_all_three_parameters():
    objs = mosaic_objects(output_noise_var=0.1)
    for p in ("M", "B", "K"):
        assert len({getattr(o, p) for o in objs}) == 3
    assert all(o.output_noise_var == 0.1 for o in objs)


def test_desired_trajectories_are_smooth_and_consistent():
    dt = 0.01
    for traj in (
        sum_of_sinusoids(500, dt, np.random.default_rng(0)),
        minimum_jerk(0.0, 1.0, 2.0, dt),
    ):
        fd = np.gradient(traj[:, 0], dt)
        assert_allclose(traj[1:-1, 1], fd[1:-1], atol=2e-3 * max(1.0, np.abs(traj[:, 1]).max()))
    mj = minimum_jerk(0.0, 1.0, 2.0, dt)
    assert_allclose(mj[[0, -1], 0], [0.0, 1.0], atol=1e-12)
    assert_allclose(mj[[0, -1], 1], [0.0, 0.0], atol=1e-12)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="M must be"):
        MassSpringDamper(M=0.0)
    with pytest.raises(ValueError, match="rng"):
        simulate(MassSpringDamper(output_noise_var=0.1), np.zeros(3))
    with pytest.raises(KeyError, match="known"):
        make_object("nope")
    with pytest.raises(ValueError, match="controls"):
        simulate(MassSpringDamper(), np.zeros((3, 2)))


@settings(max_examples=30, deadline=None)
@given(
    M=st.floats(0.1, 10.0),
    B=st.floats(0.0, 10.0),
    K=st.floats(0.0, 20.0),
    dt=st.sampled_from([0.001, 0.01, 0.02]),
    seed=st.integers(0, 2**31 - 1),
)
def test_plant_is_the_forward_model_for_any_mbk(M, B, K, dt, seed):
    rng = np.random.default_rng(seed)
    plant = MassSpringDamper(M, B, K, dt=dt)
    u = rng.normal(size=(30, 1))
    x0 = rng.normal(size=2)
    sim = simulate(plant, u, x0)
    w = mbk_to_params(M, B, K, dt)
    assert_allclose(plant.weights(), w, rtol=1e-12)
    assert_allclose(sim.states[1:], msd_model(dt).rollout(x0, u, w), rtol=1e-9, atol=1e-12)
    mbk = params_to_mbk(w, dt)
    assert_allclose([mbk.M, mbk.B, mbk.K], [M, B, K], rtol=1e-9, atol=1e-9)
