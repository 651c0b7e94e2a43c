"""Contract tests of the independent teacher style ``formal_edge`` (issue 8).

The checks use only the style's interface (``write_corpus``, ``write_tests``, ``listen``) and
the files it writes; the geometry and colour checks are written here again on purpose, so that
they test the style rather than repeat it.
"""

import ast
import json
import math
import pathlib
import re

import cv2
import numpy as np
import pytest

from mirrorsim.language.teachers import formal_edge as style

TOKEN = re.compile(r"[a-z0-9']+")
SPATIAL = {"left", "right", "above", "below", "near"}
#: OpenCV hue (0..180) of each colour name, for the "looks like its name" check.
HUE = {"red": 0, "orange": 14, "yellow": 28, "green": 60, "blue": 106, "purple": 145}
N_CORPUS = 50
N_TESTS = 40


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("formal_edge_corpus")
    paths = style.write_corpus(out, n=N_CORPUS, seed=3)
    lines = [json.loads(s) for s in paths["corpus"].read_text().splitlines()]
    truth = json.loads(paths["truth"].read_text())
    return out, paths, lines, truth


@pytest.fixture(scope="module")
def test_items(tmp_path_factory):
    out = tmp_path_factory.mktemp("formal_edge_tests")
    path = style.write_tests(out, n=N_TESTS, seed=4)
    return out, path, [json.loads(s) for s in path.read_text().splitlines()]


def _target(objects, xy):
    """Index of the object whose centroid is ``xy`` (exactly one must be)."""
    idx = [i for i, o in enumerate(objects) if o["xy"] == xy]
    assert len(idx) == 1, f"{xy} is the centroid of {len(idx)} objects of the scene"
    return idx[0]


def _angle_deg(a, b):
    """Angle in degrees between 2-vectors a and b."""
    cross = a[0] * b[1] - a[1] * b[0]
    dot = a[0] * b[0] + a[1] * b[1]
    return abs(math.degrees(math.atan2(cross, dot)))


def test_interface_names():
    assert style.NAME == "formal_edge"
    assert isinstance(style.DESCRIPTION, str) and len(style.DESCRIPTION.split()) > 40
    for fn in (style.write_corpus, style.write_tests, style.listen):
        assert callable(fn) and fn.__doc__


