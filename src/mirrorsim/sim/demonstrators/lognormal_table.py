"""A seated person at a table, seen from above: sigma-lognormal reaches, hesitations, a noisy tracker.

This simulated demonstrator was written from its own description (issue 9, docs/demonstrator-styles.md)
and imports nothing from mirrorsim. It is meant only as a test set.

World (metres, a table seen from above: ``x`` to the person's right, ``y`` away from the person, the
origin at the table edge in front of the chest). Five items stand at fixed places, two more places
are used by motions in place, and the hand rests at one of three rest positions between actions:

========  ==================  ===========================================
label     place (x, y)        what the hand does
========  ==================  ===========================================
reach-*   cup, pen, book,     from a rest position to the item
          phone, bowl
wipe      (-0.05, 0.34)       back-and-forth strokes around the place,
                              with a drift
tap       (0.18, 0.27)        small repeated jabs; seen from above they
                              are loops of about 1 cm
retract   rest positions      from one of the items back to one of the
                              three rest positions
========  ==================  ===========================================

Motion model
------------
Reaches and retractions follow the sigma-lognormal model (Plamondon): the velocity is a sum of 1-3
lognormal pulses, each a stroke along a circular arc whose direction turns while it runs, so paths
are curved and speed profiles are asymmetric bells with long tails. About two reaches in three have
a secondary corrective submovement near the end (the primary stroke stops short of, or beside, the
target). About 30 % of reaches (10 % of retractions) hesitate: mid-reach the hand slows down or stops
for 0.1-0.5 s, then goes on. End points are scattered 1-3 cm around the item; starts 1-3 cm around
the rest position.

Tracker
-------
The frame rate of each recording is drawn in 25-40 Hz, with a timing jitter of about 10 % of a frame.
Positions carry Gaussian noise (2-6 mm, drawn per recording), about 1 % of frames are outliers that
jump 3-8 cm, and 1-3 % of frames are missing: their ``x`` and ``y`` cells are empty (never the first
or the last frame of a recording).

Mid-action starts
-----------------
About 15 % of recordings (each independently, probability 0.15) start in the middle of the action:
the first 20-50 % of their frames are cut off (less where that would leave under 0.8 s). Their ``t``
again starts at 0. Recordings last 0.8-6 s.
"""

from __future__ import annotations

import csv
import math
import pathlib
from collections.abc import Callable

import numpy as np
from scipy.special import erf, erfinv

NAME = "lognormal_table"
DESCRIPTION = (
    "2-D table seen from above (metres): a seated person reaches to 5 items with sigma-lognormal "
    "speed profiles (1-3 curved strokes, corrective submovements, hesitations), wipes, taps and "
    "retracts to one of 3 rest positions; 25-40 Hz with jitter, 2-6 mm noise, 1 % outliers, "
    "1-3 % missing frames, 15 % of recordings start mid-action."
)

ITEMS: dict[str, tuple[float, float]] = {
    "cup": (0.32, 0.42),
    "pen": (-0.28, 0.38),
    "book": (0.02, 0.56),
    "phone": (0.42, 0.20),
    "bowl": (-0.42, 0.22),
}
"""Fixed places of the items (x, y) in metres."""

WIPE_PLACE: tuple[float, float] = (-0.05, 0.34)
"""Centre of the wiped patch."""

TAP_PLACE: tuple[float, float] = (0.18, 0.27)
"""Where the hand taps (a bell on the table)."""

REST_POSITIONS: tuple[tuple[float, float], ...] = ((0.12, 0.07), (-0.10, 0.09), (0.02, 0.17))
"""Rest positions of the hand between actions."""

LABELS: tuple[str, ...] = tuple(f"reach-{k}" for k in ITEMS) + ("wipe", "tap", "retract")
DIM = 2

MID_ACTION_FRACTION = 0.15
"""Probability that a recording starts in the middle of its action."""

_FINE_HZ = 1000.0


# --------------------------------------------------------------------------------------------
# sigma-lognormal strokes
# --------------------------------------------------------------------------------------------


