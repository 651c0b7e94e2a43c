"""When and what the robot asks in the dialogue (thesis 4.4, issue 8): the value of a
question against its cost, and the last-resort tree of "is it one of these?" questions.

:func:`worth_asking` decides whether yes/no questions are worth asking before acting;
:func:`ranked` orders the candidates; :func:`halving_tree` and
:func:`candidate_questions` give the questions
:mod:`mirrorsim.language.dialogue` (which re-exports :func:`worth_asking` and :data:`SURE`)
builds its disambiguation tree from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mirrorsim.language.disambiguation import Leaf, Node, Question, Tree

__all__ = [
    "SURE",
    "PLAUSIBLE",
    "MAX_ASKED",
    "worth_asking",
    "halving_tree",
    "candidate_questions",
    "ranked",
]

#: The default ``sure``: the robot asks only where a question raises its chance of acting on
#: the right object by more than ``1 - sure`` (the cost of a question, counted in wrong
#: actions: a wrong action costs the person a correction and the robot an undo and a redo,
#: about four exchanges where a question is one). See :func:`worth_asking`.
SURE = 0.75

#: Candidates less probable than this share of the best one are not asked about (on
#: formal_edge's ambiguous commands the target had at least 0.25 of the best's probability,
#: the objects the words do not fit about 0.02).
PLAUSIBLE = 0.1
#: The most candidates the question tree is built over (the most probable ones).
MAX_ASKED = 10


def halving_tree(lang: Any, cands: Sequence[Any]) -> Tree:
    """A tree of "is it one of these?" questions, each about the more probable half.

    The last resort when no attribute or relation halves the candidates: pointing at a group
    is a yes/no question about any subset, so ``ceil(log2 n)`` questions always suffice.
    """
    if len(cands) == 1:
        return Leaf((cands[0].index,))
    half = cands[: (len(cands) + 1) // 2]
    if len(half) == 1:
        text = f"Is it {lang.name(half[0].index)}?"
        atom = f"this({half[0].index})"
    else:
        text = "Is it one of these: " + ", ".join(lang.name(c.index) for c in half) + "?"
        atom = "among(" + ",".join(str(c.index) for c in half) + ")"
    q = Question(atom, text, frozenset(c.index for c in half), len(text.split()))
    return Node(q, halving_tree(lang, half), halving_tree(lang, cands[len(half) :]))


def candidate_questions(lang: Any, cands: Sequence[Any]):
    """ "Is it this one?" about each candidate, and the language's own questions."""
    qs = [
        Question(f"this({c.index})", f"Is it {lang.name(c.index)}?", frozenset({c.index}), 3)
        for c in cands
    ]
    about: dict[str, Mapping[str, Any]] = {}
    more = getattr(lang, "questions", None)
    if callable(more):
        for q, info in more():
            qs.append(q)
            about[q.atom] = info
    return qs, about


def worth_asking(probabilities: Sequence[float], sure: float = SURE) -> bool:
    """Whether yes/no questions are worth their cost before acting (the value of information).

    Acting on the most probable object now is right with probability ``p1``. After ``k``
    questions there are at most ``2**k`` answers, each followed by acting on one object, so
    the chance of acting right is at most ``S_k``, the sum of the ``2**k`` largest
    probabilities, and asking about groups ("is it one of these?", most probable first)
    reaches it. For ``k = 1`` the gain ``S_1 - p1`` is the runner-up's probability ``p2``.
    Each question costs ``1 - sure`` wrong actions, so questions are worth asking when some
    ``k`` has ``S_k - p1 > k (1 - sure)``. A command that fits one object (the rest of the
    probability small) gets no question however that rest is spread; one that fits several
    about equally does.

    Parameters
    ----------
    probabilities : sequence of float, length n
        The candidates' probabilities (any order; normalised here; negatives count as 0).
    sure : float
        In (0, 1]; a question costs ``1 - sure`` wrong actions.

    Returns
    -------
    bool
        True iff ``max_k (S_k - p1 - k (1 - sure)) > 0``, ``k = 1 .. ceil(log2 n)``.
    """
    p = np.clip(np.asarray(probabilities, dtype=float), 0.0, None)
    if p.size < 2:
        return False
    total = p.sum()
    if not np.isfinite(total) or total <= 0:
        return True  # nothing singles one out
    top = np.cumsum(np.sort(p / total)[::-1])
    cost = 1.0 - sure
    ks = np.arange(1, math.ceil(math.log2(p.size)) + 1)
    gain = top[np.minimum(2**ks, p.size) - 1] - top[0] - ks * cost
    return bool(gain.max() > 1e-12)


def ranked(cands: Sequence[Any]) -> tuple[Any, ...]:
    """Candidates (``index``, ``probability``) most probable first, probabilities normalised
    (negatives as 0; uniform when none is positive or one is not finite)."""
    p = np.array([max(c.probability, 0.0) for c in cands], dtype=float)
    p = (
        np.full(len(cands), 1.0 / len(cands))
        if p.sum() <= 0 or not np.isfinite(p).all()
        else p / p.sum()
    )
    ranked = sorted(zip(cands, p, strict=True), key=lambda cp: -cp[1])
    return tuple(c._replace(probability=float(q)) for c, q in ranked)
