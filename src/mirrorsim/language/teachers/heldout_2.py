"""Teacher style ``heldout_2``: a woodwork teacher at a dark walnut bench (issue 8).

Written from ``docs/teacher-styles.md`` alone, without reading the learner, the project's
teacher or the other styles; it imports nothing from mirrorsim (numpy, Pillow and the standard
library only). The module provides the interface of ``docs/teacher-styles.md``: :data:`NAME`,
:data:`DESCRIPTION`, :func:`write_corpus`, :func:`write_tests` and :func:`listen`.

The world: 4-7 painted wooden cut-outs (circle, square, bar, triangle, trapezoid, arc; seven
paints; three size classes by area) lie on a dark walnut workbench with wood grain and plank
seams, lit by a lamp from the upper left (drop shadows, shaded faces, darker rims). A wide-angle
camera looks straight down: barrel lens distortion, vignetting, sensor noise. The teacher sits
across the bench (the top edge of the picture, or its right edge) and reaches in: the sleeve,
hand and index finger are drawn inside the picture (with their shadow) and may cover part of
other pieces; the finger stops short of the piece, aimed at it with a few degrees of error, and
now and then at a wrong piece. Image coordinates are pixels, x to the right, y down.

Why this module is long (issue 11): a teacher style is self-contained on purpose: it was
written independently, from ``docs/teacher-styles.md`` alone, without reading the learner or
the other styles, and imports nothing from mirrorsim, so it repeats helpers (rendering,
grammar, listener) rather than share them; splitting it would tie it to the package.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFilter

__all__ = [
    "DESCRIPTION",
    "IMAGE_SIZE",
    "MEANINGS",
    "NAME",
    "RELATIONS",
    "listen",
    "tokens",
    "write_corpus",
    "write_tests",
]

NAME = "heldout_2"
DESCRIPTION = (
    "A woodwork teacher sits across a dark walnut workbench from the robot and names painted "
    "wooden cut-outs lying on it. The camera is a wide-angle lens looking straight down on the "
    "bench (barrel distortion, dark corners, a lamp from the upper left casting short shadows, "
    "sensor noise); the teacher's sleeve and hand reach into the picture from the far edge or "
    "the right-hand edge, the index finger stopping a little short of the piece and aimed at "
    "it within a few degrees, sometimes at the wrong piece, and the arm may hide part of other "
    "pieces. The teacher is chatty and polite (fillers, 'please', 'thank you'), uses synonyms "
    "for colours, shapes and sizes, puts attributes before the noun, in a relative clause "
    "('the bar which is big and blue') or after 'in' ('the wedge in orange'), relates pieces "
    "with single- and multi-word phrases ('to the left of', 'in front of', 'next to', 'behind'), "
    "sometimes naming the landmark first ('next to the red dot you will find ...'), and makes "
    "the odd typo."
)

WIDTH, HEIGHT = 800, 600
IMAGE_SIZE: tuple[int, int] = (WIDTH, HEIGHT)
"""(width, height) of every image this style writes, pixels."""

# --- the world -------------------------------------------------------------------------------

PALETTE: dict[str, tuple[int, int, int]] = {
    "red": (196, 38, 40),
    "orange": (232, 118, 28),
    "yellow": (232, 200, 48),
    "green": (58, 150, 64),
    "blue": (40, 86, 196),
    "purple": (122, 56, 160),
    "white": (226, 224, 214),
}
SHAPES: tuple[str, ...] = ("circle", "square", "bar", "triangle", "trapezoid", "arc")
SIZE_AREA: dict[str, float] = {"small": 1100.0, "medium": 2400.0, "large": 5000.0}
"""Area in pixels of a piece of each size class on the bench plane (before the lens)."""

# --- the words -------------------------------------------------------------------------------

COLOUR_WORDS: dict[str, tuple[str, ...]] = {
    "red": ("red", "scarlet"),
    "orange": ("orange", "tangerine"),
    "yellow": ("yellow", "lemon"),
    "green": ("green", "lime"),
    "blue": ("blue", "cobalt"),
    "purple": ("purple", "plum"),
    "white": ("white", "ivory"),
}
SHAPE_WORDS: dict[str, tuple[str, ...]] = {
    "circle": ("circle", "dot"),
    "square": ("square", "tile"),
    "bar": ("bar", "stick", "strip"),
    "triangle": ("triangle", "wedge"),
    "trapezoid": ("trapezoid", "trapezium"),
    "arc": ("arc", "crescent", "banana"),
}
SIZE_WORDS: dict[str, tuple[str, ...]] = {
    "small": ("small", "tiny", "wee"),
    "medium": ("medium", "middling"),
    "large": ("large", "big", "chunky"),
}
RELATION_PHRASES: dict[str, tuple[str, ...]] = {
    "left": ("to the left of", "left of", "on the left of"),
    "right": ("to the right of", "right of", "on the right of"),
    "above": ("behind", "above", "beyond"),
    "below": ("in front of", "below", "just in front of"),
    "near": ("next to", "near", "beside", "close to", "just next to"),
}
RELATIONS: dict[str, str] = {p: cat for cat, ps in RELATION_PHRASES.items() for p in ps}
"""Every relation phrase of the style -> its relation (left, right, above, below, near)."""
SPATIAL_WORDS: dict[str, str] = {
    "left": "left",
    "right": "right",
    "behind": "above",
    "above": "above",
    "beyond": "above",
    "front": "below",
    "below": "below",
    "next": "near",
    "near": "near",
    "beside": "near",
    "close": "near",
}
TYPOS: dict[str, str] = {
    "the": "teh",
    "this": "thsi",
    "please": "pleese",
    "yellow": "yelow",
    "purple": "pruple",
    "triangle": "tirangle",
    "square": "squre",
    "circle": "circel",
}

HEADS = ("one", "piece", "thing", "bit")
DETERMINERS = ("the", "the", "the", "that", "this")
RELATIVE_MARKERS = ("that is", "which is", "that's")
FILLERS = ("um", "er", "so", "now", "okay", "alright", "oh", "lovely")
POLITE_ENDINGS = ("please", "thank you", "if you would", "dear")
SIMPLE_FRAMES = (
    "{np}",
    "look at {np}",
    "this is {np}",
    "here is {np}",
    "that's {np}",
    "can you see {np}",
    "{np} here",
    "i'm pointing at {np}",
    "please look at {np}",
    "see {np}",
)
COMPLEX_FRAMES = (
    "{t} {rel} {l}",
    "look at {t} {rel} {l}",
    "this is {t} {rel} {l}",
    "can you see {t} {rel} {l}",
    "{t} that is {rel} {l}",
    "{t} which sits {rel} {l}",
    "{t} lying {rel} {l}",
)
INVERTED_FRAMES = (
    "{rel} {l} there is {t}",
    "{rel} {l} you will find {t}",
    "{rel} {l} sits {t}",
    "{rel} {l} is {t}",
)
COMMAND_FRAMES = (
    "please pick up {np}",
    "could you grab {np}",
    "hand me {np} please",
    "would you take {np}",
    "put your finger on {np}",
    "kindly lift {np}",
)
_TEMPLATES: tuple[str, ...] = (
    *HEADS,
    *DETERMINERS,
    "a coloured in and",  # the words _noun_phrase adds itself
    *RELATIVE_MARKERS,
    *FILLERS,
    *POLITE_ENDINGS,
    *SIMPLE_FRAMES,
    *COMPLEX_FRAMES,
    *INVERTED_FRAMES,
    *COMMAND_FRAMES,
    *RELATIONS,
)

_TOKEN = re.compile(r"[a-z0-9']+")


def tokens(utterance: str) -> list[str]:
    """The words of ``utterance``: lower case, split on anything not a letter, digit or '."""
    return _TOKEN.findall(utterance.lower())


