"""The contract of the teacher style ``heldout_2`` (docs/teacher-styles.md), without the learner.

The style is checked against its own interface only: files written and valid, images real
pictures of the declared size, ground truth consistent with the utterances and the scenes,
determinism for a seed and variety across seeds, and its own listener.
"""

from __future__ import annotations

import inspect
import json
import math
import re

import numpy as np
import pytest
from PIL import Image

from mirrorsim.language.teachers import heldout_2 as style

N_CORPUS = 24
N_TESTS = 30
CHANNELS = {"colour", "shape", "size", "spatial", None}
RELATIONS = {"left", "right", "above", "below", "near"}
TEACHER_DEG = 30.0  # the interface: a relation is used only within 30 degrees of its axis
POINTING_DEG = 10.0 + 2.0  # the style's stated noise bound, plus rounding of the stored ray
SPLIT = re.compile(r"[^a-z0-9']+")


def words(utterance: str) -> list[str]:
    return [w for w in SPLIT.split(utterance.lower()) if w]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("heldout_2")
    paths = style.write_corpus(out, n=N_CORPUS, seed=3)
    lines = [json.loads(x) for x in paths["corpus"].read_text().splitlines()]
    truth = json.loads(paths["truth"].read_text())
    return paths, lines, truth


@pytest.fixture(scope="module")
def tests(tmp_path_factory):
    out = tmp_path_factory.mktemp("heldout_2_tests")
    path = style.write_tests(out, n=N_TESTS, seed=4)
    return path, [json.loads(x) for x in path.read_text().splitlines()]


def index_of(objects, xy):
    hits = [i for i, o in enumerate(objects) if o["xy"] == xy]
    assert len(hits) == 1, f"{xy} is not exactly one object of the scene: {objects}"
    return hits[0]


def test_interface_names_and_signatures():
    assert style.NAME == "heldout_2"
    assert isinstance(style.DESCRIPTION, str) and len(style.DESCRIPTION.split()) > 40
    corpus_sig = inspect.signature(style.write_corpus).parameters
    assert list(corpus_sig) == ["out", "n", "seed"]
    assert (corpus_sig["n"].default, corpus_sig["seed"].default) == (270, 0)
    tests_sig = inspect.signature(style.write_tests).parameters
    assert list(tests_sig) == ["out", "n", "seed"]
    assert (tests_sig["n"].default, tests_sig["seed"].default) == (200, 1)
    assert list(inspect.signature(style.listen).parameters) == ["objects", "utterance"]


def test_corpus_files_and_lines(corpus):
    paths, lines, truth = corpus
    assert set(paths) == {"corpus", "truth", "images"}
    assert paths["corpus"].is_file() and paths["truth"].is_file() and paths["images"].is_dir()
    assert len(lines) == N_CORPUS
    for number, line in enumerate(lines, 1):
        assert set(line) <= {"image", "utterance", "pointing"}, line
        assert (paths["corpus"].parent / line["image"]).is_file()
        assert words(line["utterance"]), f"line {number}: empty utterance"
        if "pointing" in line:
            origin = np.array(line["pointing"]["origin"], float)
            direction = np.array(line["pointing"]["direction"], float)
            assert origin.shape == (2,) and direction.shape == (2,)
            assert 0 <= origin[0] < style.IMAGE_SIZE[0] and 0 <= origin[1] < style.IMAGE_SIZE[1]
            np.testing.assert_allclose(np.hypot(*direction), 1.0, atol=1e-3)
    assert set(truth) == {"style", "meanings", "relations", "lines", "scenes"}
    assert truth["style"] == style.NAME
    assert set(truth["lines"]) == {str(i) for i in range(1, N_CORPUS + 1)}
    assert set(truth["scenes"]) == {line["image"] for line in lines}


def test_images_are_real_pictures_of_the_declared_size(corpus, tests):
    paths, lines, truth = corpus
    tests_path, items = tests
    images = [paths["corpus"].parent / line["image"] for line in lines]
    images += [tests_path.parent / item["image"] for item in items[:6]]
    for path in images:
        with Image.open(path) as img:
            assert img.format == "PNG" and img.mode == "RGB"
            assert img.size == style.IMAGE_SIZE
            pixels = np.asarray(img, float)
        assert pixels.std() > 10, f"{path} is nearly flat"
        assert len(np.unique(pixels.reshape(-1, 3)[::97], axis=0)) > 200, f"{path}: few colours"


def test_pieces_show_their_paint_at_their_centre(corpus):
    """At a piece's centre the picture has that piece's hue, not the bench's (arcs excepted:
    a bent band's centre lies off the band)."""
    paths, lines, truth = corpus
    palette = {k: np.array(v, float) for k, v in style.PALETTE.items()}
    right = total = 0
    for line in lines:
        pixels = np.asarray(Image.open(paths["corpus"].parent / line["image"]), float)
        for obj in truth["scenes"][line["image"]]:
            if obj["shape"] == "arc":
                continue
            x, y = (int(round(v)) for v in obj["xy"])
            seen = np.median(pixels[y - 2 : y + 3, x - 2 : x + 3].reshape(-1, 3), axis=0)
            chroma = seen / seen.sum()
            nearest = min(
                palette, key=lambda k: np.abs(palette[k] / palette[k].sum() - chroma).sum()
            )
            right += nearest == obj["colour"]
            total += 1
    assert total > 50
    assert right / total >= 0.85, f"{right}/{total} pieces show their paint"


