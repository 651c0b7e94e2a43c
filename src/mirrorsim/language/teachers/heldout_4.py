"""Teacher style ``heldout_4``: a child shows painted garden pebbles (issue 8, item 3).

Written from ``docs/teacher-styles.md``, issue 8 and thesis sections 4.3-4.5 only; it imports
nothing from mirrorsim. A seven-year-old has set painted pebbles out on a flower bed of dark
soil and teaches the robot their names, several utterances a scene, while an older sibling
holds a tablet low at the front edge of the bed (a low oblique view: strong foreshortening,
dappled shade under a tree, a lawn, a wooden edging and a fence behind the bed, sensor noise and
JPEG blur). She points with a bamboo garden cane that enters the picture from its left or right
side, her hand at the edge; the cane lies over the scene and stops short of the pebble. Images
are :data:`WIDTH` x :data:`HEIGHT` pixels; the corpus defaults to :data:`DEFAULT_N` utterances.
"""

from __future__ import annotations

import json
import math
import pathlib
import re

import cv2
import numpy as np

__all__ = [
    "DEFAULT_N",
    "DESCRIPTION",
    "HEIGHT",
    "NAME",
    "WIDTH",
    "listen",
    "meanings",
    "write_corpus",
    "write_tests",
]

NAME = "heldout_4"
DESCRIPTION = (
    "A seven-year-old in the back garden shows the robot painted pebbles she has laid out on a "
    "flower bed of dark soil: hearts, crescents (moons), arrows, kites, trapezoids and "
    "pentagons in scarlet, lime, navy, gold, lilac and cream, tiny, medium or huge. Her older "
    "sibling holds a tablet low at the front of the bed, so the camera looks along the bed at a "
    "shallow angle (near pebbles larger, far ones smaller and squashed), with dappled shade from "
    "a tree, a lawn, wooden edging and a fence in the background, shadows, sensor noise and JPEG "
    "blur. She points with a bamboo garden cane that comes in from the left or right side of "
    "the picture, her hand at the edge; the cane crosses other pebbles, stops short of the one "
    "meant, is 2-9 degrees off, now and then aims at the wrong pebble (and she then corrects "
    "herself: 'no, not that one, ...') and sometimes is not used at all. She talks like a "
    "child: excited, with fillers ('um', 'ooh', 'look'), 'the one what is', 'really' and "
    "'super', conjunctions ('huge and lime'), relative clauses, negations ('not the navy "
    "one'), synonyms ('moon', 'cherry', 'teeny', 'giant'), transcription typos, and relations "
    "('to the left of', 'behind', 'in front of', 'next to', 'close to'), the landmark sometimes "
    "first ('next to the navy kite, there's a gold heart'). Two to four utterances a scene."
)

#: Image size in pixels (every image of the corpus and the tests).
WIDTH, HEIGHT = 480, 360
#: The corpus size this teacher writes by default.
DEFAULT_N = 240

# ---------------------------------------------------------------- vocabulary (content words)
_COLOUR_RGB = {
    "scarlet": (214, 32, 40),
    "lime": (140, 214, 40),
    "navy": (32, 44, 128),
    "gold": (226, 176, 28),
    "lilac": (186, 146, 222),
    "cream": (240, 228, 196),
}
_COLOUR_WORDS = {
    "scarlet": "scarlet",
    "cherry": "scarlet",
    "lime": "lime",
    "navy": "navy",
    "gold": "gold",
    "golden": "gold",
    "lilac": "lilac",
    "cream": "cream",
}
_SHAPE_WORDS = {
    "heart": "heart",
    "crescent": "crescent",
    "moon": "crescent",
    "arrow": "arrow",
    "kite": "kite",
    "trapezoid": "trapezoid",
    "trapezium": "trapezoid",
    "pentagon": "pentagon",
}
#: Equivalent radius of a pebble (ground units; the bed is 2 units wide and 1.6 deep).
_SIZE_RADIUS = {"tiny": 0.055, "medium": 0.09, "huge": 0.14}
_SIZE_WORDS = {
    "tiny": "tiny",
    "teeny": "tiny",
    "little": "tiny",
    "medium": "medium",
    "huge": "huge",
    "giant": "huge",
    "massive": "huge",
}
_SPATIAL_WORDS = {
    "left": "left",
    "right": "right",
    "behind": "above",
    "beyond": "above",
    "above": "above",
    "back": "above",
    "front": "below",
    "below": "below",
    "near": "near",
    "next": "near",
    "beside": "near",
    "close": "near",
}
_RELATIONS = {
    "left": ("left of", "to the left of", "on the left of", "on the left side of"),
    "right": ("right of", "to the right of", "on the right of", "on the right side of"),
    "above": ("behind", "beyond", "above", "at the back of"),
    "below": ("in front of", "below"),
    "near": ("next to", "near", "beside", "close to"),
}
_CHANNEL_WORDS = {
    "colour": _COLOUR_WORDS,
    "shape": _SHAPE_WORDS,
    "size": _SIZE_WORDS,
    "spatial": _SPATIAL_WORDS,
}
#: Transcription typos (each its own word, channel null).
_TYPOS = {
    "scarlet": "scarlett",
    "lilac": "lilak",
    "crescent": "cresent",
    "pentagon": "pentagom",
    "trapezoid": "trapezoyd",
    "massive": "masive",
    "heart": "haert",
    "kite": "kyte",
    "medium": "meduim",
    "beside": "besid",
    "behind": "behnid",
    "please": "pleeease",
}