def _meanings() -> dict[str, dict[str, str | None]]:
    content: dict[str, tuple[str, str]] = {}
    for channel, table in (("colour", COLOUR_WORDS), ("shape", SHAPE_WORDS), ("size", SIZE_WORDS)):
        for category, words in table.items():
            for word in words:
                content[word] = (channel, category)
    for word, category in SPATIAL_WORDS.items():
        content[word] = ("spatial", category)
    out: dict[str, dict[str, str | None]] = {}
    for template in _TEMPLATES:
        for word in tokens(template.replace("{", " ").replace("}", " ")):
            if word not in content and word not in ("np", "t", "l", "rel"):
                out[word] = {"channel": None, "category": None}
    for typo in TYPOS.values():
        out[typo] = {"channel": None, "category": None}
    for word, (channel, category) in content.items():
        out[word] = {"channel": channel, "category": category}
    return dict(sorted(out.items()))


MEANINGS: dict[str, dict[str, str | None]] = _meanings()
"""Every word the style can produce -> ``{"channel": ..., "category": ...}`` (truth.json)."""
_CONTENT: dict[str, tuple[str, str]] = {
    w: (m["channel"], m["category"])  # type: ignore[misc]
    for w, m in MEANINGS.items()
    if m["channel"] is not None
}

# --- the listener ----------------------------------------------------------------------------

LISTENER_DEG = 45.0
"""A directional relation holds for the listener within this angle of its axis."""
TEACHER_DEG = 30.0
"""The teacher uses a directional relation only within this angle of its axis."""
_AXES = {"left": (-1.0, 0.0), "right": (1.0, 0.0), "above": (0.0, -1.0), "below": (0.0, 1.0)}
_BREAKS = ("is", "sits", "lies", "find", "there's")


def _attributes(words: Iterable[str]) -> dict[str, set[str]]:
    found: dict[str, set[str]] = {}
    for word in words:
        meaning = _CONTENT.get(word)
        if meaning is not None and meaning[0] != "spatial":
            found.setdefault(meaning[0], set()).add(meaning[1])
    return found


def _inverted_break(words: Sequence[str]) -> int | None:
    """Where a landmark-first phrase ends ("... the red bar | is the dot"), or None."""
    seen = False
    for i, word in enumerate(words):
        if word in _BREAKS and seen and (i == 0 or words[i - 1] not in ("that", "which")):
            return i
        seen = seen or (word in _CONTENT)
    return None


def _parse(
    utterance: str,
) -> tuple[dict[str, set[str]], str | None, dict[str, set[str]]]:
    """(target attributes, relation or None, landmark attributes) of ``utterance``."""
    words = tokens(utterance)
    at = next((i for i, w in enumerate(words) if _CONTENT.get(w, ("",))[0] == "spatial"), None)
    if at is None:
        return _attributes(words), None, {}
    relation = _CONTENT[words[at]][1]
    before, after = words[:at], words[at + 1 :]
    target = _attributes(before)
    if not target:
        cut = _inverted_break(after)
        if cut is not None and _attributes(after[cut + 1 :]):
            return _attributes(after[cut + 1 :]), relation, _attributes(after[:cut])
    return target, relation, _attributes(after)


