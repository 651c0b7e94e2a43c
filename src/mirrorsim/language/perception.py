"""Perception of table-top objects from a camera image (thesis Table 4.1).

Pipeline (:func:`perceive`):

1. **Table estimate.** The table's colour under uneven light is modelled per channel as a
   quadratic polynomial in (x, y), fitted robustly (iteratively reweighted, outliers beyond
   3 robust sigmas dropped) on an image downsampled to about 80 px wide. Objects are outliers,
   so they do not bias the estimate as long as they cover less than about half the table.
2. **Segmentation.** Per pixel the ratio to the table ``rho = I / B`` (free of the
   illumination gain and gradient) with level ``m = mean(rho)``; the score
   ``||rho - m|| + max(m - 1, 0) + max(shadow_level - m, 0)`` counts chromatic change,
   brightening and strong darkening but not a mild uniform darkening (shadows); on a
   patterned table (gingham, tiles) it is taken against the nearest of the table's colours
   (:func:`table_colours`: the ratios clustered, clusters of at least a fifth of the image
   that differ from the smooth model), so the pattern is table; it is
   thresholded at ``max(min_contrast, median + k * 1.4826 * MAD)``; an opening and a closing
   remove grain and fill small holes; external contours (``CHAIN_APPROX_NONE``) smaller than
   ``min_area`` are dropped, and so are grey regions only a little brighter than the table
   (texture, lighting residuals: ``min_chroma``, ``max_grey_level``); the rest are filled.
3. **Features per object.** Centroid and area from the filled contour's pixels (area as a
   fraction of the image), bounding box, colour, and the
   deformable superellipse fitted to the contour by least squares (:func:`fit_superellipse`).
   The colour is made constant under the lighting: the mean over the mask eroded by 2 px
   of the ratio ``I / B`` to the local table estimate (which cancels gain, gradient and
   vignetting), times the median table colour scaled so that its brightest channel is
   :data:`TABLE_WHITE` = 0.6. It is the object's reflectance relative to the table's,
   brought into [0, 1] by :func:`soft_clip` (unchanged up to 0.75, compressed above, so
   that on a dark table bright colours stay apart); the raw camera RGB would drift with
   the light by 20 % and more.

Why this module is long (issue 11): segmentation, the superellipse fit and the colour soft-clip
are the stages of one pipeline (:func:`perceive`); about 150 lines are the fit's compiled
Levenberg-Marquardt kernels (numba), used by nothing else.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numba import njit

from mirrorsim.language.features import ObjectFeatures, Superellipse
from mirrorsim.small_linalg import solve_spd_small

__all__ = [
    "TABLE_WHITE",
    "SOFT_KNEE",
    "soft_clip",
    "PerceptionParams",
    "Segmentation",
    "estimate_table",
    "table_colours",
    "segment",
    "as_rgb",
    "fit_superellipse",
    "superellipse_residuals",
    "superellipse_points",
    "perceive",
]


#: The perceived colour of the table's brightest channel (colour constancy, see ``perceive``).
TABLE_WHITE = 0.6


class PerceptionParams(NamedTuple):
    """Settings of :func:`perceive`.

    Attributes
    ----------
    min_contrast : float
        Smallest relative colour difference to the table that counts as object.
    mad_k : float
        Threshold in robust standard deviations of the difference image above its median.
    min_area : float
        Smallest object, as a fraction of the image area.
    work_width : int
        Width of the downsampled image used for the table estimate.
    fit_points : int
        Contour points used by the superellipse fit.
    shadow_level : float
        A pixel darker than the table by a uniform factor above this (a shadow, a lighting
        dip) is table; darker than this, object (so black objects are found).
    min_chroma, max_grey_level : float
        A region whose mean ratio to the table has chroma below ``min_chroma`` and a level
        between ``shadow_level`` and ``max_grey_level`` (grey, at most 35 % brighter than
        the table) is texture or lighting the table model missed, and is dropped.
    table_colours : int
        Most colours of a patterned table (gingham, tiles, a printed cloth): the ratios to
        the smooth table model are clustered (k-means) into this many colours; 1: a plain
        table only.
    table_share : float
        A cluster is a colour of the table when it holds at least this share of the image's
        pixels and differs from the smooth model by at least ``table_contrast`` (so a plain
        table, wood grain or sensor noise adds none and the result is unchanged); a pixel
        is then scored against the nearest of the table's colours (:func:`table_colours`).
    """

    min_contrast: float = 0.2
    mad_k: float = 8.0
    min_area: float = 4e-4
    work_width: int = 80
    fit_points: int = 32
    shadow_level: float = 0.6
    min_chroma: float = 0.1
    max_grey_level: float = 1.35
    table_colours: int = 4
    table_share: float = 0.2
    table_contrast: float = 0.1


class Segmentation(NamedTuple):
    """Result of :func:`segment`.

    Attributes
    ----------
    table_coef : ndarray, shape (6, 3)
        Quadratic table model per channel in the normalised coordinates
        ``u = (x + 0.5) / W - 0.5``, ``v = (y + 0.5) / H - 0.5``: terms 1, u, v, u^2, u v, v^2.
    mask : ndarray, shape (H, W), uint8
        255 on the objects (filled contours).
    contours : tuple of ndarray, each (K, 2) int
        One outline per object, pixels, ordered top to bottom then left to right.
    threshold : float
        The difference score above which a pixel is object.
    """

    table_coef: np.ndarray
    mask: np.ndarray
    contours: tuple[np.ndarray, ...]
    threshold: float

    def table(
        self, x0: int = 0, y0: int = 0, x1: int | None = None, y1: int | None = None
    ) -> np.ndarray:
        """The table model over pixels [y0, y1) x [x0, x1), shape (y1 - y0, x1 - x0, 3)."""
        h, w = self.mask.shape
        return _table_box(
            self.table_coef, h, w, x0, y0, w if x1 is None else x1, h if y1 is None else y1
        )

    @property
    def background(self) -> np.ndarray:
        """The table model over the whole image, shape (H, W, 3), float32 in [0, 1]."""
        return self.table()


def _poly_design(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)


@functools.lru_cache(maxsize=8)
def _thumb_design(sw: int, sh: int) -> np.ndarray:
    yy, xx = np.mgrid[0:sh, 0:sw]
    d = _poly_design((xx.ravel() + 0.5) / sw - 0.5, (yy.ravel() + 0.5) / sh - 0.5)
    d.setflags(write=False)
    return d


def _fit_table(image: np.ndarray, p: PerceptionParams) -> np.ndarray:
    """Robust quadratic fit of the table colour on a ``work_width``-wide thumbnail, (6, 3)."""
    import cv2

    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an RGB image of shape (H, W, 3), found {img.shape}")
    h, w = img.shape[:2]
    sw = max(8, min(p.work_width, w))
    sh = max(6, round(h * sw / w))
    # downsample first (fast on uint8), then convert the few pixels left
    small = _as_float(cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA)).reshape(-1, 3)
    design = _thumb_design(sw, sh)
    # start from the pixels closest to the median colour (the table dominates)
    med = np.median(small, axis=0)
    dist = np.linalg.norm(small - med, axis=1)
    keep = dist <= np.quantile(dist, 0.6)
    coef = np.zeros((6, 3))
    for _ in range(4):
        d = design[keep]
        coef = np.linalg.solve(d.T @ d + 1e-9 * np.eye(6), d.T @ small[keep])
        res = np.linalg.norm(small - design @ coef, axis=1)
        sig = 1.4826 * np.median(res[keep]) + 1e-4
        keep = res < 3.0 * sig + 0.01
    return coef


def _table_box(
    coef: np.ndarray, h: int, w: int, x0: int, y0: int, x1: int, y1: int, step: int = 1
) -> np.ndarray:
    """The quadratic table model at the pixel centres of a box (every ``step``-th pixel)."""
    u = ((np.arange(x0, x1, step, dtype=np.float32) + 0.5 * step) / w - 0.5)[None, :]
    v = ((np.arange(y0, y1, step, dtype=np.float32) + 0.5 * step) / h - 0.5)[:, None]
    c = coef.astype(np.float32)
    out = np.empty((v.shape[0], u.shape[1], 3), np.float32)
    for ch in range(3):
        a = c[:, ch]
        out[..., ch] = (a[0] + u * (a[1] + a[3] * u)) + v * ((a[2] + a[4] * u) + a[5] * v)
    # the camera saturates at 1: so must the model of the table, or clipped highlights
    # would look like dark objects
    return np.clip(out, 1e-3, 1.0, out=out)


def estimate_table(image: np.ndarray, params: PerceptionParams | None = None) -> np.ndarray:
    """Robust smooth estimate of the table colour under the scene's lighting.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8 or float in [0, 1]

    Returns
    -------
    ndarray, shape (H, W, 3), float32 in [0, 1]
        A quadratic in (x, y) per channel, fitted with outliers (the objects) removed.
    """
    p = PerceptionParams() if params is None else params
    h, w = np.asarray(image).shape[:2]
    return _table_box(_fit_table(image, p), h, w, 0, 0, w, h)


def _score(img: np.ndarray, bg: np.ndarray, shadow_level: float) -> np.ndarray:
    """The per-pixel object score of step 2 (float32, same height and width)."""
    import cv2

    ratio = cv2.divide(img, bg)
    # cv2.transform mixes the channels per pixel (numpy reductions over a last axis of
    # length 3 are slow): the mean level and the sum of squares
    level = cv2.transform(ratio, np.full((1, 3), 1.0 / 3.0, np.float32))
    sumsq = cv2.transform(cv2.multiply(ratio, ratio), np.ones((1, 3), np.float32))
    # chromatic change ||rho - m||, brightening, and strong darkening count; a mild uniform
    # darkening (a shadow, ratio ~ (k, k, k) with k > shadow_level) does not
    chroma = cv2.sqrt(cv2.max(sumsq - 3.0 * cv2.multiply(level, level), 0.0))
    diff = chroma + cv2.max(level - 1.0, 0.0) + cv2.max(np.float32(shadow_level) - level, 0.0)
    return cv2.GaussianBlur(diff, (3, 3), 0)


def table_colours(
    image: np.ndarray, coef: np.ndarray, params: PerceptionParams | None = None
) -> np.ndarray:
    """The colours of a patterned table, as ratios to the smooth table model.

    A plain table is one colour under smooth light: the quadratic of :func:`estimate_table`
    (ratio 1). A gingham or tiled cloth is two or three colours in a pattern finer than any
    quadratic: against its mean every cell would stand out. The ratios ``I / B`` of a grid
    of pixels are clustered by k-means (``params.table_colours`` clusters); a cluster that
    holds at least ``params.table_share`` of the pixels and whose ratio scores at least
    ``params.table_contrast`` against the smooth model (:func:`_score`'s measure) is one more
    colour of the table. Objects cover a small part of the image, so they are no cluster of
    that size.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3)
    coef : ndarray, shape (6, 3)
        The smooth table model (``Segmentation.table_coef``).
    params : PerceptionParams, optional

    Returns
    -------
    ndarray, shape (K, 3)
        Row 0 is ``(1, 1, 1)`` (the smooth model itself); the others the extra colours.
    """
    import cv2

    p = PerceptionParams() if params is None else params
    ones = np.ones((1, 3))
    if p.table_colours <= 1:
        return ones
    img = np.asarray(image)
    h, w = img.shape[:2]
    step = max(1, int(np.sqrt(h * w / 6000.0)))
    grid = _as_float(np.ascontiguousarray(img[step // 2 :: step, step // 2 :: step]))
    gh, gw = grid.shape[:2]
    bg = _table_box(coef, h, w, 0, 0, gw * step, gh * step, step=step)[:gh, :gw]
    rho = (grid / bg).reshape(-1, 3).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 1e-3)
    cv2.setRNGSeed(0)
    _, labels, centres = cv2.kmeans(rho, p.table_colours, None, crit, 3, cv2.KMEANS_PP_CENTERS)
    share = np.bincount(labels.ravel(), minlength=p.table_colours) / len(rho)
    out = [ones[0]]
    for c, sh in zip(centres, share, strict=True):
        level = float(c.mean())
        score = (
            float(np.linalg.norm(c - level))
            + max(level - 1.0, 0.0)
            + max(p.shadow_level - level, 0.0)
        )
        if sh >= p.table_share and score >= p.table_contrast:
            out.append(np.asarray(c, dtype=float))
    return np.array(out)


def _score_any(
    img: np.ndarray, bg: np.ndarray, colours: np.ndarray, shadow_level: float
) -> np.ndarray:
    """:func:`_score` against the nearest of the table's colours (rows of ``colours``)."""
    out = _score(img, bg, shadow_level)
    for c in colours[1:]:
        np.minimum(out, _score(img, bg * c.astype(np.float32), shadow_level), out=out)
    return out


