"""Content selection learned from people's attribute sets: features, the inclusion model, the
expected-Dice choice (against brute force), realisation, and GRE3D3 by participant."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from mirrorsim.language.content_selection import (
    FEATURE_NAMES,
    ContentSelector,
    attribute_set,
    dice,
    feature_scales,
    likely_words,
    nearest_landmark,
    realise,
    scene_features,
    select_description,
)
from mirrorsim.language.describe import Description
from mirrorsim.language.features import ObjectFeatures
from mirrorsim.language.understanding import hand_lexicon, understand

RTOL = 1e-12
#: channel -> value -> feature, and the spread of each word's Gaussian
WORLD = {
    "colour": {"red": [0.8, 0.12, 0.12], "blue": [0.12, 0.25, 0.78], "green": [0.15, 0.6, 0.22]},
    "shape": {"circle": [1.0, 1.0, 0.0, 0.0], "square": [1.0, 0.1, 0.0, 0.0]},
    "size": {"small": [0.01], "large": [0.04]},
}
SPREAD = {"colour": 0.004 * np.eye(3), "shape": 0.004 * np.eye(4), "size": [[2e-5]]}
LEX = hand_lexicon({w: (c, m, SPREAD[c]) for c, vs in WORLD.items() for w, m in vs.items()})


def obj(colour, shape, size, xy):
    """An object with these values at pixel ``xy`` (20 px box)."""
    values = dict(zip(WORLD, (colour, shape, size), strict=True))
    return ObjectFeatures(
        xy,
        [xy[0] - 10, xy[1] - 10, xy[0] + 10, xy[1] + 10],
        {c: WORLD[c][v] for c, v in values.items()},
    )


def test_dice_and_attribute_set():
    assert dice({"a", "b"}, {"b", "c"}) == 0.5
    assert dice(set(), set()) == 1.0 and dice({"a"}, set()) == 0.0
    d = Description("x", ("x",), ("colour", "shape"), 1, "above", True, ("size",))
    assert attribute_set(d) == {"tg_col", "tg_type", "rel", "lm_size"}
    assert attribute_set(d._replace(landmark=None)) == {"tg_col", "tg_type"}


def test_scene_features_exact():
    # target: small red circle on top of a large red square; a small blue circle far away
    objs = (
        obj("red", "circle", "small", (100, 100)),
        obj("red", "square", "large", (100, 150)),
        obj("blue", "circle", "small", (400, 100)),
    )
    assert nearest_landmark(objs, 0) == 1
    x = scene_features(objs, 0, feature_scales([objs]))
    expected = {
        "target_shared_colour": 1,
        "target_shared_shape": 1,
        "target_shared_size": 1,
        "landmark_same_colour": 1,
        "landmark_same_shape": 0,
        "landmark_same_size": 0,
        "landmark_shared_colour": 1,
        "landmark_shared_shape": 0,
        "landmark_shared_size": 0,
        "target_above_landmark": 1,
        "min_distinguishing": 2,  # colour and shape together
    }
    assert_array_equal(x, [expected[n] for n in FEATURE_NAMES])


def random_scene(rng):
    out = []
    for k in range(3):
        out.append(
            obj(
                str(rng.choice(list(WORLD["colour"]))),
                str(rng.choice(list(WORLD["shape"]))),
                str(rng.choice(list(WORLD["size"]))),
                (100 + 200 * k, 100 + 40 * k),
            )
        )
    return tuple(out)


def synthetic_people(rng, n=400):
    """People say the type always, the colour 90 % of the time and the size exactly when
    the target's size stands out (no other object has it)."""
    scenes, sets, needs = [], [], []
    for _ in range(n):
        objs = random_scene(rng)
        need = not any(np.allclose(o["size"], objs[0]["size"]) for o in objs[1:])
        s = {"tg_type"} | ({"tg_col"} if rng.random() < 0.9 else set())
        s |= {"tg_size"} if need else set()
        scenes.append((objs, 0))
        sets.append(frozenset(s))
        needs.append(need)
    return scenes, sets, needs


def test_selector_learns_when_people_say_the_size():
    rng = np.random.default_rng(3)
    scenes, sets, _ = synthetic_people(rng)
    sel = ContentSelector().fit(scenes, sets)
    assert sel.n_train_ == len(sets) and sel.models_["tg_type"] == 1.0
    assert "rel" not in sel.attributes_
    test_scenes, _, needs = synthetic_people(np.random.default_rng(4), 60)
    for (objs, t), need in zip(test_scenes, needs, strict=True):
        p = sel.predict_proba(objs, t)
        assert (p["tg_size"] > 0.5) == need
        top = sel.rank(objs, t)[0][0]
        assert top == ({"tg_col", "tg_type", "tg_size"} if need else {"tg_col", "tg_type"})


