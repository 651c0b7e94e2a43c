"""``mirrorsim dialogue --jsonl`` fed malformed protocol messages: wrong types, huge lines,
binary, JSON nested too deep, answers out of turn. Every line gets a reply, a malformed one
an ``{"error": ...}``, and the session goes on to the end of the input (issue 10, part 4).
"""

from __future__ import annotations

import io
import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

FUZZ = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

GOOD = (
    {"say": "point at the red one"},
    {"say": "grasp the square"},
    {"say": "point at the blue square", "pointing": {"origin": [20, 380], "direction": [1, -0.14]}},
    {"answer": "yes"},
    {"answer": "no"},
)

VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)

WRONG_TYPES = st.one_of(
    st.builds(lambda v: {"say": v}, VALUES),
    st.builds(lambda v: {"answer": v}, VALUES),
    st.builds(lambda v: {"say": "point at the red one", "pointing": v}, VALUES),
    st.builds(
        lambda o, d: {"say": "grasp the red one", "pointing": {"origin": o, "direction": d}},
        VALUES,
        VALUES,
    ),
    st.dictionaries(st.text(max_size=6), VALUES, max_size=3),
    VALUES,  # not an object at all
)

RAW = st.sampled_from(
    (
        b'{"say": "' + b"point at the red " * 2_000 + b'"}',  # 34 kB of words
        b'{"say": ' + b"9" * 5000 + b"}",  # a number too long for int()
        b"[" * 100_000,  # nested too deep for the JSON parser
        b'{"say": "point at the',  # cut short
        b'{"say": "grasp \xff\xfe the red one"}',  # not UTF-8
        b"\x00\x01\x02\x03",
        b'{"answer": "yes"} {"answer": "no"}',  # two messages on one line
        b"NaN",
    )
)

LINE = st.one_of(
    st.sampled_from(GOOD).map(lambda m: json.dumps(m).encode()),
    WRONG_TYPES.map(lambda m: json.dumps(m).encode()),
    RAW,
    st.binary(max_size=40).map(lambda b: b.replace(b"\n", b" ").replace(b"\r", b" ")),
)


def _lines(data: bytes) -> list[str]:
    """The non-blank lines as the command reads them (text mode, bad bytes replaced)."""
    text = io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors="replace")
    return [line for line in text if line.strip()]


@FUZZ
@given(session=st.lists(LINE, min_size=1, max_size=8))
def test_malformed_messages_get_errors_and_the_session_goes_on(session, valid, cli):
    data = b"\n".join(session) + b"\n"
    argv = ["dialogue", "--lexicon", str(valid["lexicon"]), "--image", str(valid["image"])]
    res = cli([*argv, "--jsonl"], data)
    assert res.crash is None, f"a traceback escaped: {res.crash.splitlines()[-1]}\n{res.crash}"
    assert res.code == 0, res
    replies = [json.loads(line) for line in res.out.splitlines()]
    assert all(isinstance(r, dict) and {"say", "ask", "act", "error"} & set(r) for r in replies)
    lines = _lines(data)
    assert len(replies) >= len(lines), (lines, replies)  # every line answered, to the last
    not_objects = 0
    for line in lines:
        try:
            not_objects += not isinstance(json.loads(line), dict)
        except (ValueError, RecursionError):
            not_objects += 1
    assert sum("error" in r for r in replies) >= not_objects, replies


@FUZZ
@given(session=st.lists(LINE, min_size=1, max_size=6))
def test_the_terminal_dialogue_survives_the_same_input(session, valid, cli):
    data = b"\n".join(session) + b"\n"
    argv = ["dialogue", "--lexicon", str(valid["lexicon"]), "--image", str(valid["image"])]
    res = cli(argv, data)
    assert res.crash is None, f"a traceback escaped: {res.crash.splitlines()[-1]}\n{res.crash}"
    assert res.code == 0, res
    assert res.out.startswith("robot: I see 3 objects")


def test_answers_out_of_turn_are_refused_and_the_question_stays(valid, cli):
    msgs = [
        {"answer": "yes"},  # nothing asked yet
        {"say": "grasp the red one"},  # two red objects: the robot asks
        {"say": "point at the blue square"},  # a command while a question is pending
        {"answer": "maybe"},
        {"answer": "no"},  # not the first red one: it grasps the other
    ]
    data = "".join(json.dumps(m) + "\n" for m in msgs).encode()
    argv = ["dialogue", "--lexicon", str(valid["lexicon"]), "--image", str(valid["image"])]
    res = cli([*argv, "--jsonl"], data)
    assert res.crash is None and res.code == 0, res
    replies = [json.loads(line) for line in res.out.splitlines()]
    assert "error" in replies[0] and "no question is pending" in replies[0]["error"]
    assert "ask" in replies[1]
    assert "error" in replies[2] and "question is pending" in replies[2]["error"]
    assert "error" in replies[3]
    assert replies[4].get("act") == "grasp"
