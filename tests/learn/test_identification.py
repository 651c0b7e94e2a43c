"""Object identification that answers right or refuses (issue 10, parts 1-2).

Statistical claims use several seeds; the exact answers (bias-compensated least squares,
the noise estimate, Ljung-Box) are checked against their definitions.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mirrorsim.learn.closed_loop import closed_loop
from mirrorsim.learn.identification import (
    NotExcited,
    check_data,
    consistent_starts,
    estimate_output_noise,
    identify_object,
    innovation_diagnostics,
    problems_of,
)
from mirrorsim.models.linear import mbk_to_params, params_to_mbk
from mirrorsim.sim.msd import (
    FORCES,
    MassSpringDamper,
    make_force,
    simulate,
    sum_of_sinusoids,
)

DT = 0.01


def _data(rng, plant, n_trials, n, force="multisine", scale=5.0):
    us, ys = [], []
    for _ in range(n_trials):
        sim = simulate(plant, make_force(force, n, DT, rng, scale), np.zeros(2), rng)
        us.append(sim.controls[:, 0])
        ys.append(sim.outputs)
    return us, ys


def _active(M, B, K, var, rng, n_trials=3, n=400):
    """An object with negative damping (not a MassSpringDamper: it refuses B < 0)."""
    A = np.array([[1.0, DT], [-K / M * DT, 1.0 - B / M * DT]])
    b = np.array([0.0, DT / M])
    us, ys = [], []
    for _ in range(n_trials):
        u = make_force("multisine", n, DT, rng, 3.0)
        x = np.zeros((n + 1, 2))
        for t in range(n):
            x[t + 1] = A @ x[t] + b * u[t]
        us.append(u)
        ys.append(x + np.sqrt(var) * rng.standard_normal(x.shape))
    return us, ys


def test_noise_estimate_is_consistent_for_every_force():
    rng = np.random.default_rng(1)
    plant = MassSpringDamper(0.5, 1.0, 5.0, output_noise_var=0.2)
    for force in FORCES:
        us, ys = _data(rng, plant, 5, 1000, force)
        q = estimate_output_noise(list(zip(us, ys, strict=True)), DT)
        np.testing.assert_allclose(q, [0.2, 0.2], rtol=0.15, err_msg=force)


def test_bias_compensated_start_removes_the_errors_in_variables_bias():
    """At variance 0.5 OLS pulls 1 - B/M dt towards zero; BCLS and IV do not (averaged)."""
    plant = MassSpringDamper(1.0, 2.0, 8.0, output_noise_var=0.5)
    w_true = plant.weights()
    got = {"bcls": [], "iv": [], "ols": []}
    for seed in range(8):
        us, ys = _data(np.random.default_rng(seed), plant, 10, 1000)
        trials = list(zip(us, ys, strict=True))
        for k, w in consistent_starts(trials, np.array([0.5, 0.5])).items():
            got[k].append(w)
    ols = np.mean(got["ols"], axis=0)
    assert abs(ols[1] - w_true[1]) > 0.2  # the bias the consistent starts remove
    for k in ("bcls", "iv"):
        mean = np.mean(got[k], axis=0)
        assert abs(mean[1] - w_true[1]) < 0.05, (k, mean, w_true)


def test_ljung_box_matches_its_definition_and_flags_correlation():
    rng = np.random.default_rng(0)
    e = rng.standard_normal((2000, 2))
    S = np.broadcast_to(np.eye(2), (2000, 2, 2))
    d = innovation_diagnostics([e], [S], lags=10)
    Q = 0.0
    for j in range(2):
        z = e[:, j]
        for k in range(1, 11):
            r = np.sum(z[k:] * z[:-k]) / np.sum(z * z)
            Q += r * r / (2000 - k)
    Q *= 2000 * 2002
    np.testing.assert_allclose(d.ljung_box, Q, rtol=1e-12)
    np.testing.assert_allclose(d.ljung_box_p, stats.chi2.sf(Q, 20), rtol=1e-12)
    np.testing.assert_allclose(d.nis, np.mean(np.sum(e * e, axis=1)), rtol=1e-12)
    assert d.white and d.nis_ok
    ar = e.copy()
    for t in range(1, 2000):
        ar[t] += 0.3 * ar[t - 1]
    bad = innovation_diagnostics([ar], [S], lags=10)
    assert not bad.white and not bad.nis_ok


@pytest.mark.parametrize("force", [*FORCES, "closed-loop"])
def test_identifies_the_object_for_every_kind_of_force(force):
    rng = np.random.default_rng(4)
    plant = MassSpringDamper(1.0, 2.0, 8.0, output_noise_var=0.1)
    if force == "closed-loop":
        us, ys = [], []
        for _ in range(3):
            y_star = sum_of_sinusoids(300, DT, rng, amplitude=1.0, max_freq=1.0)[1:]
            sim = closed_loop(plant, y_star, rng, exploration=1.0)
            us.append(sim.controls[:, 0])
            ys.append(sim.outputs)
    else:
        us, ys = _data(rng, plant, 3, 300, force)
    fit = identify_object(us, ys, DT)
    est = np.array([fit.M, fit.B, fit.K])
    assert fit.converged and fit.monotone and not fit.problems
    # within 4 posterior standard deviations of the truth, and the std is honest (not huge)
    np.testing.assert_array_less(np.abs(est - [1.0, 2.0, 8.0]), 4 * fit.std)
    np.testing.assert_array_less(fit.relative_std, 0.2)
    assert fit.diagnostics.nis_interval[0] - 0.05 <= fit.diagnostics.nis


def test_forces_in_the_wrong_unit_scale_the_estimate():
    """Forces written in mN (x1000): M, B, K come out x1000, the fit is as good."""
    rng = np.random.default_rng(2)
    plant = MassSpringDamper(2.0, 1.0, 20.0, output_noise_var=0.05)
    us, ys = _data(rng, plant, 2, 300)
    a = identify_object(us, ys, DT)
    b = identify_object([1000.0 * u for u in us], ys, DT)
    np.testing.assert_allclose([b.M, b.B, b.K], 1000.0 * np.array([a.M, a.B, a.K]), rtol=1e-3)
    np.testing.assert_allclose(b.relative_std, a.relative_std, rtol=1e-2)


def test_three_samples_of_a_motionless_object_are_refused():
    """The issue's case: u = 1, y = ydot = 0, three samples gave M = 2e6 +- 2.8e11."""
    u = [np.ones(2)]
    y = [np.zeros((3, 2))]
    with pytest.raises(NotExcited, match="too few"):
        identify_object(u, y, DT)
    with pytest.raises(NotExcited, match="does not move"):
        check_data([(np.ones(99), np.zeros((100, 2)))], DT)
    with pytest.raises(NotExcited, match="force is constant"):
        rng = np.random.default_rng(0)
        check_data([(np.ones(99), rng.standard_normal((100, 2)))], DT)


