"""The teacher-transfer experiment (issue 8, part 4) and its metric helpers.

The experiment runs here on a fake style written on the fly: the project's teacher with other
words for some colours, shapes and relations ("crimson disc port of the navy box"), so a
lexicon learned on one style meets words it has never seen on the other. The held-out style is
never imported by these tests.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import textwrap

import numpy as np
import pytest

from mirrorsim.experiments import teacher_transfer as T
from mirrorsim.io import InputError
from mirrorsim.language.evaluation import (
    PROJECT,
    Style,
    content_words,
    function_words_grounded,
    read_by_meanings,
    read_tests,
)
from mirrorsim.language.features import ObjectFeatures
from mirrorsim.language.understanding import UnderstandParams, hand_lexicon

FAKE_STYLE = '''
"""A fake teacher style for tests: the project's teacher with other words."""
import json
from pathlib import Path

from mirrorsim.io import read_json
from mirrorsim.language.evaluation import PROJECT

NAME = "fake"
DESCRIPTION = "The project's teacher, saying crimson for red, disc for circle, port for left."
WORDS = {"red": "crimson", "blue": "navy", "circle": "disc", "square": "box",
         "left": "port", "right": "starboard"}
BACK = {v: k for k, v in WORDS.items()}


def _say(utterance):
    return " ".join(WORDS.get(w, w) for w in utterance.split())


def _rewrite(path, key="utterance"):
    lines = [json.loads(x) for x in Path(path).read_text().splitlines() if x.strip()]
    for rec in lines:
        rec[key] = _say(rec[key])
    Path(path).write_text("".join(json.dumps(r) + "\\n" for r in lines))


def write_corpus(out, n=270, seed=0):
    paths = PROJECT.write_corpus(out, n=n, seed=seed)
    _rewrite(paths["corpus"])
    truth = read_json(paths["truth"])
    truth["meanings"] = {WORDS.get(w, w): m for w, m in truth["meanings"].items()}
    Path(paths["truth"]).write_text(json.dumps(truth))
    return paths


def write_tests(out, n=200, seed=1):
    path = PROJECT.write_tests(out, n=n, seed=seed)
    _rewrite(path)
    return path


def listen(objects, utterance):
    # the fake listener knows only its own words: the project's "red" means nothing to it
    words = [BACK.get(w, "?" if w in WORDS else w) for w in utterance.split()]
    return PROJECT.listen(objects, " ".join(words))
