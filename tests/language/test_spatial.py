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


def test_split_relation_cuts_at_the_longest_stretch_without_grounded_words():
    from mirrorsim.language.spatial import split_relation

    # "the object that is small on the left of a big orange one"
    words = "the object that is small on the left of a big orange one".split()
    cls = {"small": "size", "big": "size", "orange": "colour"}
    cut = split_relation([cls.get(w) for w in words])
    assert [words[t] for t in cut.first] == ["small"]
    assert [words[t] for t in cut.second] == ["big", "orange"]
    assert [words[t] for t in cut.relation] == ["on", "the", "left", "of", "a"]
    # a conjunction inside a phrase is no relation: "the big and green one left of the red one"
    words = "the big and green one left of the red one".split()
    cls = {"big": "size", "green": "colour", "red": "colour"}
    cut = split_relation([cls.get(w) for w in words])
    assert [words[t] for t in cut.relation] == ["one", "left", "of", "the"]
    # the target named by the relation alone
    words = "the one that is on the left of a little one".split()
    cut = split_relation([{"little": "size"}.get(w) for w in words])
    assert cut.first == () and [words[t] for t in cut.second] == ["little"]
    assert words[cut.relation[0]] == "the" and words[cut.relation[-1]] == "a"
    # no grounded word, or one object phrase with too short a lead: no cut
    assert split_relation([None, None, None]) is None
    assert split_relation([None, "colour", "shape"]) is None