def test_meanings_cover_every_word_and_are_well_formed(corpus, tests):
    _, lines, truth = corpus
    meanings = truth["meanings"]
    assert meanings == style.MEANINGS
    for word, meaning in meanings.items():
        assert set(meaning) == {"channel", "category"}, word
        assert meaning["channel"] in CHANNELS, word
        assert (meaning["channel"] is None) == (meaning["category"] is None), word
        if meaning["channel"] == "spatial":
            assert meaning["category"] in RELATIONS, word
    for typo in style.TYPOS.values():
        assert meanings[typo]["channel"] is None
    said = [line["utterance"] for line in lines] + [item["utterance"] for item in tests[1]]
    for utterance in said:
        unknown = [w for w in words(utterance) if w not in meanings]
        assert not unknown, f"{utterance!r}: {unknown} missing from meanings"
    for phrase, relation in truth["relations"].items():
        assert relation in RELATIONS, phrase
        spatial = [w for w in words(phrase) if meanings[w]["channel"] == "spatial"]
        assert [meanings[w]["category"] for w in spatial] == [relation], phrase
    # every category a content word names is one the scenes use
    cats = {ch: set() for ch in ("colour", "shape", "size")}
    for objects in truth["scenes"].values():
        for obj in objects:
            for ch in cats:
                cats[ch].add(obj[ch])
    for word, meaning in meanings.items():
        if meaning["channel"] in cats:
            assert meaning["category"] in {*style.PALETTE, *style.SHAPES, *style.SIZE_AREA}, word


def relation_is_clear(relation, target, landmark, objects):
    t, lm = np.array(target, float), np.array(landmark, float)
    if relation == "near":
        others = [np.array(o["xy"], float) for o in objects if o["xy"] != target]
        return np.allclose(min(others, key=lambda p: np.hypot(*(p - t))), lm)
    axis = {"left": (-1, 0), "right": (1, 0), "above": (0, -1), "below": (0, 1)}[relation]
    v = t - lm
    return np.dot(v, axis) / np.hypot(*v) >= math.cos(math.radians(TEACHER_DEG))


def test_truth_lines_describe_objects_that_exist(corpus):
    _, lines, truth = corpus
    kinds = set()
    for number, line in enumerate(lines, 1):
        entry = truth["lines"][str(number)]
        objects = truth["scenes"][line["image"]]
        assert 4 <= len(objects) <= 7
        t = index_of(objects, entry["target_xy"])
        kinds.add(entry["kind"])
        if entry["kind"] == "simple":
            assert entry["landmark_xy"] is None and entry["relation"] is None
        else:
            assert entry["kind"] == "complex"
            assert index_of(objects, entry["landmark_xy"]) != t
            assert entry["relation"] in RELATIONS
            assert relation_is_clear(
                entry["relation"], entry["target_xy"], entry["landmark_xy"], objects
            )
        for obj in objects:
            x0, y0, x1, y1 = obj["bbox"]
            assert 0 <= x0 < obj["xy"][0] < x1 <= style.IMAGE_SIZE[0]
            assert 0 <= y0 < obj["xy"][1] < y1 <= style.IMAGE_SIZE[1]
            assert obj["colour"] in style.PALETTE and obj["shape"] in style.SHAPES
            assert obj["size"] in style.SIZE_AREA
        if not set(words(line["utterance"])) & set(style.TYPOS.values()):
            assert style.listen(objects, line["utterance"]) == t, (number, line["utterance"])
    assert kinds == {"simple", "complex"}


def test_pointing_aims_at_the_target_or_now_and_then_elsewhere(corpus):
    _, lines, truth = corpus
    at_target = 0
    for number, line in enumerate(lines, 1):
        entry = truth["lines"][str(number)]
        if "pointing" not in line:
            assert entry["pointed_at_target"] is False
            continue
        origin = np.array(line["pointing"]["origin"])
        direction = np.array(line["pointing"]["direction"])

        def error(xy, origin=origin, direction=direction):
            v = np.array(xy) - origin
            return math.degrees(math.acos(np.clip(np.dot(v, direction) / np.hypot(*v), -1, 1)))

        objects = truth["scenes"][line["image"]]
        aimed = min(objects, key=lambda o: error(o["xy"]))
        assert error(aimed["xy"]) <= POINTING_DEG, number
        if entry["pointed_at_target"]:
            assert error(entry["target_xy"]) <= POINTING_DEG, number
            at_target += 1
    assert at_target >= 0.7 * len(lines)


