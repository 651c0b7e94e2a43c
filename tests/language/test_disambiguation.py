"""Disambiguation trees: the rules, the optimal search, the bound, and the thesis measure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mirrorsim.experiments.disambiguation import random_scene
from mirrorsim.language.disambiguation import (
    Leaf,
    Node,
    Question,
    build_tree,
    entropy_bound,
    expected_questions,
    leaves,
    questions_from_kb,
    tree_to_json,
    walk,
)
from mirrorsim.language.kb import KnowledgeBase


def q(name, yes, words=3, ambiguity=0):
    return Question(f"{name}(X)", f"Is it {name}?", frozenset(yes), words, ambiguity)


def brute_force_optimum(cands, questions):
    """Least expected questions (uniform), by plain recursion over every question order."""

    def rec(s):
        if len(s) <= 1:
            return 0.0
        best = math.inf
        for qu in questions:
            yes, no = s & qu.yes, s - qu.yes
            if yes and no:
                best = min(best, 1.0 + (len(yes) * rec(yes) + len(no) * rec(no)) / len(s))
        return 0.0 if best == math.inf else best

    return rec(frozenset(cands))


@pytest.mark.parametrize("seed", range(6))
def test_optimal_tree_is_optimal_and_above_the_bound(seed):
    rng = np.random.default_rng(seed)
    kb = random_scene(rng, 6)
    cands = list(kb.objects)
    qs = questions_from_kb(kb, relations=False)
    opt = build_tree(cands, qs, "optimal")
    assert expected_questions(opt) == pytest.approx(brute_force_optimum(cands, qs), abs=1e-12)
    for rule in ("thesis", "information"):
        assert expected_questions(build_tree(cands, qs, rule)) >= expected_questions(opt) - 1e-12
    if all(len(leaf.objects) == 1 for leaf in leaves(opt)):
        assert expected_questions(opt) >= entropy_bound(len(cands)) - 1e-12


def test_walk_reaches_the_referent_with_truthful_answers():
    rng = np.random.default_rng(7)
    kb = random_scene(rng, 9)
    qs = questions_from_kb(kb)
    cands = list(kb.objects)
    for rule in ("thesis", "information", "optimal"):
        tree = build_tree(cands, qs, rule)
        for target in cands:
            found, asked = walk(tree, lambda question, t=target: t in question.yes)
            assert target in found
            assert all((target in qu.yes) == ans for qu, ans in asked)


def test_thesis_measure_by_hand():
    """Four candidates; 'a' splits 2/2, 'b' splits 1/3. Hand-computed measures decide."""
    cands = ["o1", "o2", "o3", "o4"]
    a = q("a", {"o1", "o2"})
    b = q("b", {"o1"})
    c = q("c", {"o1", "o3"})
    # Root candidates: for question a, yes={o1,o2}, no={o3,o4}; open questions b, c.
    # yes group: <b>=1, <c>=1 -> H=1 bit; no group: b splits nothing ({o3,o4} all no), c: <c>=1 -> H=0.
    # measure(a) = 2/2*0 + 2/2*1 = 1 (+ cost). For b: yes={o1}, no={o2,o3,o4}: yes group has no
    # splitting question (H=0); no group: a splits (<a>=1), c splits (<c>=1) -> H=1;
    # measure(b) = 3/1*H(no) + 1/3*H(yes) = 3. For c: symmetric to a -> 1. Ties go to the first.
    tree = build_tree(cands, [a, b, c], "thesis", word_cost=0.0, ambiguity_cost=0.0)
    assert isinstance(tree, Node) and tree.question.atom == "a(X)"
    # a longer question loses the tie once words cost something
    tree = build_tree(cands, [q("a", {"o1", "o2"}, words=6), b, c], "thesis", word_cost=0.1)
    assert tree.question.atom == "c(X)"


def test_information_rule_uses_the_prior():
    cands = ["o1", "o2", "o3", "o4"]
    a = q("a", {"o1", "o2"})
    b = q("b", {"o1"})
    uniform = build_tree(cands, [b, a], "information")
    assert uniform.question.atom == "a(X)"
    skewed = build_tree(
        cands, [b, a], "information", prior={"o1": 0.7, "o2": 0.1, "o3": 0.1, "o4": 0.1}
    )
    assert skewed.question.atom == "b(X)"
    assert expected_questions(
        skewed, {"o1": 0.7, "o2": 0.1, "o3": 0.1, "o4": 0.1}
    ) < expected_questions(uniform, {"o1": 0.7, "o2": 0.1, "o3": 0.1, "o4": 0.1})
    assert entropy_bound({"a": 0.5, "b": 0.5}) == pytest.approx(1.0)


def test_unsplittable_candidates_stay_in_one_leaf_and_json():
    kb = KnowledgeBase.from_facts(
        ["o1", "o2", "o3"], {"o1": ["red"], "o2": ["red"], "o3": ["blue"]}
    )
    tree = build_tree(list(kb.objects), questions_from_kb(kb), "thesis")
    assert sorted(len(leaf.objects) for leaf in leaves(tree)) == [1, 2]
    js = tree_to_json(tree)
    assert js["question"] in ("Is it red?", "Is it blue?") and "yes" in js and "no" in js
    assert build_tree(["o1"], [], "thesis") == Leaf(("o1",))
    with pytest.raises(ValueError, match="unknown rule"):
        build_tree(["o1", "o2"], [], "best")
    with pytest.raises(ValueError, match="no candidates"):
        build_tree([], [], "thesis")


def test_relational_questions_describe_the_landmark():
    kb = KnowledgeBase.from_facts(
        ["o1", "o2", "o3"],
        {"o1": ["red", "circle"], "o2": ["green", "circle"], "o3": ["yellow", "square"]},
        [("left_of", "o1", "o3"), ("left_of", "o2", "o3")],
    )
    texts = {qu.text: qu for qu in questions_from_kb(kb)}
    qu = texts["Is it left of the yellow square?"]
    assert qu.yes == {"o1", "o2"} and qu.ambiguity == 0
