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

**What the robot does not know** (issue 8). Words the language does not know are skipped;
the robot acts when the rest singles out the referent and asks when it does not, and its
first reply then lists them (``"unknown_words"``); when it has to ask, it also says which
words it did not know. A command of unknown words only gets a message that names them, and
the session goes on.

**When to ask.** The robot asks only where a question is worth its cost
(:func:`worth_asking`): ``k`` yes/no questions raise the chance of acting on the right object
to at most the sum of the ``2**k`` most probable candidates (one question: by the runner-up's
probability), and a question costs ``1 - sure`` wrong actions. So a command whose words
single out one object gets no question, however the rest of the probability is spread;
after each answer the robot decides anew on the candidates left.

**Questions** (4.4). When several candidates remain, the robot asks the questions of a
:func:`~mirrorsim.language.disambiguation.build_tree` tree with the ``"balanced"`` rule:
"is it this one?" while pointing at a candidate (``{"ask", "points_at"}``) and, when the
language offers them (an optional ``questions()`` method), questions about attributes and
relations ("Is it blue?" while pointing at the candidates it takes to be blue:
``{"ask", "points_at": [[x, y], ...], "about": {"atom", "words" | "relation",
"landmark_at"}}``); where neither halves the candidates, "is it one of these?" while
pointing at the more probable half. So at most ``ceil(log2 n)`` questions single out one
of n candidates.

**Teaching a word**: "this is crimson" while pointing (or about the object just acted on),
or "crimson is a colour" (then pointing, or about the object just acted on) teaches the
word on the spot through the language's optional ``learn(word, index, channel)`` method
(:mod:`~mirrorsim.language.lexicon_update`); the reply carries ``"learned"``, and
:func:`run_jsonl`'s ``on_learn`` saves the new lexicon. Teaching messages::

    person -> robot   {"say": "crimson is a colour"}
    robot -> person   {"say": "Show me something crimson: point at it.", "teaching": "crimson"}
    person -> robot   {"pointing": {...}}            (or {"say": "this one", "pointing": {...}})
    robot -> person   {"say": "Now I know 'crimson' (a colour word).",
                       "learned": {"word": "crimson", "channel": "colour", "inferred": false,
                                   "object": [x, y]}}

Split by concern (issue 11): reading the person's words and gestures is
:mod:`~mirrorsim.language.dialogue_parse`, when and what to ask
:mod:`~mirrorsim.language.dialogue_ask` (both re-exported here); this module is the state
machine (:func:`respond` over :class:`DialogueState`) and its drivers.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

from mirrorsim.language.dialogue_ask import (
    MAX_ASKED,
    PLAUSIBLE,
    SURE,
    candidate_questions,
    halving_tree,
    ranked,
    worth_asking,
)
from mirrorsim.language.dialogue_parse import (
    VERB_WITHIN,
    VERBS,
    Teaching,
    parse_command,
    parse_pointing,
    parse_teaching,
    pointing_note,
)
from mirrorsim.language.disambiguation import Leaf, build_tree, depth, leaves
from mirrorsim.language.features import Pointing

