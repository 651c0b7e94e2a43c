"""The gre3d3 experiment's scoring: the reader's annotation of our words and the scores."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.experiments.gre3d3 import designs, read_attributes, scores


def test_reader_annotates_like_the_corpus():
    assert read_attributes("the small red ball on top of the blue cube".split()) == {
        "tg_size",
        "tg_col",
        "tg_type",
        "rel",
        "lm_col",
        "lm_type",
    }
    # a size channel said with a function word is no size for a reader
    assert read_attributes(("yellow", "cube", "the")) == {"tg_col", "tg_type"}
    assert read_attributes(("ball", "in", "front", "of", "the", "left", "box")) == {
        "tg_type",
        "rel",
        "lm_loc",
        "lm_type",
    }


def test_scores():
    a, b = frozenset({"tg_col", "tg_type"}), frozenset({"tg_type"})
    r = scores([a, a], [a, b])
    assert_allclose(r["dice"], (1.0 + 2 / 3) / 2)
    assert r["exact"] == 50.0
    assert r["per_attribute"]["tg_type"] == 100.0 and r["per_attribute"]["tg_col"] == 50.0


def test_gre3d3_has_five_designs(shared_data):
    """The 'new scenes' split leaves out scenes s, s + 5, s + 10, s + 15 together."""
    root = shared_data / "gre3d3"
    if not (root / "descriptions.xml").is_file():
        pytest.skip(f"{root} is absent (the GRE3D3 corpus is needed)")
    from mirrorsim.language.gre3d3 import gre3d3_corpus

    g = gre3d3_corpus(root, np.random.default_rng(0))
    d = designs(g.corpus.samples, g.trials)
    groups = {}
    for scene, k in d.items():
        groups.setdefault(k, set()).add(scene)
    assert sorted(map(sorted, groups.values())) == [[s, s + 5, s + 10, s + 15] for s in range(1, 6)]
