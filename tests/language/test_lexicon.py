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
    """Colour and shape words exactly; size and spatial words and function words at least
    70 % (``test_every_content_word_in_its_true_channel`` asks for all content words);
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


def _content_words(corpus, truth):
    meanings = truth["meanings"]
    return {
        w: meanings[w]["channel"] for w in corpus.vocabulary() if meanings.get(w, {}).get("channel")
    }


def test_every_content_word_in_its_true_channel(lesson, learned):
    """Issue #4's goal on the seed-0 teacher corpus: colour, shape, size and spatial words."""
    corpus, truth = lesson
    lex, _ = learned
    wrong = {
        w: lex.word_class(w)
        for w, c in _content_words(corpus, truth).items()
        if lex.word_class(w) != c
    }
    assert not wrong


def test_size_words_separate_against_contrast_backgrounds(lesson, learned):
    """The size words' distance in size reaches the threshold only against the samples
    that name the other size (4.3.1's selected negative bags); against every sample without
    the word, the many unnamed large objects keep "big" below it."""
    from mirrorsim.language.lexicon import LearnParams

    corpus, truth = lesson
    lex, _ = learned
    p = LearnParams()
    for w, c in _content_words(corpus, truth).items():
        if c == "size":
            assert lex.items[w].distance >= p.threshold, w
    plain = learn_lexicon(corpus, p._replace(contrast_passes=0))
    d = dict(zip(plain.association["words"], plain.association["distances"], strict=True))
    assert d["big"][plain.channels.index("size")] < p.threshold


def test_contrast_rows_select_other_categories(lesson, learned):
    """Synonyms share a category, function words name none; a category word's contrast
    samples name another category of the channel and no synonym."""
    from mirrorsim.language.lexicon_learning import LearnParams, _banks, _Categories, _contrast_rows

    corpus, truth = lesson
    lex, rep = learned
    wm = rep.word_models
    samples = list(corpus.samples)
    banks, _ = _banks(samples, wm.channels)
    classes = np.array(
        [
            wm.channels.index(lex.word_class(w))
            if lex.word_class(w) in wm.channels
            else len(wm.channels)
            for w in wm.words
        ]
    )
    p = LearnParams()
    size = [w for w in wm.words if lex.word_class(w) == "size"]
    cat = _Categories(wm, "size", banks["size"], p)
    assert cat.synonyms("big", size) == ["large"]
    assert sorted(cat.synonyms("small", size)) == ["little"]
    for w in ("the", "a", "is", "circle"):
        assert cat.synonyms(w, size) is None, w
    rows = np.flatnonzero(rep.simple)
    sets = [set(samples[r].words) for r in rows]
    mask = _contrast_rows(sets, wm, classes, banks, p)
    assert "size" not in mask["the"]
    chosen = [sets[i] for i in np.flatnonzero(mask["big"]["size"])]
    assert len(chosen) >= p.min_contrast
    assert all(ws & {"small", "little"} and not ws & {"big", "large"} for ws in chosen)
    meanings = truth["meanings"]
    for i in np.flatnonzero(mask["red"]["colour"]):
        said = {
            meanings[w]["category"]
            for w in sets[i]
            if meanings.get(w, {}).get("channel") == "colour"
        }
        assert said and "red" not in said


def test_channel_scale_median_ignores_one_sharp_category():
    from mirrorsim.language.lexicon_learning import _channel_scale

    d = np.array([[30.0, 0.1], [3.0, 0.0], [3.2, 1.0], [0.1, 1.4], [0.0, 0.05]])
    classes = np.array([0, 0, 0, 1, 2])  # 2 = ungrounded
    assert_allclose(_channel_scale(d, classes, "max"), [30.0, 1.4])
    assert_allclose(_channel_scale(d, classes, "median"), [3.2, 1.4])
    assert_allclose(_channel_scale(d, np.array([2, 2, 2, 2, 2]), "median"), [30.0, 1.4])