# ------------------------------------------------------------------- grammar (the child's)
_HEADS = ("one", "pebble", "stone", "thing")
_INTENSIFIERS = ("really", "super", "very")
_OPENERS = ("", "", "", "um", "ooh", "look", "and", "okay", "erm", "so", "look look", "and um")
_CLOSERS = ("", "", "", "", "yeah", "see", "okay", "thank you robot", "it's my favourite")
_SIMPLE_FRAMES = (
    "this one is {a}",
    "this is {a}",
    "that's {a}",
    "here's {a}",
    "look at {the}",
    "see {the} here",
    "it's {a}",
    "i found {a}",
    "{the} is mine",
    "this is my {bare}",
)
_COMPLEX_TARGET_FIRST = (
    "{t_a} {rel} {l_the}",
    "this is {t_the} {rel} {l_the}",
    "{t_the} which is {rel} {l_the}",
    "{t_the} that's {rel} {l_the}",
    "look at {t_the} what is {rel} {l_the}",
    "it's {t_a} and it's {rel} {l_the}",
)
_COMPLEX_LANDMARK_FIRST = (
    "{rel} {l_the}, there's {t_a}",
    "{rel} {l_the}, that's {t_a}",
    "{rel} {l_the} is {t_a}",
    "look {rel} {l_the}, {t_the}",
)
_COMMAND_FRAMES = (
    "can you pick up {the} please",
    "grab {the}",
    "robot get {the} please",
    "please fetch me {a}",
    "could you take {the}",
    "point at {the} please",
    "give me {the}",
)
_CORRECTIONS = ("no, not that one, {the}", "no no, the other one, {the}", "oops no, i mean {the}")
_NEGATION = ("{the}, not the {neg} one", "{the} but not the {neg} one")
_NEGATORS = {"not", "isn't"}
#: Words that show the target phrase has begun (for telling target-first from landmark-first).
_TARGET_MARKERS = {
    *_HEADS,
    "this",
    "that",
    "it",
    "it's",
    "that's",
    "which",
    "what",
    "is",
}
_TAN30 = math.tan(math.radians(30.0))

_TOKEN = re.compile(r"[a-z0-9']+|[,.;:!?]")


def _tokens(text: str) -> list[str]:
    """Lower-cased words of ``text``; punctuation that separates phrases becomes ``","``."""
    return [t if t[0].isalnum() or t[0] == "'" else "," for t in _TOKEN.findall(text.lower())]


def _words(text: str) -> list[str]:
    """The words of ``text`` as docs/teacher-styles.md splits them (no punctuation)."""
    return [t for t in _tokens(text) if t != ","]


def _template_words() -> set[str]:
    texts: list[str] = [*_HEADS, *_INTENSIFIERS, *_OPENERS, *_CLOSERS, *_SIMPLE_FRAMES]
    texts += [*_COMPLEX_TARGET_FIRST, *_COMPLEX_LANDMARK_FIRST, *_COMMAND_FRAMES]
    texts += [
        *_CORRECTIONS,
        *_NEGATION,
        "a an the and",
        *(p for ps in _RELATIONS.values() for p in ps),
    ]
    words: set[str] = set()
    for text in texts:
        words.update(_words(re.sub(r"\{[a-z_]+\}", " ", text)))
    return words


def meanings() -> dict[str, dict[str, str | None]]:
    """Every word this style can produce, with its true channel and category.

    Returns
    -------
    dict
        ``{word: {"channel": "colour" | "shape" | "size" | "spatial" | None, "category": str |
        None}}``; function words, fillers, politeness and typos have channel and category None.
    """
    out: dict[str, dict[str, str | None]] = {}
    for channel, table in _CHANNEL_WORDS.items():
        for word, category in table.items():
            out[word] = {"channel": channel, "category": category}
    for word in sorted(_template_words() | set(_TYPOS.values())):
        out.setdefault(word, {"channel": None, "category": None})
    return dict(sorted(out.items()))


def _relation_phrases() -> dict[str, str]:
    return {p: cat for cat, ps in _RELATIONS.items() for p in ps}


# ------------------------------------------------------------------------- the listener
def _lookup(word: str) -> tuple[str, str] | None:
    for channel in ("colour", "shape", "size"):
        category = _CHANNEL_WORDS[channel].get(word)
        if category is not None:
            return channel, category
    return None


def _phrase(tokens: list[str]) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """Stated and negated attributes of a phrase; a negation runs to the next comma."""
    pos: list[tuple[str, str]] = []
    neg: list[tuple[str, str]] = []
    negating = False
    for tok in tokens:
        if tok == ",":
            negating = False
        elif tok in _NEGATORS:
            negating = True
        else:
            attr = _lookup(tok)
            if attr is not None:
                (neg if negating else pos).append(attr)
    return pos, neg


