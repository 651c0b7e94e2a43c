"""Reach-stop-retreat sequences (3.5.2, Fig. 3.9): the scoring of recognised segments, and
the observer finding the hold, which needs particles on ``stop``."""

from __future__ import annotations

import numpy as np
import pytest

from mirrorsim.experiments.sequences import moved_frame, score
from mirrorsim.sim.demonstrator import sequence
from mirrorsim.sim.tabletop import simple_scene
from mirrorsim.understand.filter import FilterConfig, recognize
from mirrorsim.understand.repertoire import build_repertoire


def _recording(seed: int, label: str = "cup-A/approach-from-left"):
    rng = np.random.default_rng(seed)
    scene = simple_scene(rng)
    rec = sequence(scene, label, rng)
    return rec, build_repertoire(scene.to_dict())


def _posterior_of(rep, labels, p=0.9):
    """A posterior that puts ``p`` on the given model of each frame."""
    post = np.full((len(labels), rep.n_models), (1 - p) / (rep.n_models - 1))
    post[np.arange(len(labels)), [rep.index(lab) for lab in labels]] = p
    return post


def test_score_of_the_true_labels_is_in_order_with_the_hold_as_latency():
    rec, rep = _recording(0)
    row = score(rec, rep, _posterior_of(rep, rec.labels), threshold=0.7, hold=5)
    assert row["ok"] and row["exact"] and row["reach_down"]
    assert [lab for lab, _t in row["found"]] == ["cup-A", "stop", "down"]
    assert row["err_stop"] == pytest.approx(0.0) and row["err_down"] == pytest.approx(0.0)
    dt = rec.t[1] - rec.t[0]
    assert row["rt_stop"] == pytest.approx(4 * dt) and row["rt_down"] == pytest.approx(4 * dt)
    assert row["frame_acc"] == 1.0
    # the minimum-jerk retreat starts slowly: 8 mm only after a few frames
    assert 2 * dt <= row["down_evidence"] <= 0.3


def test_score_pools_the_approaches_of_a_cup_and_reads_order_strictly():
    rec, rep = _recording(1, "cup-B/approach-straight")
    labels = list(rec.labels)
    f_stop = labels.index("stop")
    # the side changes half way through the reach: still one segment, the target's
    for f in range(f_stop // 2, f_stop):
        labels[f] = "cup-B/approach-from-right"
    row = score(rec, rep, _posterior_of(rep, labels), threshold=0.7, hold=5)
    assert row["ok"] and not row["exact"]
    # a still hand at the start read as stop: out of order, but stop and down still timed
    labels[:8] = ["stop"] * 8
    row = score(rec, rep, _posterior_of(rep, labels), threshold=0.7, hold=5)
    assert not row["ok"] and [lab for lab, _t in row["found"]][0] == "stop"
    assert row["err_stop"] == pytest.approx(0.0)
    # the hold missed: reach then retreat, without stop
    labels = ["cup-B/approach-straight" if lab == "stop" else lab for lab in rec.labels]
    row = score(rec, rep, _posterior_of(rep, labels), threshold=0.7, hold=5)
    assert not row["ok"] and row["reach_down"] and not row["stop_found"]
    assert np.isnan(row["rt_stop"])


def test_moved_frame():
    x = np.zeros((10, 2))
    x[6:, 0] = 0.01
    assert moved_frame(x, 3, 0.008) == 6
    assert moved_frame(x, 3, 0.05) == 9


def test_injection_finds_the_hold_that_plain_resampling_misses():
    """stop explains a still hand with 10x less noise than the arrived approach, so it
    wins once it has particles; without injection it has none after the reach."""
    found = {"kl": 0, "none": 0}
    ordered = 0
    for k in range(6):
        rec, rep = _recording(100 + k)
        for mode in found:
            res = recognize(
                rep, rec.z, rec.t, FilterConfig(switching=mode), rng=np.random.default_rng(k)
            )
            row = score(rec, rep, res.posterior, threshold=0.7, hold=5)
            found[mode] += row["stop_found"]
            ordered += mode == "kl" and row["ok"]
    assert found["kl"] >= 5, found
    assert ordered >= 4, ordered
    assert found["none"] <= 1, found
