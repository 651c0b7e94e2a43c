"""A standing person at a workbench, in 3-D: skewed speed profiles, via points, pick-and-place, tremor.

This simulated demonstrator was written from its own description (issue 9, docs/demonstrator-styles.md)
and imports nothing from mirrorsim. It is meant only as a test set.

World (metres: ``x`` to the person's right, ``y`` forward, ``z`` up from the floor; the bench top is
at z = 0.90, a low shelf at 1.20, a high shelf at 1.45). Four items and two places for putting things
down stand at fixed places:

==========  =====================  ========================================================
name        place (x, y, z)        notes
==========  =====================  ========================================================
drill       (0.38, 0.52, 0.95)     on the bench, behind a vice (top at 1.10): reaches go over it
screws      (-0.30, 0.56, 1.23)    a box on the low shelf
tape        (0.05, 0.66, 1.48)     on the high shelf
cup         (-0.14, 0.40, 0.97)    a paint cup on the bench
tray        (0.12, 0.42, 0.93)     a place on the bench
rack        (0.36, 0.62, 1.36)     a place on the right, behind a toolbox (top at 1.20)
==========  =====================  ========================================================

Labels: ``reach-drill``, ``reach-screws``, ``reach-tape``, ``reach-cup`` (a reach that ends at the
item); ``move-screws-to-tray`` and ``move-cup-to-rack`` (pick-and-place, one action: a reach that
stops at the item, a dwell of 0.2-0.6 s, a lift and a carry to the place); ``stir`` (the hand, above
the cup, draws 2-5 circles of radius 2-5 cm).

Motion model
------------
The hand follows a smooth path through via points (a bulge to the side and upwards, a point above
an obstacle, a pre-grasp point above items on the bench). Progress along the path is NOT
minimum-jerk: each movement draws one of three speed profiles, a fast ramp followed by a long slow
approach (exponential decay), a gamma-shaped bell (skewed to the start), or a fast primary phase
followed by a slow homing phase. A physiological tremor of 6-12 Hz and 1-3 mm amplitude (drawn per
recording, slowly modulated) is added throughout. Starts are scattered 1-3 cm around one of two
rest positions (a reach starts from another item in about 25 % of recordings); end points are
scattered 1-3 cm around the item.

Tracker
-------
A steady 30 Hz (``t = k / 30``), no missing frames. Raw samples carry 2-5 mm Gaussian noise and are
smoothed like a real tracker's output: either a centred moving average of 3-7 frames or a causal
alpha-beta (Kalman-like) filter, which lags the hand; then 0.3-1 mm of residual noise is added.
No recording starts mid-action. Recordings last 0.8-6 s.
"""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np
from scipy.interpolate import CubicSpline

NAME = "tremor_3d"
DESCRIPTION = (
    "3-D standing person at a workbench (metres, z up): reaches to 4 items at different heights "
    "with skewed non-minimum-jerk speed profiles and via points over obstacles, two pick-and-place "
    "actions (move-X-to-Y), stirring circles above a cup; 6-12 Hz tremor of 1-3 mm; a smoothed "
    "30 Hz tracker with noise, no missing frames."
)

ITEMS: dict[str, tuple[float, float, float]] = {
    "drill": (0.38, 0.52, 0.95),
    "screws": (-0.30, 0.56, 1.23),
    "tape": (0.05, 0.66, 1.48),
    "cup": (-0.14, 0.40, 0.97),
}
"""Fixed places of the items (x, y, z) in metres."""

PLACES: dict[str, tuple[float, float, float]] = {
    "tray": (0.12, 0.42, 0.93),
    "rack": (0.36, 0.62, 1.36),
}
"""Fixed places where items are put down."""

OBSTACLE_TOPS: dict[str, tuple[float, float, float]] = {
    "vice": (0.30, 0.44, 1.10),
    "toolbox": (0.18, 0.52, 1.20),
}
"""Centres of the tops of obstacles the hand passes over."""

REST_POSITIONS: tuple[tuple[float, float, float], ...] = ((0.20, 0.22, 0.96), (0.04, 0.20, 1.00))
"""Rest positions of the hand (near the bench edge)."""

MOVES: dict[str, tuple[str, str]] = {
    "move-screws-to-tray": ("screws", "tray"),
    "move-cup-to-rack": ("cup", "rack"),
}

LABELS: tuple[str, ...] = tuple(f"reach-{k}" for k in ITEMS) + tuple(MOVES) + ("stir",)
DIM = 3

