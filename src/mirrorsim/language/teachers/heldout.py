"""The held-out teacher: a courteous, long-winded teacher at the side of a low kitchen table.

The teacher sits at the left or right side of a low kitchen table covered with a gingham cloth
or a linen cloth woven with a thin grid, and reaches into the picture from that side edge to
point with the index finger (the sleeve, the hand and its shadow are in the picture). The camera stands on a short
tripod at the near edge of the table and looks across it at a low angle (30-36 degrees below the
horizontal, slight yaw and roll), so the picture has strong perspective: far objects are smaller
and squashed, and the top of the picture shows the out-of-focus kitchen wall with shelves, books
and jars beyond the table's far edge. Late-afternoon sun from a window lights the table from a
low elevation (12-26 degrees) and casts long soft shadows. The objects are thick painted
cut-out tokens (stars, pentagons, hearts, crosses, flowers and eggs) in red, orange, yellow,
olive, teal, navy, magenta and brown, in three size classes (tiny or little, middling or
medium, huge or large, judged by the token's real size, not its size in the picture).

The teacher speaks in a verbose, roundabout register and puts the adjectives after the noun:
"the star, the navy one, over here", "what I am pointing at is the thing which happens to be
olive", "now then, the heart, the huge one, which you will find on the left-hand side of the
cross, teal in colour". Relations are said as "on the left-hand side of", "to the left of",
"leftwards of" (and the same for right), "behind", "beyond", "further back than" (farther from
the camera: smaller y), "in front of" (larger y), "close to", "beside", "alongside" (the nearest
other object). Simple descriptions mostly single the target out; about one in ten
under-specifies (the words fit the target and some other object). The pointing finger is 2-8
degrees off the target, aims at a wrong object 7 % of the time, and 5 % of the lines come
without a gesture. One scene (camera, light, cloth, objects) is described two to four times, one
photograph per line.

Ground truth: an object's ``xy`` and ``bbox`` are those of its visible pixels in that very
photograph (the hand may hide a little of an object, never more than 40 %); the relations are
checked on those centroids; a line without a gesture has no ``pointing`` and
``pointed_at_target`` false. The test photographs (``write_tests``) show the scenes without
the hand. Both writers take ``image_size=(width, height)`` (default 640 x 480).

Why this module is long (issue 11): a teacher style is self-contained on purpose: it was
written independently, from ``docs/teacher-styles.md`` alone, without reading the learner or
the other styles, and imports nothing from mirrorsim, so it repeats helpers (rendering,
grammar, listener) rather than share them; splitting it would tie it to the package.
"""

from __future__ import annotations

import itertools
import json
import math
import pathlib
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

NAME = "heldout"
DESCRIPTION = (
    "A courteous, long-winded teacher sits at the left or right side of a low kitchen table "
    "covered with a gingham cloth or a linen cloth woven with a thin grid, and reaches into the "
    "picture from that side edge, pointing with the index finger (sleeve, hand and shadow visible); the finger is 2-8 "
    "degrees off, aims at a wrong object 7 % of the time, and 5 % of the lines have no gesture. "
    "The camera stands low at the near edge and looks across the table at 30-36 degrees, so "
    "the picture has strong perspective, an out-of-focus cluttered kitchen wall along the top, "
    "and long soft shadows from a low late-afternoon sun. Objects are thick painted tokens: "
    "star, pentagon, heart, cross, flower, egg; red, orange, yellow, olive, teal, navy, "
    "magenta, brown; tiny/little, middling/medium, huge/large by real size. The teacher puts "
    "adjectives after the noun ('the star, the navy one, over here'; 'the thing which happens "
    "to be olive'), says 'on the left-hand side of', 'to the right of', 'behind', 'beyond', "
    "'further back than', 'in front of', 'close to', 'beside', 'alongside', under-specifies "
    "about one simple description in ten, and describes each scene two to four times."
)

# ----------------------------------------------------------------------------------------------
# The world and the words
# ----------------------------------------------------------------------------------------------

_COLOURS_RGB = {
    "red": (198, 30, 36),
    "orange": (238, 116, 20),
    "yellow": (240, 202, 34),
    "olive": (116, 122, 30),
    "teal": (0, 134, 128),
    "navy": (30, 42, 112),
    "magenta": (200, 28, 142),
    "brown": (112, 62, 30),
}
_SHAPES = ("star", "pentagon", "heart", "cross", "flower", "egg")
_SIZES = ("small", "medium", "large")
_SIZE_RADIUS_CM = {"small": 2.6, "medium": 3.9, "large": 5.7}
_SIZE_WORDS = {
    "large": ("huge", "large"),
    "medium": ("middling", "medium"),
    "small": ("tiny", "little"),
}
_RELATION_PHRASES = {
    "left": ("on the left-hand side of", "to the left of", "leftwards of"),
    "right": ("on the right-hand side of", "to the right of", "rightwards of"),
    "above": ("behind", "beyond", "further back than"),
    "below": ("in front of", "just in front of"),
    "near": ("close to", "beside", "alongside"),
}
_SPATIAL_WORDS = {
    "left": "left",
    "leftwards": "left",
    "right": "right",
    "rightwards": "right",
    "behind": "above",
    "beyond": "above",
    "back": "above",
    "front": "below",
    "close": "near",
    "beside": "near",
    "alongside": "near",
}
_GENERIC_NOUNS = ("thing", "object", "piece", "item")
_COLOUR_APPOSITIVES = ("the {c} one", "{c} in colour", "the one that is {c}")
_SIZE_APPOSITIVES = ("the {z} one", "{z} in size", "a rather {z} one")
_BOTH_APPOSITIVES = ("the {z} {c} one",)
_RELATIVE_CLAUSES = ("which is {a}", "which happens to be {a}", "that is {a}")
_SIMPLE_FRAMES = (
    "{np}, over here",
    "look at {np} here",
    "this here is {np}",
    "what I am pointing at is {np}",
    "now then, {np}",
    "and here we have {np}",
    "do take note of {np}, just here",
    "{np}, if you please",
    "over here, you see, is {np}",
)
_COMPLEX_FRAMES = (
    "{t}, which sits {r} {l}",
    "{t}, the one {r} {l}",
    "I mean {t} {r} {l}",
    "now then, {t}, which you will find {r} {l}",
    "{t} that is {r} {l}",
)
_COMMAND_FRAMES = (
    "would you be so kind as to pick up {np}",
    "please lift {np}, if you would",
    "kindly hand me {np}",
    "I should like you to take {np}",
    "do be a dear and fetch {np}",
)

_CONTENT = {}
for _c in _COLOURS_RGB:
    _CONTENT[_c] = ("colour", _c)
for _s in _SHAPES:
    _CONTENT[_s] = ("shape", _s)
for _z, _words in _SIZE_WORDS.items():
    for _w in _words:
        _CONTENT[_w] = ("size", _z)
for _w, _r in _SPATIAL_WORDS.items():
    _CONTENT[_w] = ("spatial", _r)

# Words other programs may use: the listener understands them, the teacher never says them.
_LISTENER_EXTRA = {
    "big": ("size", "large"),
    "small": ("size", "small"),
    "mid": ("size", "medium"),
    "green": ("colour", "green"),
    "blue": ("colour", "blue"),
    "purple": ("colour", "purple"),
    "pink": ("colour", "pink"),
    "grey": ("colour", "grey"),
    "gray": ("colour", "grey"),
    "white": ("colour", "white"),
    "black": ("colour", "black"),
    "circle": ("shape", "circle"),
    "square": ("shape", "square"),
    "triangle": ("shape", "triangle"),
    "rectangle": ("shape", "rectangle"),
    "above": ("spatial", "above"),
    "below": ("spatial", "below"),
    "under": ("spatial", "below"),
    "beneath": ("spatial", "below"),
    "near": ("spatial", "near"),
    "next": ("spatial", "near"),
    "nearby": ("spatial", "near"),
}

_TOKEN = re.compile(r"[a-z0-9']+")
_TAN30 = math.tan(math.radians(30.0))
_TAN_CLEAR = math.tan(math.radians(25.0))


def _tokens(text):
    """Lower-case words of `text` (split on anything not a letter, digit or apostrophe).

    Parameters
    ----------
    text : str
        An utterance.

    Returns
    -------
    list of str
        Its words.
    """
    return _TOKEN.findall(text.lower())


