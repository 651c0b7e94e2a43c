"""Table-top scenes of coloured shapes (the setting of thesis 4.5: shapes on a table, seen
from above), seeded factories, and their rendering as camera images.

A :class:`Scene` is ground truth: each :class:`SceneObject` knows its kind, colour and size
names (the categories a teacher's words denote) and its geometry in image pixels.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from mirrorsim.sim.shapes_render import RenderParams, render, sample_render_params

__all__ = [
    "SHAPE_KINDS",
    "COLOURS",
    "SIZES",
    "SceneObject",
    "Scene",
    "SceneSpec",
    "outline",
    "resample_outline",
    "random_scene",
    "render_scene",
    "true_features",
]

SHAPE_KINDS: tuple[str, ...] = ("circle", "square", "rectangle", "triangle", "ellipse")

#: Colour name -> reflectance (R, G, B) in [0, 1].
COLOURS: Mapping[str, tuple[float, float, float]] = MappingProxyType(
    {
        "red": (0.80, 0.12, 0.12),
        "green": (0.15, 0.60, 0.22),
        "blue": (0.12, 0.25, 0.78),
        "yellow": (0.92, 0.82, 0.12),
        "orange": (0.95, 0.50, 0.10),
        "purple": (0.50, 0.18, 0.62),
    }
)

#: Size name -> characteristic half size as a fraction of the image width.
SIZES: Mapping[str, float] = MappingProxyType({"small": 0.035, "large": 0.065})


class SceneObject(NamedTuple):
    """One shape on the table.

    Attributes
    ----------
    kind : str
        One of :data:`SHAPE_KINDS`.
    colour : str
        A key of :data:`COLOURS` (or any name, with ``rgb`` given).
    size : str
        A key of :data:`SIZES` (or any name).
    center : ndarray, shape (2,)
        Centre of the outline's bounding circle, pixels (x right, y down).
    radius : float
        Characteristic half size r in pixels: circle radius, square half side 0.85 r,
        rectangle half sides (r, 0.5 r), ellipse semi-axes (r, 0.55 r), triangle
        circumradius 1.1 r.
    angle : float
        Rotation in radians.
    rgb : tuple of 3 float
        Reflectance.
    """

    kind: str
    colour: str
    size: str
    center: np.ndarray
    radius: float
    angle: float
    rgb: tuple[float, float, float]


class Scene(NamedTuple):
    """Objects on a table seen by a ``width`` x ``height`` camera."""

    width: int
    height: int
    objects: tuple[SceneObject, ...]


class SceneSpec(NamedTuple):
    """What :func:`random_scene` may draw.

    Attributes
    ----------
    width, height : int
    n_objects : (int, int)
        Inclusive range of the number of objects.
    kinds, colours, sizes : tuples of names
    margin : float
        Minimum gap between objects' bounding circles and to the image border, pixels.
    rotate : bool
        Rotate shapes at random (circles are invariant anyway).
    """

    width: int = 640
    height: int = 480
    n_objects: tuple[int, int] = (3, 5)
    kinds: tuple[str, ...] = SHAPE_KINDS
    colours: tuple[str, ...] = tuple(COLOURS)
    sizes: tuple[str, ...] = tuple(SIZES)
    margin: float = 14.0
    rotate: bool = True


def outline(obj: SceneObject, n: int = 256) -> np.ndarray:
    """Polygon of an object's outline, shape (K, 2), pixels, counter-clockwise in image axes."""
    r = float(obj.radius)
    if obj.kind in ("circle", "ellipse"):
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        ry = r if obj.kind == "circle" else 0.55 * r
        pts = np.c_[r * np.cos(t), ry * np.sin(t)]
    elif obj.kind == "square":
        a = 0.85 * r
        pts = np.array([[-a, -a], [a, -a], [a, a], [-a, a]])
    elif obj.kind == "rectangle":
        pts = np.array([[-r, -0.5 * r], [r, -0.5 * r], [r, 0.5 * r], [-r, 0.5 * r]])
    elif obj.kind == "triangle":
        t = np.pi / 2 + np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
        pts = 1.1 * r * np.c_[np.cos(t), np.sin(t)]
    else:
        raise ValueError(f"unknown shape kind {obj.kind!r}; expected one of {SHAPE_KINDS}")
    c, s = np.cos(obj.angle), np.sin(obj.angle)
    rot = np.array([[c, -s], [s, c]])
    return pts @ rot.T + np.asarray(obj.center, float)


def _bounding_radius(kind: str, r: float) -> float:
    return {
        "square": 0.85 * np.sqrt(2) * r,
        "rectangle": np.hypot(1.0, 0.5) * r,
        "triangle": 1.1 * r,
    }.get(kind, r)


