"""A hurried, casual teacher who photographs the table with a phone held at an angle and points with a visible hand.

The table is dark (slate grey or green felt) with a texture, uneven lighting (one side brighter)
and a vignette, seen through a homography of the table plane: the phone is tilted and rolled a
few degrees, so objects farther up the picture look smaller and squashed. Three to six solid
tokens stand on it: circles, squares, triangles, hexagons, elongated diamonds, half-moons and
crosses in ten colours (red, green, blue, yellow, orange, purple, pink, brown, white, cyan) and
four size classes (mostly small and big, sometimes tiny or huge), each with a shaded top, a
visible front side and a soft contact shadow, never touching. The teacher's own skin-coloured
hand and forearm (sometimes in a sleeve) enter from the left, right or bottom edge; the index
fingertip stops 60-160 px short of the object and the finger points at it with 2-10 degrees of
error, at a wrong object one time in ten; the arm may hide part of another object. The teacher
speaks casually: fillers ("um", "uh", "ok so", "like"), politeness ("please", "could you look
at", "see"), synonyms ("ball", "disc" for a circle, "box", "block" for a square, "hex", "plus",
"moon", "semicircle", "violet", "turquoise", "little", "large"), relative clauses with "that's" /
"that is", "and", one or two adjectives or only a noun, sometimes just "this one here" with no
content word, typos in about 3 % of the words, and about 30 % relational descriptions ("next
to", "beside", "near", "left of", "to the right of", "above", "over", "behind", "below",
"under", "in front of").

Ground truth is exact: every object's centroid and box are those of its visible pixels in the
picture (after the arm's occlusion), every word of every utterance is listed in the meanings
(typo forms as their own null words), and every utterance is true of its picture by those
meanings. A relational description singles out its target by :func:`listen` as spoken; a typo
made afterwards can hide a word (its own null word), so a few corpus lines no longer resolve
(5 of the 76 relational lines of ``write_corpus(out, 270, 0)``); test items are checked after
their typos.

Why this module is long (issue 11): a teacher style is self-contained on purpose: it was
written independently, from ``docs/teacher-styles.md`` alone, without reading the learner or
the other styles, and imports nothing from mirrorsim, so it repeats helpers (rendering,
grammar, listener) rather than share them; splitting it would tie it to the package.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import re
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import cv2
import numpy as np

NAME = "casual_hand"
DESCRIPTION = " ".join(" ".join((__doc__ or "").split("\n\n")[:2]).split())

# --------------------------------------------------------------------------------------------
# The world: colours, shapes, sizes and the words for them
# --------------------------------------------------------------------------------------------

#: RGB of each colour name, as a bright, well lit token (shading darkens it).
_COLOUR_RGB: dict[str, tuple[int, int, int]] = {
    "red": (205, 32, 30),
    "green": (45, 185, 60),
    "blue": (40, 85, 215),
    "yellow": (240, 210, 40),
    "orange": (245, 125, 20),
    "purple": (125, 50, 175),
    "pink": (250, 135, 185),
    "brown": (125, 72, 36),
    "white": (238, 238, 232),
    "cyan": (40, 205, 220),
}
_COLOUR_WORDS: dict[str, tuple[str, ...]] = {
    "red": ("red",),
    "green": ("green",),
    "blue": ("blue",),
    "yellow": ("yellow",),
    "orange": ("orange",),
    "purple": ("purple", "violet"),
    "pink": ("pink",),
    "brown": ("brown",),
    "white": ("white",),
    "cyan": ("cyan", "turquoise"),
}
_SHAPES = ("circle", "square", "triangle", "hexagon", "diamond", "halfmoon", "cross")
_SHAPE_WORDS: dict[str, tuple[str, ...]] = {
    "circle": ("circle", "ball", "disc"),
    "square": ("square", "box", "block"),
    "triangle": ("triangle",),
    "hexagon": ("hexagon", "hex"),
    "diamond": ("diamond", "rhombus"),
    "halfmoon": ("half-moon", "moon", "semicircle"),
    "cross": ("cross", "plus"),
}
_SIZES = ("tiny", "small", "big", "huge")
_SIZE_P = (0.1, 0.4, 0.4, 0.1)
#: Radius of each size class in table units (one unit is one pixel at the bottom edge of a
#: 640-px-wide picture); classes differ by a factor of about 1.5, more than the perspective.
_SIZE_RADIUS = {"tiny": 15.0, "small": 23.0, "big": 35.0, "huge": 49.0}
_SIZE_WORDS: dict[str, tuple[str, ...]] = {
    "tiny": ("tiny",),
    "small": ("small", "little"),
    "big": ("big", "large"),
    "huge": ("huge",),
}
#: Surface phrases of each image-plane relation (target REL landmark).
_RELATION_PHRASES: dict[str, tuple[str, ...]] = {
    "near": ("next to", "beside", "near"),
    "left": ("left of", "to the left of"),
    "right": ("to the right of", "right of"),
    "above": ("above", "over", "behind"),
    "below": ("below", "under", "in front of"),
}
#: The token of each relation phrase that carries its meaning.
_SPATIAL_WORDS = {
    "next": "near",
    "beside": "near",
    "near": "near",
    "left": "left",
    "right": "right",
    "above": "above",
    "over": "above",
    "behind": "above",
    "below": "below",
    "under": "below",
    "front": "below",
}

_FILLERS = ("um", "uh", "ok so", "like", "so", "hmm", "ok", "um so", "uh like", "well", "yeah so")
_SIMPLE_FRAMES = (
    "{np}",
    "see the {np}",
    "could you look at the {np}",
    "look at the {np} please",
    "this is the {np}",
    "that's the {np}",
    "the {np} please",
    "please look at the {np}",
    "here's the {np}",
    "check out the {np}",
    "it's the {np}",
    "see this {np}",
    "that {np}",
    "this {np} here",
    "see the {np} here",
    "look, the {np}",
)
_BARE_FRAMES = (
    "this one here",
    "this one",
    "see this one",
    "look at this one here",
    "this one here please",
    "that one",
    "this one right here",
    "see this one here",
    "look at this one",
    "here, this one",
)
_COMPLEX_FRAMES = (
    "the {np} {rel} the {lm}",
    "see the {np} {rel} the {lm}",
    "could you look at the {np} {rel} the {lm}",
    "the {np} that's {rel} the {lm}",
    "the {np} that is {rel} the {lm}",
    "look at the {np} {rel} the {lm} please",
    "the {np} and it's {rel} the {lm}",
    "this {np} here {rel} the {lm}",
    "please look at the {np} that's {rel} the {lm}",
)
_COMMAND_FRAMES = (
    "pls grab the {np}",
    "could you take the {np}",
    "can you pick up the {np}",
    "grab the {np} please",
    "please hand me the {np}",
    "ok so get the {np}",
    "could you grab the {np} pls",
    "take the {np}",
    "um can you give me the {np}",
)
_NOUN_FILLERS = ("one", "thing")
_NULL_EXTRA = ("the", "this", "that", "that's", "is", "it's", "and", "a", "to", "of", "in")

# "this one right here": "right" would be a relation word, so that bare frame must not exist.
_BARE_FRAMES = tuple(f for f in _BARE_FRAMES if "right" not in f)

_TOKEN_RE = re.compile(r"[a-z0-9']+")


def _tokens(text: str) -> list[str]:
    """Split a text into the interface's words.

    Parameters
    ----------
    text : str
        Any text.

    Returns
    -------
    list of str
        Lower-cased runs of letters, digits and apostrophes.
    """
    return _TOKEN_RE.findall(text.lower())


def _base_meanings() -> dict[str, dict]:
    """Meanings of every correctly spelled word the style can say.

    Returns
    -------
    dict
        word -> {"channel": ..., "category": ...}.
    """
    meanings: dict[str, dict] = {}
    for cat, words in _COLOUR_WORDS.items():
        for w in words:
            meanings[w] = {"channel": "colour", "category": cat}
    for cat, words in _SHAPE_WORDS.items():
        for phrase in words:
            for w in _tokens(phrase):
                meanings[w] = {"channel": "shape", "category": cat}
    for cat, words in _SIZE_WORDS.items():
        for w in words:
            meanings[w] = {"channel": "size", "category": cat}
    for w, cat in _SPATIAL_WORDS.items():
        meanings[w] = {"channel": "spatial", "category": cat}
    texts = list(_FILLERS) + list(_SIMPLE_FRAMES) + list(_BARE_FRAMES) + list(_COMPLEX_FRAMES)
    texts += list(_COMMAND_FRAMES) + list(_NOUN_FILLERS) + list(_NULL_EXTRA)
    texts += [p for ps in _RELATION_PHRASES.values() for p in ps]
    for text in texts:
        for w in _tokens(text.replace("{np}", "").replace("{rel}", "").replace("{lm}", "")):
            meanings.setdefault(w, {"channel": None, "category": None})
    return meanings


def _typo_forms(word: str) -> list[str]:
    """All one-letter typos of a word: a dropped, a doubled or two swapped letters.

    Parameters
    ----------
    word : str
        A word of letters only, three letters or more.

    Returns
    -------
    list of str
        The distinct typo forms, in a fixed order, without the word itself.
    """
    forms: list[str] = []
    for i in range(len(word)):
        forms.append(word[:i] + word[i + 1 :])
        forms.append(word[:i] + word[i] + word[i:])
        if i + 1 < len(word) and word[i] != word[i + 1]:
            forms.append(word[:i] + word[i + 1] + word[i] + word[i + 2 :])
    seen: dict[str, None] = {}
    for f in forms:
        if f != word:
            seen.setdefault(f, None)
    return list(seen)


_BASE_MEANINGS = _base_meanings()
#: word -> its typo forms that are not themselves a word of the style (the only ones produced).
_TYPOS: dict[str, tuple[str, ...]] = {
    w: tuple(f for f in _typo_forms(w) if f not in _BASE_MEANINGS)
    for w in _BASE_MEANINGS
    if w.isalpha() and len(w) >= 3
}
_MEANINGS: dict[str, dict] = dict(_BASE_MEANINGS)
for _w, _forms in _TYPOS.items():
    for _f in _forms:
        _MEANINGS.setdefault(_f, {"channel": None, "category": None})
_RELATIONS_TRUTH = {p: cat for cat, ps in _RELATION_PHRASES.items() for p in ps}
_TYPO_P = 0.038  # per eligible word (three letters or more, about 79 % of words): 3 % of all words


# --------------------------------------------------------------------------------------------
# Scene geometry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Camera:
    """The phone's view of the table plane.

    Attributes
    ----------
    width, height : int
        Picture size in pixels.
    homography : ndarray, shape (3, 3)
        Table coordinates (units) to image pixels.
    table_size : tuple of float
        Width and depth of the table rectangle in table units.
    scale : float
        ``width / 640``; every pixel length of the style is multiplied by it.
    """

    width: int
    height: int
    homography: np.ndarray
    table_size: tuple[float, float]
    scale: float


@dataclass(frozen=True)
class _Object:
    """One token on the table.

    Attributes
    ----------
    colour, shape, size : str
        Its categories.
    polygon : ndarray, shape (m, 2)
        Outline of its top face in image pixels.
    thickness : int
        Height of its visible front side in pixels.
    rgb : tuple of float
        Its paint colour.
    """

    colour: str
    shape: str
    size: str
    polygon: np.ndarray
    thickness: int
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class _Scene:
    """A rendered table without a hand.

    Attributes
    ----------
    camera : _Camera
    objects : tuple of _Object
    image : ndarray, shape (height, width, 3), float32
        BGR picture before the hand, the noise and the focus blur.
    masks : tuple of (ndarray, int, int)
        Each object's boolean pixel mask in its box and the box's top-left corner (x, y).
    light : ndarray, shape (2,)
        Unit image-plane vector toward the light (the brighter side).
    """

    camera: _Camera
    objects: tuple[_Object, ...]
    image: np.ndarray
    masks: tuple[tuple[np.ndarray, int, int], ...]
    light: np.ndarray


def _project(hom: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map points through a homography.

    Parameters
    ----------
    hom : ndarray, shape (3, 3)
    pts : ndarray, shape (m, 2)

    Returns
    -------
    ndarray, shape (m, 2)
    """
    p = np.c_[pts, np.ones(len(pts))] @ hom.T
    return p[:, :2] / p[:, 2:3]