def _vocabulary():
    """Every word the teacher can produce, with its meaning.

    Returns
    -------
    dict
        ``{word: {"channel": str or None, "category": str or None}}``.
    """
    templates = (
        list(_GENERIC_NOUNS)
        + list(_COLOUR_APPOSITIVES)
        + list(_SIZE_APPOSITIVES)
        + list(_BOTH_APPOSITIVES)
        + list(_RELATIVE_CLAUSES)
        + list(_SIMPLE_FRAMES)
        + list(_COMPLEX_FRAMES)
        + list(_COMMAND_FRAMES)
        + ["the", "and rather"]
        + [p for ps in _RELATION_PHRASES.values() for p in ps]
    )
    words = set()
    for t in templates:
        words.update(_tokens(re.sub(r"\{[a-z]+\}", " ", t)))
    meanings = {w: {"channel": None, "category": None} for w in sorted(words)}
    for w, (channel, category) in _CONTENT.items():
        meanings[w] = {"channel": channel, "category": category}
    for w in meanings:
        if w in _CONTENT:
            continue
        if w in _LISTENER_EXTRA and _LISTENER_EXTRA[w][0] is not None:
            raise RuntimeError(f"template word {w!r} would carry a meaning")  # pragma: no cover
    return meanings


_MEANINGS = _vocabulary()
_RELATIONS = {p: r for r, ps in _RELATION_PHRASES.items() for p in ps}

# ----------------------------------------------------------------------------------------------
# Input checks
# ----------------------------------------------------------------------------------------------


def _check_n(n, lo=1, hi=100_000):
    """Check a count argument.

    Parameters
    ----------
    n : int
        The count.
    lo, hi : int
        Allowed range (inclusive).

    Returns
    -------
    int
        `n`.

    Raises
    ------
    ValueError
        When `n` is not an integer in ``[lo, hi]``.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not lo <= n <= hi:
        raise ValueError(f"n must be an integer from {lo} to {hi}, got {n!r}")
    return int(n)


def _check_seed(seed):
    """Check a seed argument.

    Parameters
    ----------
    seed : int
        A non-negative integer.

    Returns
    -------
    int
        `seed`.

    Raises
    ------
    ValueError
        When `seed` is not a non-negative integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _check_size(image_size):
    """Check an image size.

    Parameters
    ----------
    image_size : tuple of int
        ``(width, height)``, width from 160 to 4096, height from 120 to 4096.

    Returns
    -------
    tuple of int
        ``(width, height)``.

    Raises
    ------
    ValueError
        When `image_size` is not such a pair.
    """
    try:
        w, h = image_size
    except (TypeError, ValueError):
        raise ValueError(f"image_size must be a (width, height) pair, got {image_size!r}") from None
    ok = all(not isinstance(v, bool) and isinstance(v, (int, np.integer)) for v in (w, h))
    if not ok or not (160 <= w <= 4096 and 120 <= h <= 4096):
        raise ValueError(
            "image_size must be (width, height) with width 160-4096 and height "
            f"120-4096 pixels, got {image_size!r}"
        )
    return int(w), int(h)


def _check_out(out):
    """Make the output folder and its ``img`` subfolder.

    Parameters
    ----------
    out : str or os.PathLike
        The folder.

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    ValueError
        When `out` is not a path or names an existing file.
    """
    if not isinstance(out, (str, pathlib.PurePath)) or str(out) == "":
        raise ValueError(f"out must be a folder path (str or Path), got {out!r}")
    out = pathlib.Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out must be a folder, but {str(out)!r} is a file")
    (out / "img").mkdir(parents=True, exist_ok=True)
    return out


def _check_objects(objects):
    """Check the object list given to :func:`listen`.

    Parameters
    ----------
    objects : list of dict
        Each with ``"xy"`` (two finite numbers), ``"colour"``, ``"shape"``, ``"size"``.

    Returns
    -------
    numpy.ndarray, shape (K, 2)
        The objects' centroids.

    Raises
    ------
    ValueError
        When `objects` is not such a list.
    """
    if not isinstance(objects, (list, tuple)):
        raise ValueError(f"objects must be a list of object dicts, got {type(objects).__name__}")
    xy = np.zeros((len(objects), 2))
    for i, o in enumerate(objects):
        if not isinstance(o, dict):
            raise ValueError(f"objects[{i}] must be a dict, got {type(o).__name__}")
        for key in ("xy", "colour", "shape", "size"):
            if key not in o:
                raise ValueError(f"objects[{i}] lacks the key {key!r}")
        try:
            xy[i] = np.asarray(o["xy"], dtype=float).reshape(2)
        except (TypeError, ValueError):
            raise ValueError(f"objects[{i}]['xy'] must be two numbers, got {o['xy']!r}") from None
        if not np.all(np.isfinite(xy[i])):
            raise ValueError(f"objects[{i}]['xy'] must be finite, got {o['xy']!r}")
    return xy


# ----------------------------------------------------------------------------------------------
# The listener and the relations
# ----------------------------------------------------------------------------------------------


def _holds(relation, xy, t, lm):
    """Whether `relation` holds between object `t` and landmark `lm` (image plane).

    Parameters
    ----------
    relation : str
        ``left``, ``right``, ``above``, ``below`` or ``near``.
    xy : numpy.ndarray, shape (K, 2)
        Centroids in pixels (x right, y down).
    t, lm : int
        Indices of the target and the landmark.
    Returns
    -------
    bool
        True when the target's direction from the landmark is within 30 degrees of the
        relation's axis, or (``near``) the landmark is the target's nearest other object.
    """
    if t == lm:
        return False
    dx, dy = xy[t] - xy[lm]
    if relation == "left":
        return dx < 0 and abs(dy) <= _TAN30 * abs(dx)
    if relation == "right":
        return dx > 0 and abs(dy) <= _TAN30 * abs(dx)
    if relation == "above":
        return dy < 0 and abs(dx) <= _TAN30 * abs(dy)
    if relation == "below":
        return dy > 0 and abs(dx) <= _TAN30 * abs(dy)
    if relation == "near":
        d = np.hypot(*(xy - xy[t]).T)
        d[t] = np.inf
        return int(np.argmin(d)) == lm
    return False


def _clear(relation, xy, t, lm):
    """Whether `relation` holds clearly (the teacher's stricter test before saying it).

    Parameters
    ----------
    relation : str
        A relation category.
    xy : numpy.ndarray, shape (K, 2)
        Centroids.
    t, lm : int
        Target and landmark indices.

    Returns
    -------
    bool
        True when the direction is within 25 degrees of the axis, or the landmark is the
        nearest other object by a factor 1.3 over the second nearest.
    """
    if not _holds(relation, xy, t, lm):
        return False
    dx, dy = xy[t] - xy[lm]
    if relation in ("left", "right"):
        return abs(dy) <= _TAN_CLEAR * abs(dx)
    if relation in ("above", "below"):
        return abs(dx) <= _TAN_CLEAR * abs(dy)
    d = np.sort(np.delete(np.hypot(*(xy - xy[t]).T), t))
    return len(d) < 2 or d[1] >= 1.3 * d[0]


def _parse(words):
    """Attribute constraints stated by `words`.

    Parameters
    ----------
    words : list of str
        Words of a noun phrase.

    Returns
    -------
    dict
        ``{channel: set of categories}`` for the colour, shape and size channels.
    """
    stated = {}
    for w in words:
        meaning = _CONTENT.get(w) or _LISTENER_EXTRA.get(w)
        if meaning and meaning[0] in ("colour", "shape", "size"):
            stated.setdefault(meaning[0], set()).add(meaning[1])
    return stated


def _fits(obj, stated):
    """Whether `obj` has every stated attribute.

    Parameters
    ----------
    obj : dict
        An object with ``colour``, ``shape`` and ``size``.
    stated : dict
        Output of :func:`_parse`.

    Returns
    -------
    bool
        True when the object fits.
    """
    return all(cats == {obj[ch]} for ch, cats in stated.items())


def _resolve(objects, xy, utterance):
    """Indices of the objects that `utterance` fits.

    Parameters
    ----------
    objects : list of dict
        The scene's objects.
    xy : numpy.ndarray, shape (K, 2)
        Their centroids.
    utterance : str
        A description.

    Returns
    -------
    list of int
        The fitting objects (empty when the description states nothing).
    """
    words = _tokens(utterance)
    spatial = [
        i
        for i, w in enumerate(words)
        if (_CONTENT.get(w) or _LISTENER_EXTRA.get(w) or (None,))[0] == "spatial"
    ]
    if not spatial:
        stated = _parse(words)
        if not stated:
            return []
        return [k for k, o in enumerate(objects) if _fits(o, stated)]
    i = spatial[0]
    relation = (_CONTENT.get(words[i]) or _LISTENER_EXTRA.get(words[i]))[1]
    t_stated, l_stated = _parse(words[:i]), _parse(words[i + 1 :])
    if not l_stated:
        return []
    landmarks = [k for k, o in enumerate(objects) if _fits(o, l_stated)]
    return [
        k
        for k, o in enumerate(objects)
        if _fits(o, t_stated) and any(_holds(relation, xy, k, lm) for lm in landmarks)
    ]


