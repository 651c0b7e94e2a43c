"""Contract and oracle tests of the independent generators in benchmarks/generators.

The learner is not run here: these check that a generator writes TRIALS.csv as documented
(docs/trajectory.md), with objects and recordings in the ranges of issue 10, deterministically
by seed, and that msd_lab's physics and Cramer-Rao bound are right on cases with exact answers.
"""

from __future__ import annotations

import ast
import csv
import importlib.util
import io
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
GENERATORS = sorted(
    p.stem for p in (ROOT / "benchmarks" / "generators").glob("*.py") if p.stem != "__init__"
)
PHYSICS_RTOL = 1e-7
"""Tolerance of the simulator against scipy's integrator (relative to the motion's size)."""
T_RTOL = 0.01
"""The documented tolerance on the time step."""

# Issue 10's ranges, written here again (not imported) so that the test checks the module.
RANGES = {"M": (0.1, 10.0), "B": (0.05, 10.0), "K": (0.5, 100.0)}
MUST_REFUSE = {"motionless", "single_sine", "too_few"}
"""Families that determine nothing, where a generator has them."""


def _force_unit_n(family: str, case: dict) -> float:
    """The CSV's force unit in N: the case's ``force_unit_N``, else read from the name."""
    if "force_unit_N" in case:
        return case["force_unit_N"]
    names = {"mN": 1e-3, "kN": 1e3, "lbf": 4.4482216152605}
    return next((v for k, v in names.items() if k in family), 1.0)


def _load(name: str):
    path = ROOT / "benchmarks" / "generators" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_generator_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module", params=GENERATORS)
def generator(request):
    return _load(request.param)


@pytest.fixture(scope="module")
def first_cases(generator):
    return {family: generator.make_case(family, 0) for family in generator.CASES}


def _trials(csv_text: str) -> tuple[list[str], dict[int, np.ndarray]]:
    reader = csv.reader(io.StringIO(csv_text))
    header = next(reader)
    rows: dict[int, list[list[float]]] = {}
    for line, row in enumerate(reader, start=2):
        assert len(row) == 5, f"line {line}: {len(row)} fields"
        values = [float(v) for v in row]
        assert np.all(np.isfinite(values)), f"line {line}: {row}"
        assert values[0] == int(values[0]), f"line {line}: trial {row[0]}"
        rows.setdefault(int(values[0]), []).append(values[1:])
    return header, {k: np.array(v) for k, v in rows.items()}


def test_generator_imports_only_numpy_scipy_and_the_standard_library(generator):
    tree = ast.parse(Path(generator.__file__).read_text())
    allowed = set(sys.stdlib_module_names) | {"numpy", "scipy", "__future__"}
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [node.module or ""] if node.level == 0 else ["(relative)"]
        for name in names:
            assert name.split(".")[0] in allowed, f"{generator.__file__}:{node.lineno}: {name}"


def test_csv_as_documented(generator, first_cases):
    for family, case in first_cases.items():
        header, trials = _trials(case["csv_text"])
        assert header == ["trial", "t", "u", "y", "ydot"], family
        assert 1 <= len(trials) <= 30, family
        # n_trials and n_steps are msd_lab's extras, not the shared API
        assert len(trials) == case.get("n_trials", len(trials)), family
        n_rows = sum(len(v) for v in trials.values())
        assert n_rows == case.get("n_steps", n_rows), family
        for number, values in trials.items():
            t = values[:, 0]
            assert_allclose(np.diff(t), case["dt"], rtol=T_RTOL, err_msg=f"{family} {number}")
            if case["expect"] != "refuse":
                assert 100 <= len(t) <= 5000, (family, number, len(t))


def test_truth_and_recording_in_the_ranges(generator, first_cases):
    for family, case in first_cases.items():
        truth = case["truth"]
        for name, (lo, hi) in RANGES.items():
            value = truth[name] * _force_unit_n(family, case)
            assert lo <= value <= hi, (family, name, value)
        assert 1 / 500 <= case["dt"] <= 1 / 50, family
        var = case["noise_var"]
        assert len(var) == 2
        in_range = all(0.01 <= v <= 1.0 for v in var)
        assert in_range or (case["expect"] == "refuse" and var == [0, 0]), (family, var)
        assert case["expect"] in {"answer", "refuse", "either"}, family
        if family in MUST_REFUSE:
            assert case["expect"] == "refuse", family
        assert isinstance(case["notes"], str) and case["notes"]


def test_deterministic_by_seed_and_varied_across_seeds(generator):
    for family in {generator.CASES[0], generator.CASES[-1]}:
        a, b = generator.make_case(family, 3), generator.make_case(family, 3)
        assert a == b, family
        assert generator.make_case(family, 4)["csv_text"] != a["csv_text"], family
    with pytest.raises(ValueError, match="unknown family"):
        generator.make_case("no such family", 0)


