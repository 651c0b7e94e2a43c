"""The physical M, B, K of a continuous object (issue 10, session 6): the zero-order-hold model.

The exact answers (the sampled object, the Kalman likelihood, the start from noise-free
data) are checked against independent definitions; the statistical ones (bias against the
Euler learner, the posterior std against the exact Cramer-Rao bound) on seeded data.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import integrate
from typer.testing import CliRunner

from mirrorsim.cli import app
from mirrorsim.io import InputError
from mirrorsim.learn.continuous import zoh_cramer_rao, zoh_log_likelihood, zoh_start
from mirrorsim.learn.identification import identify_object
from mirrorsim.sim.msd import (
    MassSpringDamper,
    make_force,
    simulate,
    zoh_matrices,
    zoh_responses,
)

DT = 0.01
RTOL = 1e-8
runner = CliRunner()


def _data(mbk, rng, n_trials=3, n=500, var=0.1, scale=None, world="exact"):
    plant = MassSpringDamper(*mbk, dt=DT, discretisation=world)
    scale = 5.0 * mbk[2] / 8.0 if scale is None else scale
    us, ys = [], []
    for _ in range(n_trials):
        u = make_force("multisine", n, DT, rng, scale)
        x = simulate(plant, u).states
        us.append(u)
        ys.append(x + np.sqrt(var) * rng.standard_normal(x.shape))
    return us, ys


def test_zoh_matrices_are_the_continuous_object_with_a_held_force():
    M, B, K, u = 0.3, 0.7, 40.0, 2.5
    A, b = zoh_matrices(M, B, K, DT)
    x0 = np.array([0.2, -1.0])
    sol = integrate.solve_ivp(
        lambda t, x: [x[1], (u - B * x[1] - K * x[0]) / M], (0, DT), x0, rtol=1e-12, atol=1e-14
    )
    assert_allclose(A @ x0 + b * u, sol.y[:, -1], rtol=1e-9, atol=1e-12)


def test_zoh_responses_are_the_simulated_exact_object():
    rng = np.random.default_rng(3)
    plant = MassSpringDamper(0.1, 1.0, 100.0, discretisation="exact")
    u = rng.normal(size=(2, 300))
    x0 = np.array([0.3, -0.7])
    forced, free = zoh_responses(plant.M, plant.B, plant.K, u, DT)
    assert forced.shape == (2, 301, 2) and free.shape == (2, 301, 2)
    for k in range(2):
        ref = simulate(plant, u[k], x0).states
        assert_allclose(forced[k] + x0[0] * free[0] + x0[1] * free[1], ref, atol=1e-12)


def _kalman_reference(mbk, trials, q, c):
    """A textbook Kalman filter in matrices (an independent implementation)."""
    A, b = zoh_matrices(*mbk, DT)
    R = np.diag(q)
    ll = 0.0
    for u, y in trials:
        m, P = y[0].copy(), 100.0 * R + 1e-9 * np.eye(2)
        for t in range(y.shape[0]):
            if t:
                m = A @ m + b * u[t - 1]
                P = A @ P @ A.T + c * np.eye(2)
            S = P + R
            e = y[t] - m
            ll += -0.5 * (
                e @ np.linalg.solve(S, e) + np.log(np.linalg.det(S)) + 2 * np.log(2 * np.pi)
            )
            G = P @ np.linalg.inv(S)
            m = m + G @ e
            P = P - G @ S @ G.T
    return ll


def test_zoh_log_likelihood_is_the_kalman_filter():
    rng = np.random.default_rng(1)
    us, ys = _data((0.5, 1.0, 20.0), rng, n_trials=2, n=60)
    trials = list(zip(us, ys, strict=True))
    for mbk, q in (((0.5, 1.0, 20.0), (0.1, 0.1)), ((0.7, 3.0, 9.0), (0.05, 0.3))):
        ll = zoh_log_likelihood(mbk, trials, DT, q, 1e-4)
        assert_allclose(ll, _kalman_reference(mbk, trials, np.array(q), 1e-4), rtol=RTOL)
    ll, es, Ss = zoh_log_likelihood((0.5, 1.0, 20.0), trials, DT, (0.1, 0.1), innovations=True)
    assert [e.shape for e in es] == [(61, 2)] * 2 and Ss[0].shape == (61, 2, 2)


def test_zoh_start_is_exact_without_noise():
    rng = np.random.default_rng(2)
    us, ys = _data((0.1, 1.0, 100.0), rng, var=0.0)
    start = zoh_start(list(zip(us, ys, strict=True)), np.zeros(2), DT)
    assert_allclose(start, [0.1, 1.0, 100.0], rtol=1e-6)


def test_a_stiff_light_object_is_physical_with_zoh_and_biased_with_euler():
    """K/M = 1000 at 100 Hz (omega dt = 0.32): the Euler learner's B is about twice the
    truth with a posterior std of a few tenths of a per cent (what exit 0 printed before
    session 6); the default model is within 4 std, with a posterior std within 25 % of the
    exact Cramer-Rao bound."""
    truth = np.array([0.1, 1.0, 100.0])
    rng = np.random.default_rng(11)
    us, ys = _data(tuple(truth), rng, scale=50.0)
    fit = identify_object(us, ys, DT)
    est = np.array([fit.M, fit.B, fit.K])
    assert fit.model == "zoh" and fit.converged and not fit.problems
    np.testing.assert_array_less(np.abs(est - truth), 4 * fit.std)
    assert fit.diagnostics.white and fit.diagnostics.nis_ok
    bound = zoh_cramer_rao(truth, us, (0.1, 0.1), DT)
    assert_allclose(fit.relative_std, bound, rtol=0.25)
    euler = identify_object(us, ys, DT, model="euler")
    assert abs(euler.B / truth[1] - 1) > 0.5 and euler.std[1] < 0.05 * truth[1]


@pytest.mark.parametrize("mbk", [(1.0, 2.0, 8.0), (10.0, 10.0, 100.0), (0.1, 0.05, 0.5)])
def test_the_default_model_is_right_on_the_exact_object(mbk):
    rng = np.random.default_rng(5)
    us, ys = _data(mbk, rng, scale=5.0 * max(mbk[2], 1.0) / 8.0)
    fit = identify_object(us, ys, DT)
    est = np.array([fit.M, fit.B, fit.K])
    if fit.problems:  # an undetermined parameter must be flagged, never silently wrong
        assert {p.kind for p in fit.problems} <= {"poorly-determined", "undetermined"}
        return
    np.testing.assert_array_less(np.abs(est - mbk), 4 * fit.std)
    assert fit.converged and fit.monotone


def test_negative_damping_is_reported_nonphysical_by_the_zoh_model():
    """An active exact object (B = -0.3; not a MassSpringDamper, which refuses B < 0)."""
    rng = np.random.default_rng(5)
    us, ys = [], []
    for _ in range(3):
        u = make_force("multisine", 400, DT, rng, 3.0)
        x = zoh_responses(1.0, -0.3, 8.0, u, DT)[0]
        us.append(u)
        ys.append(x + 0.1 * rng.standard_normal(x.shape))
    fit = identify_object(us, ys, DT)
    assert not fit.physical and fit.B < 0
    assert_allclose(fit.B, -0.3, atol=5 * fit.std[1])


def test_cli_default_learns_the_simulated_exact_object_and_euler_stays(tmp_path):
    path = tmp_path / "trials.csv"
    res = runner.invoke(app, ["learn", "simulate-object", "--out", str(path), "--M", "0.1",
                              "--K", "100", "--B", "1"])  # fmt: skip
    assert res.exit_code == 0 and "exact discretisation" in res.output, res.output
    out = tmp_path / "params.json"
    res = runner.invoke(app, ["learn", "object", "--data", str(path), "--dt", "0.01", "--out",
                              str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    p = json.loads(out.read_text())
    assert p["model"] == "zoh" and p["weights_names"] == ["M", "B", "K"]
    for name, true in (("M", 0.1), ("B", 1.0), ("K", 100.0)):
        assert abs(p[name] - true) < 4 * p[name + "_std"], (name, p[name], p[name + "_std"])
    euler_csv = tmp_path / "euler.csv"
    res = runner.invoke(app, ["learn", "simulate-object", "--out", str(euler_csv),
                              "--discretisation", "euler"])  # fmt: skip
    assert res.exit_code == 0 and "--model euler" in res.output, res.output
    res = runner.invoke(app, ["learn", "object", "--data", str(euler_csv), "--dt", "0.01",
                              "--model", "euler", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    p = json.loads(out.read_text())
    assert p["model"] == "euler" and p["weights_names"][0].startswith("-K")
    for name, true in (("M", 1.0), ("B", 2.0), ("K", 8.0)):
        assert abs(p[name] - true) < 4 * p[name + "_std"], (name, p[name], p[name + "_std"])
    res = runner.invoke(app, ["learn", "object", "--data", str(path), "--dt", "0.01", "--model",
                              "rk4"])  # fmt: skip
    assert isinstance(res.exception, InputError) and "--model" in str(res.exception)


def test_a_recording_whose_sensors_lag_is_refused_as_a_misfit():
    """Both outputs read half a sample late (the state at t - dt/2 recorded at t): the
    innovations are correlated and the estimate is refused (exit 3), not answered."""
    from mirrorsim.learn.object_checks import verdict

    rng = np.random.default_rng(4)
    us, ys = [], []
    for _ in range(3):
        u = make_force("multisine", 500, DT, rng, 50.0)
        fine = zoh_responses(0.1, 1.0, 100.0, np.repeat(u, 2), DT / 2)[0]  # at dt/2
        late = np.vstack([fine[:1], fine[1:-1:2]])  # x(t - dt/2) at t
        us.append(u)
        ys.append(late + np.sqrt(0.01) * rng.standard_normal(late.shape))
    fit = identify_object(us, ys, DT)
    assert "misfit" in [p.kind for p in fit.problems]
    assert fit.diagnostics.ljung_box_p < 1e-3
    assert verdict(fit.problems, allow_uncertain=True, allow_nonphysical=True)[0] == 3


def test_a_hessian_that_is_not_positive_definite_gives_no_std_not_zero(tmp_path, monkeypatch):
    """Issue 10: a fit refused as not converged printed and wrote a std of 0 (the clipped
    negative variances of the inverse of a Hessian that is not positive definite). The
    Hessian routine is replaced by the negated true Hessian (negative definite: every
    variance of its inverse is negative), so the fit is at no maximum and has no std."""
    from mirrorsim.learn import continuous

    true_derivatives = continuous._derivatives

    def negated_hessian(f, x, h):
        H, g = true_derivatives(f, x, h)
        return -H, g

    monkeypatch.setattr(continuous, "_derivatives", negated_hessian)
    path = tmp_path / "trials.csv"
    res = runner.invoke(app, ["learn", "simulate-object", "--out", str(path), "--trials", "2",
                              "--seconds", "3"])  # fmt: skip
    assert res.exit_code == 0, res.output
    out = tmp_path / "params.json"
    res = runner.invoke(app, ["learn", "object", "--data", str(path), "--dt", "0.01", "--out",
                              str(out)])  # fmt: skip
    assert res.exit_code == 3, res.output
    assert "not positive definite" in res.output and "NOT converged" in res.output
    assert "+- 0.0000" not in res.output and res.output.count("+- undefined") == 3, res.output
    p = json.loads(out.read_text())
    assert p["converged"] is False
    assert [p[n + "_std"] for n in "MBK"] == [None] * 3 and set(p["std"].values()) == {None}
    assert {q["kind"] for q in p["problems"]} == {"not-converged"}
    assert "not positive definite" in p["problems"][0]["message"]
    us, ys = _data((1.0, 2.0, 8.0), np.random.default_rng(0), n_trials=2, n=300)
    fit = identify_object(us, ys, DT)
    assert not fit.converged and np.all(np.isnan(fit.std)) and np.all(np.isnan(fit.cov))
    assert [p.kind for p in fit.problems] == ["not-converged"]