def listen(objects, utterance):
    """The object that `utterance` singles out, by this teacher's own meanings.

    Parameters
    ----------
    objects : list of dict
        Objects of one scene, each with ``"xy"`` (pixel centroid), ``"colour"``, ``"shape"``
        and ``"size"`` (as in ``truth["scenes"]``).
    utterance : str
        A description in this teacher's vocabulary, any word order; the first spatial word
        splits it into the target phrase (before) and the landmark phrase (after). Common
        words of other programs ("big", "circle", "above", ...) are understood too.

    Returns
    -------
    int or None
        The index of the one object that fits every stated attribute (and stands in the
        relation to an object that fits the landmark's attributes), or None when none or
        several do.

    Raises
    ------
    ValueError
        When `objects` is not a list of object dicts or `utterance` is not a string.
    """
    xy = _check_objects(objects)
    if not isinstance(utterance, str):
        raise ValueError(f"utterance must be a string, got {type(utterance).__name__}")
    found = _resolve(objects, xy, utterance)
    return found[0] if len(found) == 1 else None


# ----------------------------------------------------------------------------------------------
# Language production
# ----------------------------------------------------------------------------------------------

_SUBSETS = [s for k in (1, 2, 3) for s in itertools.combinations(("colour", "shape", "size"), k)]


def _matching(objects, attrs):
    """Indices of objects with all attributes of `attrs`.

    Parameters
    ----------
    objects : list of dict
        Scene objects.
    attrs : dict
        ``{channel: category}``.

    Returns
    -------
    list of int
        Fitting objects.
    """
    return [k for k, o in enumerate(objects) if all(o[ch] == v for ch, v in attrs.items())]


def _subset_weight(subset):
    """The teacher's liking for naming the attribute set `subset`.

    Parameters
    ----------
    subset : tuple of str
        Channels.

    Returns
    -------
    float
        A positive weight (shape liked, size less).
    """
    w = {1: 1.0, 2: 0.8, 3: 0.35}[len(subset)]
    if "shape" in subset:
        w *= 1.7
    if "size" in subset:
        w *= 0.7
    return w


def _pick(rng, options, weights=None):
    """One of `options`, chosen by `rng`.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    options : sequence
        The options.
    weights : sequence of float, optional
        Unnormalised probabilities.

    Returns
    -------
    object
        The chosen option.
    """
    if weights is None:
        return options[int(rng.integers(len(options)))]
    p = np.asarray(weights, dtype=float)
    return options[int(rng.choice(len(options), p=p / p.sum()))]


def _describe_attrs(objects, t, rng, unique, prefer_minimal=True):
    """Choose which attributes of object `t` to name.

    Parameters
    ----------
    objects : list of dict
        Scene objects.
    t : int
        The object.
    rng : numpy.random.Generator
        Randomness.
    unique : bool
        True to single `t` out; False to under-specify when possible.
    prefer_minimal : bool
        Favour the fewest attributes that do the job.

    Returns
    -------
    dict or None
        ``{channel: category}``, or None when `unique` is asked and impossible.
    """
    o = objects[t]
    sets = [s for s in _SUBSETS if (_matching(objects, {c: o[c] for c in s}) == [t]) == unique]
    if not sets:
        return None
    weights = [_subset_weight(s) for s in sets]
    if prefer_minimal:
        m = min(len(s) for s in sets)
        weights = [w * (2.5 if len(s) == m else 1.0) for w, s in zip(weights, sets, strict=True)]
    chosen = _pick(rng, sets, weights)
    return {c: o[c] for c in chosen}


def _noun_phrase(attrs, rng):
    """A noun phrase in the teacher's register (adjectives after the noun).

    Parameters
    ----------
    attrs : dict
        ``{channel: category}`` to name; not empty.
    rng : numpy.random.Generator
        Randomness.

    Returns
    -------
    str
        E.g. "the star, the navy one" or "the thing which happens to be olive".
    """
    head = attrs.get("shape") or _pick(rng, _GENERIC_NOUNS)
    colour = attrs.get("colour")
    size = _pick(rng, _SIZE_WORDS[attrs["size"]]) if "size" in attrs else None
    if colour is None and size is None:
        return f"the {head}"
    if rng.random() < 0.55:
        if colour and size and rng.random() < 0.35:
            mods = [_pick(rng, _BOTH_APPOSITIVES).format(c=colour, z=size)]
        else:
            mods = []
            if colour:
                mods.append(_pick(rng, _COLOUR_APPOSITIVES).format(c=colour))
            if size:
                mods.append(_pick(rng, _SIZE_APPOSITIVES).format(z=size))
            if len(mods) == 2 and rng.random() < 0.5:
                mods.reverse()
        return f"the {head}, " + ", ".join(mods)
    adjs = [a for a in (colour, size) if a]
    if len(adjs) == 2 and rng.random() < 0.5:
        adjs.reverse()
    text = adjs[0] if len(adjs) == 1 else f"{adjs[0]} and rather {adjs[1]}"
    return f"the {head} " + _pick(rng, _RELATIVE_CLAUSES).format(a=text)


def _simple_utterance(objects, t, rng):
    """A simple description of object `t` (true of it; mostly singling it out).

    Parameters
    ----------
    objects : list of dict
        Scene objects.
    t : int
        The target.
    rng : numpy.random.Generator
        Randomness.

    Returns
    -------
    str
        The utterance.
    """
    attrs = None
    if rng.random() < 0.14:
        attrs = _describe_attrs(objects, t, rng, unique=False)
    if attrs is None:
        attrs = _describe_attrs(objects, t, rng, unique=True, prefer_minimal=rng.random() < 0.7)
    if attrs is None:
        attrs = _describe_attrs(objects, t, rng, unique=False)
    return _pick(rng, _SIMPLE_FRAMES).format(np=_noun_phrase(attrs, rng))


def _complex_utterance(objects, xy, t, rng):
    """A description of `t` by a relation to a landmark that singles `t` out.

    Parameters
    ----------
    objects : list of dict
        Scene objects.
    xy : numpy.ndarray, shape (K, 2)
        Their centroids.
    t : int
        The target.
    rng : numpy.random.Generator
        Randomness.

    Returns
    -------
    tuple or None
        ``(utterance, landmark index, relation)``, or None when no clear relation works.
    """
    pairs = [
        (lm, r) for lm in range(len(objects)) for r in _RELATION_PHRASES if _clear(r, xy, t, lm)
    ]
    order = rng.permutation(len(pairs))
    o = objects[t]
    for p in order[:6]:
        lm, rel = pairs[p]
        l_attrs = _describe_attrs(objects, lm, rng, unique=True)
        if l_attrs is None:
            continue
        sets = sorted(
            _SUBSETS, key=lambda s: len(s) + rng.random() * 1.5 - (0.6 if "shape" in s else 0.0)
        )
        for s in sets:
            t_attrs = {c: o[c] for c in s}
            text = _pick(rng, _COMPLEX_FRAMES).format(
                t=_noun_phrase(t_attrs, rng),
                r=_pick(rng, _RELATION_PHRASES[rel]),
                l=_noun_phrase(l_attrs, rng),
            )
            if _resolve(objects, xy, text) == [t]:
                return text, lm, rel
    return None


def _command(objects, t, rng, ambiguous):
    """A request about object `t` (may fit several objects).

    Parameters
    ----------
    objects : list of dict
        Scene objects.
    t : int
        The intended object.
    rng : numpy.random.Generator
        Randomness.
    ambiguous : bool
        True to name attributes that other objects share when possible.

    Returns
    -------
    str
        The request.
    """
    attrs = _describe_attrs(objects, t, rng, unique=not ambiguous)
    if attrs is None:
        attrs = _describe_attrs(objects, t, rng, unique=ambiguous)
    return _pick(rng, _COMMAND_FRAMES).format(np=_noun_phrase(attrs, rng))


# ----------------------------------------------------------------------------------------------
# The world: camera, table, objects
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Camera:
    """A pinhole camera over the table plane (world: x right, y away, z up, centimetres).

    Attributes
    ----------
    centre : numpy.ndarray, shape (3,)
        Optical centre.
    rot : numpy.ndarray, shape (3, 3)
        Rows: the image's right, down and forward directions in the world.
    focal : float
        Focal length in pixels.
    cx, cy : float
        Principal point.
    """

    centre: np.ndarray
    rot: np.ndarray
    focal: float
    cx: float
    cy: float

    def project(self, pts):
        """Project world points.

        Parameters
        ----------
        pts : numpy.ndarray, shape (N, 3)
            World points.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Pixel coordinates.
        """
        v = (np.asarray(pts, dtype=float) - self.centre) @ self.rot.T
        return np.stack(
            [self.cx + self.focal * v[:, 0] / v[:, 2], self.cy + self.focal * v[:, 1] / v[:, 2]],
            axis=1,
        )