__all__ = [
    "Candidate",
    "Understanding",
    "SceneLanguage",
    "DialogueState",
    "parse_command",
    "parse_teaching",
    "respond",
    "converse",
    "Conversation",
    "run_jsonl",
    "pointing_note",
    "Speaker",
    "worth_asking",
    "SURE",
    "VERBS",
    "VERB_WITHIN",
    "Teaching",
]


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
        Whether the best candidates are too close to call, as the language judges it (for
        display; the dialogue decides from the probabilities, :func:`worth_asking`).
    unknown_words : tuple of str
        Words the lexicon does not know (skipped; the robot says so when it must ask).
    notes : tuple of str
        What the language set aside and why (a gesture that points at no object).
    error : str
        Why there are no candidates ("nothing here fits the word 'blue'"), "" otherwise.
    """

    candidates: tuple[Candidate, ...]
    query: str = ""
    ambiguous: bool = False
    unknown_words: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    error: str = ""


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
    asked: int | None  # the object the last question pointed at (None: an attribute question)
    node: Any  # the disambiguation tree's node whose question was asked
    asked_so_far: int  # questions asked about this command, this one included
    about: Mapping[str, Mapping[str, Any]]  # question atom -> what it is about (for "about")


class _Teaching(NamedTuple):
    word: str
    channel: str | None


class DialogueState(NamedTuple):
    """The dialogue between two messages.

    Attributes
    ----------
    language : SceneLanguage
    pending : object or None
        The command being resolved, with the candidates still possible.
    sure : float
        The robot asks only where a question raises its chance of acting on the right
        object by more than ``1 - sure`` (:func:`worth_asking`); so it acts at once when
        the best candidate's probability is at least ``sure``, and also when the rest of
        the probability is spread so thin that no answer could change its choice much.
    last : int or None
        The object just acted on ("crimson is a colour" is then about it).
    teaching : object or None
        A word explained without an object, waiting for the person to point.
    """

    language: Any
    pending: _Pending | None = None
    sure: float = SURE
    last: int | None = None
    teaching: _Teaching | None = None


def _point(lang: SceneLanguage, index: int) -> list[float]:
    x, y = lang.position(index)
    return [round(float(x), 2), round(float(y), 2)]


def _quote(words: Sequence[str]) -> str:
    return ", ".join(f"'{w}'" for w in words)


def _act(state: DialogueState, verb: str, index: int, extra: Mapping[str, Any]):
    lang = state.language
    reply = {"act": verb, "target": _point(lang, index), **extra}
    new = state._replace(
        language=lang.after_action(verb, index), pending=None, last=int(index), teaching=None
    )
    return new, [reply]


def _ask(state: DialogueState, pend: _Pending, extra: Mapping[str, Any]):
    q = pend.node.question
    info = pend.about.get(q.atom)
    if q.atom.startswith("this("):
        index = next(iter(q.yes))
        reply = {"ask": q.text, "points_at": _point(state.language, index), **extra}
        pend = pend._replace(asked=index)
    else:
        # the robot points at the candidates it takes the answer yes to mean, as it asks
        group = [o for leaf in leaves(pend.node) for o in leaf.objects]
        shown = [_point(state.language, o) for o in group if o in q.yes]
        reply = {
            "ask": q.text,
            "points_at": shown,
            "about": dict(info or {"atom": q.atom}),
            **extra,
        }
        pend = pend._replace(asked=None)
    return state._replace(pending=pend), [reply]


def _next(
    state: DialogueState,
    verb: str,
    cands: tuple[Candidate, ...],
    extra: Mapping[str, Any] | None = None,
    unknown: Sequence[str] = (),
):
    """Act unless a question is worth asking (:func:`worth_asking`), else ask the first
    question of a balanced tree."""
    lang = state.language
    extra = dict(extra or {})
    if not cands:
        return state._replace(pending=None), [
            {"say": "Then I do not know which object you mean.", **extra}
        ]
    best = cands[0]
    if not worth_asking([c.probability for c in cands], state.sure):
        return _act(state, verb, best.index, extra)
    plausible = tuple(c for c in cands if c.probability >= PLAUSIBLE * best.probability)
    plausible = plausible[:MAX_ASKED]
    if len(plausible) == 1:
        return _act(state, verb, best.index, extra)
    qs, about = candidate_questions(lang, plausible)
    prior = {c.index: c.probability for c in plausible}
    idx = [c.index for c in plausible]
    # relations are asked only where the attributes and pointing cannot halve the candidates
    # (a person and the robot judge "left of" less alike than "blue")
    plain = [q for q in qs if "relation" not in about.get(q.atom, {})]
    tree = build_tree(idx, plain, "balanced", prior=prior, max_optimal=MAX_ASKED)
    if len(plain) < len(qs) and depth(tree) > math.ceil(math.log2(len(idx))):
        full = build_tree(idx, qs, "balanced", prior=prior, max_optimal=MAX_ASKED)
        if depth(full) < depth(tree):
            tree = full
    if depth(tree) > math.ceil(math.log2(len(idx))):
        tree = halving_tree(lang, plausible)
    pre: list[dict[str, Any]] = []
    if unknown:
        s = "s" if len(unknown) > 1 else ""
        pre = [{"say": f"I do not know the word{s} {_quote(unknown)}."}]
    pend = _Pending(verb, plausible, None, tree, 1, about)
    new, replies = _ask(state, pend, extra)
    return new, pre + replies


def _answer(state: DialogueState, yes: bool):
    pend = state.pending
    node = pend.node.yes if yes else pend.node.no
    left = {o for leaf in leaves(node) for o in leaf.objects}
    chosen = [c for c in pend.candidates if c.index in left]
    # each answer is decided anew: once the candidates left single one out, act
    if isinstance(node, Leaf) or not worth_asking([c.probability for c in chosen], state.sure):
        return _act(state, pend.verb, chosen[0].index, {})
    return _ask(state, pend._replace(node=node, asked_so_far=pend.asked_so_far + 1), {})


def _pointed(lang: SceneLanguage, pointing: Pointing) -> tuple[int | None, str]:
    find = getattr(lang, "pointed", None)
    if not callable(find):
        return None, "I cannot see where you are pointing."
    return find(pointing)


def _teach(state: DialogueState, teaching: _Teaching, pointing: Pointing | None):
    lang = state.language
    learn = getattr(lang, "learn", None)
    if not callable(learn):
        return state._replace(teaching=None), [{"say": "I cannot learn new words here."}]
    index = None
    if pointing is not None:
        index, why = _pointed(lang, pointing)
        if index is None:
            return state._replace(teaching=teaching), [
                {"say": f"{why} Point at something {teaching.word}.", "teaching": teaching.word}
            ]
    elif state.last is not None:
        index = state.last
    if index is None:
        return state._replace(teaching=teaching), [
            {"say": f"Show me something {teaching.word}: point at it.", "teaching": teaching.word}
        ]
    try:
        new_lang, info = learn(teaching.word, index, teaching.channel)
    except ValueError as exc:
        return state._replace(teaching=None), [{"say": f"I cannot learn '{teaching.word}': {exc}."}]
    ch = info.get("channel", teaching.channel)
    kind = f"a {ch} word" if ch else "a word"
    said = f"Now I know '{teaching.word}' ({kind})."
    if info.get("synonym_of"):
        said = f"Now I know '{teaching.word}' ({kind}, like '{info['synonym_of']}')."
    learned = {"word": teaching.word, **info, "object": _point(lang, index)}
    new = state._replace(language=new_lang, teaching=None, last=int(index))
    return new, [{"say": said, "learned": learned}]


def _known(lang: SceneLanguage, words: Sequence[str]) -> tuple[bool, ...]:
    knows = getattr(lang, "knows", None)
    return tuple(bool(knows(w)) for w in words) if callable(knows) else (False,) * len(words)


def respond(
    state: DialogueState, message: Mapping[str, Any]
) -> tuple[DialogueState, list[dict[str, Any]]]:
    """The robot's replies to one message, and the dialogue's next state.

    This is the dialogue's step function: every caller (the terminal, :func:`run_jsonl`,
    :func:`converse`, the experiments) drives the dialogue through it.

    Parameters
    ----------
    state : DialogueState
    message : mapping
        ``{"say": ..., "pointing": ...}``; while a question is pending,
        ``{"answer": "yes" | "no"}``; while a taught word waits for its object,
        ``{"pointing": ...}`` (with or without ``"say"``).

    Returns
    -------
    (DialogueState, list of dict)
        Malformed messages get ``{"error": ...}`` and leave the state as it was; nothing
        ends the session.
    """
    if not isinstance(message, Mapping):
        return state, [{"error": "expected a JSON object"}]
    if state.pending is not None:
        answer = message.get("answer")
        if not isinstance(answer, str) or answer.strip().lower() not in ("yes", "no", "y", "n"):
            return state, [
                {"error": 'a question is pending: expected {"answer": "yes"} or {"answer": "no"}'}
            ]
        return _answer(state, answer.strip().lower() in ("yes", "y"))
    if "answer" in message and "say" not in message:
        return state, [
            {
                "error": 'no question is pending: send a command such as {"say": "point at the red one"}'
            }
        ]
    try:
        pointing = parse_pointing(message.get("pointing"))
    except (ValueError, TypeError) as exc:
        return state, [{"error": f"bad pointing: {exc}"}]
    say = message.get("say")
    if say is None and pointing is not None and state.teaching is not None:
        return _teach(state, state.teaching, pointing)
    if not isinstance(say, str) or not say.strip():
        return state, [{"error": 'expected {"say": "<command>"} with a non-empty string'}]
    verb, description = parse_command(say)
    if verb is None:
        taught = parse_teaching(say)
        if taught is not None:
            known = _known(state.language, taught.words)
            new = [w for w, k in zip(taught.words, known, strict=True) if not k]
            if len(taught.words) > 1 and len(new) != 1:
                return state, [
                    {"say": "Which word should I learn? Say 'this is WORD' with one new word."}
                ]
            word = new[0] if new else taught.words[0]
            return _teach(state, _Teaching(word, taught.channel), pointing)
        if state.teaching is not None and pointing is not None:
            return _teach(state, state.teaching, pointing)
        # No verb the robot knows ("put your finger on the red one"): when the words it
        # knows describe objects of the scene, it points (the action that moves nothing)
        # and says it did not know the verb; otherwise it says what it can do.
        und = state.language.understand(description, pointing)
        if not und.candidates:
            return state, [
                {"say": "I can point at or grasp objects: say 'point at ...' or 'grasp ...'."}
            ]
        state = state._replace(teaching=None)
        verb = "point"
        unknown = tuple(und.unknown_words)
        extra = {"unknown_words": list(unknown)} if unknown else {}
        pre = [{"say": "I did not know that command; I will point at what you describe."}]
        pre += [{"say": n[0].upper() + n[1:] + "."} for n in und.notes]
        state, replies = _next(state, verb, ranked(und.candidates), extra, unknown)
        return state, pre + replies
    state = state._replace(teaching=None)
    if not description:
        return state, [{"say": f"What should I {verb}?"}]
    und = state.language.understand(description, pointing)
    unknown = tuple(und.unknown_words)
    if not und.candidates:
        if und.error and not und.error.startswith("none of the words"):
            reply: dict[str, Any] = {"say": und.error[0].upper() + und.error[1:] + "."}
            if unknown:
                reply["unknown_words"] = list(unknown)
            return state, [reply]
        if unknown:
            s = "s" if len(unknown) > 1 else ""
            return state, [
                {
                    "say": f"I do not know the word{s} {_quote(unknown)}.",
                    "unknown_words": list(unknown),
                }
            ]
        return state, [{"say": "Nothing here fits that description."}]
    extra: dict[str, Any] = {"unknown_words": list(unknown)} if unknown else {}
    pre = [{"say": n[0].upper() + n[1:] + "."} for n in und.notes]
    state, replies = _next(state, verb, ranked(und.candidates), extra, unknown)
    return state, pre + replies


class Conversation(NamedTuple):
    """The outcome of :func:`converse`.

    Attributes
    ----------
    state : DialogueState
        The state after the last reply.
    target : int or None
        The object the robot acted on (None if it did not act).
    questions : int
        How many yes/no questions it asked.
    replies : tuple of dict
        Every reply, in order.
    """

    state: DialogueState
    target: int | None
    questions: int
    replies: tuple[dict[str, Any], ...]


def converse(
    state: DialogueState,
    command: str,
    answer: Callable[[Mapping[str, Any]], bool],
    pointing: Pointing | None = None,
    *,
    max_questions: int = 32,
) -> Conversation:
    """Give one command and answer the robot's questions with ``answer`` until it acts.

    Parameters
    ----------
    state : DialogueState
    command : str
        "grasp the object which is blue".
    answer : callable
        ``answer(question_reply) -> bool``: the person (or an oracle that knows the
        target) answering ``{"ask", "points_at"}`` or ``{"ask", "about"}`` questions.
    pointing : Pointing, optional
    max_questions : int
        Stop after this many questions (the conversation then has ``target`` None).

    Returns
    -------
    Conversation
    """
    message: dict[str, Any] = {"say": command}
    if pointing is not None:
        message["pointing"] = {
            "origin": [float(v) for v in pointing.origin],
            "direction": [float(v) for v in pointing.direction],
        }
    state, replies = respond(state, message)
    log = list(replies)
    asked = 0
    while state.pending is not None and asked < max_questions:
        asked += 1
        state, replies = respond(state, {"answer": "yes" if answer(log[-1]) else "no"})
        log.extend(replies)
    acted = any("act" in r for r in log)
    return Conversation(state, state.last if acted else None, asked, tuple(log))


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
    sure: float = SURE,
    on_reply: Callable[[dict[str, Any]], None] | None = None,
    on_learn: Callable[[DialogueState], Mapping[str, Any] | None] | None = None,
    image_size: tuple[int, int] | None = None,
) -> DialogueState:
    """Run a JSON Lines session until the input ends; returns the final state.

    Blank lines are ignored; a line that is not JSON, or whose pointing's hand is far
    outside the ``image_size`` (width, height) picture, gets ``{"error": ...}`` naming the
    line. After a word is taught, ``on_learn(state)`` (e.g. saving the lexicon) is called
    and what it returns is added to the reply's ``"learned"``; if it fails with an OSError
    or ValueError the reply says so and the word stays learned for the session.
    """
    state = DialogueState(language, None, sure)
    for lineno, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            message = json.loads(raw)
        except json.JSONDecodeError as exc:
            replies = [{"error": f"line {lineno}: not JSON ({exc.msg})"}]
        except (ValueError, RecursionError) as exc:  # a number too long for int(), deep nesting
            replies = [
                {"error": f"line {lineno}: not JSON ({str(exc)[:120] or type(exc).__name__})"}
            ]
        else:
            far = None
            if isinstance(message, Mapping) and message.get("pointing") is not None:
                try:
                    far = pointing_note(parse_pointing(message["pointing"]), image_size)
                except (ValueError, TypeError):
                    far = None  # respond() reports the malformed pointing
            if far is not None:
                replies = [{"error": f"line {lineno}: {far}"}]
            else:
                state, replies = respond(state, message)
        for r in replies:
            if "learned" in r and on_learn is not None:
                try:
                    r["learned"].update(on_learn(state) or {})
                except (OSError, ValueError) as exc:
                    r["error"] = f"line {lineno}: the word is learned but not saved: {exc}"
            emit(r)
            if on_reply is not None:
                on_reply(r)
    return state