def command_fits(objects, utterance):
    """The objects every content word of a command fits, read from the meanings alone."""
    wanted = {}
    for w in words(utterance):
        meaning = style.MEANINGS[w]
        if meaning["channel"] is not None:
            wanted.setdefault(meaning["channel"], set()).add(meaning["category"])
    assert wanted and "spatial" not in wanted, utterance
    return [i for i, o in enumerate(objects) if all(cats == {o[ch]} for ch, cats in wanted.items())]


def test_test_items_are_valid_and_resolved_by_the_listener(tests):
    path, items = tests
    assert path.name == "tests.jsonl" and len(items) == N_TESTS
    assert {item["kind"] for item in items} == {"simple", "complex", "command"}
    resolved = described = 0
    for item in items:
        assert set(item) == {
            "image",
            "kind",
            "utterance",
            "target_xy",
            "landmark_xy",
            "objects",
            "matching",
        }
        assert (path.parent / item["image"]).is_file()
        objects = item["objects"]
        t = index_of(objects, item["target_xy"])
        assert t in item["matching"]
        if item["kind"] == "command":
            assert item["landmark_xy"] is None
            assert item["matching"] == command_fits(objects, item["utterance"])
            expected = item["matching"][0] if len(item["matching"]) == 1 else None
            assert style.listen(objects, item["utterance"]) == expected
            continue
        assert item["matching"] == [t]
        if item["kind"] == "complex":
            assert index_of(objects, item["landmark_xy"]) != t
        else:
            assert item["landmark_xy"] is None
        described += 1
        resolved += style.listen(objects, item["utterance"]) == t
    assert resolved >= 0.95 * described, f"{resolved}/{described}"


SCENE = [
    {"xy": [80, 300], "colour": "red", "shape": "circle", "size": "large"},
    {"xy": [300, 300], "colour": "blue", "shape": "square", "size": "small"},
    {"xy": [300, 100], "colour": "red", "shape": "circle", "size": "small"},
    {"xy": [520, 310], "colour": "green", "shape": "triangle", "size": "large"},
    {"xy": [700, 300], "colour": "yellow", "shape": "triangle", "size": "medium"},
]


@pytest.mark.parametrize(
    ("utterance", "expected"),
    [
        ("the blue square", 1),
        ("red circle left of blue square", 0),
        ("the red circle behind the blue square", 2),
        ("big green one to the left of the yellow triangle", 3),
        ("the triangle which is large and green", 3),
        ("next to the tile in cobalt you will find the big dot", 0),
        ("on the right of the green wedge is the triangle", 4),
        ("the one in front of the small scarlet circle", 1),
        ("hmm the zorblax wee square", 1),  # an unknown word is skipped
        ("the red circle", None),  # two fit
        ("the purple bar", None),  # none fits
        ("the red blue circle", None),  # contradictory
        ("", None),
        ("please look at this one", None),
        ("the triangle right of the white square", None),  # no such landmark
    ],
)
def test_listener_on_phrasings_it_did_not_write(utterance, expected):
    assert style.listen(SCENE, utterance) == expected


def test_listener_without_objects_or_positions():
    assert style.listen([], "the red circle") is None
    with pytest.raises(ValueError, match="xy"):
        style.listen([{"colour": "red", "shape": "circle", "size": "small"}] * 2, "dot near dot")


def test_same_seed_same_files_other_seed_other_files(tmp_path):
    a = style.write_corpus(tmp_path / "a", n=3, seed=11)
    b = style.write_corpus(tmp_path / "b", n=3, seed=11)
    c = style.write_corpus(tmp_path / "c", n=3, seed=12)
    assert a["corpus"].read_bytes() == b["corpus"].read_bytes()
    assert a["truth"].read_bytes() == b["truth"].read_bytes()
    for name in ("0001.png", "0003.png"):
        assert (a["images"] / name).read_bytes() == (b["images"] / name).read_bytes()
        assert (a["images"] / name).read_bytes() != (c["images"] / name).read_bytes()
    assert a["corpus"].read_text() != c["corpus"].read_text()
    ta = style.write_tests(tmp_path / "a", n=3, seed=11)
    tb = style.write_tests(tmp_path / "b", n=3, seed=11)
    tc = style.write_tests(tmp_path / "c", n=3, seed=12)
    assert ta.read_bytes() == tb.read_bytes() != tc.read_bytes()
    # the tests are new scenes, not the corpus's, even for the same seed number
    scenes = json.loads(a["truth"].read_text())["scenes"].values()
    assert all(json.loads(x)["objects"] not in scenes for x in ta.read_text().splitlines())


@pytest.mark.parametrize("bad", [0, -3, 2.5, "10", True])
def test_bad_sizes_are_refused(tmp_path, bad):
    with pytest.raises(ValueError, match="n must be a positive integer"):
        style.write_corpus(tmp_path, n=bad)
    with pytest.raises(ValueError, match="n must be a positive integer"):
        style.write_tests(tmp_path, n=bad)
