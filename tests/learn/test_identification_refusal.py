"""An estimate the data determine worse than 20 % is refused, not answered (issue 10).

``mirrorsim learn object`` refuses with exit 3 an estimate whose M, B or K has a relative
posterior std above :data:`mirrorsim.learn.identification.POOR_REL_STD` (the fit's own
estimate of the Cramer-Rao bound, which a user does not know), naming the parameters and
their relative std, and writes nothing; ``--allow-uncertain`` writes it, flagged.
"""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from mirrorsim.cli import app
from mirrorsim.learn.identification import POOR_REL_STD, Problem, problems_of, verdict

runner = CliRunner()


def _recording(path, trials, seconds, noise, seed=0):
    """TRIALS.csv of the command line's own simulated object (M, B, K = 1, 2, 8)."""
    res = runner.invoke(
        app,
        ["learn", "simulate-object", "--out", str(path), "--trials", str(trials)]
        + ["--seconds", str(seconds), "--noise-var", str(noise), "--seed", str(seed)],
    )
    assert res.exit_code == 0, res.output
    return path


def test_verdict_refuses_uncertain_estimates_unless_allowed():
    poor = Problem("poorly-determined", "B = 2 +- 0.6 (30 %)", ("B",))
    und = Problem("undetermined", "B = 2 +- 3", ("B",))
    for p in (poor, und):
        assert verdict([p]) == (3, (p,))
        assert verdict([p], allow_uncertain=True) == (0, ())
    nonconv = Problem("not-converged", "stopped")
    assert verdict([poor, nonconv], allow_uncertain=True) == (3, (nonconv,))


def test_the_threshold_separates_poorly_determined_from_accepted():
    mbk = np.array([1.0, 2.0, 8.0])
    below = problems_of(mbk, mbk * (POOR_REL_STD * 0.99), True, 5)
    above = problems_of(mbk, mbk * np.array([0.01, POOR_REL_STD * 1.01, 0.01]), True, 5)
    assert below == ()
    assert [p.kind for p in above] == ["poorly-determined"] and above[0].parameters == ("B",)
    assert "%" in above[0].message and "2 +- 0.404" in above[0].message


def test_a_short_noisy_recording_is_refused_with_the_numbers(tmp_path):
    """One trial of 1 s (100 steps) at noise variance 0.5: M, B or K is known to no better
    than 20 %."""
    path = _recording(tmp_path / "short.csv", 1, 1.0, 0.5)
    out = tmp_path / "params.json"
    args = ["learn", "object", "--data", str(path), "--dt", "0.01", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 3, res.output
    assert "refused (exit 3): the data do not determine" in res.output
    assert "relative std" in res.output and "--allow-uncertain" in res.output
    assert not out.exists()
    res = runner.invoke(app, [*args, "--allow-uncertain"])
    assert res.exit_code == 0, res.output
    params = json.loads(out.read_text())
    kinds = {p["kind"] for p in params["problems"]}
    assert kinds & {"poorly-determined", "undetermined"}
    assert params["uncertainty_threshold"] == POOR_REL_STD
    flagged = {n for p in params["problems"] for n in p["parameters"]}
    assert any(params["relative_std"][n] > POOR_REL_STD for n in flagged)


def test_a_well_determined_recording_is_still_accepted(tmp_path):
    path = _recording(tmp_path / "long.csv", 3, 5.0, 0.1)
    out = tmp_path / "params.json"
    res = runner.invoke(
        app, ["learn", "object", "--data", str(path), "--dt", "0.01", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    params = json.loads(out.read_text())
    assert max(params["relative_std"].values()) < POOR_REL_STD
    assert params["problems"] == []
