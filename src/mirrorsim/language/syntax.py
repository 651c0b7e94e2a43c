"""Syntactic constraints (thesis 4.3.3): an automaton over semantic classes and a parser.

The trained HMM of 4.3.2 gives transition probabilities between semantic classes (colour,
shape, size, ungrounded, ...), start probabilities and end probabilities. The
:class:`Automaton` keeps the transitions, starts and ends whose probability reaches
``min_prob``: a finite-state automaton whose states are the classes, which accepts the class
sequences of object phrases such as "the red circle" (ungrounded, colour, shape).

:func:`parse` is the deterministic parser of 4.3.3-4.3.4: scanning left to right it takes at
each position the longest span that the automaton accepts, that holds at least one grounded
word and no grounded class twice (one colour, one shape, one size per object: the mutual
exclusion bias of 4.1), and calls it an object phrase; words that start no phrase are
collected as the relation phrase between two object phrases. Words the lexicon does not know
(``UNKNOWN``), such as the spatial terms before they are learned, can never be inside an
object phrase.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.language.association import UNGROUNDED

__all__ = ["UNKNOWN", "Automaton", "Phrase", "Parse", "automaton_from_hmm", "parse", "word_classes"]

#: Class of a word the lexicon has never seen.
UNKNOWN = "unknown"


@dataclass(frozen=True)
class Automaton:
    """A finite-state automaton over semantic classes (thesis 4.3.3).

    Attributes
    ----------
    classes : tuple of str
        The states.
    transitions : Mapping[str, Mapping[str, float]]
        ``transitions[a][b]``: probability of class b after class a (kept edges only).
    start : Mapping[str, float]
        Classes a phrase may start with, with their probability.
    end : Mapping[str, float]
        Classes a phrase may end with, with the probability of ending there.
    """

    classes: tuple[str, ...]
    transitions: Mapping[str, Mapping[str, float]]
    start: Mapping[str, float]
    end: Mapping[str, float]
    grounded: tuple[str, ...] = field(default=())

    def accepts(self, seq: Sequence[str]) -> bool:
        """Whether the class sequence is a path from a start class to an end class."""
        if not seq or seq[0] not in self.start or seq[-1] not in self.end:
            return False
        return all(b in self.transitions.get(a, {}) for a, b in zip(seq[:-1], seq[1:], strict=True))

    def prefix_ok(self, seq: Sequence[str]) -> bool:
        """Whether the class sequence can be extended to an accepted one (is a valid prefix)."""
        if not seq or seq[0] not in self.start:
            return False
        return all(b in self.transitions.get(a, {}) for a, b in zip(seq[:-1], seq[1:], strict=True))

    def to_json(self) -> dict[str, Any]:
        return {
            "classes": list(self.classes),
            "transitions": {a: dict(b) for a, b in self.transitions.items()},
            "start": dict(self.start),
            "end": dict(self.end),
            "grounded": list(self.grounded),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> Automaton:
        return cls(
            tuple(obj["classes"]),
            {a: {b: float(p) for b, p in d.items()} for a, d in obj["transitions"].items()},
            {a: float(p) for a, p in obj["start"].items()},
            {a: float(p) for a, p in obj["end"].items()},
            tuple(obj.get("grounded", ())),
        )


def automaton_from_hmm(
    classes: Sequence[str], start: np.ndarray, trans: np.ndarray, min_prob: float = 0.02
) -> Automaton:
    """Build the automaton from a trained HMM (``start`` (K,), ``trans`` (K, K + 1)).

    Edges, starts and ends with probability below ``min_prob`` are dropped.
    """
    k = len(classes)
    start = np.asarray(start, dtype=float)
    trans = np.asarray(trans, dtype=float)
    if start.shape != (k,) or trans.shape != (k, k + 1):
        raise ValueError(
            f"expected start ({k},) and trans ({k}, {k + 1}), found {start.shape} and {trans.shape}"
        )
    edges = {
        classes[i]: {classes[j]: float(trans[i, j]) for j in range(k) if trans[i, j] >= min_prob}
        for i in range(k)
    }
    st = {classes[i]: float(start[i]) for i in range(k) if start[i] >= min_prob}
    en = {classes[i]: float(trans[i, k]) for i in range(k) if trans[i, k] >= min_prob}
    grounded = tuple(c for c in classes if c not in (UNGROUNDED, UNKNOWN))
    return Automaton(tuple(classes), edges, st, en, grounded)


class Phrase(NamedTuple):
    """A span of an utterance: ``words[start:stop]``, with the class of each word."""

    start: int
    stop: int
    words: tuple[str, ...]
    classes: tuple[str, ...]


class Parse(NamedTuple):
    """Object phrases and the words between them.

    Attributes
    ----------
    objects : tuple of Phrase
        Object phrases in utterance order.
    relation : tuple of str
        The words between the first and the second object phrase (empty if fewer than two).
    other : tuple of int
        Positions of words in no object phrase.
    """

    objects: tuple[Phrase, ...]
    relation: tuple[str, ...]
    other: tuple[int, ...]


def word_classes(words: Sequence[str], lexicon_classes: Mapping[str, str]) -> tuple[str, ...]:
    """The semantic class of each word (``UNKNOWN`` for words not in the mapping)."""
    return tuple(lexicon_classes.get(w, UNKNOWN) for w in words)


def parse(words: Sequence[str], classes: Sequence[str], automaton: Automaton) -> Parse:
    """Deterministic longest-match parse into object phrases (thesis 4.3.3-4.3.4).

    Parameters
    ----------
    words : sequence of str
    classes : sequence of str
        The class of each word (:func:`word_classes`).
    automaton : Automaton

    Returns
    -------
    Parse
    """
    if len(words) != len(classes):
        raise ValueError(
            f"expected one class per word, found {len(words)} words and {len(classes)} classes"
        )
    grounded = set(automaton.grounded)
    n = len(words)
    phrases: list[Phrase] = []
    other: list[int] = []
    i = 0
    while i < n:
        best = -1
        seen: set[str] = set()
        has_grounded = False
        for k in range(i, n):
            c = classes[k]
            if c == UNKNOWN or (c in grounded and c in seen):
                break
            if not automaton.prefix_ok(classes[i : k + 1]):
                break
            if c in grounded:
                seen.add(c)
                has_grounded = True
            if has_grounded and automaton.accepts(classes[i : k + 1]):
                best = k
        if best >= 0:
            phrases.append(
                Phrase(i, best + 1, tuple(words[i : best + 1]), tuple(classes[i : best + 1]))
            )
            i = best + 1
        else:
            other.append(i)
            i += 1
    relation: tuple[str, ...] = ()
    if len(phrases) >= 2:
        relation = tuple(words[phrases[0].stop : phrases[1].start])
    return Parse(tuple(phrases), relation, tuple(other))