def random_scene(
    rng: np.random.Generator, spec: SceneSpec | None = None, n_objects: int | None = None
) -> Scene:
    """Draw a scene of non-overlapping shapes.

    Parameters
    ----------
    rng : numpy.random.Generator
    spec : SceneSpec, optional
        Defaults to ``SceneSpec()``.
    n_objects : int, optional
        Overrides ``spec.n_objects``.

    Returns
    -------
    Scene
        Objects placed by rejection sampling so that bounding circles keep ``spec.margin``
        apart and inside the image.

    Raises
    ------
    ValueError
        If the objects cannot be placed (too many for the image).
    """
    spec = SceneSpec() if spec is None else spec
    lo, hi = spec.n_objects
    n = int(n_objects) if n_objects is not None else int(rng.integers(lo, hi + 1))
    objs: list[SceneObject] = []
    placed: list[tuple[np.ndarray, float]] = []
    for _ in range(n):
        kind = str(rng.choice(spec.kinds))
        colour = str(rng.choice(spec.colours))
        size = str(rng.choice(spec.sizes))
        r = SIZES.get(size, 0.05) * spec.width * float(rng.uniform(0.9, 1.1))
        br = _bounding_radius(kind, r)
        for _attempt in range(500):
            c = rng.uniform(
                [br + spec.margin] * 2,
                [spec.width - br - spec.margin, spec.height - br - spec.margin],
            )
            if all(np.hypot(*(c - pc)) > br + pr + spec.margin for pc, pr in placed):
                break
        else:
            raise ValueError(f"could not place {n} objects in a {spec.width}x{spec.height} image")
        angle = float(rng.uniform(-np.pi, np.pi)) if spec.rotate else 0.0
        placed.append((c, br))
        objs.append(
            SceneObject(kind, colour, size, c, r, angle, COLOURS.get(colour, (0.5, 0.5, 0.5)))
        )
    return Scene(spec.width, spec.height, tuple(objs))


def render_scene(
    scene: Scene,
    rng: np.random.Generator,
    params: RenderParams | None = None,
    variation: float = 1.0,
) -> np.ndarray:
    """Render a scene as an RGB uint8 image (random lighting from ``rng`` unless ``params``)."""
    if params is None:
        params = sample_render_params(rng, scene.width, scene.height, variation)
    return render([outline(o) for o in scene.objects], [o.rgb for o in scene.objects], params, rng)


def resample_outline(poly: np.ndarray, n: int = 200) -> np.ndarray:
    """``n`` points equally spaced along a closed polygon's boundary, shape (n, 2).

    A polygon with few vertices (a square, a triangle) then fits a superellipse the way a
    dense image contour does.
    """
    poly = np.asarray(poly, dtype=float)
    seg = np.roll(poly, -1, axis=0) - poly
    lens = np.hypot(seg[:, 0], seg[:, 1])
    per = np.concatenate([[0], np.cumsum(lens)])
    s = np.linspace(0, per[-1], n, endpoint=False)
    k = np.searchsorted(per, s, side="right") - 1
    return poly[k] + seg[k] * ((s - per[k]) / lens[k])[:, None]


def true_features(scene: Scene, objects: Sequence[int] | None = None):
    """Noise-free features of the scene's objects, measured on their exact outlines.

    Colour is the reflectance scaled as perception scales it (relative to the nominal
    table's brightest channel, which maps to ``perception.TABLE_WHITE``), size the polygon
    area over the image area, shape the superellipse fitted to the outline polygon (the
    same fit perception uses).

    Returns
    -------
    tuple of ObjectFeatures
    """
    from mirrorsim.language.features import ObjectFeatures
    from mirrorsim.language.perception import TABLE_WHITE, fit_superellipse

    idx = range(len(scene.objects)) if objects is None else objects
    # the colour perception reports: reflectance relative to the nominal table's brightest channel
    white = TABLE_WHITE / max(RenderParams().table_rgb)
    out = []
    for i in idx:
        o = scene.objects[i]
        poly = outline(o)
        # dense boundary samples, so polygons with few vertices fit like contours do
        pts = resample_outline(poly)
        x, y = poly[:, 0], poly[:, 1]
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        area = 0.5 * cross.sum()
        cx = ((x + np.roll(x, -1)) * cross).sum() / (6 * area)
        cy = ((y + np.roll(y, -1)) * cross).sum() / (6 * area)
        sup = fit_superellipse(pts)
        out.append(
            ObjectFeatures(
                [cx, cy],
                [x.min(), y.min(), x.max(), y.max()],
                {
                    "colour": np.clip(np.asarray(o.rgb) * white, 0, 1),
                    "shape": sup.shape_vector(),
                    "size": [abs(area) / (scene.width * scene.height)],
                },
                sup,
            )
        )
    return tuple(out)
