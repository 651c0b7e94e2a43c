"""The mirror (issue 12 item 3): the partner's hand moves; the robot's own models read its goal."""

from __future__ import annotations

import numpy as np
import pytest

from mirrorsim.robot.mirror import (
    BodyFramePair,
    kinect_reach,
    kinect_takes,
    lognormal_reach,
    own_repertoire,
    partner_table,
    summarise_mirror,
)
from mirrorsim.sim.table_world import TableWorld, WorldSpec


@pytest.fixture(scope="module")
def body():
    from mirrorsim.robot.body import learn_body

    return learn_body(TableWorld(()), np.random.default_rng(0), n_babble=500, max_iter=20)


def test_partner_frame_is_the_robots_turned_half_a_turn():
    w = TableWorld(())
    base = np.asarray(w.spec.partner_base)
    assert np.allclose(w.world_to_partner(base), 0.0)
    # 30 cm in front of the partner is 30 cm towards the robot; its right is world -x
    assert np.allclose(w.partner_to_world([0.0, 0.3]), base + [0.0, -0.3])
    assert np.allclose(w.partner_to_world([0.1, 0.0]), base + [-0.1, 0.0])
    p = np.random.default_rng(1).uniform(-0.5, 0.5, (7, 2))
    assert np.allclose(w.world_to_partner(w.partner_to_world(p)), p)
    # the robot's base and the partner's are a half turn apart about the table's centre
    assert np.allclose(np.asarray(w.spec.base) + base, 2 * np.array([0.0, 0.05]))


def test_the_partners_hand_follows_the_replayed_path():
    w = TableWorld(())
    path = np.stack([np.linspace(-0.1, 0.2, 9), np.linspace(0.4, 0.0, 9)], axis=1)
    seen = w.replay_partner(path)
    assert np.allclose(seen, path, atol=1e-9)
    assert np.allclose(w.partner_hand(), path[-1])
    with pytest.raises(ValueError, match="partner path"):
        w.replay_partner(np.array([[0.0, np.nan]]))


def test_own_pairs_keep_the_hand_still_and_move_it_to_the_goal(body):
    spec = WorldSpec()
    start = np.array([0.0, 0.15])
    goal = np.array([0.1, 0.45])
    rep = own_repertoire(body, [("cup", goal)], start, spec.chain)
    assert rep.labels == ("cup/reach", "stop", "down")
    pairs = dict(rep.pairs)
    assert all(isinstance(p, BodyFramePair) for p in pairs.values())
    x = np.array([[0.0, 0.15], [0.05, 0.3], [-0.1, 0.35]])
    stop = pairs[rep.index("stop")]
    u = stop.inverse(x)
    assert u.shape == (3, 3)  # joint angles: the robot's own motor command
    assert np.abs(stop.forward(x, u, 0.04) - x).max() < 0.005  # 5 mm
    reach = pairs[rep.index("cup/reach")]
    x1 = reach.forward(x, reach.inverse(x), 0.04)
    before = np.linalg.norm(x - goal, axis=1)
    after = np.linalg.norm(x1 - goal, axis=1)
    # one 40-ms frame at most 0.6 m/s: 2.4 cm nearer (the learned model is within a few mm)
    assert np.all(after < before - 0.015) and np.all(after > before - 0.03)