def test_a_single_sinusoid_does_not_excite_the_object():
    """One frequency fixes K - M w^2 and B w, not M and K apart: refused (exit 2's error).

    The trials start in the periodic steady state, so no transient at the natural
    frequency adds the missing information.
    """
    rng = np.random.default_rng(3)
    plant = MassSpringDamper(1.0, 0.5, 8.0, output_noise_var=0.3)
    A, b = plant.matrices()
    om = 2 * np.pi * 0.2 * DT
    n = 1000
    us, ys = [], []
    for _ in range(2):
        phi = rng.uniform(0, 2 * np.pi)
        u = 3.0 * np.sin(om * np.arange(n) + phi)
        # steady state of x_{t+1} = A x_t + b u_t for u_t = Im(3 e^{i(om t + phi)})
        X = np.linalg.solve(np.exp(1j * om) * np.eye(2) - A, b[:, 0] * 3.0 * np.exp(1j * phi))
        sim = simulate(plant, u, X.imag, rng)
        us.append(u)
        ys.append(sim.outputs)
    with pytest.raises(NotExcited, match="single sinusoid") as exc:
        identify_object(us, ys, DT)
    assert "0.2 Hz" in str(exc.value)
    # a constant offset adds the missing number: then it is accepted and right
    fit = identify_object(
        [u + 2.0 for u in us], [simulate(plant, u + 2.0, np.zeros(2), rng).outputs for u in us], DT
    )
    np.testing.assert_array_less(
        np.abs([fit.M, fit.B, fit.K] - np.array([1.0, 0.5, 8.0])), 4 * fit.std
    )


