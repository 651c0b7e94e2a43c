"""Reading the person's words in the dialogue (thesis 4.5.2): commands and explained words.

:func:`parse_command` splits "NAO, grasp the object to the left of the blue one!" into its
verb and its description; :func:`parse_teaching` reads "this is crimson" or "crimson is a
colour"; :func:`parse_pointing` and :func:`pointing_note` read and check a message's
gesture. They are used by :mod:`mirrorsim.language.dialogue` (which re-exports them) and
need nothing of it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any, NamedTuple

from mirrorsim.language.features import Pointing

__all__ = [
    "VERBS",
    "VERB_WITHIN",
    "Teaching",
    "parse_command",
    "parse_teaching",
    "parse_pointing",
    "pointing_note",
]

VERBS: Mapping[str, str] = {
    "point": "point",
    "show": "point",
    "indicate": "point",
    "grasp": "grasp",
    "grab": "grasp",
    "take": "grasp",
    "pick": "grasp",
    "get": "grasp",
    "hand": "grasp",
    "give": "grasp",
    "bring": "grasp",
    "fetch": "grasp",
    "pass": "grasp",
    "lift": "grasp",
}
_LEADING = {"nao", "robot", "please", "can", "could", "you", "now", "and", "then"}
_AFTER_VERB = {"at", "to", "up", "me", "out", "over"}
#: The verb may follow this many other words ("um can you give me ...", "ok so get ...").
VERB_WITHIN = 5


def parse_command(text: str) -> tuple[str | None, str]:
    """Split a command into its verb (``"point"`` or ``"grasp"``) and the description.

    ``"NAO, grasp the object to the left of the blue one!"`` gives
    ``("grasp", "the object to the left of the blue one")``; so do "would you hand me the
    ...", "um can you give me the ...", "ok so get the ...": the first known verb among the
    first :data:`VERB_WITHIN` + 1 words is the verb, whatever politeness or fillers come
    before it. The verb is None when there is none; the description is then the whole text.
    """
    words = re.findall(r"[A-Za-z0-9']+", text.lower())
    i = next((k for k, w in enumerate(words[: VERB_WITHIN + 1]) if w in VERBS), len(words))
    if i < len(words) and words[i] in VERBS:
        verb = VERBS[words[i]]
        j = i + 1
        while j < len(words) and words[j] in _AFTER_VERB:
            j += 1
        return verb, " ".join(words[j:])
    return None, " ".join(words)


_TEACH_SUBJECT = {"this", "that", "it", "here", "these"}
_TEACH_NOUN = {"one", "object", "thing", "item", "piece", "block"}
_TEACH_FILLER = {"a", "an", "the", "called", "named", "some", "really", "very"}
_CHANNEL_WORDS = {
    "colour": "colour",
    "color": "colour",
    "shape": "shape",
    "form": "shape",
    "size": "size",
}


class Teaching(NamedTuple):
    """A word the person explains (see :func:`parse_teaching`).

    Attributes
    ----------
    words : tuple of str
        The words that may be the one taught ("crimson"; several when the person said more,
        "this is a crimson circle": the unknown one among them is taught).
    channel : str or None
        The channel the person named ("colour", "shape", "size"), None when not named.
    """

    words: tuple[str, ...]
    channel: str | None


def parse_teaching(text: str) -> Teaching | None:
    """Read an explanation of a word, or None when ``text`` is none.

    ``"this is crimson"``, ``"this one is a crimson circle"``, ``"that is called teal"``
    name the object shown; ``"crimson is a colour"``, ``"the word crimson means a
    colour"``, ``"teal is the name of a colour"``, ``"this colour is crimson"`` also name
    the channel.
    """
    words = re.findall(r"[A-Za-z0-9']+", text.lower())
    while words and words[0] in _LEADING:
        words = words[1:]
    words = [w[:-2] if w.endswith("'s") and w[:-2] in _TEACH_SUBJECT else w for w in words]
    if "'s" in text.lower() and words and words[0] in _TEACH_SUBJECT:
        words = [words[0], "is", *words[1:]]
    if len(words) < 3:
        return None
    if words[0] in _TEACH_SUBJECT:
        i, channel = 1, None
        while i < len(words) and (words[i] in _TEACH_NOUN or words[i] in _CHANNEL_WORDS):
            channel = _CHANNEL_WORDS.get(words[i], channel)
            i += 1
        if i >= len(words) or words[i] != "is":
            return None
        rest = [w for w in words[i + 1 :] if w not in _TEACH_FILLER]
        if rest and rest[-1] in _CHANNEL_WORDS:  # "this is crimson coloured" is not read
            channel = channel or _CHANNEL_WORDS[rest[-1]]
            rest = rest[:-1]
        rest = [w for w in rest if w not in _TEACH_NOUN]
        return Teaching(tuple(rest), channel) if rest else None
    if words[:2] == ["the", "word"]:
        words = words[2:]
    if len(words) >= 3 and words[1] in ("is", "means"):
        tail = [
            w
            for w in words[2:]
            if w not in _TEACH_FILLER and w not in ("name", "of", "word", "for")
        ]
        if len(tail) == 1 and tail[0].rstrip("s") in _CHANNEL_WORDS:
            return Teaching((words[0],), _CHANNEL_WORDS[tail[0].rstrip("s")])
    return None


def parse_pointing(value: Any) -> Pointing | None:
    """The ``"pointing"`` of a message (``{"origin": [x, y], "direction": [dx, dy]}``), or
    None; raises ValueError (or TypeError) naming the expected form when malformed."""
    if value is None:
        return None
    if not isinstance(value, Mapping) or "origin" not in value or "direction" not in value:
        raise ValueError('"pointing" must be {"origin": [x, y], "direction": [dx, dy]}')
    return Pointing.make(value["origin"], value["direction"])


def pointing_note(pointing: Pointing | None, size: tuple[int, int] | None) -> str | None:
    """Why a gesture cannot be one over the table seen (its hand far outside the image).

    A hand at or beyond the image's edge (an arm entering the view) is fine; one farther out
    than the image's own width or height is not where any person stands. None when fine.
    """
    if pointing is None or size is None:
        return None
    w, h = size
    x, y = (float(v) for v in pointing.origin)
    if -w <= x <= 2 * w and -h <= y <= 2 * h:
        return None
    return (
        f"the pointing's hand at ({x:g}, {y:g}) is far outside the {w}x{h} image: "
        "expected the hand in or near the picture"
    )
