"""Bruno, the second independent verbs partner: the interface, the verbs' geometry and his words.

Every property is checked over seeded random scenes (objects 0.15-0.6 m from a random rest
position, in any direction), not one lucky seed.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from mirrorsim.robot import partners
from mirrorsim.robot.partners import bruno

VERBS = ("reach", "take", "push", "point", "stop", "come")
N_SCENES = 40
DT = 0.04
#: Tolerances (m, m/s) from the task: the verbs' end points and the hand's speed.
REACH_TOL, POINT_SHORT, TAKE_TOL, COME_TOL, PUSH_PAST, SPEED_MAX = 0.03, 0.08, 0.05, 0.03, 0.02, 2.0

COLOURS = ("red", "blue", "green", "yellow", "white")
SHAPES = ("cup", "ball", "box", "cylinder")


def _scene(rng: np.random.Generator):
    start = rng.uniform(-0.3, 0.3, 2)
    objects = []
    for _ in range(int(rng.integers(1, 6))):
        angle, r = rng.uniform(-np.pi, np.pi), rng.uniform(0.15, 0.6)
        objects.append(
            {
                "position": list(start + r * np.array([np.cos(angle), np.sin(angle)])),
                "colour": str(rng.choice(COLOURS)),
                "shape": str(rng.choice(SHAPES)),
                "size": str(rng.choice(["small", "large"])),
            }
        )
    return start, objects, int(rng.integers(len(objects)))


def _demos(verb: str, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(N_SCENES):
        start, objects, target = _scene(rng)
        path, said = bruno.demonstrate(verb, start, objects, target, rng)
        yield start, objects, target, path, said


def _has(text: str, word: str) -> bool:
    return re.search(rf"\b{re.escape(word)}\b", text.lower()) is not None


def test_registered_with_the_interface():
    assert "bruno" in partners.available()
    module = partners.load("bruno")
    assert module.NAME == "bruno"
    assert isinstance(module.DESCRIPTION, str) and len(module.DESCRIPTION.split()) > 40
    assert set(module.VERB_WORDS) == set(VERBS)
    for verb, words in module.VERB_WORDS.items():
        assert (
            isinstance(words, tuple) and words and all(isinstance(w, str) and w for w in words)
        ), verb


def test_no_word_names_two_verbs():
    seen: dict[str, str] = {}
    for verb, words in bruno.VERB_WORDS.items():
        for word in words:
            assert word not in seen, f"{word!r} names {seen.get(word)} and {verb}"
            seen[word] = verb


@pytest.mark.parametrize("verb", VERBS)
def test_shapes_frames_and_speed(verb):
    for _, _, _, path, said in _demos(verb):
        assert path.ndim == 2 and path.shape[1] == 2 and path.dtype == float
        assert 10 <= len(path) <= 150
        assert np.all(np.isfinite(path))
        speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / DT
        assert speed.max() < SPEED_MAX, f"{verb}: {speed.max():.2f} m/s"
        assert isinstance(said, str) and said.strip()


@pytest.mark.parametrize("verb", VERBS)
def test_the_utterance_names_the_verb_and_no_other(verb):
    for _, objects, target, _, said in _demos(verb, seed=1):
        assert any(_has(said, w) for w in bruno.VERB_WORDS[verb]), said
        for other in VERBS:
            if other != verb:
                assert not any(_has(said, w) for w in bruno.VERB_WORDS[other]), (other, said)
        if verb in ("reach", "take", "push", "point"):
            obj = objects[target]
            assert all(_has(said, obj[f]) for f in ("colour", "shape", "size")), said


def test_size_tells_twins_apart():
    objects = [
        {"position": [0.3, 0.1], "colour": "red", "shape": "cup", "size": "small"},
        {"position": [0.3, -0.1], "colour": "red", "shape": "cup", "size": "large"},
    ]
    rng = np.random.default_rng(2)
    for _ in range(20):
        for target in (0, 1):
            _, said = bruno.demonstrate("push", [0.0, 0.0], objects, target, rng)
            assert _has(said, objects[target]["size"]), said


def test_reach_ends_at_the_object_and_stays():
    for _, objects, target, path, _ in _demos("reach"):
        obj = np.asarray(objects[target]["position"])
        assert np.linalg.norm(path[-1] - obj) < REACH_TOL
        assert np.linalg.norm(path[-5] - path[-1]) < 0.005  # staying at it


def test_point_stops_well_short_toward_the_object():
    for start, objects, target, path, _ in _demos("point"):
        obj = np.asarray(objects[target]["position"])
        assert np.linalg.norm(path[-1] - obj) >= POINT_SHORT
        # it did extend toward the object
        assert np.linalg.norm(path[-1] - obj) < np.linalg.norm(start - obj) - 0.005


def test_push_ends_beyond_the_object_away_from_start():
    for start, objects, target, path, _ in _demos("push"):
        obj = np.asarray(objects[target]["position"])
        away = (obj - start) / np.linalg.norm(obj - start)
        assert (path[-1] - obj) @ away > PUSH_PAST
        # it went through the object on the way
        assert np.min(np.linalg.norm(path - obj, axis=1)) < 0.035


def test_take_reaches_the_object_then_returns_to_start():
    for start, objects, target, path, _ in _demos("take"):
        obj = np.asarray(objects[target]["position"])
        assert np.min(np.linalg.norm(path - obj, axis=1)) < 0.02
        assert np.linalg.norm(path[-1] - start) < TAKE_TOL


def test_come_returns_from_the_table_to_start():
    for start, _, _, path, _ in _demos("come"):
        assert np.linalg.norm(path[0] - start) > 0.1
        assert np.linalg.norm(path[-1] - start) < COME_TOL


def test_stop_moves_then_halts_and_holds_still():
    for _, _, _, path, _ in _demos("stop"):
        assert np.ptp(path, axis=0).max() > 0.02  # the hand was moving
        hold = path[-25:]  # the last second
        assert np.linalg.norm(hold - hold.mean(axis=0), axis=1).max() < 0.005


@pytest.mark.parametrize("verb", ("stop", "come"))
def test_stop_and_come_need_no_object(verb):
    path, said = bruno.demonstrate(verb, [0.0, 0.0], [], None, np.random.default_rng(3))
    assert path.shape[1] == 2 and 10 <= len(path) <= 150
    assert any(_has(said, w) for w in bruno.VERB_WORDS[verb])


@pytest.mark.parametrize("verb", VERBS)
def test_deterministic_by_rng_and_varied_across_seeds(verb):
    start, objects, target = _scene(np.random.default_rng(4))
    a = bruno.demonstrate(verb, start, objects, target, np.random.default_rng(11))
    b = bruno.demonstrate(verb, start, objects, target, np.random.default_rng(11))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    others = [
        bruno.demonstrate(verb, start, objects, target, np.random.default_rng(s))
        for s in range(12, 20)
    ]
    lengths = {len(p) for p, _ in others}
    utterances = {u for _, u in others}
    assert len(lengths) > 2 and len(utterances) > 2


def test_motion_varies_within_a_verb():
    """Not one template: durations, peak speeds and the path's bend differ across demonstrations."""
    durations, peaks, bends = [], [], []
    for *_, path, _ in _demos("reach", seed=5):
        speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / DT
        moving = np.nonzero(speed > 0.05)[0]
        durations.append((moving[-1] - moving[0]) * DT)
        peaks.append(speed.max())
        chord = path[-1] - path[0]
        normal = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
        bends.append(np.max(np.abs((path - path[0]) @ normal)))
    assert np.std(durations) > 0.1 and np.std(peaks) > 0.1 and np.std(bends) > 0.005


