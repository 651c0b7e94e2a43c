"""Contract tests of the ``casual_hand`` teacher style (docs/teacher-styles.md, issue 8).

The checks are written from the interface, not from the style's internals: the files it writes,
the vocabulary, the ground truth of each line against the scene and the picture, the pointing
geometry, determinism, the listener and the argument checks.
"""

from __future__ import annotations

import json
import math
import re

import cv2
import numpy as np
import pytest

from mirrorsim.language.teachers import casual_hand as style

N_CORPUS = 25
N_TESTS = 40
#: Largest distance (px) from the target's centroid to the pointing ray on a line that points
#: at its target: 160 px * sin(10 deg) = 28 px, plus a margin for the occluded centroid.
RAY_TOL = 40.0
_WORD = re.compile(r"[a-z0-9']+")


def words(text):
    return _WORD.findall(text.lower())


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("casual_hand")
    paths = style.write_corpus(out, N_CORPUS, seed=3)
    lines = [json.loads(s) for s in paths["corpus"].read_text().splitlines()]
    truth = json.loads(paths["truth"].read_text())
    return out, paths, lines, truth


@pytest.fixture(scope="module")
def tests_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("casual_hand_tests")
    path = style.write_tests(out, N_TESTS, seed=4)
    return out, path, [json.loads(s) for s in path.read_text().splitlines()]


def test_module_attributes():
    assert style.NAME == "casual_hand"
    assert isinstance(style.DESCRIPTION, str) and len(style.DESCRIPTION.split()) > 30


def test_corpus_files(corpus):
    out, paths, lines, truth = corpus
    assert set(paths) == {"corpus", "truth", "images"}
    assert paths["corpus"] == out / "corpus.jsonl" and paths["images"] == out / "img"
    assert len(lines) == N_CORPUS
    assert truth["style"] == "casual_hand"
    assert set(truth["lines"]) == {str(i) for i in range(1, N_CORPUS + 1)}
    for i, line in enumerate(lines, 1):
        assert line["image"] == f"img/{i:04d}.png"
        img = cv2.imread(str(out / line["image"]))
        assert img is not None, line["image"]
        assert img.shape in ((480, 640, 3), (600, 800, 3))
        assert line["image"] in truth["scenes"]
        assert 3 <= len(truth["scenes"][line["image"]]) <= 6
    # no scratch folder is left behind
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_every_word_has_a_meaning(corpus, tests_file):
    _, _, lines, truth = corpus
    meanings = truth["meanings"]
    channels = {None, "colour", "shape", "size", "spatial"}
    for w, m in meanings.items():
        assert m["channel"] in channels, w
        assert (m["category"] is None) == (m["channel"] is None), w
        if m["channel"] == "spatial":
            assert m["category"] in {"left", "right", "above", "below", "near"}, w
    utterances = [line["utterance"] for line in lines] + [it["utterance"] for it in tests_file[2]]
    for u in utterances:
        for w in words(u):
            assert w in meanings, (w, u)
    assert set(truth["relations"].values()) <= {"left", "right", "above", "below", "near"}


def test_meanings_cover_the_style(corpus):
    meanings = corpus[3]["meanings"]
    for w, ch in [
        ("pink", "colour"),
        ("brown", "colour"),
        ("white", "colour"),
        ("cyan", "colour"),
        ("hexagon", "shape"),
        ("ball", "shape"),
        ("box", "shape"),
        ("tiny", "size"),
        ("huge", "size"),
        ("beside", "spatial"),
        ("under", "spatial"),
        ("um", None),
        ("please", None),
    ]:
        assert meanings[w]["channel"] == ch, w
    # a typo form of a content word is its own null word
    assert meanings["pnik"]["channel"] is None and meanings["hexgon"]["channel"] is None


def _index_of(objects, xy):
    hits = [i for i, o in enumerate(objects) if o["xy"] == xy]
    assert len(hits) == 1, (xy, objects)
    return hits[0]


def _holds(objects, t, l, rel):
    """An independent check that target t is clearly `rel` of landmark l (30 degrees)."""
    tx, ty = objects[t]["xy"]
    lx, ly = objects[l]["xy"]
    if rel == "near":
        d = sorted(
            (math.hypot(o["xy"][0] - tx, o["xy"][1] - ty), j)
            for j, o in enumerate(objects)
            if j != t
        )
        return d[0][1] == l
    ax = {"left": (-1, 0), "right": (1, 0), "above": (0, -1), "below": (0, 1)}[rel]
    v = np.array([tx - lx, ty - ly])
    return float(v @ ax) / np.linalg.norm(v) >= math.cos(math.radians(30))