def _fits(obj: dict, phrase: tuple[list, list]) -> bool:
    pos, neg = phrase
    if any(obj.get(ch) != cat for ch, cat in pos):
        return False
    return not (neg and all(obj.get(ch) == cat for ch, cat in neg))


def _nearest(objects: list[dict], i: int) -> int | None:
    best, best_d = None, math.inf
    for j, other in enumerate(objects):
        if j != i:
            d = math.dist(objects[i]["xy"], other["xy"])
            if d < best_d:
                best, best_d = j, d
    return best


def _holds(relation: str, objects: list[dict], t: int, lm: int) -> bool:
    """Whether object ``t`` stands in ``relation`` to landmark ``lm`` (image plane, clear)."""
    if t == lm:
        return False
    dx = objects[t]["xy"][0] - objects[lm]["xy"][0]
    dy = objects[t]["xy"][1] - objects[lm]["xy"][1]
    if relation == "left":
        return dx < 0 and abs(dy) <= _TAN30 * abs(dx)
    if relation == "right":
        return dx > 0 and abs(dy) <= _TAN30 * abs(dx)
    if relation == "above":
        return dy < 0 and abs(dx) <= _TAN30 * abs(dy)
    if relation == "below":
        return dy > 0 and abs(dx) <= _TAN30 * abs(dy)
    if relation == "near":
        return _nearest(objects, lm) == t or _nearest(objects, t) == lm
    raise ValueError(f"unknown relation {relation!r}")


def _content_positions(tokens: list[str]) -> list[int]:
    return [i for i, t in enumerate(tokens) if _lookup(t) is not None]


def _relational(
    objects: list[dict], target: list[str], relation: str, landmark: list[str]
) -> set[int]:
    tp, lp = _phrase(target), _phrase(landmark)
    landmarks = [j for j, o in enumerate(objects) if _fits(o, lp)]
    return {
        i
        for i, o in enumerate(objects)
        if _fits(o, tp) and any(_holds(relation, objects, i, j) for j in landmarks)
    }


def _candidates(objects: list[dict], utterance: str) -> set[int]:
    """Indices of the objects ``utterance`` fits (all of them when it states nothing)."""
    tokens = _tokens(utterance)
    rel_at = next((i for i, t in enumerate(tokens) if t in _SPATIAL_WORDS), None)
    if rel_at is None:
        phrase = _phrase(tokens)
        return {i for i, o in enumerate(objects) if _fits(o, phrase)}
    relation = _SPATIAL_WORDS[tokens[rel_at]]
    before, after = tokens[:rel_at], tokens[rel_at + 1 :]
    target_first = any(t in _TARGET_MARKERS or _lookup(t) is not None for t in before)
    if target_first:
        return _relational(objects, before, relation, after)
    # Landmark first: "next to the navy kite, there's a gold heart".
    content = _content_positions(after)
    if not content:
        return _relational(objects, [], relation, after)
    comma = next((i for i, t in enumerate(after) if t == "," and i > content[0]), None)
    if comma is not None:
        return _relational(objects, after[comma + 1 :], relation, after[:comma])
    # No comma: every split of the content words that singles out one object must agree.
    results = set()
    for k in range(1, len(content)):
        cut = content[k]
        found = _relational(objects, after[cut:], relation, after[:cut])
        if len(found) == 1:
            results |= found
    return results if len(results) == 1 else set()


def listen(objects: list[dict], utterance: str) -> int | None:
    """The object ``utterance`` singles out, judged by this style's own meanings.

    Parameters
    ----------
    objects : list of dict
        Objects as in truth.json / tests.jsonl: ``xy`` (2,), ``colour``, ``shape``, ``size``.
    utterance : str
        A description in this style's vocabulary, any reasonable word order: attributes, an
        optional relation ("left of", "behind", "in front of", "next to", ...) and a landmark
        phrase before or after the target phrase; ``not``/``isn't`` negates up to the next
        comma; words the style does not know are ignored.

    Returns
    -------
    int or None
        The index into ``objects`` of the one object that fits every stated attribute (and the
        relation to a landmark that fits the landmark's attributes), or None when none or
        several do.

    Raises
    ------
    TypeError, ValueError
        When ``utterance`` is not a string or an object has no ``xy`` of two numbers.
    """
    if not isinstance(utterance, str):
        raise TypeError(
            f"heldout_4.listen: utterance must be a str, got {type(utterance).__name__}"
        )
    for k, obj in enumerate(objects):
        xy = obj.get("xy") if isinstance(obj, dict) else None
        if xy is None or len(xy) != 2:
            raise ValueError(
                f"heldout_4.listen: objects[{k}] needs an 'xy' of two numbers, got {obj!r}"
            )
    found = _candidates(objects, utterance)
    return next(iter(found)) if len(found) == 1 else None


