"""Seeing the hands in the overhead camera image (issue 12: perception reads the images).

The robot watches the partner's hand in the image MuJoCo renders from the overhead camera
(:meth:`mirrorsim.sim.table_world.TableWorld.render`, perspective, shadows), not in the
simulator's state:

1. **segment by colour**: skin pixels (:func:`skin_mask`: hue 10-40 degrees, saturation
   0.15-0.6, not dark; the objects' colours are saturated, the table and the arm grey),
   opened with a 3 x 3 square (the one-pixel rims of orange and yellow objects, where their
   colour blends with the grey table, have skin's hue and saturation) and holes filled (the
   specular highlight);
2. **by shape**: the largest connected region is the hand and forearm; the hand is the
   near end of it (the forearm comes from the partner's side, image up), an ellipsoid
   :data:`HAND_HALF_WIDTH` x :data:`HAND_HALF_LENGTH` m: its centre lies
   ``HAND_HALF_LENGTH`` behind the region's near edge, across at the mean of the region's
   pixels in the hand's rows;
3. **back-projection**: pixels go to the plane :data:`HAND_HEIGHT` above the table with
   the camera's pinhole model (:meth:`~mirrorsim.sim.table_world.TableWorld.pixel_to_table`:
   intrinsics from ``fovy`` and the image size, extrinsics from MuJoCo's camera pose). The
   hand's height and size are what the robot knows of the partner's hand, as it knows the
   height of the plane it places objects on (:data:`mirrorsim.robot.commands.SEEN_HEIGHT`).

The hand is **lost** (:attr:`HandSight.xy` is None, :attr:`HandSight.why` says why) when no
skin region is big enough (out of view, or covered), when the region's near end touches the
image border (partly out of view), or when no row of it is as wide as a hand (the robot's
arm lies across the hand and only the forearm is left). The observers then get a row of NaN:
the particle filter takes a prediction-only step (:func:`mirrorsim.understand.filter.recognize`).

The robot's own hand is seen the same way (:func:`see_robot_hand`): the white finger at the
tip of the grey arm, found as the bright region that is not in the robot's view of the bare
table (rendered without the arm, :meth:`TableWorld.render` ``robot=False``), its centre to
a fraction of a pixel, back-projected to the height of the finger's top, which the robot
knows from its own slide joint. Babbling watches it in the body camera
(:data:`mirrorsim.sim.table_world.BODY_CAMERA`), which sees the arm's whole workspace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "HAND_HEIGHT",
    "HAND_HALF_LENGTH",
    "HAND_HALF_WIDTH",
    "SKIN",
    "VIEW",
    "HandSight",
    "skin_mask",
    "find_hand",
    "see_partner_hand",
    "watch_partner",
    "see_robot_hand",
]

Array = NDArray[np.float64]

#: Height of the partner's hand above the table (the mocap body's ``z``), m.
HAND_HEIGHT = 0.08
#: Half length (along the forearm) and half width of the partner's hand, m.
HAND_HALF_LENGTH = 0.06
HAND_HALF_WIDTH = 0.045
#: The partner's skin reflectance (the mocap body's ``rgba`` in the world's MJCF).
SKIN = (0.93, 0.75, 0.62)
#: Image size the robot watches with, pixels (width, height): 3.9 mm a pixel at the hand (1.12 m below the camera).
VIEW = (240, 240)

_MIN_AREA = 0.3  # fraction of the hand's expected area that must be seen
_MIN_WIDTH = 0.8  # the widest row near the tip, as a fraction of the hand's width
_FIT_PX = 4.0  # the most the hand's end may differ from the ellipse's, pixels (RMS)
_FULL = 0.6  # the hand's full width is reached no nearer its seen end than this x half length


@dataclass(frozen=True)
class HandSight:
    """Where a hand was seen, or why it was not.

    Attributes
    ----------
    xy : ndarray of shape (2,) or None
        World position on the table plane, m; None when the hand is lost.
    pixels : int
        Pixels of the region taken for the hand (0 when none).
    why : str or None
        Why the hand is lost ("not in view", "at the edge of the view", "occluded ...").
    """

    xy: Array | None
    pixels: int
    why: str | None = None


def skin_mask(image: ArrayLike) -> NDArray[np.bool_]:
    """Pixels of the partner's skin in an RGB image (H, W, 3), uint8 or [0, 1] floats.

    Hue 10-40 degrees (red highest, green above blue), saturation 0.15-0.6, brightness at
    least 0.25 (skin in the arm's shadow is kept), then a 3 x 3 opening and holes filled.

    Returns
    -------
    ndarray of bool, shape (H, W)
    """
    from scipy import ndimage

    im = np.asarray(image)
    if im.ndim != 3 or im.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3), found shape {im.shape}")
    f = im.astype(float) / (255.0 if im.dtype == np.uint8 else 1.0)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    mx = f.max(axis=2)
    mn = f.min(axis=2)
    chroma = mx - mn
    sat = np.where(mx > 0, chroma / np.maximum(mx, 1e-9), 0.0)
    hue = 60.0 * (g - b) / np.maximum(chroma, 1e-9)  # red is the largest: hue in (-60, 60)
    raw = (r >= mx) & (g > b) & (hue >= 10) & (hue <= 40) & (sat >= 0.15) & (sat <= 0.6)
    raw &= mx >= 0.25
    opened = ndimage.binary_opening(raw, structure=np.ones((3, 3), bool))
    out: NDArray[np.bool_] = ndimage.binary_fill_holes(opened)
    return out


def find_hand(
    mask: ArrayLike,
    to_plane,
    *,
    half_length: float = HAND_HALF_LENGTH,
    half_width: float = HAND_HALF_WIDTH,
    pixel_m: float,
) -> HandSight:
    """The hand in a skin mask: the near end of its largest region (shape step of the module).

    Parameters
    ----------
    mask : array_like of bool, shape (H, W)
        Skin pixels; image ``v`` grows towards the robot (world ``-y``), the forearm comes
        from smaller ``v``.
    to_plane : callable
        Pixel coordinates (u, v), shape (n, 2) -> points of the hand's plane (world m, (n, 2)).
    half_length, half_width : float
        The hand's ellipsoid, m.
    pixel_m : float
        The size of a pixel on the hand's plane, m.

    Returns
    -------
    HandSight
    """
    from scipy import ndimage

    m = np.asarray(mask, dtype=bool)
    H, W = m.shape
    labels, n = ndimage.label(m)
    expected = np.pi * half_length * half_width / pixel_m**2
    if n == 0:
        return HandSight(None, 0, "not in view")
    sizes = np.bincount(labels.ravel())[1:]
    k = int(np.argmax(sizes)) + 1
    if sizes[k - 1] < _MIN_AREA * expected:
        return HandSight(None, int(sizes[k - 1]), "not in view (too few skin pixels)")
    vs, us = np.nonzero(labels == k)
    v_tip = int(vs.max())
    if v_tip >= H - 1 or (us[vs >= v_tip - 2].min() <= 0) or (us[vs >= v_tip - 2].max() >= W - 1):
        return HandSight(None, int(sizes[k - 1]), "at the edge of the view")
    rows = int(np.ceil(2 * half_length / pixel_m))
    near = vs > v_tip - rows
    if near.sum() < _MIN_AREA * expected:
        return HandSight(None, int(near.sum()), "occluded (too little of the hand seen)")
    # the width of each row from the near edge back (pixels), tip row first
    widths = np.array(
        [
            (us[vs == v].max() - us[vs == v].min() + 1) if (vs == v).any() else 0
            for v in range(v_tip, v_tip - rows, -1)
        ],
        dtype=float,
    )
    if widths.max() * pixel_m < _MIN_WIDTH * 2 * half_width:
        return HandSight(None, int(near.sum()), "occluded (no part as wide as a hand)")
    # a free hand is at 95 % of its width 0.69 half lengths behind its end; an end cut
    # by something lying across it (the robot's arm) widens sooner
    full = int(np.argmax(widths >= 0.95 * 2 * half_width / pixel_m))
    if (
        widths.max() >= 0.95 * 2 * half_width / pixel_m
        and (full + 1) * pixel_m < _FULL * half_length
    ):
        return HandSight(None, int(near.sum()), "occluded (its end cut short)")
    # the ellipse's width profile fitted to the near half: its centre lies half_length + shift
    # behind the seen edge (shift > 0 when the tip is hidden); a profile no ellipse fits is a
    # hand cut by something lying across it (the robot's arm)
    half = int(np.ceil(half_length / pixel_m))
    r = (np.arange(half) + 0.5) * pixel_m  # row centres behind the seen edge, m
    shifts = np.linspace(-0.02, 0.04, 61)[:, None]
    u = np.clip((r[None, :] - shifts - half_length) / half_length, -1.0, 1.0)
    model = 2.0 * half_width * np.sqrt(1.0 - u**2) / pixel_m
    model = np.where(r[None, :] - shifts >= 0, model, 0.0)
    rms = np.sqrt(np.mean((model - widths[None, :half]) ** 2, axis=1))
    best = int(np.argmin(rms))
    if rms[best] > _FIT_PX:
        return HandSight(
            None, int(near.sum()), f"occluded (no hand-shaped end: {rms[best]:.1f} px off)"
        )
    centre_u = float(us[near].mean()) + 0.5
    edge = to_plane(np.array([[centre_u, v_tip + 1.0]]))[0]
    xy = np.array([edge[0], edge[1] + half_length + float(shifts[best, 0])])
    return HandSight(xy, int(near.sum()))


def _pixel_m(world, width: int, height: int, z: float, camera: str = "overhead") -> float:
    a = world.pixel_to_table(
        np.array([[width / 2, height / 2], [width / 2 + 1, height / 2]]), width, height, z, camera
    )
    return float(np.linalg.norm(a[1] - a[0]))


def see_partner_hand(
    world, *, view: tuple[int, int] = VIEW, image: ArrayLike | None = None
) -> HandSight:
    """The partner's hand in the overhead image (rendered now unless ``image`` is given).

    Parameters
    ----------
    world : TableWorld
    view : (int, int)
        Image width and height, pixels.
    image : array_like, shape (height, width, 3), optional
        An image already rendered from the overhead camera (with the arm and the partner).

    Returns
    -------
    HandSight
        ``xy`` in world metres on the hand's plane, or None and why.
    """
    w, h = view
    im = world.render(width=w, height=h, robot=True) if image is None else np.asarray(image)
    if im.shape[:2] != (h, w):
        raise ValueError(f"image must be {h} x {w} pixels (the view), found {im.shape[:2]}")
    return find_hand(
        skin_mask(im),
        lambda uv: world.pixel_to_table(uv, w, h, HAND_HEIGHT),
        pixel_m=_pixel_m(world, w, h, HAND_HEIGHT),
    )


def watch_partner(
    world, path: ArrayLike, *, view: tuple[int, int] = VIEW
) -> tuple[Array, Array, list[str]]:
    """Replay a path on the partner's hand and watch it in the camera, frame by frame.

    Parameters
    ----------
    world : TableWorld
    path : array_like, shape (T, 2)
        The partner's hand, world metres, one position a frame.
    view : (int, int)
        Image width and height, pixels.

    Returns
    -------
    seen : ndarray, shape (T, 2)
        Where the robot saw the hand (world m); a row of NaN where it was lost.
    truth : ndarray, shape (T, 2)
        Where the simulator had it (for the error only; the robot does not read it).
    lost : list of str
        One entry ``"frame k: why"`` per lost frame.
    """
    sights: list[HandSight] = []
    truth = world.replay_partner(
        path, on_frame=lambda wd: sights.append(see_partner_hand(wd, view=view))
    )
    seen = np.full(truth.shape, np.nan)
    lost = []
    for k, s in enumerate(sights):
        if s.xy is None:
            lost.append(f"frame {k}: {s.why}")
        else:
            seen[k] = s.xy
    return seen, truth, lost


def see_robot_hand(
    world,
    lift: float,
    *,
    view: tuple[int, int] = VIEW,
    background: ArrayLike | None = None,
    camera: str = "overhead",
) -> HandSight:
    """The robot's own finger in a camera's image (the overhead one, or the body camera).

    The finger is white; the table near the spot light is nearly as bright, so the finger is
    the grey (channels within 20 levels), bright (mean >= 150) pixels that are at least 6
    levels brighter than the bare table (``background``: the robot's view without its arm,
    rendered once), opened with a 2 x 2 square. 150, not brighter: beyond the table's near
    edge, far from the spot light, the white finger is at 170-207 and the grey links at
    most about 130. The largest such region, grown by one pixel, is the finger (lost if it
    holds less than 0.3 of the finger's disk); its centre is found to a fraction of a
    pixel, each pixel weighted by how much brighter than the bare table it is (the
    anti-aliased rim counts by how much of the finger it holds), and back-projected to the
    finger's top.

    Parameters
    ----------
    world : TableWorld
    lift : float
        The finger's slide, m (the robot feels it): its top is ``0.155 + lift`` above the
        table.
    view : (int, int)
        Image width and height, pixels.
    background : array_like, shape (height, width, 3), optional
        The bare table seen from the camera (rendered now with ``robot=False`` if absent).
    camera : str
        One of :data:`mirrorsim.sim.table_world.CAMERAS`: ``"overhead"`` (the table's view)
        or ``"body"`` (the arm's whole workspace, :data:`~mirrorsim.sim.table_world.BODY_VIEW`).

    Returns
    -------
    HandSight
        ``xy`` world m, or None and why (covered by the arm, out of view).
    """
    from scipy import ndimage

    w, h = view
    im = world.render(width=w, height=h, robot=True, camera=camera).astype(float)
    bg = (
        world.render(width=w, height=h, robot=False, camera=camera)
        if background is None
        else np.asarray(background)
    ).astype(float)
    if bg.shape != im.shape:
        raise ValueError(f"background must be {h} x {w} x 3 (the view), found {bg.shape}")
    grey = im.max(axis=2) - im.min(axis=2) < 20
    level, level_bg = im.mean(axis=2), bg.mean(axis=2)
    bright = grey & (level >= 150) & (level - level_bg >= 6)
    bright = ndimage.binary_opening(bright, structure=np.ones((2, 2), bool))
    labels, n = ndimage.label(bright)
    if n == 0:
        return HandSight(None, 0, "not in view (no finger seen)")
    k = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    vs, us = np.nonzero(ndimage.binary_dilation(labels == k) & grey)
    z = 0.155 + float(lift)
    r_px = 0.015 / _pixel_m(world, w, h, z, camera)
    if len(vs) < 0.3 * np.pi * r_px**2:
        return HandSight(None, len(vs), "occluded (too little of the finger seen)")
    weight = np.maximum(level[vs, us] - level_bg[vs, us], 0.0)
    c = np.array([[us @ weight / weight.sum() + 0.5, vs @ weight / weight.sum() + 0.5]])
    return HandSight(world.pixel_to_table(c, w, h, z, camera)[0], len(vs))