'''


@pytest.fixture
def fake_style(tmp_path, monkeypatch):
    path = tmp_path / "fake_style.py"
    path.write_text(textwrap.dedent(FAKE_STYLE))
    spec = importlib.util.spec_from_file_location("fake_style", path)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "fake_style", mod)
    spec.loader.exec_module(mod)
    return mod


# -- helpers ------------------------------------------------------------------------------


def _obj(xy, rgb):
    return ObjectFeatures(
        np.asarray(xy, float),
        [xy[0] - 5, xy[1] - 5, xy[0] + 5, xy[1] + 5],
        {"colour": np.asarray(rgb, float), "shape": np.zeros(4), "size": [0.01]},
    )


@pytest.fixture
def colour_lexicon():
    cov = 0.002 * np.eye(3)
    return hand_lexicon(
        {"red": ("colour", [0.8, 0.1, 0.1], cov), "blue": ("colour", [0.1, 0.2, 0.8], cov)}
    )


def test_content_and_function_words_against_truth(colour_lexicon):
    meanings = {
        "red": {"channel": "colour", "category": "red"},
        "blue": {"channel": "shape", "category": "blue"},  # truth disagrees with the lexicon
        "circle": {"channel": "shape", "category": "circle"},  # never learned
        "the": {"channel": None, "category": None},
    }
    content, right, wrong = content_words(
        colour_lexicon, meanings, ["red", "blue", "circle", "the"]
    )
    assert content == ("red", "blue", "circle")
    assert right == ("red",)
    assert wrong == {"blue": "colour", "circle": "unknown"}
    # "the" is ungrounded in the hand lexicon; "red" as a filler of another style is grounded
    assert function_words_grounded(colour_lexicon, meanings, ["the"]) == {}
    assert function_words_grounded(colour_lexicon, {"red": {"channel": None}}, ["red", "the"]) == {
        "red": "colour"
    }


def test_dialogue_oracle_reaches_the_target(colour_lexicon):
    objs = (
        _obj([100, 100], [0.8, 0.1, 0.1]),
        _obj([300, 100], [0.8, 0.12, 0.1]),
        _obj([200, 300], [0.1, 0.2, 0.8]),
    )
    params = UnderstandParams()
    for target in (0, 1):  # two red objects: whichever is meant, the oracle leads there
        ok, asked, last = T.dialogue_trial(
            colour_lexicon, objs, "grasp the red one", target, params, 4
        )
        assert ok, last
        assert 0 < asked <= 2
    ok, asked, _ = T.dialogue_trial(colour_lexicon, objs, "grasp the blue one", 2, params, 4)
    assert ok and asked == 0
    # the oracle answering for another object than the one meant: the robot does not get it
    ok, _, _ = T.dialogue_trial(colour_lexicon, objs, "grasp the blue one", 0, params, 4)
    assert not ok


def test_project_listener_and_reader():
    objs = [
        {"xy": [100, 200], "colour": "red", "shape": "circle", "size": "small"},
        {"xy": [300, 200], "colour": "blue", "shape": "square", "size": "large"},
        {"xy": [500, 200], "colour": "red", "shape": "circle", "size": "large"},
    ]
    assert read_by_meanings(["the", "big", "red", "circle", "left", "of", "the", "square"]) == (
        {"size": "large", "colour": "red", "shape": "circle"},
        "left",
        {"shape": "square"},
    )
    assert PROJECT.listen(objs, "the red circle left of the blue square") == 0
    assert PROJECT.listen(objs, "the red circle right of the blue square") == 2
    assert PROJECT.listen(objs, "the red circle") is None  # two fit
    assert PROJECT.listen(objs, "the green one") is None  # none fits


def test_read_tests_names_line_and_field(tmp_path):
    good = {
        "image": "a.png",
        "kind": "simple",
        "utterance": "the red one",
        "target_xy": [1, 2],
        "landmark_xy": None,
        "objects": [{"xy": [1, 2]}],
        "matching": [0],
    }
    path = tmp_path / "tests.jsonl"
    path.write_text(json.dumps(good) + "\n")
    (item,) = read_tests(path)
    assert item.target == 0 and item.kind == "simple"
    for field, value in (("kind", "question"), ("target_xy", [1]), ("matching", [3])):
        path.write_text(json.dumps(good) + "\n" + json.dumps({**good, field: value}) + "\n")
        with pytest.raises(InputError) as exc:
            read_tests(path)
        assert exc.value.line == 2 and exc.value.field == field and str(path) in str(exc.value)
    # the file itself is read by io.read_text: missing, or not UTF-8 (the line of the bad byte)
    with pytest.raises(InputError, match="file not found"):
        read_tests(tmp_path / "absent.jsonl")
    path.write_bytes(json.dumps(good).encode() + b"\n\xff\n")
    with pytest.raises(InputError) as exc:
        read_tests(path)
    assert exc.value.line == 2 and "UTF-8" in str(exc.value)


def test_heldout_only_when_asked(monkeypatch, fake_style):
    from mirrorsim.language import teachers

    real_load = teachers.load

    def load(name):  # the held-out module is never imported here
        return fake_style if name == teachers.HELD_OUT else real_load(name)

    monkeypatch.setattr(teachers, "load", load)
    monkeypatch.delenv(T.HELDOUT_ENV, raising=False)
    styles, _ = T.styles_to_run()
    assert styles[0] is PROJECT and all(s.development for s in styles)
    monkeypatch.setenv(T.HELDOUT_ENV, "1")
    styles, _ = T.styles_to_run()
    assert styles[-1].name == "fake" and not styles[-1].development


def test_style_module_must_have_the_interface(fake_style):
    style = Style.from_module(fake_style)
    assert style.name == "fake" and not style.development
    del fake_style.listen
    with pytest.raises(ValueError, match="listen"):
        Style.from_module(fake_style)


def test_experiment_on_one_fake_style(tmp_path, fake_style):
    r = T.main(0, tmp_path, quick=True, styles=[fake_style], sizes=(40,), n_test=6)
    assert r.figures["styles"] == ["fake"]
    assert np.asarray(r.figures["matrices"]["simple"]).shape == (1, 1)
    assert all(p.is_file() and p.stat().st_size > 0 for p in r.plots)
    qs = [c.quantity for c in r.comparisons]
    assert "fake: content words in their true channel" in qs
    json.dumps(r.to_json())  # serialisable


@pytest.mark.slow
def test_transfer_matrix_shows_the_foreign_words(tmp_path, fake_style):
    """Learned on the project's words, described for the fake listener: its colour and shape
    words are not the fake style's, so fewer descriptions resolve than on the diagonal."""
    r = T.main(0, tmp_path, quick=True, styles=["project", fake_style], sizes=(60, 270), n_test=30)
    res = np.asarray(r.figures["matrices"]["resolved"])
    assert res.shape == (2, 2)
    assert res[0, 0] > res[0, 1]  # project lexicon: its own listener beats the fake one
    assert res[1, 1] > res[1, 0]
    und = np.asarray(r.figures["matrices"]["simple"])
    assert und[0, 0] >= 0.7 and und[1, 1] >= 0.7
    assert r.figures["curves"]["project"]["n"] == [60, 270]
