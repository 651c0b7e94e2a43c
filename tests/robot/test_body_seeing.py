"""Babbling that watches the hand (issue 12 item 2): in the body camera, which sees the arm's
whole workspace, and in the overhead one, which sees about half of it; against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from mirrorsim.robot.body import babble, learn_body
from mirrorsim.sim.table_world import TableWorld

pytest.importorskip("mujoco")


def test_babbling_sees_the_hand_or_says_it_lost_it():
    w = TableWorld(())
    q0 = w.joints()
    b = babble(w, 60, np.random.default_rng(4), seeing="camera", camera="overhead")
    assert len(b.q) + len(b.lost) == 60
    assert 10 <= len(b.q) <= 50  # the overhead camera sees part of the workspace, not all
    assert all(s.startswith("pose ") and ": " in s for s in b.lost)
    np.testing.assert_array_equal(w.joints(), q0)  # the arm is put back
    truth = np.array([w.pose_kinematic(qk) for qk in b.q])
    err = np.linalg.norm(b.x - truth, axis=1)
    assert err.mean() < 0.5 and err.max() < 1.5, (err.mean(), err.max())
    # the same draws read from the simulator: the seen poses are among them, nothing lost
    r = babble(w, 60, np.random.default_rng(4), seeing="simulator")
    assert r.lost == () and len(r.q) == 60
    lost_k = {int(s.split(":")[0].split()[1]) for s in b.lost}
    seen_k = [k for k in range(60) if k not in lost_k]
    np.testing.assert_array_equal(r.q[seen_k], b.q)


def test_the_body_camera_sees_the_hand_at_nearly_every_pose():
    w = TableWorld(())
    b = babble(w, 60, np.random.default_rng(4), seeing="camera")  # the body camera
    assert len(b.q) + len(b.lost) == 60 and len(b.lost) <= 2, b.lost
    truth = np.array([w.pose_kinematic(qk) for qk in b.q])
    err = np.linalg.norm(b.x - truth, axis=1)
    assert err.mean() < 0.4 and err.max() < 1.0, (err.mean(), err.max())
    with pytest.raises(ValueError, match="camera must be one of"):
        babble(w, 5, np.random.default_rng(0), seeing="camera", camera="side")


def test_forward_kinematics_learned_from_the_seen_hand():
    body = learn_body(TableWorld(()), np.random.default_rng(0), n_babble=500, max_iter=20)
    s = body.summary()  # watched in the body camera: the default
    assert s["seeing"] == "camera" and s["camera"] == "body" and s["lost"] == len(body.lost)
    assert s["seen"] + s["lost"] == 500 and body.memory.shape == (s["seen"], 3)
    assert s["seen"] >= 480  # the body camera sees the whole workspace
    assert sum(s["lost_why"].values()) == s["lost"]
    assert f"{s['seen']} of 500 poses" in s["vision"] and "body camera" in s["vision"]
    # over the whole workspace the learned model is within the goal of the truth
    assert body.heldout_rms < 0.5, body.heldout_rms
    assert 0 < body.n_heldout_view < body.n_heldout
    assert body.heldout_view_rms < 0.5, body.heldout_view_rms


def test_seeing_must_be_named():
    with pytest.raises(ValueError, match="seeing must be one of"):
        babble(TableWorld(()), 5, np.random.default_rng(0), seeing="eyes")
    with pytest.raises(ValueError, match="seeing must be one of"):
        learn_body(TableWorld(()), np.random.default_rng(0), seeing="")


def test_too_few_seen_poses_is_an_error_not_a_model():
    with pytest.raises(RuntimeError, match=r"saw the hand at \d+ of 60 poses"):
        learn_body(TableWorld(()), np.random.default_rng(0), n_babble=60, seeing="camera")