def test_a_short_record_of_a_slow_chirp_is_not_a_single_sinusoid():
    """Seven 1-s pieces of a 0.17-0.34 Hz sweep at 208 Hz: under a period each, so the
    periodogram's leakage puts the RMS frequency near 9 Hz and at a quarter period of that
    the force is nearly a ramp; at a longer lag it is not, and a pure sinusoid stays
    refused at every lag."""
    from mirrorsim.learn.object_checks import MIN_EXCITATION_RATIO, excitation_order

    dt = 1.0 / 208.0
    rng = np.random.default_rng(0)
    f0, f1, T = 0.17, 0.34, 30.0
    k = np.log(f1 / f0) / T
    trials = []
    for _ in range(7):
        t = rng.uniform(0.0, T - 1.0) + np.arange(200) * dt
        u = 8.0 * np.sin(2 * np.pi * f0 * (np.exp(k * t) - 1.0) / k)
        trials.append((u, np.zeros((201, 2))))
    ratio, f_c = excitation_order(trials, dt)
    assert f_c > 2.0 and ratio > MIN_EXCITATION_RATIO
    sine = [(np.sin(2 * np.pi * 0.25 * np.arange(200) * dt + p), None) for p in (0.0, 1.0)]
    assert excitation_order(sine, dt)[0] < 1e-6


def test_negative_damping_is_reported_nonphysical():
    rng = np.random.default_rng(5)
    us, ys = _active(1.0, -0.3, 8.0, 0.01, rng)
    fit = identify_object(us, ys, DT, model="euler")  # the data obey Eq. 2.75
    assert not fit.physical
    assert fit.B < 0
    kinds = [p.kind for p in fit.problems]
    assert "nonphysical" in kinds
    np.testing.assert_allclose(fit.B, -0.3, atol=5 * fit.std[1])


def test_problems_of_names_each_failure():
    std = np.array([0.1, 0.1, 0.1])
    assert problems_of(np.array([1.0, 2.0, 8.0]), std, True, 5) == ()
    p = problems_of(np.array([-1.0, -2.0, 8.0]), std, True, 5)
    assert p[0].kind == "nonphysical" and p[0].parameters == ("M", "B")
    p = problems_of(np.array([1.0, 0.05, 8.0]), std, False, 100)
    assert [q.kind for q in p] == ["undetermined", "not-converged"]
    assert p[0].parameters == ("B",)


def test_params_to_mbk_can_report_a_negative_mass():
    w = mbk_to_params(1.0, 2.0, 8.0, DT)
    w[2] = -w[2]
    with pytest.raises(ValueError):
        params_to_mbk(w, DT)
    m = params_to_mbk(w, DT, np.eye(3) * 1e-8, require_positive_mass=False)
    np.testing.assert_allclose([m.M, m.B, m.K], [-1.0, -2.0, -8.0])


