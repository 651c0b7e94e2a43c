"""The chapter-4 experiments of issue #5 in quick mode (understanding, describing, gre3d3):
JSON and PNG written, the thesis's numbers beside ours, results in a sane range; the
independent listener of the describing experiment."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mirrorsim import experiments


def _check(tmp_path, name):
    assert name in experiments.available()
    mod = experiments.load(name)
    assert mod.CHAPTER == 4 and mod.NAME == name
    result = experiments.run(name, seed=0, out=tmp_path, quick=True)
    data = json.loads((tmp_path / f"{name}.json").read_text())
    assert data["name"] == name and data["quick"] is True
    assert data["comparisons"]
    for c in data["comparisons"]:
        assert c["ours"] is not None, c["quantity"]
    assert result.plots
    for p in result.plots:
        assert p.exists() and p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG"
    return result


def test_understanding_quick(tmp_path):
    res = _check(tmp_path, "understanding")
    rows = {(r["split"], r["subset"], r["pointing"]): r for r in res.figures["rows"]}
    # far better than chance (1 / 3-5 objects), and pointing helps
    assert rows[("new", "all", False)]["accuracy"] > 0.6
    assert rows[("new", "all", True)]["accuracy"] >= rows[("new", "all", False)]["accuracy"]
    assert any(c.thesis == 79.2 for c in res.comparisons)


def test_describing_quick(tmp_path):
    res = _check(tmp_path, "describing")
    assert res.figures["ours_resolved"] > 60
    assert any(c.thesis == 80.5 for c in res.comparisons)


def test_gre3d3_quick(tmp_path, shared_data):
    if not (shared_data / "gre3d3" / "descriptions.xml").is_file():
        pytest.skip("GRE3D3 not in ../shared/data")
    res = _check(tmp_path, "gre3d3")
    for r in res.figures["results"].values():
        for k in ("describer", "content selection", "selected"):
            assert 0.0 <= r[k]["dice"] <= 1.0 and 0.0 <= r[k]["exact"] <= 100.0
            assert set(r[k]["per_attribute"]) >= {"tg_col", "tg_type", "tg_size", "rel"}
        assert r["understanding"] > 100 / 3  # better than a guess among three objects
        # the learned content selection (first choice, before the lexicon's words) beats
        # the Incremental Algorithm's 0.69 on held-out participants
        assert r["selected"]["dice"] > 0.72
        assert r["content selection"]["per_attribute"]["tg_type"] > 80


def test_disambiguation_quick_with_perceived_variant(tmp_path):
    res = _check(tmp_path, "disambiguation")
    perceived = res.figures["perceived"]
    assert perceived["n_scenes"] > 0
    m = perceived["mean_questions"]
    # the optimal tree is optimal (the bound log2 N can be beaten only by leaving
    # indistinguishable objects together, so it is not asserted)
    assert m["optimal"] <= m["thesis"] + 1e-9 and m["optimal"] <= m["information"] + 1e-9


def test_listener_is_exact_without_noise():
    from mirrorsim.language.listener import listener, singles_out
    from mirrorsim.language.scene import COLOURS, Scene, SceneObject

    objs = (
        SceneObject("circle", "red", "small", np.array([100.0, 200.0]), 20.0, 0.0, COLOURS["red"]),
        SceneObject("circle", "red", "small", np.array([300.0, 200.0]), 20.0, 0.0, COLOURS["red"]),
        SceneObject(
            "square", "blue", "large", np.array([300.0, 400.0]), 40.0, 0.0, COLOURS["blue"]
        ),
    )
    scene = Scene(640, 480, objs)
    rng = np.random.default_rng(0)
    assert listener("the blue square", scene, rng, miss=0.0, jitter=0.0) == 2
    assert listener("the red circle above the square", scene, rng, miss=0.0, jitter=0.0) == 1
    assert listener("the circle left of the red circle", scene, rng, miss=0.0, jitter=0.0) == 0
    assert singles_out("the circle over the blue one", scene)
    assert not singles_out("the red circle", scene)
    picks = {listener("the red circle", scene, rng, miss=0.0, jitter=0.0) for _ in range(40)}
    assert picks == {0, 1}  # a guess between the two that fit
