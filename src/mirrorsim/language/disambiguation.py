"""Disambiguation trees: yes/no questions that single out the referent (thesis 4.4).

When a query has several answers, the robot asks yes/no questions about the candidates'
properties ("Is it blue?") and relations to other objects ("Is it left of the green
circle?"). A disambiguation tree is a decision tree over the candidates: interior nodes
are questions (the yes branch first), leaves hold the candidates that remain.

Three rules choose the questions:

``"thesis"``
    The greedy entropy measure of 4.4, minimised over the questions ``q`` that split the
    node's candidates into a yes group (N1) and a no group (N0)::

        N0/N1 H(X0) + N1/N0 H(X1) + C(q)

    where ``X_i`` is a random variable over the questions still open in group ``i`` with
    ``p(X_i = j) = <j> / sum_k <k>`` (``<j>`` = number of objects of the group answering
    yes to question j; ERRATA: counts, not probabilities, in the denominator) and ``C(q)`` is
    the cost of the question's length in words and of its own ambiguity. As the ERRATA
    notes, the weights N0/N1 and N1/N0 are the thesis's, not the usual N0/N and N1/N. We
    read "the possible questions Q_i" as the open questions that split group ``i`` (a
    question every object of the group answers the same way cannot help there), so a
    resolved group has zero entropy.
``"information"``
    The standard rule: maximise the expected information gain about the referent, i.e.
    minimise the expected entropy of the referent after the answer,
    ``sum_i P(answer i) H(referent | answer i)`` under the candidates' prior.
``"optimal"``
    The tree with the least expected number of questions, by exhaustive search with
    memoisation over candidate subsets (small scenes only).
``"balanced"``
    The tree with the fewest questions on its longest path, then the least expected number
    of questions, then the least cost C(q) (exhaustive, memoised, small scenes only). When
    the questions can halve every group it asks at most ``ceil(log2 N)`` questions; the
    dialogue uses it, with "is it this one?" among the questions, so that a person is never
    asked more than that.

The expected number of questions of any tree is at least the entropy of the prior over
the candidates, ``log2(N)`` for N equally likely candidates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, Literal

import numpy as np

from mirrorsim.language.kb import KnowledgeBase

__all__ = [
    "Question",
    "Leaf",
    "Node",
    "Tree",
    "questions_from_kb",
    "build_tree",
    "expected_questions",
    "depth",
    "leaves",
    "entropy_bound",
    "tree_to_json",
    "walk",
    "draw_tree",
]

Rule = Literal["thesis", "information", "optimal", "balanced"]


@dataclass(frozen=True)
class Question:
    """A yes/no question about the referent.

    Attributes
    ----------
    atom : str
        The logic form, e.g. ``"blue(X)"`` or ``"left_of(X, o2)"``.
    text : str
        The question in words, e.g. ``"Is it left of the green circle?"``.
    yes : frozenset of str
        The objects (of the whole scene) for which the answer is yes.
    words : int
        Length of the question in words (its cost of encoding).
    ambiguity : int
        How many other objects the landmark phrase could also denote (0 when the question
        names no landmark or its landmark is unique): the question's own ambiguity.
    """

    atom: str
    text: str
    yes: frozenset[str]
    words: int
    ambiguity: int = 0

    def cost(self, word_cost: float, ambiguity_cost: float) -> float:
        return word_cost * self.words + ambiguity_cost * self.ambiguity


@dataclass(frozen=True)
class Leaf:
    """The candidates left at the end of a path (one when the referent is resolved)."""

    objects: tuple[str, ...]


@dataclass(frozen=True)
class Node:
    """A question with its yes and no subtrees."""

    question: Question
    yes: Tree
    no: Tree


Tree = Leaf | Node


def _phrase(words: Sequence[str]) -> str:
    return " ".join(w.replace("_", " ") for w in words)


def _describe(kb: KnowledgeBase, obj: str) -> tuple[str, int]:
    """A noun phrase for ``obj`` from its attributes, and how many others it also fits."""
    attrs = kb.attributes_of(obj)
    text = "the " + (_phrase(attrs) if attrs else "object")
    fits = [o for o in kb.objects if set(attrs) <= set(kb.attributes_of(o))]
    return text, len(fits) - 1


def questions_from_kb(
    kb: KnowledgeBase,
    *,
    relations: bool = True,
    relation_words: Mapping[str, str] | None = None,
) -> list[Question]:
    """Every yes/no question the knowledge base can answer about any object.

    Parameters
    ----------
    kb : KnowledgeBase
    relations : bool
        Also ask about spatial relations to each landmark object.
    relation_words : mapping, optional
        How to say a relation predicate (default: its name with ``_`` as spaces, so
        ``left_of`` is "left of").
    """
    out: list[Question] = []
    preds = kb.predicates()
    for p in sorted(q for q, a in preds.items() if a == 1):
        yes = frozenset(o for o in kb.objects if p in kb.attributes_of(o))
        out.append(Question(f"{p}(X)", f"Is it {_phrase([p])}?", yes, words=3))
    if relations:
        words = dict(relation_words or {})
        for r in sorted(q for q, a in preds.items() if a == 2):
            rel = words.get(r, _phrase([r]))
            for lm in kb.objects:
                yes = frozenset(a for p, a, b in kb.relations if p == r and b == lm)
                if not yes:
                    continue
                np_text, amb = _describe(kb, lm)
                text = f"Is it {rel} {np_text}?"
                out.append(
                    Question(f"{r}(X, {lm})", text, yes, words=len(text.split()), ambiguity=amb)
                )
    return out


def _entropy_of_counts(counts: np.ndarray) -> float:
    total = counts.sum()
    if total <= 0:
        return 0.0
    p = counts[counts > 0] / total
    return float(-(p * np.log2(p)).sum())


def _prob(objects: frozenset[str], prior: Mapping[str, float]) -> float:
    return float(sum(prior[o] for o in objects))


def _entropy_of(objects: frozenset[str], prior: Mapping[str, float]) -> float:
    mass = _prob(objects, prior)
    if mass <= 0:
        return 0.0
    p = np.array([prior[o] / mass for o in objects if prior[o] > 0])
    return float(-(p * np.log2(p)).sum())


def build_tree(
    candidates: Sequence[str],
    questions: Sequence[Question],
    rule: Rule = "thesis",
    *,
    prior: Mapping[str, float] | None = None,
    word_cost: float = 0.02,
    ambiguity_cost: float = 0.5,
    max_optimal: int = 14,
) -> Tree:
    """The disambiguation tree for ``candidates`` by the given rule.

    Parameters
    ----------
    candidates : the answers of the ambiguous query
    questions : the questions available (see :func:`questions_from_kb`)
    rule : ``"thesis"``, ``"information"`` or ``"optimal"``
    prior : probability of each candidate (default uniform); used by the information and
        optimal rules and by :func:`expected_questions`
    word_cost, ambiguity_cost : float
        Weights of the cost term C(q) of the thesis's measure (per word; per other object
        that the question's landmark phrase also fits).
    max_optimal : int
        The exhaustive search refuses more candidates than this.

    Returns
    -------
    Tree
        A :class:`Leaf` when no question splits the candidates.
    """
    cands = tuple(dict.fromkeys(candidates))
    if not cands:
        raise ValueError("no candidates to disambiguate")
    pri = _normalised_prior(cands, prior)
    if rule in ("optimal", "balanced"):
        if len(cands) > max_optimal:
            raise ValueError(
                f"{rule} search over {len(cands)} candidates refused (max {max_optimal})"
            )
        if rule == "balanced":
            return _balanced(
                frozenset(cands), tuple(questions), pri, cands, word_cost, ambiguity_cost
            )
        return _optimal(frozenset(cands), tuple(questions), pri, cands)
    if rule not in ("thesis", "information"):
        raise ValueError(
            f"unknown rule {rule!r}: expected 'thesis', 'information', 'optimal' or 'balanced'"
        )
    return _greedy(
        frozenset(cands), tuple(questions), frozenset(), rule, pri, cands, word_cost, ambiguity_cost
    )


def _normalised_prior(cands: Sequence[str], prior: Mapping[str, float] | None) -> dict[str, float]:
    if prior is None:
        return {c: 1.0 / len(cands) for c in cands}
    w = np.array([max(float(prior.get(c, 0.0)), 0.0) for c in cands])
    if not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError("prior must give the candidates finite, non-negative mass, not all zero")
    w = w / w.sum()
    return dict(zip(cands, w, strict=True))


def _order(objs: frozenset[str], order: Sequence[str]) -> tuple[str, ...]:
    return tuple(o for o in order if o in objs)


def _splits(objs: frozenset[str], q: Question) -> bool:
    n1 = len(objs & q.yes)
    return 0 < n1 < len(objs)


def _greedy(objs, questions, used, rule, prior, order, word_cost, ambiguity_cost) -> Tree:
    open_qs = [q for q in questions if q.atom not in used and _splits(objs, q)]
    if len(objs) <= 1 or not open_qs:
        return Leaf(_order(objs, order))
    best, best_score = None, math.inf
    for q in open_qs:
        yes, no = objs & q.yes, objs - q.yes
        if rule == "thesis":
            rest = [r for r in questions if r.atom not in used and r.atom != q.atom]
            h = []
            for group in (no, yes):
                counts = np.array(
                    [len(group & r.yes) for r in rest if _splits(group, r)], dtype=float
                )
                h.append(_entropy_of_counts(counts))
            n0, n1 = len(no), len(yes)
            score = n0 / n1 * h[0] + n1 / n0 * h[1] + q.cost(word_cost, ambiguity_cost)
        else:
            mass = _prob(objs, prior)
            score = sum(_prob(g, prior) / mass * _entropy_of(g, prior) for g in (yes, no))
        if score < best_score - 1e-12:
            best, best_score = q, score
    used2 = used | {best.atom}
    return Node(
        best,
        _greedy(objs & best.yes, questions, used2, rule, prior, order, word_cost, ambiguity_cost),
        _greedy(objs - best.yes, questions, used2, rule, prior, order, word_cost, ambiguity_cost),
    )


def _optimal(objs: frozenset[str], questions: tuple[Question, ...], prior, order) -> Tree:
    @cache
    def best(s: frozenset[str]) -> tuple[float, int]:
        """(expected questions from here, in units of the mass of s; index of the question)."""
        if len(s) <= 1:
            return 0.0, -1
        mass = _prob(s, prior)
        result = (0.0, -1)
        best_cost = math.inf
        for i, q in enumerate(questions):
            if not _splits(s, q):
                continue
            yes, no = s & q.yes, s - q.yes
            cost = mass + best(yes)[0] + best(no)[0]
            if cost < best_cost - 1e-12:
                best_cost, result = cost, (cost, i)
        return result if result[1] >= 0 else (0.0, -1)

    return _build(objs, questions, order, lambda s: best(s)[1])


def _balanced(
    objs: frozenset[str], questions: tuple[Question, ...], prior, order, word_cost, ambiguity_cost
) -> Tree:
    """Least depth, then least expected questions, then least cost (lexicographic)."""

    @cache
    def best(s: frozenset[str]) -> tuple[tuple[int, float, float], int]:
        if len(s) <= 1:
            return (0, 0.0, 0.0), -1
        mass = _prob(s, prior)
        result: tuple[tuple[int, float, float], int] = ((0, 0.0, 0.0), -1)
        best_key = (math.inf, math.inf, math.inf)
        for i, q in enumerate(questions):
            if not _splits(s, q):
                continue
            (dy, ey, cy), _ = best(s & q.yes)
            (dn, en, cn), _ = best(s - q.yes)
            key = (
                1 + max(dy, dn),
                mass + ey + en,
                q.cost(word_cost, ambiguity_cost) + cy + cn,
            )
            if key < tuple(b - 1e-12 for b in best_key):
                best_key, result = key, (key, i)
        return result

    return _build(objs, questions, order, lambda s: best(s)[1])


def _build(objs: frozenset[str], questions, order, choose) -> Tree:
    """The tree that asks ``questions[choose(s)]`` at each group ``s`` (a leaf at -1)."""
    i = choose(objs)
    if i < 0:
        return Leaf(_order(objs, order))
    q = questions[i]
    return Node(
        q,
        _build(objs & q.yes, questions, order, choose),
        _build(objs - q.yes, questions, order, choose),
    )


def depth(tree: Tree) -> int:
    """The number of questions on the tree's longest path."""
    return max(d for _, d in _leaves(tree))


