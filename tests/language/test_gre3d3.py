"""GRE3D3 (real data): parsing, layout, the corpus, folds by participant."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from mirrorsim.io import InputError
from mirrorsim.language.corpus import read_corpus
from mirrorsim.language.gre3d3 import (
    TARGETS,
    gre3d3_corpus,
    layout_scene,
    load_gre3d3,
    participant_folds,
)


@pytest.fixture
def root(shared_data):
    path = shared_data / "gre3d3"
    if not path.is_dir():
        pytest.skip(f"{path} is absent")
    return path


def test_counts(root):
    d = load_gre3d3(root)
    assert len(d.trials) == 630
    assert len(d.participants) == 63
    assert len(d.scenes) == 20
    per_participant = Counter(t.participant for t in d.trials)
    assert set(per_participant.values()) == {10}
    assert all(len(s.objects) == 3 for s in d.scenes.values())
    assert {n: s.target for n, s in d.scenes.items()} == dict(TARGETS)
    assert (
        sum(t.uses_relation for t in d.trials)
        == Counter(p for t in d.trials for p in t.pattern)["rel"]
    )


def test_typos_and_synonyms_are_kept(root):
    d = load_gre3d3(root)
    originals = " ".join(t.original for t in d.trials).split()
    assert "box" in originals and "infront" in originals
    t = next(t for t in d.trials if t.id == "p2s2")
    assert t.original == "red ball infront of the large yellow cube"
    assert t.cleaned == "red ball in-front-of large yellow cube"
    assert t.pattern == ("tg_col", "tg_type", "rel", "lm_size", "lm_col", "lm_type")


def test_layout_keeps_the_relations(root):
    d = load_gre3d3(root)
    contradictions = []
    for sc in d.scenes.values():
        lay = layout_scene(sc)
        pos = {o.id: lay.objects[k].center for k, o in enumerate(sc.objects)}
        for k, o in enumerate(sc.objects):
            assert lay.objects[k].kind == ("square" if o.type == "cube" else "circle")
            assert lay.objects[k].colour == o.colour
            for other in o.relations["on-top-of"]:
                assert pos[o.id][1] < pos[other][1] and abs(pos[o.id][0] - pos[other][0]) < 1
            for other in o.relations["in-front-of"]:
                assert pos[o.id][1] > pos[other][1]
            for rel, sign in (("left-of", -1), ("right-of", 1)):
                for other in o.relations[rel]:
                    loc_other = sc.objects[sc.index(other)].loc
                    if o.loc != loc_other and (o.loc == "right-hand") != (sign > 0):
                        contradictions.append((sc.number, o.id, rel, other))
                        continue  # the data contradicts itself; the layout follows "loc"
                    assert sign * (pos[o.id][0] - pos[other][0]) > 0, (sc.number, o.id, rel, other)
    # scene 6 says c1 (left-hand) is right of c2 (right-hand), and c2 left of c1
    assert contradictions == [(6, "c1", "right-of", "c2"), (6, "c2", "left-of", "c1")]


def test_corpus_targets_landmarks_and_folds(root, tmp_path):
    g = gre3d3_corpus(root, np.random.default_rng(0), out=tmp_path)
    c = g.corpus
    assert len(c) == 630 and not c.skipped
    for s, tr in zip(c.samples, g.trials, strict=True):
        sc = g.data.scenes[tr.scene]
        target = sc.objects[sc.index(sc.target)]
        # the perceived target has the target's colour (reds are red, ...)
        col = s.objects[s.target]["colour"]
        assert {"red": 0, "green": 1, "blue": 2}.get(target.colour, 0) == int(
            np.argmax(col)
        ) or target.colour == "yellow"
        assert s.salience.argmax() == s.target
        assert (s.landmark is not None) == (tr.uses_relation and sc.landmark is not None)
        assert s.speaker == str(tr.participant)
    folds = participant_folds(c.samples, 7, np.random.default_rng(0))
    assert sum(len(test) for _, test in folds) == 630
    for train, test in folds:
        assert not {c.samples[i].speaker for i in train} & {c.samples[i].speaker for i in test}
    # the written corpus reads back through the ordinary reader
    back = read_corpus(tmp_path / "corpus.jsonl")
    assert len(back) == 630 and back.samples[0].speaker == c.samples[0].speaker
    assert len(list((tmp_path / "img").glob("scene_*.png"))) == 20


def test_missing_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="scenes file not found"):
        load_gre3d3(tmp_path)


def test_sizes_are_relative_to_the_comparison_class(root):
    # the size channel: smaller than another object of the same type (negative), larger
    # (positive), 0 where no other object of its type has another size
    g = gre3d3_corpus(root, np.random.default_rng(0))
    kinds = Counter()
    for s, tr in zip(g.corpus.samples, g.trials, strict=True):
        sc = g.data.scenes[tr.scene]
        for idx, oid in ((s.target, sc.target), (s.landmark, sc.landmark)):
            if idx is None:
                continue
            o = sc.objects[sc.index(oid)]
            sizes = {p.size for p in sc.objects if p.type == o.type and p.id != o.id}
            v = float(s.objects[idx]["size"][0])
            if sizes - {o.size}:
                assert (v < -1.0) if o.size == "small" else (v > 1.0), (tr.id, oid, v)
                kinds[o.size] += 1
            else:
                assert abs(v) < 0.3, (tr.id, oid, v)
                kinds["same"] += 1
    assert min(kinds.values()) > 20  # every case is checked
    area = gre3d3_corpus(root, np.random.default_rng(0), size="area")
    assert all(float(s.objects[s.target]["size"][0]) > 0 for s in area.corpus.samples)
    with pytest.raises(ValueError, match="size"):
        gre3d3_corpus(root, np.random.default_rng(0), size="volume")


def test_size_words_are_grounded_against_the_comparison_class(root):
    """Half the participants teach "small" in the size channel; with the area as size
    (every target small) no size word is grounded there."""
    from mirrorsim.language.features import Corpus
    from mirrorsim.language.lexicon import LearnParams, learn_lexicon

    classes = {}
    for size in ("comparison", "area"):
        g = gre3d3_corpus(root, np.random.default_rng(0), size=size)
        train, _ = participant_folds(g.corpus.samples, 2, np.random.default_rng(0))[0]
        lex = learn_lexicon(
            Corpus(tuple(g.corpus.samples[i] for i in train)), LearnParams(two_rounds=False)
        )
        classes[size] = {w: lex.word_class(w) for w in ("small", "smaller", "the", "cube")}
    assert classes["comparison"]["small"] == classes["comparison"]["smaller"] == "size"
    assert classes["comparison"]["the"] != "size" and classes["comparison"]["cube"] == "shape"
    assert "size" not in {classes["area"]["small"], classes["area"]["smaller"]}
