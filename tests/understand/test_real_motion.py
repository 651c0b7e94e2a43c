"""Recorded people (issue 9): the CLI on version-2 repertoires, calibration, kinect-card."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.understand import learned as L
from mirrorsim.understand.calibration import expected_calibration_error, reliability

ECE_ATOL = 0.03


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "mirrorsim.cli", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "300"},
    )


def _write_demos(path, rng, n=6):
    lines = ["trial,label,t,x,y"]
    k = 0
    for lab, goal in (("cup/reach", (0.3, 0.4)), ("pen/reach", (-0.3, 0.4))):
        for _ in range(n):
            T = int(rng.integers(24, 34))
            s = np.linspace(0, 1, T)
            b = 10 * s**3 - 15 * s**4 + 6 * s**5
            g = np.asarray(goal) + 0.01 * rng.standard_normal(2)
            z = b[:, None] * g + 0.003 * rng.standard_normal((T, 2))
            t = np.cumsum(np.r_[0.0, rng.uniform(0.03, 0.06, T - 1)])  # uneven steps
            for j in range(T):
                lines.append(f"{k},{lab},{t[j]:.4f},{z[j, 0]:.5f},{z[j, 1]:.5f}")
            k += 1
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_learns_version_2_and_recognises_with_unseen_frames(tmp_path):
    rng = np.random.default_rng(4)
    demos = _write_demos(tmp_path / "DEMOS.csv", rng)
    rep = tmp_path / "REPERTOIRE.json"
    proc = _cli("repertoire", "learn", "--demos", str(demos), "--out", str(rep))
    assert proc.returncode == 0, proc.stderr
    assert json.loads(rep.read_text())["version"] == 2
    assert "held-out" in proc.stdout
    # a pen reach, some frames not seen (empty cells and nan), uneven time steps
    T = 30
    s = np.linspace(0, 1, T)
    z = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * np.array([-0.3, 0.4])
    t = np.cumsum(np.r_[0.0, rng.uniform(0.03, 0.06, T - 1)])
    rows = ["t,x,y"]
    for j in range(T):
        cell = (
            ("", "")
            if j in (5, 6)
            else ("nan", "nan")
            if j == 20
            else tuple(f"{v:.5f}" for v in z[j])
        )
        rows.append(f"{t[j]:.4f},{cell[0]},{cell[1]}")
    obs = tmp_path / "OBS.csv"
    obs.write_text("\n".join(rows) + "\n")
    out = tmp_path / "RESULT.json"
    proc = _cli(
        "recognize", "--repertoire", str(rep), "--observations", str(obs), "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert {"labels", "t", "posterior", "decision", "segments", "goal"} <= set(doc)
    assert len(doc["posterior"]) == T and doc["decision"]["label"] == "pen/reach"
    assert doc["goal"]["decision"]["label"] == "pen"
    # the version-1 learner still writes version 1, which still loads and recognises
    rep1 = tmp_path / "R1.json"
    proc = _cli(
        "repertoire", "learn", "--demos", str(demos), "--out", str(rep1), "--kinds", "attractor"
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(rep1.read_text())["version"] == 1
    proc = _cli("recognize", "--repertoire", str(rep1), "--observations", str(obs))
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--kinds", "spline"], "--kinds"),
        (["--kinds", "attractor,primitive"], "--kinds"),
    ],
)
def test_cli_bad_kinds_exit_2(tmp_path, args, needle):
    demos = _write_demos(tmp_path / "DEMOS.csv", np.random.default_rng(0), n=2)
    out = tmp_path / "R.json"
    proc = _cli("repertoire", "learn", "--demos", str(demos), "--out", str(out), *args)
    assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def test_observations_with_no_seen_frame_exit_2(tmp_path):
    demos = _write_demos(tmp_path / "DEMOS.csv", np.random.default_rng(0), n=2)
    rep = tmp_path / "R.json"
    assert (
        _cli(
            "repertoire", "learn", "--demos", str(demos), "--out", str(rep), "--kinds", "attractor"
        ).returncode
        == 0
    )
    obs = tmp_path / "OBS.csv"
    obs.write_text("t,x,y\n0,,\n0.04,nan,nan\n")
    proc = _cli("recognize", "--repertoire", str(rep), "--observations", str(obs))
    assert proc.returncode == 2 and "OBS.csv" in proc.stderr and "no frame" in proc.stderr


def test_ece_of_known_cases():
    # always sure, right half the time: ECE 0.5
    p = np.tile([1.0, 0.0], (10, 1))
    y = np.array([0, 1] * 5)
    assert_allclose(expected_calibration_error(p, y), 0.5)
    # calibrated by construction: confidence c, right with probability c
    rng = np.random.default_rng(0)
    c = rng.uniform(0.5, 1.0, 20000)
    right = rng.random(20000) < c
    probs = np.stack([c, 1 - c], 1)
    y = np.where(right, 0, 1)
    r = reliability(probs, y)
    assert r.ece < ECE_ATOL
    assert r.count.sum() == 20000 and math.isclose(r.accuracy_total, right.mean())
    with pytest.raises(ValueError):
        reliability(np.ones((3, 2)) / 2, np.zeros(2, int))


@pytest.mark.slow
def test_kinect_card_validation_split(shared_data):
    """Learned on trials 1-544, the label of 545-604 at the end and at half of each one."""
    from mirrorsim.understand.filter import FilterConfig, recognize

    demos = L.read_demos(shared_data / "kinect-card" / "actor_a.csv")
    train = demos.trial <= 544
    sub = L.Demonstrations(
        demos.trial[train], demos.label[train], demos.t[train], demos.z[train], demos.lines[train]
    )
    rep = L.to_repertoire(L.learn_repertoire(sub, L.LearnConfig(kinds=L.PHASE_KINDS)))
    end, half, n = 0, 0, 0
    for label, trial, rows in demos.segments():
        if trial <= 544:
            continue
        res = recognize(
            rep, demos.z[rows], demos.t[rows], FilterConfig(), rng=np.random.default_rng(trial)
        )
        T = len(res.t)
        end += rep.labels[int(np.argmax(res.posterior[-1]))] == label
        half += rep.labels[int(np.argmax(res.posterior[math.ceil(T / 2) - 1]))] == label
        n += 1
    assert n == 60
    assert end / n >= 0.95 and half / n >= 0.9


def test_too_few_particles_for_a_version_2_repertoire_exit_2(tmp_path):
    demos = _write_demos(tmp_path / "DEMOS.csv", np.random.default_rng(1), n=4)
    rep = tmp_path / "R.json"
    assert _cli("repertoire", "learn", "--demos", str(demos), "--out", str(rep)).returncode == 0
    obs = tmp_path / "OBS.csv"
    obs.write_text("t,x,y\n0,0,0\n0.05,0.01,0.01\n")
    proc = _cli(
        "recognize", "--repertoire", str(rep), "--observations", str(obs), "--particles", "1"
    )
    assert proc.returncode == 2 and "--particles" in proc.stderr and "Traceback" not in proc.stderr