def _leaves(tree: Tree, depth: int = 0):
    if isinstance(tree, Leaf):
        yield tree, depth
    else:
        yield from _leaves(tree.yes, depth + 1)
        yield from _leaves(tree.no, depth + 1)


def leaves(tree: Tree) -> list[Leaf]:
    """The leaves of a tree, yes branches first."""
    return [leaf for leaf, _ in _leaves(tree)]


def expected_questions(tree: Tree, prior: Mapping[str, float] | None = None) -> float:
    """Mean number of questions to reach the referent, under ``prior`` (default uniform)."""
    leaves = list(_leaves(tree))
    objs = [o for leaf, _ in leaves for o in leaf.objects]
    pri = _normalised_prior(objs, prior)
    return float(sum(pri[o] * d for leaf, d in leaves for o in leaf.objects))


def entropy_bound(n_or_prior: int | Mapping[str, float]) -> float:
    """Lower bound on the expected number of yes/no questions: ``log2 N`` or ``H(prior)``."""
    if isinstance(n_or_prior, int):
        return math.log2(n_or_prior) if n_or_prior > 0 else 0.0
    p = np.array([v for v in n_or_prior.values() if v > 0], dtype=float)
    p = p / p.sum()
    return float(-(p * np.log2(p)).sum())


def tree_to_json(tree: Tree) -> dict[str, Any]:
    """The tree as nested JSON: ``{"question", "atom", "yes", "no"}`` or ``{"objects"}``."""
    if isinstance(tree, Leaf):
        return {"objects": list(tree.objects)}
    return {
        "question": tree.question.text,
        "atom": tree.question.atom,
        "yes": tree_to_json(tree.yes),
        "no": tree_to_json(tree.no),
    }


