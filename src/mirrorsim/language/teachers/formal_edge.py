"""A careful, formal teacher, photographed from straight above.

The camera looks straight down on a light wooden table (wood grain in planks, a little lighter
in the middle and darker in the corners from lens vignetting, a slight optical blur and Gaussian
sensor noise) at 640x480 pixels. On the table lie three to six flat cut-out objects, each one of
six colours (red, green, blue, yellow, orange, purple), five shapes (circle, square, triangle,
rectangle, ellipse) and two size classes (big and small, about 2.9 times apart in area), placed
without touching, shaded by a light that falls from one side and casting a soft drop shadow. The
teacher describes one to four objects of each picture, pointing at each: the arm enters the view
at the bottom edge, so the ray starts on the bottom edge (anywhere along it) and aims at the
object with 2-6 degrees of Gaussian angular noise; one time in twenty it aims at a wrong object.
The phrasing is formal and grammatical, in lower case or sentence case: relative clauses ("this
is the object that is red", "the one which is big"), "there is a ...", "here we have ...",
conjunctions ("big and green"), the determiners a, an, the and this, synonyms ("large" for big,
"little" for small, "oval" for ellipse, "oblong" for rectangle, "violet" for purple), and in
about 40 % of the lines a relation to a landmark ("to the left of", "on the right of", "above",
"below", "in front of" meaning lower in the picture, "behind" meaning higher, "next to" for the
nearest object), the landmark named by one or two of its attributes. Most simple descriptions
single their object out; about one in six names only one true attribute that may fit others.

This module imports nothing from mirrorsim; it is an independent teacher style (issue 8) with its
own world, renderer, grammar and listener.

Why this module is long (issue 11): a teacher style is self-contained on purpose: it was
written independently, from ``docs/teacher-styles.md`` alone, without reading the learner or
the other styles, and imports nothing from mirrorsim, so it repeats helpers (rendering,
grammar, listener) rather than share them; splitting it would tie it to the package.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import pathlib
import re
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np

NAME = "formal_edge"
DESCRIPTION = " ".join(" ".join(__doc__.split("\n\n")[:2]).split())

WIDTH, HEIGHT = 640, 480

# --------------------------------------------------------------------------------------------
# The world: categories, their words and their looks
# --------------------------------------------------------------------------------------------

#: Base colour of each colour category, BGR (OpenCV order).
_COLOUR_BGR = {
    "red": (40, 38, 200),
    "green": (62, 152, 46),
    "blue": (190, 98, 30),
    "yellow": (28, 210, 242),
    "orange": (16, 118, 238),
    "purple": (136, 44, 120),
}
_SHAPES = ("circle", "square", "triangle", "rectangle", "ellipse")
_SIZES = ("big", "small")
#: Mean area (px^2) of an object of each size class; within a class the area varies by +-15 %.
_SIZE_AREA = {"big": 8200.0, "small": 2800.0}

#: Words for each category: (main word, synonyms...). The main word is used 70 % of the time.
_WORDS = {
    "colour": {
        "red": ("red",),
        "green": ("green",),
        "blue": ("blue",),
        "yellow": ("yellow",),
        "orange": ("orange",),
        "purple": ("purple", "violet"),
    },
    "shape": {
        "circle": ("circle",),
        "square": ("square",),
        "triangle": ("triangle",),
        "rectangle": ("rectangle", "oblong"),
        "ellipse": ("ellipse", "oval"),
    },
    "size": {"big": ("big", "large"), "small": ("small", "little")},
}

#: Relation phrases and their image-plane meaning.
_RELATIONS = {
    "to the left of": "left",
    "on the left of": "left",
    "to the right of": "right",
    "on the right of": "right",
    "above": "above",
    "behind": "above",
    "below": "below",
    "in front of": "below",
    "next to": "near",
    "close to": "near",
}
#: The word of each relation phrase that carries its meaning.
_SPATIAL_WORDS = {
    "left": "left",
    "right": "right",
    "above": "above",
    "behind": "above",
    "below": "below",
    "front": "below",
    "next": "near",
    "close": "near",
}
#: Words the listener also understands though the teacher never says them (so not in meanings).
_LISTEN_ONLY_SPATIAL = {"near": "near", "beside": "near"}
_FUNCTION_WORDS = (
    "a an the this that which is one object there here we have and to of on in you "
    "please grasp take could pick up hand me would give"
).split()

#: Angle (degrees) from an axis within which the listener accepts a direction relation.
_LISTEN_DEG = 30.0
#: Stricter angle the teacher keeps to when it chooses a relation (so it holds clearly).
_SPEAK_DEG = 22.0
_P_COMPLEX = 0.42  # about one try in ten finds no clear relation and says a simple line
_P_UNDERSPECIFY = 0.17
_P_WRONG_POINT = 0.05
_MARGIN = 20  # px kept free between two objects
_BORDER = 16  # px kept free between an object and the image edge

_TOKEN = re.compile(r"[a-z0-9']+")


def _meanings():
    """Every word the style can produce and what it means.

    Returns
    -------
    dict
        ``{word: {"channel": str | None, "category": str | None}}``.
    """
    out = {w: {"channel": None, "category": None} for w in _FUNCTION_WORDS}
    for channel, cats in _WORDS.items():
        for cat, words in cats.items():
            for w in words:
                out[w] = {"channel": channel, "category": cat}
    for w, cat in _SPATIAL_WORDS.items():
        out[w] = {"channel": "spatial", "category": cat}
    return out


_MEANING = _meanings()


@dataclass(frozen=True)
class _Thing:
    """One object of a scene, as placed in the world and as seen in the image.

    Attributes
    ----------
    colour, shape, size : str
        Categories.
    poly : numpy.ndarray, shape (k, 2)
        Outline vertices in image pixels (x right, y down).
    xy : tuple of float
        Centroid of the object's visible region in the image (pixel centres at integers).
    bbox : tuple of int
        ``(x0, y0, x1, y1)``, inclusive pixel bounds of the visible region.
    """

    colour: str
    shape: str
    size: str
    poly: np.ndarray
    xy: tuple[float, float]
    bbox: tuple[int, int, int, int]

    def as_dict(self):
        """The object as the interface's dict (floats rounded to 0.1 px).

        Returns
        -------
        dict
            ``{"xy", "bbox", "colour", "shape", "size"}``.
        """
        return {
            "xy": [round(self.xy[0], 1), round(self.xy[1], 1)],
            "bbox": [int(v) for v in self.bbox],
            "colour": self.colour,
            "shape": self.shape,
            "size": self.size,
        }


# --------------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------------


def _check_n(n, name="n"):
    """Check a count argument.

    Parameters
    ----------
    n : int
        Value to check; must be an integer >= 1.
    name : str
        Argument name for the message.

    Returns
    -------
    int
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"{NAME}: {name} must be an integer >= 1, got {n!r}")
    if n < 1:
        raise ValueError(f"{NAME}: {name} must be an integer >= 1, got {n}")
    return int(n)


