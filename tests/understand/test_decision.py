"""The decision rule of 3.4.1, threshold curves (Fig. 3.2, 3.8) and segmentation (3.5.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.understand.decision import (
    decide,
    held_above,
    response_time,
    segment,
    threshold_sensitivity,
)

DT = 0.04
LABELS = ("a", "b", "c")


def ramp(T, winner, start, M=3):
    """A posterior that is uniform, then jumps to 0.9 on ``winner`` from frame ``start``."""
    p = np.full((T, M), 1.0 / M)
    p[start:] = 0.05
    p[start:, winner] = 0.9
    return p


def test_decision_waits_for_the_hold():
    p = ramp(30, 1, 10)
    t = DT * np.arange(30)
    d = decide(p, t, LABELS, threshold=0.7, hold=5)
    assert (d.label, d.index, d.frame) == ("b", 1, 14)
    assert d.t == pytest.approx(14 * DT)
    assert decide(p, t, LABELS, threshold=0.95) is None
    assert response_time(p, t, 1) == pytest.approx(14 * DT)
    assert math.isnan(response_time(p, t, 0))


def test_a_dip_restarts_the_hold():
    p = ramp(30, 0, 5)
    p[8] = [0.6, 0.2, 0.2]
    d = decide(p, DT * np.arange(30), LABELS, hold=5)
    assert d.frame == 13


@settings(max_examples=80, deadline=None)
@given(
    bits=st.lists(st.lists(st.booleans(), min_size=2, max_size=2), min_size=1, max_size=40),
    hold=st.integers(1, 6),
)
def test_held_above_matches_brute_force(bits, hold):
    a = np.array(bits, dtype=float)
    h = held_above(a, 0.5, hold)
    for f in range(a.shape[0]):
        for m in range(a.shape[1]):
            expect = f + 1 >= hold and bool(np.all(a[f - hold + 1 : f + 1, m] > 0.5))
            assert h[f, m] == expect


def test_threshold_sensitivity():
    t = DT * np.arange(40)
    good = ramp(40, 0, 10)
    wrong = ramp(40, 2, 12)
    weak = np.full((40, 3), 1 / 3)
    weak[20:] = [0.75, 0.125, 0.125]
    curve = threshold_sensitivity(
        [good, wrong, weak], [t, t, t], [0, 0, 0], thresholds=[0.7, 0.8, 0.95]
    )
    assert_allclose(curve.accuracy, [2 / 3, 1 / 3, 0.0])
    assert_allclose(curve.wrong, [1 / 3, 1 / 3, 0.0])
    assert_allclose(curve.decided, [1.0, 2 / 3, 0.0])
    assert curve.mean_response_time[0] == pytest.approx((14 * DT + 24 * DT) / 2)
    assert math.isnan(curve.mean_response_time[2])


def test_reach_stop_retreat_segments_in_order():
    T = 75
    p = np.full((T, 3), 0.1)
    p[:, 0] = 0.8  # reach
    p[30:, 0], p[30:, 1] = 0.1, 0.8  # stop
    p[55:, 1], p[55:, 2] = 0.1, 0.8  # retreat
    p[40:42] = [0.4, 0.3, 0.3]  # a short unsure stretch does not split "stop"
    t = DT * np.arange(T)
    segs = segment(p, t, ("reach", "stop", "retreat"), threshold=0.5, hold=5)
    assert [s.label for s in segs] == ["reach", "stop", "retreat"]
    assert [s.start_frame for s in segs] == [0, 30, 55]
    assert [s.end_frame for s in segs] == [29, 54, 74]
    assert segs[1].start_t == pytest.approx(30 * DT) and segs[2].end_t == pytest.approx(74 * DT)


def test_short_blips_make_no_segment():
    p = np.full((20, 2), 0.5)
    p[5:8] = [0.9, 0.1]
    assert segment(p, DT * np.arange(20), ("x", "y"), threshold=0.6, hold=5) == []


def test_bad_arguments():
    p = ramp(10, 0, 2)
    with pytest.raises(ValueError, match="threshold"):
        decide(p, DT * np.arange(10), LABELS, threshold=1.2)
    with pytest.raises(ValueError, match="hold"):
        decide(p, DT * np.arange(10), LABELS, hold=0)
    with pytest.raises(ValueError, match=r"\(T, M\)"):
        decide(p, DT * np.arange(9), LABELS)


def test_pool_sums_the_models_of_a_group():
    from mirrorsim.understand.decision import pool

    labels = ("A/left", "A/right", "B/left", "stop")
    rng = np.random.default_rng(0)
    p = rng.dirichlet(np.ones(4), size=7)
    names, pooled = pool(p, labels, lambda s: s.split("/")[0])
    assert names == ("A", "B", "stop")
    assert_allclose(pooled[:, 0], p[:, 0] + p[:, 1])
    assert_allclose(pooled[:, 1:], p[:, 2:])
    assert_allclose(pooled.sum(axis=1), 1.0)
    # pooling then segmenting: a switch of side is no new segment
    q = np.zeros((20, 4))
    q[:10, 0], q[10:15, 1], q[15:, 3] = 1.0, 1.0, 1.0
    names, pooled = pool(q, labels, lambda s: s.split("/")[0])
    segs = segment(pooled, DT * np.arange(20), names, threshold=0.7, hold=5)
    assert [(s.label, s.start_frame) for s in segs] == [("A", 0), ("stop", 15)]
    with pytest.raises(ValueError, match="labels"):
        pool(p, labels[:3], str)
