"""The lexicon learner on the simulated teacher, and the saved model's round trip."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.io import InputError, atomic_write_json
from mirrorsim.language.lexicon import Lexicon, learn_lexicon


@pytest.fixture(scope="module")
def lesson(tmp_path_factory):
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.teacher import write_lesson

    out = tmp_path_factory.mktemp("teacher")
    paths = write_lesson(out, np.random.default_rng(0), images=False)
    corpus = read_corpus(paths["corpus"], truth=paths["truth"])
    from mirrorsim.io import read_json

    return corpus, read_json(paths["truth"])


@pytest.fixture(scope="module")
def learned(lesson):
    corpus, _ = lesson
    return learn_lexicon(corpus, return_report=True)


def test_teacher_words_in_their_true_channel(lesson, learned):
    """Colour and shape words exactly; size and spatial words mostly; function words not.

    Size words separate weakly (the teacher names the size of 40 % of the objects, so the
    background holds many large objects too) and spatial words have few examples each;
    docs/lexicon-learning.md lists what was measured.
    """
    corpus, truth = lesson
    lex, _ = learned
    meanings = truth["meanings"]
    hits = {"size": [0, 0], "spatial": [0, 0], "ungrounded": [0, 0]}
    for w in corpus.vocabulary():
        true = meanings.get(w, {}).get("channel") or "ungrounded"
        got = lex.word_class(w)
        if got == "unknown":
            continue
        if true in hits:
            hits[true][0] += got == true
            hits[true][1] += 1
        else:
            assert got == true, w
    for cls, (right, total) in hits.items():
        assert right >= 0.7 * total, (cls, right, total)


def test_positive_instances_isolated(lesson, learned):
    corpus, _ = lesson
    _, rep = learned
    hits = total = 0
    for w, arg in rep.isolation.items():
        rows = rep.isolation_rows[w]
        tg = np.array([corpus.samples[r].target for r in rows])
        hits += int(np.sum(arg == tg))
        total += len(rows)
    assert hits / total > 0.9


def test_round_trip(tmp_path, learned):
    lex, _ = learned
    path = lex.save(tmp_path / "lex.json")
    back = Lexicon.load(path)
    assert back.categories() == lex.categories()
    assert back.ungrounded == lex.ungrounded
    for w, it in lex.items.items():
        assert_allclose(back.items[w].mean, it.mean)
        assert_allclose(back.items[w].cov, it.cov)
    assert back.automaton.transitions == lex.automaton.transitions
    words = "the red circle left of the blue square".split()
    assert back.parse(words) == lex.parse(words)


def test_load_rejects_other_files(tmp_path):
    p = tmp_path / "x.json"
    atomic_write_json(p, {"format": "something-else"})
    with pytest.raises(InputError, match="format"):
        Lexicon.load(p)
    atomic_write_json(p, {"format": "mirrorsim-lexicon", "version": 99})
    with pytest.raises(InputError, match="version"):
        Lexicon.load(p)


def test_cli_learn(tmp_path):
    from typer.testing import CliRunner

    from mirrorsim.cli import app
    from mirrorsim.language.teacher import TeacherParams, write_lesson

    paths = write_lesson(
        tmp_path / "c", np.random.default_rng(1), TeacherParams(n_samples=120), images=False
    )
    r = CliRunner().invoke(
        app, ["ground", "learn", str(paths["corpus"]), "--out", str(tmp_path / "lex.json")]
    )
    assert r.exit_code == 0, r.output
    assert "colour:" in r.output and Lexicon.load(tmp_path / "lex.json").items
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{not json\n")
    import subprocess
    import sys

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mirrorsim.cli",
            "ground",
            "learn",
            str(bad),
            "--out",
            str(tmp_path / "l2.json"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    assert "no usable" in " ".join((r.stderr + r.stdout).split())
