"""The object-dynamics experiment (Fig. 2.5) in quick mode writes its JSON and PNGs."""

from __future__ import annotations

import json

import numpy as np

from mirrorsim import experiments


def test_quick_run_writes_json_and_png(tmp_path):
    result = experiments.run("object-dynamics", seed=0, out=tmp_path, quick=True)
    data = json.loads((tmp_path / "object-dynamics.json").read_text())
    assert data["name"] == "object-dynamics" and data["thesis"] == "Fig. 2.5"
    assert len(result.plots) == 2
    for p in result.plots:
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    curves = data["figures"]["curves"]
    assert set(curves) == {"0.1", "0.3", "0.5"}
    true = np.array(data["figures"]["true"])
    for var, c in curves.items():
        final = np.array([c["M"][-1], c["B"][-1], c["K"][-1]])
        # Learned from a random start within three 2-s trials: within 10 % at variance 0.1,
        # 25 % at the noisier levels (B is the least determined of the three).
        np.testing.assert_allclose(final, true, rtol=0.1 if var == "0.1" else 0.25, err_msg=var)
        assert c["mse"][-1] < c["mse"][0]
    assert all(c["met"] is not None for c in data["comparisons"] if c["goal"])