def _make_camera(rng: np.random.Generator) -> _Camera:
    """Draw a tilted, rolled phone camera over the table.

    The table rectangle is mapped to a trapezoid larger than the picture (far edge narrower by
    the factor ``ratio``, vertical foreshortening ``fore`` at the near edge), then rolled by a
    few degrees about the picture's centre.

    Parameters
    ----------
    rng : numpy.random.Generator

    Returns
    -------
    _Camera
    """
    width, height = (640, 480) if rng.random() < 0.7 else (800, 600)
    ratio = rng.uniform(0.70, 0.85)
    fore = rng.uniform(0.72, 0.88)
    roll = math.radians(rng.uniform(-6.0, 6.0))
    skew = rng.uniform(-0.06, 0.06) * width
    half = 0.95 * width
    near_y, far_y = 1.2 * height, -0.25 * height
    cx, cy = width / 2, height / 2
    img = np.array(
        [
            [cx - half, near_y],
            [cx + half, near_y],
            [cx + skew + half * ratio, far_y],
            [cx + skew - half * ratio, far_y],
        ]
    )
    c, s = math.cos(roll), math.sin(roll)
    img = (img - [cx, cy]) @ np.array([[c, s], [-s, c]]) + [cx, cy]
    scale = width / 640.0
    tw = 2 * half / scale  # near-edge scale: one unit is `scale` pixels
    td = (near_y - far_y) / scale / (fore * (1 + ratio) / 2)
    tab = np.array([[0, td], [tw, td], [tw, 0], [0, 0]])
    hom = cv2.getPerspectiveTransform(tab.astype(np.float32), img.astype(np.float32))
    return _Camera(width, height, hom, (tw, td), scale)


def _outline(shape: str, rng: np.random.Generator) -> np.ndarray:
    """The outline of a shape of unit size, randomly turned.

    Parameters
    ----------
    shape : str
        One of the style's shapes.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (m, 2)
        Vertices in table units around the origin, radius about 1.
    """
    if shape == "circle":
        a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        pts = np.c_[np.cos(a), np.sin(a)]
        turn = 0.0
    elif shape == "square":
        pts = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * 0.85
        turn = rng.uniform(-25, 25)
    elif shape == "triangle":
        a = np.radians([90, 210, 330])
        pts = 1.15 * np.c_[np.cos(a), -np.sin(a)] + [0, 0.15]
        turn = rng.uniform(-180, 180)
    elif shape == "hexagon":
        a = np.radians(np.arange(6) * 60.0)
        pts = 1.0 * np.c_[np.cos(a), np.sin(a)]
        turn = rng.uniform(0, 60)
    elif shape == "diamond":
        pts = np.array([[0, -1.2], [0.68, 0], [0, 1.2], [-0.68, 0]])
        turn = rng.uniform(-35, 35)
    elif shape == "halfmoon":
        a = np.linspace(0, np.pi, 25)
        pts = 1.15 * np.c_[np.cos(a), -np.sin(a)] + [0, 0.45]
        turn = rng.uniform(-180, 180)
    elif shape == "cross":
        w, L = 0.36, 1.05
        pts = np.array(
            [
                [-w, -L],
                [w, -L],
                [w, -w],
                [L, -w],
                [L, w],
                [w, w],
                [w, L],
                [-w, L],
                [-w, w],
                [-L, w],
                [-L, -w],
                [-w, -w],
            ]
        )
        turn = rng.uniform(-30, 30)
    else:  # pragma: no cover - the shapes are fixed
        raise ValueError(f"unknown shape {shape!r}")
    t = math.radians(turn)
    c, s = math.cos(t), math.sin(t)
    return pts @ np.array([[c, s], [-s, c]])


def _place_objects(rng: np.random.Generator, cam: _Camera, k: int) -> list[_Object]:
    """Place ``k`` tokens on the table without overlap and project them.

    Parameters
    ----------
    rng : numpy.random.Generator
    cam : _Camera
    k : int
        How many tokens (3 to 6).

    Returns
    -------
    list of _Object
        Fewer than ``k`` only when the table is too crowded after many draws.
    """
    tw, td = cam.table_size
    margin = 16 * cam.scale
    placed: list[tuple[np.ndarray, float]] = []
    objects: list[_Object] = []
    # The part of the table that the picture shows: unproject the picture corners.
    inv = np.linalg.inv(cam.homography)
    corners = _project(
        inv, np.array([[0, 0], [cam.width, 0], [cam.width, cam.height], [0, cam.height]], float)
    )
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    for _ in range(k):
        for _attempt in range(60):
            size = _SIZES[rng.choice(4, p=_SIZE_P)]
            radius = _SIZE_RADIUS[size] * rng.uniform(0.92, 1.08)
            centre = rng.uniform(lo, hi)
            if any(np.hypot(*(centre - c)) < (radius + r) * 1.2 + 14 for c, r in placed):
                continue
            shape = _SHAPES[rng.integers(len(_SHAPES))]
            poly = _project(cam.homography, centre + radius * _outline(shape, rng))
            local = np.hypot(*(poly.max(axis=0) - poly.min(axis=0))) / (2.3 * radius * cam.scale)
            thick = max(2, int(round(rng.uniform(4.0, 7.0) * cam.scale * local)))
            x0, y0 = poly.min(axis=0)
            x1, y1 = poly.max(axis=0)
            if (
                x0 < margin
                or y0 < margin
                or x1 > cam.width - margin
                or y1 + thick > cam.height - margin
            ):
                continue
            colour = list(_COLOUR_RGB)[rng.integers(len(_COLOUR_RGB))]
            rgb = tuple(float(np.clip(v + rng.uniform(-8, 8), 0, 255)) for v in _COLOUR_RGB[colour])
            placed.append((centre, radius))
            objects.append(_Object(colour, shape, size, poly, thick, rgb))
            break
    return objects


