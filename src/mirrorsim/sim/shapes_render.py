"""A top-down camera over a table: draws flat coloured shapes as a noisy RGB image.

The renderer knows only polygons and colours (``sim`` does not import the language wing); the
scenes of coloured shapes live in :mod:`mirrorsim.language.scene`. The image model is

    I(x, y) = clip( L(x, y) * (table_texture(x, y) or shape colour) + noise )

with a smooth illumination field ``L`` (global gain, a linear gradient, vignetting), a
table texture (low-frequency blotches plus wood-like grain), soft contact shadows and
Gaussian sensor noise, quantised to 8 bits. Shapes are drawn as OpenCV polygons on a 4x
supersampled crop and averaged down, so edges are sub-pixel accurate and areas exact to
about 0.1 %.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = ["RenderParams", "render", "sample_render_params", "write_png", "read_png"]


class RenderParams(NamedTuple):
    """Camera and lighting of one image.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    table_rgb : tuple of 3 float
        Mean table colour in [0, 1].
    gain : float
        Global illumination gain (1 = nominal).
    gradient : tuple of 2 float
        Relative illumination change per image width along x and per image height along y.
    vignetting : float
        Relative darkening at the image corners.
    texture : float
        Amplitude of the table texture (relative).
    noise : float
        Standard deviation of the sensor noise, in [0, 1] intensity units.
    shadow : float
        Darkening of the soft shadow each shape casts (0 = none).
    supersample : int
        Supersampling factor for the drawing.
    """

    width: int = 640
    height: int = 480
    table_rgb: tuple[float, float, float] = (0.78, 0.74, 0.66)
    gain: float = 1.0
    gradient: tuple[float, float] = (0.0, 0.0)
    vignetting: float = 0.1
    texture: float = 0.04
    noise: float = 0.01
    shadow: float = 0.15
    supersample: int = 4


def sample_render_params(
    rng: np.random.Generator, width: int = 640, height: int = 480, variation: float = 1.0
) -> RenderParams:
    """Random but plausible lighting, table and noise (``variation`` scales the spread)."""
    v = float(variation)
    base = np.array([0.78, 0.74, 0.66]) + v * rng.uniform(-0.06, 0.06, 3)
    table = np.clip(base, 0.3, 0.95)
    gradient = v * rng.uniform(-0.25, 0.25, 2)
    gain = float(1.0 + v * rng.uniform(-0.15, 0.1))
    # auto-exposure: the brightest corner of the table stays below saturation
    peak = table.max() * gain * (1.0 + 0.5 * np.abs(gradient).sum()) * 1.08
    gain = gain * min(1.0, 0.97 / peak)
    return RenderParams(
        width=width,
        height=height,
        table_rgb=tuple(table.tolist()),
        gain=gain,
        gradient=tuple(gradient.tolist()),
        vignetting=float(v * rng.uniform(0.0, 0.2)),
        texture=float(v * rng.uniform(0.01, 0.06)),
        noise=float(v * rng.uniform(0.004, 0.02)),
        shadow=float(v * rng.uniform(0.0, 0.25)),
    )


def _smooth_noise(rng: np.random.Generator, h: int, w: int, cell: int) -> np.ndarray:
    import cv2

    small = rng.standard_normal((max(2, h // cell + 2), max(2, w // cell + 2)), dtype=np.float32)
    big = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    return big / (big.std() + 1e-9)


def _inset(poly: np.ndarray, d: float) -> np.ndarray:
    """Move each vertex of a convex polygon inward so that every edge shifts by ``d``."""
    p = np.asarray(poly, float)
    x, y = p[:, 0], p[:, 1]
    orient = 1.0 if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0 else -1.0
    e = np.roll(p, -1, axis=0) - p
    e /= np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-12)[:, None]
    n = orient * np.c_[-e[:, 1], e[:, 0]]  # inward normal of the edge leaving each vertex
    n_prev = np.roll(n, 1, axis=0)
    return p + d * (n + n_prev) / np.maximum(1.0 + np.sum(n * n_prev, axis=1), 1e-6)[:, None]


def _blend_polygon(canvas: np.ndarray, poly: np.ndarray, value: np.ndarray, ss: int) -> None:
    """Paint ``value`` into ``canvas`` (H, W, C) over ``poly`` with exact-ish coverage: the
    polygon is drawn on an ``ss``-times supersampled crop of its bounding box only."""
    import cv2

    h, w = canvas.shape[:2]
    x0 = max(int(np.floor(poly[:, 0].min())) - 1, 0)
    y0 = max(int(np.floor(poly[:, 1].min())) - 1, 0)
    x1 = min(int(np.ceil(poly[:, 0].max())) + 2, w)
    y1 = min(int(np.ceil(poly[:, 1].max())) + 2, h)
    if x1 <= x0 or y1 <= y0:
        return
    shift = 4  # fixed-point bits for sub-pixel vertices
    m = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    # cv2 fills every sub-pixel whose centre is on or inside the outline, which adds half a
    # sub-pixel all around: inset the outline by that much, and move to pixel-centre
    # coordinates (continuous x maps to sub-pixel index x * ss - 0.5). Areas then come out
    # exact to about 0.1 % (tested).
    sub = _inset(poly - [x0, y0], 0.5 / ss) * ss - 0.5
    pts = np.round(sub * (1 << shift)).astype(np.int32)
    cv2.fillPoly(m, [pts], 255, lineType=cv2.LINE_8, shift=shift)
    cov = (
        cv2.resize(m, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32)[
            ..., None
        ]
        / 255
    )
    roi = canvas[y0:y1, x0:x1]
    roi *= 1 - cov
    roi += cov * value[None, None, :]


def render(
    polygons: Sequence[np.ndarray],
    colours: Sequence[Sequence[float]],
    params: RenderParams,
    rng: np.random.Generator,
) -> np.ndarray:
    """Draw filled polygons on a textured, unevenly lit table.

    Parameters
    ----------
    polygons : sequence of ndarray, shape (K_i, 2)
        Outlines in image pixels (x right, y down), drawn in order (later on top).
    colours : sequence of (R, G, B) in [0, 1]
        Reflectance of each shape.
    params : RenderParams
    rng : numpy.random.Generator
        For the texture and the sensor noise.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
        RGB image.
    """
    import cv2

    if len(polygons) != len(colours):
        raise ValueError(
            f"expected one colour per polygon, found {len(colours)} for {len(polygons)}"
        )
    h, w, ss = int(params.height), int(params.width), int(params.supersample)
    # table texture and shadows: one single-channel field, then the table colour
    blotch = _smooth_noise(rng, h, w, 48)
    grain = np.sin(
        np.linspace(0, 40 * np.pi, h, dtype=np.float32)[:, None] + 3 * _smooth_noise(rng, h, w, 60)
    )
    grain += 0.5 * _smooth_noise(rng, h, w, 3)
    tex = blotch
    tex *= np.float32(0.7 * params.texture)
    tex += np.float32(0.3 * params.texture) * grain + np.float32(1.0)
    if params.shadow > 0 and len(polygons):
        smask = np.zeros((h, w, 1), np.float32)
        for poly in polygons:
            _blend_polygon(smask, np.asarray(poly, float) + [3.0, 4.0], np.ones(1, np.float32), ss)
        tex *= 1.0 - np.float32(params.shadow) * cv2.GaussianBlur(smask[..., 0], (0, 0), 4.0)
    refl = tex[..., None] * np.asarray(params.table_rgb, np.float32)[None, None, :]
    for poly, col in zip(polygons, colours, strict=True):
        _blend_polygon(refl, np.asarray(poly, float), np.asarray(col, np.float32), ss)
    # illumination field, separable in x and y (times 255 for the 8-bit output)
    u = (np.arange(w, dtype=np.float32) + 0.5) / w - 0.5
    v = (np.arange(h, dtype=np.float32) + 0.5) / h - 0.5
    light = np.float32(255.0 * params.gain) * (
        1.0
        + np.float32(params.gradient[0]) * u[None, :]
        + np.float32(params.gradient[1]) * v[:, None]
    )
    light *= 1.0 - np.float32(2.0 * params.vignetting) * (u[None, :] ** 2 + v[:, None] ** 2)
    img = refl
    img *= light[..., None]
    noise = rng.standard_normal(img.shape, dtype=np.float32)
    noise *= np.float32(255.0 * params.noise)
    img += noise
    img += np.float32(0.5)  # round to nearest in the truncating conversion below
    np.clip(img, 0.0, 255.0, out=img)
    return img.astype(np.uint8)


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG, atomically."""
    import cv2

    from mirrorsim.io import atomic_write

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode PNG for {path}")
    with atomic_write(path, "wb") as fh:
        fh.write(buf.tobytes())


def read_png(path: str | Path) -> np.ndarray | None:
    """Read an image file as RGB uint8 (None if it is missing or cannot be decoded)."""
    import cv2

    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError:
        return None
    if data.size == 0:
        return None
    try:
        img = cv2.imdecode(data, cv2.IMREAD_COLOR)
    except cv2.error:  # a header that claims more pixels than OpenCV decodes (2**30)
        return None
    if img is None:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