# --------------------------------------------------------------------------- the scenes
def _unit_shapes() -> dict[str, np.ndarray]:
    """Outline of each shape, (k, 2), centred, scaled to the area of the unit circle."""
    n = 400
    canvas = {}
    for shape in _SHAPE_WORDS.values():
        m = np.zeros((n, n), np.uint8)
        c = n / 2
        if shape == "heart":
            t = np.linspace(0, 2 * np.pi, 200)
            x = 16 * np.sin(t) ** 3
            y = -(13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t))
            pts = np.stack([c + 9 * x, c + 9 * y], 1)
            cv2.fillPoly(m, [pts.astype(np.int32)], 255)
        elif shape == "crescent":
            cv2.circle(m, (int(c), int(c)), 150, 255, -1)
            cv2.circle(m, (int(c + 75), int(c - 20)), 125, 0, -1)
        elif shape == "arrow":
            pts = [
                (-1, -0.3),
                (0.2, -0.3),
                (0.2, -0.75),
                (1, 0),
                (0.2, 0.75),
                (0.2, 0.3),
                (-1, 0.3),
            ]
            cv2.fillPoly(m, [(np.array(pts) * 150 + c).astype(np.int32)], 255)
        elif shape == "kite":
            pts = [(0, -1), (0.62, -0.3), (0, 1), (-0.62, -0.3)]
            cv2.fillPoly(m, [(np.array(pts) * 150 + c).astype(np.int32)], 255)
        elif shape == "trapezoid":
            pts = [(-1, 0.55), (1, 0.55), (0.45, -0.55), (-0.45, -0.55)]
            cv2.fillPoly(m, [(np.array(pts) * 150 + c).astype(np.int32)], 255)
        elif shape == "pentagon":
            a = -np.pi / 2 + np.arange(5) * 2 * np.pi / 5
            pts = np.stack([c + 150 * np.cos(a), c + 150 * np.sin(a)], 1)
            cv2.fillPoly(m, [pts.astype(np.int32)], 255)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        outline = max(contours, key=cv2.contourArea)[:, 0, :].astype(np.float64)
        mom = cv2.moments(outline.astype(np.float32))
        centre = np.array([mom["m10"] / mom["m00"], mom["m01"] / mom["m00"]])
        outline = (outline - centre) * math.sqrt(math.pi / mom["m00"])
        outline[:, 1] *= -1.0  # mask rows grow downwards, ground depth grows up the image
        canvas[shape] = outline
    return canvas


_OUTLINES = _unit_shapes()
# Ground plane (X in [-1, 1] across, Z in [0, 1.6] away from the camera) to image pixels.
_TOP_Y = 104.0
_GROUND = np.float32([[-1, 0], [1, 0], [1, 1.6], [-1, 1.6]])
_IMAGE = np.float32(
    [[14, HEIGHT - 12], [WIDTH - 14, HEIGHT - 12], [WIDTH - 96, _TOP_Y], [96, _TOP_Y]]
)
_H = cv2.getPerspectiveTransform(_GROUND, _IMAGE)
_LIGHT = np.array([-0.6, -0.8])  # towards the sun in the image (upper left)


def _project(points: np.ndarray) -> np.ndarray:
    return cv2.perspectiveTransform(points.reshape(-1, 1, 2).astype(np.float64), _H)[:, 0, :]


def _new_scene(rng: np.random.Generator, n_objects: int) -> list[dict]:
    """Pebbles with their geometry; no two share colour, shape and size."""
    colours, shapes, sizes = (
        list(_COLOUR_RGB),
        sorted(set(_SHAPE_WORDS.values())),
        list(_SIZE_RADIUS),
    )
    objs: list[dict] = []
    attempts = 0
    while len(objs) < n_objects:
        attempts += 1
        if attempts > 4000:
            objs, attempts = [], 0
        colour = colours[rng.integers(len(colours))]
        shape = shapes[rng.integers(len(shapes))]
        size = sizes[rng.integers(len(sizes))]
        if any((o["colour"], o["shape"], o["size"]) == (colour, shape, size) for o in objs):
            continue
        ground = np.array([rng.uniform(-0.82, 0.82), rng.uniform(0.12, 1.42)])
        angle = rng.uniform(0, 2 * np.pi) if shape in ("arrow", "kite") else rng.uniform(-0.4, 0.4)
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        top = _project(ground + _SIZE_RADIUS[size] * _OUTLINES[shape] @ rot.T)
        height = top[:, 1].max() - top[:, 1].min()
        thick = max(2.0, 0.16 * height)
        x0, y0 = top.min(0)
        x1, y1 = top.max(0)
        bbox = [
            float(np.floor(x0)),
            float(np.floor(y0)),
            float(np.ceil(x1)),
            float(np.ceil(y1 + thick)),
        ]
        pad = 9
        if any(
            bbox[0] - pad < o["bbox"][2]
            and o["bbox"][0] - pad < bbox[2]
            and bbox[1] - pad < o["bbox"][3]
            and o["bbox"][1] - pad < bbox[3]
            for o in objs
        ):
            continue
        mom = cv2.moments(top.astype(np.float32))
        xy = [round(mom["m10"] / mom["m00"], 1), round(mom["m01"] / mom["m00"], 1)]
        objs.append(
            {
                "xy": xy,
                "bbox": bbox,
                "colour": colour,
                "shape": shape,
                "size": size,
                "_top": top,
                "_thick": thick,
                "_tone": rng.uniform(0.92, 1.05),
            }
        )
    return objs