def as_rgb(image: np.ndarray) -> np.ndarray:
    """An image as (H, W, 3): grey (H, W) is repeated, RGBA (H, W, 4) loses its alpha;
    uint8 or float in [0, 1] is kept. Raises ``ValueError`` naming the shape otherwise."""
    img = np.asarray(image)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    elif img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 8:
        raise ValueError(
            f"expected an image of shape (H, W), (H, W, 3) or (H, W, 4), H, W >= 8; found {img.shape}"
        )
    if img.dtype != np.uint8 and not np.issubdtype(img.dtype, np.floating):
        raise ValueError(f"expected uint8 or float pixels, found {img.dtype}")
    return np.ascontiguousarray(img)


def _as_float(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an RGB image of shape (H, W, 3), found {img.shape}")
    if img.dtype == np.uint8:
        return img.astype(np.float32) * np.float32(1.0 / 255.0)
    return img if img.dtype == np.float32 else img.astype(np.float32)


def _table_coloured(
    img: np.ndarray, coef: np.ndarray, contour: np.ndarray, p: PerceptionParams
) -> bool:
    """A region whose mean ratio to the table is grey (no colour of its own) and only a
    little brighter than the table is a texture or lighting residual, not an object."""
    import cv2

    h, w = img.shape[:2]
    x0, y0 = contour.min(axis=0)
    x1, y1 = contour.max(axis=0) + 1
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.drawContours(m, [contour.reshape(-1, 1, 2) - [x0, y0]], -1, 255, thickness=cv2.FILLED)
    sel = m > 0
    rho = (_as_float(img[y0:y1, x0:x1])[sel] / _table_box(coef, h, w, x0, y0, x1, y1)[sel]).mean(
        axis=0
    )
    level = float(rho.mean())
    chroma = float(np.linalg.norm(rho - level))
    return chroma < p.min_chroma and p.shadow_level < level < p.max_grey_level


def segment(image: np.ndarray, params: PerceptionParams | None = None) -> Segmentation:
    """Separate the objects from the table (steps 1-2 of the module docstring).

    Coarse to fine: the score and its threshold are computed on a half-resolution copy;
    the object regions found there (grown by a margin) are scored again at full resolution,
    which gives the final mask and contours. The table model is evaluated only where needed.
    """
    import cv2

    p = PerceptionParams() if params is None else params
    img = as_rgb(image)
    coef = _fit_table(img, p)
    colours = table_colours(img, coef, p)
    h, w = img.shape[:2]
    f = 2 if min(h, w) >= 240 else 1
    hh, hw = h // f, w // f
    half = _as_float(cv2.resize(img, (hw, hh), interpolation=cv2.INTER_AREA) if f > 1 else img)
    bg_half = _table_box(coef, hh * f, hw * f, 0, 0, hw * f, hh * f, step=f)
    diff = _score_any(half, bg_half, colours, p.shadow_level)
    sub = diff[:: max(1, hh // 120), :: max(1, hw // 160)]
    med = float(np.median(sub))
    mad = float(np.median(np.abs(sub - med)))
    thr = max(p.min_contrast, med + p.mad_k * 1.4826 * mad)
    coarse = cv2.dilate((diff > 0.7 * thr).astype(np.uint8), np.ones((3, 3), np.uint8))
    n_cc, _, stats, _ = cv2.connectedComponentsWithStats(coarse, connectivity=8)
    mask = np.zeros((h, w), np.uint8)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    min_px = p.min_area * h * w
    pad = 6
    for i in range(1, n_cc):
        bx, by, bw, bh, area = stats[i]
        if area * f * f < 0.3 * min_px:
            continue
        x0, y0 = max(bx * f - pad, 0), max(by * f - pad, 0)
        x1, y1 = min((bx + bw) * f + pad, w), min((by + bh) * f + pad, h)
        roi = _as_float(img[y0:y1, x0:x1])
        m = (
            _score_any(roi, _table_box(coef, h, w, x0, y0, x1, y1), colours, p.shadow_level) > thr
        ).astype(np.uint8) * 255
        m = cv2.morphologyEx(cv2.morphologyEx(m, cv2.MORPH_OPEN, k), cv2.MORPH_CLOSE, k)
        np.maximum(mask[y0:y1, x0:x1], m, out=mask[y0:y1, x0:x1])
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    kept = []
    for c in contours:
        if cv2.contourArea(c) < min_px or len(c) < 8:
            continue
        c = c.reshape(-1, 2)
        if _table_coloured(img, coef, c, p):
            continue
        kept.append(c)
    filled = np.zeros((h, w), np.uint8)
    if kept:
        cv2.drawContours(filled, [c.reshape(-1, 1, 2) for c in kept], -1, 255, thickness=cv2.FILLED)
    # order objects by position (top to bottom, then left to right) for reproducibility
    kept.sort(key=lambda c: (round(float(c[:, 1].mean()) / 20), float(c[:, 0].mean())))
    return Segmentation(coef, filled, tuple(kept), float(thr))


# ---------------------------------------------------------------------------- superellipse


@njit(cache=True)
def _residuals_nb(
    q: np.ndarray, pts: np.ndarray, lam: float
) -> np.ndarray:  # pragma: no cover - compiled
    cx, cy, th, ax, ay, eps, t, b = q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7]
    c, s = np.cos(th), np.sin(th)
    n = pts.shape[0]
    out = np.empty(n + 2)
    scale = np.sqrt(ax * ay)
    for k in range(n):
        dx, dy = pts[k, 0] - cx, pts[k, 1] - cy
        x = c * dx + s * dy
        y = -s * dx + c * dy
        y = y - b * x * x / ax  # undo bending y -> y + b x^2 / ax
        g = max(1.0 + t * y / ay, 0.02)  # undo tapering x -> x (1 + t y / ay)
        x = x / g
        lx = np.log(abs(x) / ax + 1e-12) * (2.0 / eps)
        ly = np.log(abs(y) / ay + 1e-12) * (2.0 / eps)
        m = max(lx, ly)
        logf = m + np.log(np.exp(lx - m) + np.exp(ly - m))
        # times g: the canonical-frame residual seen back in the tapered frame, so that the
        # points near a triangle's apex (g -> 0) do not dominate the fit
        out[k] = scale * (np.exp(0.5 * eps * logf) - 1.0) * g
    out[n] = lam * scale * t
    out[n + 1] = lam * scale * b
    return out


@njit(cache=True)
def _jacobian_nb(
    q: np.ndarray, pts: np.ndarray, lam: float
) -> np.ndarray:  # pragma: no cover - compiled
    """Analytic Jacobian of :func:`_residuals_nb`, shape (K + 2, 8) (chain rule through the
    rotation, the bending, the tapering and the superellipse; tested against differences)."""
    cx, cy, th, ax, ay, eps, t, b = q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7]
    c, s = np.cos(th), np.sin(th)
    n = pts.shape[0]
    jac = np.zeros((n + 2, 8))
    scale = np.sqrt(ax * ay)
    ds = np.zeros(8)
    ds[3] = scale / (2.0 * ax)
    ds[4] = scale / (2.0 * ay)
    dx1 = np.zeros(8)
    dy1 = np.zeros(8)
    dy2 = np.zeros(8)
    dg = np.zeros(8)
    for k in range(n):
        dx, dy = pts[k, 0] - cx, pts[k, 1] - cy
        x1 = c * dx + s * dy
        y1 = -s * dx + c * dy
        dx1[0], dx1[1], dx1[2] = -c, -s, y1
        dy1[0], dy1[1], dy1[2] = s, -c, -x1
        y2 = y1 - b * x1 * x1 / ax
        for j in range(8):
            dy2[j] = dy1[j] - 2.0 * b * x1 / ax * dx1[j]
        dy2[3] += b * x1 * x1 / (ax * ax)
        dy2[7] += -x1 * x1 / ax
        graw = 1.0 + t * y2 / ay
        if graw > 0.02:
            g = graw
            for j in range(8):
                dg[j] = t / ay * dy2[j]
            dg[4] += -t * y2 / (ay * ay)
            dg[6] += y2 / ay
        else:
            g = 0.02
            for j in range(8):
                dg[j] = 0.0
        x3 = x1 / g
        u = abs(x3) / ax + 1e-12
        v = abs(y2) / ay + 1e-12
        lx = np.log(u) * (2.0 / eps)
        ly = np.log(v) * (2.0 / eps)
        m = max(lx, ly)
        logf = m + np.log(np.exp(lx - m) + np.exp(ly - m))
        wa, wb = np.exp(lx - logf), np.exp(ly - logf)
        pw = np.exp(0.5 * eps * logf)
        sx = 1.0 if x3 >= 0 else -1.0
        sy = 1.0 if y2 >= 0 else -1.0
        for j in range(8):
            dx3 = dx1[j] / g - x1 * dg[j] / (g * g)
            du = sx * dx3 / ax
            dv = sy * dy2[j] / ay
            if j == 3:
                du -= abs(x3) / (ax * ax)
            if j == 4:
                dv -= abs(y2) / (ay * ay)
            dp = pw * (wa * du / u + wb * dv / v)
            if j == 5:
                dp += 0.5 * pw * (logf - wa * lx - wb * ly)
            jac[k, j] = ds[j] * (pw - 1.0) * g + scale * dp * g + scale * (pw - 1.0) * dg[j]
    for j in range(8):
        jac[n, j] = lam * ds[j] * t
        jac[n + 1, j] = lam * ds[j] * b
    jac[n, 6] += lam * scale
    jac[n + 1, 7] += lam * scale
    return jac


@njit(cache=True)
def _lm_nb(
    q0: np.ndarray, pts: np.ndarray, lam: float, lo: np.ndarray, hi: np.ndarray, max_iter: int
) -> tuple[np.ndarray, float, int]:  # pragma: no cover - compiled
    """Levenberg-Marquardt with Marquardt scaling, the analytic Jacobian, steps projected
    on the bounds; returns (q, sum of squared residuals, iterations)."""
    npar = q0.shape[0]
    q = np.minimum(np.maximum(q0, lo), hi)
    r = _residuals_nb(q, pts, lam)
    cost = (r * r).sum()
    mu = 1e-3
    n_iter = 0
    for _ in range(max_iter):
        n_iter += 1
        jac = _jacobian_nb(q, pts, lam)
        a = np.zeros((npar, npar))
        g = np.zeros(npar)
        for k in range(r.shape[0]):  # explicit loops: no BLAS threads for an 8 x 8 system
            for i in range(npar):
                g[i] += jac[k, i] * r[k]
                for j in range(i, npar):
                    a[i, j] += jac[k, i] * jac[k, j]
        for i in range(npar):
            for j in range(i):
                a[i, j] = a[j, i]
        improved = False
        for _ in range(12):
            m = a.copy()
            for j in range(npar):
                m[j, j] += mu * (a[j, j] + 1e-9)
            step = solve_spd_small(m, -g, 1e-300)
            qn = np.minimum(np.maximum(q + step, lo), hi)
            rn = _residuals_nb(qn, pts, lam)
            cn = (rn * rn).sum()
            if cn < cost:
                small_step = np.abs(qn - q).max() < 1e-7 * (1.0 + np.abs(q).max())
                done = cost - cn < 1e-4 * (cost + 1e-12) or small_step
                q, r, cost = qn, rn, cn
                mu = max(mu / 3.0, 1e-12)
                improved = True
                break
            mu *= 4.0
        if not improved or done:
            break
    return q, cost, n_iter


def superellipse_residuals(
    q: np.ndarray, pts: np.ndarray, deform_penalty: float = 0.0
) -> np.ndarray:
    """Residuals of contour points to a deformable superellipse.

    Parameters
    ----------
    q : ndarray, shape (8,)
        (cx, cy, angle, ax, ay, eps, t, b), see :class:`Superellipse`.
    pts : ndarray, shape (K, 2)
    deform_penalty : float
        Weight of the two penalty residuals on t and b.

    Returns
    -------
    ndarray, shape (K + 2,)
        First K: ``sqrt(ax ay) (F^(eps/2) - 1) g`` with
        ``F = |x/ax|^(2/eps) + |y/ay|^(2/eps)`` in the canonical (untapered, unbent) frame and
        ``g = 1 + t y / ay`` the local taper factor: about the radial distance to the curve,
        in pixels (the 2-D form of the Solina-Bajcsy superquadric cost). Last two:
        ``deform_penalty * sqrt(ax ay) * (t, b)``, a weak prior toward no deformation, which
        removes the first-order degeneracy of tapering against bending on near-circles
        (both move a circle's boundary radially by ``a cos^2(phi) sin(phi)``).
    """
    return _residuals_nb(
        np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(pts, dtype=np.float64),
        float(deform_penalty),
    )


def superellipse_points(sup: Superellipse, n: int = 200) -> np.ndarray:
    """Points on a deformable superellipse, shape (n, 2), pixels (for drawing and tests)."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    x = sup.ax * np.sign(c) * np.abs(c) ** sup.eps
    y = sup.ay * np.sign(s) * np.abs(s) ** sup.eps
    x = x * (1.0 + sup.t * y / sup.ay)
    y = y + sup.b * x * x / sup.ax
    ca, sa = np.cos(sup.angle), np.sin(sup.angle)
    return np.c_[ca * x - sa * y, sa * x + ca * y] + np.asarray(sup.center, float)


def _subsample(pts: np.ndarray, n: int) -> np.ndarray:
    if len(pts) <= n:
        return pts.astype(float)
    idx = np.linspace(0, len(pts), n, endpoint=False).astype(int)
    return pts[idx].astype(float)


def fit_superellipse(
    points: np.ndarray, n_points: int = 32, deform_penalty: float = 0.3, accept_rms: float = 0.015
) -> Superellipse:
    """Least-squares fit of a deformable superellipse to an outline (Table 4.1 shape).

    Parameters
    ----------
    points : ndarray, shape (K, 2)
        Boundary points in pixels, in order around the outline (K >= 8).
    n_points : int
        Points used (evenly subsampled along the outline).
    deform_penalty : float
        Weak prior toward no tapering and no bending (see :func:`superellipse_residuals`).
    accept_rms : float
        Stop trying further starts once the relative rms residual is below this (about the
        pixel noise of a contour; 0 always tries all three).

    Returns
    -------
    Superellipse
        ``rms`` is the root mean square residual over sqrt(ax ay).

    Notes
    -----
    A compiled Levenberg-Marquardt with the analytic Jacobian (bounded by projection: eps in [0.1, 1.2], t and b in
    [-1, 1]; about 50 microseconds a start, against about 40 ms for
    ``scipy.optimize.least_squares`` on the same residuals, which the tests use as the
    oracle) from three starts, keeping the best: the ellipse of the second
    moments; the same rotated by 45 degrees and squarer (a square's moments are isotropic,
    so its axes are not found from them); and a tapered start whose frame y axis points from
    the centroid to the farthest outline point (a triangle's apex). eps is capped at 1.2 so
    that a square is always a rotated square (eps ~ 0.1) and never an equivalent diamond
    (eps ~ 2), which keeps the ``squareness`` feature single-valued.
    """
    pts = _subsample(np.asarray(points, float).reshape(-1, 2), n_points)
    if len(pts) < 8:
        raise ValueError(f"expected at least 8 outline points, found {len(pts)}")
    c = pts.mean(axis=0)
    cov = np.cov((pts - c).T)
    evals, evecs = np.linalg.eigh(cov)
    # boundary points of an ellipse with semi-axes a: variance a^2 / 2 along each axis
    semi = np.sqrt(np.maximum(2.0 * evals, 1.0))
    th0 = float(np.arctan2(evecs[1, 1], evecs[0, 1]))  # major axis
    dist = np.hypot(*(pts - c).T)
    far = pts[np.argmax(dist)] - c
    th_apex = float(np.arctan2(far[1], far[0])) - np.pi / 2  # frame y along the apex
    r = float(dist.mean())
    starts = [
        np.array([c[0], c[1], th0, semi[1], semi[0], 1.0, 0.0, 0.0]),
        np.array([c[0], c[1], th0 + np.pi / 4, 0.85 * semi[1], 0.85 * semi[0], 0.4, 0.0, 0.0]),
        np.array([c[0], c[1], th_apex, 0.9 * r, 0.75 * r, 0.3, -0.9, 0.0]),
    ]
    big = 20.0 * float(max(semi[1], 1.0))
    lo = np.array([-np.inf, -np.inf, -np.inf, 0.5, 0.5, 0.1, -1.0, -1.0])
    hi = np.array([np.inf, np.inf, np.inf, big, big, 1.2, 1.0, 1.0])
    best_q, best_cost = starts[0], np.inf
    pts = np.ascontiguousarray(pts)
    for q0 in starts:
        q, cost, _ = _lm_nb(np.clip(q0, lo, hi), pts, float(deform_penalty), lo, hi, 40)
        if cost < best_cost:
            best_q, best_cost = q, cost
        fun = superellipse_residuals(best_q, pts, deform_penalty)
        if np.sqrt(np.mean(fun[:-2] ** 2) / (best_q[3] * best_q[4])) < accept_rms:
            break  # as good as the outline's pixel noise: the other starts cannot matter
    q = best_q
    fun = superellipse_residuals(q, pts, deform_penalty)
    rms = float(np.sqrt(np.mean(fun[:-2] ** 2)) / np.sqrt(q[3] * q[4]))
    ang = float(np.mod(q[2] + np.pi, 2 * np.pi) - np.pi)
    return Superellipse(
        np.array(q[:2]), ang, float(q[3]), float(q[4]), float(q[5]), float(q[6]), float(q[7]), rms
    )


#: Colours up to this value are reported as measured (see :func:`soft_clip`).
SOFT_KNEE = 0.75


def soft_clip(colour: np.ndarray, knee: float = SOFT_KNEE) -> np.ndarray:
    """Map relative colours into [0, 1] without losing their order.

    ``f(x) = x`` for ``0 <= x <= knee``; above it ``knee + (1 - knee)(1 - exp(-(x - knee) /
    (1 - knee)))`` (continuous, slope 1 at the knee, below 1 for every x); negative values
    are 0. The scale of :data:`TABLE_WHITE` puts the colours of objects on a light table
    below the knee, unchanged; on a dark table an object reflects several times what the
    table does, and a hard clip at 1 made yellow, white and pink all (1, 1, x).

    Parameters
    ----------
    colour : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, same shape, in [0, 1)
    """
    x = np.maximum(np.asarray(colour, dtype=float), 0.0)
    top = knee + (1.0 - knee) * -np.expm1(-(np.maximum(x, knee) - knee) / (1.0 - knee))
    return np.where(x <= knee, x, top)


def perceive(
    image: np.ndarray, params: PerceptionParams | None = None
) -> tuple[ObjectFeatures, ...]:
    """Objects and their Table 4.1 features from an RGB image.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8 (or float in [0, 1]); grey (H, W) and RGBA
        (H, W, 4) are accepted too (:func:`as_rgb`)
    params : PerceptionParams, optional

    Returns
    -------
    tuple of ObjectFeatures
        Ordered top to bottom, then left to right; empty if nothing stands out of the table.
    """
    import cv2

    p = PerceptionParams() if params is None else params
    img = as_rgb(image)
    seg = segment(img, p)
    h, w = img.shape[:2]
    out = []
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    # colour constancy: object / local table ratio (free of gain, gradient, vignetting),
    # scaled so that the table's brightest channel is TABLE_WHITE
    table_ref = np.median(
        _table_box(seg.table_coef, h, w, 0, 0, w, h, step=16).reshape(-1, 3), axis=0
    )
    white = table_ref * (TABLE_WHITE / max(float(table_ref.max()), 1e-6))
    for cnt in seg.contours:
        x0, y0 = cnt.min(axis=0)
        x1, y1 = cnt.max(axis=0) + 1
        m = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(m, [cnt.reshape(-1, 1, 2) - [x0, y0]], -1, 255, thickness=cv2.FILLED)
        ys, xs = np.nonzero(m)
        area = float(len(xs))
        centroid = [xs.mean() + x0 + 0.5, ys.mean() + y0 + 0.5]
        inner = cv2.erode(m, k) if area > 200 else m
        sel = inner > 0
        if not sel.any():
            sel = m > 0
        ratio = _as_float(img[y0:y1, x0:x1])[sel] / seg.table(x0, y0, x1, y1)[sel]
        colour = ratio.mean(axis=0) * white
        sup = fit_superellipse(cnt.astype(float) + 0.5, p.fit_points)
        out.append(
            ObjectFeatures(
                centroid,
                [x0, y0, x1, y1],
                {
                    "colour": soft_clip(colour),
                    "shape": sup.shape_vector(),
                    "size": [area / (h * w)],
                },
                sup,
            )
        )
    return tuple(out)
