"""Babbling and the learned body; push, touch and take carried out with it, checked in the physics."""

from __future__ import annotations

import numpy as np
import pytest

from mirrorsim.robot.act import (
    HANDOVER_TOL,
    HELD_TOL,
    LIFTED_MIN,
    PUSH_MIN,
    TOUCH_TOL,
    carry_out,
    handover_point,
)
from mirrorsim.robot.body import learn_body, plan_reach
from mirrorsim.sim.table_world import TableObject, TableWorld, reachable

FK_GOAL_CM = 0.5  # issue 12


@pytest.fixture(scope="module")
def body():
    return learn_body(TableWorld(()), np.random.default_rng(0), n_babble=400, max_iter=15)


def test_babbling_learns_the_forward_kinematics(body):
    assert body.heldout_rms < FK_GOAL_CM
    # the hand watched in the body camera (the default): only poses it saw are remembered
    assert body.seeing == "camera" and len(body.lost) <= 8, body.lost
    assert body.memory.shape == (400 - len(body.lost), 3)


def test_reaching_with_the_learned_model(body):
    world = TableWorld(())
    rng = np.random.default_rng(1)
    goals = []
    while len(goals) < 8:
        g = rng.uniform([-40, -40], [70, 70])
        if reachable(world.chain, g[None], tol=0.5)[0]:
            goals.append(g)
    for g in goals:
        plan = plan_reach(body, world.joints(), g, world.chain, via_memory=True)
        assert plan.ok, g
        assert np.linalg.norm(world.pose_kinematic(plan.q[-1]) - g) < 1.0
    far = plan_reach(body, world.joints(), np.array([85.0, 0.0]), world.chain, via_memory=True)
    assert not far.ok and far.goal_error > 10


@pytest.mark.parametrize("shape", ["box", "cylinder", "cup"])
def test_push_and_touch_in_the_physics(body, shape):
    o = TableObject("o", shape, "red", "small", (0.05, 0.0))
    world = TableWorld([o])
    touch = carry_out(world, body, "touch", "o", o.xy, 1.1 * o.half, "it")
    assert touch.done, touch
    assert touch.measured["hand_distance_m"] <= TOUCH_TOL
    start = world.object_xy("o")
    push = carry_out(world, body, "push", "o", start, 1.1 * o.half, "it")
    assert push.done, push
    away = (start - np.asarray(world.spec.base)) / np.linalg.norm(
        start - np.asarray(world.spec.base)
    )
    assert (world.object_xy("o") - start) @ away >= PUSH_MIN


def test_out_of_reach_is_said_and_not_tried(body):
    o = TableObject("far", "box", "blue", "small", (0.0, 0.44))
    world = TableWorld([o])
    q = world.joints()
    out = carry_out(world, body, "push", "far", o.xy, o.half, "the blue box")
    assert not out.done and out.measured["unreachable"]
    assert "cannot reach the blue box" in out.said
    np.testing.assert_allclose(world.joints(), q)


@pytest.mark.parametrize("shape", ["box", "sphere", "cup"])
def test_take_holds_carries_and_hands_over_in_the_physics(body, shape):
    o = TableObject("o", shape, "green", "small", (-0.05, -0.02))
    other = TableObject("p", "box", "blue", "large", (0.15, 0.1))
    world = TableWorld([o, other])
    out = carry_out(world, body, "take", "o", o.xy, 1.1 * o.half, "it", avoid=[other.xy])
    assert out.done, out
    m = out.measured
    assert m["grasped"] == "o" and m["held_throughout"]
    assert m["min_lift_m"] >= LIFTED_MIN and m["max_hold_slip_m"] <= HELD_TOL
    # where the physics has it now: beside the partner's hand, on the partner's side, let go
    assert world.held() is None
    assert np.linalg.norm(world.object_xy("o") - world.partner_hand()) <= HANDOVER_TOL
    assert world.object_xy("o")[1] > 0.05  # past the table's middle
    assert world.object_height("o") == pytest.approx(o.height / 2, abs=0.01)
    assert np.linalg.norm(handover_point(world, [other.xy]) - np.asarray(other.xy)) > 0.15


def test_take_of_nothing_is_said(body):
    world = TableWorld([TableObject("o", "box", "red", "small", (0.2, 0.0))])
    out = carry_out(world, body, "take", "o", (-0.05, 0.0), 0.03, "the ghost")
    assert not out.done and out.measured["grasped"] is None
    assert "did not find" in out.said
    assert world.held() is None