def test_first_classes_relative_to_the_channel_scale():
    from mirrorsim.language.lexicon_learning import LearnParams, _first_classes

    # channels colour, shape, size; "small" 0.41 / 0.45 / 0.39 as on GRE3D3
    d = np.array(
        [
            [5.0, 0.2, 0.0],  # red
            [0.3, 2.0, 0.0],  # ball
            [0.1, 2.2, 0.1],  # cube
            [0.0, 0.1, 0.7],  # smaller
            [0.41, 0.45, 0.39],  # small
            [0.1, 0.2, 0.25],  # the: ungrounded
            [0.0, 0.31, 0.29],  # below the threshold in size: shape
        ]
    )
    raw = _first_classes(d, LearnParams(first_scale=None))
    assert raw.tolist() == [0, 1, 1, 2, 1, 3, 1]
    assert _first_classes(d, LearnParams()).tolist() == [0, 1, 1, 2, 2, 3, 1]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_teacher_corpora_every_content_word(tmp_path, seed):
    """Issue #4 on the five teacher corpora of docs/lexicon-learning.md (benchmark section 2)."""
    from mirrorsim.experiments.word_learning import isolation_rate
    from mirrorsim.io import read_json
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.teacher import TeacherParams, write_lesson

    paths = write_lesson(
        tmp_path, np.random.default_rng(seed), TeacherParams(n_samples=266), images=False
    )
    corpus = read_corpus(paths["corpus"], truth=paths["truth"])
    truth = read_json(paths["truth"])
    lex, rep = learn_lexicon(corpus, return_report=True)
    wrong = {
        w: lex.word_class(w)
        for w, c in _content_words(corpus, truth).items()
        if lex.word_class(w) != c
    }
    assert not wrong
    assert isolation_rate(corpus, rep)[0] > 0.95


def test_a_word_that_always_follows_a_stronger_word_of_its_class_yields():
    """Mutual exclusion between neighbours: "one" of "the yellow one" gathers a colour concept
    from the colour named before it; "yellow" keeps its class, "one" is ungrounded."""
    from types import SimpleNamespace

    from mirrorsim.language.lexicon_learning import LearnParams, WordModels, _exclusive_neighbours

    words = ("one", "red", "square", "yellow")
    texts = ["the yellow one", "the red one", "the yellow square", "the red square", "one red"]
    samples = [SimpleNamespace(words=tuple(t.split())) for t in texts]
    z = np.array([[4.0, 0.0], [6.0, 0.0], [0.0, 6.0], [6.5, 0.0]])  # colour, shape
    models = WordModels(words, ("colour", "shape"), {}, {}, {}, {}, z, {}, z, z)
    classes = np.array([0, 0, 1, 0])
    out = _exclusive_neighbours(samples, np.arange(len(samples)), models, classes, LearnParams())
    assert out.tolist() == [2, 0, 1, 0]
    # below the share (one use of three next to a stronger colour word) it keeps its class
    few = [SimpleNamespace(words=tuple(t.split())) for t in ["the yellow one", "one", "a one"]]
    assert _exclusive_neighbours(few, np.arange(3), models, classes, LearnParams()).tolist() == [
        0,
        0,
        1,
        0,
    ]
    off = LearnParams(neighbour_share=None)
    assert _exclusive_neighbours(samples, np.arange(5), models, classes, off).tolist() == [
        0,
        0,
        1,
        0,
    ]


