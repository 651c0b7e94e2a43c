"""Describing (thesis 4.3.5): the Viterbi path through the automaton, scene sensitivity."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.language.describe import best_words, describe, phrase_path
from mirrorsim.language.features import ObjectFeatures
from mirrorsim.language.syntax import Automaton
from mirrorsim.language.understanding import hand_lexicon, understand

RTOL = 1e-12

I3, I4 = np.eye(3), np.eye(4)
COLOURS = {"red": [0.8, 0.12, 0.12], "blue": [0.12, 0.25, 0.78], "green": [0.15, 0.6, 0.22]}
SHAPES = {"circle": [1.0, 1.0, 0.0, 0.0], "square": [1.0, 0.1, 0.0, 0.0]}
SIZES = {"small": [0.01], "large": [0.04]}


def make_lexicon():
    meanings = {w: ("colour", m, 0.004 * I3) for w, m in COLOURS.items()}
    meanings |= {w: ("shape", m, 0.004 * I4) for w, m in SHAPES.items()}
    meanings |= {w: ("size", m, [[2e-5]]) for w, m in SIZES.items()}
    return hand_lexicon(meanings)


LEX = make_lexicon()


def obj(colour, shape, size, xy):
    x, y = xy
    return ObjectFeatures(
        [x, y],
        [x - 10, y - 10, x + 10, y + 10],
        {"colour": COLOURS[colour], "shape": SHAPES[shape], "size": SIZES[size]},
    )


def brute_force_path(aut: Automaton, need: set[str], max_len: int):
    """Best accepted class sequence visiting exactly ``need`` once each, by enumeration."""
    best, best_lp = (), -math.inf
    grounded = set(aut.grounded)
    for n in range(1, max_len + 1):
        for seq in itertools.product(aut.classes, repeat=n):
            g = [c for c in seq if c in grounded]
            if set(g) != need or len(g) != len(set(g)) or not aut.accepts(seq):
                continue
            lp = math.log(aut.start[seq[0]]) + math.log(aut.end[seq[-1]])
            lp += sum(
                math.log(aut.transitions[a][b]) for a, b in zip(seq[:-1], seq[1:], strict=True)
            )
            if lp > best_lp:
                best, best_lp = seq, lp
    return best, best_lp


@pytest.mark.parametrize(
    "need", [(), ("colour",), ("shape",), ("colour", "shape"), ("size", "colour", "shape")]
)
def test_viterbi_path_equals_brute_force(need):
    # a lexicon automaton with extra, irregular edges
    aut = LEX.automaton
    rng = np.random.default_rng(len(need))
    trans = {a: dict(b) for a, b in aut.transitions.items()}
    for a in aut.classes:
        for b in aut.classes:
            if rng.random() < 0.3:
                trans.setdefault(a, {})[b] = float(rng.uniform(0.05, 0.5))
    aut2 = Automaton(aut.classes, trans, dict(aut.start), dict(aut.end), aut.grounded)
    lex2 = type(LEX)(LEX.channels, LEX.items, LEX.spatial, LEX.ungrounded, aut2)
    path, lp = phrase_path(lex2, need, max_fillers=2)
    exp_path, exp_lp = brute_force_path(aut2, set(need), len(need) + 2)
    assert path == exp_path
    assert_allclose(lp, exp_lp, rtol=RTOL)


def test_english_order_and_fillers():
    # the most likely path names every well-fitting attribute, in the automaton's order
    d = describe(LEX, [obj("red", "circle", "small", (100, 100))] * 1, 0)
    assert d.resolved and d.text == "the small red circle"
    # the briefest: one word where one word is enough
    assert describe(LEX, [obj("red", "circle", "small", (1, 1))], 0, order="short").text == (
        "the circle"
    )
    objects = [obj("red", "circle", "small", (100, 100)), obj("red", "square", "large", (300, 100))]
    objects.append(obj("blue", "circle", "large", (300, 300)))
    assert describe(LEX, objects, 1, order="short").text == "the square"
    d0 = describe(LEX, objects, 0, order="short")
    assert d0.words[0] == "the" and set(d0.channels) in ({"colour", "shape"}, {"size"})
    assert best_words(LEX, objects[2]) == {
        "colour": ("blue", 0.0),
        "shape": ("circle", 0.0),
        "size": ("large", 0.0),
    }


def test_two_attributes_when_one_is_not_enough():
    objects = [obj("red", "circle", "small", (100, 100)), obj("red", "square", "small", (300, 100))]
    objects.append(obj("blue", "circle", "small", (300, 300)))
    d = describe(LEX, objects, 0, order="short")
    assert d.text == "the red circle" and d.resolved and d.landmark is None
    assert {"colour", "shape"} <= set(describe(LEX, objects, 0).channels)


def test_spatial_clause_for_identical_objects():
    objects = [obj("red", "circle", "small", (100, 100)), obj("red", "circle", "small", (300, 100))]
    objects.append(obj("blue", "square", "large", (300, 300)))
    d = describe(LEX, objects, 1)
    assert d.resolved and d.landmark is not None and d.relation is not None
    it = understand(LEX, objects, d.text)
    assert it.referent == 1 and not it.ambiguous
    no_space = describe(LEX, objects, 1, spatial=False)
    assert not no_space.resolved and no_space.landmark is None


def test_descriptions_resolve_over_random_scenes():
    resolved = 0
    total = 0
    for seed in range(30):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(2, 6))
        objects = [
            obj(
                str(rng.choice(list(COLOURS))),
                str(rng.choice(list(SHAPES))),
                str(rng.choice(list(SIZES))),
                rng.uniform(20, 600, size=2),
            )
            for _ in range(n)
        ]
        t = int(rng.integers(n))
        for order in ("likely", "short"):
            d = describe(LEX, objects, t, order=order)
            total += 1
            if d.resolved:
                resolved += 1
                it = understand(LEX, objects, d.text)
                assert it.referent == t and not it.ambiguous, d.text
    assert resolved >= 0.8 * total


def test_bad_target():
    with pytest.raises(ValueError, match="target"):
        describe(LEX, [obj("red", "circle", "small", (1, 1))], 3)


def test_a_word_is_not_said_of_an_object_it_does_not_fit():
    """With "large" the only size word, a small object is not called large (the word must
    explain the target better than its background does), even where that would single it out
    for our own understanding."""
    meanings = {w: ("colour", m, 0.004 * I3) for w, m in COLOURS.items()}
    meanings |= {w: ("shape", m, 0.004 * I4) for w, m in SHAPES.items()}
    meanings["large"] = ("size", SIZES["large"], [[2e-5]])
    lex = hand_lexicon(meanings)
    scene = [obj("red", "circle", "small", (100, 100)), obj("red", "circle", "large", (300, 300))]
    from mirrorsim.language.describe import _fitting

    nearest = best_words(lex, scene[0])
    assert nearest["size"][0] == "large"  # the only size word is the nearest one ...
    assert "size" not in _fitting(lex, scene[0], nearest)  # ... but it does not fit
    assert set(_fitting(lex, scene[1], best_words(lex, scene[1]))) == {"colour", "shape", "size"}
    small = describe(lex, scene, 0)
    assert "size" not in small.channels  # "the red circle above the large red circle"
    assert small.resolved and small.landmark == 1 and "size" in small.landmark_channels
    assert "size" in describe(lex, scene, 1).channels  # "the large one"