def test_truth_matches_scenes(corpus):
    out, _, lines, truth = corpus
    kinds = set()
    for i, line in enumerate(lines, 1):
        t = truth["lines"][str(i)]
        objs = truth["scenes"][line["image"]]
        kinds.add(t["kind"])
        ti = _index_of(objs, t["target_xy"])
        for o in objs:
            x0, y0, x1, y1 = o["bbox"]
            assert x0 <= o["xy"][0] <= x1 and y0 <= o["xy"][1] <= y1
            assert o["size"] in {"tiny", "small", "big", "huge"}
        if t["kind"] == "complex":
            li = _index_of(objs, t["landmark_xy"])
            assert li != ti
            assert _holds(objs, ti, li, t["relation"]), (line["utterance"], t)
        else:
            assert t["kind"] == "simple" and t["landmark_xy"] is None and t["relation"] is None
        # the words said are true of the target by the style's meanings
        for w in words(line["utterance"]):
            m = truth["meanings"][w]
            if m["channel"] in ("colour", "shape", "size") and t["kind"] == "simple":
                assert objs[ti][m["channel"]] == m["category"], (w, line["utterance"])
    assert kinds == {"simple", "complex"}


def test_centroids_are_in_the_picture(corpus):
    """The pixels at each centroid differ from the table (the picture's median colour)."""
    out, _, lines, truth = corpus
    checked = 0
    for line in lines[:10]:
        img = cv2.imread(str(out / line["image"])).astype(float)
        table = np.median(img.reshape(-1, 3), axis=0)
        for o in truth["scenes"][line["image"]]:
            if o["shape"] in ("halfmoon", "cross"):  # centroid may fall just off a thin part
                continue
            x, y = (int(round(v)) for v in o["xy"])
            patch = img[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).mean(axis=0)
            assert np.abs(patch - table).max() > 25, (line["image"], o, patch, table)
            checked += 1
    assert checked > 10


def test_pointing_passes_near_the_target(corpus):
    _, _, lines, truth = corpus
    near = 0
    with_pointing = 0
    for i, line in enumerate(lines, 1):
        if "pointing" not in line:
            continue
        with_pointing += 1
        o = np.array(line["pointing"]["origin"], float)
        d = np.array(line["pointing"]["direction"], float)
        assert np.all(np.isfinite(o)) and np.all(np.isfinite(d))
        assert abs(np.linalg.norm(d) - 1) < 1e-3
        tgt = np.array(truth["lines"][str(i)]["target_xy"])
        v = tgt - o
        along = float(v @ d)
        perp = abs(float(v[0] * d[1] - v[1] * d[0]))
        ok = along > 0 and perp < RAY_TOL
        near += ok
        if truth["lines"][str(i)]["pointed_at_target"]:
            assert ok, (line, truth["lines"][str(i)])
            assert 50 < np.linalg.norm(v) < 175
            # the fingertip does not lie on another object (that would read as pointing at it)
            for obj in truth["scenes"][line["image"]]:
                if obj["xy"] != truth["lines"][str(i)]["target_xy"]:
                    x0, y0, x1, y1 = obj["bbox"]
                    assert not (x0 <= o[0] <= x1 and y0 <= o[1] <= y1), (line, obj)
    assert with_pointing >= 0.8 * len(lines)
    assert near >= 0.7 * with_pointing


def test_simple_lines_mostly_single_out(corpus):
    _, _, lines, truth = corpus
    hits = total = 0
    for i, line in enumerate(lines, 1):
        t = truth["lines"][str(i)]
        objs = truth["scenes"][line["image"]]
        if t["kind"] == "complex":  # may not resolve after a typo in the relation; see below
            continue
        total += 1
        hits += style.listen(objs, line["utterance"]) == _index_of(objs, t["target_xy"])
    assert hits >= 0.4 * total


