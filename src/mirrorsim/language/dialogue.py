"""The dialogue manager of thesis 4.5.2: understand a command, ask yes/no questions, act.

A person gives a command such as "grasp the object to the left of the yellow circle",
perhaps pointing as well. The robot understands it (the ranked candidates of the language
model, with the pointing as extra evidence); when it is not sure, it asks yes/no questions
while pointing at the candidate ("Is it the yellow rectangle?"), most likely first, until
the referent is sure; then it acts, and the scene it knows is updated.

The manager is a pure function :func:`respond` from a :class:`DialogueState` and one
message to the next state and the replies, so the same logic drives the terminal, the JSON
Lines protocol (:func:`run_jsonl`) and tests. Messages are the JSON Lines protocol of the
command line::

    person -> robot   {"say": "grasp the red one", "pointing": {"origin": [x, y], "direction": [dx, dy]}}
    robot -> person   {"ask": "Is it the yellow rectangle?", "points_at": [x, y]}
    person -> robot   {"answer": "yes"} | {"answer": "no"}
    robot -> person   {"act": "grasp" | "point", "target": [x, y]} | {"say": "..."}
    robot -> person   {"error": "..."}   (a malformed line; the session goes on)

The language itself (understanding and naming objects) is any object that satisfies
:class:`SceneLanguage`; the verbs ``point`` and ``grasp`` are fixed (thesis footnote 2).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from mirrorsim.language.features import Pointing

__all__ = [
    "Candidate",
    "Understanding",
    "SceneLanguage",
    "DialogueState",
    "parse_command",
    "respond",
    "run_jsonl",
    "Speaker",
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
}
_LEADING = {"nao", "robot", "please", "can", "could", "you", "now", "and", "then"}
_AFTER_VERB = {"at", "to", "up", "me", "out"}


class Candidate(NamedTuple):
    """One possible referent.

    Attributes
    ----------
    index : int
        The object's index in the scene.
    probability : float
        Posterior probability of being the referent, given the words (and pointing).
    score : float
        The fitting function's value (lower fits better), for display.
    """

    index: int
    probability: float
    score: float = float("nan")


class Understanding(NamedTuple):
    """What the language model made of a description.

    Attributes
    ----------
    candidates : tuple of Candidate
        Ranked, most probable first; empty when nothing fits.
    query : str
        The logic query of the description, e.g. ``"rect(X), above(X, Y), red(Y)"``.
    ambiguous : bool
        Whether the best candidates are too close to call.
    unknown_words : tuple of str
        Words the lexicon does not know (the robot says so rather than guess).
    """

    candidates: tuple[Candidate, ...]
    query: str = ""
    ambiguous: bool = False
    unknown_words: tuple[str, ...] = ()


@runtime_checkable
class SceneLanguage(Protocol):
    """What the dialogue needs of a language model grounded in one scene."""

    def understand(self, description: str, pointing: Pointing | None = None) -> Understanding:
        """Rank the objects of the scene as referents of ``description``."""
        ...

    def name(self, index: int) -> str:
        """A short noun phrase for object ``index`` ("the yellow rectangle")."""
        ...

    def position(self, index: int) -> tuple[float, float]:
        """Where object ``index`` is, in image pixels (to point at it)."""
        ...

    def after_action(self, verb: str, index: int) -> SceneLanguage:
        """The scene after the robot acted on object ``index`` (its knowledge base updated)."""
        ...


class _Pending(NamedTuple):
    verb: str
    candidates: tuple[Candidate, ...]
    asked: int  # index of the object the last question was about


class DialogueState(NamedTuple):
    """The dialogue between two messages.

    Attributes
    ----------
    language : SceneLanguage
    pending : object or None
        The command being resolved, with the candidates still possible.
    sure : float
        The probability above which the robot acts without asking.
    """

    language: Any
    pending: _Pending | None = None
    sure: float = 0.9


def parse_command(text: str) -> tuple[str | None, str]:
    """Split a command into its verb (``"point"`` or ``"grasp"``) and the description.

    ``"NAO, grasp the object to the left of the blue one!"`` gives
    ``("grasp", "the object to the left of the blue one")``. The verb is None when the
    sentence starts with none of the known verbs; the description is then the whole text.
    """
    words = re.findall(r"[A-Za-z0-9']+", text.lower())
    i = 0
    while i < len(words) and words[i] in _LEADING:
        i += 1
    if i < len(words) and words[i] in VERBS:
        verb = VERBS[words[i]]
        j = i + 1
        while j < len(words) and words[j] in _AFTER_VERB:
            j += 1
        return verb, " ".join(words[j:])
    return None, " ".join(words)


def _parse_pointing(value: Any) -> Pointing | None:
    if value is None:
        return None
    if not isinstance(value, Mapping) or "origin" not in value or "direction" not in value:
        raise ValueError('"pointing" must be {"origin": [x, y], "direction": [dx, dy]}')
    return Pointing.make(value["origin"], value["direction"])


def _point(lang: SceneLanguage, index: int) -> list[float]:
    x, y = lang.position(index)
    return [round(float(x), 2), round(float(y), 2)]


def _normalise(cands: Sequence[Candidate]) -> tuple[Candidate, ...]:
    p = np.array([max(c.probability, 0.0) for c in cands], dtype=float)
    p = (
        np.full(len(cands), 1.0 / len(cands))
        if p.sum() <= 0 or not np.isfinite(p).all()
        else p / p.sum()
    )
    ranked = sorted(zip(cands, p, strict=True), key=lambda cp: -cp[1])
    return tuple(c._replace(probability=float(q)) for c, q in ranked)


def _next(state: DialogueState, verb: str, cands: tuple[Candidate, ...], ambiguous: bool):
    """Act when sure, otherwise ask about the most probable candidate."""
    lang = state.language
    if not cands:
        return state._replace(pending=None), [{"say": "Then I do not know which object you mean."}]
    best = cands[0]
    if len(cands) == 1 or (best.probability >= state.sure and not ambiguous):
        target = _point(lang, best.index)
        new_lang = lang.after_action(verb, best.index)
        return DialogueState(new_lang, None, state.sure), [{"act": verb, "target": target}]
    question = f"Is it {lang.name(best.index)}?"
    return (
        state._replace(pending=_Pending(verb, cands, best.index)),
        [{"ask": question, "points_at": _point(lang, best.index)}],
    )


def respond(
    state: DialogueState, message: Mapping[str, Any]
) -> tuple[DialogueState, list[dict[str, Any]]]:
    """The robot's replies to one message, and the dialogue's next state.

    Parameters
    ----------
    state : DialogueState
    message : mapping
        ``{"say": ..., "pointing": ...}`` or, while a question is pending,
        ``{"answer": "yes" | "no"}``.

    Returns
    -------
    (DialogueState, list of dict)
        Malformed messages get ``{"error": ...}`` and leave the state as it was.
    """
    if not isinstance(message, Mapping):
        return state, [{"error": "expected a JSON object"}]
    if state.pending is not None:
        answer = message.get("answer")
        if not isinstance(answer, str) or answer.strip().lower() not in ("yes", "no", "y", "n"):
            return state, [
                {"error": 'a question is pending: expected {"answer": "yes"} or {"answer": "no"}'}
            ]
        pend = state.pending
        if answer.strip().lower() in ("yes", "y"):
            chosen = next(c for c in pend.candidates if c.index == pend.asked)
            return _next(state, pend.verb, (chosen,), False)
        rest = _normalise([c for c in pend.candidates if c.index != pend.asked])
        return _next(state, pend.verb, rest, False)
    if "answer" in message and "say" not in message:
        return state, [
            {
                "error": 'no question is pending: send a command such as {"say": "point at the red one"}'
            }
        ]
    say = message.get("say")
    if not isinstance(say, str) or not say.strip():
        return state, [{"error": 'expected {"say": "<command>"} with a non-empty string'}]
    try:
        pointing = _parse_pointing(message.get("pointing"))
    except (ValueError, TypeError) as exc:
        return state, [{"error": f"bad pointing: {exc}"}]
    verb, description = parse_command(say)
    if verb is None:
        return state, [
            {"say": "I can point at or grasp objects: say 'point at ...' or 'grasp ...'."}
        ]
    if not description:
        return state, [{"say": f"What should I {verb}?"}]
    und = state.language.understand(description, pointing)
    if und.unknown_words:
        words = ", ".join(f"'{w}'" for w in und.unknown_words)
        return state, [
            {"say": f"I do not know the word{'s' if len(und.unknown_words) > 1 else ''} {words}."}
        ]
    if not und.candidates:
        return state, [{"say": "Nothing here fits that description."}]
    return _next(state, verb, _normalise(und.candidates), und.ambiguous)


class Speaker:
    """Speaks the robot's words with espeak-ng where it is installed (optional)."""

    def __init__(self, enabled: bool = True, command: str = "espeak-ng") -> None:
        self.path = shutil.which(command) if enabled else None

    @property
    def available(self) -> bool:
        return self.path is not None

    def __call__(self, reply: Mapping[str, Any]) -> None:
        text = reply.get("ask") or reply.get("say")
        if text is None and "act" in reply:
            text = f"I {reply['act']} it."
        if self.path and text:
            subprocess.run([self.path, str(text)], check=False, capture_output=True, timeout=30)


def run_jsonl(
    language: SceneLanguage,
    lines: Iterable[str],
    emit: Callable[[dict[str, Any]], None],
    *,
    sure: float = 0.9,
    on_reply: Callable[[dict[str, Any]], None] | None = None,
) -> DialogueState:
    """Run a JSON Lines session until the input ends; returns the final state.

    Blank lines are ignored; a line that is not JSON gets ``{"error": ...}``.
    """
    state = DialogueState(language, None, sure)
    for lineno, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            message = json.loads(raw)
        except json.JSONDecodeError as exc:
            replies = [{"error": f"line {lineno}: not JSON ({exc.msg})"}]
        else:
            state, replies = respond(state, message)
        for r in replies:
            emit(r)
            if on_reply is not None:
                on_reply(r)
    return state
