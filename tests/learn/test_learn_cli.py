"""``mirrorsim learn object`` and ``simulate-object``: round trip and bad input (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from mirrorsim.cli import app
from mirrorsim.io import InputError

runner = CliRunner()


@pytest.fixture(scope="module")
def trials_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("learn") / "trials.csv"
    res = runner.invoke(
        app,
        ["learn", "simulate-object", "--out", str(path), "--trials", "2", "--seconds", "3",
         "--noise-var", "0.05", "--seed", "3"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    return path


def test_round_trip_recovers_mbk_and_writes_json(trials_csv, tmp_path):
    out = tmp_path / "params.json"
    res = runner.invoke(
        app, ["learn", "object", "--data", str(trials_csv), "--dt", "0.01", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "M = " in res.output and "K = " in res.output
    params = json.loads(out.read_text())
    for key in ("M", "B", "K", "M_std", "B_std", "K_std", "weights", "weights_cov"):
        assert key in params
    est = np.array([params["M"], params["B"], params["K"]])
    std = np.array([params["M_std"], params["B_std"], params["K_std"]])
    assert np.all(std > 0)
    # Within 5 posterior standard deviations and 5 % of the simulated object.
    np.testing.assert_array_less(np.abs(est - [1.0, 2.0, 8.0]), 5 * std + 1e-12)
    np.testing.assert_allclose(est, [1.0, 2.0, 8.0], rtol=0.05)
    # the default model (zoh) writes M, B, K as its weights; --model euler the weights of Eq. 2.75
    assert params["model"] == "zoh" and params["weights_names"] == ["M", "B", "K"]
    np.testing.assert_allclose(params["weights"], est, rtol=1e-12)


def _write(path, rows, header="trial,t,u,y,ydot"):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


GOOD = ["1,0.00,1,0,0", "1,0.01,1,0.1,0.2", "1,0.02,0,0.1,0.1"]


@pytest.mark.parametrize(
    ("rows", "header", "line", "needle"),
    [
        (GOOD, "trial,t,u,y", 1, "missing column(s) ydot"),
        (["1,0.00,1,0,0", "1,0.01,nan,0.1,0.2"], "trial,t,u,y,ydot", 3, "finite number"),
        (
            ["1,0.00,1,0,0", "1,0.01,1,0.1,0.2", "1,0.01,1,0.1,0.2"],
            "trial,t,u,y,ydot",
            4,
            "t must increase",
        ),
        (
            ["1,0.00,1,0,0", "1,0.01,1,0.1,0.2", "2,0.00,1,0,0"],
            "trial,t,u,y,ydot",
            4,
            "single step",
        ),
        (["1,0.00,1,0,0", "1,0.05,1,0.1,0.2"], "trial,t,u,y,ydot", 3, "advance by dt"),
    ],
)
def test_bad_input_names_file_and_line(tmp_path, rows, header, line, needle):
    path = _write(tmp_path / "bad.csv", rows, header)
    res = runner.invoke(app, ["learn", "object", "--data", str(path), "--dt", "0.01"])
    assert isinstance(res.exception, InputError), res.output
    assert res.exception.line == line
    assert str(path) in str(res.exception) and needle in str(res.exception)


def test_bad_input_exits_2_from_the_command_line(tmp_path):
    path = _write(tmp_path / "bad.csv", ["1,0.00,1,0,0"])
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mirrorsim.cli",
            "learn",
            "object",
            "--data",
            str(path),
            "--dt",
            "0.01",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "bad.csv" in proc.stderr and "line 2" in proc.stderr and "single step" in proc.stderr
    assert "Traceback" not in proc.stderr
