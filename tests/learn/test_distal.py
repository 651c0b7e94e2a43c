"""Bayesian distal learning (2.3.4): the plan-act-observe-learn loop."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.gaussian import Moment
from mirrorsim.learn.distal import distal_learning
from mirrorsim.learn.single_slice import prior_from_learning_rate
from mirrorsim.models.linear import mbk_to_params, msd_model, params_to_mbk
from mirrorsim.sim.msd import MassSpringDamper, simulate, sum_of_sinusoids

TASK = np.diag([1e-4, 1e-2])


def _setup(var, T=200):
    plant = MassSpringDamper(1.0, 2.0, 8.0, output_noise_var=var)
    traj = sum_of_sinusoids(T, plant.dt, np.random.default_rng(0))
    prior = prior_from_learning_rate(mbk_to_params(3.0, 0.5, 2.0), 100.0)
    return plant, traj, prior


def test_noise_free_distal_learning_recovers_mbk_and_tracks():
    plant, traj, prior = _setup(0.0)
    res = distal_learning(
        msd_model(), prior, plant, traj[1:], n_trials=3, rng=np.random.default_rng(1),
        x0=traj[0], task_cov=TASK, learner_Q=1e-6, progress=False,
    )  # fmt: skip
    mbk = params_to_mbk(res.belief.mean, plant.dt)
    assert_allclose([mbk.M, mbk.B, mbk.K], [1.0, 2.0, 8.0], rtol=1e-3)
    assert res.means.shape == (4, 3) and res.covs.shape == (4, 3, 3) and res.mse.shape == (3, 2)
    assert res.mse[-1, 0] < 1e-3 * res.mse[0, 0]


def test_noisy_distal_learning_improves_parameters_and_tracking():
    plant, traj, prior = _setup(0.1)
    res = distal_learning(
        msd_model(), prior, plant, traj[1:], n_trials=4, rng=np.random.default_rng(2),
        x0=traj[0], task_cov=TASK, learner_Q=0.1, progress=False,
    )  # fmt: skip
    truth = plant.weights()
    rel0 = np.abs(prior.mean - truth) / np.abs(truth)
    rel = np.abs(res.belief.mean - truth) / np.abs(truth)
    assert np.all(rel < 0.2 * rel0)
    assert np.all(res.mse[1:, 0] < 0.05 * res.mse[0, 0])
    # The observed-output MSE includes the noise; the true one does not.
    assert np.all(res.trials[-1].mse_observed > res.trials[-1].mse)


def test_pluggable_learner_and_plant_are_called_with_the_contract():
    plant, traj, prior = _setup(0.0, T=30)
    calls = []

    def learner(model, belief, controls, outputs, x0):
        calls.append((controls.shape, outputs.shape, x0.shape))
        return Moment(belief.mean * 1.0, belief.cov * 0.5)

    def my_plant(u, x0, rng):
        return simulate(plant, u, x0, rng)

    res = distal_learning(
        msd_model(), prior, my_plant, traj[1:], n_trials=2, rng=np.random.default_rng(0),
        learner=learner, progress=False,
    )  # fmt: skip
    assert calls == [((30, 1), (30, 2), (2,))] * 2
    assert_allclose(res.covs[-1], prior.cov * 0.25)


def test_seeded_runs_are_reproducible():
    plant, traj, prior = _setup(0.3, T=50)
    kw = dict(n_trials=2, x0=traj[0], task_cov=TASK, learner_Q=0.3, progress=False)
    a = distal_learning(msd_model(), prior, plant, traj[1:], rng=np.random.default_rng(5), **kw)
    b = distal_learning(msd_model(), prior, plant, traj[1:], rng=np.random.default_rng(5), **kw)
    assert_allclose(a.means, b.means)
    assert_allclose(a.mse, b.mse)


def test_bad_input_is_named():
    plant, traj, prior = _setup(0.0, T=10)
    with pytest.raises(ValueError, match="columns"):
        distal_learning(msd_model(), prior, plant, traj[1:, :1], rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_trials"):
        distal_learning(
            msd_model(), prior, plant, traj[1:], n_trials=0, rng=np.random.default_rng(0)
        )


def test_single_slice_planner_also_learns():
    plant, traj, prior = _setup(0.0, T=150)
    res = distal_learning(
        msd_model(), prior, plant, traj[1:], n_trials=2, rng=np.random.default_rng(1),
        x0=traj[0], task_cov=np.diag([1e-2, 1e-4]), learner_Q=1e-6, planner="slice",
        progress=False,
    )  # fmt: skip
    assert_allclose(res.belief.mean, plant.weights(), rtol=1e-3)
    with pytest.raises(ValueError, match="planner"):
        distal_learning(
            msd_model(), prior, plant, traj[1:], rng=np.random.default_rng(0), planner="x"
        )


def test_fixed_learning_rate_resets_the_prior_each_trial():
    plant, traj, prior = _setup(0.0, T=30)
    seen = []

    def learner(model, belief, controls, outputs, x0):
        seen.append(belief.cov.copy())
        return Moment(belief.mean, belief.cov * 1e-3)

    distal_learning(
        msd_model(), prior, plant, traj[1:], n_trials=3, rng=np.random.default_rng(0),
        learner=learner, learning_rate=0.01, progress=False,
    )  # fmt: skip
    for cov in seen:
        assert_allclose(cov, 0.01 * np.eye(3))


def test_position_only_outputs_are_enough():
    plant, traj, prior = _setup(0.0, T=200)
    model = msd_model(C_out=[[1.0, 0.0]])

    def act(u, x0, rng):
        sim = simulate(plant, u, x0, rng)
        return sim._replace(outputs=sim.outputs[:, :1])

    res = distal_learning(
        model, prior, act, traj[1:, :1], n_trials=3, rng=np.random.default_rng(0), x0=traj[0],
        task_cov=1e-4, learner_Q=1e-6, progress=False,
    )  # fmt: skip
    assert_allclose(res.belief.mean, plant.weights(), rtol=1e-3)
    assert res.mse.shape == (3, 1)


def test_mse_ignores_steps_without_target():
    plant, traj, prior = _setup(0.0, T=40)
    desired = traj[1:].copy()
    desired[::2, 1] = np.nan
    res = distal_learning(
        msd_model(), prior, plant, desired, n_trials=1, rng=np.random.default_rng(0),
        x0=traj[0], task_cov=TASK, learner_Q=1e-6, progress=False,
    )  # fmt: skip
    tr = res.trials[0]
    ok = ~np.isnan(desired[:, 1])
    assert_allclose(tr.mse[1], np.mean((tr.true_outputs[1:, 1][ok] - desired[ok, 1]) ** 2))
    assert_allclose(tr.mse[0], np.mean((tr.true_outputs[1:, 0] - desired[:, 0]) ** 2))
