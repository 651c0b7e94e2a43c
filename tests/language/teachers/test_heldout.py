"""Contract tests of the held-out teacher style (issue 8).

The checks read only the files the style writes and its public interface: the corpus and the
truth agree with each other, every utterance is true of its scene by the style's own meanings,
the pointing is near its target, and the listener resolves the test items.
"""

import json
import math
import re

import cv2
import numpy as np
import pytest

from mirrorsim.language.teachers import heldout

SIZE = (320, 240)
N_CORPUS = 25
N_TESTS = 40
RELATIONS = {"left", "right", "above", "below", "near"}
CHANNELS = {"colour", "shape", "size", "spatial", None}
TAN30 = math.tan(math.radians(30.0))


def _words(text):
    """Words of an utterance, split as the interface says."""
    return re.findall(r"[a-z0-9']+", text.lower())


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """A small corpus of seed 0: (folder, returned paths, lines, truth)."""
    out = tmp_path_factory.mktemp("heldout_corpus")
    paths = heldout.write_corpus(out, N_CORPUS, 0, image_size=SIZE)
    lines = [json.loads(x) for x in paths["corpus"].read_text().splitlines()]
    truth = json.loads(paths["truth"].read_text())
    return out, paths, lines, truth


@pytest.fixture(scope="module")
def tests_file(tmp_path_factory):
    """A small test file of seed 1: (folder, path, items)."""
    out = tmp_path_factory.mktemp("heldout_tests")
    path = heldout.write_tests(out, N_TESTS, 1, image_size=SIZE)
    return out, path, [json.loads(x) for x in path.read_text().splitlines()]


def _stated(words, meanings):
    """Attributes stated by `words`: {channel: set of categories}."""
    out = {}
    for w in words:
        m = meanings[w]
        if m["channel"] in ("colour", "shape", "size"):
            out.setdefault(m["channel"], set()).add(m["category"])
    return out


def _fits(obj, stated):
    """Whether `obj` has every attribute in `stated`."""
    return all(cats == {obj[ch]} for ch, cats in stated.items())


def _relation_holds(relation, objects, t, lm):
    """The interface's relation, computed here from the centroids."""
    xy = np.array([o["xy"] for o in objects], dtype=float)
    dx, dy = xy[t] - xy[lm]
    if relation == "left":
        return dx < 0 and abs(dy) <= TAN30 * abs(dx)
    if relation == "right":
        return dx > 0 and abs(dy) <= TAN30 * abs(dx)
    if relation == "above":
        return dy < 0 and abs(dx) <= TAN30 * abs(dy)
    if relation == "below":
        return dy > 0 and abs(dx) <= TAN30 * abs(dy)
    d = np.hypot(*(xy - xy[t]).T)
    d[t] = np.inf
    return int(np.argmin(d)) == lm


def _index_of(objects, xy):
    """The one object whose centroid is `xy`."""
    hits = [k for k, o in enumerate(objects) if o["xy"] == xy]
    assert len(hits) == 1, f"{xy} is the centroid of {len(hits)} objects"
    return hits[0]


def test_interface_constants():
    """NAME, DESCRIPTION and the module docstring are there."""
    assert heldout.NAME == "heldout"
    assert isinstance(heldout.DESCRIPTION, str) and len(heldout.DESCRIPTION) > 200
    assert heldout.__doc__ and "held-out" in heldout.__doc__


def test_corpus_files(corpus):
    """write_corpus writes the files of the interface, one readable PNG a line."""
    out, paths, lines, truth = corpus
    assert set(paths) == {"corpus", "truth", "images"}
    assert paths["corpus"].name == "corpus.jsonl" and paths["truth"].name == "truth.json"
    assert len(lines) == N_CORPUS
    assert lines[0]["image"] == "img/0001.png"
    assert truth["style"] == "heldout"
    assert set(truth["lines"]) == {str(i) for i in range(1, N_CORPUS + 1)}
    for line in lines:
        img = cv2.imread(str(out / line["image"]))
        assert img is not None and img.shape == (SIZE[1], SIZE[0], 3)
        assert line["image"] in truth["scenes"]
        assert isinstance(line["utterance"], str) and line["utterance"]


def test_meanings_cover_every_word(corpus):
    """Every word of every utterance has a meaning; relations map to spatial words."""
    _, _, lines, truth = corpus
    meanings = truth["meanings"]
    for m in meanings.values():
        assert m["channel"] in CHANNELS
        if m["channel"] == "spatial":
            assert m["category"] in RELATIONS
    for line in lines:
        for w in _words(line["utterance"]):
            assert w in meanings, f"{w!r} of {line['utterance']!r} is not in meanings"
    for phrase, rel in truth["relations"].items():
        assert rel in RELATIONS
        assert any(meanings[w]["category"] == rel for w in _words(phrase))


