"""The two arm experiments run in quick mode and report what the contract asks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mirrorsim import experiments


@pytest.mark.parametrize("name", ["arm-kinematics", "arm-inverse"])
def test_quick_run_writes_figures_and_comparisons(name, tmp_path):
    result = experiments.run(name, seed=1, out=tmp_path, quick=True)
    data = json.loads((tmp_path / f"{name}.json").read_text())
    assert data["name"] == name and data["quick"] is True
    assert data["comparisons"] and all("ours" in c for c in data["comparisons"])
    for plot in result.plots:
        assert plot.exists() and plot.read_bytes()[:4] == b"\x89PNG"
    if name == "arm-kinematics":
        rms = np.array(data["figures"]["rms_per_iteration"])
        assert rms[0] > 25.0 and rms[-1] < 0.1 and np.all(np.diff(rms) <= 0)
        assert data["figures"]["link_lengths_cm"] == [30.0, 25.0, 15.0]
    else:
        err = np.array(data["figures"]["true_error_per_iteration"])
        assert err.shape == (13,) and err[-1] < 0.1 and err[-1] < err[0] / 100
        limits = next(c for c in data["comparisons"] if c["quantity"].startswith("joint limits"))
        assert limits["met"] is True
