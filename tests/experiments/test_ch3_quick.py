"""The chapter-3 experiments in quick mode: each writes its JSON and PNG plots with the
thesis's numbers beside ours; recognition finds the target of simple recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mirrorsim import experiments

CH3 = ("recognition", "context", "switching", "sequences", "scale")


@pytest.mark.parametrize("name", CH3)
def test_quick_experiment_writes_json_and_png(tmp_path, name):
    assert name in experiments.available()
    mod = experiments.load(name)
    assert mod.CHAPTER == 3 and mod.NAME == name
    result = experiments.run(name, seed=0, out=tmp_path, quick=True)
    data = json.loads((tmp_path / f"{name}.json").read_text())
    assert data["name"] == name and data["quick"] is True
    assert data["comparisons"], "every experiment compares with the thesis or a goal"
    for c in data["comparisons"]:
        assert c["ours"] is not None, c["quantity"]
    assert result.plots
    for p in result.plots:
        assert p.exists() and p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG"
    if name == "context":  # the priors order the step-0 posterior of the true model
        stats = result.figures["stats"]
        assert stats["affordance"]["p_true_step0"] > stats["no prior"]["p_true_step0"]
        assert stats["goal preference"]["p_true_step0"] > stats["no prior"]["p_true_step0"]
        assert stats["wrong prior"]["p_true_step0"] < stats["no prior"]["p_true_step0"]


def test_recognition_picks_the_target_of_simple_recordings():
    from mirrorsim.sim.demonstrator import make_recording
    from mirrorsim.understand.evaluation import run_filter, target_decision
    from mirrorsim.understand.repertoire import build_repertoire

    rng = np.random.default_rng(11)
    hits = 0
    n = 8
    for k in range(n):
        rec = make_recording("simple", rng)
        rep = build_repertoire(rec.scene.to_dict())
        tr = target_decision(run_filter(rep, rec, 500, np.random.default_rng(k)), rep, rec.label)
        hits += tr.decision == tr.true_target
    assert hits >= 6, f"target recognised in {hits}/{n} simple recordings"