def _fits(obj: dict[str, Any], wanted: dict[str, set[str]]) -> bool:
    return all(len(cats) == 1 and obj.get(ch) in cats for ch, cats in wanted.items())


def _xy(objects: Sequence[dict[str, Any]]) -> np.ndarray:
    try:
        xy = np.array([[float(v) for v in o["xy"]] for o in objects], dtype=float)
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"objects: every object needs a numeric 'xy' [x, y] ({err})") from err
    if xy.shape != (len(objects), 2):
        raise ValueError(f"objects: 'xy' must be [x, y] pairs, got shape {xy.shape}")
    return xy


def _nearest(xy: np.ndarray, i: int) -> int:
    d = np.hypot(*(xy - xy[i]).T)
    d[i] = np.inf
    return int(np.argmin(d))


def _holds(relation: str, xy: np.ndarray, t: int, lm: int, deg: float) -> bool:
    """Whether object ``t`` stands in ``relation`` to landmark ``lm`` (image plane)."""
    if t == lm:
        return False
    if relation == "near":
        return _nearest(xy, t) == lm or _nearest(xy, lm) == t
    v = xy[t] - xy[lm]
    norm = float(np.hypot(*v))
    if norm == 0.0:
        return False
    cos = float(np.dot(v, _AXES[relation])) / norm
    return cos >= math.cos(math.radians(deg))


def listen(objects: list[dict], utterance: str) -> int | None:
    """The index into ``objects`` of the one object ``utterance`` singles out, or None.

    Parameters
    ----------
    objects : list of dict
        The scene, each with ``"colour"``, ``"shape"``, ``"size"`` (this style's category
        names) and ``"xy"`` (pixels, x right, y down; needed only for a relation).
    utterance : str
        Words of this style in any reasonable order ("the red circle", "big green one to the
        right of the yellow triangle", "next to the red bar you will find the dot"); words the
        style does not know are skipped.

    Returns
    -------
    int or None
        The object that fits every stated attribute (and, with a relation, stands in it to a
        landmark fitting the landmark's attributes), or None when none or several do, or when
        the utterance states no attribute and no relation.
    """
    if not objects:
        return None
    target, relation, landmark = _parse(utterance)
    if relation is None:
        if not target:
            return None
        fit = [i for i, o in enumerate(objects) if _fits(o, target)]
        return fit[0] if len(fit) == 1 else None
    return _unique_related(objects, _xy(objects), target, relation, landmark, LISTENER_DEG)


def _unique_related(
    objects: Sequence[dict[str, Any]],
    xy: np.ndarray,
    target: dict[str, set[str]],
    relation: str,
    landmark: dict[str, set[str]],
    deg: float,
) -> int | None:
    marks = [j for j, o in enumerate(objects) if _fits(o, landmark)]
    fit = [
        i
        for i, o in enumerate(objects)
        if _fits(o, target) and any(_holds(relation, xy, i, j, deg) for j in marks)
    ]
    return fit[0] if len(fit) == 1 else None


# --- scenes ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Piece:
    colour: str
    shape: str
    size: str
    polygon: np.ndarray  # (k, 2) on the bench plane, pixels
    centre: np.ndarray  # (2,)
    radius: float


def _outline(shape: str) -> np.ndarray:
    """Unit outline of ``shape`` centred at 0, (k, 2)."""
    if shape == "circle":
        a = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        return np.stack([np.cos(a), np.sin(a)], 1)
    if shape == "square":
        return np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    if shape == "bar":
        return np.array([[-1, -0.3], [1, -0.3], [1, 0.3], [-1, 0.3]], float)
    if shape == "triangle":
        a = np.radians([-90, 30, 150])
        return np.stack([np.cos(a), np.sin(a)], 1)
    if shape == "trapezoid":
        return np.array([[-1, 0.55], [1, 0.55], [0.5, -0.55], [-0.5, -0.55]], float)
    if shape == "arc":  # a thick bent band with rounded ends
        a = np.radians(np.linspace(-60, 60, 25))
        cap = np.radians(np.linspace(0, 180, 9))
        outer = np.stack([1.19 * np.sin(a), -1.19 * np.cos(a)], 1)
        inner = np.stack([0.81 * np.sin(a), -0.81 * np.cos(a)], 1)[::-1]
        ends = []
        for ang, sign in ((a[-1], 1.0), (a[0], -1.0)):
            mid = np.array([np.sin(ang), -np.cos(ang)])
            radial, along = mid, np.array([np.cos(ang), np.sin(ang)]) * sign
            turn = cap[1:-1] if sign > 0 else cap[-2:0:-1]  # outer -> inner, then inner -> outer
            ends.append([mid + 0.19 * (np.cos(c) * radial + np.sin(c) * along) for c in turn])
        return np.vstack([outer, ends[0], inner, ends[1]]) + [0.0, 1.0]
    raise ValueError(f"unknown shape {shape!r}")


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _scene(rng: np.random.Generator) -> list[_Piece]:
    """4-7 non-overlapping pieces; colours and shapes drawn from a few per scene (repeats)."""
    n = int(rng.integers(4, 8))
    colours = rng.choice(list(PALETTE), size=int(rng.integers(3, 6)), replace=False)
    shapes = rng.choice(SHAPES, size=int(rng.integers(3, 6)), replace=False)
    pieces: list[_Piece] = []
    for _ in range(400):
        if len(pieces) == n:
            break
        shape = str(rng.choice(shapes))
        size = str(rng.choice(list(SIZE_AREA)))
        unit = _outline(shape)
        unit = unit * math.sqrt(SIZE_AREA[size] * rng.uniform(0.9, 1.1) / _area(unit))
        ang = rng.uniform(0, 2 * np.pi)
        rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        unit = unit @ rot.T
        radius = float(np.max(np.hypot(*unit.T)))
        low, high = (70 + radius, 60 + radius), (WIDTH - 70 - radius, HEIGHT - 55 - radius)
        centre = rng.uniform(low, high)
        if all(np.hypot(*(centre - p.centre)) > radius + p.radius + 16 for p in pieces):
            pieces.append(
                _Piece(str(rng.choice(colours)), shape, size, unit + centre, centre, radius)
            )
    return pieces