def test_expected_dice_equals_brute_force_and_top_is_bayes_optimal():
    rng = np.random.default_rng(5)
    scenes, sets, _ = synthetic_people(rng, 200)
    # a relation and landmark attributes, said by some, so the conditional models are used
    sets = [
        s | ({"rel", "lm_type"} | ({"lm_col"} if k % 3 else set()) if k % 4 == 0 else set())
        for k, s in enumerate(sets)
    ]
    sel = ContentSelector().fit(scenes, sets)
    objs, t = scenes[0]
    outs, w = sel.distribution(objs, t)
    assert_allclose(w.sum(), 1.0, rtol=RTOL)
    assert len(set(outs)) == len(outs)
    p = sel.predict_proba(objs, t)
    # brute force: every subset of the modelled attributes, its probability by hand
    lm = [a for a in sel.attributes_ if a.startswith("lm_")]
    tg = [a for a in sel.attributes_ if a not in lm and a != "rel"]
    brute = {}
    for bits in itertools.product((0, 1), repeat=len(sel.attributes_)):
        s = frozenset(a for a, b in zip(sel.attributes_, bits, strict=True) if b)
        if "rel" not in s and s & set(lm):
            continue
        pr = np.prod([p[a] if a in s else 1 - p[a] for a in tg])
        if "rel" in s:
            pr *= p["rel"] * np.prod([p[a] if a in s else 1 - p[a] for a in lm])
        else:
            pr *= 1 - p["rel"]
        brute[s] = pr
    got = dict(zip(outs, w, strict=True))
    assert set(got) == set(brute)
    for s, pr in brute.items():
        assert_allclose(got[s], pr, rtol=1e-10, atol=1e-15)
    ranked = sel.rank(objs, t)
    for cand, e in ranked:
        assert_allclose(e, sum(pr * dice(cand, s) for s, pr in brute.items()), rtol=1e-10)
    assert ranked[0][1] == max(e for _, e in ranked)


def test_realise_says_exactly_the_set_or_nothing():
    objs = (
        obj("red", "circle", "small", (100, 100)),
        obj("red", "square", "large", (100, 200)),
        obj("blue", "circle", "small", (400, 100)),
    )
    d = realise(LEX, objs, 0, {"tg_col", "tg_type"})
    assert d is not None and d.resolved and attribute_set(d) == {"tg_col", "tg_type"}
    assert understand(LEX, objs, d.words).referent == 0
    assert realise(LEX, objs, 0, {"tg_col"}) is None  # two red objects
    assert realise(LEX, objs, 0, {"tg_type", "tg_size"}) is None  # two small circles
    d = realise(LEX, objs, 0, {"tg_type", "rel", "lm_col", "lm_type"})
    assert d is not None and d.landmark == 1 and d.relation == "above"
    assert attribute_set(d) == {"tg_type", "rel", "lm_col", "lm_type"}


def test_select_description_skips_sets_that_do_not_resolve():
    rng = np.random.default_rng(6)
    scenes = [(random_scene(rng), 0) for _ in range(50)]
    sel = ContentSelector().fit(scenes, [{"tg_type"}] * 50)  # people name the type only
    objs = (
        obj("red", "circle", "small", (100, 100)),
        obj("blue", "circle", "small", (300, 100)),
        obj("green", "square", "large", (500, 100)),
    )
    ranked = sel.rank(objs, 0)
    assert ranked[0][0] == {"tg_type"}
    s = select_description(LEX, sel, objs, 0)
    assert s.rank > 0 and "tg_type" in s.attributes and s.description.resolved
    assert understand(LEX, objs, s.description.words).referent == 0
    assert_allclose(s.expected_dice, dict(ranked)[s.attributes], rtol=RTOL)


def test_fit_validates():
    with pytest.raises(ValueError, match="same, non-zero length"):
        ContentSelector().fit([], [])
    with pytest.raises(ValueError, match="C: expected > 0"):
        ContentSelector(C=0).fit([(random_scene(np.random.default_rng(0)), 0)], [{"tg_type"}])


@functools.cache
def _gre3d3(root):
    from mirrorsim.language.gre3d3 import gre3d3_corpus

    return gre3d3_corpus(root, np.random.default_rng(0))


@pytest.fixture
def gre3d3(shared_data):
    root = shared_data / "gre3d3"
    if not (root / "descriptions.xml").is_file():
        pytest.skip(f"{root} is absent (the GRE3D3 corpus is needed)")
    return _gre3d3(root)


def test_gre3d3_landmark_is_the_supporting_object(gre3d3):
    seen = set()
    for s, tr in zip(gre3d3.corpus.samples, gre3d3.trials, strict=True):
        if s.landmark is None or tr.scene in seen:
            continue
        seen.add(tr.scene)
        assert nearest_landmark(s.objects, s.target) == s.landmark, tr.scene
    assert len(seen) >= 8


def test_gre3d3_by_participant_beats_the_constant_choice(gre3d3):
    from mirrorsim.language.gre3d3 import participant_folds

    samples, trials = gre3d3.corpus.samples, gre3d3.trials
    train, test = participant_folds(samples, 2, np.random.default_rng(1))[0]
    sel = ContentSelector().fit(
        [(samples[i].objects, samples[i].target) for i in train],
        [trials[i].pattern for i in train],
    )
    people = [frozenset(trials[i].pattern) for i in test]
    ours = [sel.rank(samples[i].objects, samples[i].target)[0][0] for i in test]
    learned = np.mean([dice(a, b) for a, b in zip(ours, people, strict=True)])
    # the best constant set for these people (chosen on the test side: a generous baseline)
    constant = max(
        np.mean([dice(c, b) for b in people])
        for c in ({"tg_col", "tg_type"}, {"tg_col", "tg_size", "tg_type"}, {"tg_type"})
    )
    assert learned > constant + 0.03 and learned > 0.74


def test_likely_words_prefer_a_tight_word_to_a_broad_near_one():
    from mirrorsim.language.describe import best_words

    meanings = {w: (c, m, SPREAD[c]) for c, vs in WORLD.items() for w, m in vs.items()}
    meanings["thing"] = ("colour", [0.5, 0.3, 0.3], np.eye(3))  # a function word's broad fit
    lex = hand_lexicon(meanings)
    o = ObjectFeatures(
        [0, 0], [0, 0, 1, 1], {"colour": [0.75, 0.15, 0.15], "shape": [1, 1, 0, 0], "size": [0.01]}
    )
    assert best_words(lex, o)["colour"][0] == "thing"  # the least Mahalanobis distance
    assert likely_words(lex, o) == {"colour": "red", "shape": "circle", "size": "small"}