def test_own_models_recognise_straight_reaches_seen_in_the_camera(body):
    """Three objects in clearly different directions from the partner's start (on a table
    with one object in front of another, both the own and the hand-written repertoire take
    the nearer one while the hand passes it: a scene's ambiguity, measured in the experiment)."""
    from mirrorsim.robot.mirror import _scene, observe_partner
    from mirrorsim.sim.demonstrator import reach
    from mirrorsim.sim.table_world import TableObject
    from mirrorsim.understand.evaluation import target_decision
    from mirrorsim.understand.filter import FilterConfig, recognize

    spec = WorldSpec()
    base = np.asarray(spec.partner_base)
    where = [(0.25, 0.45), (-0.22, 0.42), (0.0, 0.58)]
    objs = tuple(
        TableObject(f"obj{k}", "cup", "red", "small", tuple(base - np.array(p)))
        for k, p in enumerate(where)
    )
    w = TableWorld(objs, spec)
    start = np.array([0.0, 0.15])
    scene = _scene(objs, w, start)
    rep = own_repertoire(body, [(t.id, t.position) for t in scene.targets], start, spec.chain)
    rng = np.random.default_rng(5)
    decided = []
    for tgt in scene.targets:
        rec = reach(scene, f"{tgt.id}/approach-straight", rng)
        z, err, _lost = observe_partner(w, rec.x, rng, 0.004, "camera")  # seen in the image
        assert np.nanmax(err) < 0.01
        res = recognize(rep, z, rec.t, FilterConfig(n_particles=300), rng=rng)
        tr = target_decision(res, rep, f"{tgt.id}/reach")
        decided.append(tr.decision == tgt.id and tr.decision_t < rec.t[-1])
    assert all(decided)


def test_partner_table_is_in_the_partners_reach():
    spec = WorldSpec()
    objs, start = partner_table(spec, np.random.default_rng(3), 4)
    w = TableWorld(objs, spec)
    p = np.array([w.world_to_partner(np.asarray(o.xy)) for o in objs])
    r = np.linalg.norm(p, axis=1)
    assert np.all((r >= 0.3) & (r <= 0.6))
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(4)
    assert d.min() >= 0.15
    assert np.allclose(start, [0.0, 0.15])


def test_lognormal_reach_waits_then_ends_near_the_goal():
    rng = np.random.default_rng(0)
    for _ in range(5):
        t, x = lognormal_reach([0.0, 0.15], [0.2, 0.5], rng)
        assert np.allclose(x[0], [0.0, 0.15])
        assert np.linalg.norm(x[1] - x[0]) < 1e-6  # a still onset (at least 0.1 s)
        assert np.linalg.norm(x[-1] - [0.2, 0.5]) < 0.05
        assert np.allclose(np.diff(t), 0.04)


def test_kinect_reach_is_placed_from_start_to_goal():
    rec = np.array([[0.0, 0.1, 0.7], [0.05, 0.12, 0.65], [0.1, 0.2, 0.5], [0.16, 0.3, 0.45]])
    rec = np.vstack([rec, [0.20, 0.3, 0.45]])  # the hand at rest at the end
    t, x = kinect_reach(rec, [0.0, 0.15], [0.2, 0.5])
    assert np.allclose(x[0], [0.0, 0.15]) and np.allclose(x[-1], [0.2, 0.5])
    assert np.allclose(np.diff(t), 0.04) and t[-1] == pytest.approx(0.2)
    # a similarity: distances scale by one factor
    scale = np.hypot(0.2, 0.35) / abs(complex(0.3, 0.45) - complex(0.1, 0.7))
    mid = complex(np.interp(0.08, rec[:, 0], rec[:, 1]), np.interp(0.08, rec[:, 0], rec[:, 2]))
    assert np.linalg.norm(x[2] - x[0]) == pytest.approx(scale * abs(mid - complex(0.1, 0.7)))


def test_kinect_takes_says_why_when_absent(tmp_path):
    paths, why = kinect_takes(tmp_path)
    assert paths == [] and "actor_a.csv" in why


def test_summary_differences_and_goal():
    recs = []
    for k, (own_t, hand_t, own_ok) in enumerate(
        [(0.6, 0.56, True), (0.8, 0.8, True), (0.5, 0.4, False)]
    ):
        for obs, dt, ok in (
            ("own", own_t, own_ok),
            ("hand-written", hand_t, True),
            ("learned", 0.3, True),
        ):
            recs.append(
                {
                    "partner": "lognormal",
                    "observer": obs,
                    "decided": "a" if ok else "b",
                    "right": ok,
                    "decision_s": dt,
                    "ms_per_frame": 1.0,
                    "table": 0,
                    "reach": k,
                }
            )
    s = summarise_mirror(recs)["lognormal"]
    assert s["own"]["right"] == 2 and s["hand-written"]["accuracy"] == 1.0
    d = s["own_minus_hand_written_s"]
    assert d["n"] == 2 and d["mean"] == pytest.approx(0.02) and d["met"]
    assert "demonstrator" not in summarise_mirror(recs)