HZ = 30.0
_SIM_HZ = 240.0
_BENCH_ITEMS = ("drill", "cup")  # approached from above


def _scatter(rng: np.random.Generator, lo: float = 0.01, hi: float = 0.03) -> np.ndarray:
    v = rng.normal(size=3)
    v[2] *= 0.5  # scatter mostly on the surface
    return v / np.linalg.norm(v) * rng.uniform(lo, hi)


def _speed_profile(rng: np.random.Generator, u: np.ndarray) -> np.ndarray:
    """Progress s(u) in [0, 1] over normalised time u in [0, 1], from one of three skewed profiles."""
    kind = rng.integers(3)
    if kind == 0:  # fast ramp, then a long slow approach
        up = rng.uniform(0.12, 0.25)
        lam = rng.uniform(0.18, 0.32)
        v = np.where(u < up, u / up, np.exp(-(u - up) / lam))
    elif kind == 1:  # gamma-shaped bell
        k = rng.uniform(1.6, 3.2)
        b = k + 3.0 * math.sqrt(k)
        v = u ** (k - 1.0) * np.exp(-b * u)
    else:  # fast primary phase, slow homing phase
        split = rng.uniform(0.40, 0.55)
        share = rng.uniform(0.80, 0.92)
        p1 = np.where(u < split, np.sin(np.pi * u / split) ** 2, 0.0) * share / split
        p2 = np.where(
            u > split * 0.8, np.sin(np.pi * (u - split * 0.8) / (1 - split * 0.8)) ** 2, 0.0
        )
        v = p1 + p2 * (1 - share) / (1 - split * 0.8)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(u))])
    return s / s[-1]


def _path(points: list[np.ndarray]):
    """A smooth curve through ``points``; returns (function of arc length -> positions, length)."""
    pts = np.array(points)
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    spline = CubicSpline(chord, pts, bc_type="natural")
    dense_s = np.linspace(0.0, chord[-1], 600)
    dense = spline(dense_s)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])

    def at(length: np.ndarray) -> np.ndarray:
        return spline(np.interp(length, arc, dense_s))

    return at, float(arc[-1])


def _movement(
    rng: np.random.Generator,
    start: np.ndarray,
    end: np.ndarray,
    via: list[np.ndarray],
    t: np.ndarray,
):
    """Positions at times ``t`` (from 0) of one movement; returns (positions, duration)."""
    d = float(np.linalg.norm(end - start))
    mid = 0.5 * (start + end)
    side = np.cross(end - start, [0.0, 0.0, 1.0])
    side = side / (np.linalg.norm(side) + 1e-9)
    bulge = (
        mid
        + side * rng.uniform(-0.04, 0.04)
        + np.array([0, 0, rng.uniform(0.01, 0.04)]) * (d > 0.1)
    )
    points = [start]
    if via:
        points += via
    else:
        points.append(bulge)
    points.append(end)
    at, length = _path(points)
    duration = rng.uniform(0.85, 1.25) * (0.75 + 1.9 * length)
    u = np.clip(t / duration, 0.0, 1.0)
    grid = np.linspace(0.0, 1.0, 400)
    prog = _speed_profile(rng, grid)
    return at(np.interp(u, grid, prog) * length), duration


def _approach_via(
    rng: np.random.Generator, item: str, target: np.ndarray, start: np.ndarray
) -> list[np.ndarray]:
    via: list[np.ndarray] = []
    if item == "drill":
        via.append(
            np.array(OBSTACLE_TOPS["vice"])
            + np.array([0.0, 0.0, rng.uniform(0.04, 0.08)])
            + _scatter(rng, 0, 0.02)
        )
    elif item == "rack":
        via.append(
            np.array(OBSTACLE_TOPS["toolbox"])
            + np.array([0.0, 0.0, rng.uniform(0.04, 0.08)])
            + _scatter(rng, 0, 0.02)
        )
    else:
        mid = 0.5 * (start + target)
        side = np.cross(target - start, [0.0, 0.0, 1.0])
        side = side / (np.linalg.norm(side) + 1e-9)
        via.append(
            mid + side * rng.uniform(-0.04, 0.04) + np.array([0, 0, rng.uniform(0.02, 0.06)])
        )
    if item in _BENCH_ITEMS or item == "tray":
        via.append(target + np.array([0.0, -0.01, rng.uniform(0.03, 0.07)]))  # pre-grasp, above
    return via


