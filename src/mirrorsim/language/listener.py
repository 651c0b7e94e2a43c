"""A rule-based listener that reads words by a teacher's true meanings (thesis 4.5.3).

The listener shares no code with the learner or the describer: it reads each word of a
description by the teacher's true meanings (:func:`read_by_meanings`), keeps the objects whose
true categories (kind, colour, size) fit the target's words, and checks a relation by the
direction from the landmark within :data:`LISTENER_DEG` of the relation's axis
(:func:`~mirrorsim.language.teacher.relation_between`). It is the judge of the describing and
understanding experiments (Tables 4.2 and 4.3) and the project teacher's listener in
:data:`mirrorsim.language.evaluation.PROJECT`.

Objects are given as mappings with the keys ``"colour"``, ``"shape"``, ``"size"`` (category
names) and ``"xy"`` (the centre, shape (2,)), as in a teacher style's ``tests.jsonl``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["LISTENER_DEG", "listener", "matching", "read_by_meanings", "singles_out"]

#: The channels a description's object words name, with the object key each is checked on.
_CHANNEL_ATTR = {"colour": "colour", "shape": "shape", "size": "size"}

#: The listener accepts a relation within this angle of its axis (the project's teacher uses
#: one only within 30 degrees).
LISTENER_DEG = 45.0


def read_by_meanings(
    words: Sequence[str], meanings: Mapping[str, Mapping[str, Any]] | None = None
) -> tuple[dict[str, str], str | None, dict[str, str]]:
    """Read words by true meanings: (target categories, relation, landmark categories).

    Parameters
    ----------
    words : sequence of str
        The tokens of a description.
    meanings : mapping word -> {"channel", "category"}, optional
        Default: the project teacher's :func:`~mirrorsim.language.teacher.word_meanings`.

    Returns
    -------
    (dict, str or None, dict)
        ``{channel: category}`` of the object words before the first spatial word (all of
        them without one), the first spatial word's category, and the object words after the
        last spatial word.
    """
    if meanings is None:
        from mirrorsim.language.teacher import word_meanings

        meanings = word_meanings()
    rel_pos = [
        i for i, w in enumerate(words) if (meanings.get(w) or {}).get("channel") == "spatial"
    ]

    def cats(ws: Sequence[str]) -> dict[str, str]:
        out: dict[str, str] = {}
        for w in ws:
            m = meanings.get(w) or {}
            if m.get("channel") in _CHANNEL_ATTR:
                out[str(m["channel"])] = str(m["category"])
        return out

    if not rel_pos:
        return cats(words), None, {}
    return (
        cats(words[: rel_pos[0]]),
        meanings[words[rel_pos[0]]]["category"],
        cats(words[rel_pos[-1] + 1 :]),
    )


def _fits(obj: Mapping[str, Any], wanted: Mapping[str, str]) -> bool:
    return all(obj.get(_CHANNEL_ATTR[ch]) == cat for ch, cat in wanted.items())


def matching(
    objects: Sequence[Mapping[str, Any]], utterance: str, max_deg: float = LISTENER_DEG
) -> list[int]:
    """The objects a description fits by the teacher's true meanings, in object order.

    Parameters
    ----------
    objects : sequence of mapping
        Each with ``"colour"``, ``"shape"``, ``"size"`` and ``"xy"`` (shape (2,)).
    utterance : str
    max_deg : float
        A relation holds when the direction from the landmark is within this angle of its axis.

    Returns
    -------
    list of int
        The objects whose categories fit the target's words and, for a relational
        description, that stand in the relation to some other object fitting the landmark's.
    """
    from mirrorsim.language.features import tokenize
    from mirrorsim.language.teacher import relation_between

    target, rel, landmark = read_by_meanings(tokenize(utterance))
    cand = [a for a, o in enumerate(objects) if _fits(o, target)]
    if rel is None:
        return cand
    return [
        a
        for a in cand
        if any(
            b != a
            and _fits(objects[b], landmark)
            and relation_between(objects[a]["xy"], objects[b]["xy"], max_deg) == rel
            for b in range(len(objects))
        )
    ]


def _true_objects(scene: Any) -> list[dict[str, Any]]:
    """The scene's objects by their true categories and centres."""
    return [
        {"colour": o.colour, "shape": o.kind, "size": o.size, "xy": o.center} for o in scene.objects
    ]


def singles_out(utterance: str, scene: Any) -> bool:
    """Whether the description fits exactly one object of the scene, by the true meanings.

    Parameters
    ----------
    utterance : str
    scene : mirrorsim.language.scene.Scene
        Ground truth: kinds, colours, sizes, centres.
    """
    return len(matching(_true_objects(scene), utterance)) == 1


def listener(
    utterance: str,
    scene: Any,
    rng: np.random.Generator,
    *,
    miss: float = 0.03,
    jitter: float = 4.0,
) -> int:
    """The object an independent, rule-based listener picks for ``utterance`` in ``scene``.

    The listener sees the true categories of the objects, each misperceived with probability
    ``miss``, and their centres with pixel noise, and guesses among the objects that fit when
    several do (among those that fit the most of the target's words when none fits all).

    Parameters
    ----------
    utterance : str
    scene : mirrorsim.language.scene.Scene
        Ground truth: kinds, colours, sizes, centres.
    rng : numpy.random.Generator
    miss : probability of misperceiving each category of each object
    jitter : standard deviation of the perceived centres, pixels

    Returns
    -------
    int
        The chosen object (a guess among the best-fitting ones).
    """
    from mirrorsim.language.features import tokenize
    from mirrorsim.language.scene import COLOURS, SHAPE_KINDS, SIZES

    options = {"colour": tuple(COLOURS), "shape": SHAPE_KINDS, "size": tuple(SIZES)}
    seen = []
    for true in _true_objects(scene):
        obj = {ch: true[ch] for ch in _CHANNEL_ATTR}
        for ch, val in true.items():
            if ch in options and rng.random() < miss:
                obj[ch] = str(rng.choice([v for v in options[ch] if v != val]))
        seen.append(obj)
    xy = np.array([o.center for o in scene.objects]) + jitter * rng.normal(size=(len(seen), 2))
    for obj, c in zip(seen, xy, strict=True):
        obj["xy"] = c
    cand = matching(seen, utterance)
    if not cand:  # nothing fits all: the objects that fit the most of the target's words
        target, _, _ = read_by_meanings(tokenize(utterance))
        score = np.array([sum(o.get(ch) == v for ch, v in target.items()) for o in seen])
        cand = list(np.flatnonzero(score == score.max()))
    return int(rng.choice(cand))
