"""Contract tests over the table-top scene registry, and the SCENE.json round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.io import InputError
from mirrorsim.sim import tabletop as T

ATOL = 1e-12


@pytest.mark.parametrize("name", sorted(T.SCENES))
def test_scene_contract(name):
    a = T.make_scene(name, np.random.default_rng(3))
    b = T.make_scene(name, np.random.default_rng(3))
    assert a.to_dict() == b.to_dict(), "a scene is determined by its seed"
    assert a.dim == 2
    assert 1 <= len(a.targets) <= 5
    ids = [t.id for t in a.targets]
    assert len(set(ids)) == len(ids)
    for t in a.targets:
        assert t.position.shape == (2,) and np.all(np.isfinite(t.position))
        assert t.handle in T.HANDLES
        assert np.linalg.norm(t.position - a.start) > 0.2, "targets lie away from the start"
    labels = T.action_labels(a)
    assert len(labels) == 3 * len(a.targets) + 2
    assert labels[-2:] == ["stop", "down"]


@pytest.mark.parametrize("name", ["simple", "complex"])
def test_scene_variety_across_seeds(name):
    scenes = [T.make_scene(name, np.random.default_rng(s)).to_dict() for s in range(8)]
    assert len({json.dumps(s) for s in scenes}) == 8


def test_simple_and_complex_sizes():
    rng = np.random.default_rng(0)
    assert all(len(T.simple_scene(rng).targets) == 2 for _ in range(5))
    sizes = {len(T.complex_scene(rng).targets) for _ in range(30)}
    assert sizes <= {3, 4, 5} and len(sizes) > 1
    scene = T.complex_scene(rng, 5)
    pos = np.stack([t.position for t in scene.targets])
    dists = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(5)
    assert dists.min() >= 0.13


def test_via_points_are_beside_the_obstacle():
    scene = T.thesis_scene()
    for target in scene.targets:
        c = T.obstacle_center(scene, target)
        assert_allclose(
            np.linalg.norm(c - target.position), scene.geometry.obstacle_distance, atol=ATOL
        )
        left = T.via_point(scene, target, "approach-from-left")
        right = T.via_point(scene, target, "approach-from-right")
        assert T.via_point(scene, target, "approach-straight") is None
        assert_allclose((left + right) / 2, c, atol=ATOL)
        assert_allclose(np.linalg.norm(left - c), scene.geometry.via_lateral, atol=ATOL)
        # "left" is to the left of the start -> target direction (negative cross product).
        fwd = target.position - scene.start
        cl, cr = (fwd[0] * v[1] - fwd[1] * v[0] for v in (left - c, right - c))
        assert cl > 0 > cr


def test_scene_json_round_trip():
    scene = T.thesis_scene(("left", "right")).with_prior(
        {"cup-A": 0.8}, {"approach-from-right": 0.9}
    )
    d = json.loads(json.dumps(scene.to_dict()))
    back = T.scene_from_dict(d)
    assert back.to_dict() == scene.to_dict()


def test_affordance_prior_follows_shared_handles():
    scene = T.thesis_scene(("right", "right")).affordance_prior(0.9)
    assert scene.prior_actions["approach-from-right"] == pytest.approx(0.9)
    mixed = T.thesis_scene(("left", "right"))
    assert mixed.affordance_prior(0.9) is mixed


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"start": [0.0]}, "start"),
        ({"targets": []}, "targets"),
        ({"targets": [{"id": "a", "position": [0, 1], "handle": "up"}]}, "targets[0].handle"),
        ({"prior": {"targets": {"cup-Z": 1.0}}}, "prior.targets"),
        ({"actions": ["fly"]}, "actions"),
    ],
)
def test_bad_scene_names_the_field(patch, field):
    d = {**T.thesis_scene().to_dict(), **patch}
    with pytest.raises(InputError) as err:
        T.scene_from_dict(d, "SCENE.json")
    assert err.value.field == field and err.value.path == "SCENE.json"