def _public(objs: list[dict]) -> list[dict]:
    return [{k: o[k] for k in ("xy", "bbox", "colour", "shape", "size")} for o in objs]


def _smooth_noise(
    rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int]
) -> np.ndarray:
    small = rng.normal(0.0, 1.0, (cells[1], cells[0])).astype(np.float32)
    return cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def _background(rng: np.random.Generator) -> np.ndarray:
    h, w = HEIGHT, WIDTH
    img = np.zeros((h, w, 3), np.float32)
    # Lawn everywhere, with vertical blades.
    blades = cv2.GaussianBlur(
        rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), sigmaX=0.6, sigmaY=3
    )
    img[:] = np.array([64, 118, 46], np.float32)
    img += (blades * 40)[..., None] * np.array([0.5, 1.0, 0.4], np.float32)
    # A fence at the top.
    fence_h = int(rng.uniform(36, 52))
    plank = int(rng.uniform(30, 42))
    for x in range(-int(rng.uniform(0, plank)), w, plank):
        tone = rng.uniform(0.85, 1.1)
        img[:fence_h, max(x, 0) : x + plank - 3] = np.array([150, 118, 86], np.float32) * tone
        img[:fence_h, max(x + plank - 3, 0) : x + plank] = (60, 44, 30)
    img[:fence_h] += rng.normal(0, 6, (fence_h, w, 1)).astype(np.float32)
    # The bed: dark soil with clumps, in wooden edging.
    bed = np.zeros((h, w), np.uint8)
    cv2.fillPoly(bed, [_IMAGE.astype(np.int32)], 1)
    soil = np.array([92, 66, 46], np.float32) + 14 * _smooth_noise(rng, (h, w), (40, 30))[..., None]
    soil += rng.normal(0, 11, (h, w, 1)).astype(np.float32)
    clumps = (rng.random((h, w)) < 0.012).astype(np.float32)
    soil -= 30 * cv2.GaussianBlur(clumps, (0, 0), 1.2)[..., None] * 4
    img = np.where(bed[..., None] > 0, soil, img)
    cv2.polylines(img, [_IMAGE.astype(np.int32)], True, (128, 96, 62), 6)
    return img


def _draw_pebble(img: np.ndarray, o: dict) -> None:
    top, thick = o["_top"], o["_thick"]
    base = np.array(_COLOUR_RGB[o["colour"]], np.float32) * o["_tone"]
    # Shadow towards the lower right, then the side (thickness), then the painted top.
    shadow = np.zeros(img.shape[:2], np.float32)
    cv2.fillPoly(shadow, [(top + np.array([6.0, thick + 3.0])).astype(np.int32)], 1.0)
    shadow = cv2.GaussianBlur(shadow, (0, 0), 3.0)
    img *= (1.0 - 0.5 * shadow)[..., None]
    for dy in np.arange(thick, 0.0, -1.0):
        cv2.fillPoly(
            img,
            [np.round(top + np.array([0.0, dy])).astype(np.int32)],
            tuple(float(v) for v in base * 0.5),
        )
    mask = np.zeros(img.shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round(top).astype(np.int32)], 1)
    ys, xs = np.nonzero(mask)
    cx, cy = o["xy"]
    r = max(4.0, 0.5 * (o["bbox"][2] - o["bbox"][0]))
    lit = 1.0 + 0.22 * ((xs - cx) * _LIGHT[0] + (ys - cy) * _LIGHT[1]) / r
    spot = np.exp(-(((xs - cx + 0.35 * r) ** 2) + ((ys - cy + 0.3 * r) ** 2)) / (0.08 * r * r))
    colour = base[None, :] * lit[:, None]
    colour = colour + (255.0 - colour) * (0.35 * spot)[:, None]
    img[ys, xs] = colour


def _draw_cane(
    img: np.ndarray, origin: np.ndarray, direction: np.ndarray, length: float, rng
) -> None:
    tip = origin + direction * length
    shadow = np.zeros(img.shape[:2], np.float32)
    cv2.line(
        shadow, tuple(int(v) for v in origin + (7, 6)), tuple(int(v) for v in tip + (7, 6)), 1.0, 6
    )
    img *= (1.0 - 0.45 * cv2.GaussianBlur(shadow, (0, 0), 2.5))[..., None]
    cane = (196, 168, 104)
    cv2.line(img, tuple(int(v) for v in origin), tuple(int(v) for v in tip), cane, 6)
    normal = np.array([-direction[1], direction[0]])
    for s in np.arange(rng.uniform(20, 40), length - 4, rng.uniform(34, 46)):
        p = origin + direction * s
        a, b = p + 3.5 * normal, p - 3.5 * normal
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), (130, 104, 60), 2)
    # The hand at the edge of the picture, and a striped sleeve beyond it.
    hx = -6 if origin[0] < WIDTH / 2 else WIDTH + 6
    centre = (int(hx), int(origin[1]))
    cv2.ellipse(img, centre, (26, 18), 0, 0, 360, (228, 184, 150), -1)
    for k in range(3):
        off = -16 if hx < 0 else 16
        cv2.ellipse(
            img, (centre[0] + off, centre[1] - 14 + 14 * k), (8, 6), 0, 0, 360, (40, 60, 170), -1
        )


