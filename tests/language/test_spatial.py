"""Spatial terms from two-object phrases, with word order (thesis 4.3.4)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from mirrorsim.gaussian import Moment
from mirrorsim.language.spatial import ground_phrases, learn_spatial_terms

ATOL = 0.15


def test_ground_phrases_uses_fit_and_salience():
    red = Moment(np.array([1.0, 0, 0]), 0.01 * np.eye(3))
    blue = Moment(np.array([0, 0, 1.0]), 0.01 * np.eye(3))
    objs = [
        {"colour": np.array([0, 0, 1.0])},
        {"colour": np.array([1.0, 0, 0])},
        {"colour": np.array([0, 1.0, 0])},
    ]
    g = ground_phrases([("colour", red)], [("colour", blue)], objs, np.array([0.1, 0.8, 0.1]))
    assert (g.first, g.second, g.target_phrase) == (1, 0, 0)


def test_above_and_below_come_apart(rng):
    rel, feats = [], []
    dirs = {"above": (0, -1), "below": (0, 1), "left": (-1, 0), "right": (1, 0)}
    for _ in range(200):
        w = str(rng.choice(list(dirs)))
        phrase = ("to", "the", w, "of") if w in ("left", "right") else (w,)
        a = np.arctan2(dirs[w][1], dirs[w][0]) + rng.normal() * 0.2
        rel.append(phrase)
        feats.append([np.cos(a), np.sin(a)])
    bg = np.array([[np.cos(t), np.sin(t)] for t in rng.uniform(0, 2 * np.pi, 500)])
    terms, dist = learn_spatial_terms(rel, np.array(feats), threshold=0.3, background_features=bg)
    assert set(terms) == {"above", "below", "left", "right"}
    assert "the" not in terms and "of" not in terms  # no single direction
    for w, d in dirs.items():
        assert_allclose(terms[w].mean, d, atol=ATOL)
