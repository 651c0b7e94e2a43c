"""The simulated teacher of 4.5.1: counts, phrasing, truth, pointing, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.language.corpus import read_corpus
from mirrorsim.language.features import spatial_features, tokenize
from mirrorsim.language.teacher import (
    FUNCTION_WORDS,
    RELATION_DIRECTIONS,
    TeacherParams,
    relation_between,
    teach,
    word_meanings,
    write_lesson,
)


@pytest.fixture(scope="module")
def lesson():
    return teach(np.random.default_rng(7))


def test_thesis_sized_corpus_counts(lesson):
    kinds = [e["kind"] for e in lesson.truth["lines"].values()]
    assert len(lesson.records) == 266
    assert kinds.count("simple") == 171 and kinds.count("complex") == 95
    assert lesson.truth["params"]["n_simple"] == 171


def test_relations_are_balanced(lesson):
    from collections import Counter

    counts = Counter(
        e["relation"] for e in lesson.truth["lines"].values() if e["kind"] == "complex"
    )
    assert set(counts) == {"left", "right", "above", "below"}
    assert max(counts.values()) - min(counts.values()) <= 1


def test_every_word_has_a_true_meaning(lesson):
    meanings = word_meanings()
    words = {w for r in lesson.records for w in tokenize(r["utterance"])}
    assert words <= set(meanings), words - set(meanings)
    # the phrasing is varied: function words, synonyms, and all four relations are used
    assert {"the", "a", "this", "one", "object", "that", "is"} <= words
    assert {"big", "large", "little", "small", "oval", "ellipse"} <= words
    assert {"left", "right", "above", "below"} <= words
    assert all(meanings[w]["channel"] is None for w in FUNCTION_WORDS)
    assert meanings["oval"] == {"channel": "shape", "category": "ellipse"}


def test_utterances_describe_the_target(lesson):
    meanings = word_meanings()
    for rec, entry in zip(lesson.records, lesson.truth["lines"].values(), strict=True):
        words = tokenize(rec["utterance"])
        if entry["kind"] == "complex":
            rel_words = [w for w in words if meanings[w]["channel"] == "spatial"]
            assert len(rel_words) == 1
            cut = words.index(rel_words[0])
            assert meanings[rel_words[0]]["category"] == entry["relation"]
            words = words[:cut]  # the target phrase comes first
        for w in words:
            m = meanings[w]
            if m["channel"] == "colour":
                assert m["category"] == entry["target"]["colour"]
            elif m["channel"] == "shape":
                assert m["category"] == entry["target"]["kind"]
            elif m["channel"] == "size":
                assert m["category"] == entry["target"]["size"]


def test_relations_match_the_geometry(lesson):
    for entry in lesson.truth["lines"].values():
        if entry["kind"] != "complex":
            continue
        d = np.subtract(entry["target_xy"], entry["landmark_xy"])
        u = np.asarray(RELATION_DIRECTIONS[entry["relation"]])
        assert d @ u / np.linalg.norm(d) >= np.cos(np.deg2rad(30)) - 1e-12


def test_relation_between_convention():
    assert relation_between([0, 0], [10, 0]) == "left"
    assert relation_between([0, -10], [0, 0]) == "above"  # image y down
    assert relation_between([10, 10], [0, 0]) is None  # diagonal: unclear


def test_deterministic_for_a_seed_and_varied_across_seeds():
    a = teach(np.random.default_rng(3), TeacherParams(n_samples=30))
    b = teach(np.random.default_rng(3), TeacherParams(n_samples=30))
    c = teach(np.random.default_rng(4), TeacherParams(n_samples=30))
    assert a.records == b.records
    assert [r["utterance"] for r in a.records] != [r["utterance"] for r in c.records]


def test_pointing_is_imperfect_but_mostly_right(lesson):
    frac = np.mean([e["pointed_at_target"] for e in lesson.truth["lines"].values()])
    assert 0.85 < frac < 1.0  # neighbour_prob = 0.08 (less where the neighbour is the target)


def test_features_corpus_reads_back_with_truth(tmp_path):
    paths = write_lesson(
        tmp_path, np.random.default_rng(11), TeacherParams(n_samples=60), images=False
    )
    c = read_corpus(paths["corpus"], truth=paths["truth"])
    assert len(c) + len(c.skipped) == 60
    assert len(c) >= 50  # the spread test discards only a few samples
    assert all(s.target is not None for s in c)
    on_target = np.mean([s.salience.argmax() == s.target for s in c])
    assert on_target > 0.8
    # landmark ground truth agrees with the stated relation's spatial features
    import json

    truth = json.loads(paths["truth"].read_text())
    for s in c:
        e = truth["lines"][str(s.line)]
        if e["kind"] == "complex":
            v = spatial_features(s.objects[s.target], s.objects[s.landmark])
            assert v @ np.asarray(RELATION_DIRECTIONS[e["relation"]]) > 0.8


def test_image_corpus_is_perceived_like_the_scenes(tmp_path):
    paths = write_lesson(
        tmp_path, np.random.default_rng(5), TeacherParams(n_samples=6), images=True
    )
    assert len(list((tmp_path / "img").glob("*.png"))) == 6
    c = read_corpus(paths["corpus"], truth=paths["truth"], discard_spread=False)
    assert len(c) == 6
    lesson = teach(np.random.default_rng(5), TeacherParams(n_samples=6))
    for s, scene in zip(c, lesson.scenes, strict=True):
        assert s.n_objects == len(scene.objects)
        t = s.objects[s.target]
        true = scene.objects[
            [i for i, o in enumerate(scene.objects) if np.hypot(*(o.center - t.centroid)) < 25][0]
        ]
        # perceived colour is relative to the table (nominal brightest channel 0.78 -> 0.6)
        assert_allclose(t["colour"], np.asarray(true.rgb) * 0.6 / 0.78, atol=0.08)