def _finish(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    h, w = img.shape[:2]
    dapple = 1.0 + 0.16 * _smooth_noise(rng, (h, w), (9, 7))
    ramp = np.linspace(rng.uniform(0.85, 1.1), rng.uniform(0.85, 1.1), w, dtype=np.float32)
    img = img * np.clip(dapple, 0.6, 1.3)[..., None] * ramp[None, :, None]
    img += rng.normal(0, 4.0, img.shape).astype(np.float32)
    img = cv2.GaussianBlur(np.clip(img, 0, 255).astype(np.uint8), (3, 3), 0.6)
    bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(70, 86))])
    if not ok:
        raise RuntimeError("heldout_4: JPEG encoding failed")
    return cv2.imdecode(jpg, cv2.IMREAD_COLOR)


def _scene_picture(objs: list[dict], rng: np.random.Generator) -> np.ndarray:
    """The garden bed with its pebbles (float RGB, HEIGHT x WIDTH x 3), before the cane."""
    img = _background(rng)
    for o in sorted(objs, key=lambda o: o["xy"][1]):
        _draw_pebble(img, o)
    return img


def _render(scene: np.ndarray, rng: np.random.Generator, gesture=None) -> np.ndarray:
    img = scene.copy()
    if gesture is not None:
        _draw_cane(img, *gesture, rng)
    return _finish(img, rng)


def _save(path: pathlib.Path, bgr: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), bgr):
        raise OSError(f"heldout_4: could not write image {path}")


# ------------------------------------------------------------------- the child's phrasing
def _pick(rng: np.random.Generator, options):
    return options[int(rng.integers(len(options)))]


def _word_for(rng: np.random.Generator, channel: str, category: str) -> str:
    words = [w for w, c in _CHANNEL_WORDS[channel].items() if c == category]
    return words[0] if len(words) == 1 or rng.random() < 0.6 else _pick(rng, words[1:])


def _noun_phrase(rng: np.random.Generator, attrs: dict, det: str, typos: bool) -> str:
    """'the huge scarlet heart', 'the moon which is lime', 'a one what is tiny and navy'..."""
    words = {ch: _word_for(rng, ch, cat) for ch, cat in attrs.items()}
    if typos:
        for ch, w in words.items():
            if w in _TYPOS and rng.random() < 0.06:
                words[ch] = _TYPOS[w]
    head = words.pop("shape", None) or _pick(rng, _HEADS)
    mods = [words[ch] for ch in ("size", "colour") if ch in words]
    if words.get("size") in ("tiny", "teeny", "huge", "giant") and rng.random() < 0.2:
        mods[0] = f"{_pick(rng, _INTENSIFIERS)} {mods[0]}"
    form = rng.random()
    if mods and form < 0.3:
        rel = _pick(rng, ("which is", "that is", "what is", "that's"))
        tail = " and ".join(mods) if len(mods) > 1 else mods[0]
        body = f"{head} {rel} {tail}"
    elif len(mods) == 2 and form < 0.45:
        body = f"{mods[0]} and {mods[1]} {head}"
    else:
        body = " ".join([*mods, head])
    if det == "a":
        det = "an" if body[0] in "aeiu" and rng.random() < 0.7 else "a"
    return f"{det} {body}".strip()


def _wrap(rng: np.random.Generator, core: str) -> str:
    text = " ".join(s for s in (_pick(rng, _OPENERS), core, _pick(rng, _CLOSERS)) if s)
    return text


def _identifying(rng: np.random.Generator, objs: list[dict], i: int, *, prefer: int) -> dict | None:
    """A random set of ``i``'s attributes that fits only ``i`` (about ``prefer`` of them)."""
    channels = ("colour", "shape", "size")
    subsets = [tuple(ch for k, ch in enumerate(channels) if m >> k & 1) for m in range(1, 8)]
    good = [
        s
        for s in subsets
        if [j for j, o in enumerate(objs) if all(o[c] == objs[i][c] for c in s)] == [i]
    ]
    if not good:
        return None
    weights = np.array([3.0 if len(s) == prefer else 1.0 for s in good])
    s = good[int(rng.choice(len(good), p=weights / weights.sum()))]
    return {c: objs[i][c] for c in s}