@pytest.mark.slow
def test_the_issues_bad_case_is_refused_not_answered():
    """15 trials of 500 steps, noise variance 0.5, multisines 0.2-3 Hz of 0.31 N on a heavy,
    soft object (M, B, K = 1.88, 0.21, 0.62): the learner before issue 10 answered
    M = 0.62, B = 50.3, K = 17.8 with exit 0 (M off by 67 %); now M, B, K are reported
    undetermined (posterior std above the estimate), which the CLI refuses with exit 3.
    """
    rng = np.random.default_rng(0)
    M = float(np.exp(rng.uniform(np.log(0.1), np.log(10))))
    B = float(np.exp(rng.uniform(np.log(0.05), np.log(10))))
    K = float(np.exp(rng.uniform(np.log(0.5), np.log(100))))
    scale = float(np.exp(rng.uniform(np.log(0.3), np.log(3))))
    plant = MassSpringDamper(M, B, K, output_noise_var=0.5)
    us, ys = [], []
    for _ in range(15):
        u = make_force("multisine", 500, DT, rng, scale)
        sim = simulate(plant, u[:-1], np.zeros(2), rng)
        us.append(u[:-1])
        ys.append(sim.outputs)
    try:
        fit = identify_object(us, ys, DT)
    except NotExcited:
        return  # refused as not excited: also never a wrong number
    est = np.array([fit.M, fit.B, fit.K])
    wrong = np.abs(est / [M, B, K] - 1) > 0.5
    assert set(np.array(["M", "B", "K"])[wrong]) <= set(fit.undetermined) | {
        n for p in fit.problems if p.kind == "nonphysical" for n in p.parameters
    }
    assert {"M", "K"} & set(fit.undetermined)


@pytest.mark.parametrize("name", sorted(FORCES))
def test_force_generators_contract(name):
    a = make_force(name, 700, DT, np.random.default_rng(11), 2.5)
    b = make_force(name, 700, DT, np.random.default_rng(11), 2.5)
    c = make_force(name, 700, DT, np.random.default_rng(12), 2.5)
    assert a.shape == (700,) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    if name in ("multisine", "chirp"):
        np.testing.assert_allclose(a.std(), 2.5, rtol=1e-12)
    else:
        assert 1.0 < a.std() < 5.0
    with pytest.raises(KeyError, match="known"):
        make_force("sawtooth", 10, DT, np.random.default_rng(0))


def test_closed_loop_feeds_back_the_noisy_outputs():
    """The forces depend on the output noise: same plan, other noise draws, other forces."""
    plant = MassSpringDamper(1.0, 2.0, 8.0, output_noise_var=0.1)
    y_star = sum_of_sinusoids(200, DT, None, amplitude=0.5)[1:]
    a = closed_loop(plant, y_star, np.random.default_rng(0))
    b = closed_loop(plant, y_star, np.random.default_rng(1))
    quiet = closed_loop(plant.with_noise(0.0), y_star, np.random.default_rng(0))
    assert a.controls.shape == (200, 1) and a.outputs.shape == (201, 2)
    assert not np.allclose(a.controls, b.controls)
    # noise-free: the plant follows the plan's own prediction of the tracking
    A, Bm = plant.matrices()
    x = quiet.states[0]
    for t in range(200):
        x = A @ x + Bm @ quiet.controls[t]
        np.testing.assert_allclose(quiet.states[t + 1], x, atol=1e-12)
    assert np.sqrt(np.mean((quiet.states[1:, 0] - y_star[:, 0]) ** 2)) < 0.1


def test_euler_responses_are_the_simulated_object():
    """The filtered forced and free responses add up to :func:`simulate` from any x0."""
    from mirrorsim.sim.msd import MassSpringDamper, euler_responses, simulate

    rng = np.random.default_rng(3)
    plant = MassSpringDamper(1.3, 2.1, 7.0)
    u = rng.normal(size=(2, 300))
    x0 = np.array([0.3, -0.7])
    a, c, g = -plant.K / plant.M * plant.dt, 1 - plant.B / plant.M * plant.dt, plant.dt / plant.M
    forced, free = euler_responses(a, c, g * u, plant.dt)
    assert forced.shape == (2, 301, 2) and free.shape == (2, 301, 2)
    for k in range(2):
        ref = simulate(plant, u[k], x0).states
        np.testing.assert_allclose(forced[k] + x0[0] * free[0] + x0[1] * free[1], ref, atol=1e-12)
