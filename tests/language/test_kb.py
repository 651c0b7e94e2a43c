"""The clingo knowledge base answers conjunctive queries exactly as brute force does."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mirrorsim.experiments.disambiguation import random_scene
from mirrorsim.language.kb import KnowledgeBase, QueryError


def brute_force(kb: KnowledgeBase, unary: str, rel: str, unary2: str):
    """Answers of ``unary(X), rel(X, Y), unary2(Y)`` by enumeration."""
    attrs = set(kb.attributes)
    rels = set(kb.relations)
    return sorted(
        (x, y)
        for x, y in itertools.product(kb.objects, repeat=2)
        if (unary, x) in attrs and (rel, x, y) in rels and (unary2, y) in attrs
    )


@pytest.mark.parametrize("seed", range(8))
def test_queries_match_enumeration(seed):
    rng = np.random.default_rng(seed)
    kb = random_scene(rng, 8)
    preds = [p for p, a in kb.predicates().items() if a == 1]
    rels = [p for p, a in kb.predicates().items() if a == 2]
    for _ in range(5):
        u, u2 = rng.choice(preds, size=2)
        r = rng.choice(rels)
        got = sorted(kb.query(f"{u}(X), {r}(X, Y), {u2}(Y)"))
        assert got == brute_force(kb, u, r, u2)
    # negation as failure over objects
    p = preds[0]
    assert kb.referents(f"not {p}(X)") == [
        o for o in kb.objects if (p, o) not in set(kb.attributes)
    ]


def test_moving_changes_only_spatial_facts():
    kb = KnowledgeBase.from_facts(
        ["o1", "o2"], {"o1": ["red", "circle"], "o2": ["blue", "square"]}, [("left_of", "o1", "o2")]
    )
    assert kb.query("red(X), left_of(X, Y), blue(Y)") == [("o1", "o2")]
    moved = kb.moved([("right_of", "o1", "o2")])
    assert moved.attributes == kb.attributes
    assert moved.query("red(X), left_of(X, Y)") == []
    assert moved.holds("right_of(o1,o2)") and not moved.holds("left_of(o1,o2)")
    assert kb.holds("left_of(o1,o2)")  # the original is unchanged


def test_errors_are_clear():
    kb = KnowledgeBase.from_facts(["o1"], {"o1": ["red"]})
    with pytest.raises(QueryError, match="cannot read query"):
        kb.query("red(X")
    with pytest.raises(QueryError, match="no variable"):
        kb.query("red(o1)")
    with pytest.raises(ValueError, match="unknown object"):
        KnowledgeBase.from_facts(["o1"], {"o2": ["red"]})
    with pytest.raises(ValueError, match="not a logic constant"):
        KnowledgeBase.from_facts(["O1"])
    assert kb.query("blue(X)") == []  # an unknown predicate simply has no answers
