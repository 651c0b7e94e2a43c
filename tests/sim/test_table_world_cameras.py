"""The table world's body camera: it sees the arm's whole reachable workspace, and adding it
leaves the overhead camera (the objects' and the partner's view) as it was."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.models.kinematics import THESIS_ARM, sample_configurations
from mirrorsim.robot.see import VIEW
from mirrorsim.sim.arm import RenderUnavailable, mujoco
from mirrorsim.sim.table_world import BODY_CAMERA, BODY_VIEW, CAMERAS, TableWorld

pytest.importorskip("mujoco")

#: Height of the raised finger's top above the table, m (slide 0.12 + 0.155).
_TOP = 0.275


def _project(world: TableWorld, q, camera: str, view) -> np.ndarray:
    """Where the finger's top lands in ``camera``'s image at each configuration (u, v)."""
    xy = np.array([world.arm_to_world(world.pose_kinematic(qk)) for qk in q])
    xyz = np.concatenate([xy, np.full((len(xy), 1), _TOP)], axis=1)
    return world.table_to_pixel(xyz, *view, camera=camera)


def test_the_body_camera_sees_every_reachable_place_the_overhead_one_about_half():
    w = TableWorld(())
    q = sample_configurations(THESIS_ARM, 4000, np.random.default_rng(0))
    margin = 0.015 / 0.0049 + 1  # the finger's radius in pixels, and one
    uv = _project(w, q, BODY_CAMERA, BODY_VIEW)
    inside = np.all((uv >= margin) & (uv <= np.asarray(BODY_VIEW) - margin), axis=1)
    assert inside.all(), uv[~inside][:5]
    uv = _project(w, q, "overhead", VIEW)
    overhead = np.all((uv >= 0) & (uv < np.asarray(VIEW)), axis=1)
    assert 0.35 < overhead.mean() < 0.6, overhead.mean()


def test_body_camera_model_round_trip():
    w = TableWorld(())
    uv = np.random.default_rng(1).uniform(0, 240, size=(20, 2)) * [4 / 3, 1]
    for z in (0.0, _TOP):
        xy = w.pixel_to_table(uv, *BODY_VIEW, z, camera=BODY_CAMERA)
        xyz = np.concatenate([xy, np.full((20, 1), z)], axis=1)
        assert_allclose(w.table_to_pixel(xyz, *BODY_VIEW, camera=BODY_CAMERA), uv, atol=1e-6)
    # it looks straight down at the middle of the workspace
    centre = np.array([BODY_VIEW[0] / 2, BODY_VIEW[1] / 2])
    assert_allclose(w.pixel_to_table(centre, *BODY_VIEW, camera=BODY_CAMERA), [0, -0.3], atol=1e-9)


def test_an_unknown_camera_is_refused_naming_the_cameras():
    w = TableWorld(())
    with pytest.raises(ValueError, match=r"camera must be one of \('overhead', 'body'\)"):
        w.pixel_to_table(np.zeros(2), 240, 240, camera="side")
    with pytest.raises(ValueError, match="camera must be one of"):
        w.render(width=32, height=32, camera="side")
    assert CAMERAS == ("overhead", BODY_CAMERA)


def test_the_overhead_view_is_unchanged_by_the_body_camera():
    """The same image as a world built without the body camera (the objects' figures hold)."""
    from mirrorsim.sim.table_world import random_objects

    objs = random_objects(np.random.default_rng(3), 4)
    w = TableWorld(objs)
    line = next(s for s in w.xml.splitlines() if f'camera name="{BODY_CAMERA}"' in s)
    old = TableWorld(objs)
    old.model = mujoco.MjModel.from_xml_string(w.xml.replace(line + "\n", ""))
    old.data = mujoco.MjData(old.model)
    old._cams = {"overhead": 0}
    old.reset()
    try:
        new_im = w.render(width=VIEW[0], height=VIEW[1])
        old_im = old.render(width=VIEW[0], height=VIEW[1])
    except RenderUnavailable as exc:
        pytest.skip(str(exc))
    assert old.model.ncam == 1 and w.model.ncam == 2
    np.testing.assert_array_equal(new_im, old_im)
    uv = np.array([[10.0, 20.0], [200.0, 100.0]])
    assert_allclose(w.pixel_to_table(uv, *VIEW, 0.04), old.pixel_to_table(uv, *VIEW, 0.04))
