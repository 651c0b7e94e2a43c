"""Interface tests of the teacher style ``heldout_4`` (docs/teacher-styles.md).

They check only the documented interface and formats; nothing here runs the learner.
"""

from __future__ import annotations

import hashlib
import json
import math
import re

import pytest
from PIL import Image

from mirrorsim.language import teachers
from mirrorsim.language.teachers import heldout_4

CHANNELS = {"colour", "shape", "size", "spatial", None}
RELATIONS = {"left", "right", "above", "below", "near"}
N_CORPUS, N_TESTS = 10, 24


def _words(text: str) -> list[str]:
    return [w for w in re.split(r"[^a-z0-9']+", text.lower()) if w]


def _digest(folder) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("heldout_4")
    paths = heldout_4.write_corpus(out, n=N_CORPUS, seed=0)
    tests = heldout_4.write_tests(out, n=N_TESTS, seed=1)
    return out, paths, tests


def _read_jsonl(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def test_registry_holds_it_out():
    assert teachers.HELD_OUT == "heldout_4"
    assert "heldout_3" in teachers.RETIRED
    assert teachers.load("heldout_4") is heldout_4
    assert heldout_4.NAME == "heldout_4"
    assert len(heldout_4.DESCRIPTION.split()) > 40


def test_paths_and_sizes(written):
    out, paths, tests = written
    assert set(paths) == {"corpus", "truth", "images"}
    assert paths["images"].is_dir() and tests.name == "tests.jsonl"
    lines, items = _read_jsonl(paths["corpus"]), _read_jsonl(tests)
    assert len(lines) == N_CORPUS and len(items) == N_TESTS
    for record in [*lines, *items]:
        with Image.open(paths["corpus"].parent / record["image"]) as im:
            assert im.format == "PNG"
            assert im.size == (heldout_4.WIDTH, heldout_4.HEIGHT)


def test_deterministic_by_seed(written, tmp_path):
    out, _, _ = written
    heldout_4.write_corpus(tmp_path / "same", n=N_CORPUS, seed=0)
    heldout_4.write_tests(tmp_path / "same", n=N_TESTS, seed=1)
    assert _digest(tmp_path / "same") == _digest(out)
    other = heldout_4.write_corpus(tmp_path / "other", n=3, seed=5)
    first = (out / "corpus.jsonl").read_text().splitlines()[:3]
    assert other["corpus"].read_text().splitlines() != first


def test_pointing_valid_or_absent(written):
    _, paths, _ = written
    truth = json.loads(paths["truth"].read_text())
    lines = _read_jsonl(paths["corpus"])
    for number, line in enumerate(lines, 1):
        assert set(line) <= {"image", "utterance", "pointing"}
        gesture = truth["lines"][str(number)]["pointed_at_target"]
        if "pointing" not in line:
            assert gesture is None
            continue
        assert isinstance(gesture, bool)
        (x, y), (dx, dy) = line["pointing"]["origin"], line["pointing"]["direction"]
        assert 0 <= x < heldout_4.WIDTH and 0 <= y < heldout_4.HEIGHT
        assert math.isfinite(dx) and math.isfinite(dy)
        assert math.hypot(dx, dy) == pytest.approx(1.0, abs=1e-3)


def test_truth_format_and_every_word_has_a_channel(written):
    _, paths, tests = written
    truth = json.loads(paths["truth"].read_text())
    assert set(truth) == {"style", "meanings", "relations", "lines", "scenes"}
    assert truth["style"] == "heldout_4"
    meanings = truth["meanings"]
    assert meanings == heldout_4.meanings()
    for word, meaning in meanings.items():
        assert meaning["channel"] in CHANNELS, word
        assert (meaning["category"] is None) == (meaning["channel"] is None), word
        if meaning["channel"] == "spatial":
            assert meaning["category"] in RELATIONS, word
    for phrase, relation in truth["relations"].items():
        assert relation in RELATIONS
        assert any(meanings[w]["category"] == relation for w in _words(phrase)), phrase
    lines = _read_jsonl(paths["corpus"])
    used = {w for r in [*lines, *_read_jsonl(tests)] for w in _words(r["utterance"])}
    assert used <= set(meanings), used - set(meanings)
    # Every object attribute value has a word of its own channel and category.
    for scene in truth["scenes"].values():
        for obj in scene:
            assert set(obj) == {"xy", "bbox", "colour", "shape", "size"}
            for channel in ("colour", "shape", "size"):
                assert {"channel": channel, "category": obj[channel]} in meanings.values()
    assert len(truth["lines"]) == len(lines)
    for number, line in enumerate(lines, 1):
        info = truth["lines"][str(number)]
        assert info["kind"] in {"simple", "complex"}
        assert line["image"] in truth["scenes"]
        xys = [o["xy"] for o in truth["scenes"][line["image"]]]
        assert info["target_xy"] in xys
        if info["kind"] == "complex":
            assert info["landmark_xy"] in xys and info["relation"] in RELATIONS
        else:
            assert info["landmark_xy"] is None and info["relation"] is None


def test_listen_resolves_its_own_test_items(written):
    _, _, tests = written
    items = _read_jsonl(tests)
    kinds = {item["kind"] for item in items}
    assert {"simple", "complex"} <= kinds
    described = [it for it in items if it["kind"] != "command"]
    hits = 0
    for item in described:
        target = [o["xy"] for o in item["objects"]].index(item["target_xy"])
        assert item["matching"] == [target]
        hits += heldout_4.listen(item["objects"], item["utterance"]) == target
    assert hits / len(described) >= 0.95
    for item in items:
        assert item["matching"], item
        if item["kind"] == "command":
            expected = item["matching"][0] if len(item["matching"]) == 1 else None
            assert heldout_4.listen(item["objects"], item["utterance"]) == expected


def test_listen_reads_other_programs_word_order():
    objects = [
        {"xy": [100.0, 200.0], "colour": "scarlet", "shape": "heart", "size": "huge"},
        {"xy": [220.0, 205.0], "colour": "navy", "shape": "kite", "size": "tiny"},
        {"xy": [340.0, 200.0], "colour": "scarlet", "shape": "kite", "size": "huge"},
        {"xy": [225.0, 90.0], "colour": "lime", "shape": "arrow", "size": "medium"},
    ]
    listen = heldout_4.listen
    assert listen(objects, "the navy kite") == 1
    assert listen(objects, "scarlet kite") == 2
    assert listen(objects, "the scarlet one") is None  # two fit
    assert listen(objects, "the crimson one") is None  # not a word of this style: nothing said
    assert listen(objects, "scarlet one left of navy kite") == 0
    assert listen(objects, "huge scarlet one to the right of the tiny kite") == 2
    assert listen(objects, "the arrow behind the navy kite") == 3
    assert listen(objects, "the kite in front of the lime arrow") == 1
    assert listen(objects, "next to the lime arrow, there's a kite") == 1
    assert listen(objects, "the kite, not the navy one") == 2
    assert listen(objects, "the green square") is None


def test_bad_input_is_named():
    with pytest.raises(ValueError, match=r"objects\[1\].*'xy'"):
        heldout_4.listen([{"xy": [1, 2], "colour": "lime"}, {"colour": "navy"}], "the lime one")
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        heldout_4.write_tests("unused-folder", n=0)