def _check_seed(seed):
    """Turn a seed into a numpy Generator.

    Parameters
    ----------
    seed : int or numpy.random.Generator
        A non-negative integer seed, or a Generator used as is.

    Returns
    -------
    numpy.random.Generator
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(
            f"{NAME}: seed must be a non-negative integer or a numpy Generator, got {seed!r}"
        )
    return np.random.default_rng(int(seed))


def _check_out(out):
    """Check and create the output folder.

    Parameters
    ----------
    out : str or os.PathLike
        Folder to write into; created if absent; must not be a file.

    Returns
    -------
    pathlib.Path
    """
    if not isinstance(out, (str, os.PathLike)) or str(out) == "":
        raise ValueError(f"{NAME}: out must be a folder path (str or PathLike), got {out!r}")
    path = pathlib.Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{NAME}: out {str(path)!r} exists and is not a folder")
    (path / "img").mkdir(parents=True, exist_ok=True)
    return path


# --------------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------------


def _outline(shape, area, angle, rng):
    """Outline of a shape of given area centred on the origin.

    Parameters
    ----------
    shape : str
        One of ``_SHAPES``.
    area : float
        Area in px^2.
    angle : float
        Rotation in radians.
    rng : numpy.random.Generator
        For the aspect ratios of rectangles and ellipses.

    Returns
    -------
    numpy.ndarray, shape (k, 2)
        Vertices, float64.
    """
    if shape == "circle":
        r = math.sqrt(area / math.pi)
        t = np.linspace(0, 2 * math.pi, 96, endpoint=False)
        pts = np.stack([r * np.cos(t), r * np.sin(t)], 1)
    elif shape == "ellipse":
        k = rng.uniform(1.6, 2.1)
        a = math.sqrt(area * k / math.pi)
        t = np.linspace(0, 2 * math.pi, 96, endpoint=False)
        pts = np.stack([a * np.cos(t), a / k * np.sin(t)], 1)
    elif shape in ("square", "rectangle"):
        k = 1.0 if shape == "square" else rng.uniform(1.8, 2.4)
        w = math.sqrt(area * k)
        h = area / w
        pts = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
    elif shape == "triangle":
        side = math.sqrt(4.0 * area / math.sqrt(3.0))
        rad = side / math.sqrt(3.0)
        t = -math.pi / 2 + np.arange(3) * 2 * math.pi / 3
        pts = np.stack([rad * np.cos(t), rad * np.sin(t)], 1)
    else:  # pragma: no cover - internal
        raise ValueError(f"unknown shape {shape!r}")
    c, s = math.cos(angle), math.sin(angle)
    return pts @ np.array([[c, s], [-s, c]])


def _fill(mask, poly, offset=(0.0, 0.0), value=255):
    """Fill a polygon into a uint8 mask, anti-aliased, with sub-pixel precision.

    Parameters
    ----------
    mask : numpy.ndarray, shape (h, w), uint8
        Drawn into in place.
    poly : numpy.ndarray, shape (k, 2)
        Vertices in the mask's pixel coordinates before ``offset`` is subtracted.
    offset : tuple of float
        Subtracted from the vertices (the mask's top-left corner in image pixels).
    value : int
        Fill value.
    """
    pts = np.round((poly - np.asarray(offset)) * 16.0).astype(np.int32)
    cv2.fillPoly(mask, [pts], int(value), cv2.LINE_AA, shift=4)


def _place(rng, n_objects):
    """Choose and place the objects of one scene without overlap.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_objects : int
        How many objects.

    Returns
    -------
    list of tuple
        ``(colour, shape, size, poly)`` with ``poly`` of shape (k, 2) in image pixels, or None
        when the objects could not be placed (the caller draws again).
    """
    occupied = np.zeros((HEIGHT, WIDTH), np.uint8)
    placed = []
    colours = list(_COLOUR_BGR)
    # place big ones first so that they find room
    specs = [
        (
            colours[rng.integers(len(colours))],
            _SHAPES[rng.integers(len(_SHAPES))],
            _SIZES[int(rng.random() < 0.5)],
        )
        for _ in range(n_objects)
    ]
    specs.sort(key=lambda s: s[2] != "big")
    for colour, shape, size in specs:
        area = _SIZE_AREA[size] * rng.uniform(0.85, 1.15)
        local = _outline(shape, area, rng.uniform(0, 2 * math.pi), rng)
        lo, hi = local.min(0), local.max(0)
        for _ in range(120):
            cx = rng.uniform(_BORDER - lo[0], WIDTH - 1 - _BORDER - hi[0])
            cy = rng.uniform(_BORDER - lo[1], HEIGHT - 1 - _BORDER - hi[1])
            poly = local + (cx, cy)
            x0, y0 = np.floor(poly.min(0)).astype(int) - 1
            x1, y1 = np.ceil(poly.max(0)).astype(int) + 2
            cand = np.zeros((y1 - y0, x1 - x0), np.uint8)
            _fill(cand, poly, (x0, y0))
            if not np.any(occupied[y0:y1, x0:x1] & cand):
                break
        else:
            return None
        # mark the object grown by the margin as occupied
        _fill(occupied, poly)
        pts = np.round(poly * 16).astype(np.int32)
        cv2.polylines(occupied, [pts], True, 255, 2 * _MARGIN, cv2.LINE_8, shift=4)
        placed.append((colour, shape, size, poly))
    order = rng.permutation(len(placed))
    return [placed[i] for i in order]


_PAD = 160  # the wood texture is this much larger than the image, for random crops
_TABLE_EVERY = 12  # scenes per wood texture


def _wood(rng, h, w):
    """A wood-grain texture of planks.

    Grain lines run along the planks with irregular spacing (a phase noise that changes fast
    across the grain and slowly along it) and gentle waviness; the planks differ a little in
    brightness and are separated by thin dark seams.

    Parameters
    ----------
    rng : numpy.random.Generator
    h, w : int
        Size of the texture.

    Returns
    -------
    numpy.ndarray, shape (h, w, 3), float32
        BGR in 0..255.
    """
    vertical = rng.random() < 0.35
    if vertical:
        h, w = w, h
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    wave = cv2.resize(
        rng.standard_normal((4, 6)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC
    )
    jitter = cv2.resize(
        rng.standard_normal((h // 6, 5)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC
    )
    period = rng.uniform(6.0, 11.0)
    v = ys + rng.normal(0, 0.02) * xs + rng.uniform(3, 7) * wave
    phase = v * (2 * math.pi / period) + 1.3 * jitter
    rings = (0.5 + 0.5 * np.sin(phase)) ** 4
    contrast = 0.6 + 0.4 * cv2.resize(rng.random((h // 10, 4)).astype(np.float32), (w, h))
    streak = cv2.resize(
        rng.standard_normal((h // 2, max(2, w // 50))).astype(np.float32),
        (w, h),
        interpolation=cv2.INTER_LINEAR,
    )
    lum = 1.0 - rng.uniform(0.07, 0.12) * contrast * rings - 0.02 * streak
    plank = rng.uniform(110, 180)
    pos = (v - rng.uniform(0, plank)) / plank
    idx = np.floor(pos).astype(np.int32)
    shades = rng.uniform(-0.035, 0.035, size=idx.max() - idx.min() + 1).astype(np.float32)
    lum += shades[idx - idx.min()]
    seam = np.abs(pos - np.round(pos)) * plank
    lum *= 1.0 - 0.2 * np.exp(-0.5 * (seam / 1.1) ** 2)
    if vertical:
        lum = np.ascontiguousarray(lum.T)
    base = np.array(
        [rng.uniform(150, 172), rng.uniform(188, 204), rng.uniform(214, 232)], np.float32
    )
    return lum[..., None] * base


class _Renderer:
    """Renders scenes as overhead photographs of a wooden table.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the sensor-noise bank once; every scene then draws its own table, light and noise
        from the generator passed to :meth:`render`.
    """

    def __init__(self, rng):
        ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
        self._xs, self._ys = xs, ys
        r2 = ((xs - WIDTH / 2) / (WIDTH / 2)) ** 2 + ((ys - HEIGHT / 2) / (HEIGHT / 2)) ** 2
        self._r2 = (r2 / 2.0).astype(np.float32)  # 0 at the centre, 1 in the corners
        self._noise = rng.standard_normal((HEIGHT + 256, WIDTH + 256, 3), dtype=np.float32)
        self._wood = None
        self._scenes = 0

    def _table(self, rng):
        """A wooden table top, a random crop of the current wood texture.

        A new wood texture (planks, grain, tint) is drawn every ``_TABLE_EVERY`` scenes, the
        way a teacher moves between tables now and then; each scene sees another part of it,
        flipped at random.

        Parameters
        ----------
        rng : numpy.random.Generator

        Returns
        -------
        numpy.ndarray, shape (HEIGHT, WIDTH, 3), float32
            BGR in 0..255 (a view into the texture; do not change it in place).
        """
        if self._wood is None or self._scenes % _TABLE_EVERY == 0:
            self._wood = _wood(rng, HEIGHT + _PAD, WIDTH + _PAD)
        self._scenes += 1
        oy, ox = rng.integers(0, _PAD + 1, size=2)
        crop = self._wood[oy : oy + HEIGHT, ox : ox + WIDTH]
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
        if rng.random() < 0.5:
            crop = crop[::-1]
        return crop

    def render(self, things, rng):
        """Render one scene.

        Parameters
        ----------
        things : list of tuple
            ``(colour, shape, size, poly)`` as from :func:`_place`.
        rng : numpy.random.Generator

        Returns
        -------
        image : numpy.ndarray, shape (HEIGHT, WIDTH, 3), uint8
            BGR picture.
        objects : list of _Thing
            With the centroid and bbox of each object's visible region.
        """
        table = self._table(rng)
        light = rng.uniform(0, 2 * math.pi)  # direction the light comes from
        lx, ly = math.cos(light), math.sin(light)
        dist = rng.uniform(5.0, 9.0)
        sh_dx, sh_dy = -lx * dist, -ly * dist
        # the soft drop shadow is smooth, so it is drawn and blurred at half resolution
        shadow = np.zeros((HEIGHT // 2, WIDTH // 2), np.uint8)
        for _, _, _, poly in things:
            _fill(shadow, (poly + (sh_dx + 0.5, sh_dy + 0.5)) / 2.0 - 0.5)
        shadow = cv2.GaussianBlur(shadow, (0, 0), rng.uniform(2.25, 3.5))
        shadow = cv2.resize(shadow, (WIDTH, HEIGHT), interpolation=cv2.INTER_LINEAR)
        # lens vignetting: a little lighter in the middle, darker in the corners
        vignette = 1.04 - rng.uniform(0.16, 0.28) * self._r2
        factor = vignette * (1.0 - rng.uniform(0.3, 0.42) / 255.0 * shadow.astype(np.float32))
        img = table * factor[..., None]
        gain = rng.uniform(0.10, 0.17)
        out = []
        for colour, shape, size, poly in things:
            x0, y0 = np.floor(poly.min(0)).astype(int) - 3
            x1, y1 = np.ceil(poly.max(0)).astype(int) + 4
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, WIDTH), min(y1, HEIGHT)
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            _fill(mask, poly, (x0, y0))
            alpha = mask.astype(np.float32) / 255.0
            centre = poly.mean(0)
            reach = float(np.max(np.linalg.norm(poly - centre, axis=1)))
            gx = (self._xs[y0:y1, x0:x1] - centre[0]) / reach
            gy = (self._ys[y0:y1, x0:x1] - centre[1]) / reach
            shade = 1.0 + gain * (gx * lx + gy * ly)
            rim = cv2.GaussianBlur(alpha, (0, 0), 1.6)
            shade *= (0.78 + 0.22 * rim) * vignette[y0:y1, x0:x1]
            base = np.asarray(_COLOUR_BGR[colour], np.float32)
            base = np.clip(base * rng.uniform(0.93, 1.05) + rng.normal(0, 6, 3), 0, 255)
            roi = img[y0:y1, x0:x1]
            a3 = alpha[..., None]
            roi *= 1.0 - a3
            roi += a3 * (shade[..., None] * base)
            m = cv2.moments(mask)
            xy = (m["m10"] / m["m00"] + x0, m["m01"] / m["m00"] + y0)
            ys_, xs_ = np.nonzero(mask >= 128)
            bbox = (
                int(xs_.min() + x0),
                int(ys_.min() + y0),
                int(xs_.max() + x0),
                int(ys_.max() + y0),
            )
            out.append(_Thing(colour, shape, size, poly, xy, bbox))
        img = cv2.GaussianBlur(img, (3, 3), 0.7)  # optics
        oy, ox = rng.integers(0, 256, size=2)
        img = cv2.scaleAdd(
            self._noise[oy : oy + HEIGHT, ox : ox + WIDTH], rng.uniform(2.0, 4.0), img
        )
        np.clip(img, 0, 255, out=img)
        return img.astype(np.uint8), out


def _new_scene(renderer, rng):
    """Draw, place and render one scene.

    Parameters
    ----------
    renderer : _Renderer
    rng : numpy.random.Generator

    Returns
    -------
    image : numpy.ndarray, shape (HEIGHT, WIDTH, 3), uint8
    objects : list of _Thing
    """
    while True:
        things = _place(rng, int(rng.integers(3, 7)))
        if things is not None:
            return renderer.render(things, rng)


# --------------------------------------------------------------------------------------------
# Meaning: attributes, relations, the listener
# --------------------------------------------------------------------------------------------


def _relation_holds(objects, t, l, rel, max_deg):
    """Whether object ``t`` stands in relation ``rel`` to landmark ``l``.

    Parameters
    ----------
    objects : list of dict
        Objects with ``"xy"``.
    t, l : int
        Indices of target and landmark (distinct).
    rel : str
        ``left``, ``right``, ``above``, ``below`` or ``near``.
    max_deg : float
        Largest angle between the landmark-to-target direction and the axis of the relation.
        For ``near`` the landmark must be the target's nearest other object; with
        ``max_deg < _LISTEN_DEG`` (the teacher speaking) the next nearest must also be at
        least 1.3 times as far.

    Returns
    -------
    bool
    """
    if t == l:
        return False
    tx, ty = objects[t]["xy"]
    if rel == "near":
        d = sorted(
            (math.dist(objects[t]["xy"], o["xy"]), j) for j, o in enumerate(objects) if j != t
        )
        if d[0][1] != l:
            return False
        strict = max_deg < _LISTEN_DEG
        return not strict or len(d) == 1 or d[1][0] >= 1.3 * d[0][0]
    lx, ly = objects[l]["xy"]
    dx, dy = tx - lx, ty - ly
    along, across = {"left": (-dx, dy), "right": (dx, dy), "above": (-dy, dx), "below": (dy, dx)}[
        rel
    ]
    return along > 0 and abs(across) <= math.tan(math.radians(max_deg)) * along


def _fits(obj, attrs):
    """Whether an object has every attribute in ``attrs``.

    Parameters
    ----------
    obj : dict
    attrs : dict
        ``{channel: category}``.

    Returns
    -------
    bool
    """
    return all(obj[k] == v for k, v in attrs.items())


def _resolve(objects, t_attrs, rel=None, l_attrs=None):
    """Indices of the objects that fit a parsed description (the listener's semantics).

    Parameters
    ----------
    objects : list of dict
    t_attrs : dict
        Target attributes ``{channel: category}``.
    rel : str or None
        Relation category, or None for a description without relation.
    l_attrs : dict or None
        Landmark attributes.

    Returns
    -------
    list of int
    """
    out = []
    for i, o in enumerate(objects):
        if not _fits(o, t_attrs):
            continue
        if rel is not None and not any(
            _fits(objects[j], l_attrs) and _relation_holds(objects, i, j, rel, _LISTEN_DEG)
            for j in range(len(objects))
            if j != i
        ):
            continue
        out.append(i)
    return out


def _attrs_of(tokens):
    """Attributes stated by a list of words.

    Parameters
    ----------
    tokens : list of str

    Returns
    -------
    dict or None
        ``{channel: category}``, or None when two words of one channel disagree.
    """
    attrs = {}
    for w in tokens:
        m = _MEANING.get(w)
        if m is None or m["channel"] in (None, "spatial"):
            continue
        if attrs.get(m["channel"], m["category"]) != m["category"]:
            return None
        attrs[m["channel"]] = m["category"]
    return attrs


def _parse(utterance):
    """Parse an utterance into target attributes, relation and landmark attributes.

    Parameters
    ----------
    utterance : str

    Returns
    -------
    tuple or None
        ``(t_attrs, rel, l_attrs)`` (``rel`` and ``l_attrs`` None without a relation), or None
        when the utterance contradicts itself or states more than one relation.
    """
    tokens = _TOKEN.findall(utterance.lower())
    rel_words = {**_SPATIAL_WORDS, **_LISTEN_ONLY_SPATIAL}
    spatial = [i for i, w in enumerate(tokens) if w in rel_words]
    if not spatial:
        t = _attrs_of(tokens)
        return None if t is None else (t, None, None)
    if len(spatial) > 1:
        return None
    i = spatial[0]
    before, after = tokens[:i], tokens[i + 1 :]
    t = _attrs_of(before)
    if t == {} and "is" in after:
        # inverted order: "to the left of the yellow one is the red circle"
        k = len(after) - 1 - after[::-1].index("is")
        t, lm = _attrs_of(after[k + 1 :]), _attrs_of(after[:k])
    else:
        lm = _attrs_of(after)
    if t is None or lm is None:
        return None
    return t, rel_words[tokens[i]], lm


def _check_objects(objects):
    """Check the objects given to :func:`listen`.

    Parameters
    ----------
    objects : list of dict
    """
    if not isinstance(objects, (list, tuple)):
        raise ValueError(f"{NAME}.listen: objects must be a list of dicts, got {type(objects)}")
    for i, o in enumerate(objects):
        if not isinstance(o, dict):
            raise ValueError(f"{NAME}.listen: objects[{i}] must be a dict, got {type(o)}")
        for key in ("xy", "colour", "shape", "size"):
            if key not in o:
                raise ValueError(f"{NAME}.listen: objects[{i}] has no field {key!r}")
        xy = o["xy"]
        if (
            not isinstance(xy, (list, tuple, np.ndarray))
            or len(xy) != 2
            or not all(np.isfinite(float(v)) for v in xy)
        ):
            raise ValueError(
                f"{NAME}.listen: objects[{i}]['xy'] must be two finite numbers, got {xy!r}"
            )


def listen(objects, utterance):
    """The style's own listener: which object an utterance singles out.

    Parameters
    ----------
    objects : list of dict
        Objects with ``"xy"`` (2 floats, image pixels), ``"colour"``, ``"shape"``, ``"size"``
        (the style's category names).
    utterance : str
        A description in this style's vocabulary, in any reasonable word order ("the red
        circle", "red circle left of blue square", "the one that is big above a little one").
        Words outside the vocabulary are ignored. At most one relation; the words before the
        relation word describe the target, those after it the landmark.

    Returns
    -------
    int or None
        Index into ``objects`` of the only object that fits every stated attribute (and, with
        a relation, stands in it to some object that fits the landmark's attributes), or None
        when none or several do.
    """
    _check_objects(objects)
    if not isinstance(utterance, str):
        raise ValueError(f"{NAME}.listen: utterance must be a str, got {type(utterance)}")
    parsed = _parse(utterance)
    if parsed is None:
        return None
    found = _resolve(list(objects), *parsed)
    return found[0] if len(found) == 1 else None


# --------------------------------------------------------------------------------------------
# Speaking
# --------------------------------------------------------------------------------------------

_SUBSETS = [
    dict.fromkeys(c)
    for r in (1, 2, 3)
    for c in itertools.combinations(("colour", "shape", "size"), r)
]


def _sub(obj, keys):
    """The attributes ``keys`` of an object.

    Parameters
    ----------
    obj : dict
    keys : iterable of str

    Returns
    -------
    dict
    """
    return {k: obj[k] for k in keys}


def _word(channel, cat, rng):
    """A word for a category: the main word 70 % of the time, else a synonym.

    Parameters
    ----------
    channel, cat : str
    rng : numpy.random.Generator

    Returns
    -------
    str
    """
    words = _WORDS[channel][cat]
    if len(words) == 1 or rng.random() < 0.7:
        return words[0]
    return words[1 + int(rng.integers(len(words) - 1))]


def _article(phrase):
    """``a`` or ``an`` before a phrase.

    Parameters
    ----------
    phrase : str

    Returns
    -------
    str
    """
    return "an" if phrase[0] in "aeiou" and not phrase.startswith("one") else "a"


def _pick(rng, options):
    """One of a list, uniformly.

    Parameters
    ----------
    rng : numpy.random.Generator
    options : sequence

    Returns
    -------
    object
    """
    return options[int(rng.integers(len(options)))]


class _Phrase:
    """Words for an attribute set: noun phrase, head noun and adjective clause.

    Parameters
    ----------
    attrs : dict
        ``{channel: category}``.
    rng : numpy.random.Generator
    """

    def __init__(self, attrs, rng):
        w = {k: _word(k, v, rng) for k, v in attrs.items()}
        self.adjs = [w[k] for k in ("size", "colour") if k in w]
        self.shape = w.get("shape")
        if self.shape:
            self.head = self.shape
        elif self.adjs:
            self.head = _pick(rng, ("one", "one", "object"))
        else:
            self.head = "object"
        self.np = " ".join(self.adjs + [self.head])  # "big red circle", "little one"
        self.clause = " and ".join(self.adjs)  # "big and green"
        # head noun for a relative clause: shape if named, else "one" / "object"
        self.rel_head = self.shape or _pick(rng, ("one", "object"))


def _simple_sentence(attrs, unique, rng):
    """A formal sentence naming an object by its own attributes.

    Parameters
    ----------
    attrs : dict
        Attributes to state (at least one).
    unique : bool
        Whether they single the object out (chooses "the" over "a").
    rng : numpy.random.Generator

    Returns
    -------
    str
    """
    p = _Phrase(attrs, rng)
    det = "the" if unique else _article(p.np)
    forms = [
        f"this is {det} {p.np}",
        f"this is {_article(p.np)} {p.np}",
        f"there is {_article(p.np)} {p.np}",
        f"here we have {_pick(rng, (det, _article(p.np)))} {p.np}",
    ]
    if p.adjs:
        h = p.rel_head
        forms += [
            f"this is the {h} that is {p.clause}",
            f"the {h} which is {p.clause}",
            f"this one is the {h} that is {p.clause}",
            f"here we have {_article(p.shape or 'object')} {p.shape or 'object'} which is "
            f"{p.clause}",
            f"this {p.shape or _pick(rng, ('one', 'object'))} is {p.clause}",
        ]
    return _pick(rng, forms)


def _complex_sentence(t_attrs, rel_phrase, l_attrs, l_unique, rng):
    """A formal sentence naming an object, a relation and a landmark.

    Parameters
    ----------
    t_attrs : dict
        Target attributes (at least one).
    rel_phrase : str
        A key of ``_RELATIONS``.
    l_attrs : dict
        Landmark attributes (one or two).
    l_unique : bool
        Whether the landmark's attributes single it out ("the" rather than "a").
    rng : numpy.random.Generator

    Returns
    -------
    str
    """
    t, lm = _Phrase(t_attrs, rng), _Phrase(l_attrs, rng)
    land = f"{'the' if l_unique else _article(lm.np)} {lm.np}"
    forms = [
        f"this is the {t.np} {rel_phrase} {land}",
        f"{_article(t.np)} {t.np} {rel_phrase} {land}",
        f"there is {_article(t.np)} {t.np} {rel_phrase} {land}",
        f"the {t.np} is {rel_phrase} {land}",
        f"here we have the {t.np} which is {rel_phrase} {land}",
        f"this is the {t.np} that is {rel_phrase} {land}",
    ]
    if t.adjs:
        h = t.rel_head
        forms += [
            f"the {h} that is {t.clause} {rel_phrase} {land}",
            f"this one is the {h} that is {t.clause} and {rel_phrase} {land}",
            f"here we have the {h} which is {t.clause}, {rel_phrase} {land}",
        ]
    return _pick(rng, forms)


def _sentence_case(text, rng):
    """Lower case, or sentence case with a full stop, at random.

    Parameters
    ----------
    text : str
    rng : numpy.random.Generator

    Returns
    -------
    str
    """
    if rng.random() < 0.5:
        return text
    return text[0].upper() + text[1:] + "."


def _simple_plan(objects, t, rng, under=_P_UNDERSPECIFY):
    """Choose the attributes for a simple description.

    Parameters
    ----------
    objects : list of dict
    t : int
        Target index.
    rng : numpy.random.Generator
    under : float
        Probability of naming one true attribute only, whether or not it singles out.

    Returns
    -------
    attrs : dict
    unique : bool
        Whether ``attrs`` single the target out.
    """
    target = objects[t]
    options = [_sub(target, s) for s in _SUBSETS]
    unique = [a for a in options if _resolve(objects, a) == [t]]
    if not unique or rng.random() < under:
        attrs = _pick(rng, options[:3]) if unique else options[-1]
    else:
        best = min(len(a) for a in unique)
        attrs = _pick(rng, [a for a in unique if len(a) == best])
        if len(attrs) < 3 and rng.random() < 0.25:  # a careful teacher over-specifies a little
            extra = [k for k in ("colour", "shape", "size") if k not in attrs]
            attrs = _sub(target, list(attrs) + [_pick(rng, extra)])
    return attrs, _resolve(objects, attrs) == [t]


def _complex_plan(objects, t, rng):
    """Choose target attributes, a clear relation and a landmark that single out ``t``.

    Parameters
    ----------
    objects : list of dict
    t : int
    rng : numpy.random.Generator

    Returns
    -------
    tuple or None
        ``(t_attrs, rel, landmark_index, l_attrs, l_unique)`` or None when no plan singles the
        target out with a clear relation.
    """
    plans = []
    for l in range(len(objects)):
        for rel in ("left", "right", "above", "below", "near"):
            if not _relation_holds(objects, t, l, rel, _SPEAK_DEG):
                continue
            for ts in _SUBSETS[:6]:
                t_attrs = _sub(objects[t], ts)
                for ls in _SUBSETS[:6]:
                    l_attrs = _sub(objects[l], ls)
                    if _resolve(objects, t_attrs, rel, l_attrs) == [t]:
                        plans.append((t_attrs, rel, l, l_attrs))
    if not plans:
        return None
    cost = np.array([len(p[0]) + len(p[3]) for p in plans], float)
    w = np.exp(-1.2 * (cost - cost.min()))
    t_attrs, rel, l, l_attrs = plans[int(rng.choice(len(plans), p=w / w.sum()))]
    return t_attrs, rel, l, l_attrs, _resolve(objects, l_attrs) == [l]


def _rel_phrase(rel, rng):
    """A relation phrase for a relation category.

    Parameters
    ----------
    rel : str
    rng : numpy.random.Generator

    Returns
    -------
    str
    """
    return _pick(rng, [p for p, c in _RELATIONS.items() if c == rel])


def _describe(objects, t, complex_, rng):
    """One utterance about object ``t``.

    Parameters
    ----------
    objects : list of dict
    t : int
    complex_ : bool
        Try a relation to a landmark (falls back to a simple description when none is clear).
    rng : numpy.random.Generator

    Returns
    -------
    utterance : str
    kind : str
        ``"simple"`` or ``"complex"``.
    landmark : int or None
    rel : str or None
    unique : bool
        Whether the utterance singles out ``t`` for :func:`listen`.
    """
    plan = _complex_plan(objects, t, rng) if complex_ else None
    if plan is not None:
        t_attrs, rel, l, l_attrs, l_unique = plan
        text = _complex_sentence(t_attrs, _rel_phrase(rel, rng), l_attrs, l_unique, rng)
        return _sentence_case(text, rng), "complex", l, rel, True
    attrs, unique = _simple_plan(objects, t, rng)
    return _sentence_case(_simple_sentence(attrs, unique, rng), rng), "simple", None, None, unique


def _pointing(objects, t, rng):
    """The pointing gesture at object ``t``: the arm enters at the bottom edge.

    Parameters
    ----------
    objects : list of dict
    t : int
    rng : numpy.random.Generator

    Returns
    -------
    origin : tuple of float
        On the bottom edge, ``(x, HEIGHT)``.
    direction : tuple of float
        Unit vector, 2-6 degrees of Gaussian angular noise around the aimed object.
    at_target : bool
        False the 5 % of the time the teacher aims at a wrong object.
    """
    aim = t
    if len(objects) > 1 and rng.random() < _P_WRONG_POINT:
        aim = _pick(rng, [j for j in range(len(objects)) if j != t])
    ox, oy = rng.uniform(0, WIDTH), float(HEIGHT)
    ax, ay = objects[aim]["xy"]
    ang = math.atan2(ay - oy, ax - ox) + math.radians(rng.normal(0, rng.uniform(2.0, 6.0)))
    return (ox, oy), (math.cos(ang), math.sin(ang)), aim == t


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def _atomic_bytes(path, data):
    """Write bytes to ``path`` atomically (a temporary file in the same folder, then rename).

    Parameters
    ----------
    path : pathlib.Path
    data : bytes
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write_png(path, image):
    """Write a BGR image as PNG, atomically.

    Parameters
    ----------
    path : pathlib.Path
    image : numpy.ndarray, shape (h, w, 3), uint8
    """
    ok, buf = cv2.imencode(
        ".png",
        image,
        [
            cv2.IMWRITE_PNG_COMPRESSION,
            1,
            cv2.IMWRITE_PNG_STRATEGY,
            cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
        ],
    )
    if not ok:  # pragma: no cover - OpenCV failure
        raise OSError(f"{NAME}: could not encode {path}")
    _atomic_bytes(path, buf.tobytes())


def _write_json(path, obj):
    """Write JSON atomically with :func:`json.dump`.

    Parameters
    ----------
    path : pathlib.Path
    obj : object
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(obj, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write_jsonl(path, rows):
    """Write one JSON object a line, atomically.

    Parameters
    ----------
    path : pathlib.Path
    rows : list of dict
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            for row in rows:
                json.dump(row, f)
                f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _r(xy):
    """Round a pixel pair to 0.1 px.

    Parameters
    ----------
    xy : sequence of 2 float

    Returns
    -------
    list of float
    """
    return [round(float(xy[0]), 1), round(float(xy[1]), 1)]


def _check_words(text):
    """Guard: every word of a produced utterance is in the meanings.

    Parameters
    ----------
    text : str
    """
    missing = [w for w in _TOKEN.findall(text.lower()) if w not in _MEANING]
    if missing:  # pragma: no cover - a grammar bug
        raise RuntimeError(f"{NAME}: produced words without meaning {missing} in {text!r}")


def write_corpus(out, n=270, seed=0):
    """Write a training corpus of ``n`` utterances with images and ground truth.

    Each scene is described by one to four utterances (different objects of one picture), each
    with its own pointing gesture.

    Parameters
    ----------
    out : str or os.PathLike
        Folder; ``corpus.jsonl``, ``truth.json`` and ``img/0001.png``... are written in it.
    n : int
        Number of utterances (lines), >= 1.
    seed : int or numpy.random.Generator
        Seed of all randomness.

    Returns
    -------
    dict
        ``{"corpus": Path, "truth": Path, "images": Path}`` (images: the ``img`` folder).

    Raises
    ------
    ValueError
        When ``n`` is not an integer >= 1, ``seed`` not a non-negative integer or Generator, or
        ``out`` not a folder path.
    """
    n = _check_n(n)
    rng = _check_seed(seed)
    root = _check_out(out)
    renderer = _Renderer(rng)
    lines, truth_lines, scenes = [], {}, {}
    k = 0
    while len(lines) < n:
        k += 1
        image, things = _new_scene(renderer, rng)
        objects = [th.as_dict() for th in things]
        name = f"img/{k:04d}.png"
        _write_png(root / name, image)
        scenes[name] = objects
        # the teacher describes two to four objects of a picture (now and then only one)
        m = 1 if rng.random() < 0.15 else int(rng.integers(2, min(4, len(objects)) + 1))
        m = min(m, n - len(lines))
        for t in rng.choice(len(objects), size=m, replace=False):
            t = int(t)
            text, kind, l, rel, _ = _describe(objects, t, rng.random() < _P_COMPLEX, rng)
            _check_words(text)
            origin, direction, at_target = _pointing(objects, t, rng)
            lines.append(
                {
                    "image": name,
                    "utterance": text,
                    "pointing": {
                        "origin": _r(origin),
                        "direction": [round(direction[0], 4), round(direction[1], 4)],
                    },
                }
            )
            truth_lines[str(len(lines))] = {
                "kind": kind,
                "target_xy": objects[t]["xy"],
                "landmark_xy": None if l is None else objects[l]["xy"],
                "relation": rel,
                "pointed_at_target": bool(at_target),
            }
    truth = {
        "style": NAME,
        "meanings": _MEANING,
        "relations": dict(_RELATIONS),
        "lines": truth_lines,
        "scenes": scenes,
    }
    paths = {"corpus": root / "corpus.jsonl", "truth": root / "truth.json", "images": root / "img"}
    _write_json(paths["truth"], truth)
    _write_jsonl(paths["corpus"], lines)
    return paths


def _command(objects, t, rng):
    """A request for an object, in the teacher's phrasing; it may fit several objects.

    Parameters
    ----------
    objects : list of dict
    t : int
        The object the teacher has in mind.
    rng : numpy.random.Generator

    Returns
    -------
    utterance : str
    matching : list of int
        The objects the request's words fit.
    """
    if rng.random() < 0.5:
        attrs, _ = _simple_plan(objects, t, rng, under=0.0)
    else:
        attrs = _sub(objects[t], [_pick(rng, ("colour", "shape", "size"))])
    p = _Phrase(attrs, rng)
    forms = [
        f"take the {p.np}",
        f"could you pick up the {p.np}",
        f"please hand me the {p.np}",
        f"pick up the {p.np}, please",
        f"would you give me the {p.np}",
    ]
    if p.adjs:
        forms += [
            f"please grasp the {p.rel_head} which is {p.clause}",
            f"would you take the {p.rel_head} that is {p.clause}",
        ]
    text = _pick(rng, forms)
    if rng.random() < 0.5:
        text = text[0].upper() + text[1:] + ("?" if text.startswith(("could", "would")) else ".")
    return text, _resolve(objects, attrs)


def write_tests(out, n=200, seed=1):
    """Write ``n`` test items on new scenes.

    Simple and complex items single out their target (checked with :func:`listen`); command
    items may fit several objects (``matching`` lists them).

    Parameters
    ----------
    out : str or os.PathLike
        Folder; ``tests.jsonl`` and ``img/t0001.png``... are written in it.
    n : int
        Number of items, >= 1.
    seed : int or numpy.random.Generator
        Seed of all randomness (use another seed than the corpus for new scenes).

    Returns
    -------
    pathlib.Path
        The ``tests.jsonl`` path.

    Raises
    ------
    ValueError
        On bad ``n``, ``seed`` or ``out``.
    """
    n = _check_n(n)
    rng = _check_seed(seed)
    root = _check_out(out)
    renderer = _Renderer(rng)
    items = []
    k = 0
    while len(items) < n:
        k += 1
        image, things = _new_scene(renderer, rng)
        objects = [th.as_dict() for th in things]
        name = f"img/t{k:04d}.png"
        _write_png(root / name, image)
        m = min(int(rng.integers(1, 4)), n - len(items))
        for t in rng.choice(len(objects), size=min(m, len(objects)), replace=False):
            t = int(t)
            u = rng.random()
            l = None
            if u < 0.25:
                kind = "command"
                text, matching = _command(objects, t, rng)
            else:
                text, kind, l, _, unique = _describe(objects, t, u < 0.6, rng)
                if not unique:
                    # test descriptions must single out: say all of it
                    attrs = _sub(objects[t], ("colour", "shape", "size"))
                    if _resolve(objects, attrs) != [t]:
                        continue  # an identical twin; no test item for this object
                    text = _sentence_case(_simple_sentence(attrs, True, rng), rng)
                matching = [t]
                if listen(objects, text) != t:  # pragma: no cover - a grammar bug
                    raise RuntimeError(f"{NAME}: test item {text!r} does not single out {t}")
            _check_words(text)
            items.append(
                {
                    "image": name,
                    "kind": kind,
                    "utterance": text,
                    "target_xy": objects[t]["xy"],
                    "landmark_xy": None if l is None else objects[l]["xy"],
                    "objects": objects,
                    "matching": matching,
                }
            )
    path = root / "tests.jsonl"
    _write_jsonl(path, items)
    return path