def test_targets_are_object_centroids(corpus):
    """Targets and landmarks are object centroids; relations hold; boxes are sane."""
    out, _, lines, truth = corpus
    for i, line in enumerate(lines, 1):
        rec = truth["lines"][str(i)]
        objects = truth["scenes"][line["image"]]
        assert 3 <= len(objects) <= 6
        t = _index_of(objects, rec["target_xy"])
        assert rec["kind"] in ("simple", "complex")
        if rec["kind"] == "complex":
            lm = _index_of(objects, rec["landmark_xy"])
            assert lm != t and rec["relation"] in RELATIONS
            assert _relation_holds(rec["relation"], objects, t, lm)
        for o in objects:
            x0, y0, x1, y1 = o["bbox"]
            assert 0 <= x0 < x1 <= SIZE[0] and 0 <= y0 < y1 <= SIZE[1]
            assert x0 <= o["xy"][0] <= x1 and y0 <= o["xy"][1] <= y1
            assert (x1 - x0) >= 6 and (y1 - y0) >= 4, "an object too small to see"


def test_centroid_pixels_show_the_object_not_the_table(corpus):
    """A saturated object is saturated at its centroid (not grey table or shadow)."""
    out, _, lines, truth = corpus
    img = cv2.imread(str(out / lines[0]["image"])).astype(float)
    hsv = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_BGR2HSV)
    for o in truth["scenes"][lines[0]["image"]]:
        if o["shape"] in ("star", "cross", "heart"):
            continue  # the centroid of a concave outline may fall near an edge
        x, y = (int(round(v)) for v in o["xy"])
        if o["colour"] in ("red", "orange", "yellow", "teal", "magenta"):
            assert hsv[y, x, 1] > 90, f"{o['colour']} object looks grey at its centroid"


def test_every_utterance_is_true_of_its_scene(corpus):
    """Every utterance is true of its scene; simple ones mostly single out."""
    _, _, lines, truth = corpus
    meanings = truth["meanings"]
    n_simple = n_unique = 0
    for i, line in enumerate(lines, 1):
        rec = truth["lines"][str(i)]
        objects = truth["scenes"][line["image"]]
        t = _index_of(objects, rec["target_xy"])
        words = _words(line["utterance"])
        spatial = [j for j, w in enumerate(words) if meanings[w]["channel"] == "spatial"]
        if rec["kind"] == "simple":
            assert not spatial, line["utterance"]
            stated = _stated(words, meanings)
            assert stated and _fits(objects[t], stated), line["utterance"]
            n_simple += 1
            n_unique += sum(_fits(o, stated) for o in objects) == 1
        else:
            j = spatial[0]
            assert meanings[words[j]]["category"] == rec["relation"]
            lm = _index_of(objects, rec["landmark_xy"])
            t_stated = _stated(words[:j], meanings)
            l_stated = _stated(words[j + 1 :], meanings)
            assert t_stated and _fits(objects[t], t_stated), line["utterance"]
            assert l_stated and _fits(objects[lm], l_stated), line["utterance"]
            assert heldout.listen(objects, line["utterance"]) == t
    assert n_simple > 0
    assert n_unique >= 0.6 * n_simple, "simple descriptions should mostly single out"


def test_pointing_is_finite_and_near_the_target(corpus):
    """Pointing is finite, inside the picture and mostly aimed at the target."""
    _, _, lines, truth = corpus
    near = pointed = 0
    for i, line in enumerate(lines, 1):
        rec = truth["lines"][str(i)]
        if "pointing" not in line:
            assert rec["pointed_at_target"] is False
            continue
        origin = np.array(line["pointing"]["origin"], dtype=float)
        d = np.array(line["pointing"]["direction"], dtype=float)
        assert origin.shape == (2,) and d.shape == (2,)
        assert np.all(np.isfinite(origin)) and np.all(np.isfinite(d))
        assert np.linalg.norm(d) > 0.5
        assert -1 <= origin[0] <= SIZE[0] + 1 and -1 <= origin[1] <= SIZE[1] + 1
        v = np.array(rec["target_xy"]) - origin
        along = v @ d / np.linalg.norm(d)
        miss = abs(v[0] * d[1] - v[1] * d[0]) / np.linalg.norm(d)
        pointed += 1
        near += along > 0 and miss < max(12.0, 0.3 * along)
    assert pointed >= 0.75 * len(lines)
    assert near >= 0.7 * pointed


