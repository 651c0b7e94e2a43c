"""Seeing the hands in the overhead camera image (issue 12): error against the simulator's truth."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mirrorsim.robot.see import (
    HAND_HEIGHT,
    SKIN,
    VIEW,
    see_partner_hand,
    see_robot_hand,
    skin_mask,
    watch_partner,
)
from mirrorsim.sim.table_world import TableObject, TableWorld, WorldSpec, build_world_mjcf

pytest.importorskip("mujoco")

#: What the partner's hand must be seen within, cm (a pixel is 0.39 cm at the hand).
MEAN_CM, MAX_CM = 0.3, 1.0


def _world(colours=("orange", "yellow", "red")) -> TableWorld:
    """Objects whose colours are nearest skin's, in the partner's workspace."""
    spec = WorldSpec()
    base = np.asarray(spec.partner_base)
    where = [(0.2, 0.4), (-0.2, 0.35), (0.0, 0.5)]
    objs = tuple(
        TableObject(f"obj{k}", shape, c, "small", tuple(base - np.array(p)))
        for k, (p, c, shape) in enumerate(
            zip(where, colours, ("cup", "box", "cylinder"), strict=True)
        )
    )
    return TableWorld(objs, spec)


def test_skin_is_the_partners_colour_in_the_world():
    xml = build_world_mjcf(())
    body = xml[xml.index('<body name="partner"') :]
    rgba = re.search(r'rgba="([^"]+)"', body).group(1).split()
    assert np.allclose([float(v) for v in rgba[:3]], SKIN)
    assert HAND_HEIGHT == pytest.approx(float(re.search(r'pos="0 0.5 ([^"]+)"', body).group(1)))


def test_the_partners_hand_is_seen_within_a_few_millimetres():
    w = _world()
    rng = np.random.default_rng(0)
    err, lost = [], []
    for _ in range(40):
        p = np.array([rng.uniform(-0.35, 0.35), rng.uniform(0.1, 0.55)])  # partner frame
        w.set_partner(w.partner_to_world(p))
        s = see_partner_hand(w)
        if s.xy is None:
            lost.append(s.why)
        else:
            err.append(100 * np.linalg.norm(s.xy - w.partner_hand()))
    err = np.array(err)
    assert len(lost) <= 4, lost  # only where the robot's resting arm lies across the hand
    assert err.mean() < MEAN_CM and err.max() < MAX_CM, (err.mean(), err.max())


def test_orange_and_yellow_objects_are_not_skin():
    w = _world()
    w.set_partner([0.9, 0.3])  # off the table, out of the camera's view
    im = w.render(width=VIEW[0], height=VIEW[1])
    assert not skin_mask(im).any()
    s = see_partner_hand(w, image=im)
    assert s.xy is None and "not in view" in s.why


def test_a_hand_under_the_robots_arm_is_lost_not_misplaced():
    import mujoco

    w = _world()
    m = w.model
    a = w.data.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "link2")][:2]
    b = w.data.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "link3")][:2]
    lost = 0
    for f in (0.3, 0.5, 0.7):  # under the middle of the forearm link
        w.set_partner(a + f * (b - a))
        s = see_partner_hand(w)
        if s.xy is None:
            lost += 1
            assert "occluded" in s.why or "not in view" in s.why
        else:  # what is seen must still be the hand
            assert np.linalg.norm(s.xy - w.partner_hand()) < 0.01
    assert lost >= 2


def test_watch_partner_gives_nan_rows_where_lost_and_the_filter_goes_on():
    from mirrorsim.robot.mirror import _scene
    from mirrorsim.understand.filter import FilterConfig, recognize
    from mirrorsim.understand.repertoire import build_repertoire

    w = _world()
    path = np.stack([np.linspace(0.0, 0.0, 12), np.linspace(0.40, 0.15, 12)], axis=1)
    path[5:8] = [0.9, 0.3]  # out of view for three frames
    seen, truth, lost = watch_partner(w, path)
    assert np.allclose(truth, path)
    assert np.isnan(seen[5:8]).all() and len(lost) == 3 and lost[0].startswith("frame 5:")
    ok = np.isfinite(seen).all(axis=1)
    assert ok.sum() == 9 and np.linalg.norm(seen[ok] - truth[ok], axis=1).max() < 0.01
    scene = _scene(w.objects, w, np.array([0.0, 0.15]))
    z = w.world_to_partner(seen)
    res = recognize(
        build_repertoire(scene.to_dict()),
        z,
        0.04 * np.arange(len(z)),
        FilterConfig(n_particles=200),
        rng=np.random.default_rng(0),
    )
    assert np.isfinite(res.posterior).all()


def test_the_robots_own_finger_is_seen_when_in_view():
    rng = np.random.default_rng(2)
    w = TableWorld(())
    bg = w.render(width=VIEW[0], height=VIEW[1], robot=False)
    spec = w.spec
    lift = 0.12  # raised, as while babbling
    err, lost, inside = [], 0, 0
    while inside < 20:
        w.pose_kinematic(rng.uniform(spec.chain.lower_array, spec.chain.upper_array))
        uv = w.table_to_pixel(np.r_[w.hand(), 0.155 + lift], *VIEW)
        if not np.all((uv > 10) & (uv < VIEW[0] - 10)):
            continue
        inside += 1
        s = see_robot_hand(w, lift, background=bg)
        if s.xy is None:
            lost += 1
        else:
            err.append(100 * np.linalg.norm(s.xy - w.hand()))
    assert lost <= 2
    assert np.mean(err) < 0.5 and np.max(err) < 1.5, (np.mean(err), np.max(err))


def test_the_robots_own_finger_is_seen_everywhere_in_the_body_camera():
    """Uniform poses over the whole workspace, not only where the overhead camera looks."""
    from mirrorsim.sim.table_world import BODY_CAMERA, BODY_VIEW

    w = TableWorld(())
    bg = w.render(width=BODY_VIEW[0], height=BODY_VIEW[1], robot=False, camera=BODY_CAMERA)
    rng = np.random.default_rng(5)
    err, lost, outside = [], 0, 0
    for _ in range(30):
        w.pose_kinematic(rng.uniform(w.chain.lower_array, w.chain.upper_array))
        uv = w.table_to_pixel(np.r_[w.hand(), 0.275], *VIEW)
        outside += not np.all((uv >= 0) & (uv < VIEW[0]))
        s = see_robot_hand(w, 0.12, view=BODY_VIEW, background=bg, camera=BODY_CAMERA)
        if s.xy is None:
            lost += 1
        else:
            err.append(100 * np.linalg.norm(s.xy - w.hand()))
    assert outside >= 10  # poses the overhead camera cannot see are among them
    assert lost <= 1
    assert np.mean(err) < 0.4 and np.max(err) < 1.0, (np.mean(err), np.max(err))
    with pytest.raises(ValueError, match="background must be 240 x 320 x 3"):
        see_robot_hand(w, 0.12, view=BODY_VIEW, background=bg[:10], camera=BODY_CAMERA)