class _Stroke:
    """One lognormal stroke along a circular arc.

    Parameters
    ----------
    t0 : float
        Onset time (s).
    mu, sigma : float
        Log-time delay and log-response time of the lognormal impulse response.
    disp : complex
        Chord of the stroke (end minus start), metres, as ``x + 1j * y``.
    turn : float
        How much the direction turns during the stroke (rad); 0 is a straight stroke.
    """

    def __init__(self, t0: float, mu: float, sigma: float, disp: complex, turn: float):
        self.t0, self.mu, self.sigma, self.disp, self.turn = t0, mu, sigma, disp, turn

    def fraction(self, t: np.ndarray) -> np.ndarray:
        """Cumulative lognormal: the fraction of the stroke done at times ``t``."""
        tau = np.asarray(t, dtype=float) - self.t0
        out = np.zeros_like(tau)
        pos = tau > 0
        out[pos] = 0.5 * (1.0 + erf((np.log(tau[pos]) - self.mu) / (self.sigma * math.sqrt(2.0))))
        return out

    def time_at_fraction(self, q: float) -> float:
        """Time at which the fraction ``q`` (0 < q < 1) of the stroke is done."""
        return self.t0 + math.exp(
            self.mu + self.sigma * math.sqrt(2.0) * float(erfinv(2.0 * q - 1.0))
        )

    def position(self, t: np.ndarray) -> np.ndarray:
        """Displacement (complex) contributed by the stroke at times ``t``."""
        f = self.fraction(t)
        if abs(self.turn) < 1e-6:
            return self.disp * f
        # direction turning linearly with the fraction done: an arc; normalised to the chord
        arc = (np.exp(1j * self.turn * f) - 1.0) / (np.exp(1j * self.turn) - 1.0)
        return self.disp * arc


def _lognormal_strokes(
    rng: np.random.Generator, start: complex, end: complex, t_onset: float
) -> list[_Stroke]:
    """Draw 1-3 strokes that carry the hand from ``start`` to ``end`` exactly."""
    total = end - start
    dist = abs(total)
    fitts = (max(dist, 0.05) / 0.3) ** 0.3
    mu = math.log(rng.uniform(0.4, 0.65) * fitts)
    sigma = rng.uniform(0.28, 0.48)
    turn = rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 0.8)
    n = int(rng.choice([1, 2, 3], p=[0.35, 0.45, 0.20]))
    if n == 1:
        return [_Stroke(t_onset, mu, sigma, total, turn)]
    # primary stops short of, or beside, the target; a corrective stroke makes up the rest
    gain = rng.uniform(0.86, 0.97)
    err = rng.normal(0.0, 0.07)
    primary = total * gain * complex(math.cos(err), math.sin(err))
    strokes: list[_Stroke] = []
    if n == 2:
        strokes.append(_Stroke(t_onset, mu, sigma, primary, turn))
    else:
        # the primary itself is two overlapping strokes in different directions (a curved path)
        w = rng.uniform(0.45, 0.7)
        dev = rng.choice([-1.0, 1.0]) * rng.uniform(0.15, 0.35)
        first = primary * w * complex(math.cos(dev), math.sin(dev))
        strokes.append(_Stroke(t_onset, mu - 0.15, sigma, first, turn * 0.5))
        t1 = strokes[0].time_at_fraction(rng.uniform(0.3, 0.55))
        strokes.append(_Stroke(t1, mu - 0.25, sigma, primary - first, -turn * 0.5))
    t_corr = strokes[-1].time_at_fraction(rng.uniform(0.6, 0.85))
    rest = total - sum(s.disp for s in strokes)
    strokes.append(
        _Stroke(
            t_corr,
            math.log(rng.uniform(0.22, 0.38)),
            rng.uniform(0.25, 0.4),
            rest,
            rng.uniform(-0.5, 0.5),
        )
    )
    return strokes


def _hesitation_rate(rng: np.random.Generator, t_mid: float) -> Callable[[np.ndarray], np.ndarray]:
    """Clock rate of the motion around a hesitation centred near ``t_mid`` (1 = normal speed)."""
    pause = rng.uniform(0.1, 0.5)
    ramp = rng.uniform(0.04, 0.10)
    depth = 1.0 if rng.random() < 0.5 else rng.uniform(0.6, 0.85)  # stop, or slow down
    a = t_mid - pause / 2 - ramp
    b = t_mid + pause / 2 + ramp

    def rate(t: np.ndarray) -> np.ndarray:
        w = np.zeros_like(t)
        up = (t >= a) & (t < a + ramp)
        w[up] = 0.5 - 0.5 * np.cos(np.pi * (t[up] - a) / ramp)
        w[(t >= a + ramp) & (t <= b - ramp)] = 1.0
        down = (t > b - ramp) & (t <= b)
        w[down] = 0.5 + 0.5 * np.cos(np.pi * (t[down] - (b - ramp)) / ramp)
        return 1.0 - depth * w

    return rate


