"""The balanced rule: fewest questions on the longest path, so a person is asked at most
ceil(log2 n) questions when the questions can halve the candidates (issue 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mirrorsim.experiments.disambiguation import random_scene
from mirrorsim.language.disambiguation import (
    Question,
    build_tree,
    depth,
    expected_questions,
    leaves,
    questions_from_kb,
    walk,
)


def brute_force_depth(cands, questions):
    """The least longest path over every tree, by plain recursion."""

    def rec(s):
        if len(s) <= 1:
            return 0
        best = math.inf
        for qu in questions:
            yes, no = s & qu.yes, s - qu.yes
            if yes and no:
                best = min(best, 1 + max(rec(yes), rec(no)))
        return 0 if best == math.inf else best

    return rec(frozenset(cands))


def this_one(objects):
    """The pointing questions "is it this one?" of the dialogue, one per object."""
    return [Question(f"is({o})", f"Is it {o}?", frozenset({o}), 3) for o in objects]


@pytest.mark.parametrize("seed", range(6))
def test_balanced_tree_has_the_least_depth_and_reaches_every_referent(seed):
    rng = np.random.default_rng(seed)
    kb = random_scene(rng, 6)
    cands = list(kb.objects)
    qs = questions_from_kb(kb, relations=False) + this_one(cands)
    tree = build_tree(cands, qs, "balanced")
    assert depth(tree) == brute_force_depth(cands, qs)
    assert all(len(leaf.objects) == 1 for leaf in leaves(tree))
    for target in cands:
        found, asked = walk(tree, lambda question, t=target: t in question.yes)
        assert found == (target,)
        assert len(asked) <= depth(tree)
    # among the shallowest trees, no more expected questions than the optimal tree needs + 1
    opt = build_tree(cands, qs, "optimal")
    assert expected_questions(tree) <= expected_questions(opt) + 1.0


def test_balanced_meets_log2_when_halving_questions_exist():
    objs = [f"o{i}" for i in range(1, 9)]
    # three binary features that halve the objects: 8 objects in 3 questions
    bits = [
        Question(f"b{k}(X)", f"bit {k}?", frozenset(o for i, o in enumerate(objs) if i >> k & 1), 3)
        for k in range(3)
    ]
    tree = build_tree(objs, bits + this_one(objs), "balanced")
    assert depth(tree) == 3 == math.ceil(math.log2(len(objs)))
    # pointing questions alone need n - 1 on the longest path
    only_points = build_tree(objs, this_one(objs), "balanced")
    assert depth(only_points) == len(objs) - 1


def test_balanced_refuses_too_many_candidates():
    objs = [f"o{i}" for i in range(1, 20)]
    with pytest.raises(ValueError, match="balanced search over 19"):
        build_tree(objs, this_one(objs), "balanced")