# --- rendering -------------------------------------------------------------------------------


def _smooth_field(rng: np.random.Generator, cells: tuple[int, int]) -> np.ndarray:
    """A smooth random field in about [-1, 1], (HEIGHT, WIDTH)."""
    small = rng.normal(size=cells).astype(np.float32)
    img = Image.fromarray(small, mode="F").resize((WIDTH, HEIGHT), Image.Resampling.BICUBIC)
    return np.asarray(img, dtype=np.float32) / 1.5


_GRID = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
_GRID.flags.writeable = False
_R2 = ((_GRID[1] - WIDTH / 2) ** 2 + (_GRID[0] - HEIGHT / 2) ** 2) / (
    (WIDTH / 2) ** 2 + (HEIGHT / 2) ** 2
)
_VIGNETTE = (1 - 0.38 * _R2**1.3).astype(np.float32)[..., None]
_VIGNETTE.flags.writeable = False


def _bench(rng: np.random.Generator) -> np.ndarray:
    """The walnut bench plane under the lamp, float RGB (HEIGHT, WIDTH, 3) in 0-255."""
    ys, xs = _GRID
    low = _smooth_field(rng, (6, 8))
    period = rng.uniform(7.0, 12.0)
    wave = 10 * np.sin(xs / rng.uniform(60, 140) + rng.uniform(0, 6.3)) + 30 * low
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (ys + wave) / period)
    seam_every = rng.uniform(120, 180)
    seam = (np.mod(ys + rng.uniform(0, seam_every), seam_every) < 2.0).astype(np.float32)
    tex = 1.0 + 0.12 * (grain**3 - 0.25) + 0.10 * low - 0.35 * seam
    base = np.array([74, 51, 37], np.float32) * rng.uniform(0.8, 1.2)
    lamp = np.array([rng.uniform(-100, 250), rng.uniform(-150, 100)], np.float32)
    lit = 1.15 - 0.45 * np.hypot(xs - lamp[0], ys - lamp[1]) / math.hypot(WIDTH, HEIGHT)
    return (tex * lit)[..., None] * base


def _paint_pieces(canvas: np.ndarray, pieces: Sequence[_Piece], rng: np.random.Generator) -> None:
    """Drop shadows, then each piece with shaded face and darker rim, in place."""
    off = rng.uniform([4, 5], [8, 10])
    shadow = Image.new("L", (WIDTH, HEIGHT), 0)
    draw = ImageDraw.Draw(shadow)
    for p in pieces:
        draw.polygon([tuple(v) for v in (p.polygon + off)], fill=255)
    s = np.asarray(shadow.filter(ImageFilter.GaussianBlur(4)), np.float32) / 255
    canvas *= (1 - 0.55 * s)[..., None]
    towards_light = np.array([-0.6, -0.8])
    for p in pieces:
        x0, y0 = np.floor(p.polygon.min(0)).astype(int) - 3
        x1, y1 = np.ceil(p.polygon.max(0)).astype(int) + 3
        mask = Image.new("L", (x1 - x0, y1 - y0), 0)
        ImageDraw.Draw(mask).polygon([tuple(v) for v in (p.polygon - [x0, y0])], fill=255)
        m = np.asarray(mask.filter(ImageFilter.GaussianBlur(0.7)), np.float32) / 255
        inner = np.asarray(mask.filter(ImageFilter.MinFilter(5)), np.float32) / 255
        rim = np.clip(m - inner, 0, 1)
        ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        along = ((xs - p.centre[0]) * towards_light[0] + (ys - p.centre[1]) * towards_light[1]) / (
            p.radius
        )
        shade = (1.0 + 0.16 * along) * (1 - 0.3 * rim)
        paint = np.array(PALETTE[p.colour], np.float32) * rng.uniform(0.9, 1.08)
        face = shade[..., None] * paint
        region = canvas[y0:y1, x0:x1]
        region[...] = region * (1 - m[..., None]) + face * m[..., None]


def _labels(pieces: Sequence[_Piece]) -> Image.Image:
    img = Image.new("L", (WIDTH, HEIGHT), 0)
    draw = ImageDraw.Draw(img)
    for i, p in enumerate(pieces):
        draw.polygon([tuple(v) for v in p.polygon], fill=i + 1)
    return img