def test_determinism_and_variety(tmp_path):
    """The same seed gives the same files; another seed gives other lines."""
    runs = [
        heldout.write_corpus(tmp_path / name, 8, seed, image_size=SIZE)
        for name, seed in (("a", 0), ("b", 0), ("c", 1))
    ]
    text = [r["corpus"].read_text() for r in runs]
    assert text[0] == text[1]
    assert runs[0]["truth"].read_text() == runs[1]["truth"].read_text()
    for i in (1, 8):
        name = f"{i:04d}.png"
        assert (tmp_path / "a" / "img" / name).read_bytes() == (
            tmp_path / "b" / "img" / name
        ).read_bytes()
    assert text[2] != text[0]
    assert (tmp_path / "c" / "img" / "0001.png").read_bytes() != (
        tmp_path / "a" / "img" / "0001.png"
    ).read_bytes()
    utterances = {json.loads(x)["utterance"] for t in (text[0], text[2]) for x in t.splitlines()}
    assert len(utterances) > 8


def test_tests_file_and_listener(tests_file):
    """listen() resolves simple and complex items and refuses ambiguous commands."""
    out, path, items = tests_file
    assert path.name == "tests.jsonl" and len(items) == N_TESTS
    kinds = {it["kind"] for it in items}
    assert kinds <= {"simple", "complex", "command"} and {"simple", "command"} <= kinds
    assert items[0]["image"] == "img/t0001.png"
    n_ambiguous = 0
    for it in items:
        assert (out / it["image"]).is_file()
        objs = it["objects"]
        t = _index_of(objs, it["target_xy"])
        assert t in it["matching"]
        got = heldout.listen(objs, it["utterance"])
        if it["kind"] in ("simple", "complex"):
            assert it["matching"] == [t]
            assert got == t, it["utterance"]
        else:
            assert it["landmark_xy"] is None
            assert got == (it["matching"][0] if len(it["matching"]) == 1 else None)
            n_ambiguous += len(it["matching"]) > 1
        if it["kind"] == "complex":
            _index_of(objs, it["landmark_xy"])
    assert n_ambiguous >= 1, "no ambiguous command to test the listener's None on"


def test_listener_on_other_phrasings():
    """listen() on phrasings of other programs and on hand-made scenes."""
    objs = [
        {"xy": [50.0, 100.0], "colour": "red", "shape": "star", "size": "large"},
        {"xy": [150.0, 104.0], "colour": "navy", "shape": "egg", "size": "small"},
        {"xy": [250.0, 98.0], "colour": "red", "shape": "star", "size": "small"},
        {"xy": [150.0, 200.0], "colour": "teal", "shape": "heart", "size": "medium"},
    ]
    assert heldout.listen(objs, "kindly hand me the star") is None  # ambiguous command
    assert heldout.listen(objs, "the star, the huge one") == 0
    assert heldout.listen(objs, "red star left of the navy egg") == 0
    assert heldout.listen(objs, "the star to the right of the egg") == 2
    assert (
        heldout.listen(objs, "the star close to the egg") is None
    )  # the egg is nearest to both stars
    assert heldout.listen(objs, "the thing in front of the egg") == 3
    assert heldout.listen(objs, "the egg behind the heart, teal in colour") == 1
    assert heldout.listen(objs, "the green circle") is None
    assert heldout.listen(objs, "big red one") == 0
    assert heldout.listen(objs, "the star which is red and rather tiny") == 2


@pytest.mark.parametrize("n", [0, -3, 2.5, "ten", True, None])
def test_bad_n(tmp_path, n):
    """A bad n is refused with a clear ValueError."""
    with pytest.raises(ValueError, match="n must be an integer"):
        heldout.write_corpus(tmp_path, n)
    with pytest.raises(ValueError, match="n must be an integer"):
        heldout.write_tests(tmp_path, n)


def test_bad_arguments(tmp_path):
    """Bad seeds, sizes, folders and listener inputs are refused clearly."""
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        heldout.write_corpus(tmp_path, 5, -1)
    with pytest.raises(ValueError, match="image_size"):
        heldout.write_corpus(tmp_path, 5, 0, image_size=(10, 10))
    with pytest.raises(ValueError, match="image_size"):
        heldout.write_tests(tmp_path, 5, 0, image_size="large")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="out must be a folder"):
        heldout.write_corpus(tmp_path / "file", 5)
    with pytest.raises(ValueError, match="objects must be a list"):
        heldout.listen("red star", "the red star")
    with pytest.raises(ValueError, match="lacks the key 'shape'"):
        heldout.listen([{"xy": [0, 0], "colour": "red", "size": "large"}], "the red one")
    with pytest.raises(ValueError, match="utterance must be a string"):
        heldout.listen([], 3)