def _simple(rng, objs, i, *, typos: bool, negate: bool) -> str | None:
    attrs = _identifying(rng, objs, i, prefer=int(rng.choice([1, 2, 2, 3])))
    if attrs is None:
        return None
    if negate:
        others = sorted({o["colour"] for o in objs} - {objs[i]["colour"]})
        if others and "colour" not in attrs:
            neg = _word_for(rng, "colour", _pick(rng, others))
            return _wrap(
                rng,
                _pick(rng, _NEGATION).format(the=_noun_phrase(rng, attrs, "the", typos), neg=neg),
            )
    frame = _pick(rng, _SIMPLE_FRAMES)
    return _wrap(
        rng,
        frame.format(
            a=_noun_phrase(rng, attrs, "a", typos),
            the=_noun_phrase(rng, attrs, "the", typos),
            bare=_noun_phrase(rng, attrs, "", typos),
        ),
    )


def _complex(rng, objs, i, *, typos: bool) -> tuple[str, int, str] | None:
    """A relational description of ``i``: (utterance, landmark index, relation)."""
    pairs = [(j, r) for j in range(len(objs)) for r in _RELATIONS if _holds(r, objs, i, j)]
    near = [
        p
        for p in pairs
        if p[1] != "near" or (_nearest(objs, i) == p[0] and _nearest(objs, p[0]) == i)
    ]
    if not near:
        return None
    for _ in range(12):
        j, relation = near[int(rng.integers(len(near)))]
        land = _identifying(rng, objs, j, prefer=int(rng.choice([1, 2, 2])))
        if land is None:
            continue
        n_t = int(rng.choice([0, 1, 1, 2]))
        chans = [c for c in ("colour", "shape", "size")]
        rng.shuffle(chans)
        target = {c: objs[i][c] for c in chans[:n_t]}
        rel = _pick(rng, _RELATIONS[relation])
        frames = _COMPLEX_LANDMARK_FIRST if rng.random() < 0.3 else _COMPLEX_TARGET_FIRST
        core = _pick(rng, frames).format(
            rel=rel,
            t_a=_noun_phrase(rng, target, "a", typos),
            t_the=_noun_phrase(rng, target, "the", typos),
            l_the=_noun_phrase(rng, land, "the", typos),
        )
        text = _wrap(rng, core)
        if listen(_public(objs), text) == i:
            return text, j, relation
    return None


def _check_words(text: str, vocabulary: dict) -> None:
    missing = [w for w in _words(text) if w not in vocabulary]
    if missing:
        raise RuntimeError(f"heldout_4: words {missing} of {text!r} are missing from meanings()")


def _gesture(rng, objs, aim: int, origin_side: str | None = None):
    """The cane: (origin (2,), unit direction (2,), length) aimed at ``aim`` with 2-9 deg noise."""
    side = origin_side or ("left" if rng.random() < 0.5 else "right")
    origin = np.array([2.0 if side == "left" else WIDTH - 3.0, rng.uniform(0.42, 0.96) * HEIGHT])
    goal = np.array(objs[aim]["xy"], float)
    base = math.atan2(goal[1] - origin[1], goal[0] - origin[0])
    noise = math.radians(rng.uniform(2.0, 9.0)) * (1 if rng.random() < 0.5 else -1)
    direction = np.array([math.cos(base + noise), math.sin(base + noise)])
    radius = 0.5 * max(
        objs[aim]["bbox"][2] - objs[aim]["bbox"][0], objs[aim]["bbox"][3] - objs[aim]["bbox"][1]
    )
    length = max(30.0, float(np.linalg.norm(goal - origin)) - radius - rng.uniform(10, 36))
    return origin, direction, length


def _start(caller: str, out, n: int, seed: int):
    """Check ``n``, create ``out``; the folder, the generator and the vocabulary."""
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"heldout_4.{caller}: n must be an integer >= 1, got {n!r}")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out, np.random.default_rng(seed), meanings()


def _write_jsonl(path: pathlib.Path, records: list[dict]) -> pathlib.Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in records), encoding="utf-8")
    return path