def _lens_mesh(
    k: float, cells: tuple[int, int] = (16, 12)
) -> list[tuple[tuple[int, ...], tuple[float, ...]]]:
    """Barrel distortion as a PIL mesh: output boxes and where on the bench plane they look.

    An output pixel at ``p`` shows the plane at ``c + (p - c) (1 + k r^2) / (1 + k)``, ``r`` its
    distance from the centre ``c`` over the half diagonal: the corners stay corners and the
    centre is magnified by ``1 + k``.
    """
    cx, cy = WIDTH / 2, HEIGHT / 2

    def source(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - cx, y - cy
        f = (1 + k * (dx * dx + dy * dy) / (cx * cx + cy * cy)) / (1 + k)
        return cx + dx * f, cy + dy * f

    xs = np.linspace(0, WIDTH, cells[0] + 1).round().astype(int)
    ys = np.linspace(0, HEIGHT, cells[1] + 1).round().astype(int)
    mesh = []
    for y0, y1 in zip(ys[:-1], ys[1:], strict=True):
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            quad = (*source(x0, y0), *source(x0, y1), *source(x1, y1), *source(x1, y0))
            mesh.append(((int(x0), int(y0), int(x1), int(y1)), quad))
    return mesh


def _warp(image: Image.Image, mesh: list, resample: Image.Resampling) -> Image.Image:
    return image.transform((WIDTH, HEIGHT), Image.Transform.MESH, mesh, resample=resample)


@dataclass
class _Photo:
    image: np.ndarray  # float RGB (HEIGHT, WIDTH, 3), 0-255, before the camera's noise
    labels: np.ndarray  # (HEIGHT, WIDTH) uint8: 0 bench, i + 1 piece i
    objects: list[dict[str, Any]]  # truth objects, image coordinates


def _photograph(pieces: Sequence[_Piece], rng: np.random.Generator) -> _Photo:
    canvas = _bench(rng)
    _paint_pieces(canvas, pieces, rng)
    mesh = _lens_mesh(float(rng.uniform(0.04, 0.10)))
    plane = Image.fromarray(np.clip(np.rint(canvas), 0, 255).astype(np.uint8), mode="RGB")
    image = np.asarray(_warp(plane, mesh, Image.Resampling.BILINEAR), np.float32).copy()
    labels = np.asarray(_warp(_labels(pieces), mesh, Image.Resampling.NEAREST))
    objects = []
    for i, p in enumerate(pieces):
        ys, xs = np.nonzero(labels == i + 1)
        objects.append(
            {
                "xy": [round(float(xs.mean()), 1), round(float(ys.mean()), 1)],
                "bbox": [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1],
                "colour": p.colour,
                "shape": p.shape,
                "size": p.size,
            }
        )
    return _Photo(image, labels, objects)


def _develop(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Vignetting and sensor noise; uint8 (HEIGHT, WIDTH, 3)."""
    out = image * _VIGNETTE
    out += rng.standard_normal(out.shape, dtype=np.float32) * np.float32(rng.uniform(2.0, 4.5))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / float(np.hypot(*v))


def _rotate(v: np.ndarray, deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array(
        [v[0] * math.cos(a) - v[1] * math.sin(a), v[0] * math.sin(a) + v[1] * math.cos(a)]
    )


def _arm_masks(
    entry: np.ndarray, tip: np.ndarray, d: np.ndarray
) -> tuple[Image.Image, Image.Image]:
    """(sleeve, skin) masks of an arm from ``entry`` whose index finger ends at ``tip``."""
    n = np.array([-d[1], d[0]])
    wrist = tip - d * 92
    palm = tip - d * 66
    sleeve = Image.new("L", (WIDTH, HEIGHT), 0)
    quad = [entry + n * 40, entry - n * 40, wrist - n * 31, wrist + n * 31]
    ImageDraw.Draw(sleeve).polygon([tuple(v) for v in quad], fill=255)
    skin = Image.new("L", (WIDTH, HEIGHT), 0)
    draw = ImageDraw.Draw(skin)
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    hand = palm + np.outer(np.cos(a) * 34, d) + np.outer(np.sin(a) * 27, n)
    draw.polygon([tuple(v) for v in hand], fill=255)
    thumb = (
        palm
        - d * 4
        + n * 24
        + np.outer(np.cos(a) * 17, _rotate(d, 35))
        + np.outer(np.sin(a) * 8, _rotate(n, 35))
    )
    draw.polygon([tuple(v) for v in thumb], fill=255)
    base = tip - d * 50
    draw.line([tuple(base), tuple(tip - d * 6)], fill=255, width=15)
    draw.ellipse([tip[0] - 7 - d[0] * 6, tip[1] - 7 - d[1] * 6, tip[0] + 7 - d[0] * 6,
                  tip[1] + 7 - d[1] * 6], fill=255)  # fmt: skip
    return sleeve, skin


def _reach(
    photo: _Photo, pointed: int, target: int, rng: np.random.Generator
) -> dict[str, list[float]] | None:
    """Draw the teacher's arm pointing at object ``pointed``; the pointing record, or None."""
    centre = np.array(photo.objects[pointed]["xy"])
    x0, y0, x1, y1 = photo.objects[pointed]["bbox"]
    reach = 0.5 * math.hypot(x1 - x0, y1 - y0)
    areas = np.bincount(photo.labels.ravel(), minlength=len(photo.objects) + 1)[1:]
    for _ in range(40):
        if rng.random() < 0.7:
            entry = np.array([np.clip(centre[0] + rng.uniform(-260, 260), 40, WIDTH - 40), -40.0])
        else:
            entry = np.array([WIDTH + 40.0, np.clip(centre[1] + rng.uniform(-220, 220), 40, 560)])
        tip = centre - _unit(centre - entry) * (reach + rng.uniform(25, 110))
        if not (12 < tip[0] < WIDTH - 12 and 12 < tip[1] < HEIGHT - 12):
            continue
        if np.hypot(*(tip - entry)) < 150:
            continue
        noise = float(np.clip(rng.normal(0, 5.0), -10, 10))
        d = _rotate(_unit(centre - tip), noise)
        sleeve, skin = _arm_masks(entry, tip, d)
        arm = np.maximum(np.asarray(sleeve), np.asarray(skin)) > 127
        covered = np.bincount(photo.labels[arm], minlength=len(photo.objects) + 1)[1:] / areas
        if covered[pointed] > 0.02 or covered[target] > 0.02 or covered.max() > 0.4:
            continue
        _paint_arm(photo.image, sleeve, skin, d, rng)
        origin = tip - d * 4
        return {
            "origin": [round(float(origin[0]), 1), round(float(origin[1]), 1)],
            "direction": [round(float(d[0]), 4), round(float(d[1]), 4)],
        }
    return None


def _paint_arm(
    image: np.ndarray,
    sleeve: Image.Image,
    skin: Image.Image,
    d: np.ndarray,
    rng: np.random.Generator,
) -> None:
    both = Image.fromarray(np.maximum(np.asarray(sleeve), np.asarray(skin)))
    off = (int(round(16 + 6 * d[0])), int(round(20 + 6 * d[1])))
    shadow = Image.new("L", (WIDTH, HEIGHT), 0)
    shadow.paste(both, off)
    box = shadow.getbbox()
    if box is not None:  # the shadow, blurred, inside its bounding box (with a margin)
        x0, y0 = max(box[0] - 20, 0), max(box[1] - 20, 0)
        x1, y1 = min(box[2] + 20, WIDTH), min(box[3] + 20, HEIGHT)
        crop = shadow.crop((x0, y0, x1, y1)).filter(ImageFilter.GaussianBlur(9))
        s = np.asarray(crop, np.float32)[..., None] / 255
        image[y0:y1, x0:x1] *= 1 - 0.45 * s
    box = both.getbbox()
    if box is None:
        return
    x0, y0 = max(box[0] - 2, 0), max(box[1] - 2, 0)
    x1, y1 = min(box[2] + 2, WIDTH), min(box[3] + 2, HEIGHT)
    ys, xs = _GRID[0][y0:y1, x0:x1], _GRID[1][y0:y1, x0:x1]
    light = 1.0 + 0.1 * _smooth_field(rng, (5, 6))[y0:y1, x0:x1]
    knit = 1.0 + 0.06 * np.sin((xs * d[0] + ys * d[1]) / 2.2)
    wool = np.array([128, 132, 142], np.float32) * rng.uniform(0.8, 1.15)
    flesh = np.array([222, 176, 146], np.float32) * rng.uniform(0.85, 1.1)
    region = image[y0:y1, x0:x1]
    for mask, colour, texture in ((sleeve, wool, knit), (skin, flesh, 1.0)):
        blurred = mask.crop((x0, y0, x1, y1)).filter(ImageFilter.GaussianBlur(0.8))
        m = np.asarray(blurred, np.float32)[..., None] / 255
        region[...] = region * (1 - m) + (colour * (light * texture)[..., None]) * m


def _save(image: np.ndarray, path: pathlib.Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image, mode="RGB").save(path, format="PNG", compress_level=1)


# --- phrasing --------------------------------------------------------------------------------


def _pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    return str(options[int(rng.integers(len(options)))])


def _noun_phrase(
    rng: np.random.Generator,
    obj: dict[str, Any],
    said: Sequence[str],
    plain: bool = False,
    det: str | None = None,
) -> str:
    """A phrase naming ``obj`` by the channels in ``said`` (any of colour, shape, size)."""
    det = det or _pick(rng, DETERMINERS)
    colour = _pick(rng, COLOUR_WORDS[obj["colour"]]) if "colour" in said else None
    size = _pick(rng, SIZE_WORDS[obj["size"]]) if "size" in said else None
    head = _pick(rng, SHAPE_WORDS[obj["shape"]]) if "shape" in said else _pick(rng, HEADS)
    if det == "a" and head == "one":
        head = "piece"
    form = "pre" if plain else _pick(rng, ("pre", "pre", "pre", "rel", "in"))
    if form == "rel" and (colour or size):
        adjectives = [a for a in (size, colour) if a]
        if len(adjectives) == 2 and rng.random() < 0.4:
            adjectives.reverse()
        return f"{det} {head} {_pick(rng, RELATIVE_MARKERS)} {' and '.join(adjectives)}"
    if form == "in" and colour:
        return " ".join(w for w in (det, size, head, "in", colour) if w)
    if colour and rng.random() < 0.1:
        colour = f"{colour} coloured"
    return " ".join(w for w in (det, size, colour, head) if w)


def _decorate(rng: np.random.Generator, text: str) -> str:
    if rng.random() < 0.3:
        text = f"{_pick(rng, FILLERS)}, {text}"
    if rng.random() < 0.2 and not text.startswith("please") and "please" not in text:
        text = f"{text}, {_pick(rng, POLITE_ENDINGS)}"
    return text


def _typo(rng: np.random.Generator, text: str) -> str:
    words = text.split(" ")
    spots = [i for i, w in enumerate(words) if w.strip(",") in TYPOS]
    if not spots:
        return text
    i = spots[int(rng.integers(len(spots)))]
    words[i] = words[i].replace(words[i].strip(","), TYPOS[words[i].strip(",")])
    return " ".join(words)


_CHANNELS = ("colour", "shape", "size")


def _subsets(rng: np.random.Generator, sizes: Sequence[int]) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for k in sizes:
        group = list(combinations(_CHANNELS, k))
        out.extend(group[i] for i in rng.permutation(len(group)))
    return out


def _wanted(obj: dict[str, Any], said: Sequence[str]) -> dict[str, set[str]]:
    return {ch: {obj[ch]} for ch in said}


@dataclass(frozen=True)
class _Description:
    kind: str
    target: int
    landmark: int | None
    relation: str | None
    utterance: str


def _simple(rng: np.random.Generator, objects: list[dict], t: int) -> _Description | None:
    first = int(rng.choice([1, 2, 3], p=[0.45, 0.4, 0.15]))
    order = [k for k in (first, 1, 2, 3) if k >= first]
    for said in _subsets(rng, list(dict.fromkeys(order))):
        if sum(_fits(o, _wanted(objects[t], said)) for o in objects) != 1:
            continue
        for _ in range(4):
            frame = _pick(rng, SIMPLE_FRAMES)
            det = "a" if frame.endswith(("is {np}", "that's {np}")) and rng.random() < 0.3 else None
            text = frame.format(np=_noun_phrase(rng, objects[t], said, det=det))
            text = _decorate(rng, text)
            if listen(objects, text) == t:
                return _Description("simple", t, None, None, text)
    return None


def _clear_relations(xy: np.ndarray, t: int) -> list[tuple[int, str]]:
    """(landmark, relation) pairs the teacher would use for target ``t``: clear ones only."""
    out = []
    d = np.hypot(*(xy - xy[t]).T)
    d[t] = np.inf
    order = np.argsort(d)
    if len(order) > 2 and d[order[1]] >= 1.3 * d[order[0]]:
        out.append((int(order[0]), "near"))
    for j in order[:-1]:
        for relation in ("left", "right", "above", "below"):
            if _holds(relation, xy, t, int(j), TEACHER_DEG):
                out.append((int(j), relation))
    return out


def _complex(rng: np.random.Generator, objects: list[dict], t: int) -> _Description | None:
    xy = _xy(objects)
    pairs = _clear_relations(xy, t)
    if not pairs:
        return None
    weights = np.array([1.0 / (1.0 + np.hypot(*(xy[t] - xy[j])) / 100) for j, _ in pairs])
    for p in rng.choice(len(pairs), size=len(pairs), replace=False, p=weights / weights.sum()):
        lm, relation = pairs[int(p)]
        need_relation = rng.random() < 0.6
        t_sets = _subsets(rng, (1, 2) if rng.random() < 0.9 else (0, 1, 2))
        for t_said in t_sets:
            alone = sum(_fits(o, _wanted(objects[t], t_said)) for o in objects)
            if need_relation and alone == 1:
                continue
            for l_said in _subsets(rng, (1, 2)):
                ok = _unique_related(
                    objects,
                    xy,
                    _wanted(objects[t], t_said),
                    relation,
                    _wanted(objects[lm], l_said),
                    LISTENER_DEG,
                )
                if ok != t:
                    continue
                for _ in range(4):
                    text = _phrase_complex(rng, objects, t, t_said, lm, l_said, relation)
                    if listen(objects, text) == t:
                        return _Description("complex", t, lm, relation, text)
    return None


def _phrase_complex(
    rng: np.random.Generator,
    objects: list[dict],
    t: int,
    t_said: Sequence[str],
    lm: int,
    l_said: Sequence[str],
    relation: str,
) -> str:
    rel = _pick(rng, RELATION_PHRASES[relation])
    if t_said and rng.random() < 0.25:
        frame = _pick(rng, INVERTED_FRAMES)
        landmark = _noun_phrase(rng, objects[lm], l_said, plain=True)
        target = _noun_phrase(rng, objects[t], t_said)
    else:
        frame = _pick(rng, COMPLEX_FRAMES)
        clause = "that is" in frame or "which sits" in frame
        target = _noun_phrase(rng, objects[t], t_said, plain=clause)
        landmark = _noun_phrase(rng, objects[lm], l_said)
    return _decorate(rng, frame.format(t=target, rel=rel, l=landmark))


def _describe(rng: np.random.Generator, objects: list[dict], kind: str) -> _Description | None:
    """A description of one object of the scene, of ``kind`` where the scene allows it."""
    for t in rng.permutation(len(objects)):
        found = (_complex if kind == "complex" else _simple)(rng, objects, int(t))
        if found is not None:
            return found
    return None


def _command(rng: np.random.Generator, objects: list[dict]) -> tuple[str, int, list[int]]:
    """A request naming one attribute of a target (or size and shape); (text, target, fits)."""
    t = int(rng.integers(len(objects)))
    options: list[tuple[str, ...]] = [("colour",), ("shape",), ("size", "shape")]
    counts = [sum(_fits(o, _wanted(objects[t], s)) for o in objects) for s in options]
    if rng.random() < 0.7:
        said = options[int(np.argmax(counts))]
    else:
        said = options[int(rng.integers(len(options)))]
    np_ = _noun_phrase(rng, objects[t], said, det=_pick(rng, ("the", "a")))
    text = _pick(rng, COMMAND_FRAMES).format(np=np_)
    fits = [i for i, o in enumerate(objects) if _fits(o, _wanted(objects[t], said))]
    return text, t, fits


# --- files -----------------------------------------------------------------------------------


def _check_count(n: int, name: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name}: n must be a positive integer, got {n!r}")
    return int(n)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), stream]))