def test_own_side_approaches_go_round_the_imaginary_obstacle(body):
    spec = WorldSpec()
    start = np.array([0.0, 0.15])
    goal = np.array([0.0, 0.5])
    rep = own_repertoire(
        body, [("cup", goal)], start, spec.chain, kinds=("reach", "reach-left", "reach-right")
    )
    pairs = dict(rep.pairs)
    x = np.array([[0.0, 0.25]])  # on the way, 25 cm before the cup (near the obstacle)
    step = {
        k: pairs[rep.index(f"cup/{k}")].forward(x, pairs[rep.index(f"cup/{k}")].inverse(x), 0.04)
        for k in ("reach", "reach-left", "reach-right")
    }
    # the partner's left is -x in its frame
    assert abs(step["reach"][0, 0]) < 0.002
    assert step["reach-left"][0, 0] < -0.003
    assert step["reach-right"][0, 0] > 0.003


def test_observe_partner_reads_or_sees_the_same_path():
    from mirrorsim.robot.mirror import observe_partner

    w = TableWorld(())
    path = np.stack([np.linspace(0.0, 0.1, 6), np.linspace(0.15, 0.4, 6)], axis=1)
    zs, es, ls = observe_partner(w, path, np.random.default_rng(0), 0.004, "simulator")
    zc, ec, lc = observe_partner(w, path, np.random.default_rng(0), 0.004, "camera")
    assert ls == [] and np.allclose(es, np.linalg.norm(zs - path, axis=1))
    assert 0.0005 < es.mean() < 0.01  # the 4 mm sensor noise
    assert lc == [] and ec.max() < 0.01 and np.allclose(zc, path, atol=0.01)
    with pytest.raises(ValueError, match="seeing must be one of"):
        observe_partner(w, path, np.random.default_rng(0), 0.0, "telepathy")


def test_own_point_family_stops_at_each_fraction_with_one_models_prior(body):
    spec = WorldSpec()
    start, goal = np.array([0.0, 0.15]), np.array([0.1, 0.45])
    rep = own_repertoire(
        body,
        [("cup", goal)],
        start,
        spec.chain,
        kinds=("reach", "point"),
        point_fraction=(0.2, 0.6),
    )
    assert rep.labels == ("cup/reach", "cup/point@0.20", "cup/point@0.60", "stop", "down")
    assert rep.action == ("reach", "point", "point", "stop", "down")
    # the family shares one model's prior: the point of the cup is as likely as its reach
    assert np.allclose(rep.prior, [0.25, 0.125, 0.125, 0.25, 0.25])
    pairs = dict(rep.pairs)
    for k, f in ((1, 0.2), (2, 0.6)):
        end = start + f * (goal - start)
        x = np.tile(end, (1, 1))
        x1 = pairs[k].forward(x, pairs[k].inverse(x), 0.04)
        assert np.linalg.norm(x1 - end) < 0.005  # held where this member stops
        x = start[None]
        x1 = pairs[k].forward(x, pairs[k].inverse(x), 0.04)
        assert np.linalg.norm(x1 - end) < np.linalg.norm(x - end) - 0.005  # heads there
    one = own_repertoire(body, [("cup", goal)], start, spec.chain, kinds=("point",))
    assert one.labels == ("cup/point", "stop", "down") and np.allclose(one.prior, 1 / 3)
    with pytest.raises(ValueError, match="point_fraction must be in"):
        own_repertoire(body, [("cup", goal)], start, spec.chain, point_fraction=(0.4, 1.2))