# --------------------------------------------------------------------------------------------
# actions: each returns (position of motion time -> complex array, motion duration, clock rate)
# --------------------------------------------------------------------------------------------


def _scatter(rng: np.random.Generator, lo: float = 0.01, hi: float = 0.03) -> complex:
    r = rng.uniform(lo, hi)
    a = rng.uniform(0.0, 2.0 * math.pi)
    return complex(r * math.cos(a), r * math.sin(a))


def _c(p: tuple[float, float]) -> complex:
    return complex(p[0], p[1])


def _pointing(rng: np.random.Generator, start: complex, end: complex, p_hesitate: float):
    lead = rng.uniform(0.03, 0.25)
    strokes = _lognormal_strokes(rng, start, end, lead)
    t_end = max(s.time_at_fraction(0.995) for s in strokes) + rng.uniform(0.05, 0.25)

    def pos(t: np.ndarray) -> np.ndarray:
        return start + sum(s.position(t) for s in strokes)

    rate = None
    if rng.random() < p_hesitate:
        rate = _hesitation_rate(rng, strokes[0].time_at_fraction(rng.uniform(0.3, 0.65)))
    return pos, t_end, rate


def _reach(rng: np.random.Generator, item: str):
    start = _c(REST_POSITIONS[rng.integers(len(REST_POSITIONS))]) + _scatter(rng)
    end = _c(ITEMS[item]) + _scatter(rng)
    return _pointing(rng, start, end, 0.3)


def _retract(rng: np.random.Generator):
    names = list(ITEMS)
    start = _c(ITEMS[names[rng.integers(len(names))]]) + _scatter(rng)
    end = _c(REST_POSITIONS[rng.integers(len(REST_POSITIONS))]) + _scatter(rng)
    return _pointing(rng, start, end, 0.1)


def _smooth_envelope(t: np.ndarray, duration: float, ramp: float) -> np.ndarray:
    up = np.clip(t / ramp, 0.0, 1.0)
    down = np.clip((duration - t) / ramp, 0.0, 1.0)
    return np.sin(0.5 * np.pi * up) ** 2 * np.sin(0.5 * np.pi * down) ** 2


def _wipe(rng: np.random.Generator):
    centre = _c(WIPE_PLACE) + _scatter(rng, 0.0, 0.03)
    freq = rng.uniform(1.2, 2.5)
    cycles = rng.uniform(2.0, 5.0)
    duration = cycles / freq + rng.uniform(0.3, 0.6)
    amp = rng.uniform(0.04, 0.10)
    axis = rng.normal(0.0, 0.35)  # mostly left-right
    u = complex(math.cos(axis), math.sin(axis))
    ecc = rng.uniform(0.05, 0.3)  # strokes are thin ellipses, not lines
    drift = _scatter(rng, 0.01, 0.03)  # metres per second
    chirp = rng.uniform(-0.15, 0.15)
    phase0 = rng.uniform(0, 2 * math.pi)
    ramp = rng.uniform(0.15, 0.3)

    def pos(t: np.ndarray) -> np.ndarray:
        ph = 2 * math.pi * freq * (t + 0.5 * chirp * t**2 / max(duration, 1e-6)) + phase0
        env = _smooth_envelope(t, duration, ramp)
        osc = amp * env * (np.cos(ph) + 1j * ecc * np.sin(ph))
        return centre + drift * (t - duration / 2) + u * osc

    return pos, duration, None


