"""The MuJoCo table top: geometry against the closed form, the camera model, physics at rest,
and perception of the rendered overhead view."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.models.kinematics import THESIS_ARM, forward_kinematics, sample_configurations
from mirrorsim.sim.arm import RenderUnavailable
from mirrorsim.sim.table_world import TableObject, TableWorld, random_objects

ATOL_CM = 1e-6  # hand site vs Eq. 2.77
PIXEL_ATOL = 1e-6


@pytest.fixture(scope="module")
def scene():
    objs = random_objects(np.random.default_rng(3), 5)
    return objs, TableWorld(objs)


def test_hand_site_is_the_closed_form_kinematics(scene, rng):
    _, world = scene
    for q in sample_configurations(THESIS_ARM, 20, rng):
        assert_allclose(world.pose_kinematic(q), forward_kinematics(THESIS_ARM, q), atol=ATOL_CM)


def test_arm_frame_round_trip(scene, rng):
    _, world = scene
    xy = rng.uniform(-0.5, 0.5, size=(10, 2))
    assert_allclose(world.arm_to_world(world.world_to_arm(xy)), xy, atol=1e-12)


def test_camera_model_round_trip(scene, rng):
    _, world = scene
    uv = rng.uniform(0, 480, size=(20, 2))
    for z in (0.0, 0.05):
        xy = world.pixel_to_table(uv, 480, 480, z)
        xyz = np.concatenate([xy, np.full((20, 1), z)], axis=1)
        assert_allclose(world.table_to_pixel(xyz, 480, 480), uv, atol=PIXEL_ATOL)
    # the camera looks straight down at (0, 0.05): the image centre is that point
    assert_allclose(
        world.pixel_to_table(np.array([240.0, 240.0]), 480, 480), [0.0, 0.05], atol=1e-9
    )


def test_objects_rest_on_the_table(scene):
    objs, _ = scene
    world = TableWorld(objs)
    before = world.object_positions()
    for _ in range(5):
        world.step(world.joints(), 1.0, 0.1)
    after = world.object_positions()
    for o in objs:
        assert np.linalg.norm(after[o.name] - before[o.name]) < 0.002, o
        assert world.data.xpos[world._bodies[o.name], 2] == pytest.approx(o.height / 2, abs=0.005)


def test_bad_objects_are_refused():
    with pytest.raises(ValueError, match="shape"):
        TableObject("a", "pyramid", "red", "small", (0.0, 0.0))
    with pytest.raises(ValueError, match="colour"):
        TableObject("a", "box", "crimson", "small", (0.0, 0.0))
    with pytest.raises(ValueError, match="unique"):
        TableWorld([TableObject("a", "box", "red", "small", (0.0, 0.0))] * 2)


def test_perception_finds_the_objects_in_the_rendered_view(scene):
    from mirrorsim.robot.commands import look, match_truth

    objs, world = scene
    try:
        seen = look(world)
    except RenderUnavailable as exc:
        pytest.skip(str(exc))
    names = match_truth(world, seen, tol=0.03)
    assert sorted(n for n in names if n) == sorted(o.name for o in objs)
    for o in objs:
        k = names.index(o.name)
        assert np.linalg.norm(seen.xy[k] - np.asarray(o.xy)) < 0.03
        assert 0.5 * o.half < seen.radius[k] < 2.0 * o.half