# --------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------


def _render_table(
    rng: np.random.Generator, cam: _Camera, bank: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The dark textured table under uneven light.

    Parameters
    ----------
    rng : numpy.random.Generator
    cam : _Camera
    bank : ndarray, shape (664, 864, 3), float32
        Unit normal noise (see :func:`_noise_bank`); random crops of it give the fine texture.

    Returns
    -------
    image : ndarray, shape (height, width, 3), float32
        BGR values in [0, 255].
    light : ndarray, shape (2,)
        Unit vector toward the brighter side (image plane, y down).
    """
    tw, td = cam.table_size
    step = 3.0
    th, twp = int(td / step) + 2, int(tw / step) + 2
    oy = int(rng.integers(bank.shape[0] - th + 1))
    ox = int(rng.integers(bank.shape[1] - twp + 1))
    crop = bank[oy : oy + th, ox : ox + twp]
    if rng.random() < 0.5:  # green felt: fine fuzz and soft blotches
        base = np.array([48, 86, 32], np.float32) * rng.uniform(0.8, 1.15)  # BGR
        fine = crop[..., 0]
        blot = cv2.resize(
            rng.standard_normal((th // 24 + 2, twp // 24 + 2), dtype=np.float32),
            (twp, th),
            interpolation=cv2.INTER_CUBIC,
        )
        tex = 1 + 0.07 * fine + 0.06 * blot
    else:  # slate: streaks along one direction and pale speckles
        base = np.array([76, 70, 64], np.float32) * rng.uniform(0.75, 1.1)
        streak = cv2.resize(
            rng.standard_normal((th, twp // 16 + 2), dtype=np.float32),
            (twp, th),
            interpolation=cv2.INTER_LINEAR,
        )
        tex = 1 + 0.06 * streak + 0.04 * crop[..., 1]
        tex += 0.25 * (crop[..., 2] > 2.65)  # pale speckles, about 4 in 1000 texels
        if rng.random() < 0.5:
            tex = cv2.rotate(cv2.resize(tex, (th, twp)), cv2.ROTATE_90_CLOCKWISE)
    to_tab = np.diag([step, step, 1.0])
    warped = cv2.warpPerspective(
        tex.astype(np.float32),
        cam.homography @ to_tab,
        (cam.width, cam.height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )
    side = rng.integers(3)  # 0 left, 1 right, 2 far side brighter
    ang = {0: math.pi, 1: 0.0, 2: -math.pi / 2}[int(side)] + rng.uniform(-0.5, 0.5)
    light = np.array([math.cos(ang), math.sin(ang)])
    # smooth light: a gradient toward the light and a vignette, made small and enlarged
    xx, yy = np.meshgrid(
        np.linspace(-1, 1, cam.width // 8, dtype=np.float32),
        np.linspace(-1, 1, cam.height // 8, dtype=np.float32),
    )
    gain = rng.uniform(0.25, 0.45)
    lum = (
        1
        + gain * (xx * light[0] + yy * light[1])
        - rng.uniform(0.15, 0.3) * (xx * xx + yy * yy) / 2
    )
    lum = cv2.resize(lum, (cam.width, cam.height), interpolation=cv2.INTER_LINEAR)
    tint = np.array([rng.uniform(0.95, 1.05), 1.0, rng.uniform(0.95, 1.05)], np.float32)
    img = cv2.multiply(warped, lum)[..., None] * (base * tint).astype(np.float32)
    return img, light


def _render_scene(rng: np.random.Generator, k: int, bank: np.ndarray) -> _Scene:
    """Draw a camera, place ``k`` tokens and render the table with them.

    Parameters
    ----------
    rng : numpy.random.Generator
    k : int
        Number of tokens wanted (3 to 6).
    bank : ndarray, shape (664, 864, 3), float32
        Unit normal noise for the table's texture.

    Returns
    -------
    _Scene
    """
    cam = _make_camera(rng)
    objects = _place_objects(rng, cam, k)
    while len(objects) < 3:  # crowded by chance: another view
        cam = _make_camera(rng)
        objects = _place_objects(rng, cam, k)
    img, light = _render_table(rng, cam, bank)
    W, H, s = cam.width, cam.height, cam.scale
    # Soft shadows, drawn at half resolution and blurred once.
    sh = np.zeros((H // 2, W // 2), np.float32)
    off = -light * 7 * s + np.array([0, 3 * s])
    for ob in objects:
        foot = np.vstack([ob.polygon, ob.polygon + [0, ob.thickness]])
        hull = cv2.convexHull((foot * 8).astype(np.int32))  # half resolution, 4 bits of subpixel
        cv2.fillConvexPoly(sh, hull + (off * 8).astype(np.int32), 0.75, cv2.LINE_AA, 4)
        cv2.fillConvexPoly(sh, hull, 1.0, cv2.LINE_AA, 4)
    sh = cv2.GaussianBlur(sh, (0, 0), 2.5 * s)
    sh = cv2.resize(sh, (W, H), interpolation=cv2.INTER_LINEAR)
    img *= (1 - 0.6 * sh)[..., None]
    masks = []
    for ob in objects:
        masks.append(_draw_object(img, ob, light))
    return _Scene(cam, tuple(objects), img, tuple(masks), light)


def _draw_object(img: np.ndarray, ob: _Object, light: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Paint one solid token (front side, shaded top, highlight) into the picture in place.

    Parameters
    ----------
    img : ndarray, shape (height, width, 3), float32
        The picture, changed in place.
    ob : _Object
    light : ndarray, shape (2,)
        Unit vector toward the light.

    Returns
    -------
    mask : ndarray of bool, shape (h, w)
        The token's pixels (top and side) in its box.
    x0, y0 : int
        The box's top-left corner.
    """
    H, W = img.shape[:2]
    q = ob.polygon
    t = ob.thickness
    x0 = max(0, int(math.floor(q[:, 0].min())) - 3)
    y0 = max(0, int(math.floor(q[:, 1].min())) - 3)
    x1 = min(W, int(math.ceil(q[:, 0].max())) + 4)
    y1 = min(H, int(math.ceil(q[:, 1].max())) + t + 4)
    h, w = y1 - y0, x1 - x0
    qi = np.round((q - [x0, y0]) * 16).astype(np.int32)
    side = np.zeros((h, w), np.uint8)
    for dy in range(1, t + 1):
        cv2.fillPoly(side, [qi + [0, dy * 16]], 255, cv2.LINE_AA, 4)
    top = np.zeros((h, w), np.uint8)
    cv2.fillPoly(top, [qi], 255, cv2.LINE_AA, 4)
    bgr = np.array(ob.rgb[::-1], np.float32)
    roi = img[y0:y1, x0:x1]
    ms = (side.astype(np.float32) / 255)[..., None]
    yy = np.arange(h, dtype=np.float32)[:, None]
    side_col = (
        bgr * 0.5 * (1 - 0.25 * np.clip((yy - (q[:, 1].max() - y0)) / max(t, 1), 0, 1))[..., None]
    )
    roi[:] = roi * (1 - ms) + side_col * ms
    cx, cy = q.mean(axis=0) - [x0, y0]
    rad = max(4.0, 0.5 * float(np.hypot(*(q.max(axis=0) - q.min(axis=0)))) / 1.4)
    xs = np.arange(w, dtype=np.float32)[None, :]
    g = ((xs - cx) * light[0] + (yy - cy) * light[1]) / rad
    bevel = cv2.GaussianBlur(top, (0, 0), max(1.0, rad * 0.12)).astype(np.float32) / 255
    shade = (0.86 + 0.18 * np.clip(g, -1.2, 1.2)) * (0.72 + 0.28 * bevel)
    hx, hy = cx + light[0] * 0.45 * rad, cy + light[1] * 0.45 * rad
    hl = 0.3 * np.exp(-((xs - hx) ** 2 + (yy - hy) ** 2) / (2 * (0.3 * rad) ** 2))
    top_col = bgr * shade[..., None]
    top_col = top_col + (255 - top_col) * hl[..., None]
    mt = (top.astype(np.float32) / 255)[..., None]
    roi[:] = roi * (1 - mt) + top_col * mt
    mask = np.maximum(side, top) >= 128
    return mask, x0, y0


#: Object colours that a skin or sleeve could be taken for; the arm never hides them.
_SKIN_LIKE = frozenset({"brown", "pink", "orange"})
_SKIN = (
    (224, 172, 138),
    (198, 134, 100),
    (160, 104, 72),
    (120, 78, 52),
    (236, 190, 160),
    (92, 60, 42),
)
_SLEEVE = ((35, 45, 80), (60, 60, 64), (70, 90, 120), (25, 25, 28), (70, 75, 50), (88, 40, 44))


@dataclass(frozen=True)
class _Hand:
    """A drawn pointing hand.

    Attributes
    ----------
    origin : ndarray, shape (2,)
        The index fingertip (pixels).
    direction : ndarray, shape (2,)
        Unit vector along the finger.
    mask : ndarray of uint8, shape (height, width)
        Anti-aliased coverage of hand and arm (0-255).
    sleeve : ndarray of uint8, shape (height, width)
        Coverage of the sleeve part of the arm (0-255), zero without a sleeve.
    skin : tuple of int
        RGB skin colour.
    sleeve_rgb : tuple of int
    edge : str
        The picture edge the arm enters from.
    creases : tuple of (ndarray, ndarray)
        Short dark lines between the curled fingers and along the thumb (pixel end points).
    finger_width : float
        Width of the index finger in pixels.
    """

    origin: np.ndarray
    direction: np.ndarray
    mask: np.ndarray
    sleeve: np.ndarray
    skin: tuple[int, int, int]
    sleeve_rgb: tuple[int, int, int]
    edge: str
    creases: tuple = ()
    finger_width: float = 11.0


def _rot(v: np.ndarray, deg: float) -> np.ndarray:
    """Rotate a 2-vector by ``deg`` degrees (image plane).

    Parameters
    ----------
    v : ndarray, shape (2,)
    deg : float

    Returns
    -------
    ndarray, shape (2,)
    """
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _exit_edge(p: np.ndarray, v: np.ndarray, W: int, H: int) -> str:
    """The picture edge a ray from inside the picture leaves through.

    Parameters
    ----------
    p : ndarray, shape (2,)
        Start (inside the picture).
    v : ndarray, shape (2,)
        Direction.
    W, H : int

    Returns
    -------
    str
        "left", "right", "top" or "bottom".
    """
    best, edge = math.inf, "top"
    for val, axis, name in ((0, 0, "left"), (W, 0, "right"), (0, 1, "top"), (H, 1, "bottom")):
        if abs(v[axis]) > 1e-9:
            t = (val - p[axis]) / v[axis]
            if 0 < t < best:
                best, edge = t, name
    return edge


def _hand_geometry(rng: np.random.Generator, cam: _Camera, aim: np.ndarray) -> _Hand | None:
    """Draw the shape of a hand that points at ``aim`` (one try).

    Parameters
    ----------
    rng : numpy.random.Generator
    cam : _Camera
    aim : ndarray, shape (2,)
        The pixel the teacher means to point at.

    Returns
    -------
    _Hand or None
        None when this try puts the fingertip or palm outside the picture or the arm would come
        in from the far (top) edge.
    """
    W, H, s = cam.width, cam.height, cam.scale
    edge_want = ("left", "right", "bottom")[rng.choice(3, p=(0.3, 0.3, 0.4))]
    base = {"left": 0.0, "right": 180.0, "bottom": -90.0}[edge_want]
    true_dir = _rot(np.array([1.0, 0.0]), base + rng.uniform(-50, 50))
    dist = rng.uniform(60, 160)
    tip = aim - dist * true_dir
    m = 8
    if not (m <= tip[0] <= W - m and m <= tip[1] <= H - m):
        return None
    noise = rng.uniform(2, 10) * (1 if rng.random() < 0.5 else -1)
    d = _rot(true_dir, noise)
    perp = np.array([-d[1], d[0]])
    side = 1 if rng.random() < 0.5 else -1
    hs = s * rng.uniform(1.35, 1.6)  # hand scale: a hand is about two tokens wide
    finger_w = 11 * hs * rng.uniform(0.9, 1.1)
    finger_len = 40 * hs * rng.uniform(0.9, 1.1)
    knuckle = tip - d * finger_len
    away = -side * perp  # the curled fingers lie on this side of the index, the thumb on the other
    palm = knuckle - d * 22 * hs + away * 12 * hs
    if not (0 <= palm[0] <= W and 0 <= palm[1] <= H):
        return None
    a = _rot(d, rng.uniform(-20, 20))
    wrist = palm - a * 26 * hs
    edge = _exit_edge(np.clip(wrist, 1, [W - 1, H - 1]), -a, W, H)
    if edge == "top":
        return None
    pa = np.array([-a[1], a[0]])
    far = wrist - a * 2.2 * (W + H)
    mask = np.zeros((H, W), np.uint8)
    sleeve = np.zeros((H, W), np.uint8)

    def pt(p: np.ndarray) -> tuple[int, int]:
        return int(round(p[0] * 16)), int(round(p[1] * 16))

    def arr(ps: Sequence[np.ndarray]) -> np.ndarray:
        return np.array([pt(p) for p in ps], np.int32)

    arm = arr([wrist + pa * 19 * hs, wrist - pa * 19 * hs, far - pa * 31 * hs, far + pa * 31 * hs])
    cv2.fillPoly(mask, [arm], 255, cv2.LINE_AA, 4)
    ang = math.degrees(math.atan2(d[1], d[0]))
    cv2.ellipse(
        mask, pt(palm), pt(np.array([28 * hs, 24 * hs])), ang, 0, 360, 255, -1, cv2.LINE_AA, 4
    )
    creases = []
    for k in (1, 2, 3):  # the three curled fingers, as knuckle bumps beside the index
        c = knuckle - d * (5 + 2 * k) * hs + away * 10 * k * hs
        cv2.circle(mask, pt(c), int(round(8.5 * hs * 16)), 255, -1, cv2.LINE_AA, 4)
        b = knuckle + away * (10 * k - 5) * hs
        if k < 3:
            creases.append((b - d * (2 + 2 * k) * hs, b - d * (9 + 2 * k) * hs))
    thumb0 = knuckle - d * 28 * hs - away * 9 * hs
    thumb1 = knuckle - d * 6 * hs - away * 11 * hs
    cv2.line(mask, pt(thumb0), pt(thumb1), 255, int(round(11 * hs)), cv2.LINE_AA, 4)
    creases.append((thumb1 - d * 3 * hs + away * 4 * hs, thumb1 - d * 12 * hs + away * 5 * hs))
    cv2.line(
        mask, pt(knuckle), pt(tip - d * finger_w / 2), 255, int(round(finger_w)), cv2.LINE_AA, 4
    )
    if rng.random() < 0.55:
        cuff = wrist - a * rng.uniform(80, 150) * hs
        sl = arr([cuff + pa * 36 * hs, cuff - pa * 36 * hs, far - pa * 40 * hs, far + pa * 40 * hs])
        cv2.fillPoly(sleeve, [sl], 255, cv2.LINE_AA, 4)
        cv2.fillPoly(mask, [sl], 255, cv2.LINE_AA, 4)
        sleeve_rgb = _SLEEVE[rng.integers(len(_SLEEVE))]
    else:
        sleeve_rgb = (0, 0, 0)
    skin = _SKIN[rng.integers(len(_SKIN))]
    return _Hand(tip, d, mask, sleeve, skin, sleeve_rgb, edge, tuple(creases), float(finger_w))


def _draw_hand(img: np.ndarray, hand: _Hand, light: np.ndarray, scale: float) -> None:
    """Paint the hand, its soft shadow on the table and its rounded shading, in place.

    Parameters
    ----------
    img : ndarray, shape (height, width, 3), float32
    hand : _Hand
    light : ndarray, shape (2,)
    scale : float
    """
    H, W = img.shape[:2]
    x0, y0, bw, bh = cv2.boundingRect(hand.mask)
    x1, y1 = x0 + bw, y0 + bh
    # the soft shadow, at a quarter of the resolution, in the hand's box grown by the offset and blur
    off = -light * 22 * scale + np.array([0, 14 * scale])
    pad = int(abs(off).max() + 12 * scale) + 4
    sx0, sy0 = max(0, x0 - pad) // 4 * 4, max(0, y0 - pad) // 4 * 4
    sx1, sy1 = min(W, x1 + pad), min(H, y1 + pad)
    sw, sh_ = max(1, (sx1 - sx0) // 4), max(1, (sy1 - sy0) // 4)
    sx1, sy1 = sx0 + 4 * sw, sy0 + 4 * sh_
    small = (
        cv2.resize(hand.mask[sy0:sy1, sx0:sx1], (sw, sh_), interpolation=cv2.INTER_AREA).astype(
            np.float32
        )
        / 255
    )
    mshift = np.float32([[1, 0, off[0] / 4], [0, 1, off[1] / 4]])
    sh = cv2.warpAffine(small, mshift, (sw, sh_))
    sh = cv2.GaussianBlur(sh, (0, 0), 3.0 * scale)
    sh = cv2.resize(sh, (4 * sw, 4 * sh_), interpolation=cv2.INTER_LINEAR)[: H - sy0, : W - sx0]
    img[sy0 : sy0 + sh.shape[0], sx0 : sx0 + sh.shape[1]] *= (1 - 0.45 * sh)[..., None]
    m = hand.mask[y0:y1, x0:x1].astype(np.float32) / 255
    half = cv2.resize(m, (max(1, bw // 2), max(1, bh // 2)), interpolation=cv2.INTER_AREA)
    round_ = cv2.resize(
        cv2.GaussianBlur(half, (0, 0), 4.5 * scale), (bw, bh), interpolation=cv2.INTER_LINEAR
    )
    yy = np.arange(y0, y1, dtype=np.float32)[:, None] / H - 0.5
    xx = np.arange(x0, x1, dtype=np.float32)[None, :] / W - 0.5
    shade = (0.5 + 0.6 * round_) * (1 + 0.25 * (xx * light[0] + yy * light[1]))
    skin = np.array(hand.skin[::-1], np.float32)
    col = skin * shade[..., None]
    if hand.sleeve_rgb != (0, 0, 0):
        sm = (hand.sleeve[y0:y1, x0:x1].astype(np.float32) / 255)[..., None]
        col = col * (1 - sm) + np.array(hand.sleeve_rgb[::-1], np.float32) * shade[..., None] * sm
    roi = img[y0:y1, x0:x1]
    roi[:] = roi * (1 - m[..., None]) + col * m[..., None]
    dark = tuple(float(v * 0.55) for v in skin)
    for p, q in hand.creases:
        cv2.line(
            img,
            (int(round(p[0] * 16)), int(round(p[1] * 16))),
            (int(round(q[0] * 16)), int(round(q[1] * 16))),
            dark,
            max(1, int(round(1.5 * scale))),
            cv2.LINE_AA,
            4,
        )
    # a paler fingernail at the tip
    nail = hand.origin - hand.direction * 0.55 * hand.finger_width
    ang = math.degrees(math.atan2(hand.direction[1], hand.direction[0]))
    cv2.ellipse(
        img,
        (int(round(nail[0] * 16)), int(round(nail[1] * 16))),
        (int(round(0.4 * hand.finger_width * 16)), int(round(0.28 * hand.finger_width * 16))),
        ang,
        0,
        360,
        tuple(float(min(255, v * 1.15 + 20)) for v in skin),
        -1,
        cv2.LINE_AA,
        4,
    )


def _finish(img: np.ndarray, rng: np.random.Generator, noise: np.ndarray) -> np.ndarray:
    """Phone-camera finish: slight focus blur sometimes, sensor noise, 8-bit output.

    Parameters
    ----------
    img : ndarray, shape (height, width, 3), float32
    rng : numpy.random.Generator
    noise : ndarray, shape (>= height, >= width, 3), float32
        A bank of standard normal noise; a random crop of it is used.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
    """
    H, W = img.shape[:2]
    if rng.random() < 0.5:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.5, 0.9))
    oy = int(rng.integers(noise.shape[0] - H + 1))
    ox = int(rng.integers(noise.shape[1] - W + 1))
    img = img + noise[oy : oy + H, ox : ox + W] * np.float32(rng.uniform(1.5, 3.5))
    return np.clip(img, 0, 255).astype(np.uint8)


def _visible(scene: _Scene, hand_mask: np.ndarray | None) -> list[dict]:
    """Each object's visible centroid, box, categories and visible fraction.

    Parameters
    ----------
    scene : _Scene
    hand_mask : ndarray of uint8, shape (height, width), or None

    Returns
    -------
    list of dict
        ``{"xy": [x, y], "bbox": [x0, y0, x1, y1], "colour", "shape", "size", "frac"}``; the box
        spans pixel edges (x1, y1 exclusive); "frac" is the share of the object not hidden.
    """
    out = []
    for ob, (mask, x0, y0) in zip(scene.objects, scene.masks, strict=True):
        vis = mask
        if hand_mask is not None:
            vis = mask & (hand_mask[y0 : y0 + mask.shape[0], x0 : x0 + mask.shape[1]] < 128)
        ys, xs = np.nonzero(vis)
        frac = len(xs) / max(1, int(mask.sum()))
        if len(xs) == 0:
            out.append(
                {
                    "xy": [math.nan, math.nan],
                    "bbox": [0, 0, 0, 0],
                    "colour": ob.colour,
                    "shape": ob.shape,
                    "size": ob.size,
                    "frac": 0.0,
                }
            )
            continue
        out.append(
            {
                "xy": [round(float(xs.mean()) + x0, 1), round(float(ys.mean()) + y0, 1)],
                "bbox": [
                    int(xs.min()) + x0,
                    int(ys.min()) + y0,
                    int(xs.max()) + x0 + 1,
                    int(ys.max()) + y0 + 1,
                ],
                "colour": ob.colour,
                "shape": ob.shape,
                "size": ob.size,
                "frac": frac,
            }
        )
    return out


def _covers(hand_mask: np.ndarray, scene: _Scene, i: int) -> tuple[float, bool]:
    """How much of object ``i`` the hand hides, and whether it hides its centroid.

    Parameters
    ----------
    hand_mask : ndarray of uint8, shape (height, width)
    scene : _Scene
    i : int

    Returns
    -------
    fraction : float
    centre_hidden : bool
    """
    mask, x0, y0 = scene.masks[i]
    sub = hand_mask[y0 : y0 + mask.shape[0], x0 : x0 + mask.shape[1]] >= 64
    ys, xs = np.nonzero(mask)
    cy, cx = int(round(ys.mean())), int(round(xs.mean()))
    return float((sub & mask).sum()) / max(1, int(mask.sum())), bool(sub[cy, cx])


def _point_at(rng: np.random.Generator, scene: _Scene, target: int, aim: int) -> _Hand | None:
    """A hand pointing at object ``aim`` that leaves the target and the aimed object visible.

    Parameters
    ----------
    rng : numpy.random.Generator
    scene : _Scene
    target : int
        The object being described (never hidden: at most 10 % of it, never its centre). Other
        objects may lose up to 45 % to the arm (none if brown, pink or orange, which could merge
        with the skin), but the fingertip never lies on one.
    aim : int
        The object the finger points at (the target, or a wrong one).

    Returns
    -------
    _Hand or None
        None when 60 tries found no such hand.
    """
    mask, x0, y0 = scene.masks[aim]
    ys, xs = np.nonzero(mask)
    centre = np.array([xs.mean() + x0, ys.mean() + y0])
    for _ in range(60):
        hand = _hand_geometry(rng, scene.camera, centre)
        if hand is None:
            continue
        ok = True
        for i in range(len(scene.objects)):
            frac, centre_hidden = _covers(hand.mask, scene, i)
            if i in (target, aim):
                ok = frac <= 0.10 and not centre_hidden
            else:
                # the arm may hide up to 45 % of another object, but the fingertip must not lie
                # on it (that would read as pointing at it)
                mask, x0, y0 = scene.masks[i]
                pad = hand.finger_width
                tx, ty = hand.origin
                on_it = (x0 - pad <= tx <= x0 + mask.shape[1] + pad) and (
                    y0 - pad <= ty <= y0 + mask.shape[0] + pad
                )
                # skin-like colours are never hidden, so the arm cannot merge with them
                limit = 0.02 if scene.objects[i].colour in _SKIN_LIKE else 0.45
                ok = frac <= limit and not on_it
            if not ok:
                break
        if ok:
            return hand
    return None


# --------------------------------------------------------------------------------------------
# Language
# --------------------------------------------------------------------------------------------


def _attrs_of(obj: Mapping) -> dict[str, str]:
    """The three categories of an object dict.

    Parameters
    ----------
    obj : mapping with "colour", "shape", "size"

    Returns
    -------
    dict
    """
    return {"colour": obj["colour"], "shape": obj["shape"], "size": obj["size"]}


def _fits(obj: Mapping, attrs: Mapping[str, str]) -> bool:
    """Whether an object has every stated category.

    Parameters
    ----------
    obj : mapping
    attrs : mapping channel -> category

    Returns
    -------
    bool
    """
    return all(obj[ch] == cat for ch, cat in attrs.items())


def _relation_holds(
    objs: Sequence[Mapping],
    t: int,
    l: int,
    rel: str,
    max_deg: float,
    near_ratio: float | None = None,
) -> bool:
    """Whether object ``t`` stands in relation ``rel`` to landmark ``l`` in the image plane.

    Directional relations hold when the direction from landmark to target is within ``max_deg``
    of the axis (left: -x, right: +x, above: -y, below: +y). ``near`` holds when the landmark is
    the target's nearest other object or the target is the landmark's; with ``near_ratio`` the
    landmark must be the target's nearest and closer than ``near_ratio`` times the next one.

    Parameters
    ----------
    objs : sequence of mapping with "xy"
    t, l : int
    rel : str
    max_deg : float
    near_ratio : float, optional

    Returns
    -------
    bool
    """
    if t == l:
        return False
    tx, ty = objs[t]["xy"]
    lx, ly = objs[l]["xy"]
    if rel == "near":

        def nearest(i: int) -> list[tuple[float, int]]:
            xi, yi = objs[i]["xy"]
            return sorted(
                (math.hypot(o["xy"][0] - xi, o["xy"][1] - yi), j)
                for j, o in enumerate(objs)
                if j != i
            )

        nt = nearest(t)
        if near_ratio is not None:
            return nt[0][1] == l and (len(nt) == 1 or nt[0][0] < near_ratio * nt[1][0])
        return nt[0][1] == l or nearest(l)[0][1] == t
    axis = {"left": (-1, 0), "right": (1, 0), "above": (0, -1), "below": (0, 1)}[rel]
    vx, vy = tx - lx, ty - ly
    norm = math.hypot(vx, vy)
    if norm < 1e-9:
        return False
    return (vx * axis[0] + vy * axis[1]) / norm >= math.cos(math.radians(max_deg))


def _parse(utterance: str) -> tuple[dict[str, set], str | None, dict[str, set]]:
    """Split an utterance into target categories, a relation and landmark categories.

    The first spatial word divides the utterance: the content words before it describe the
    target, those after it the landmark. Words the style does not know, function words and typo
    forms are ignored.

    Parameters
    ----------
    utterance : str

    Returns
    -------
    target : dict channel -> set of categories
    relation : str or None
    landmark : dict channel -> set of categories
    """
    target: dict[str, set] = {}
    landmark: dict[str, set] = {}
    rel = None
    cur = target
    for w in _tokens(utterance):
        m = _MEANINGS.get(w)
        if m is None or m["channel"] is None:
            continue
        if m["channel"] == "spatial":
            if rel is None:
                rel = m["category"]
                cur = landmark
            continue
        cur.setdefault(m["channel"], set()).add(m["category"])
    return target, rel, landmark


def _fits_sets(obj: Mapping, attrs: Mapping[str, set]) -> bool:
    """Whether an object has the (single) category stated on each channel.

    Parameters
    ----------
    obj : mapping
    attrs : mapping channel -> set of categories (more than one on a channel fits nothing)

    Returns
    -------
    bool
    """
    return all(len(cats) == 1 and obj[ch] in cats for ch, cats in attrs.items())


def _matching(objects: Sequence[Mapping], utterance: str) -> list[int]:
    """Indices of the objects an utterance fits, by the style's own meanings.

    Parameters
    ----------
    objects : sequence of mapping
    utterance : str

    Returns
    -------
    list of int
    """
    target, rel, landmark = _parse(utterance)
    cands = [i for i, o in enumerate(objects) if _fits_sets(o, target)]
    if rel is None:
        return cands
    lms = [j for j, o in enumerate(objects) if _fits_sets(o, landmark)]
    if rel != "near":
        return [
            i
            for i in cands
            if any(_relation_holds(objects, i, j, rel, 30.0) for j in lms if j != i)
        ]
    # near: nearest neighbours; of several such targets, those about as close as the closest
    dist: dict[int, float] = {}
    for i in cands:
        xi, yi = objects[i]["xy"]
        ds = [
            math.hypot(objects[j]["xy"][0] - xi, objects[j]["xy"][1] - yi)
            for j in lms
            if j != i and _relation_holds(objects, i, j, "near", 30.0)
        ]
        if ds:
            dist[i] = min(ds)
    if not dist:
        return []
    best = min(dist.values())
    return [i for i in cands if i in dist and dist[i] <= 1.25 * best]


def _check_objects(objects: object) -> None:
    """Validate the ``objects`` argument of :func:`listen`.

    Parameters
    ----------
    objects : object

    Raises
    ------
    ValueError
        Naming the object's index and the field that is wrong.
    """
    if not isinstance(objects, (list, tuple)):
        raise ValueError(f"listen: objects must be a list of dicts, got {type(objects).__name__}")
    for i, o in enumerate(objects):
        if not isinstance(o, Mapping):
            raise ValueError(f"listen: objects[{i}] must be a dict, got {type(o).__name__}")
        for key in ("colour", "shape", "size"):
            if not isinstance(o.get(key), str):
                raise ValueError(
                    f"listen: objects[{i}][{key!r}] must be a string, got {o.get(key)!r}"
                )
        xy = o.get("xy")
        ok = isinstance(xy, (list, tuple)) and len(xy) == 2
        if ok:
            try:
                ok = all(math.isfinite(float(v)) for v in xy)
            except (TypeError, ValueError):
                ok = False
        if not ok:
            raise ValueError(
                f"listen: objects[{i}]['xy'] must be two finite numbers [x, y], got {xy!r}"
            )


def listen(objects: list[dict], utterance: str) -> int | None:
    """The style's own listener: the one object an utterance singles out.

    Content words before the first spatial word describe the target, those after it the
    landmark; the target must have every stated colour, shape and size category and, with a
    relation, stand in it (direction within 30 degrees of the axis in the image plane, or
    ``near``: nearest neighbours) to some other object that fits the landmark's categories. Of
    several targets ``near`` a landmark, only those within 1.25 times the closest one's distance
    to it count.

    Parameters
    ----------
    objects : list of dict
        Each with "xy" ([x, y] pixels), "colour", "shape" and "size" (a "bbox" is ignored).
    utterance : str
        Words of the style's vocabulary in any reasonable order; unknown words are ignored.

    Returns
    -------
    int or None
        The index into ``objects`` of the only object that fits, or None when none or several do.

    Raises
    ------
    ValueError
        When ``objects`` is not a list of such dicts or ``utterance`` is not a string.
    """
    _check_objects(objects)
    if not isinstance(utterance, str):
        raise ValueError(f"listen: utterance must be a string, got {type(utterance).__name__}")
    found = _matching(objects, utterance)
    return found[0] if len(found) == 1 else None


def _choose(rng: np.random.Generator, seq: Sequence):
    """One element of a sequence, uniformly.

    Parameters
    ----------
    rng : numpy.random.Generator
    seq : sequence

    Returns
    -------
    object
    """
    return seq[int(rng.integers(len(seq)))]


def _subsets(obj: Mapping) -> list[dict[str, str]]:
    """All non-empty sets of an object's categories.

    Parameters
    ----------
    obj : mapping

    Returns
    -------
    list of dict
        Smallest first.
    """
    a = _attrs_of(obj)
    out = []
    for k in (1, 2, 3):
        for chans in combinations(("colour", "shape", "size"), k):
            out.append({c: a[c] for c in chans})
    return out


def _unique_subsets(objs: Sequence[Mapping], i: int) -> list[dict[str, str]]:
    """The category sets that fit object ``i`` and no other.

    Parameters
    ----------
    objs : sequence of mapping
    i : int

    Returns
    -------
    list of dict
    """
    return [s for s in _subsets(objs[i]) if sum(_fits(o, s) for o in objs) == 1]


def _pick_attrs(
    rng: np.random.Generator, objs: Sequence[Mapping], i: int, unique: bool
) -> dict[str, str]:
    """Categories to mention for object ``i``: mostly the fewest that single it out.

    Parameters
    ----------
    rng : numpy.random.Generator
    objs : sequence of mapping
    i : int
    unique : bool
        Whether the categories must single the object out (falls back to any when impossible).

    Returns
    -------
    dict channel -> category
    """
    subs = _unique_subsets(objs, i) if unique else []
    if not subs:
        subs = _subsets(objs[i])
        weights = np.array([3.0 if len(s) == 1 else 1.0 if len(s) == 2 else 0.3 for s in subs])
    else:
        k = min(len(s) for s in subs)
        weights = np.array([4.0 if len(s) == k else 1.0 if len(s) == k + 1 else 0.3 for s in subs])
    return subs[int(rng.choice(len(subs), p=weights / weights.sum()))]


def _np(rng: np.random.Generator, attrs: Mapping[str, str], clause_ok: bool = True) -> str:
    """A casual noun phrase (without its determiner) for the given categories.

    Forms: "[size] [colour] noun", "colour size noun", "noun that's colour", "one that's size and
    colour", with "one"/"thing" standing for a missing shape, and now and then a "like" inside.

    Parameters
    ----------
    rng : numpy.random.Generator
    attrs : mapping channel -> category (not empty)
    clause_ok : bool
        Whether a relative clause ("that's pink") may be used.

    Returns
    -------
    str
    """
    noun = (
        _choose(rng, _SHAPE_WORDS[attrs["shape"]])
        if "shape" in attrs
        else _choose(rng, _NOUN_FILLERS)
    )
    adjs = []
    if "size" in attrs:
        adjs.append(_choose(rng, _SIZE_WORDS[attrs["size"]]))
    if "colour" in attrs:
        adjs.append(_choose(rng, _COLOUR_WORDS[attrs["colour"]]))
    r = rng.random()
    if adjs and clause_ok and r < 0.22:
        joined = " and ".join(adjs[::-1] if rng.random() < 0.5 else adjs)
        rel_clause = _choose(rng, ("that is", "that's"))
        phrase = f"{noun} {rel_clause} {joined}"
    else:
        if len(adjs) == 2 and rng.random() < 0.15:
            adjs = adjs[::-1]
        phrase = " ".join(adjs + [noun])
    if rng.random() < 0.08:
        phrase = "like " + phrase
    return phrase


def _dress(rng: np.random.Generator, text: str, question: bool = False) -> str:
    """Add a filler, casual punctuation and capitals to a sentence.

    Parameters
    ----------
    rng : numpy.random.Generator
    text : str
    question : bool
        Whether the sentence is a request that may end in "?".

    Returns
    -------
    str
    """
    if rng.random() < 0.45:
        filler = _choose(rng, _FILLERS)
        sep = _choose(rng, (" ", ", ", "... ", " "))
        text = f"{filler}{sep}{text}"
    if rng.random() < 0.15:
        text = text[0].upper() + text[1:]
    if question and rng.random() < 0.5:
        text += "?"
    elif rng.random() < 0.2:
        text += _choose(rng, (".", "!", " :)", "..."))
    return text


def _typo(rng: np.random.Generator, text: str) -> str:
    """Misspell some words of a text (about 3 % of them).

    Parameters
    ----------
    rng : numpy.random.Generator
    text : str

    Returns
    -------
    str
        The text with some words (three letters or more) replaced by one of their typo forms.
    """

    def sub(m: re.Match) -> str:
        w = m.group(0)
        forms = _TYPOS.get(w.lower())
        if forms and rng.random() < _TYPO_P:
            return _choose(rng, forms)
        return w

    return re.sub(r"[A-Za-z0-9']+", sub, text)


def _simple(
    rng: np.random.Generator, objs: Sequence[Mapping], t: int, unique_p: float, bare_p: float
) -> str:
    """A simple description of object ``t``.

    Parameters
    ----------
    rng : numpy.random.Generator
    objs : sequence of mapping
    t : int
    unique_p : float
        Probability of aiming to single the target out (otherwise it is only fitted).
    bare_p : float
        Probability of "this one here" with no content word.

    Returns
    -------
    str
    """
    if rng.random() < bare_p:
        return _dress(rng, _choose(rng, _BARE_FRAMES))
    attrs = _pick_attrs(rng, objs, t, unique=rng.random() < unique_p)
    frame = _choose(rng, _SIMPLE_FRAMES)
    return _dress(rng, frame.format(np=_np(rng, attrs)), question=frame.startswith("could"))


def _complex(
    rng: np.random.Generator,
    objs: Sequence[Mapping],
    t: int,
    frames: Sequence[str] = _COMPLEX_FRAMES,
) -> tuple[str, int, str] | None:
    """A relational description of object ``t`` that :func:`listen` resolves to ``t``.

    Parameters
    ----------
    rng : numpy.random.Generator
    objs : sequence of mapping
    t : int
    frames : sequence of str
        Templates with {np}, {rel} and {lm}.

    Returns
    -------
    (utterance, landmark index, relation) or None
        None when no clear relation to any landmark gives a description that works.
    """
    others = [j for j in range(len(objs)) if j != t]
    for _ in range(25):
        lm = _choose(rng, others)
        rels = [
            r for r in _RELATION_PHRASES if _relation_holds(objs, t, lm, r, 25.0, near_ratio=0.8)
        ]
        if not rels:
            continue
        rel = _choose(rng, rels)
        ta = _pick_attrs(rng, objs, t, unique=rng.random() < 0.3)
        la = _pick_attrs(rng, objs, lm, unique=True)
        frame = _choose(rng, frames)
        clause = "that" not in frame and "and it" not in frame
        text = frame.format(
            np=_np(rng, ta, clause_ok=clause),
            rel=_choose(rng, _RELATION_PHRASES[rel]),
            lm=_np(rng, la, clause_ok=False),
        )
        if _matching(objs, text) == [t]:
            return _dress(rng, text, question=frame.startswith("could")), lm, rel
    return None


# --------------------------------------------------------------------------------------------
# Writing corpora
# --------------------------------------------------------------------------------------------


def _check_args(out: object, n: object, seed: object, where: str) -> pathlib.Path:
    """Validate the common arguments of the writers.

    Parameters
    ----------
    out, n, seed : object
    where : str
        The function's name, for the message.

    Returns
    -------
    pathlib.Path
        ``out`` as a path.

    Raises
    ------
    ValueError
        When ``n`` is not an integer >= 1, ``seed`` not an integer >= 0, or ``out`` not a path
        of a folder.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{where}: n must be an integer >= 1 (the number of lines), got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{where}: seed must be an integer >= 0, got {seed!r}")
    if not isinstance(out, (str, os.PathLike)):
        raise ValueError(f"{where}: out must be a folder path, got {type(out).__name__}")
    path = pathlib.Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{where}: out {str(path)!r} exists and is not a folder")
    return path


def _noise_bank(rng: np.random.Generator) -> np.ndarray:
    """A bank of standard normal noise big enough for the largest picture.

    Parameters
    ----------
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (664, 864, 3), float32
        Unit variance, slightly correlated between neighbouring pixels.
    """
    lum = rng.standard_normal((664, 864, 1), dtype=np.float32)
    chroma = rng.standard_normal((664, 864, 3), dtype=np.float32)
    bank = 0.8 * lum + 0.45 * chroma
    # a little spatial correlation, as after demosaicing; then back to unit variance
    bank = cv2.GaussianBlur(bank, (0, 0), 0.6)
    return (bank / bank.std()).astype(np.float32)


def _clean(obj: Mapping) -> dict:
    """An object dict in the interface's form (no internal fields).

    Parameters
    ----------
    obj : mapping

    Returns
    -------
    dict
    """
    return {
        "xy": list(obj["xy"]),
        "bbox": list(obj["bbox"]),
        "colour": obj["colour"],
        "shape": obj["shape"],
        "size": obj["size"],
    }


def _check_words(text: str) -> None:
    """Guard against a template word missing from the meanings (a bug of this module).

    Parameters
    ----------
    text : str

    Raises
    ------
    RuntimeError
    """
    missing = [w for w in _tokens(text) if w not in _MEANINGS]
    if missing:
        raise RuntimeError(f"casual_hand: words {missing} are not in the meanings")


def _write_png(path: pathlib.Path, img: np.ndarray) -> None:
    """Write a PNG with OpenCV, failing loudly.

    Parameters
    ----------
    path : pathlib.Path
    img : ndarray, shape (height, width, 3), uint8

    Raises
    ------
    OSError
    """
    params = [
        cv2.IMWRITE_PNG_COMPRESSION,
        1,
        cv2.IMWRITE_PNG_STRATEGY,
        cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
    ]
    if hasattr(
        cv2, "IMWRITE_PNG_FILTER"
    ):  # one fixed filter: as small, twice as fast as trying all
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_AVG]
    if not cv2.imwrite(str(path), img, params):
        raise OSError(f"could not write {path}")


def _publish(tmp: pathlib.Path, out: pathlib.Path, names: Sequence[str]) -> None:
    """Move the finished files from the scratch folder into ``out`` (images first, JSON last).

    Parameters
    ----------
    tmp, out : pathlib.Path
    names : sequence of str
        The JSON/JSONL file names, moved last so a reader never sees them before their images.
    """
    (out / "img").mkdir(parents=True, exist_ok=True)
    for p in sorted((tmp / "img").iterdir()):
        os.replace(p, out / "img" / p.name)
    for name in names:
        os.replace(tmp / name, out / name)


def write_corpus(out, n: int = 270, seed: int = 0) -> dict[str, pathlib.Path]:
    """Write a training corpus of ``n`` pointed-at descriptions.

    Each scene (3-6 tokens) is photographed once per described object (1-3 objects a scene),
    each time with the hand pointing; every line has its own picture ``img/0001.png``...

    Parameters
    ----------
    out : str or os.PathLike
        Folder to write into (created if missing); existing files of the same names are replaced.
    n : int, default 270
        Number of corpus lines (>= 1).
    seed : int, default 0
        Seed of the numpy Generator that draws everything (>= 0).

    Returns
    -------
    dict
        ``{"corpus": out/corpus.jsonl, "truth": out/truth.json, "images": out/img}``.

    Raises
    ------
    ValueError
        On a bad ``n``, ``seed`` or ``out``.
    """
    out = _check_args(out, n, seed, "write_corpus")
    n = int(n)
    rng = np.random.default_rng([int(seed), 0xC0])
    out.mkdir(parents=True, exist_ok=True)
    width = max(4, len(str(n)))
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=".casual_hand-", dir=out))
    try:
        (tmp / "img").mkdir()
        noise = _noise_bank(rng)
        corpus_lines: list[str] = []
        truth_lines: dict[str, dict] = {}
        scenes: dict[str, list] = {}
        i = 0
        while i < n:
            scene = _render_scene(rng, int(rng.integers(3, 7)), noise)
            k = len(scene.objects)
            m = min(n - i, int(rng.integers(1, min(3, k) + 1)))
            for t in rng.choice(k, size=m, replace=False):
                t = int(t)
                i += 1
                name = f"img/{i:0{width}d}.png"
                aim, pointed = t, True
                if rng.random() < 0.10:
                    aim = _choose(rng, [j for j in range(k) if j != t])
                    pointed = False
                hand = _point_at(rng, scene, t, aim)
                objs = _visible(scene, None if hand is None else hand.mask)
                img = scene.image.copy()
                if hand is not None:
                    _draw_hand(img, hand, scene.light, scene.camera.scale)
                _write_png(tmp / name, _finish(img, rng, noise))
                kind, lm, rel = "simple", None, None
                text = None
                if rng.random() < 0.33:
                    got = _complex(rng, objs, t)
                    if got is not None:
                        text, lm, rel = got
                        kind = "complex"
                if text is None:
                    text = _simple(rng, objs, t, unique_p=0.8, bare_p=0.07)
                text = _typo(rng, text)
                _check_words(text)
                line: dict = {"image": name, "utterance": text}
                if hand is not None:
                    line["pointing"] = {
                        "origin": [
                            round(float(hand.origin[0]), 1),
                            round(float(hand.origin[1]), 1),
                        ],
                        "direction": [
                            round(float(hand.direction[0]), 4),
                            round(float(hand.direction[1]), 4),
                        ],
                    }
                corpus_lines.append(json.dumps(line))
                truth_lines[str(i)] = {
                    "kind": kind,
                    "target_xy": objs[t]["xy"],
                    "landmark_xy": None if lm is None else objs[lm]["xy"],
                    "relation": rel,
                    "pointed_at_target": bool(pointed and hand is not None),
                }
                scenes[name] = [_clean(o) for o in objs]
        truth = {
            "style": NAME,
            "meanings": _MEANINGS,
            "relations": _RELATIONS_TRUTH,
            "lines": truth_lines,
            "scenes": scenes,
        }
        with open(tmp / "corpus.jsonl", "w", encoding="utf-8") as f:
            f.write("\n".join(corpus_lines) + "\n")
        with open(tmp / "truth.json", "w", encoding="utf-8") as f:
            json.dump(truth, f)
        _publish(tmp, out, ["truth.json", "corpus.jsonl"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"corpus": out / "corpus.jsonl", "truth": out / "truth.json", "images": out / "img"}


def write_tests(out, n: int = 200, seed: int = 1) -> pathlib.Path:
    """Write ``n`` test items on new scenes (no hand in the pictures).

    Items are 40 % ``simple`` and 35 % ``complex`` (both single out their target by
    :func:`listen`) and 25 % ``command`` requests (12.5 % of all ambiguous: ``matching`` lists
    every object the words fit; 5 % relational; 7.5 % singling out), in shares rounded to whole
    items and a random order. One to three items share a picture ``img/t0001.png``...

    Parameters
    ----------
    out : str or os.PathLike
        Folder to write into (created if missing).
    n : int, default 200
        Number of test items (>= 1).
    seed : int, default 1
        Seed (>= 0); the scenes differ from :func:`write_corpus`'s for any pair of seeds'
        streams, since the two writers draw from different seed sequences.

    Returns
    -------
    pathlib.Path
        ``out/tests.jsonl``.

    Raises
    ------
    ValueError
        On a bad ``n``, ``seed`` or ``out``.
    """
    out = _check_args(out, n, seed, "write_tests")
    n = int(n)
    rng = np.random.default_rng([int(seed), 0x7E])
    out.mkdir(parents=True, exist_ok=True)
    width = max(4, len(str(n)))
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=".casual_hand-", dir=out))
    try:
        (tmp / "img").mkdir()
        noise = _noise_bank(rng)
        items: list[str] = []
        n_img = 0
        # the kinds in their shares (simple takes the rounding), in a random order
        counts = [int(round(p * n)) for p in _TEST_KIND_P]
        counts[0] = max(0, n - sum(counts[1:]))
        schedule = [_TEST_KINDS[k] for k in rng.permutation(np.repeat(np.arange(5), counts))]
        while len(items) < n:
            scene = _render_scene(rng, int(rng.integers(3, 7)), noise)
            objs = [_clean(o) for o in _visible(scene, None)]
            made = []
            for _ in range(int(rng.integers(1, 4))):
                if len(items) + len(made) >= n:
                    break
                kind = schedule[len(items) + len(made)]
                item = _test_item(rng, objs, kind)
                if item is None:  # this scene cannot; the kind waits for the next one
                    break
                made.append(item)
            if not made:
                continue
            n_img += 1
            name = f"img/t{n_img:0{width}d}.png"
            _write_png(tmp / name, _finish(scene.image.copy(), rng, noise))
            for item in made:
                item = {"image": name, **item}
                items.append(json.dumps(item))
        with open(tmp / "tests.jsonl", "w", encoding="utf-8") as f:
            f.write("\n".join(items) + "\n")
        _publish(tmp, out, ["tests.jsonl"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out / "tests.jsonl"


_TEST_KINDS = ("simple", "complex", "ambiguous", "command_rel", "command")
_TEST_KIND_P = (0.40, 0.35, 0.125, 0.05, 0.075)


def _test_item(rng: np.random.Generator, objs: list[dict], kind: str) -> dict | None:
    """One test item of a given kind on a scene, about the first target that allows it.

    Parameters
    ----------
    rng : numpy.random.Generator
    objs : list of dict
        The scene's objects in the interface's form.
    kind : str
        "simple", "complex", "ambiguous" (a command that fits several objects), "command_rel"
        (a relational command) or "command" (a command that singles out its target).

    Returns
    -------
    dict or None
        Without "image"; None when no object of this scene allows such an item.
    """
    for t in rng.permutation(len(objs)):
        item = _item_for(rng, objs, int(t), kind)
        if item is not None:
            return item
    return None


def _item_for(rng: np.random.Generator, objs: list[dict], t: int, kind: str) -> dict | None:
    """A test item of a given kind about object ``t``.

    Parameters
    ----------
    rng : numpy.random.Generator
    objs : list of dict
    t : int
    kind : str
        As in :func:`_test_item`.

    Returns
    -------
    dict or None
        None when object ``t`` allows no such item.
    """
    if kind == "simple":
        if not _unique_subsets(objs, t):
            return None
        for _ in range(10):
            text = _typo(rng, _simple(rng, objs, t, unique_p=1.0, bare_p=0.0))
            if _matching(objs, text) == [t]:
                _check_words(text)
                return {
                    "kind": "simple",
                    "utterance": text,
                    "target_xy": objs[t]["xy"],
                    "landmark_xy": None,
                    "objects": objs,
                    "matching": [t],
                }
        return None
    if kind == "complex":
        got = _complex(rng, objs, t)
        if got is None:
            return None
        text, lm, _rel = got
        text2 = _typo(rng, text)
        if _matching(objs, text2) == [t]:
            text = text2
        _check_words(text)
        return {
            "kind": "complex",
            "utterance": text,
            "target_xy": objs[t]["xy"],
            "landmark_xy": objs[lm]["xy"],
            "objects": objs,
            "matching": [t],
        }
    frames_rel = tuple(f.replace("{np}", "{np} {rel} the {lm}") for f in _COMMAND_FRAMES)
    if kind == "ambiguous":  # a category set that several objects share
        shared = [
            s for s in _subsets(objs[t]) if sum(_fits(o, s) for o in objs) >= 2 and len(s) <= 2
        ]
        if not shared:
            return None
        attrs = _choose(rng, shared)
        frame = _choose(rng, _COMMAND_FRAMES)
        text = _dress(
            rng, frame.format(np=_np(rng, attrs)), question=frame.startswith(("could", "can"))
        )
        _check_words(text)
        return {
            "kind": "command",
            "utterance": text,
            "target_xy": objs[t]["xy"],
            "landmark_xy": None,
            "objects": objs,
            "matching": _matching(objs, text),
        }
    if kind == "command_rel":
        got = _complex(rng, objs, t, frames=frames_rel)
        if got is None:
            return None
        text, lm, _rel = got
        _check_words(text)
        return {
            "kind": "command",
            "utterance": text,
            "target_xy": objs[t]["xy"],
            "landmark_xy": objs[lm]["xy"],
            "objects": objs,
            "matching": _matching(objs, text),
        }
    if not _unique_subsets(objs, t):
        return None
    attrs = _pick_attrs(rng, objs, t, unique=True)
    frame = _choose(rng, _COMMAND_FRAMES)
    text = _dress(
        rng, frame.format(np=_np(rng, attrs)), question=frame.startswith(("could", "can"))
    )
    _check_words(text)
    return {
        "kind": "command",
        "utterance": text,
        "target_xy": objs[t]["xy"],
        "landmark_xy": None,
        "objects": objs,
        "matching": _matching(objs, text),
    }
