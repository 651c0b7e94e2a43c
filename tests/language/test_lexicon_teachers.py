"""The learner on a teacher it was not written with (issue 8): the arm-from-the-edge teacher.

``arm_teacher`` writes the kind of corpus issue 8 reports (pointing from the bottom edge over
other objects, relative clauses, conjunctions, multi-word relations). Before issue 8 the learner
kept the spread gestures out, grounded 18 function words and no spatial term on it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from arm_teacher import COLOURS, FUNCTION, SHAPES, write_arm_corpus  # noqa: E402


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    from mirrorsim.io import read_json
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.lexicon import learn_lexicon

    paths = write_arm_corpus(tmp_path_factory.mktemp("arm"), n=200, seed=11)
    corpus = read_corpus(paths["corpus"], truth=paths["truth"])
    lex, report = learn_lexicon(corpus, return_report=True)
    return paths, corpus, read_json(paths["truth"]), lex, report


def test_spread_gestures_are_kept_as_bags(arm):
    _, corpus, _, _, report = arm
    assert len(corpus) == 200 and not corpus.skipped
    assert len(corpus.spread) > 20  # the ray from the edge passes over other objects
    spread_rows = [i for i, s in enumerate(corpus.samples) if s.line in set(corpus.spread)]
    assert np.all(report.n_salient[spread_rows] > 1.5)
    assert np.array_equal(report.lines, [s.line for s in corpus.samples])


def test_colour_and_shape_words_are_grounded(arm):
    _, corpus, _, lex, _ = arm
    vocab = set(corpus.vocabulary())
    assert all(lex.word_class(w) == "colour" for w in COLOURS if w in vocab)
    assert all(lex.word_class(w) == "shape" for w in SHAPES if w in vocab)


@pytest.mark.xfail(
    strict=True,
    reason="measured: 'there' -> size on this corpus (held-out evidence z 3.3 against the "
    "threshold 3.24); issue 8's goal, not met here (docs/lexicon-learning.md)",
)
def test_no_function_word_is_grounded(arm):
    _, corpus, _, lex, _ = arm
    vocab = set(corpus.vocabulary())
    grounded_fn = {w: lex.word_class(w) for w in FUNCTION if w in vocab}
    # in an object channel: none ("in" of "in front of" always comes with "front", so the
    # data cannot tell which of the two names the direction; docs/lexicon-learning.md)
    in_objects = {w: c for w, c in grounded_fn.items() if c in ("colour", "shape", "size")}
    assert not in_objects
    assert {w for w, c in grounded_fn.items() if c == "spatial"} <= {"in"}


def test_complex_descriptions_survive_and_give_left_and_right(arm):
    _, corpus, truth, lex, report = arm
    kinds = np.array([truth["lines"][str(s.line)]["kind"] == "simple" for s in corpus.samples])
    assert (~report.simple).sum() > 30
    assert np.mean(report.simple == kinds) > 0.85
    assert lex.meta["n_spatial_examples"] > 20
    assert lex.spatial["left"].mean[0] < -0.5 < 0.5 < lex.spatial["right"].mean[0]


def test_cli_summary_counts_bags_and_what_the_learner_set_aside(arm, tmp_path):
    from typer.testing import CliRunner

    from mirrorsim.cli import app

    paths = arm[0]
    r = CliRunner().invoke(
        app, ["ground", "learn", str(paths["corpus"]), "--out", str(tmp_path / "lex.json")]
    )
    assert r.exit_code == 0, r.output
    out = " ".join(r.output.split())
    assert f"{len(arm[1].spread)} kept as multiple-instance bags" in out
    assert "set aside by the learner:" in out
