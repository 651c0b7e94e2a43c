"""The words the robot hears (issue 13): the JSGF grammar of answers and commands.

:func:`grammar` writes a JSGF grammar from a lexicon's words: yes / no, or a command
"VERB [the] [SIZE] [COLOUR] [SHAPE | one | object] [RELATION [the] NOUN PHRASE]" with the
spoken verbs of :data:`SPOKEN_VERBS`; :func:`sentences` is a regular expression matching
exactly its sentences (the decoder's partial paths are told from whole sentences with it).
Split from :mod:`mirrorsim.faces.speech` (the decoder) in session 5.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = [
    "YES_NO",
    "SPOKEN_VERBS",
    "RELATIONS",
    "lexicon_words",
    "grammar",
    "grammar_searches",
    "sentences",
]

YES_NO = ("yes", "no")
SPOKEN_VERBS = ("point at", "show me", "grasp", "take", "pick up", "give me", "get")
RELATIONS = {
    "left": ("left of", "to the left of"),
    "right": ("right of", "to the right of"),
    "above": ("above",),
    "below": ("below",),
    "near": ("near",),
}


def lexicon_words(lexicon: Any) -> dict[str, list[str]]:
    """The lexicon's words by channel (``"colour"``, ``"shape"``, ...; ``"spatial"`` the
    spatial terms), each list sorted.

    Parameters
    ----------
    lexicon : Lexicon

    Returns
    -------
    dict of str to list of str
    """
    by: dict[str, list[str]] = {}
    for word, item in lexicon.items.items():
        by.setdefault(item.channel, []).append(word)
    by["spatial"] = sorted(getattr(lexicon, "spatial", {}) or {})
    return {k: sorted(v) for k, v in by.items()}


def grammar(lexicon: Any, known: Iterable[str] | None = None) -> tuple[str, tuple[str, ...]]:
    """A JSGF grammar of answers and commands over the lexicon's words.

    Parameters
    ----------
    lexicon : Lexicon
    known : iterable of str, optional
        The words the pronouncing dictionary holds; others are left out.

    Returns
    -------
    (str, tuple of str)
        The grammar's text and the lexicon words left out.
    """
    ok = None if known is None else set(known)
    by = lexicon_words(lexicon)
    left_out: list[str] = []

    def alt(words: Sequence[str]) -> str | None:
        keep = [w for w in words if ok is None or all(p in ok for p in w.split())]
        left_out.extend(w for w in words if w not in keep and " " not in w)
        return "(" + " | ".join(keep) + ")" if keep else None

    parts = []
    for channel in ("size", "colour"):
        a = alt(by.get(channel, []))
        if a:
            parts.append(f"[{a}]")
    shape = alt([*by.get("shape", []), "one", "object"])
    other = [c for c in by if c not in ("size", "colour", "shape", "spatial")]
    for channel in other:
        a = alt(by[channel])
        if a:
            parts.append(f"[{a}]")
    np_rule = " ".join([*parts, shape or ""]).strip()
    rel = alt([p for w in by.get("spatial", []) for p in RELATIONS.get(w, (w,))])
    left_out = sorted(set(left_out))
    lines = [
        "#JSGF V1.0;",
        "grammar mirrorsim;",
        "public <utterance> = <answer> | <command>;",
        "<answer> = yes | no;",
        f"<verb> = {alt(SPOKEN_VERBS)};",
        f"<np> = [the] {np_rule};",
        f"<command> = <verb> <np> [{rel} <np>];" if rel else "<command> = <verb> <np>;",
    ]
    return "\n".join(lines) + "\n", tuple(left_out)


def grammar_searches(jsgf: str) -> dict[str, str]:
    """The searches of a grammar :func:`grammar` wrote: ``"any"`` (itself), ``"answer"``
    (yes / no alone: while a question is pending the dialogue takes only those, and in the
    full grammar a clipped "no" could end inside a command's path) and ``"command"``.

    Parameters
    ----------
    jsgf : str

    Returns
    -------
    dict of str to str
    """
    both = "public <utterance> = <answer> | <command>;"
    return {
        "any": jsgf,
        "answer": jsgf.replace(both, "public <utterance> = <answer>;"),
        "command": jsgf.replace(both, "public <utterance> = <command>;"),
    }


def sentences(jsgf: str) -> re.Pattern[str]:
    """A regular expression matching exactly the sentences of a grammar :func:`grammar` wrote.

    The decoder returns its best partial path when no path reaches the grammar's end (a
    "point at" for a cut-off command): a hypothesis is taken only when it is a whole sentence.
    """
    rules = dict(re.findall(r"^(?:public )?<(\w+)> = (.*);$", jsgf, flags=re.M))

    def expand(name: str) -> str:
        out = []
        for tok in re.findall(r"<\w+>|[\[\]()|]|[^\s\[\]()|<>;]+", rules[name]):
            if tok.startswith("<"):
                out.append(f"(?:{expand(tok[1:-1])})")
            else:
                out.append(
                    {"[": "(?:", "]": ")?", "(": "(?:"}.get(
                        tok, tok if tok in ")|" else re.escape(tok) + " "
                    )
                )
        return "".join(out)

    return re.compile(expand("utterance"))