@pytest.mark.parametrize(
    ("verb", "target", "match"),
    [
        ("jump", 0, "verb: unknown verb 'jump'"),
        ("reach", 3, "target: 3 is not an index"),
        ("take", -1, "target: -1 is not an index"),
        ("push", None, "target: expected an integer"),
        ("point", 1.0, "target: expected an integer"),
        ("reach", True, "target: expected an integer"),
        ("stop", 5, "target: 5 is not an index"),
    ],
)
def test_bad_verb_or_target_raises(verb, target, match):
    objects = [
        {"position": [0.3, 0.0], "colour": "red", "shape": "cup", "size": "small"},
        {"position": [0.0, 0.4], "colour": "blue", "shape": "box", "size": "large"},
    ]
    with pytest.raises(ValueError, match=match):
        bruno.demonstrate(verb, [0.0, 0.0], objects, target, np.random.default_rng(0))


def test_bad_objects_start_and_rng_raise():
    good = {"position": [0.3, 0.0], "colour": "red", "shape": "cup", "size": "small"}
    rng = np.random.default_rng(0)
    with pytest.raises(
        ValueError, match=r"objects\[0\]\['size'\]: expected 'small' or 'large', got 'huge'"
    ):
        bruno.demonstrate("reach", [0, 0], [{**good, "size": "huge"}], 0, rng)
    with pytest.raises(ValueError, match=r"objects\[1\]: missing field 'colour'"):
        bad = dict(good)
        del bad["colour"]
        bruno.demonstrate("reach", [0, 0], [good, bad], 0, rng)
    with pytest.raises(ValueError, match=r"objects\[0\]\['position'\]"):
        bruno.demonstrate("reach", [0, 0], [{**good, "position": [0.3]}], 0, rng)
    with pytest.raises(ValueError, match="start: expected a finite"):
        bruno.demonstrate("reach", [0, 0, 0], [good], 0, rng)
    with pytest.raises(ValueError, match="lies 0.050 m from start"):
        bruno.demonstrate("point", [0.25, 0.0], [good], 0, rng)
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        bruno.demonstrate("reach", [0, 0], [good], 0, 42)


@pytest.mark.parametrize("verb", VERBS)
def test_far_objects_fit_in_150_frames_under_the_speed_limit(verb):
    rng = np.random.default_rng(6)
    for _ in range(15):
        angle = rng.uniform(-np.pi, np.pi)
        far = {
            "position": [1.15 * np.cos(angle), 1.15 * np.sin(angle)],
            "colour": "green",
            "shape": "box",
            "size": "large",
        }
        path, _ = bruno.demonstrate(verb, [0.0, 0.0], [far], 0, rng)
        assert 10 <= len(path) <= 150
        assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) / DT < SPEED_MAX
        if verb == "reach":
            assert np.linalg.norm(path[-1] - far["position"]) < REACH_TOL
        if verb == "take":
            assert np.linalg.norm(path[-1]) < TAKE_TOL
