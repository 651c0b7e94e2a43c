"""Joint attention: from a pointing gesture to a salience over the objects (thesis 4.3).

The thesis projects the hand position and its yaw on the table plane and makes "the salience
of each object proportional to the angle formed between the direction of the hand and the
relative direction between object and hand position"; samples are discarded "when the degree
of salience is not high enough, and the robot was unable to identify with certainty the most
salient objects". Read literally, salience *proportional* to the angle would favour the
objects pointed away from; we take the intended reading, a salience that *decreases* with the
angle: a wrapped Gaussian in the angle,

    s_i ∝ exp(-theta_i^2 / (2 sigma^2)),   theta_i = angle(d, c_i - o) in [0, pi],

normalised over the objects. The spread test keeps a sample only if the largest salience is at
least ``min_peak``, the effective number of salient objects ``exp(H(s))`` is at most
``max_spread``, and the best-aimed object is within ``max_miss_deg`` of the pointing ray.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mirrorsim.language.features import ObjectFeatures, Pointing

__all__ = [
    "AttentionParams",
    "Attention",
    "pointing_angles",
    "salience",
    "effective_number",
    "attend",
    "estimate_pointing_sigma",
    "concentrated_salience",
    "simulate_pointing",
]


class AttentionParams(NamedTuple):
    """Settings of joint attention.

    Attributes
    ----------
    sigma_deg : float
        Angular width of the salience (degrees).
    min_peak : float
        Smallest admissible largest salience.
    max_spread : float
        Largest admissible effective number of salient objects, ``exp(entropy)``.
    max_miss_deg : float
        Largest admissible angle between the ray and the best-aimed object.
    """

    sigma_deg: float = 10.0
    min_peak: float = 0.5
    max_spread: float = 2.0
    max_miss_deg: float = 30.0


class Attention(NamedTuple):
    """Result of :func:`attend`: the salience, whether it passes the spread test, and why not."""

    salience: np.ndarray
    focused: bool
    reason: str
    angles_deg: np.ndarray


def pointing_angles(pointing: Pointing, centroids: np.ndarray) -> np.ndarray:
    """Angles (radians, in [0, pi]) between the pointing ray and the hand-to-object directions.

    Parameters
    ----------
    pointing : Pointing
    centroids : ndarray, shape (n, 2)

    Returns
    -------
    ndarray, shape (n,)
        An object under the hand (distance < 1e-9 px) gets angle 0.
    """
    rel = np.asarray(centroids, float).reshape(-1, 2) - np.asarray(pointing.origin, float)
    d = np.asarray(pointing.direction, float)
    # atan2 of cross and dot: accurate near 0 and pi, unlike arccos of a normalised dot
    cross = d[0] * rel[:, 1] - d[1] * rel[:, 0]
    dot = rel @ d
    return np.abs(np.arctan2(cross, dot))


def salience(
    pointing: Pointing, centroids: np.ndarray, params: AttentionParams | None = None
) -> np.ndarray:
    """Salience of each object, shape (n,), summing to 1 (see the module docstring)."""
    p = AttentionParams() if params is None else params
    theta = pointing_angles(pointing, centroids)
    if theta.size == 0:
        return theta
    logit = -0.5 * (theta / np.deg2rad(p.sigma_deg)) ** 2
    w = np.exp(logit - logit.max())
    return w / w.sum()


def effective_number(sal: np.ndarray) -> float:
    """``exp(entropy)`` of a salience: 1 if one object holds it all, n if uniform over n."""
    s = np.asarray(sal, float)
    s = s[s > 0]
    return float(np.exp(-(s * np.log(s)).sum())) if s.size else 0.0


def attend(
    pointing: Pointing,
    objects: Sequence[ObjectFeatures] | np.ndarray,
    params: AttentionParams | None = None,
) -> Attention:
    """Salience and spread test for one gesture.

    Parameters
    ----------
    pointing : Pointing
    objects : sequence of ObjectFeatures, or ndarray of centroids, shape (n, 2)
    params : AttentionParams, optional

    Returns
    -------
    Attention
        ``focused`` False with ``reason`` saying which test failed and by how much.
    """
    p = AttentionParams() if params is None else params
    if isinstance(objects, np.ndarray):
        cents = objects.reshape(-1, 2)
    else:
        cents = np.array([o.centroid for o in objects], float).reshape(-1, 2)
    if len(cents) == 0:
        return Attention(np.zeros(0), False, "no objects", np.zeros(0))
    sal = salience(pointing, cents, p)
    ang = np.rad2deg(pointing_angles(pointing, cents))
    eff = effective_number(sal)
    if ang.min() > p.max_miss_deg:
        return Attention(
            sal,
            False,
            f"points at no object: nearest {ang.min():.0f} deg > {p.max_miss_deg:g}",
            ang,
        )
    if sal.max() < p.min_peak:
        return Attention(
            sal, False, f"salience too spread: peak {sal.max():.2f} < {p.min_peak:g}", ang
        )
    if eff > p.max_spread:
        return Attention(
            sal, False, f"salience too spread: {eff:.2f} effective objects > {p.max_spread:g}", ang
        )
    return Attention(sal, True, "", ang)


def estimate_pointing_sigma(
    gestures: Sequence[tuple[Pointing, np.ndarray]],
    *,
    scale: float = 1.25,
    lo: float = 2.0,
    hi: float = 10.0,
    min_gestures: int = 10,
) -> float | None:
    """The salience width for a corpus, from how closely its gestures aim at some object.

    A gesture aims at its object with an angular error; the object nearest the ray is
    that object most of the time, so the root mean square of the smallest angle per
    gesture measures the pointer's precision (it underestimates it a little when another
    object happens to lie nearer the ray, hence ``scale``). A precise pointer (2-6 degrees)
    gets a sharp salience, a careless one a wide one; the width is kept in ``[lo, hi]``
    degrees (``hi`` is :class:`AttentionParams`' default, the widest).

    Parameters
    ----------
    gestures : sequence of (Pointing, ndarray of centroids, shape (n, 2))
    scale, lo, hi : float
    min_gestures : int
        With fewer gestures (with at least one object), None: keep the default.

    Returns
    -------
    float or None
        Degrees.
    """
    mins = []
    for pointing, cents in gestures:
        c = np.asarray(cents, float).reshape(-1, 2)
        if len(c):
            mins.append(float(np.rad2deg(pointing_angles(pointing, c).min())))
    if len(mins) < min_gestures:
        return None
    m = np.minimum(np.asarray(mins), hi * 3.0)  # a gesture at nothing does not dominate
    return float(np.clip(scale * np.sqrt(np.mean(m**2)), lo, hi))


def concentrated_salience(n: int, target: int, mass: float = 0.9) -> np.ndarray:
    """A salience with ``mass`` on ``target`` and the rest shared evenly, shape (n,)."""
    if not 0 <= target < n:
        raise ValueError(f"target: expected an index in [0, {n}), found {target}")
    if n == 1:
        return np.ones(1)
    s = np.full(n, (1.0 - mass) / (n - 1))
    s[target] = mass
    return s


def simulate_pointing(
    rng: np.random.Generator,
    target_xy: Sequence[float],
    image_size: tuple[int, int],
    noise_deg: float = 5.0,
    others: np.ndarray | None = None,
    reach: tuple[float, float] = (60.0, 170.0),
    n_candidates: int = 6,
    margin: float = 4.0,
) -> Pointing:
    """A demonstrator's pointing at ``target_xy``, with angular noise.

    The hand comes from the demonstrator's side of the table (the image bottom): its
    position is ``reach`` px from the aimed point, in a direction within 70 degrees of
    straight down, kept ``margin`` px inside the ``(width, height)`` image. A cooperative
    demonstrator (``others`` given: the centroids of the other objects, shape (m, 2)) picks,
    among ``n_candidates`` such positions, the one from which the aimed point is best
    separated in angle from the others, as people move their hand to disambiguate. The
    direction is the exact one rotated by a Gaussian angle of ``noise_deg`` degrees.
    """
    w, h = image_size
    aim = np.asarray(target_xy, float)
    best, best_gap = None, -np.inf
    for _ in range(max(1, n_candidates if others is not None and len(others) else 1)):
        phi = np.pi / 2 + np.deg2rad(rng.uniform(-70, 70))  # image y down: +pi/2 points down
        dist = rng.uniform(*reach)
        origin = aim + dist * np.array([np.cos(phi), np.sin(phi)])
        origin = np.clip(origin, [margin, margin], [w - margin, h - margin])
        if np.hypot(*(aim - origin)) < 1.0:
            continue
        if others is None or not len(others):
            best = origin
            break
        rel = np.asarray(others, float).reshape(-1, 2) - origin
        d = aim - origin
        gaps = np.abs(np.arctan2(d[0] * rel[:, 1] - d[1] * rel[:, 0], rel @ d))
        if gaps.min() > best_gap:
            best, best_gap = origin, gaps.min()
    if best is None:
        best = np.array([w / 2.0, h - margin])
    d = aim - best
    ang = np.arctan2(d[1], d[0]) + np.deg2rad(noise_deg) * rng.standard_normal()
    return Pointing.make(best, [np.cos(ang), np.sin(ang)])
