"""Contract tests over the demonstrator's scenario registry, and the minimum-jerk oracle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.sim import demonstrator as D
from mirrorsim.sim import tabletop as T

#: The discrete minimum-jerk path on a 5-ms grid against the closed-form quintic, as a
#: fraction of the reach length (the rest-to-rest boundary is first order in the grid step).
QUINTIC_TOL_OF_LENGTH = 1e-2


@pytest.mark.parametrize("name", sorted(D.SCENARIOS))
def test_scenario_contract(name):
    a = D.make_recording(name, np.random.default_rng(5))
    b = D.make_recording(name, np.random.default_rng(5))
    T_ = len(a.t)
    assert a.z.shape == (T_, 2) and a.x.shape == (T_, 2) and len(a.labels) == T_
    assert np.all(np.isfinite(a.z)) and np.all(np.isfinite(a.x))
    assert np.all(np.diff(a.t) > 0) and a.t[0] == 0.0
    assert_allclose(a.z, b.z, atol=0, err_msg="a recording is determined by its seed")
    assert a.labels == b.labels
    labels = set(T.action_labels(a.scene))
    assert set(a.labels) <= labels
    noise = np.std(a.z - a.x)
    assert 0.001 < noise < 0.01, "sensor noise of a few millimetres"


@pytest.mark.parametrize("name", sorted(D.SCENARIOS))
def test_scenario_variety_across_seeds(name):
    recs = [D.make_recording(name, np.random.default_rng(s)) for s in range(6)]
    ends = {tuple(np.round(r.x[-1], 4)) for r in recs}
    assert len(ends) == 6


@pytest.mark.parametrize(
    ("name", "lo", "hi"), [("simple", 1.0, 2.2), ("complex", 1.0, 2.2), ("switching", 1.9, 2.6)]
)
def test_recording_lengths(name, lo, hi):
    rng = np.random.default_rng(1)
    lengths = [D.make_recording(name, rng).t[-1] for _ in range(20)]
    assert lo <= min(lengths) and max(lengths) <= hi
    if name == "simple":
        assert abs(np.mean(lengths) - 1.5) < 0.15, "about 1.5 s at 25 fps (thesis 3.4.1)"


def test_reach_ends_at_the_target_and_side_approaches_pass_their_side():
    scene = T.thesis_scene()
    rng = np.random.default_rng(2)
    target = scene.target("cup-B")
    c = T.obstacle_center(scene, target)
    fwd = target.position - scene.start
    for action, sign in (("approach-from-left", 1), ("approach-from-right", -1)):
        lateral = []
        for _ in range(10):
            rec = D.reach(scene, f"cup-B/{action}", rng)
            assert np.linalg.norm(rec.x[-1] - target.position) < 0.04
            # signed side of the path where it is level with the obstacle
            k = int(np.argmin(np.abs((rec.x - c) @ fwd)))
            v = rec.x[k] - c
            lateral.append(fwd[0] * v[1] - fwd[1] * v[0])
        assert np.all(np.sign(lateral) == sign)


def test_velocity_profile_is_bell_shaped_not_an_attractor():
    rec = D.reach(T.thesis_scene(), "cup-A/approach-straight", np.random.default_rng(0))
    speed = np.linalg.norm(np.diff(rec.x, axis=0), axis=1)
    k = int(np.argmax(speed))
    assert 0.3 < k / len(speed) < 0.7, "peak speed mid-way (a potential field peaks at the start)"
    assert speed[0] < 0.1 * speed[k] and speed[-1] < 0.1 * speed[k]


def test_switching_changes_label_once_and_ends_at_the_second_target():
    scene = T.thesis_scene()
    rec = D.switching(
        scene, "cup-A/approach-straight", "cup-B/approach-from-right", np.random.default_rng(0)
    )
    segs = rec.segments()
    assert [s[0] for s in segs] == ["cup-A/approach-straight", "cup-B/approach-from-right"]
    assert np.linalg.norm(rec.x[-1] - scene.target("cup-B").position) < 0.04
    assert np.all(np.linalg.norm(np.diff(rec.x, axis=0), axis=1) < 0.06), "no jump at the switch"


def test_sequence_is_reach_stop_down_in_order():
    rec = D.sequence(T.thesis_scene(), "cup-A/approach-from-left", np.random.default_rng(0))
    assert [s[0] for s in rec.segments()] == ["cup-A/approach-from-left", "stop", "down"]
    assert np.linalg.norm(rec.x[-1] - rec.scene.start) < 0.04


@settings(max_examples=20, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.1, 0.6), st.floats(0.5, 2.5))
def test_minimum_jerk_equals_the_closed_form_quintic(x1, y1, length, duration):
    end = np.array([x1, y1]) * length / max(np.hypot(x1, y1), 1e-3)
    t = np.linspace(0.0, duration, 50)
    numeric = D.minimum_jerk(np.stack([np.zeros(2), end]), [0.0, duration], t, fine_dt=0.005)
    closed = D.minimum_jerk_quintic(np.zeros(2), end, duration, t)
    assert_allclose(numeric, closed, atol=QUINTIC_TOL_OF_LENGTH * length)


def test_minimum_jerk_passes_the_via_point():
    pts = np.array([[0.0, 0.0], [-0.1, 0.2], [0.0, 0.4]])
    t = np.array([0.0, 0.7, 1.5])
    path = D.minimum_jerk(pts, t, t, fine_dt=0.01)
    assert_allclose(path, pts, atol=1e-9)


def test_writers_round_trip(tmp_path):
    from mirrorsim.io import read_csv_table

    rec = D.make_recording("sequence", np.random.default_rng(0))
    obs = read_csv_table(D.write_observations(tmp_path / "OBS.csv", rec), ["t", "x", "y"])
    assert_allclose(obs["x"], rec.z[:, 0], atol=1e-6)
    recs = D.demonstrations(T.thesis_scene(), 1, np.random.default_rng(0))
    demos = read_csv_table(
        D.write_demos(tmp_path / "DEMOS.csv", recs),
        ["trial", "label", "t", "x", "y"],
        text=["label"],
    )
    assert len(demos) == sum(len(r.t) for r in recs)
    assert set(demos["label"]) == set(T.action_labels(T.thesis_scene()))