def write_corpus(out, n: int = 270, seed: int = 0) -> dict[str, pathlib.Path]:
    """Write a training corpus of ``n`` utterances under the folder ``out``.

    Each line is a new photograph of the bench (``img/0001.png`` ..., RGB, :data:`IMAGE_SIZE`)
    with the teacher's arm pointing (a few lines have no gesture), and one description:
    about 60 % simple, 40 % complex.

    Parameters
    ----------
    out : str or path-like
        Folder to write ``corpus.jsonl``, ``truth.json`` and ``img/`` into (created).
    n : int
        Number of utterances (lines, images).
    seed : int
        Seed of the whole corpus: the same seed writes the same files.

    Returns
    -------
    dict
        ``{"corpus": corpus.jsonl, "truth": truth.json, "images": img/}`` paths.
    """
    n = _check_count(n, "write_corpus")
    rng = _rng(seed, 0)
    out = pathlib.Path(out)
    (out / "img").mkdir(parents=True, exist_ok=True)
    lines: list[dict[str, Any]] = []
    truth_lines: dict[str, dict[str, Any]] = {}
    scenes: dict[str, list[dict[str, Any]]] = {}
    while len(lines) < n:
        photo = _photograph(_scene(rng), rng)
        kind = "complex" if rng.random() < 0.4 else "simple"
        found = _describe(rng, photo.objects, kind) or _describe(rng, photo.objects, "simple")
        if found is None:  # every piece has a twin: no description singles one out
            continue
        number = len(lines) + 1
        image = f"img/{number:04d}.png"
        record: dict[str, Any] = {"image": image}
        text = found.utterance
        record["utterance"] = _typo(rng, text) if rng.random() < 0.06 else text
        pointed = found.target
        roll = rng.random()
        pointing = None
        if roll >= 0.05:  # 5 % of the lines: no gesture
            if roll < 0.11 and len(photo.objects) > 1:  # 6 %: the finger aims at a wrong piece
                others = [i for i in range(len(photo.objects)) if i != found.target]
                pointed = others[int(rng.integers(len(others)))]
            pointing = _reach(photo, pointed, found.target, rng)
        if pointing is not None:
            record["pointing"] = pointing
        _save(_develop(photo.image, rng), out / image)
        lines.append(record)
        truth_lines[str(number)] = {
            "kind": found.kind,
            "target_xy": photo.objects[found.target]["xy"],
            "landmark_xy": None if found.landmark is None else photo.objects[found.landmark]["xy"],
            "relation": found.relation,
            "pointed_at_target": pointing is not None and pointed == found.target,
        }
        scenes[image] = photo.objects
    corpus = out / "corpus.jsonl"
    corpus.write_text("".join(json.dumps(r) + "\n" for r in lines), encoding="utf-8")
    truth = out / "truth.json"
    payload = {
        "style": NAME,
        "meanings": MEANINGS,
        "relations": RELATIONS,
        "lines": truth_lines,
        "scenes": scenes,
    }
    truth.write_text(json.dumps(payload, indent=1), encoding="utf-8")
    return {"corpus": corpus, "truth": truth, "images": out / "img"}


