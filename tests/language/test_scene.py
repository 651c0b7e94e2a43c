"""Contract tests of the scene factory and the renderer: shapes, determinism, variety."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.language.scene import (
    SHAPE_KINDS,
    SceneSpec,
    outline,
    random_scene,
    render_scene,
    true_features,
)
from mirrorsim.sim.shapes_render import RenderParams, render, sample_render_params


@pytest.mark.parametrize("seed", range(5))
def test_random_scenes_are_valid(seed):
    rng = np.random.default_rng(seed)
    spec = SceneSpec()
    for _ in range(20):
        sc = random_scene(rng, spec)
        assert spec.n_objects[0] <= len(sc.objects) <= spec.n_objects[1]
        for i, a in enumerate(sc.objects):
            pa = outline(a)
            assert pa.min() >= 0 and pa[:, 0].max() <= sc.width and pa[:, 1].max() <= sc.height
            for b in sc.objects[i + 1 :]:
                pb = outline(b)
                gap = np.min(np.hypot(*(pa[:, None, :] - pb[None, :, :]).transpose(2, 0, 1)))
                assert gap > spec.margin * 0.9


def test_determinism_and_variety():
    a = random_scene(np.random.default_rng(1))
    b = random_scene(np.random.default_rng(1))
    c = random_scene(np.random.default_rng(2))
    assert [o.kind for o in a.objects] == [o.kind for o in b.objects]
    assert_allclose([o.center for o in a.objects], [o.center for o in b.objects])
    assert [tuple(o.center) for o in a.objects] != [tuple(o.center) for o in c.objects]
    ia = render_scene(a, np.random.default_rng(5))
    ib = render_scene(b, np.random.default_rng(5))
    assert ia.shape == (480, 640, 3) and ia.dtype == np.uint8
    assert np.array_equal(ia, ib)
    kinds = {o.kind for s in range(30) for o in random_scene(np.random.default_rng(s)).objects}
    assert kinds == set(SHAPE_KINDS)


def test_renderer_coverage_is_area_exact():
    """With no noise, texture, shadow or light variation the drawn colour mass equals the polygon area."""
    sq = np.array([[100.25, 100.5], [160.25, 100.5], [160.25, 140.5], [100.25, 140.5]])
    p = RenderParams(table_rgb=(0.0, 0.0, 0.0), texture=0.0, noise=0.0, shadow=0.0, vignetting=0.0)
    img = render([sq], [(1.0, 1.0, 1.0)], p, np.random.default_rng(0))
    assert img[..., 0].astype(float).sum() / 255 == pytest.approx(60 * 40, rel=1e-3)


def test_true_features_channels():
    sc = random_scene(np.random.default_rng(3))
    feats = true_features(sc)
    assert len(feats) == len(sc.objects)
    for f, o in zip(feats, sc.objects, strict=True):
        assert_allclose(f.centroid, o.center, atol=1e-6 if o.kind != "triangle" else 1e-6)
        assert f["shape"].shape == (4,) and f["colour"].shape == (3,) and 0 < f["size"][0] < 0.1


def test_sampled_lighting_never_saturates_the_table():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = sample_render_params(rng)
        assert max(p.table_rgb) * p.gain * (1 + 0.5 * sum(map(abs, p.gradient))) < 1.0