def _sample_camera(rng, w, h):
    """A low tripod camera at the near edge of the table.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    w, h : int
        Image size.

    Returns
    -------
    _Camera
        The camera.
    """
    pitch = math.radians(rng.uniform(30.0, 36.0))
    yaw = math.radians(rng.uniform(-4.0, 4.0))
    roll = math.radians(rng.uniform(-2.5, 2.5))
    fwd = np.array([0.0, math.cos(pitch), -math.sin(pitch)])
    right = np.array([1.0, 0.0, 0.0])
    down = np.array([0.0, -math.sin(pitch), -math.cos(pitch)])
    cz, sz = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cz, sz, 0.0], [-sz, cz, 0.0], [0.0, 0.0, 1.0]])
    fwd, right, down = rz @ fwd, rz @ right, rz @ down
    right, down = (
        math.cos(roll) * right + math.sin(roll) * down,
        -math.sin(roll) * right + math.cos(roll) * down,
    )
    centre = np.array([rng.uniform(-3.0, 3.0), 0.0, rng.uniform(30.0, 36.0)])
    return _Camera(
        centre,
        np.stack([right, down, fwd]),
        0.94 * w,
        w / 2 + rng.uniform(-0.01, 0.01) * w,
        h / 2 + rng.uniform(-0.01, 0.01) * h,
    )


def _outline(shape):
    """The outline of a shape of unit area, counter-clockwise, y away from the camera.

    Parameters
    ----------
    shape : str
        One of the teacher's shapes.

    Returns
    -------
    numpy.ndarray, shape (M, 2)
        Polygon vertices.
    """
    if shape == "star":
        a = np.pi / 2 + np.arange(10) * np.pi / 5
        r = np.where(np.arange(10) % 2 == 0, 1.0, 0.45)
        p = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    elif shape == "pentagon":
        a = np.pi / 2 + np.arange(5) * 2 * np.pi / 5
        p = np.stack([np.cos(a), np.sin(a)], 1)
    elif shape == "heart":
        t = np.linspace(0, 2 * np.pi, 44, endpoint=False)
        p = np.stack(
            [
                16 * np.sin(t) ** 3,
                13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t),
            ],
            1,
        )
        p = p[::-1] / 17.0
    elif shape == "cross":
        a, b = 0.34, 1.0
        p = np.array(
            [
                [a, -b],
                [a, -a],
                [b, -a],
                [b, a],
                [a, a],
                [a, b],
                [-a, b],
                [-a, a],
                [-b, a],
                [-b, -a],
                [-a, -a],
                [-a, -b],
            ]
        )
    elif shape == "flower":
        t = np.linspace(0, 2 * np.pi, 54, endpoint=False)
        r = 0.5 + 0.5 * np.abs(np.cos(3 * t)) ** 0.7
        p = np.stack([r * np.cos(t), r * np.sin(t)], 1)
    elif shape == "egg":
        t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        y = np.sin(t)
        p = np.stack([0.74 * np.cos(t) * (1.0 - 0.16 * y), y], 1)
    else:  # pragma: no cover - internal
        raise ValueError(f"unknown shape {shape!r}")
    x, y = p[:, 0], p[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    if area < 0:
        p, area = p[::-1], -area
    return (p - p.mean(0)) / math.sqrt(area)


_OUTLINES = {s: _outline(s) for s in _SHAPES}
_ROTATION_DEG = {"star": 36, "pentagon": 36, "heart": 25, "cross": 20, "flower": 30, "egg": 180}


@dataclass(frozen=True)
class _Token:
    """One object in the world.

    Attributes
    ----------
    colour, shape, size : str
        Its categories.
    base : numpy.ndarray, shape (M, 2)
        Footprint polygon on the table (cm).
    height : float
        Thickness (cm).
    reach : float
        Footprint radius (cm).
    """

    colour: str
    shape: str
    size: str
    base: np.ndarray
    height: float
    reach: float


def _sample_tokens(rng, k):
    """Colours, shapes and sizes of `k` objects, no two the same in all three.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    k : int
        Number of objects.

    Returns
    -------
    list of tuple
        ``(colour, shape, size)``.
    """
    colours = list(rng.choice(list(_COLOURS_RGB), size=int(rng.integers(2, 5)), replace=False))
    shapes = list(rng.choice(_SHAPES, size=int(rng.integers(2, 5)), replace=False))
    out = []
    while len(out) < k:
        c = (
            str(colours[rng.integers(len(colours))])
            if rng.random() < 0.85
            else str(rng.choice(list(_COLOURS_RGB)))
        )
        s = (
            str(shapes[rng.integers(len(shapes))])
            if rng.random() < 0.85
            else str(rng.choice(_SHAPES))
        )
        z = _SIZES[int(rng.integers(3))]
        if (c, s, z) not in out:
            out.append((c, s, z))
    return out


def _place(rng, cam, w, h, horizon_y, k):
    """Place `k` tokens on the table without overlap, all inside the picture.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    cam : _Camera
        The camera.
    w, h : int
        Image size.
    horizon_y : float
        Lowest image row of the table's far edge.
    k : int
        Wanted number of objects (fewer when they do not fit).

    Returns
    -------
    list of _Token
        The objects.
    """
    attrs = _sample_tokens(rng, k)
    placed = []
    margin = 0.035 * w
    for c, s, z in attrs:
        r = _SIZE_RADIUS_CM[z]
        outline = _OUTLINES[s]
        for _ in range(200):
            ang = math.radians(rng.uniform(-_ROTATION_DEG[s], _ROTATION_DEG[s]))
            rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
            scale = r * math.sqrt(math.pi) * 0.8 * rng.uniform(0.95, 1.05)
            centre = np.array([rng.uniform(-30.0, 30.0), rng.uniform(27.0, 63.0)])
            base = outline @ rot.T * scale + centre
            reach = float(np.max(np.hypot(*(base - centre).T)))
            if any(np.hypot(*(centre - q.base.mean(0))) < reach + q.reach + 3.5 for q in placed):
                continue
            height = 0.16 * r + 0.5
            pts = np.concatenate(
                [np.c_[base, np.zeros(len(base))], np.c_[base, np.full(len(base), height)]]
            )
            uv = cam.project(pts)
            if (
                uv[:, 0].min() < margin
                or uv[:, 0].max() > w - margin
                or uv[:, 1].min() < horizon_y + margin
                or uv[:, 1].max() > h - margin
            ):
                continue
            placed.append(_Token(c, s, z, base, height, reach))
            break
    return placed


def _cloth(rng, kind, res=6.0):
    """A table cloth texture in cloth coordinates (x from -90 cm, y from -15 cm).

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    kind : int
        0: cream and dusty-blue gingham, 1: cream and sage gingham, 2: oatmeal linen with a thin grid.
    res : float
        Pixels per centimetre.

    Returns
    -------
    numpy.ndarray, shape (H, W, 3), uint8
        BGR texture.
    """
    wpx, hpx = int(180 * res), int(130 * res)
    x = (np.arange(wpx, dtype=np.float32) / res)[None, :]
    y = (np.arange(hpx, dtype=np.float32) / res)[:, None]
    if kind in (0, 1):
        period = 3.2 if kind == 0 else 2.4
        bx = ((x / period) % 1.0 < 0.5).astype(np.float32)
        by = ((y / period) % 1.0 < 0.5).astype(np.float32)
        light = np.array([226, 234, 238] if kind == 0 else [214, 230, 232], np.float32)
        dark = np.array([196, 170, 140] if kind == 0 else [150, 182, 160], np.float32)
        t = (0.5 * (bx + by))[..., None]
        tex = light * (1 - t) + dark * t
    else:
        stripe = 0.75 * ((x % 6.0) < 0.22) + 0.35 * ((y % 6.0) < 0.18) + 0.0 * y
        stripe = np.clip(stripe, 0.0, 1.0).astype(np.float32)
        base = np.array([176, 200, 214], np.float32)
        line = np.array([110, 120, 150], np.float32)
        tex = base * (1 - stripe[..., None]) + line * stripe[..., None]
    weave = rng.normal(0.0, 5.0, size=(hpx, wpx)).astype(np.float32)
    weave += 3.0 * np.sin(x * res * 1.3)[0][None, :] * np.sin(y * res * 1.1)
    folds = 1.0 + 0.035 * np.sin(x / 9.0 + rng.uniform(0, 6)) * np.cos(y / 13.0 + rng.uniform(0, 6))
    tex = (tex + weave[..., None]) * folds[..., None]
    tex = cv2.GaussianBlur(np.clip(tex, 0, 255).astype(np.uint8), (0, 0), 0.8)
    return tex


def _wall(rng, w, strip):
    """The out-of-focus kitchen wall with shelves, books and jars.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    w : int
        Image width.
    strip : int
        Height of the wall strip in pixels.

    Returns
    -------
    numpy.ndarray, shape (strip, w, 3), uint8
        BGR wall picture.
    """
    s = w / 640.0
    wall = np.array(_pick(rng, [(168, 196, 212), (176, 186, 180), (150, 170, 190)]), np.float32)
    grad = np.linspace(0.8, 1.05, strip, dtype=np.float32)[:, None, None]
    img = np.ascontiguousarray(np.broadcast_to(wall * grad, (strip, w, 3))).astype(np.uint8)
    shelf_y = int(strip * rng.uniform(0.35, 0.6))
    if rng.random() < 0.5:
        x0 = int(rng.uniform(0.05, 0.7) * w)
        cv2.rectangle(img, (x0, 0), (x0 + int(140 * s), int(shelf_y * 0.8)), (232, 240, 244), -1)
    cv2.rectangle(img, (0, shelf_y), (w, shelf_y + int(9 * s)), (52, 78, 104), -1)
    x = int(rng.uniform(0, 40) * s)
    while x < w:
        bw = int(rng.uniform(10, 26) * s)
        bh = int(rng.uniform(30, 60) * s)
        if rng.random() < 0.7:
            col = rng.uniform(60, 170, size=3)
            col = (col * 0.6 + col.mean() * 0.4).tolist()
            if rng.random() < 0.3:
                cv2.ellipse(
                    img, (x + bw, shelf_y - int(bh * 0.4)), (bw, int(bh * 0.4)), 0, 0, 360, col, -1
                )
            else:
                cv2.rectangle(img, (x, shelf_y - bh), (x + bw, shelf_y), col, -1)
        x += bw + int(rng.uniform(2, 30) * s)
    lower = int(shelf_y + 9 * s)
    cv2.rectangle(img, (0, lower), (w, strip), (90, 112, 130), -1)
    for _ in range(int(rng.integers(2, 6))):
        x0 = int(rng.uniform(0, w))
        cv2.rectangle(
            img,
            (x0, lower + int(8 * s)),
            (x0 + int(rng.uniform(20, 70) * s), strip),
            (70, 92, 110),
            -1,
        )
    return cv2.GaussianBlur(img, (0, 0), 3.5 * s)


@dataclass
class _Scene:
    """A rendered scene, before the hand and the camera effects.

    Attributes
    ----------
    img : numpy.ndarray, shape (h, w, 3), uint8
        The picture (BGR).
    ids : numpy.ndarray, shape (h, w), uint8
        1 + index of the visible object at each pixel, 0 elsewhere.
    table : numpy.ndarray, shape (h, w), uint8
        255 where the picture shows the table (shadows fall there), 0 on the wall.
    objects : list of dict
        Truth records: xy, bbox, colour, shape, size.
    shadow_shift : numpy.ndarray, shape (2,)
        Image offset of the hand's shadow.
    light_dir : numpy.ndarray, shape (2,)
        Image direction towards the light.
    side : str
        Which edge the teacher reaches in from ("left" or "right").
    gain : numpy.ndarray, shape (h, w, 3), uint8
        Vignetting times the camera's colour cast, times 200.
    sleeve : tuple
        Sleeve colour (BGR).
    """

    img: np.ndarray
    ids: np.ndarray
    table: np.ndarray
    objects: list
    shadow_shift: np.ndarray
    light_dir: np.ndarray
    side: str
    gain: np.ndarray
    sleeve: tuple


def _visible(ids, k_objects, offset=1):
    """Centroid and bounding box of each object's visible pixels.

    Parameters
    ----------
    ids : numpy.ndarray, shape (h, w)
        Object id buffer.
    k_objects : int
        Number of objects.
    offset : int
        Id of object 0.

    Returns
    -------
    list of tuple
        ``(xy, bbox, n_pixels)`` per object; xy and bbox are None for an unseen object.
    """
    out = []
    ys_all, xs_all = np.nonzero(ids)
    vals = ids[ys_all, xs_all]
    for k in range(k_objects):
        sel = vals == k + offset
        ys, xs = ys_all[sel], xs_all[sel]
        if len(xs) == 0:
            out.append((None, None, 0))
            continue
        out.append(
            (
                [round(float(xs.mean()), 1), round(float(ys.mean()), 1)],
                [float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)],
                len(xs),
            )
        )
    return out


