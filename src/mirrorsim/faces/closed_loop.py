"""The voice's closed loop (issue 13): espeak-ng says, PocketSphinx hears, rates counted.

:func:`closed_loop` has espeak-ng say answers, commands (:func:`commands_of`) and sentences
outside the grammar in several voices, rates and pitches, and a :class:`~mirrorsim.faces.speech.Hearing`
(or any object with ``hear``) hear them; :func:`loop_rates` counts right, wrong and unheard
(``benchmarks/faces_speech.py``; ``tests/faces/test_speech.py``). Split from
:mod:`mirrorsim.faces.speech` in session 5.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.faces.grammar import RELATIONS, SPOKEN_VERBS, YES_NO, lexicon_words

__all__ = ["word_errors", "Utterance", "LoopResult", "loop_rates", "commands_of", "closed_loop"]


def word_errors(said: Sequence[str], heard: Sequence[str]) -> int:
    """Substitutions + deletions + insertions between two word sequences (Levenshtein)."""
    prev = list(range(len(heard) + 1))
    for i, a in enumerate(said, start=1):
        cur = [i] + [0] * len(heard)
        for j, b in enumerate(heard, start=1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a != b))
        prev = cur
    return prev[-1]


class Utterance(NamedTuple):
    """One utterance of the closed loop: what was said, how, and what was heard.

    ``kind`` is ``"answer"``, ``"command"`` or ``"distractor"`` (a sentence outside the
    grammar, which should be rejected); ``heard`` is "" when nothing was taken, and
    ``rejected`` tells whether a hypothesis was found and refused for its confidence.
    ``asked``: the command was heard unsurely and asked back (:attr:`Heard.ask
    <mirrorsim.faces.speech.Heard.ask>`); ``heard`` is then the sentence asked about when
    the person's answer was heard as yes, else "", and ``first`` what the first hearing took
    (:meth:`Hearing.hear <mirrorsim.faces.speech.Hearing.hear>`: the sentence where it was
    over the rejection threshold, else "").
    """

    kind: str
    said: str
    heard: str
    voice: str
    rate: int
    pitch: int
    confidence: float = math.nan
    rejected: bool = False
    asked: bool = False
    first: str = ""


class LoopResult(NamedTuple):
    """Rates of :func:`closed_loop` (shares of utterances, or of words for the commands).

    Attributes
    ----------
    utterances : tuple of Utterance
    answers_right : float
        Share of yes/no answers heard exactly.
    command_words_right : float
        ``1 - (S + D + I) / N`` over the words of all commands (word accuracy; a command
        heard as nothing counts all of its words deleted).
    commands_right : float
        Share of commands heard exactly.
    answers_wrong, answers_unheard : float
        Shares of answers heard as something else, and heard as nothing (rejected or no
        path): a request to say it again, not a wrong answer.
    command_words_wrong, command_words_unheard : float
        ``(S + D + I) / N`` over the commands heard as something, and the words of the
        commands heard as nothing over ``N``; the three command-word shares add up to 1.
    distractors_refused : float
        Share of out-of-grammar sentences heard as nothing (nan without any).
    commands_asked : float
        Share of commands (and distractors) asked back (:attr:`Utterance.asked`).
    """

    utterances: tuple[Utterance, ...]
    answers_right: float
    command_words_right: float
    commands_right: float
    answers_wrong: float = math.nan
    answers_unheard: float = math.nan
    command_words_wrong: float = math.nan
    command_words_unheard: float = math.nan
    distractors_refused: float = math.nan
    commands_asked: float = math.nan


def loop_rates(utterances: Sequence[Utterance], *, ask_back: bool = True) -> LoopResult:
    """The rates of :class:`LoopResult` over some utterances (e.g. one voice's).

    ``ask_back=False``: the rates of the first hearing, every utterance asked back counted
    as what it was heard as before (:attr:`Utterance.first`).
    """
    if not ask_back:
        utterances = [u._replace(heard=u.first) if u.asked else u for u in utterances]
    answers = [u for u in utterances if u.kind == "answer"]
    cmds = [u for u in utterances if u.kind == "command"]
    others = [u for u in utterances if u.kind == "distractor"]
    n_words = max(sum(len(u.said.split()) for u in cmds), 1)
    n_ans = max(len(answers), 1)
    wrong = sum(word_errors(u.said.split(), u.heard.split()) for u in cmds if u.heard)
    unheard = sum(len(u.said.split()) for u in cmds if not u.heard)
    return LoopResult(
        tuple(utterances),
        sum(u.heard == u.said for u in answers) / n_ans,
        1.0 - (wrong + unheard) / n_words,
        sum(u.heard == u.said for u in cmds) / max(len(cmds), 1),
        sum(bool(u.heard) and u.heard != u.said for u in answers) / n_ans,
        sum(not u.heard for u in answers) / n_ans,
        wrong / n_words,
        unheard / n_words,
        sum(not u.heard for u in others) / len(others) if others else math.nan,
        sum(u.asked for u in [*cmds, *others]) / max(len(cmds) + len(others), 1),
    )


def commands_of(lexicon: Any, n: int, rng: np.random.Generator) -> list[str]:
    """``n`` commands over the lexicon's words, as a person would say them (seeded)."""
    by = lexicon_words(lexicon)
    colours, shapes = by.get("colour", []), by.get("shape", [])
    rels = [p for w in by.get("spatial", []) for p in RELATIONS.get(w, (w,))]
    out = []
    for _ in range(n):
        verb = str(rng.choice(SPOKEN_VERBS))
        np1 = f"the {rng.choice(colours)} {rng.choice(shapes)}" if colours and shapes else "the one"
        if rels and rng.random() < 0.35:
            np2 = f"the {rng.choice(colours)} {rng.choice(shapes)}"
            out.append(f"{verb} {np1} {rng.choice(rels)} {np2}")
        else:
            out.append(f"{verb} {np1}")
    return out


def closed_loop(
    lexicon: Any,
    *,
    voices: Sequence[str] = ("en-us", "en-gb"),
    rates: Sequence[int] = (140, 175, 210),
    pitches: Sequence[int] = (35, 65),
    commands: int = 4,
    seed: int = 0,
    hearing: Any = None,
    distractors: Sequence[str] = (),
    ask_back: bool = True,
) -> LoopResult:
    """espeak-ng says yes, no, ``commands`` commands and the ``distractors`` (sentences
    outside the grammar) in every voice, rate and pitch; PocketSphinx hears them. Returns
    the rates (see :class:`LoopResult`).

    The answers are heard as while a question is pending (yes / no only), the commands and
    distractors as while none is. With ``ask_back``, a command heard unsurely
    (:attr:`Heard.ask <mirrorsim.faces.speech.Heard.ask>`) is asked back as the dialogue
    asks it: the person answers truthfully ("yes" when the sentence asked about is what
    they said, else "no"), espeak-ng says it in the same voice, rate and pitch, and it is
    heard as an answer; a yes takes the sentence, anything else takes nothing.

    Raises
    ------
    RuntimeError
        espeak-ng is not installed.
    """
    from mirrorsim.faces.speech import Hearing, speak

    hearing = Hearing(lexicon) if hearing is None else hearing
    rng = np.random.default_rng(seed)
    utts = []
    for voice in voices:
        for rate in rates:
            for pitch in pitches:
                said = [("answer", a) for a in YES_NO]
                said += [("command", c) for c in commands_of(lexicon, commands, rng)]
                said += [("distractor", d) for d in distractors]
                for kind, text in said:
                    wav = speak(text, rate=rate, pitch=pitch, voice=voice)
                    expect = "answer" if kind == "answer" else "command"
                    name = f"<{voice} {rate} {pitch}>"
                    if isinstance(hearing, Hearing):
                        h = hearing.listen(wav, name=name, expect=expect)
                        taken, asked = h.text, ask_back and h.ask
                        if asked:
                            reply = "yes" if h.hypothesis == text else "no"
                            wav = speak(reply, rate=rate, pitch=pitch, voice=voice)
                            yes = hearing.hear(wav, name=name, expect="answer") == "yes"
                            taken = h.hypothesis if yes else ""
                        utt = Utterance(
                            kind,
                            text,
                            taken,
                            voice,
                            rate,
                            pitch,
                            h.confidence,
                            h.rejected,
                            asked,
                            h.text,
                        )
                    else:  # any object with hear(wav, name, expect) -> str (a peer)
                        utt = Utterance(
                            kind, text, hearing.hear(wav, name, expect), voice, rate, pitch
                        )
                    utts.append(utt)
    return loop_rates(utts)
