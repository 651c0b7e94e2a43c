"""The dialogue manager: commands, yes/no questions while pointing, acting, malformed lines."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, replace

import numpy as np
import pytest

from mirrorsim.language.attention import salience
from mirrorsim.language.dialogue import (
    Candidate,
    DialogueState,
    SceneLanguage,
    Understanding,
    parse_command,
    respond,
    run_jsonl,
    worth_asking,
)

WORDS = {"red", "blue", "yellow", "circle", "rectangle", "object", "one", "the"}


@dataclass(frozen=True)
class FakeLanguage:
    """Objects are word sets; a description fits the objects that have all its content words."""

    objects: tuple[frozenset[str], ...]
    xy: tuple[tuple[float, float], ...]
    held: tuple[int, ...] = ()

    def understand(self, description, pointing=None):
        words = description.split()
        unknown = tuple(w for w in words if w not in WORDS)
        if unknown:
            return Understanding((), "", False, unknown)
        content = {w for w in words if w not in {"object", "one", "the"}}
        idx = [i for i, o in enumerate(self.objects) if content <= o and i not in self.held]
        p = np.ones(len(idx))
        if pointing is not None and idx:
            p = salience(pointing, np.array([self.xy[i] for i in idx]))
        cands = tuple(Candidate(i, float(q)) for i, q in zip(idx, p, strict=True))
        return Understanding(cands, " , ".join(f"{w}(X)" for w in sorted(content)), len(idx) > 1)

    def name(self, index):
        o = self.objects[index]
        colour = next(w for w in o if w in {"red", "blue", "yellow"})
        shape = next(w for w in o if w in {"circle", "rectangle"})
        return f"the {colour} {shape}"

    def position(self, index):
        return self.xy[index]

    def after_action(self, verb, index):
        return replace(self, held=(*self.held, index)) if verb == "grasp" else self


@pytest.fixture
def lang():
    return FakeLanguage(
        (
            frozenset({"yellow", "rectangle"}),
            frozenset({"blue", "circle"}),
            frozenset({"red", "circle"}),
        ),
        ((100.0, 100.0), (200.0, 100.0), (300.0, 100.0)),
    )


def test_fake_language_satisfies_the_protocol(lang):
    assert isinstance(lang, SceneLanguage)


@pytest.mark.parametrize(
    ("text", "verb", "rest"),
    [
        (
            "NAO, grasp the object to the left of the blue one!",
            "grasp",
            "the object to the left of the blue one",
        ),
        ("Point at the green object", "point", "the green object"),
        ("please pick up the red circle", "grasp", "the red circle"),
        ("the red circle", None, "the red circle"),
        ("Would you hand me the triangle?", "grasp", "the triangle"),
        ("um can you give me the big one", "grasp", "the big one"),
        ("ok so get the red circle", "grasp", "the red circle"),
        ("Pick up the big oblong, please.", "grasp", "the big oblong please"),
    ],
)
def test_parse_command(text, verb, rest):
    assert parse_command(text) == (verb, rest)


def test_unique_referent_is_acted_on_at_once(lang):
    state, replies = respond(DialogueState(lang), {"say": "point at the yellow rectangle"})
    assert replies == [{"act": "point", "target": [100.0, 100.0]}]
    assert state.pending is None


def test_ambiguous_command_asks_most_likely_first_then_acts(lang):
    state = DialogueState(lang)
    # between the two circles, nearer the red one (salience 0.59 red, 0.41 blue)
    pointing = {"origin": [260.0, 400.0], "direction": [0.0, -1.0]}
    state, replies = respond(state, {"say": "grasp the circle", "pointing": pointing})
    assert replies == [{"ask": "Is it the red circle?", "points_at": [300.0, 100.0]}]
    state, replies = respond(state, {"answer": "no"})
    assert replies == [{"act": "grasp", "target": [200.0, 100.0]}]  # one candidate left: sure
    # acting updated the scene: the blue circle is held, so only the red one is a circle now
    state, replies = respond(state, {"say": "point at the circle"})
    assert replies == [{"act": "point", "target": [300.0, 100.0]}]


def test_a_pointing_that_singles_one_out_gets_no_question(lang):
    # at the red circle: salience 0.85 red, 0.15 blue; asking could raise the chance of
    # grasping the right one by 0.15 only, less than a question's cost (1 - sure = 0.25)
    pointing = {"origin": [300.0, 400.0], "direction": [0.0, -1.0]}
    _, replies = respond(DialogueState(lang), {"say": "grasp the circle", "pointing": pointing})
    assert replies == [{"act": "grasp", "target": [300.0, 100.0]}]
    # a robot for which a question costs less (sure 0.9) asks about the same command
    _, replies = respond(
        DialogueState(lang, sure=0.9), {"say": "grasp the circle", "pointing": pointing}
    )
    assert replies == [{"ask": "Is it the red circle?", "points_at": [300.0, 100.0]}]


@pytest.mark.parametrize(
    ("p", "asks"),
    [
        ((1.0,), False),
        ((0.5, 0.5), True),
        ((0.6, 0.1, 0.1, 0.1, 0.1), False),  # best only 0.6, but no answer changes much
        ((0.4, 0.3, 0.3), True),
        ((0.8, 0.2), False),
        ((0.25,) * 4, True),  # one question gains 0.25 = its cost, two gain 0.75 for 0.5
        ((0.0, 0.0), True),  # nothing singles one out
    ],
)
def test_worth_asking_is_the_gain_against_the_cost(p, asks):
    assert worth_asking(p, 0.75) is asks


def _best_gain(p, k):
    """Brute force: the most the chance of acting right can rise with k yes/no questions
    (every way of sorting the candidates into 2**k answers, acting on each answer's best)."""
    n = len(p)
    best = 0.0
    for labels in np.ndindex(*([2**k] * n)):
        groups = {}
        for i, g in enumerate(labels):
            groups[g] = max(groups.get(g, 0.0), p[i])
        best = max(best, sum(groups.values()))
    return best - max(p)


def test_worth_asking_equals_the_best_plan_by_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(60):
        p = rng.dirichlet(np.ones(rng.integers(2, 5)))
        ks = range(1, int(np.ceil(np.log2(len(p)))) + 1)
        gains = {k: _best_gain(p, k) for k in ks}
        np.testing.assert_allclose(gains[1], np.sort(p)[-2], atol=1e-12)
        for sure in (0.6, 0.75, 0.9):
            expect = any(g - k * (1 - sure) > 1e-12 for k, g in gains.items())
            assert worth_asking(p, sure) is expect


def test_yes_answer_acts_on_the_asked_candidate(lang):
    state, replies = respond(DialogueState(lang), {"say": "point at the circle"})
    asked = replies[0]["points_at"]
    state, replies = respond(state, {"answer": "yes"})
    assert replies == [{"act": "point", "target": asked}]


def test_unknown_words_and_nothing_fits(lang):
    _, replies = respond(DialogueState(lang), {"say": "grasp the purple thing"})
    assert replies == [
        {
            "say": "I do not know the words 'purple', 'thing'.",
            "unknown_words": ["purple", "thing"],
        }
    ]
    _, replies = respond(DialogueState(lang), {"say": "grasp the red rectangle"})
    assert replies == [{"say": "Nothing here fits that description."}]
    _, replies = respond(DialogueState(lang), {"say": "the red circle"})
    assert "point at" in replies[0]["say"]


def test_malformed_messages_get_errors_and_the_session_goes_on(lang):
    lines = [
        "not json",
        json.dumps({"answer": "yes"}),
        json.dumps({"say": 3}),
        json.dumps({"say": "grasp the circle", "pointing": {"origin": [1, 2]}}),
        "",
        json.dumps({"say": "grasp the circle"}),
        json.dumps({"answer": "maybe"}),
        json.dumps({"answer": "yes"}),
    ]
    out = io.StringIO()
    run_jsonl(lang, lines, lambda r: out.write(json.dumps(r) + "\n"))
    replies = [json.loads(x) for x in out.getvalue().splitlines()]
    assert [next(iter(r)) for r in replies] == [
        "error",
        "error",
        "error",
        "error",
        "ask",
        "error",
        "act",
    ]
    assert "line 1" in replies[0]["error"]


def test_where_nothing_halves_the_candidates_the_robot_points_at_half_of_them():
    """Four red circles and no attribute question: 'is it one of these?' about the more
    probable half, so ceil(log2 4) = 2 questions find each of them."""
    four = FakeLanguage(
        tuple(frozenset({"red", "circle"}) for _ in range(4)),
        tuple((100.0 * (i + 1), 100.0) for i in range(4)),
    )
    for target in range(4):
        state, replies = respond(DialogueState(four), {"say": "point at the red circle"})
        asked = 0
        while state.pending is not None:
            pts = np.asarray(replies[-1]["points_at"], dtype=float).reshape(-1, 2)
            shown = {int(round(x / 100.0)) - 1 for x, _ in pts}
            if asked == 0:
                assert len(shown) == 2 and "one of these" in replies[-1]["ask"]
            state, replies = respond(state, {"answer": "yes" if target in shown else "no"})
            asked += 1
        assert asked == 2 and replies[-1]["target"] == [100.0 * (target + 1), 100.0]