def test_imports_nothing_from_mirrorsim():
    tree = ast.parse(pathlib.Path(style.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in names if m.split(".")[0] == "mirrorsim"], names


def test_corpus_files(corpus):
    out, paths, lines, truth = corpus
    assert set(paths) == {"corpus", "truth", "images"}
    assert paths["corpus"] == out / "corpus.jsonl" and paths["images"].is_dir()
    assert len(lines) == N_CORPUS
    assert set(truth) >= {"style", "meanings", "relations", "lines", "scenes"}
    assert truth["style"] == "formal_edge"
    assert sorted(truth["lines"], key=int) == [str(i) for i in range(1, N_CORPUS + 1)]
    names = sorted({line["image"] for line in lines})
    assert names == sorted(truth["scenes"])
    assert names[0] == "img/0001.png"
    for name in names:
        assert re.fullmatch(r"img/\d{4}\.png", name)
        img = cv2.imread(str(out / name))
        assert img is not None and img.shape == (480, 640, 3)
    for line in lines:
        assert set(line) == {"image", "utterance", "pointing"}
        assert isinstance(line["utterance"], str) and line["utterance"].strip()
    for rec in truth["lines"].values():
        assert rec["kind"] in ("simple", "complex")
        assert isinstance(rec["pointed_at_target"], bool)
    # several utterances share a scene, as a teacher describing one picture would
    assert len(names) < N_CORPUS


def test_meanings_cover_every_word(corpus):
    _, _, lines, truth = corpus
    meanings = truth["meanings"]
    for word, m in meanings.items():
        assert m["channel"] in (None, "colour", "shape", "size", "spatial"), word
        if m["channel"] == "spatial":
            assert m["category"] in SPATIAL
    for line in lines:
        missing = [w for w in TOKEN.findall(line["utterance"].lower()) if w not in meanings]
        assert not missing, f"{line['utterance']!r}: {missing}"
    for phrase, cat in truth["relations"].items():
        assert cat in SPATIAL, phrase
        assert all(w in meanings for w in TOKEN.findall(phrase))


def test_scenes_are_consistent(corpus):
    out, _, _, truth = corpus
    big, small = [], []
    for name, objects in truth["scenes"].items():
        assert 3 <= len(objects) <= 6
        img = cv2.imread(str(out / name))
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        for o in objects:
            x, y = o["xy"]
            x0, y0, x1, y1 = o["bbox"]
            assert 0 <= x0 <= x <= x1 < 640 and 0 <= y0 <= y <= y1 < 480, o
            # the centroid pixel shows the object, in a colour that looks like its name
            patch = hsv[
                int(round(y)) - 1 : int(round(y)) + 2, int(round(x)) - 1 : int(round(x)) + 2
            ]
            h, s, _ = np.median(patch.reshape(-1, 3), axis=0)
            assert s > 110, f"{name} {o}: centroid pixel not saturated (s={s})"
            near = min(HUE, key=lambda c: min(abs(h - HUE[c]), 180 - abs(h - HUE[c])))
            assert near == o["colour"], f"{name} {o}: hue {h} looks {near}"
            # area of the object: saturated pixels of its hue inside its bbox
            box = hsv[y0 : y1 + 1, x0 : x1 + 1].astype(int)
            dh = np.abs(box[..., 0] - HUE[o["colour"]])
            area = np.sum((np.minimum(dh, 180 - dh) < 12) & (box[..., 1] > 110))
            (big if o["size"] == "big" else small).append(area)
        # no overlap: bounding boxes of objects may touch only through their corners, so
        # test the centroids' distances instead (a margin between objects)
        xy = np.array([o["xy"] for o in objects])
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(len(xy)) * 1e9
        assert d.min() > 40
    assert np.median(big) > 2.0 * np.median(small), (np.median(big), np.median(small))


def test_targets_and_relations(corpus):
    _, _, lines, truth = corpus
    meanings = truth["meanings"]
    n_unique = n_simple = n_complex = 0
    for i, line in enumerate(lines, 1):
        rec = truth["lines"][str(i)]
        objects = truth["scenes"][line["image"]]
        t = _target(objects, rec["target_xy"])
        words = TOKEN.findall(line["utterance"].lower())
        spatial = [k for k, w in enumerate(words) if meanings[w]["channel"] == "spatial"]
        if rec["kind"] == "simple":
            n_simple += 1
            assert rec["relation"] is None and rec["landmark_xy"] is None and not spatial
            named = [meanings[w] for w in words if meanings[w]["channel"] is not None]
            assert named, line["utterance"]
            for m in named:  # true of the target
                assert objects[t][m["channel"]] == m["category"], line["utterance"]
            n_unique += style.listen(objects, line["utterance"]) == t
        else:
            n_complex += 1
            lm = _target(objects, rec["landmark_xy"])
            assert lm != t and rec["relation"] in SPATIAL and len(spatial) == 1
            assert meanings[words[spatial[0]]]["category"] == rec["relation"]
            before = [meanings[w] for w in words[: spatial[0]] if meanings[w]["channel"]]
            after = [meanings[w] for w in words[spatial[0] + 1 :] if meanings[w]["channel"]]
            assert before and 1 <= len(after) <= 2, line["utterance"]
            assert all(objects[t][m["channel"]] == m["category"] for m in before)
            assert all(objects[lm][m["channel"]] == m["category"] for m in after)
            (tx, ty), (lx, ly) = objects[t]["xy"], objects[lm]["xy"]
            if rec["relation"] == "near":
                others = [math.dist((tx, ty), o["xy"]) for k, o in enumerate(objects) if k != t]
                assert math.dist((tx, ty), (lx, ly)) == min(others)
            else:
                axis = {"left": (-1, 0), "right": (1, 0), "above": (0, -1), "below": (0, 1)}
                assert _angle_deg((tx - lx, ty - ly), axis[rec["relation"]]) <= 30.0
            assert style.listen(objects, line["utterance"]) == t, line["utterance"]
    assert n_complex >= 0.25 * len(lines) and n_simple >= 0.4 * len(lines)
    # people under-specify now and then, but mostly a simple line singles its object out
    assert n_unique >= 0.6 * n_simple, (n_unique, n_simple)


def test_pointing(corpus):
    _, _, lines, truth = corpus
    close = 0
    for i, line in enumerate(lines, 1):
        rec = truth["lines"][str(i)]
        origin = np.array(line["pointing"]["origin"], float)
        direction = np.array(line["pointing"]["direction"], float)
        assert origin.shape == (2,) and direction.shape == (2,)
        assert np.all(np.isfinite(origin)) and np.all(np.isfinite(direction))
        assert origin[1] == 480.0 and 0.0 <= origin[0] <= 640.0  # the arm enters at the bottom
        assert abs(np.linalg.norm(direction) - 1.0) < 1e-3
        to_target = np.array(rec["target_xy"]) - origin
        close += _angle_deg(direction, to_target) < 15.0
    assert close >= 0.8 * len(lines), (close, len(lines))


def test_determinism_and_variety(tmp_path):
    a = style.write_corpus(tmp_path / "a", n=25, seed=11)
    b = style.write_corpus(tmp_path / "b", n=25, seed=11)
    c = style.write_corpus(tmp_path / "c", n=25, seed=12)
    assert a["corpus"].read_bytes() == b["corpus"].read_bytes()
    assert a["truth"].read_bytes() == b["truth"].read_bytes()
    assert (a["images"] / "0001.png").read_bytes() == (b["images"] / "0001.png").read_bytes()
    assert a["corpus"].read_bytes() != c["corpus"].read_bytes()
    sa = json.loads(a["truth"].read_text())["scenes"]["img/0001.png"]
    sc = json.loads(c["truth"].read_text())["scenes"]["img/0001.png"]
    assert sa != sc
    assert (a["images"] / "0001.png").read_bytes() != (c["images"] / "0001.png").read_bytes()
    # variety within a corpus: many different sentences
    utts = [json.loads(s)["utterance"] for s in a["corpus"].read_text().splitlines()]
    assert len(set(utts)) >= 20


def test_test_items(test_items):
    out, path, items = test_items
    assert path == out / "tests.jsonl" and len(items) == N_TESTS
    kinds = {it["kind"] for it in items}
    assert kinds == {"simple", "complex", "command"}
    ambiguous = 0
    for it in items:
        assert re.fullmatch(r"img/t\d{4}\.png", it["image"]) and (out / it["image"]).is_file()
        objects = it["objects"]
        t = _target(objects, it["target_xy"])
        got = style.listen(objects, it["utterance"])
        if it["kind"] == "command":
            assert t in it["matching"]
            if len(it["matching"]) == 1:
                assert got == it["matching"][0], it["utterance"]
            else:
                ambiguous += 1
                assert got is None, it["utterance"]
        else:
            assert it["matching"] == [t] and got == t, it["utterance"]
            if it["kind"] == "complex":
                assert _target(objects, it["landmark_xy"]) != t
    assert ambiguous >= 1


OBJECTS = [
    {"xy": [100.0, 200.0], "colour": "blue", "shape": "square", "size": "big"},
    {"xy": [300.0, 210.0], "colour": "red", "shape": "square", "size": "small"},
    {"xy": [500.0, 190.0], "colour": "blue", "shape": "circle", "size": "small"},
    {"xy": [300.0, 400.0], "colour": "yellow", "shape": "triangle", "size": "big"},
    {"xy": [480.0, 60.0], "colour": "green", "shape": "circle", "size": "big"},
]


@pytest.mark.parametrize(
    "utterance, expected",
    [
        ("please grasp the object which is blue", None),  # two blue ones
        ("please grasp the object which is green", 4),
        ("take the big one", None),
        ("take the large circle", 4),
        ("could you pick up the red square", 1),
        ("Could you pick up the little red oblong?", None),  # nothing fits
        ("red square left of blue circle", 1),
        ("the red square to the right of the blue one", 1),
        ("the red square to the left of the blue one", 1),  # left of the blue circle
        ("the blue one to the left of the red square", 0),
        ("the small one above the big yellow triangle", 1),
        ("the one that is big in front of a small red one", 3),
        ("big green one to the right of the yellow triangle", None),  # it is above, not right
        ("the big green one behind a small blue one", 4),
        ("to the left of the blue circle is the red square", 1),
        ("this is the red blue square", None),  # contradicts itself
        ("the square next to the small red square", 0),
        ("the blue square near the red one", 0),  # "near": a word of other programs
        ("the red circle left of the blue square", None),  # no red circle
    ],
)
def test_listen(utterance, expected):
    assert style.listen(OBJECTS, utterance) == expected


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda p: style.write_corpus(p, n=0), "n must be an integer >= 1"),
        (lambda p: style.write_corpus(p, n=-5), "n must be an integer >= 1"),
        (lambda p: style.write_corpus(p, n=2.5), "n must be an integer >= 1"),
        (lambda p: style.write_corpus(p, n=True), "n must be an integer >= 1"),
        (lambda p: style.write_tests(p, n=0), "n must be an integer >= 1"),
        (lambda p: style.write_corpus(p, n=3, seed=-1), "seed must be"),
        (lambda p: style.write_tests(p, n=3, seed="one"), "seed must be"),
    ],
)
def test_bad_arguments(tmp_path, call, match):
    out = tmp_path / "never"
    with pytest.raises(ValueError, match=match):
        call(out)
    assert not out.exists()  # nothing half-written


def test_bad_out_and_objects(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        style.write_corpus(f, n=3)
    with pytest.raises(ValueError, match=r"objects\[1\] has no field 'size'"):
        style.listen([OBJECTS[0], {"xy": [1, 2], "colour": "red", "shape": "circle"}], "red")
    with pytest.raises(ValueError, match="two finite numbers"):
        style.listen([dict(OBJECTS[0], xy=[float("nan"), 1.0])], "blue")
    with pytest.raises(ValueError, match="utterance must be a str"):
        style.listen(OBJECTS, None)
