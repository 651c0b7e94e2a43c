"""``mirrorsim learn object`` refuses what it cannot answer (issue 10, part 2): exit 2 / 3."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from mirrorsim.cli import app
from mirrorsim.io import InputError
from mirrorsim.sim.msd import make_force

runner = CliRunner()
DT = 0.01


def _csv(path, us, ys):
    lines = ["trial,t,u,y,ydot"]
    for k, (u, y) in enumerate(zip(us, ys, strict=True)):
        uu = np.append(u, 0.0)
        for i in range(y.shape[0]):
            lines.append(f"{k},{i * DT:.4f},{uu[i]:.9g},{y[i, 0]:.9g},{y[i, 1]:.9g}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _active_csv(path, seed=5):
    """An object with negative damping (B = -0.3): an active, not passive, object."""
    rng = np.random.default_rng(seed)
    M, B, K = 1.0, -0.3, 8.0
    A = np.array([[1.0, DT], [-K / M * DT, 1.0 - B / M * DT]])
    b = np.array([0.0, DT / M])
    us, ys = [], []
    for _ in range(3):
        u = make_force("multisine", 400, DT, rng, 3.0)
        x = np.zeros((401, 2))
        for t in range(400):
            x[t + 1] = A @ x[t] + b * u[t]
        us.append(u)
        ys.append(x + 0.1 * rng.standard_normal(x.shape))
    return _csv(path, us, ys)


def test_motionless_three_samples_exit_2_saying_why(tmp_path):
    path = tmp_path / "still.csv"
    path.write_text("trial,t,u,y,ydot\n1,0.00,1,0,0\n1,0.01,1,0,0\n1,0.02,1,0,0\n")
    out = tmp_path / "params.json"
    proc = subprocess.run(
        [sys.executable, "-m", "mirrorsim.cli", "learn", "object", "--data", str(path),
         "--dt", "0.01", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "still.csv" in proc.stderr and "too few" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_nonphysical_estimate_exit_3_and_nothing_written(tmp_path):
    path = _active_csv(tmp_path / "active.csv")
    out = tmp_path / "params.json"
    res = runner.invoke(
        app, ["learn", "object", "--data", str(path), "--dt", "0.01", "--out", str(out)]
    )
    assert res.exit_code == 3, res.output
    assert "non-physical" in res.output and "B = -0.3" in res.output
    assert not out.exists()
    res = runner.invoke(
        app,
        ["learn", "object", "--data", str(path), "--dt", "0.01", "--out", str(out),
         "--allow-nonphysical"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    params = json.loads(out.read_text())
    assert params["physical"] is False
    assert params["B"] < 0
    assert [p["kind"] for p in params["problems"]] == ["nonphysical"]
    assert params["problems"][0]["parameters"] == ["B"]


def test_accepted_estimate_reports_convergence_and_innovations(tmp_path):
    rng = np.random.default_rng(7)
    from mirrorsim.sim.msd import MassSpringDamper, simulate

    plant = MassSpringDamper(1.0, 2.0, 8.0, output_noise_var=0.1)
    us, ys = [], []
    for _ in range(2):
        u = make_force("chirp", 400, DT, rng, 5.0)
        sim = simulate(plant, u, np.zeros(2), rng)
        us.append(u)
        ys.append(sim.outputs)
    path = _csv(tmp_path / "ok.csv", us, ys)
    out = tmp_path / "params.json"
    res = runner.invoke(
        app, ["learn", "object", "--data", str(path), "--dt", "0.01", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "converged after" in res.output and "Ljung-Box p" in res.output
    params = json.loads(out.read_text())
    assert params["converged"] and params["monotone"] and params["physical"]
    assert params["undetermined"] == [] and params["problems"] == []
    inn = params["innovations"]
    assert inn["n"] == 2 * 401 and 0.0 <= inn["ljung_box_p"] <= 1.0
    lo, hi = inn["nis_interval"]
    assert lo < 2.0 < hi


def test_single_sinusoid_is_not_excited_input(tmp_path):
    t = np.arange(1000) * DT
    u = 3.0 * np.sin(2 * np.pi * 0.5 * t)
    y = np.zeros((1001, 2))
    y[1:, 0] = np.sin(2 * np.pi * 0.5 * t)
    y[1:, 1] = np.cos(2 * np.pi * 0.5 * t)
    path = _csv(tmp_path / "sine.csv", [u], [y])
    res = runner.invoke(app, ["learn", "object", "--data", str(path), "--dt", "0.01"])
    assert isinstance(res.exception, InputError), res.output
    assert "single sinusoid" in str(res.exception) and "sine.csv" in str(res.exception)