def write_tests(out, n: int = 200, seed: int = 1) -> pathlib.Path:
    """Write ``n`` test items on new scenes under ``out``; returns the ``tests.jsonl`` path.

    Each item has its own photograph (``img/t0001.png`` ..., no arm in the picture): about
    40 % simple and 40 % complex descriptions that single out their target, and 20 % commands
    ("could you grab the wedge") that may fit several pieces (``matching``).

    Parameters
    ----------
    out : str or path-like
        Folder to write ``tests.jsonl`` and ``img/`` into (created).
    n : int
        Number of test items.
    seed : int
        Seed of the test scenes (a stream apart from the corpus's for the same number).

    Returns
    -------
    pathlib.Path
        The ``tests.jsonl`` written.
    """
    n = _check_count(n, "write_tests")
    rng = _rng(seed, 1)
    out = pathlib.Path(out)
    (out / "img").mkdir(parents=True, exist_ok=True)
    items: list[dict[str, Any]] = []
    while len(items) < n:
        photo = _photograph(_scene(rng), rng)
        kind = str(rng.choice(["simple", "complex", "command"], p=[0.4, 0.4, 0.2]))
        if kind == "command":
            text, t, matching = _command(rng, photo.objects)
            lm = None
        else:
            found = _describe(rng, photo.objects, kind)
            if found is None:
                continue
            text, t, lm, matching = found.utterance, found.target, found.landmark, [found.target]
        image = f"img/t{len(items) + 1:04d}.png"
        _save(_develop(photo.image, rng), out / image)
        items.append(
            {
                "image": image,
                "kind": kind,
                "utterance": text,
                "target_xy": photo.objects[t]["xy"],
                "landmark_xy": None if lm is None else photo.objects[lm]["xy"],
                "objects": photo.objects,
                "matching": matching,
            }
        )
    path = out / "tests.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in items), encoding="utf-8")
    return path
