"""The automaton over semantic classes and the deterministic parser (thesis 4.3.3)."""

from __future__ import annotations

import numpy as np

from mirrorsim.language.association import UNGROUNDED
from mirrorsim.language.syntax import UNKNOWN, Automaton, automaton_from_hmm, parse, word_classes

CLASSES = ("colour", "shape", "size", UNGROUNDED)


def _automaton():
    k = len(CLASSES)
    trans = np.zeros((k, k + 1))
    trans[3, [0, 1, 2, 3]] = [0.4, 0.2, 0.1, 0.3]  # ungrounded -> any
    trans[3, k] = 0.0
    trans[0, [1, 3, k]] = [0.6, 0.2, 0.2]  # colour -> shape | "one" | end
    trans[1, [3, k]] = [0.1, 0.9]  # shape -> "here" | end
    trans[2, [0, 1]] = [0.7, 0.3]
    start = np.array([0.0, 0.0, 0.0, 1.0])
    return automaton_from_hmm(CLASSES, start, trans, min_prob=0.05)


LEX = {
    "the": UNGROUNDED,
    "a": UNGROUNDED,
    "one": UNGROUNDED,
    "red": "colour",
    "blue": "colour",
    "circle": "shape",
    "square": "square",
    "big": "size",
}
LEX["square"] = "shape"


def test_automaton_accepts_object_phrases():
    a = _automaton()
    assert a.accepts(["ungrounded", "colour", "shape"])
    assert a.accepts(["ungrounded", "size", "colour", "shape"])
    assert not a.accepts(["colour", "shape"])  # phrases start with a determiner here
    assert not a.accepts(["ungrounded", "shape", "colour"])


def test_parser_finds_two_object_phrases_and_the_relation():
    words = "the red circle to the left of the big blue square".split()
    pr = parse(words, word_classes(words, LEX), _automaton())
    assert [p.words for p in pr.objects] == [
        ("the", "red", "circle"),
        ("the", "big", "blue", "square"),
    ]
    assert pr.relation == ("to", "the", "left", "of")


def test_parser_mutual_exclusion_splits_repeated_classes():
    words = "the red one the blue one".split()
    pr = parse(words, word_classes(words, LEX), _automaton())
    assert len(pr.objects) == 2


def test_unknown_words_are_never_in_a_phrase():
    words = "the red above circle".split()
    cls = word_classes(words, LEX)
    assert cls[2] == UNKNOWN
    pr = parse(words, cls, _automaton())
    assert all("above" not in p.words for p in pr.objects)


def test_automaton_round_trip():
    a = _automaton()
    b = Automaton.from_json(a.to_json())
    assert b.accepts(["ungrounded", "colour", "shape"]) and b.transitions == a.transitions