def walk(tree: Tree, answer) -> tuple[tuple[str, ...], list[tuple[Question, bool]]]:
    """Follow the tree, asking ``answer(question) -> bool`` at each node.

    Returns the candidates at the leaf reached and the questions asked with their answers.
    """
    asked: list[tuple[Question, bool]] = []
    node = tree
    while isinstance(node, Node):
        a = bool(answer(node.question))
        asked.append((node.question, a))
        node = node.yes if a else node.no
    return node.objects, asked


def draw_tree(tree: Tree, ax, labels: Mapping[str, str] | None = None, title: str = "") -> None:
    """Draw a disambiguation tree on matplotlib axes, yes branch to the left (Fig. 4.7-4.8)."""
    labels = dict(labels or {})
    leaves = list(_leaves(tree))
    depth = max(d for _, d in leaves) if leaves else 0
    xs: dict[int, float] = {}
    counter = iter(range(len(leaves)))

    def place(node: Tree, d: int) -> float:
        if isinstance(node, Leaf):
            x = float(next(counter))
        else:
            x = 0.5 * (place(node.yes, d + 1) + place(node.no, d + 1))
        xs[id(node)] = x
        return x

    place(tree, 0)

    def draw(node: Tree, d: int) -> None:
        x, y = xs[id(node)], -d
        if isinstance(node, Leaf):
            text = "\n".join(labels.get(o, o) for o in node.objects) or "(none)"
            ax.text(
                x,
                y,
                text,
                ha="center",
                va="center",
                fontsize=8,
                bbox={
                    "boxstyle": "round",
                    "fc": "#e8f4e8" if len(node.objects) == 1 else "#f8e0e0",
                },
            )
            return
        for child, lab in ((node.yes, "yes"), (node.no, "no")):
            cx, cy = xs[id(child)], -(d + 1)
            ax.plot([x, cx], [y, cy], color="0.5", lw=1, zorder=0)
            ax.text(0.5 * (x + cx), 0.5 * (y + cy), lab, fontsize=7, color="0.3", ha="center")
            draw(child, d + 1)
        ax.text(
            x,
            y,
            node.question.text,
            ha="center",
            va="center",
            fontsize=8,
            bbox={"boxstyle": "round", "fc": "#dde8f8"},
        )

    draw(tree, 0)
    ax.set_xlim(-0.8, max(len(leaves) - 0.2, 0.8))
    ax.set_ylim(-depth - 0.6, 0.6)
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=10)