def _start(rng: np.random.Generator, exclude: str | None) -> np.ndarray:
    if rng.random() < 0.25:
        others = [k for k in ITEMS if k != exclude]
        return np.array(ITEMS[others[rng.integers(len(others))]]) + _scatter(rng)
    return np.array(REST_POSITIONS[rng.integers(len(REST_POSITIONS))]) + _scatter(rng)


def _hold(rng: np.random.Generator, at: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A hand holding still (a small settling drift)."""
    drift = _scatter(rng, 0.001, 0.005)
    return at + np.outer(1 - np.exp(-t / 0.15), drift)


def _reach_positions(rng: np.random.Generator, item: str) -> np.ndarray:
    start = _start(rng, item)
    end = np.array(ITEMS[item]) + _scatter(rng)
    via = _approach_via(rng, item, end, start)
    lead, tail = rng.uniform(0.05, 0.3), rng.uniform(0.1, 0.4)
    t = np.arange(0.0, 8.0, 1.0 / _SIM_HZ)
    move, dur = _movement(rng, start, end, via, np.clip(t - lead, 0.0, None))
    n = int(min(max(lead + dur + tail, 0.85), 6.0) * _SIM_HZ)
    return move[:n]


def _move_positions(rng: np.random.Generator, label: str) -> np.ndarray:
    item, place = MOVES[label]
    start = _start(rng, item)
    grasp = np.array(ITEMS[item]) + _scatter(rng)
    goal = np.array(PLACES[place]) + _scatter(rng)
    lead, dwell, tail = rng.uniform(0.05, 0.2), rng.uniform(0.2, 0.6), rng.uniform(0.1, 0.3)
    t = np.arange(0.0, 8.0, 1.0 / _SIM_HZ)
    reach, d1 = _movement(
        rng, start, grasp, _approach_via(rng, item, grasp, start), np.clip(t - lead, 0.0, None)
    )
    t_lift = lead + d1 + dwell
    held = _hold(rng, grasp, np.clip(t - lead - d1, 0.0, None))
    lift = held[min(int(t_lift * _SIM_HZ), len(t) - 1)]
    via = [lift + np.array([0.0, 0.0, rng.uniform(0.06, 0.12)])] + _approach_via(
        rng, place, goal, lift
    )
    carry, d2 = _movement(rng, lift, goal, via, np.clip(t - t_lift, 0.0, None))
    pos = np.where((t < lead + d1)[:, None], reach, np.where((t < t_lift)[:, None], held, carry))
    n = int(min(t_lift + d2 + tail, 6.0) * _SIM_HZ)
    return pos[:n]


def _stir_positions(rng: np.random.Generator) -> np.ndarray:
    centre = (
        np.array(ITEMS["cup"])
        + np.array([0.0, 0.0, rng.uniform(0.06, 0.10)])
        + _scatter(rng, 0.0, 0.015)
    )
    freq = rng.uniform(0.8, 2.0)
    turns = rng.uniform(2.0, 5.0)
    duration = float(np.clip(turns / freq + rng.uniform(0.2, 0.5), 1.2, 5.8))
    t = np.arange(0.0, duration, 1.0 / _SIM_HZ)
    radius = rng.uniform(0.02, 0.05)
    ratio = rng.uniform(0.65, 1.0)
    tilt = rng.uniform(0, math.pi)
    sense = rng.choice([-1.0, 1.0])
    phase = sense * 2 * math.pi * freq * t * (
        1 + rng.uniform(-0.1, 0.1) * t / duration
    ) + rng.uniform(0, 2 * math.pi)
    r = radius * (1 + 0.15 * np.sin(2 * math.pi * rng.uniform(0.2, 0.6) * t + rng.uniform(0, 6.3)))
    r = r * np.clip(t / 0.3, 0, 1) ** 0.5 * np.clip((duration - t) / 0.25, 0, 1) ** 0.5
    a, b = r * np.cos(phase), r * ratio * np.sin(phase)
    x = a * math.cos(tilt) - b * math.sin(tilt)
    y = a * math.sin(tilt) + b * math.cos(tilt)
    z = rng.uniform(0.003, 0.008) * np.sin(2 * phase)
    drift = np.outer(t / duration - 0.5, _scatter(rng, 0.003, 0.012))
    return centre + np.column_stack([x, y, z]) + drift


def _tremor(rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    f0 = rng.uniform(6.0, 12.0)
    amp = rng.uniform(0.001, 0.003)
    f = f0 + 0.4 * np.sin(2 * math.pi * rng.uniform(0.1, 0.4) * t + rng.uniform(0, 6.3))
    phase = 2 * math.pi * np.cumsum(f) / _SIM_HZ
    mod = 1 + 0.3 * np.sin(2 * math.pi * rng.uniform(0.3, 1.0) * t + rng.uniform(0, 6.3))
    weights = np.abs(rng.normal(1.0, 0.3, 3))
    offsets = rng.uniform(0, 2 * math.pi, 3)
    return (
        amp
        * mod[:, None]
        * weights[None, :]
        / weights.mean()
        * np.sin(phase[:, None] + offsets[None, :])
    )


def _smooth(rng: np.random.Generator, raw: np.ndarray) -> np.ndarray:
    if rng.random() < 0.5:  # centred moving average (offline smoothing)
        w = int(rng.choice([3, 5, 7]))
        pad = np.pad(raw, ((w // 2, w // 2), (0, 0)), mode="edge")
        kernel = np.ones(w) / w
        return np.column_stack(
            [np.convolve(pad[:, i], kernel, mode="valid") for i in range(raw.shape[1])]
        )
    alpha, beta = rng.uniform(0.35, 0.7), rng.uniform(0.04, 0.15)  # causal alpha-beta tracker
    dt = 1.0 / HZ
    x, v = raw[0].copy(), np.zeros(raw.shape[1])
    out = np.empty_like(raw)
    for k, z in enumerate(raw):
        pred = x + v * dt
        res = z - pred
        x = pred + alpha * res
        v = v + beta * res / dt
        out[k] = x
    return out


def _record(rng: np.random.Generator, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Simulate one recording: frame times (s, from 0) and positions (n, 3)."""
    if label.startswith("reach-"):
        pos = _reach_positions(rng, label[len("reach-") :])
    elif label in MOVES:
        pos = _move_positions(rng, label)
    elif label == "stir":
        pos = _stir_positions(rng)
    else:
        raise ValueError(f"unknown label {label!r}")
    t_sim = np.arange(len(pos)) / _SIM_HZ
    pos = pos + _tremor(rng, t_sim)
    n_frames = int(t_sim[-1] * HZ) + 1
    times = np.arange(n_frames) / HZ
    frames = np.column_stack([np.interp(times, t_sim, pos[:, i]) for i in range(3)])
    raw = frames + rng.normal(0.0, rng.uniform(0.002, 0.005), frames.shape)
    out = _smooth(rng, raw) + rng.normal(0.0, rng.uniform(0.0003, 0.001), frames.shape)
    return times, out


def _check_n(n_per_label: int) -> int:
    if isinstance(n_per_label, bool) or not isinstance(n_per_label, (int, np.integer)):
        raise ValueError(f"n_per_label must be an integer >= 1, got {n_per_label!r}")
    if n_per_label < 1:
        raise ValueError(f"n_per_label must be >= 1, got {n_per_label}")
    return int(n_per_label)


def _out_path(path) -> pathlib.Path:
    p = pathlib.Path(path)
    if p.is_dir():
        p = p / "DEMOS.csv"
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def write_recordings(path, n_per_label: int = 20, seed: int = 0) -> pathlib.Path:
    """Write one CSV in the DEMOS.csv layout: header ``trial,label,t,x,y,z``.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file to write (parents are created); an existing directory gets ``DEMOS.csv``.
    n_per_label : int, default 20
        Recordings of each label in ``LABELS``.
    seed : int, default 0
        Seed of ``numpy.random.default_rng``; the same seed gives the same file.

    Returns
    -------
    pathlib.Path
        The file written. Trials are numbered 1, 2, ... in a shuffled label order; frames are at
        a steady 30 Hz; no cell is empty and no recording starts mid-action.

    Raises
    ------
    ValueError
        If ``n_per_label`` is not an integer >= 1.
    """
    n = _check_n(n_per_label)
    rng = np.random.default_rng(seed)
    order = np.repeat(np.arange(len(LABELS)), n)
    rng.shuffle(order)
    out = _out_path(path)
    with out.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["trial", "label", "t", "x", "y", "z"])
        for trial, li in enumerate(order, start=1):
            label = LABELS[li]
            times, xyz = _record(rng, label)
            for t, p in zip(times, xyz, strict=True):
                w.writerow([trial, label, f"{t:.4f}", *(f"{v:.5f}" for v in p)])
    return out
