"""Contract tests over the table-top scene registry, and the SCENE.json round trip.

The simulator writes SCENE.json; the package's one reader is :mod:`mirrorsim.understand.io`.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.io import InputError
from mirrorsim.sim import tabletop as T
from mirrorsim.understand.io import scene_from_dict, tabletop_scene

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
    back = tabletop_scene(scene_from_dict(d))
    assert back.to_dict() == scene.to_dict()
    uniform = tabletop_scene(scene_from_dict(T.thesis_scene().to_dict()))
    assert uniform.prior_targets is None and uniform.prior_actions is None
    assert uniform.to_dict() == T.thesis_scene().to_dict()


def test_affordance_prior_follows_shared_handles():
    scene = T.thesis_scene(("right", "right")).affordance_prior(0.9)
    assert scene.prior_actions["approach-from-right"] == pytest.approx(0.9)
    mixed = T.thesis_scene(("left", "right"))
    assert mixed.affordance_prior(0.9) is mixed


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"start": [0.0]}, "start"),
        ({"targets": [], "actions": ["approach-straight"]}, "targets"),
        ({"targets": [{"id": "a", "position": [0, 1], "handle": "up"}]}, "targets[0].handle"),
        ({"prior": {"targets": {"cup-Z": 1.0}}}, "prior.targets.cup-Z"),
        ({"actions": ["fly"]}, "actions"),
    ],
)
def test_bad_scene_names_the_field(patch, field):
    """The one SCENE.json reader (understand/io) names the field of what the simulator wrote."""
    d = {**T.thesis_scene().to_dict(), **patch}
    with pytest.raises(InputError) as err:
        scene_from_dict(d, "SCENE.json")
    assert err.value.field == field and err.value.path == "SCENE.json"


def test_demos_command_reads_scene_json_with_the_one_reader(tmp_path):
    """`repertoire demos --scene` reads through understand/io: its errors name the field."""
    from typer.testing import CliRunner

    from mirrorsim.cli import app

    runner = CliRunner()
    scene = tmp_path / "SCENE.json"
    scene.write_text(json.dumps(T.thesis_scene().with_prior({"cup-A": 0.8}, None).to_dict()))
    ok = runner.invoke(
        app, ["repertoire", "demos", "--scene", str(scene), "--out", str(tmp_path / "d.csv")]
    )
    assert ok.exit_code == 0, ok.output
    scene.write_text(json.dumps({**T.thesis_scene().to_dict(), "prior": {"targets": {"x": 1}}}))
    bad = runner.invoke(
        app, ["repertoire", "demos", "--scene", str(scene), "--out", str(tmp_path / "e.csv")]
    )
    # (main() turns an InputError into exit 2 with its message)
    assert isinstance(bad.exception, InputError) and bad.exception.field == "prior.targets.x"
    scene.write_text(json.dumps({"start": [0, 0], "targets": [], "actions": ["stop"]}))
    empty = runner.invoke(
        app, ["repertoire", "demos", "--scene", str(scene), "--out", str(tmp_path / "f.csv")]
    )
    assert isinstance(empty.exception, InputError) and empty.exception.field == "targets"
    assert not (tmp_path / "e.csv").exists() and not (tmp_path / "f.csv").exists()