def test_a_word_said_with_a_stronger_word_of_its_class_anywhere_in_a_simple_sample_yields():
    """Within the description of one object each channel is named once: "see" of "see that
    medium hexagon? that one" gathers a shape concept from the shapes said after it, never
    next to it; only the whole-utterance comparison makes it yield."""
    from types import SimpleNamespace

    from mirrorsim.language.lexicon_learning import LearnParams, WordModels, _exclusive_neighbours

    words = ("see", "hexagon", "star", "medium")
    texts = [
        "see that medium hexagon ? that one",
        "see the star ? that one",
        "see a hexagon ? that one",
        "see the white one ? that one",
        "the medium star",
    ]
    samples = [SimpleNamespace(words=tuple(t.split())) for t in texts]
    z = np.array([[0.0, 3.6], [0.0, 5.7], [0.0, 7.3], [4.3, 0.0]])  # size, shape
    models = WordModels(words, ("size", "shape"), {}, {}, {}, {}, z, {}, z, z)
    classes = np.array([1, 1, 1, 0])
    rows = np.arange(len(samples))
    p = LearnParams()
    assert _exclusive_neighbours(samples, rows, models, classes, p).tolist() == [1, 1, 1, 0]
    whole = _exclusive_neighbours(samples, rows, models, classes, p, whole=True)
    assert whole.tolist() == [2, 1, 1, 0]  # 3 of its 4 uses with a stronger shape word
    # "medium" shares no utterance with a stronger size word: it keeps its class; and
    # below the share (1 of 3 uses) "see" keeps its class too
    few = [samples[0], samples[3], SimpleNamespace(words=("see", "it"))]
    assert _exclusive_neighbours(few, np.arange(3), models, classes, p, whole=True).tolist() == [
        1,
        1,
        1,
        0,
    ]


def test_relation_words_are_over_represented_in_complex_samples_allowing_for_length():
    from mirrorsim.language.lexicon_learning import _over_represented

    n_complex, n_simple = 20, 80
    lengths = np.array([10.0] * n_complex + [5.0] * n_simple)
    complex_ = np.arange(len(lengths)) < n_complex
    total = {"right": 12, "the": 100, "red": 30}
    # "right" in 10 of the 20 complex samples (the first decision found them) and 2 simple
    # ones; "the" everywhere; "red" in complex and simple samples at the rate of its length
    in_complex = {"right": 10, "the": 20, "red": 10}
    got = _over_represented(list(total), total, in_complex, lengths, complex_, 0.05)
    assert got == {"right"}
    # with all samples simple there is nothing to test against
    assert (
        _over_represented(list(total), total, in_complex, lengths, complex_ & False, 0.05) == set()
    )


def test_a_rare_word_takes_the_category_its_referents_share_and_a_filler_does_not(lesson):
    """ "red" said as "crimson" in four simple samples (three cannot be enough: at most six
    times more likely a use each where six colours are learned): taken as ungrounded by its own
    evidence, the rare-synonym rule finds that its referents are red objects and gives it
    red's category; "um" put before three words of other categories names nothing."""
    from dataclasses import replace

    from mirrorsim.language import lexicon_learning as LL

    corpus, _ = lesson
    samples = list(corpus.samples)
    simple = [i for i, s in enumerate(samples) if s.landmark is None and len(s.words) <= 4]
    reds = [i for i in simple if "red" in samples[i].words][:4]
    others = [i for i in simple if i not in reds][:3]
    for i in reds:
        words = tuple("crimson" if w == "red" else w for w in samples[i].words)
        samples[i] = replace(samples[i], utterance=" ".join(words), words=words)
    for i in others:
        words = ("um", *samples[i].words)
        samples[i] = replace(samples[i], utterance=" ".join(words), words=words)
    lex, rep = learn_lexicon(samples, return_report=True)
    models = rep.word_models
    banks, _ = LL._banks(samples, models.channels)
    nch = len(models.channels)
    final = np.array(
        [
            models.channels.index(lex.items[w].channel) if w in lex.items else nch
            for w in models.words
        ]
    )
    final[models.words.index("crimson")] = nch  # as if its own evidence had been too weak
    if "um" in models.words:
        final[models.words.index("um")] = nch
    rows = np.flatnonzero(rep.simple)
    p = LL.LearnParams()
    got = LL._rare_synonyms(samples, rows, banks, models, final, p)
    assert lex.items[got["crimson"]].channel == "colour"
    assert lex.word_class(got["crimson"]) == "colour" and got["crimson"] in ("red",)
    assert "um" not in got
    assert (
        LL._rare_synonyms(samples, rows, banks, models, final, p._replace(synonym_posterior=None))
        == {}
    )