def write_corpus(out, n: int = DEFAULT_N, seed: int = 0) -> dict[str, pathlib.Path]:
    """Write a training corpus of ``n`` utterances under the folder ``out``.

    Parameters
    ----------
    out : str or os.PathLike
        Folder; ``corpus.jsonl``, ``truth.json`` and ``img/NNNN.png`` (HEIGHT x WIDTH x 3)
        are written there.
    n : int
        Number of utterances (corpus lines), two to four a scene.
    seed : int
        Seed of the ``numpy.random.Generator`` that draws everything.

    Returns
    -------
    dict
        ``{"corpus": path, "truth": path, "images": folder}``.
    """
    out, rng, vocabulary = _start("write_corpus", out, n, seed)
    lines, truth_lines, scenes = [], {}, {}
    while len(lines) < n:
        objs = _new_scene(rng, int(rng.integers(3, 7)))
        picture = _scene_picture(objs, rng)
        pending_correction: int | None = None
        for _ in range(min(int(rng.integers(2, 5)), n - len(lines))):
            correcting = pending_correction is not None
            i = pending_correction if correcting else int(rng.integers(len(objs)))
            pending_correction = None
            made = None
            if not correcting and rng.random() < 0.38:
                made = _complex(rng, objs, i, typos=True)
            if made is not None:
                text, j, relation = made
                kind, landmark_xy = "complex", objs[j]["xy"]
            else:
                text = _simple(
                    rng, objs, i, typos=True, negate=not correcting and rng.random() < 0.05
                )
                if text is None:
                    continue
                kind, landmark_xy, relation = "simple", None, None
                if correcting:
                    attrs = _identifying(rng, objs, i, prefer=2)
                    core = _noun_phrase(rng, attrs, "the", True)
                    text = _pick(rng, _CORRECTIONS).format(the=core)
            _check_words(text, vocabulary)
            u = rng.random()
            if correcting or u >= 0.15:
                aim, pointed = i, True
            elif u < 0.07:
                aim, pointed = None, None
            else:
                aim = int(rng.choice([j for j in range(len(objs)) if j != i]))
                pointed = False
                pending_correction = i if rng.random() < 0.6 else None
            gesture = _gesture(rng, objs, aim) if aim is not None else None
            number = len(lines) + 1
            image = f"img/{number:04d}.png"
            _save(out / image, _render(picture, rng, gesture))
            line = {"image": image, "utterance": text}
            if gesture is not None:
                origin, direction, _ = gesture
                line["pointing"] = {
                    "origin": [round(float(v), 1) for v in origin],
                    "direction": [round(float(v), 4) for v in direction],
                }
            lines.append(line)
            truth_lines[str(number)] = {
                "kind": kind,
                "target_xy": objs[i]["xy"],
                "landmark_xy": landmark_xy,
                "relation": relation,
                "pointed_at_target": pointed,
            }
            scenes[image] = _public(objs)
    corpus = _write_jsonl(out / "corpus.jsonl", lines)
    truth = out / "truth.json"
    payload = {
        "style": NAME,
        "meanings": vocabulary,
        "relations": _relation_phrases(),
        "lines": truth_lines,
        "scenes": scenes,
    }
    truth.write_text(json.dumps(payload, indent=1), encoding="utf-8")
    return {"corpus": corpus, "truth": truth, "images": out / "img"}


def _test_item(rng: np.random.Generator, objs: list[dict], i: int, kind: str) -> dict | None:
    """One test item of ``kind`` about object ``i``, or None when ``i`` does not allow one."""
    public = _public(objs)
    landmark_xy = None
    if kind == "simple":
        text = _simple(rng, objs, i, typos=True, negate=rng.random() < 0.04)
    elif kind == "complex":
        made = _complex(rng, objs, i, typos=True)
        if made is None:
            return None
        text, landmark_xy = made[0], objs[made[1]]["xy"]
    else:
        attrs = {c: objs[i][c] for c in ("colour", "shape", "size") if rng.random() < 0.45}
        attrs = attrs or {"colour": objs[i]["colour"]}
        text = _pick(rng, _COMMAND_FRAMES).format(
            the=_noun_phrase(rng, attrs, "the", False), a=_noun_phrase(rng, attrs, "a", False)
        )
    if text is None:
        return None
    matching = sorted(_candidates(public, text))
    if kind != "command" and matching != [i]:
        return None
    return {
        "kind": kind,
        "utterance": text,
        "target_xy": objs[i]["xy"],
        "landmark_xy": landmark_xy,
        "objects": public,
        "matching": matching,
    }


def write_tests(out, n: int = 200, seed: int = 1) -> pathlib.Path:
    """Write ``n`` test items on new scenes under the folder ``out``.

    Parameters
    ----------
    out : str or os.PathLike
        Folder; ``tests.jsonl`` and ``img/tNNNN.png`` (HEIGHT x WIDTH x 3, no cane) are
        written there.
    n : int
        Number of items: about 40 % simple, 40 % complex, 20 % commands; two items a scene.
    seed : int
        Seed of the ``numpy.random.Generator`` (use another than the corpus's).

    Returns
    -------
    pathlib.Path
        The ``tests.jsonl`` path. Simple and complex items single out their target by
        :func:`listen`; ``matching`` lists the objects an item's words fit.
    """
    out, rng, vocabulary = _start("write_tests", out, n, seed)
    items: list[dict] = []
    n_scenes = 0
    while len(items) < n:
        objs = _new_scene(rng, int(rng.integers(3, 7)))
        n_scenes += 1
        image = f"img/t{n_scenes:04d}.png"
        made_here = 0
        for _ in range(min(2, n - len(items))):
            u = rng.random()
            kind = "simple" if u < 0.4 else "complex" if u < 0.8 else "command"
            item = None
            for _ in range(6):  # not every target allows every kind; try others
                item = _test_item(rng, objs, int(rng.integers(len(objs))), kind)
                if item is not None:
                    break
            if item is None:
                continue
            _check_words(item["utterance"], vocabulary)
            items.append({"image": image, **item})
            made_here += 1
        if made_here:
            _save(out / image, _render(_scene_picture(objs, rng), rng))
        else:
            n_scenes -= 1
    return _write_jsonl(out / "tests.jsonl", items)