def _render_scene(rng, w, h, assets):
    """Make and render one scene.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    w, h : int
        Image size.
    assets : dict
        Per-corpus textures (``"cloths"``).

    Returns
    -------
    _Scene
        The scene.
    """
    cam = _sample_camera(rng, w, h)
    y_far = rng.uniform(86.0, 98.0)
    edge = cam.project(np.array([[-150.0, y_far, 0.0], [150.0, y_far, 0.0]]))
    horizon = float(edge[:, 1].max())
    tokens = []
    while len(tokens) < 3:
        tokens = _place(rng, cam, w, h, horizon, int(rng.choice([3, 4, 4, 5, 5, 6])))

    # table cloth through the plane's homography, below the wall
    table_pts = np.array([[-40.0, 30.0], [40.0, 30.0], [40.0, 80.0], [-40.0, 80.0]])
    img_pts = cam.project(np.c_[table_pts, np.zeros(4)])
    h_img_table = cv2.getPerspectiveTransform(
        table_pts.astype(np.float32), img_pts.astype(np.float32)
    )
    phi = math.radians(rng.uniform(-8.0, 8.0))
    res = 6.0
    off = rng.uniform(-3.0, 3.0, size=2)
    a_tex = np.array(
        [
            [res * math.cos(phi), -res * math.sin(phi), res * (90 + off[0])],
            [res * math.sin(phi), res * math.cos(phi), res * (15 + off[1])],
            [0.0, 0.0, 1.0],
        ]
    )
    cloth = assets["cloths"][int(rng.integers(len(assets["cloths"])))]
    img = cv2.warpPerspective(
        cloth,
        h_img_table @ np.linalg.inv(a_tex),
        (w, h),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )
    strip = min(h, int(math.ceil(horizon)) + 4)
    table = np.full((h, w), 255, np.uint8)
    if strip > 0:
        wall = _wall(rng, w, strip)
        mask = np.zeros((strip, w), np.uint8)
        e = np.round(edge * 16).astype(np.int32)
        poly = np.array([[-16 * w, -16], [17 * w, -16], e[1], e[0]], np.int32)
        cv2.fillPoly(mask, [poly], 255, cv2.LINE_AA, shift=4)
        table[:strip] = 255 - mask
        a = (mask.astype(np.float32) / 255.0)[..., None]
        top = img[:strip].astype(np.float32)
        img[:strip] = (wall * a + top * (1 - a)).astype(np.uint8)
        cv2.line(
            img,
            tuple(e[0]),
            tuple(e[1]),
            (40, 52, 66),
            max(1, int(3 * w / 640)),
            cv2.LINE_AA,
            shift=4,
        )

    # light and shadows
    az = rng.uniform(0, 2 * np.pi)
    elev = math.radians(rng.uniform(12.0, 26.0))
    lxy = np.array([math.cos(az), math.sin(az)])
    shadow = np.zeros((h, w), np.uint8)
    contact = np.zeros((h, w), np.uint8)
    for tok in tokens:
        n = len(tok.base)
        b = cam.project(np.c_[tok.base, np.zeros(n)])
        sb = cam.project(np.c_[tok.base - tok.height / math.tan(elev) * lxy, np.zeros(n)])
        bi = np.round(b * 16).astype(np.int32)
        si = np.round(sb * 16).astype(np.int32)
        cv2.fillPoly(shadow, [bi, si], 255, cv2.LINE_8, shift=4)
        for i in range(n):
            j = (i + 1) % n
            cv2.fillConvexPoly(
                shadow, np.array([bi[i], bi[j], si[j], si[i]]), 255, cv2.LINE_8, shift=4
            )
        cv2.fillPoly(contact, [bi], 255, cv2.LINE_8, shift=4)
    s = w / 640.0
    ys, xs = np.nonzero(shadow[::4, ::4])
    if len(xs):
        pad = int(16 * s) + 4
        x0, x1 = max(4 * xs.min() - pad, 0), min(4 * xs.max() + pad, w)
        y0, y1 = max(4 * ys.min() - pad, 0), min(4 * ys.max() + pad, h)
        shadow[y0:y1, x0:x1] = cv2.GaussianBlur(shadow[y0:y1, x0:x1], (0, 0), 3.2 * s)
        contact[y0:y1, x0:x1] = cv2.GaussianBlur(contact[y0:y1, x0:x1], (0, 0), 1.6 * s)
    centre = cam.project(np.array([[0.0, 45.0, 0.0], [lxy[0], 45.0 + lxy[1], 0.0]]))
    ld = centre[1] - centre[0]
    ld /= np.linalg.norm(ld) + 1e-9
    yy, xx = assets["grid"]  # a coarse grid: the light pool is smooth
    pool = 1.0 + 0.10 * (((xx - w / 2) * ld[0] + (yy - h / 2) * ld[1]) / (0.5 * w))
    pool = cv2.resize(
        np.clip(pool * 200.0, 0, 255).astype(np.uint8), (w, h), interpolation=cv2.INTER_LINEAR
    )
    dark = cv2.addWeighted(shadow, -0.52, contact, -0.30, 255.0)
    shade = cv2.multiply(dark, pool, scale=1.0 / 200.0)
    img = cv2.multiply(img, cv2.merge([shade, shade, shade]), scale=1.0 / 255.0)

    # the tokens, far to near
    ids = np.zeros((h, w), np.uint8)
    depth = [float((np.r_[t.base.mean(0), 0.0] - cam.centre) @ cam.rot[2]) for t in tokens]
    cam_xy = cam.centre[:2]
    for k in np.argsort(depth)[::-1]:
        tok = tokens[k]
        rgb = np.array(_COLOURS_RGB[tok.colour], np.float32)[::-1]
        n = len(tok.base)
        b = cam.project(np.c_[tok.base, np.zeros(n)])
        t = cam.project(np.c_[tok.base, np.full(n, tok.height)])
        bi = np.round(b * 16).astype(np.int32)
        ti = np.round(t * 16).astype(np.int32)
        nxt = np.roll(tok.base, -1, axis=0)
        edge_v = nxt - tok.base
        normal = np.stack([edge_v[:, 1], -edge_v[:, 0]], 1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
        mid = 0.5 * (tok.base + nxt)
        facing = np.einsum("ij,ij->i", normal, cam_xy - mid) > 0
        bright = 0.42 + 0.55 * np.maximum(0.0, normal @ lxy) * math.cos(elev)
        dist = np.hypot(*(mid - cam_xy).T)
        for i in sorted(np.flatnonzero(facing), key=lambda e: -dist[e]):
            j = (i + 1) % n
            quad = np.array([bi[i], bi[j], ti[j], ti[i]])
            bright_i = float(bright[i])
            cv2.fillConvexPoly(img, quad, (rgb * bright_i).tolist(), cv2.LINE_8, shift=4)
            cv2.fillConvexPoly(ids, quad, int(k + 1), cv2.LINE_8, shift=4)
        x0, y0 = np.floor(t.min(0)).astype(int) - 1
        x1, y1 = np.ceil(t.max(0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        m = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(m, [ti - np.array([x0, y0]) * 16], 255, cv2.LINE_AA, shift=4)
        gy, gx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        c = t.mean(0)
        rad = max(1.0, float(np.max(np.hypot(*(t - c).T))))
        top_b = 0.80 + 0.25 * math.sin(elev)
        g = top_b * (1.0 + 0.09 * ((gx - c[0]) * ld[0] + (gy - c[1]) * ld[1]) / rad)
        # a soft sheen of the paint towards the light
        hx, hy = c[0] + 0.35 * rad * ld[0], c[1] + 0.35 * rad * ld[1]
        sheen = np.exp(-((gx - hx) ** 2 + (gy - hy) ** 2) / (2 * (0.45 * rad) ** 2))
        col = rgb[None, None, :] * g[..., None] + (38.0 * sheen)[..., None]
        a = (m.astype(np.float32) / 255.0)[..., None]
        roi = img[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = np.clip(roi * (1 - a) + col * a, 0, 255).astype(np.uint8)
        cv2.fillPoly(
            ids[y0:y1, x0:x1], [ti - np.array([x0, y0]) * 16], int(k + 1), cv2.LINE_8, shift=4
        )
        rim = np.clip(rgb * 1.25 + 25, 0, 255).tolist()
        cv2.polylines(img, [ti], True, rim, 1, cv2.LINE_AA, shift=4)

    vis = _visible(ids, len(tokens))
    objects = [
        {
            "xy": xy,
            "bbox": bb,
            "colour": tok.colour,
            "shape": tok.shape,
            "size": tok.size,
            "_pixels": npx,
        }
        for tok, (xy, bb, npx) in zip(tokens, vis, strict=True)
    ]
    arm_height = 12.0
    shift = -ld * arm_height / math.tan(elev) * 0.9 * assets["px_per_cm"]
    norm = np.linalg.norm(shift)
    if norm > 0.08 * w:
        shift *= 0.08 * w / norm
    side = (
        assets["side"] if rng.random() < 0.85 else ("right" if assets["side"] == "left" else "left")
    )
    cast = np.array([rng.uniform(0.95, 1.05), 1.0, rng.uniform(0.95, 1.05)], np.float32)
    gain = cv2.merge([cv2.convertScaleAbs(assets["vig"], alpha=200.0 * float(c)) for c in cast])
    sleeve = _pick(rng, [(62, 60, 58), (130, 98, 70), (150, 170, 182), (60, 80, 50)])
    return _Scene(img, ids, table, objects, shift, ld, side, gain, sleeve)


# ----------------------------------------------------------------------------------------------
# The pointing hand and the camera's effects
# ----------------------------------------------------------------------------------------------


def _rot(v, deg):
    """Rotate a 2-vector.

    Parameters
    ----------
    v : numpy.ndarray, shape (2,)
        The vector.
    deg : float
        Angle in degrees (positive turns x towards y).

    Returns
    -------
    numpy.ndarray, shape (2,)
        The rotated vector.
    """
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _exit_point(p, d, w, h):
    """Where the ray from `p` along `d` leaves the image, and through which edge.

    Parameters
    ----------
    p : numpy.ndarray, shape (2,)
        Start inside the image.
    d : numpy.ndarray, shape (2,)
        Unit direction.
    w, h : int
        Image size.

    Returns
    -------
    tuple
        ``(point, edge)`` with edge "left", "right", "top" or "bottom".
    """
    best = (np.inf, "left")
    for t, e in (
        ((0 - p[0]) / d[0] if d[0] < 0 else np.inf, "left"),
        ((w - p[0]) / d[0] if d[0] > 0 else np.inf, "right"),
        ((0 - p[1]) / d[1] if d[1] < 0 else np.inf, "top"),
        ((h - p[1]) / d[1] if d[1] > 0 else np.inf, "bottom"),
    ):
        if t < best[0]:
            best = (t, e)
    return p + best[0] * d, best[1]


def _plan_arm(rng, scene, aim, w, h):
    """Choose the fingertip and the pointing direction for a gesture at object `aim`.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    scene : _Scene
        The scene.
    aim : int
        The object pointed at.
    w, h : int
        Image size.

    Returns
    -------
    tuple
        ``(tip, direction)``: the fingertip (pixels) and the finger's unit direction.
    """
    s = w / 640.0
    xy = np.array([o["xy"] for o in scene.objects])
    target = xy[aim]
    bb = scene.objects[aim]["bbox"]
    radius = 0.5 * math.hypot(bb[2] - bb[0], bb[3] - bb[1])
    noise = rng.uniform(2.0, 8.0) * (1 if rng.random() < 0.5 else -1)
    best, best_cost = None, np.inf
    for trial in range(14):
        side = scene.side if trial < 10 else ("right" if scene.side == "left" else "left")
        a = rng.uniform(-48.0, 52.0)
        d0 = np.array([math.cos(math.radians(a)), math.sin(math.radians(a))])
        if side == "right":
            d0[0] = -d0[0]
        gap = radius * 0.6 + rng.uniform(18.0, 50.0) * s
        tip = target - d0 * gap
        d = _rot(d0, noise)
        if not (4 * s < tip[0] < w - 4 * s and 4 * s < tip[1] < h - 4 * s):
            continue
        end, edge = _exit_point(tip, -d, w, h)
        cost = 0.0 if edge == side else (0.6 if edge == "bottom" else 3.0)
        wrist = tip - d * 80 * s
        if not (0 < wrist[0] < w and 0 < wrist[1] < h):
            cost += 2.5
        cost += 0.4 * (trial >= 10)
        seg = end - tip
        seg_len2 = float(seg @ seg) + 1e-9
        for k, o in enumerate(scene.objects):
            if k == aim:
                continue
            q = xy[k] - tip
            u = np.clip((q @ seg) / seg_len2, 0.0, 1.0)
            dist = np.linalg.norm(q - u * seg)
            ob = o["bbox"]
            if dist < 0.5 * math.hypot(ob[2] - ob[0], ob[3] - ob[1]) + 34 * s:
                cost += 1.0
        cost += 0.01 * rng.random()
        if cost < best_cost:
            best, best_cost = (tip, d), cost
    if best is None:
        d = np.array([1.0, 0.0]) if target[0] > w / 2 else np.array([-1.0, 0.0])
        d = -d
        best = (target - d * (radius * 0.6 + 20 * s), _rot(d, noise))
    return best


def _arm_strokes(tip, d, w, h):
    """The hand and arm as strokes: (kind, geometry, width, tone).

    Parameters
    ----------
    tip : numpy.ndarray, shape (2,)
        Fingertip.
    d : numpy.ndarray, shape (2,)
        Finger direction (unit).
    w, h : int
        Image size.

    Returns
    -------
    list of tuple
        Strokes in drawing order; kind is "line" (two points) or "ellipse" (centre, axes,
        angle); tone is "sleeve", "skin", "skin_dark", "nail".
    """
    s = w / 640.0
    perp = np.array([-d[1], d[0]])
    knuckle = tip - d * 40 * s
    wrist = knuckle - d * 34 * s
    d2 = _rot(d, 8.0 if d[0] > 0 else -8.0)
    cuff = wrist - d2 * 46 * s
    end, _ = _exit_point(cuff, -d2, w, h)
    end = end - d2 * 60 * s
    ang = math.degrees(math.atan2(d[1], d[0]))
    palm_c = 0.5 * (knuckle + wrist)
    return [
        ("line", (wrist, cuff - d2 * 4 * s), 40 * s, "skin"),
        ("line", (cuff, end), 56 * s, "sleeve"),
        ("ellipse", (palm_c, (24 * s, 21 * s), ang), 0, "skin"),
        ("ellipse", (knuckle - d * 6 * s + perp * 12 * s, (16 * s, 11 * s), ang), 0, "skin_dark"),
        ("line", (palm_c - perp * 16 * s, knuckle - perp * 12 * s + d * 4 * s), 11 * s, "skin"),
        ("line", (knuckle, tip), 11 * s, "skin"),
        ("ellipse", (tip - d * 4 * s, (4 * s, 3 * s), ang), 0, "nail"),
    ]


def _draw_strokes(img, strokes, colours, thin=1.0):
    """Draw arm strokes.

    Parameters
    ----------
    img : numpy.ndarray
        Image (colour or single channel), drawn in place.
    strokes : list of tuple
        From :func:`_arm_strokes`.
    colours : dict
        Tone name to colour (a tuple or an int).
    thin : float
        Factor on the widths.

    Returns
    -------
    None
    """
    aa = cv2.LINE_AA if img.ndim == 3 else cv2.LINE_8
    for kind, geom, width, tone in strokes:
        col = colours[tone]
        if kind == "line":
            p, q = (np.round(np.asarray(v) * 16).astype(int) for v in geom)
            cv2.line(
                img,
                tuple(int(x) for x in p),
                tuple(int(x) for x in q),
                col,
                max(1, int(round(width * thin))),
                aa,
                shift=4,
            )
        else:
            c, axes, ang = geom
            cv2.ellipse(
                img,
                (int(round(c[0] * 16)), int(round(c[1] * 16))),
                (max(1, int(axes[0] * thin * 16)), max(1, int(axes[1] * thin * 16))),
                ang,
                0,
                360,
                col,
                -1,
                aa,
                shift=4,
            )


def _finish(img, gain, noise_bank, rng):
    """The camera's effects: lens softness, vignetting, colour cast, sensor noise.

    Parameters
    ----------
    img : numpy.ndarray, shape (h, w, 3), uint8
        The picture.
    gain : numpy.ndarray, shape (h, w, 3), uint8
        Vignetting and colour cast, times 200.
    noise_bank : numpy.ndarray, shape (2h, 2w, 3), int16
        Sensor noise to crop from.
    rng : numpy.random.Generator
        Randomness.

    Returns
    -------
    numpy.ndarray, shape (h, w, 3), uint8
        The photograph.
    """
    h, w = img.shape[:2]
    soft = cv2.GaussianBlur(img, (3, 3), 0.6)
    out = cv2.multiply(soft, gain, scale=1.0 / 200.0).astype(np.int16)
    oy, ox = int(rng.integers(h)), int(rng.integers(w))
    out += noise_bank[oy : oy + h, ox : ox + w]
    np.clip(out, 0, 255, out=out)
    return out.astype(np.uint8)


def _assets(rng, w, h):
    """Per-corpus things: cloths, vignetting, noise, the teacher's side and skin.

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    w, h : int
        Image size.

    Returns
    -------
    dict
        The assets.
    """
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    grid = (yy[::8, ::8].copy(), xx[::8, ::8].copy())
    r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
    vig = (1.0 - 0.22 * r2 / 2.0).astype(np.float32)
    lum = rng.standard_normal((2 * h, 2 * w), dtype=np.float32)
    chroma = rng.standard_normal((2 * h, 2 * w, 3), dtype=np.float32)
    noise = cv2.GaussianBlur(3.0 * lum[..., None] + 1.4 * chroma, (0, 0), 0.55)
    skin = _pick(rng, [(150, 180, 224), (120, 150, 200), (80, 112, 160), (60, 82, 120)])
    return {
        "cloths": [_cloth(rng, k) for k in range(3)],
        "vig": vig,
        "noise": np.round(noise).astype(np.int16),
        "grid": grid,
        "side": "left" if rng.random() < 0.5 else "right",
        "skin": skin,
        "px_per_cm": 0.94 * w / 60.0,
    }


def _photograph(rng, scene, assets, aim):
    """The scene photographed with the hand pointing at `aim` (or without a hand).

    Parameters
    ----------
    rng : numpy.random.Generator
        Randomness.
    scene : _Scene
        The scene.
    assets : dict
        From :func:`_assets`.
    aim : int or None
        Object pointed at; None for no gesture.

    Returns
    -------
    tuple
        ``(image, objects, pointing)``: the photograph, the truth records of its objects
        (visible centroids with the hand in the picture) and ``{"origin", "direction"}`` or
        None.
    """
    h, w = scene.ids.shape
    if aim is None:
        return (
            _finish(scene.img, scene.gain, assets["noise"], rng),
            [_public(o) for o in scene.objects],
            None,
        )
    for _ in range(4):
        tip, d = _plan_arm(rng, scene, aim, w, h)
        strokes = _arm_strokes(tip, d, w, h)
        ids = scene.ids.copy()
        _draw_strokes(ids, strokes, {"skin": 255, "skin_dark": 255, "sleeve": 255, "nail": 255})
        vis = _visible(ids, len(scene.objects))
        if all(n >= 0.6 * o["_pixels"] for (_, _, n), o in zip(vis, scene.objects, strict=True)):
            break
    else:  # no way in without hiding an object: the teacher only talks this time
        return _photograph(rng, scene, assets, None)
    img = scene.img.copy()
    sh = np.zeros((h, w), np.uint8)
    moved = [
        (
            kind,
            (
                (geom[0] + scene.shadow_shift, geom[1] + scene.shadow_shift)
                if kind == "line"
                else (geom[0] + scene.shadow_shift,) + geom[1:]
            ),
            width,
            tone,
        )
        for kind, geom, width, tone in strokes
    ]
    _draw_strokes(sh, moved, {"skin": 255, "skin_dark": 255, "sleeve": 255, "nail": 255})
    pts = np.array(
        [
            p
            for kind, geom, _, _ in moved
            for p in ((geom[0], geom[1]) if kind == "line" else (geom[0],))
        ]
    )
    pad = int(60 * w / 640.0)
    x0, y0 = np.maximum(np.floor(pts.min(0)).astype(int) - pad, 0)
    x1, y1 = np.minimum(np.ceil(pts.max(0)).astype(int) + pad, [w, h])
    if x1 > x0 and y1 > y0:
        sh[y0:y1, x0:x1] = cv2.multiply(
            cv2.GaussianBlur(sh[y0:y1, x0:x1], (0, 0), 6.0 * w / 640.0),
            scene.table[y0:y1, x0:x1],
            scale=1.0 / 255.0,
        )
        sh[ids == 255] = 0
        roi = img[y0:y1, x0:x1]
        dark = 1.0 - 0.32 * sh[y0:y1, x0:x1].astype(np.float32) / 255.0
        img[y0:y1, x0:x1] = (roi * dark[..., None]).astype(np.uint8)
    skin = np.array(assets["skin"], np.float32)
    sleeve = np.array(scene.sleeve, np.float32)
    ld = scene.light_dir
    off = np.r_[ld * 5 * w / 640.0]
    base = {
        "skin": tuple((skin * 0.72).tolist()),
        "skin_dark": tuple((skin * 0.62).tolist()),
        "sleeve": tuple((sleeve * 0.7).tolist()),
        "nail": tuple((skin * 0.72).tolist()),
    }
    _draw_strokes(img, strokes, base)
    lit = [
        (
            kind,
            ((geom[0] + off, geom[1] + off) if kind == "line" else (geom[0] + off,) + geom[1:]),
            width,
            tone,
        )
        for kind, geom, width, tone in strokes
    ]
    _draw_strokes(
        img,
        lit,
        {
            "skin": tuple(skin.tolist()),
            "skin_dark": tuple((skin * 0.86).tolist()),
            "sleeve": tuple(sleeve.tolist()),
            "nail": tuple(np.clip(skin * 1.15 + 20, 0, 255).tolist()),
        },
        thin=0.7,
    )
    photo = _finish(img, scene.gain, assets["noise"], rng)
    objects = [
        dict(_public(o), xy=xy, bbox=bb) for o, (xy, bb, _) in zip(scene.objects, vis, strict=True)
    ]
    pointing = {
        "origin": [round(float(tip[0]), 1), round(float(tip[1]), 1)],
        "direction": [round(float(d[0]), 4), round(float(d[1]), 4)],
    }
    return photo, objects, pointing


def _public(obj):
    """An object's truth record without private fields.

    Parameters
    ----------
    obj : dict
        A scene object record.

    Returns
    -------
    dict
        The record without keys that start with an underscore.
    """
    return {k: v for k, v in obj.items() if not k.startswith("_")}


class _Writer:
    """Writes PNG files on two background threads (OpenCV releases the GIL while encoding).

    Use as a context manager; leaving it waits for every file and re-raises a failure.
    """

    def __init__(self):
        """Start the two writer threads."""
        self._pool = ThreadPoolExecutor(max_workers=2)
        self._pending = []

    def write(self, path, img):
        """Queue one PNG.

        Parameters
        ----------
        path : pathlib.Path
            File.
        img : numpy.ndarray
            BGR image (not changed afterwards by the caller).

        Returns
        -------
        None
        """
        self._pending.append(self._pool.submit(_write_png, path, img))
        while len(self._pending) > 8:
            self._pending.pop(0).result()

    def __enter__(self):
        """Enter the context.

        Returns
        -------
        _Writer
            This writer.
        """
        return self

    def __exit__(self, *exc):
        """Wait for every queued file; a failed write is raised here.

        Parameters
        ----------
        *exc : tuple
            The exception in flight, if any (not suppressed).

        Returns
        -------
        bool
            False.
        """
        try:
            for f in self._pending:
                f.result()
        finally:
            self._pool.shutdown(wait=True)
        return False


def _write_png(path, img):
    """Write a PNG with OpenCV.

    Parameters
    ----------
    path : pathlib.Path
        File.
    img : numpy.ndarray
        BGR image.

    Returns
    -------
    None

    Raises
    ------
    OSError
        When the file cannot be written.
    """
    params = [
        cv2.IMWRITE_PNG_COMPRESSION,
        1,
        cv2.IMWRITE_PNG_STRATEGY,
        cv2.IMWRITE_PNG_STRATEGY_RLE,
    ]
    if not cv2.imwrite(str(path), img, params):
        raise OSError(f"could not write {path}")


# ----------------------------------------------------------------------------------------------
# The interface
# ----------------------------------------------------------------------------------------------


def write_corpus(out, n=270, seed=0, *, image_size=(640, 480)):
    """Write a training corpus of `n` pointed-at descriptions.

    Parameters
    ----------
    out : str or os.PathLike
        Folder to write into (made if missing): ``corpus.jsonl``, ``truth.json`` and
        ``img/0001.png`` ...
    n : int, default 270
        Number of utterances (1 to 100000).
    seed : int, default 0
        Seed of the corpus.
    image_size : tuple of int, default (640, 480)
        ``(width, height)`` of the photographs.

    Returns
    -------
    dict
        ``{"corpus": Path, "truth": Path, "images": Path}``.

    Raises
    ------
    ValueError
        On a bad `out`, `n`, `seed` or `image_size`.
    """
    n, seed = _check_n(n), _check_seed(seed)
    w, h = _check_size(image_size)
    out = _check_out(out)
    rng = np.random.default_rng([seed, 8])
    assets = _assets(rng, w, h)
    lines, truth_lines, scenes = [], {}, {}
    i = 0
    with _Writer() as writer:
        while i < n:
            scene = _render_scene(rng, w, h, assets)
            k = len(scene.objects)
            m = min(int(rng.integers(2, 5)), k, n - i)
            for t in rng.permutation(k)[:m]:
                t = int(t)
                i += 1
                u = rng.random()
                if u < 0.05:
                    aim = None
                elif u < 0.12:
                    aim = int(_pick(rng, [j for j in range(k) if j != t]))
                else:
                    aim = t
                # the words are chosen for the photograph (the hand may shift a centroid)
                photo, objects, pointing = _photograph(rng, scene, assets, aim)
                xy = np.array([o["xy"] for o in objects])
                complex_ = rng.random() < 0.35 and _complex_utterance(objects, xy, t, rng)
                if complex_:
                    text, lm, rel = complex_
                else:
                    text, lm, rel = _simple_utterance(objects, t, rng), None, None
                name = f"img/{i:04d}.png"
                writer.write(out / name, photo)
                line = {"image": name, "utterance": text}
                if pointing is not None:
                    line["pointing"] = pointing
                lines.append(line)
                scenes[name] = objects
                truth_lines[str(i)] = {
                    "kind": "complex" if lm is not None else "simple",
                    "target_xy": objects[t]["xy"],
                    "landmark_xy": objects[lm]["xy"] if lm is not None else None,
                    "relation": rel,
                    "pointed_at_target": pointing is not None and aim == t,
                }
    corpus = out / "corpus.jsonl"
    with open(corpus, "w", encoding="utf-8") as f:
        for line in lines:
            f.write(json.dumps(line) + "\n")
    truth = out / "truth.json"
    with open(truth, "w", encoding="utf-8") as f:
        json.dump(
            {
                "style": NAME,
                "meanings": _MEANINGS,
                "relations": _RELATIONS,
                "lines": truth_lines,
                "scenes": scenes,
            },
            f,
        )
    return {"corpus": corpus, "truth": truth, "images": out / "img"}


def write_tests(out, n=200, seed=1, *, image_size=(640, 480)):
    """Write `n` test items on new scenes: simple, complex and command.

    Parameters
    ----------
    out : str or os.PathLike
        Folder to write into (made if missing): ``tests.jsonl`` and ``img/t0001.png`` ...
        (one photograph per scene, without a hand; several items share it).
    n : int, default 200
        Number of items (1 to 100000).
    seed : int, default 1
        Seed of the tests (scenes differ from a corpus of the same seed).
    image_size : tuple of int, default (640, 480)
        ``(width, height)`` of the photographs.

    Returns
    -------
    pathlib.Path
        The ``tests.jsonl`` file.

    Raises
    ------
    ValueError
        On a bad `out`, `n`, `seed` or `image_size`.
    """
    n, seed = _check_n(n), _check_seed(seed)
    w, h = _check_size(image_size)
    out = _check_out(out)
    rng = np.random.default_rng([seed, 9])
    assets = _assets(rng, w, h)
    items, n_scene = [], 0
    with _Writer() as writer:
        while len(items) < n:
            scene = _render_scene(rng, w, h, assets)
            n_scene += 1
            name = f"img/t{n_scene:04d}.png"
            photo = _finish(scene.img, scene.gain, assets["noise"], rng)
            writer.write(out / name, photo)
            objs = [_public(o) for o in scene.objects]
            xy = np.array([o["xy"] for o in objs])
            k = len(objs)
            for t in rng.permutation(k)[: min(int(rng.integers(3, 6)), k, n - len(items))]:
                t = int(t)
                u = rng.random()
                item = None
                if u < 0.35:
                    made = _complex_utterance(objs, xy, t, rng)
                    if made:
                        text, lm, _ = made
                        item = ("complex", text, xy[lm].tolist())
                elif u < 0.6:
                    text = _command(objs, t, rng, ambiguous=rng.random() < 0.65)
                    item = ("command", text, None)
                if item is None:
                    attrs = _describe_attrs(objs, t, rng, unique=True)
                    text = _pick(rng, _SIMPLE_FRAMES).format(np=_noun_phrase(attrs, rng))
                    item = ("simple", text, None)
                kind, text, lxy = item
                items.append(
                    {
                        "image": name,
                        "kind": kind,
                        "utterance": text,
                        "target_xy": objs[t]["xy"],
                        "landmark_xy": lxy,
                        "objects": objs,
                        "matching": _resolve(objs, xy, text),
                    }
                )
    path = out / "tests.jsonl"
    with open(path, "w", encoding="utf-8") as f:
        for item in items:
            f.write(json.dumps(item) + "\n")
    return path