def test_complex_lines_mostly_resolve(corpus):
    _, _, lines, truth = corpus
    hits = total = 0
    for i, line in enumerate(lines, 1):
        t = truth["lines"][str(i)]
        if t["kind"] == "complex":
            objs = truth["scenes"][line["image"]]
            total += 1
            hits += style.listen(objs, line["utterance"]) == _index_of(objs, t["target_xy"])
    assert total >= 1 and hits >= 0.5 * total


def test_determinism_and_variety(tmp_path):
    a = style.write_corpus(tmp_path / "a", 3, seed=7)
    b = style.write_corpus(tmp_path / "b", 3, seed=7)
    c = style.write_corpus(tmp_path / "c", 3, seed=8)
    assert a["corpus"].read_text() == b["corpus"].read_text()
    assert a["truth"].read_text() == b["truth"].read_text()
    assert (a["images"] / "0001.png").read_bytes() == (b["images"] / "0001.png").read_bytes()
    assert a["corpus"].read_text() != c["corpus"].read_text()
    assert (a["images"] / "0001.png").read_bytes() != (c["images"] / "0001.png").read_bytes()


def test_tests_file(tests_file):
    out, path, items = tests_file
    assert path == out / "tests.jsonl" and len(items) == N_TESTS
    kinds = {it["kind"] for it in items}
    assert kinds == {"simple", "complex", "command"}
    ambiguous = 0
    for it in items:
        assert re.fullmatch(r"img/t\d{4}\.png", it["image"]) and (out / it["image"]).exists()
        objs = it["objects"]
        ti = _index_of(objs, it["target_xy"])
        assert ti in it["matching"]
        got = style.listen(objs, it["utterance"])
        if it["kind"] in ("simple", "complex"):
            assert it["matching"] == [ti]
            assert got == ti, it["utterance"]
        else:
            assert got == (it["matching"][0] if len(it["matching"]) == 1 else None)
            ambiguous += len(it["matching"]) > 1
        if it["kind"] == "complex":
            assert it["landmark_xy"] is not None
    assert ambiguous >= 1


def _obj(x, y, colour, shape, size):
    return {
        "xy": [x, y],
        "bbox": [x - 10, y - 10, x + 10, y + 10],
        "colour": colour,
        "shape": shape,
        "size": size,
    }


def test_listen_on_hand_written_commands():
    objs = [
        _obj(100, 200, "pink", "circle", "small"),
        _obj(300, 200, "white", "square", "big"),
        _obj(380, 200, "green", "hexagon", "small"),
        _obj(100, 400, "green", "hexagon", "big"),
    ]
    assert style.listen(objs, "pls grab the pink one") == 0
    assert style.listen(objs, "could you take the hexagon next to the white box") == 2
    assert style.listen(objs, "um grab the hexagon please") is None  # two hexagons
    assert style.listen(objs, "the green one") is None
    assert style.listen(objs, "big green one below the pink ball") == 3
    assert style.listen(objs, "red circle left of blue square") is None
    assert style.listen(objs, "the hexagon to the right of the box") == 2
    assert style.listen(objs, "this one here") is None
    # of two red circles whose nearest neighbour is the blue box, the closer one is "near" it
    pair = [
        _obj(0, 0, "red", "circle", "big"),
        _obj(50, 0, "blue", "square", "big"),
        _obj(400, 0, "red", "circle", "small"),
    ]
    assert style.listen(pair, "red circle near the blue square") == 0
    assert style.listen(pair, "the red ball beside the box") == 0


def test_bad_arguments(tmp_path):
    for n in (0, -1, 2.5, True, "3"):
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            style.write_corpus(tmp_path / "x", n)
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            style.write_tests(tmp_path / "x", n)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        style.write_corpus(tmp_path / "x", 3, seed=-1)
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ValueError, match="not a folder"):
        style.write_corpus(f, 3)
    assert not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match=r"objects\[0\]\['xy'\]"):
        style.listen(
            [{"xy": [1, float("nan")], "colour": "red", "shape": "circle", "size": "big"}],
            "the red one",
        )
    with pytest.raises(ValueError, match=r"objects\[1\]\['colour'\]"):
        style.listen(
            [_obj(1, 1, "red", "circle", "big"), {"xy": [1, 2], "shape": "circle", "size": "big"}],
            "red",
        )
    with pytest.raises(ValueError, match="utterance must be a string"):
        style.listen([_obj(1, 1, "red", "circle", "big")], None)