def _tap(rng: np.random.Generator):
    centre = _c(TAP_PLACE) + _scatter(rng, 0.0, 0.02)
    n_taps = int(rng.integers(3, 8))
    freq = rng.uniform(2.5, 4.5)
    intervals = rng.uniform(0.8, 1.25, n_taps) / freq
    onsets = 0.15 + np.concatenate([[0.0], np.cumsum(intervals[:-1])])
    duration = float(onsets[-1] + intervals[-1] + rng.uniform(0.15, 0.35))
    towards = complex(0.0, 1.0) * complex(
        math.cos(rng.normal(0, 0.4)), math.sin(rng.normal(0, 0.4))
    )
    r_along = rng.uniform(0.008, 0.02, n_taps)
    r_side = rng.uniform(0.002, 0.006, n_taps) * rng.choice([-1.0, 1.0])
    wander = _scatter(rng, 0.002, 0.008)

    def pos(t: np.ndarray) -> np.ndarray:
        out = np.full(t.shape, centre, dtype=complex) + wander * np.sin(np.pi * t / duration)
        for k in range(n_taps):
            ph = np.clip((t - onsets[k]) / (0.85 * intervals[k]), 0.0, 1.0) * 2 * math.pi
            out = out + towards * (
                r_along[k] * 0.5 * (1 - np.cos(ph)) + 1j * r_side[k] * np.sin(ph)
            )
        return out

    return pos, duration, None


def _action(rng: np.random.Generator, label: str):
    if label.startswith("reach-"):
        return _reach(rng, label[len("reach-") :])
    if label == "wipe":
        return _wipe(rng)
    if label == "tap":
        return _tap(rng)
    if label == "retract":
        return _retract(rng)
    raise ValueError(f"unknown label {label!r}")


# --------------------------------------------------------------------------------------------
# the tracker
# --------------------------------------------------------------------------------------------


def _record(rng: np.random.Generator, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Simulate one recording: frame times (s, from 0) and positions (n, 2) with NaN for missing."""
    pos, t_motion, rate = _action(rng, label)
    # recording clock -> motion clock (a hesitation slows the motion clock down)
    tf = np.arange(0.0, t_motion + 3.0, 1.0 / _FINE_HZ)
    if rate is None:
        tau = tf.copy()
    else:
        tau = np.concatenate([[0.0], np.cumsum(rate(tf[:-1]) / _FINE_HZ)])
    t_rec = float(np.interp(t_motion, tau, tf))
    t_rec = float(np.clip(max(t_rec, 0.85 + rng.uniform(0.0, 0.1)), 0.85, 6.0))

    hz = rng.uniform(25.0, 40.0)
    jitter = rng.uniform(0.05, 0.15)
    n_max = int(t_rec * 40 * 1.6) + 10
    dts = np.clip(rng.normal(1.0 / hz, jitter / hz, n_max), 0.3 / hz, None)
    times = np.concatenate([[0.0], np.cumsum(dts)])
    times = times[times <= t_rec]
    xy = pos(np.interp(times, tf, tau))
    xy = np.column_stack([xy.real, xy.imag])

    noise = rng.uniform(0.002, 0.006)
    xy = xy + rng.normal(0.0, noise, xy.shape)
    outliers = rng.random(len(times)) < 0.01
    n_out = int(outliers.sum())
    if n_out:
        ang = rng.uniform(0, 2 * math.pi, n_out)
        mag = rng.uniform(0.03, 0.08, n_out)
        xy[outliers] += np.column_stack([mag * np.cos(ang), mag * np.sin(ang)])

    if rng.random() < MID_ACTION_FRACTION:
        frac = rng.uniform(0.2, 0.5)
        # the first kept frame: the cut takes frac of the recording, leaving at least 0.8 s
        i = int(np.searchsorted(times, min(frac * times[-1], times[-1] - 0.8), side="right")) - 1
        if i > 0:
            times, xy = times[i:] - times[i], xy[i:]

    miss_rate = rng.uniform(0.01, 0.03)
    missing = rng.random(len(times)) < miss_rate
    missing[0] = missing[-1] = False
    xy[missing] = np.nan
    return times, xy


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
    """Write one CSV in the DEMOS.csv layout: header ``trial,label,t,x,y``.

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
        The file written. Trials are numbered 1, 2, ... in a shuffled label order. Empty ``x``
        and ``y`` cells mark frames the tracker missed (1-3 %); about 15 % of recordings start
        mid-action (their first 20-50 % cut off).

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
        w.writerow(["trial", "label", "t", "x", "y"])
        for trial, li in enumerate(order, start=1):
            label = LABELS[li]
            times, xy = _record(rng, label)
            for t, (x, y) in zip(times, xy, strict=True):
                cells = ["" if math.isnan(v) else f"{v:.5f}" for v in (x, y)]
                w.writerow([trial, label, f"{t:.4f}", *cells])
    return out