def test_held_force_against_scipy():
    lab = _load("msd_lab")
    theta = np.log([0.7, 0.4, 12.0])
    dt, n = 0.01, 60
    u = np.sin(np.arange(n) * 0.3) + 0.5
    trial = lab._Trial(lab._held(u, u[0], 1), np.array([0.2, -1.0]), u)
    got = lab._observe(theta, trial, dt, 1, False, lab._Sensors())
    m, b, k = np.exp(theta)
    state, want = np.array([0.2, -1.0]), []
    for step in range(n + 1):  # from t = -dt; the force before 0 is u[0]
        force = u[max(step - 1, 0)]
        if step:
            want.append(state)
        sol = solve_ivp(
            lambda _, s, f=force: [s[1], (f - b * s[1] - k * s[0]) / m],
            (0, dt),
            state,
            rtol=1e-11,
            atol=1e-13,
        )
        state = sol.y[:, -1]
    want = np.array(want)
    assert_allclose(got, want, atol=PHYSICS_RTOL * np.abs(want).max())


def test_single_sine_stays_on_its_steady_state():
    lab = _load("msd_lab")
    m, b, k, w, dt, n = 1.3, 0.2, 9.0, 2 * np.pi * 0.8, 0.005, 400
    force, u = lab._continuous(lambda t: np.cos(w * t), n, dt, lab.N_SUB)
    h = 1 / (k - m * w**2 + 1j * b * w)
    z = np.exp(-1j * w * dt)
    trial = lab._Trial(force, np.array([(h * z).real, (1j * w * h * z).real]), u)
    got = lab._observe(np.log([m, b, k]), trial, dt, lab.N_SUB, True, lab._Sensors())
    t = np.arange(n) * dt
    want = np.column_stack([(h * np.exp(1j * w * t)).real, (1j * w * h * np.exp(1j * w * t)).real])
    # first-order hold of a cosine on 8 pieces a sample: error ~ (w dt / 8)^2
    assert_allclose(got, want, atol=1e-5 * np.abs(want).max())


@pytest.mark.slow
def test_cramer_rao_bound_against_monte_carlo():
    from scipy.optimize import least_squares

    lab = _load("msd_lab")
    rng = np.random.default_rng(5)
    theta, dt, n, noise = np.log([0.8, 0.3, 5.0]), 0.01, 600, [0.3, 0.5]
    u = lab._multisine(rng, 0.2, 2.0)(np.arange(n) * dt) * 3
    trial = lab._Trial(lab._held(u, u[0], 1), np.array([0.5, -0.2]), u)
    sensors = lab._Sensors()
    clean = lab._observe(theta, trial, dt, 1, False, sensors)
    bound = lab._crb(theta, [trial], dt, 1, False, sensors, noise)
    weight = 1 / np.sqrt(noise)
    estimates = []
    for _ in range(40):
        y = clean + rng.normal(size=clean.shape) * np.sqrt(noise)

        def residual(p, y=y):
            fit = lab._observe(p[:3], lab._Trial(trial.force, p[3:], u), dt, 1, False, sensors)
            return ((fit - y) * weight).ravel()

        estimates.append(least_squares(residual, np.r_[theta + 0.05, 0, 0]).x[:3])
    spread = np.std(estimates, axis=0, ddof=1)
    # 40 draws: the sample std is within about +-25 % of the true one (2 sigma)
    assert_allclose(spread, bound, rtol=0.25)


def test_scorer_verdicts():
    path = ROOT / "benchmarks" / "msd_independent.py"
    spec = importlib.util.spec_from_file_location("_msd_independent", path)
    scorer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(scorer)
    case = {"truth": {"M": 1.0, "B": 2.0, "K": 8.0}, "expect": "answer"}

    def params(m, b, k, std):
        return {"M": m, "B": b, "K": k, "M_std": std, "B_std": std, "K_std": std}

    # off by more than max(3 std, 20 %) is wrong: 25 % at std 0.01, 3.5 std at std 0.1
    assert scorer.score(case, 0, params(1.25, 2.0, 8.0, 0.01))["outcome"] == "wrong"
    assert scorer.score(case, 0, params(1.35, 2.0, 8.0, 0.1))["outcome"] == "wrong"
    assert scorer.score(case, 0, params(1.15, 2.0, 8.0, 0.01))["outcome"] == "right"
    assert scorer.score(case, 0, params(1.0, 2.0, -8.0, 0.01))["outcome"] == "wrong"
    # 50 % off but within 3 reported std -> not wrong (the answer said how unsure it was)
    right = scorer.score(case, 0, params(1.5, 2.0, 8.0, 0.2))
    assert right["outcome"] == "right"
    assert_allclose([right["z"]["M"], right["rel_err"]["M"]], [2.5, 0.5])
    assert scorer.score(case, 3, None)["outcome"] == "refused needlessly"
    assert scorer.score({**case, "expect": "refuse"}, 2, None)["outcome"] == "refused right"
    assert scorer.score({**case, "expect": "either"}, 3, None)["outcome"] == "refused (either)"
    assert scorer.score(case, 1, None)["outcome"] == "crash"
    assert scorer.score(case, None, None)["outcome"] == "timeout"
