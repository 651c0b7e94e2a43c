"""The JSON Lines corpus: line-numbered skips, objects instead of images, round trips, CLI."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.io import InputError
from mirrorsim.language.corpus import read_corpus, require_samples, sample_record, write_corpus
from mirrorsim.language.features import ObjectFeatures, Sample, tokenize
from mirrorsim.language.scene import Scene, SceneObject, render_scene
from mirrorsim.sim.shapes_render import write_png

ATOL = 1e-9


def _objects_json():
    return [
        {"centroid": [100, 100], "colour": [1, 0, 0], "shape": [1, 1, 0, 0], "size": [0.01]},
        {"centroid": [300, 120], "bbox": [280, 100, 320, 140], "colour": [0, 0, 1], "shape": [1, 0.1, 0, 0],
         "size": [0.02]},
    ]  # fmt: skip


def _scene_image(path, rng):
    scene = Scene(
        640,
        480,
        (
            SceneObject(
                "circle", "red", "large", np.array([200.0, 200.0]), 40.0, 0.0, (0.8, 0.1, 0.1)
            ),
            SceneObject(
                "square", "blue", "small", np.array([450.0, 220.0]), 25.0, 0.3, (0.1, 0.2, 0.8)
            ),
        ),
    )
    write_png(path, render_scene(scene, rng))
    return scene


@pytest.fixture
def corpus_dir(tmp_path, rng):
    (tmp_path / "img").mkdir()
    _scene_image(tmp_path / "img" / "a.png", rng)
    blank = Scene(640, 480, ())
    write_png(tmp_path / "img" / "blank.png", render_scene(blank, rng))
    (tmp_path / "img" / "text.png").write_text("not an image")
    good_pointing = {"origin": [200, 470], "direction": [0, -1]}
    lines = [
        json.dumps({"image": "img/a.png", "utterance": "the red circle", "pointing": good_pointing}),  # 1
        "{not json",  # 2
        json.dumps({"image": "img/missing.png", "utterance": "a thing"}),  # 3
        json.dumps({"image": "img/text.png", "utterance": "a thing"}),  # 4
        json.dumps({"image": "img/blank.png", "utterance": "nothing here"}),  # 5
        json.dumps({"image": "img/a.png", "utterance": "red", "pointing": {"origin": [900, 10], "direction": [1, 0]}}),
        "",  # 7: blank, ignored
        json.dumps({"objects": _objects_json(), "utterance": "the blue square", "salience": [1, 3], "speaker": "A",
                    "target": 1}),  # 8
        json.dumps({"utterance": "no scene"}),  # 9
        json.dumps({"image": "img/a.png", "utterance": "   "}),  # 10
        json.dumps({"objects": [{"centroid": [1, 2], "colour": [1, 0]}], "utterance": "bad"}),  # 11
        json.dumps({"image": "img/a.png", "utterance": "x", "pointing": {"origin": [1, 1], "direction": [0, 0]}}),
        json.dumps([1, 2]),  # 13
        json.dumps({"objects": _objects_json(), "utterance": "salience", "salience": [1]}),  # 14
        json.dumps({"image": "img/a.png", "utterance": "the blue one", "pointing": {"origin": [450, 470],
                                                                                      "direction": [0, -1]}}),  # 15
    ]  # fmt: skip
    (tmp_path / "corpus.jsonl").write_text("\n".join(lines) + "\n")
    return tmp_path


def test_reader_skips_each_bad_line_with_its_number(corpus_dir):
    c = read_corpus(corpus_dir / "corpus.jsonl")
    assert [s.line for s in c] == [1, 8, 15]
    reasons = dict(c.skipped)
    assert reasons[2].startswith("bad JSON")
    assert reasons[3] == "missing image: img/missing.png"
    assert reasons[4].startswith("unreadable image")
    assert reasons[5] == "no objects found: img/blank.png"
    assert reasons[6].startswith("pointing outside the image: origin (900, 10)")
    assert reasons[9].startswith("no scene")
    assert reasons[10].startswith("missing utterance")
    assert reasons[11].startswith("bad objects: object 0")
    assert reasons[12].startswith("bad pointing")
    assert reasons[13].startswith("bad record")
    assert reasons[14].startswith("bad salience")
    assert 7 not in reasons
    assert sum(c.skip_reasons().values()) == len(c.skipped) == 11


def test_image_lines_are_perceived_and_attended(corpus_dir):
    c = read_corpus(corpus_dir / "corpus.jsonl")
    s1, s8, s15 = c.samples
    assert s1.n_objects == 2 and s1.words == ("the", "red", "circle")
    assert s1.salience.argmax() == int(np.argmin([abs(o.centroid[0] - 200) for o in s1.objects]))
    assert s15.salience.argmax() != s1.salience.argmax()
    assert s1.image == "img/a.png" and s1.line == 1 and s1.source.endswith("corpus.jsonl")
    # the same image is perceived once: the object tuples are shared
    assert s1.objects is s15.objects
    # objects line: salience normalised, target and speaker kept
    assert_allclose(s8.salience, [0.25, 0.75], atol=ATOL)
    assert s8.target == 1 and s8.speaker == "A" and s8.pointing is None
    assert_allclose(s8.objects[1].bbox, [280, 100, 320, 140])


def test_spread_salience_is_discarded_or_kept(tmp_path):
    objs = [
        {"centroid": [100, 100], "colour": [1, 0, 0], "shape": [1, 1, 0, 0], "size": [0.01]},
        {"centroid": [110, 100], "colour": [0, 1, 0], "shape": [1, 1, 0, 0], "size": [0.01]},
        {"centroid": [120, 100], "colour": [0, 0, 1], "shape": [1, 1, 0, 0], "size": [0.01]},
    ]
    rec = {
        "objects": objs,
        "utterance": "one of these",
        "pointing": {"origin": [110, 400], "direction": [0, -1]},
    }
    (tmp_path / "c.jsonl").write_text(json.dumps(rec) + "\n")
    c = read_corpus(tmp_path / "c.jsonl", discard_spread=True)  # the thesis's discard
    assert len(c) == 0 and c.skipped[0][1].startswith("salience too spread")
    # default: kept as a bag over the salient objects, and listed as such
    kept = read_corpus(tmp_path / "c.jsonl")
    assert len(kept) == 1 and kept.samples[0].salience.max() < 0.5
    assert kept.spread == (1,) and kept.skipped == ()


def test_pointing_at_nothing_is_skipped_even_when_spread_is_kept(tmp_path):
    objs = [
        {"centroid": [100, 100], "colour": [1, 0, 0], "shape": [1, 1, 0, 0], "size": [0.01]},
        {"centroid": [140, 100], "colour": [0, 1, 0], "shape": [1, 1, 0, 0], "size": [0.01]},
    ]
    rec = {
        "objects": objs,
        "utterance": "the red one",
        "pointing": {"origin": [120, 400], "direction": [0, 1]},  # away from every object
    }
    (tmp_path / "c.jsonl").write_text(json.dumps(rec) + "\n")
    c = read_corpus(tmp_path / "c.jsonl")
    assert len(c) == 0 and c.skipped[0][0] == 1
    assert c.skipped[0][1].startswith("points at no object")


def test_round_trip_objects_lines(tmp_path, rng):
    objs = tuple(
        ObjectFeatures(rng.uniform(0, 600, 2), [0, 0, 1, 1], {"colour": rng.uniform(0, 1, 3),
                       "shape": rng.uniform(0, 1, 4), "size": [0.01]})
        for _ in range(3)
    )  # fmt: skip
    samples = [
        Sample(
            "the red one",
            tokenize("the red one"),
            objs,
            salience=np.array([0.7, 0.2, 0.1]),
            target=0,
        ),
        Sample("a blue square", tokenize("a blue square"), objs),
    ]
    n = write_corpus(tmp_path / "rt.jsonl", [sample_record(s, with_truth=True) for s in samples])
    assert n == 2
    back = read_corpus(tmp_path / "rt.jsonl")
    assert len(back) == 2 and not back.skipped
    for a, b in zip(samples, back.samples, strict=True):
        assert a.words == b.words and a.target == b.target
        assert all(x.same_as(y, atol=1e-12) for x, y in zip(a.objects, b.objects, strict=True))
    assert_allclose(back.samples[0].salience, [0.7, 0.2, 0.1])
    assert back.samples[1].salience is None


def test_truth_sidecar_sets_target_by_position(corpus_dir):
    truth = {
        "lines": {
            "1": {"target_xy": [200, 200]},
            "15": {"target_xy": [450, 220], "landmark_xy": [200, 200]},
        }
    }
    c = read_corpus(corpus_dir / "corpus.jsonl", truth=truth)
    s1, _, s15 = c.samples
    assert_allclose(s1.objects[s1.target].centroid, [200, 200], atol=1.5)
    assert_allclose(s15.objects[s15.target].centroid, [450, 220], atol=1.5)
    assert s15.landmark == s1.target


def test_empty_result_is_an_input_error(tmp_path):
    (tmp_path / "bad.jsonl").write_text("{oops\n\n[]\n")
    c = read_corpus(tmp_path / "bad.jsonl")
    with pytest.raises(
        InputError, match=r"no usable samples \(2 lines skipped; bad JSON: 1, bad record: 1\)"
    ):
        require_samples(c)
    with pytest.raises(InputError, match="corpus file not found"):
        read_corpus(tmp_path / "nope.jsonl")


def _run_cli(monkeypatch, *args: str) -> int:
    from mirrorsim import cli

    monkeypatch.setattr(sys, "argv", ["mirrorsim", *args])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    return int(exc.value.code or 0)


def test_cli_perceive_prints_objects_and_exits_2_on_bad_input(corpus_dir, monkeypatch, capsys):
    assert _run_cli(monkeypatch, "ground", "perceive", str(corpus_dir / "img" / "a.png")) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["objects"]) == 2 and len(doc["spatial"]) == 2
    assert doc["channels"] == {"colour": 3, "shape": 4, "size": 1}
    assert _run_cli(monkeypatch, "ground", "perceive", str(corpus_dir / "img" / "text.png")) == 2
    assert "readable PNG" in " ".join(capsys.readouterr().err.split())
    assert (
        _run_cli(monkeypatch, "ground", "corpus", "--out", str(corpus_dir / "t"), "--size", "0")
        == 2
    )


def test_cli_corpus_writes_a_readable_corpus(tmp_path, monkeypatch, capsys):
    out = tmp_path / "c"
    assert (
        _run_cli(monkeypatch, "ground", "corpus", "--out", str(out), "--size", "4", "--seed", "2")
        == 0
    )
    c = read_corpus(out / "corpus.jsonl", truth=out / "truth.json", discard_spread=False)
    assert len(c) == 4 and all(s.target is not None for s in c)
    assert (out / "corpus.jsonl.perceived.json").is_file()


def test_perception_cache_is_written_reused_and_invalidated(corpus_dir, monkeypatch):
    from mirrorsim.language import corpus as corpus_mod

    path = corpus_dir / "corpus.jsonl"
    first = read_corpus(path, cache=True)
    cfile = corpus_mod.cache_path(path)
    assert cfile.is_file()
    calls = []
    real = corpus_mod._perceive_file
    monkeypatch.setattr(corpus_mod, "_perceive_file", lambda a: calls.append(a) or real(a))
    again = read_corpus(path)  # default: use the valid cache, perceive nothing found there
    assert [s.line for s in again] == [s.line for s in first]
    assert all(
        x.same_as(y, atol=1e-12)
        for x, y in zip(first.samples[0].objects, again.samples[0].objects, strict=True)
    )
    # only the missing and undecodable images are tried again
    assert sorted(Path(a[0]).name for a in calls) == ["missing.png", "text.png"]
    calls.clear()
    _scene_image(corpus_dir / "img" / "a.png", np.random.default_rng(99))  # the image changes
    read_corpus(path)
    assert "a.png" in [Path(a[0]).name for a in calls]
    calls.clear()
    read_corpus(path, cache=False)
    assert len(calls) == 4  # a, missing, text, blank


@settings(max_examples=25, deadline=None)
@given(
    n_obj=st.integers(1, 6),
    seed=st.integers(0, 2**31 - 1),
    words=st.lists(
        st.sampled_from(["the", "red", "big", "one", "left", "of", "a", "square"]),
        min_size=1,
        max_size=8,
    ),
    with_salience=st.booleans(),
)
def test_objects_lines_round_trip(tmp_path_factory, n_obj, seed, words, with_salience):
    r = np.random.default_rng(seed)
    objs = tuple(
        ObjectFeatures(
            r.uniform(0, 640, 2),
            np.sort(r.uniform(0, 640, 4)),
            {
                "colour": r.uniform(0, 1, 3),
                "shape": r.uniform(0, 1, 4),
                "size": r.uniform(0, 0.1, 1),
            },
        )
        for _ in range(n_obj)
    )
    sal = r.dirichlet(np.ones(n_obj)) if with_salience else None
    utt = " ".join(words)
    sample = Sample(
        utt, tokenize(utt), objs, salience=sal, target=int(r.integers(n_obj)), speaker="s"
    )
    path = tmp_path_factory.mktemp("rt") / "c.jsonl"
    write_corpus(path, [sample_record(sample, with_truth=True)])
    back = read_corpus(path)
    assert not back.skipped and len(back) == 1
    b = back.samples[0]
    assert (
        b.words == sample.words and b.target == sample.target and b.speaker == "s" and b.line == 1
    )
    assert all(x.same_as(y, atol=1e-12) for x, y in zip(objs, b.objects, strict=True))
    if with_salience:
        assert_allclose(b.salience, sal, rtol=1e-12)
    else:
        assert b.salience is None


def test_the_pointing_hand_is_not_an_object():
    from mirrorsim.language.corpus import drop_pointing_hand
    from mirrorsim.language.features import ObjectFeatures, Pointing

    def obj(c, bbox):
        return ObjectFeatures(c, bbox, {"colour": [1, 1, 1], "shape": [1, 1, 0, 0], "size": [0.01]})

    hand = obj([60, 250], [20, 200, 110, 300])  # the finger at (100, 210), the arm behind
    ahead = obj([300, 100], [280, 80, 320, 120])
    under = obj([110, 200], [90, 180, 130, 220])  # the hand reaches over it: centroid ahead
    p = Pointing.make([100, 210], [1, -0.5])
    kept = drop_pointing_hand((hand, ahead, under), p)
    assert kept == (ahead, under)
    # pointing from outside the picture: nothing is dropped
    assert drop_pointing_hand((hand, ahead), Pointing.make([300, 479], [0, -1])) == (hand, ahead)
