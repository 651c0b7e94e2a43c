"""The held-out rig generator ``benchmarks/generators/msd_rig.py`` (issue 10).

Its physics against a step-by-step loop and against ``scipy.integrate.solve_ivp``, its
Cramer-Rao bound against the spread of output-error fits, and every family's cases against
the documented TRIALS.csv format, the issue's ranges and the seed. The learner is not run.
"""

from __future__ import annotations

import importlib.util
import io
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import least_squares

RTOL_EXACT = 1e-9  # the filter form against the loop, both exact
RTOL_ODE = 1e-6  # the exact sampling against a fine ODE solve
CRB_TOL = 0.3  # Monte Carlo spread of 60 fits against the bound
SEEDS = (0, 1)

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "generators" / "msd_rig.py"


def _load():
    spec = importlib.util.spec_from_file_location("msd_rig_under_test", _PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


rig = _load()


def _parse(text: str) -> tuple[list[str], np.ndarray]:
    header = text.split("\n", 1)[0].split(",")
    return header, np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture(scope="module")
def cases() -> dict[tuple[str, int], dict]:
    return {(f, s): rig.make_case(f, s) for f in rig.CASES for s in SEEDS}


def test_expm_small_equals_scipy():
    rng = np.random.default_rng(2)
    for scale in (1e-3, 0.3, 5.0, 60.0):
        a = rng.standard_normal((3, 3)) * scale
        assert_allclose(rig.expm_small(a), expm(a), rtol=1e-11, atol=1e-13 * np.abs(expm(a)).max())


def test_simulate_equals_the_step_by_step_loop():
    rng = np.random.default_rng(3)
    for M, B, K, dt in [(0.1, 10.0, 0.5, 0.02), (10.0, 0.05, 100.0, 0.001), (1.0, 2.0, 8.0, 0.01)]:
        A, b = rig.discretise(M, B, K, dt)
        u = rng.standard_normal(700)
        x0 = rng.standard_normal(2)
        fast = rig.simulate(A, b, u, x0)
        slow = rig._simulate_loop(A, b, u, x0)
        assert_allclose(fast, slow, rtol=RTOL_EXACT, atol=RTOL_EXACT * np.abs(slow).max())


def test_exact_sampling_equals_a_fine_ode_solve_with_the_force_held():
    M, B, K, dt = 0.7, 0.3, 40.0, 0.01
    rng = np.random.default_rng(4)
    u = rng.standard_normal(60)
    x0 = np.array([0.2, -1.0])
    A, b = rig.discretise(M, B, K, dt)
    exact = rig.simulate(A, b, u, x0)
    state = x0.copy()
    for t in range(len(u) - 1):
        assert_allclose(exact[t], state, rtol=RTOL_ODE, atol=RTOL_ODE)
        sol = solve_ivp(
            lambda _, s, f=u[t]: [s[1], (f - B * s[1] - K * s[0]) / M],
            (0.0, dt),
            state,
            rtol=1e-11,
            atol=1e-13,
        )
        state = sol.y[:, -1]


@pytest.mark.slow
def test_the_bound_matches_the_spread_of_output_error_fits():
    """60 least-squares fits (initial states free) scatter as the bound says, within 30 %."""
    M, B, K, dt = 1.5, 0.8, 20.0, 0.01
    noise = (0.2, 0.5)
    rng = np.random.default_rng(5)
    forces = [rig._force("filtered_noise", 300, dt, math.sqrt(K / M) / 2 / math.pi, rng) * 8]
    forces.append(rig._force("prbs", 300, dt, math.sqrt(K / M) / 2 / math.pi, rng) * 8)
    starts = [np.zeros(2), np.array([0.3, 0.0])]
    A, b = rig.discretise(M, B, K, dt)
    clean = [rig.simulate(A, b, u, x0) for u, x0 in zip(forces, starts, strict=True)]
    sd = np.sqrt(noise)
    bound = rig.relative_crb(M, B, K, dt, forces, starts, noise)

    def residual(p, data):
        Ad, bd = rig.discretise(*np.exp(p[:3]), dt)
        out = []
        for i, (u, y) in enumerate(zip(forces, data, strict=True)):
            out.append(((rig.simulate(Ad, bd, u, p[3 + 2 * i : 5 + 2 * i]) - y) / sd).ravel())
        return np.concatenate(out)

    estimates = []
    for _ in range(60):
        data = [c + rng.standard_normal(c.shape) * sd for c in clean]
        p0 = np.concatenate([np.log([M, B, K]), *starts])
        estimates.append(least_squares(residual, p0, args=(data,)).x[:3])
    spread = np.std(np.array(estimates), axis=0, ddof=1)
    assert np.all(bound < 0.15), bound  # where the bound is tight (small errors)
    assert_allclose(spread, bound, rtol=CRB_TOL)


def test_families_and_unknown_family():
    assert len(rig.CASES) == len(set(rig.CASES)) >= 10
    for needed in ("clamped", "single_tone", "constant_push", "too_short", "pid_tracking"):
        assert needed in rig.CASES
    with pytest.raises(ValueError, match="unknown family 'nope'"):
        rig.make_case("nope", 0)


def test_every_case_is_a_documented_trials_csv(cases):
    for (family, seed), case in cases.items():
        where = f"{family} seed {seed}"
        header, rows = _parse(case["csv_text"])
        assert header == ["trial", "t", "u", "y", "ydot"], where
        assert np.all(np.isfinite(rows)), where
        dt = case["dt"]
        assert dt in tuple(1.0 / r for r in rig.RATES_HZ), where
        trials = np.unique(rows[:, 0])
        assert 1 <= len(trials) <= 30, where
        for tr in trials:
            t = rows[rows[:, 0] == tr, 1]
            steps = np.diff(t)
            assert_allclose(steps, dt, rtol=0.01, err_msg=where)
            if family == "too_short":
                assert 2 <= len(t) <= 8, where
            else:
                assert 100 <= len(t) <= 5000, where
        assert rows.shape[0] <= rig.MAX_ROWS, where


def test_truth_noise_and_expectation_in_range(cases):
    factor = {"force_mN": 1000.0, "force_lbf": 1.0 / rig.LBF_IN_N}
    seen = set()
    for (family, seed), case in cases.items():
        where = f"{family} seed {seed}"
        f = factor.get(family, 1.0)
        truth = case["truth"]
        assert rig.M_RANGE[0] <= truth["M"] / f <= rig.M_RANGE[1], where
        assert rig.B_RANGE[0] <= truth["B"] / f <= rig.B_RANGE[1], where
        assert rig.K_RANGE[0] <= truth["K"] / f <= rig.K_RANGE[1], where
        assert len(case["noise_var"]) == 2, where
        for v in case["noise_var"]:
            assert 0.01 <= v <= 1.0, where
        assert case["expect"] in ("answer", "refuse", "either"), where
        seen.add(case["expect"])
        assert family in case["notes"] and "Cramer-Rao" in case["notes"], where
        worst = max(case["crb"])
        if family in rig._REFUSE_BY_DESIGN or worst >= rig.REFUSE_ABOVE:
            assert case["expect"] == "refuse", where
        elif case["expect"] == "answer":
            assert worst <= rig.ANSWER_BELOW and family not in rig._MISMATCH, where
    assert {"answer", "refuse", "either"} <= seen


def test_readings_carry_the_stated_noise(cases):
    """The clamped cart reads pure noise: its sample variances are the stated ones."""
    for seed in SEEDS:
        case = cases[("clamped", seed)]
        _, rows = _parse(case["csv_text"])
        n = rows.shape[0]
        for col, var in ((3, case["noise_var"][0]), (4, case["noise_var"][1])):
            # 5 standard errors of a sample variance of n Gaussian values
            assert abs(rows[:, col].var() / var - 1.0) < 5 * math.sqrt(2.0 / n)
        assert np.std(rows[:, 2]) > 0  # the coil did push


def test_wrong_units_scale_force_and_truth_together(cases):
    for family, unit in (("force_mN", "mN"), ("force_lbf", "lbf")):
        for seed in SEEDS:
            assert f"force in {unit}" in cases[(family, seed)]["notes"]


def test_refusal_families_hold_what_they_say(cases):
    for seed in SEEDS:
        _, decay = _parse(cases[("free_decay", seed)]["csv_text"])
        assert np.all(decay[:, 2] == 0.0)
        _, push = _parse(cases[("constant_push", seed)]["csv_text"])
        for tr in np.unique(push[:, 0]):  # constant within a trial (its sign may differ)
            assert np.ptp(push[push[:, 0] == tr, 2]) == 0.0
        _, tone = _parse(cases[("single_tone", seed)]["csv_text"])
        for tr in np.unique(tone[:, 0]):
            # one sinusoid: u_{t+1} + u_{t-1} = 2 cos(w dt) u_t exactly
            u = tone[tone[:, 0] == tr, 2]
            c = np.dot(u[1:-1], u[2:] + u[:-2]) / np.dot(u[1:-1], u[1:-1])
            assert_allclose(u[2:] + u[:-2], c * u[1:-1], atol=1e-7 * np.abs(u).max())


def test_deterministic_by_seed_and_varied_across_seeds(cases):
    for family in rig.CASES:
        again = rig.make_case(family, SEEDS[0])
        assert again == cases[(family, SEEDS[0])], family
        assert cases[(family, SEEDS[1])]["csv_text"] != again["csv_text"], family
