"""A cook at a kitchen counter, a 3-link arm moved in joint space, seen by a 15 Hz depth tracker.

The held-out demonstrator style of issue 9 (``demonstrators.HELD_OUT``), written by an engineer
who read only ``docs/demonstrator-styles.md``, issue 9 and the registry; it imports nothing from
mirrorsim.

World
-----
Metres, ``x`` to the cook's right, ``y`` away from the cook across the counter (the counter's
front edge is ``y = 0``), ``z`` up from the counter top. The items stand at fixed places
(:data:`PLACES`): a kettle and a pot at the back on the left, a pan on the front left burner,
a sink left of centre (below the counter top), a bowl in the middle, a plate, an oil bottle, a
jar and a knife block on the right, a dish rack and a shelf above the counter.

Body
----
Each seed is one person (:func:`draw_person`): a right arm of three joints (shoulder yaw,
shoulder pitch, elbow; upper arm about 0.31 m, forearm and hand about 0.41 m, both scaled by
0.94-1.06), the shoulder 2 cm about its nominal place, a personal tempo (durations times a
lognormal factor, sigma 0.15), stroke frequencies times 0.85-1.15, and a motor-noise gain
0.7-1.3. Reaches and carries are sums of submovements in **joint space**: every submovement
moves the joints by the difference of two inverse-kinematics solutions with a bell-shaped
(beta, skewed per trial) speed profile; the elbow starts 4 % earlier to 10 % later than the
shoulder, so the hand's path is curved and its speed profile is not minimum-jerk.
Submovements overlap by up to 25 % (coarticulation) or are separated by grasp pauses.
Motions in place are hand paths (circles, strokes, bursts, twists) turned into joint paths by
inverse kinematics. Every joint then gets signal-dependent motor noise (low-passed at 4 Hz,
standard deviation ``0.002 + 0.006 |dq/dt|`` rad times the person's gain) before the forward
kinematics gives the hand.

Variability
-----------
Durations grow with distance (``0.45 + 0.9 d`` s, times the tempo and a trial factor of
sigma 0.15); end points scatter (1.2, 1.8, 1.0 cm in x, y, z); the hand starts 3 cm about its
rest place; 0.1-0.4 s of stillness before a reach; 20 % of the reaches and carries hesitate
(stop for 0.1-0.35 s after 45-70 % of their main movement); 12 % of the reaches start toward
another reach target and are corrected after 25-45 % of the first movement; 10 % of the reach
and carry recordings **start in the middle**, after 15-35 % of the action (the motions in place
always start at their place).

Tracker
-------
A depth camera over the cook's right shoulder at (0.60, -0.60, 0.75) m, looking at the counter.
Nominal 15 Hz, the clock up to 3 % off per recording, frame times jittered by up to 6 ms, and
4 % of the frames lost (no row: uneven time steps). A frame is the mean of the hand over a 1/60 s
exposure, plus noise in the camera's frame: AR(1) (rho 0.6) of 3 mm plus 0.012 s times the hand
speed, 2.5 times larger along the viewing axis. The hand is not seen (empty ``x, y, z`` cells)
in bursts (mean 3 frames, starting with probability 1.2 % per frame, 6.2 % when the hand is
above 0.40 m or beyond y = 0.30 m, behind the items); the first and last two frames are seen.
1.5 % of the seen frames are outliers: the left hand taken for the right (near (-0.05, -0.02,
0.08)) or a flying depth pixel 8-25 cm along the viewing axis.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import butter, filtfilt
from scipy.special import betainc

NAME: str = "kitchen_counter"
DESCRIPTION: str = (
    "3-D, a cook at a kitchen counter: a 3-link right arm moved in joint space (bell-shaped, "
    "skewed submovements, elbow lag, coarticulation, hesitations, corrected starts), reaches, "
    "two pairs of carries that share their first half, stirring, shaking, wiping and opening a "
    "jar; a 15 Hz depth tracker with speed-dependent noise, lost frames, occlusions and outliers."
)
LABELS: tuple[str, ...] = (
    "reach-kettle",
    "reach-knife-block",
    "reach-shelf",
    "oil-to-pan",
    "oil-to-bowl",
    "plate-to-rack",
    "plate-to-sink",
    "stir-pot",
    "shake-over-pan",
    "wipe-counter",
    "open-jar",
)
DIM: int = 3

#: The fixed world: where the hand goes to for each item (metres, counter frame).
PLACES: dict[str, tuple[float, float, float]] = {
    "rest": (0.16, 0.06, 0.08),
    "kettle": (-0.16, 0.30, 0.14),
    "knife-block": (0.40, 0.28, 0.16),
    "shelf": (0.10, 0.34, 0.52),
    "oil": (0.34, 0.14, 0.14),
    "pan": (-0.16, 0.10, 0.18),
    "bowl": (0.04, 0.20, 0.14),
    "plate": (0.28, 0.06, 0.04),
    "rack": (0.38, 0.28, 0.40),
    "sink": (-0.12, 0.16, 0.00),
    "pot": (-0.12, 0.32, 0.26),
    "counter": (0.04, 0.14, 0.03),
    "jar": (0.22, 0.18, 0.16),
}
#: Nominal right shoulder (metres) and arm segment lengths (upper arm, forearm with hand).
SHOULDER: tuple[float, float, float] = (0.16, -0.14, 0.42)
ARM: tuple[float, float] = (0.31, 0.41)
#: Internal simulation rate (Hz) and the tracker's nominal frame rate (Hz).
SIM_RATE: float = 240.0
FRAME_RATE: float = 15.0
#: Where the camera is and what it looks at (metres).
CAMERA: tuple[float, float, float] = (0.60, -0.60, 0.75)
CAMERA_TARGET: tuple[float, float, float] = (0.05, 0.20, 0.10)
#: Fraction of reach and carry recordings that start in the middle, and where they start.
MIDWAY_P: float = 0.10
MIDWAY_FRACTION: tuple[float, float] = (0.15, 0.35)

_REACH = {"reach-kettle": "kettle", "reach-knife-block": "knife-block", "reach-shelf": "shelf"}
_CARRY = {
    "oil-to-pan": ("oil", "pan"),
    "oil-to-bowl": ("oil", "bowl"),
    "plate-to-rack": ("plate", "rack"),
    "plate-to-sink": ("plate", "sink"),
}
_IN_PLACE = ("stir-pot", "shake-over-pan", "wipe-counter", "open-jar")


@dataclass(frozen=True)
class Person:
    """One cook (one seed): body and habits.

    Attributes
    ----------
    shoulder : numpy.ndarray, shape (3,)
        Right shoulder position (metres).
    arm : tuple of float
        Upper-arm and forearm-with-hand lengths (metres).
    tempo : float
        Factor on every duration.
    freq : float
        Factor on the frequencies of motions in place.
    noise_gain : float
        Factor on the motor noise.
    """

    shoulder: np.ndarray
    arm: tuple[float, float]
    tempo: float
    freq: float
    noise_gain: float


@dataclass(frozen=True)
class Trial:
    """One simulated recording before and after the tracker.

    Attributes
    ----------
    label : str
        One of :data:`LABELS`.
    t_true : numpy.ndarray, shape (T,)
        Times of the true hand path (seconds from the recording's first frame; may start < 0).
    hand : numpy.ndarray, shape (T, 3)
        True hand path (metres).
    t : numpy.ndarray, shape (F,)
        Frame times (seconds, the first 0, increasing).
    obs : numpy.ndarray, shape (F, 3)
        Tracked positions (metres), NaN where the hand was not seen.
    info : dict
        What was drawn: ``hesitation``, ``corrected``, ``midway`` (fraction cut or 0).
    """

    label: str
    t_true: np.ndarray
    hand: np.ndarray
    t: np.ndarray
    obs: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


def draw_person(rng: np.random.Generator) -> Person:
    """Draw one cook's body and habits.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.

    Returns
    -------
    Person
        The person; every :data:`PLACES` entry is within reach of the drawn arm.
    """
    scale = rng.uniform(0.94, 1.06)
    return Person(
        shoulder=np.asarray(SHOULDER) + rng.normal(0.0, 0.02, 3),
        arm=(ARM[0] * scale, ARM[1] * scale),
        tempo=float(np.exp(rng.normal(0.0, 0.15))),
        freq=float(rng.uniform(0.85, 1.15)),
        noise_gain=float(rng.uniform(0.7, 1.3)),
    )


def inverse_kinematics(p: np.ndarray, person: Person) -> np.ndarray:
    """Joint angles that put the hand at ``p`` (elbow hanging below the shoulder-hand line).

    Parameters
    ----------
    p : numpy.ndarray, shape (..., 3)
        Hand positions (metres); out-of-reach ones are pulled onto the reachable shell.
    person : Person
        The body.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Shoulder yaw (from +y toward +x), shoulder pitch (up from horizontal), elbow flexion
        (radians).
    """
    l1, l2 = person.arm
    d = np.asarray(p, dtype=float) - person.shoulder
    yaw = np.arctan2(d[..., 0], d[..., 1])
    r = np.hypot(d[..., 0], d[..., 1])
    h = d[..., 2]
    dist = np.clip(np.hypot(r, h), abs(l1 - l2) + 0.01, 0.985 * (l1 + l2))
    ang = np.arctan2(h, r)
    c2 = np.clip((dist**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    elbow = np.arccos(c2)
    pitch = ang - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
    return np.stack([yaw, pitch, elbow], axis=-1)


def forward_kinematics(q: np.ndarray, person: Person) -> np.ndarray:
    """Hand position of joint angles ``q``.

    Parameters
    ----------
    q : numpy.ndarray, shape (..., 3)
        Shoulder yaw, shoulder pitch, elbow flexion (radians), as :func:`inverse_kinematics`.
    person : Person
        The body.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Hand positions (metres).
    """
    l1, l2 = person.arm
    yaw, pitch, elbow = q[..., 0], q[..., 1], q[..., 2]
    fore = pitch + elbow
    r = l1 * np.cos(pitch) + l2 * np.cos(fore)
    h = l1 * np.sin(pitch) + l2 * np.sin(fore)
    return person.shoulder + np.stack([r * np.sin(yaw), r * np.cos(yaw), h], axis=-1)


def _scatter(place: str, rng: np.random.Generator) -> np.ndarray:
    return np.asarray(PLACES[place]) + rng.normal(0.0, 1.0, 3) * np.array([0.012, 0.018, 0.010])


def _duration(a: np.ndarray, b: np.ndarray, person: Person, rng: np.random.Generator) -> float:
    d = float(np.linalg.norm(b - a))
    return (0.45 + 0.9 * d) * person.tempo * float(np.exp(rng.normal(0.0, 0.15)))


def _grid(dur: float) -> tuple[float, np.ndarray]:
    """A duration rounded to whole simulation steps and its time grid (end excluded)."""
    n = max(int(round(dur * SIM_RATE)), 2)
    return n / SIM_RATE, np.arange(n) / SIM_RATE


def _profile(t: np.ndarray, onset: float, dur: float, a: float, b: float) -> np.ndarray:
    return betainc(a, b, np.clip((t - onset) / dur, 0.0, 1.0))


def _submovements(
    points: list[np.ndarray], plan: list[tuple[float, float]], person: Person, rng
) -> tuple[np.ndarray, np.ndarray]:
    """Joint path of submovements from ``points[k]`` to ``points[k + 1]``, (onset, duration)."""
    end = max(on + dur for on, dur in plan) + rng.uniform(0.1, 0.4)
    t = np.arange(0.0, end, 1.0 / SIM_RATE)
    qs = [inverse_kinematics(p, person) for p in points]
    q = np.repeat(qs[0][None, :], t.size, axis=0)
    for k, (on, dur) in enumerate(plan):
        a = rng.uniform(1.8, 3.2)
        b = rng.uniform(1.8, 3.2)
        lag = rng.uniform(-0.04, 0.10) * dur
        dq = qs[k + 1] - qs[k]
        s = _profile(t, on, dur, a, b)
        q[:, 0] += dq[0] * s
        q[:, 1] += dq[1] * s
        q[:, 2] += dq[2] * _profile(t, on + lag, dur, a, b)
    return t, q


def _reach_or_carry(label: str, person: Person, rng: np.random.Generator):
    start = _scatter("rest", rng) + rng.normal(0.0, 0.02, 3)
    info: dict[str, Any] = {"hesitation": False, "corrected": False}
    points = [start]
    plan: list[tuple[float, float]] = []
    now = rng.uniform(0.1, 0.4)
    if label in _REACH:
        goal = _scatter(_REACH[label], rng)
        if rng.random() < 0.12:
            wrong = rng.choice([v for v in _REACH.values() if v != _REACH[label]])
            w = _scatter(str(wrong), rng)
            dur = _duration(start, w, person, rng)
            points.append(w)
            plan.append((now, dur))
            now += rng.uniform(0.25, 0.45) * dur
            info["corrected"] = True
            main_from = w
        else:
            main_from = start
        targets = [goal]
    else:
        grasp, put = _CARRY[label]
        g = _scatter(grasp, rng)
        lift = g + np.array([0.0, -0.01, rng.uniform(0.05, 0.10)])
        p = _scatter(put, rng) + np.array([0.0, 0.0, 0.08 if put in ("pan", "bowl") else 0.03])
        targets = [g, lift, p]
        main_from = start
    for k, goal in enumerate(targets):
        dur = _duration(main_from, goal, person, rng)
        if k != 1 and rng.random() < 0.2:  # a hesitation inside the movement
            f = rng.uniform(0.45, 0.70)
            via = main_from + f * (goal - main_from)
            points += [via, goal]
            plan += [(now, f * dur), (now + f * dur + rng.uniform(0.1, 0.35), (1 - f) * dur * 1.3)]
            now = plan[-1][0] + plan[-1][1]
            info["hesitation"] = True
        else:
            points.append(goal)
            plan.append((now, dur))
            now += dur
        if label in _CARRY and k == 0:
            now += rng.uniform(0.25, 0.6)  # the grasp
        elif label in _CARRY and k == 1:
            now -= rng.uniform(0.0, 0.25) * dur  # lift and carry overlap
        main_from = goal
    if label in _CARRY and _CARRY[label][1] in ("pan", "bowl"):  # pour: tip forward and back
        tip = main_from + np.array([0.0, 0.03, -0.03])
        points += [tip, main_from + np.array([0.0, 0.0, 0.01])]
        plan += [(now, 0.5 * person.tempo), (now + 0.5 * person.tempo + rng.uniform(0.5, 1.2), 0.5)]
    t, q = _submovements(points, plan, person, rng)
    return t, q, info


def _in_place(label: str, person: Person, rng: np.random.Generator):
    if label == "stir-pot":
        dur, t = _grid(rng.uniform(3.0, 6.0) * person.tempo)
        c = _scatter("pot", rng)
        r = rng.uniform(0.03, 0.06)
        ratio = rng.uniform(0.6, 1.0)
        rot = rng.uniform(0, np.pi)
        f = rng.uniform(0.8, 1.4) * person.freq
        ph = rng.choice([-1.0, 1.0]) * 2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)
        amp = np.clip(t / 0.4, 0, 1) * np.clip((dur - t) / 0.3, 0, 1)
        u, v = r * np.cos(ph) * amp, ratio * r * np.sin(ph) * amp
        drift = _smooth_noise(rng.normal(0, 1, (t.size, 2)), 0.5)
        drift *= 0.01 / max(np.abs(drift).max(), 1e-9)
        p = np.empty((t.size, 3))
        p[:, 0] = c[0] + u * np.cos(rot) - v * np.sin(rot) + drift[:, 0]
        p[:, 1] = c[1] + u * np.sin(rot) + v * np.cos(rot) + drift[:, 1]
        p[:, 2] = c[2] + 0.005 * np.sin(2 * ph)
    elif label == "shake-over-pan":
        c = _scatter("pan", rng) + np.array([0.0, 0.0, 0.12])
        pieces_t, pieces_p, now, here = [], [], 0.0, c.copy()
        for _ in range(int(rng.integers(2, 5))):
            bd, tb = _grid(rng.uniform(0.6, 1.2))
            f = rng.uniform(3.0, 5.0) * person.freq
            a = rng.uniform(0.015, 0.035) * np.sin(np.pi * tb / bd) ** 0.5
            osc = a * np.sin(2 * np.pi * f * tb)
            pb = here + np.outer(osc, np.array([0.2 * rng.normal(), 0.1 * rng.normal(), 1.0]))
            pieces_t.append(now + tb)
            pieces_p.append(pb)
            now += bd
            gap, tg = _grid(rng.uniform(0.25, 0.6))
            nxt = c + rng.normal(0, 0.02, 3) * np.array([1, 1, 0.3])
            s = _profile(tg, 0.0, gap, 2.5, 2.5)[:, None]
            pieces_t.append(now + tg)
            pieces_p.append(here + s * (nxt - here))
            now += gap
            here = nxt
        t, p = np.concatenate(pieces_t), np.concatenate(pieces_p)
    elif label == "wipe-counter":
        dur, t = _grid(rng.uniform(3.0, 6.0) * person.tempo)
        c = _scatter("counter", rng)
        half = rng.uniform(0.08, 0.14)
        f = rng.uniform(0.9, 1.6) * person.freq
        rot = np.deg2rad(rng.uniform(-15, 15))
        amp = np.clip(t / 0.3, 0, 1) * np.clip((dur - t) / 0.3, 0, 1)
        s = half * amp * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
        sweep = rng.uniform(0.05, 0.09) * (1 - 2 * t / dur)
        p = np.empty((t.size, 3))
        p[:, 0] = c[0] + s * np.cos(rot)
        p[:, 1] = c[1] + s * np.sin(rot) + sweep
        p[:, 2] = PLACES["counter"][2] + 0.003 * np.sin(4 * np.pi * f * t)
    elif label == "open-jar":
        c = _scatter("jar", rng)
        rad = 0.03
        pieces_t, pieces_p, now = [], [], 0.0
        th0 = rng.uniform(-0.4, 0.4)
        for _ in range(int(rng.integers(4, 8))):
            turn = np.deg2rad(rng.uniform(40, 70))
            td, tt = _grid(rng.uniform(0.3, 0.5) * person.tempo)
            th = th0 - turn * _profile(tt, 0.0, td, 2.5, 2.5)
            pieces_t.append(now + tt)
            pieces_p.append(
                c + np.stack([rad * np.sin(th), -rad * np.cos(th), 0 * th], axis=1) + [0, rad, 0]
            )
            now += td
            rd, tr = _grid(rng.uniform(0.25, 0.4) * person.tempo)
            back = th0 - turn + turn * _profile(tr, 0.0, rd, 2.5, 2.5)
            lift = 0.01 * np.sin(np.pi * tr / rd)
            pieces_t.append(now + tr)
            pieces_p.append(
                c + np.stack([rad * np.sin(back), -rad * np.cos(back), lift], axis=1) + [0, rad, 0]
            )
            now += rd
        ld, tl = _grid(rng.uniform(0.35, 0.5))
        up = rng.uniform(0.06, 0.10) * _profile(tl, 0.0, ld, 2.2, 2.8)
        last = pieces_p[-1][-1]
        pieces_t.append(now + tl)
        pieces_p.append(last + np.outer(up, [0.0, 0.0, 1.0]))
        t, p = np.concatenate(pieces_t), np.concatenate(pieces_p)
    else:  # pragma: no cover - guarded by simulate_trial
        raise ValueError(label)
    return t, inverse_kinematics(p, person), {"hesitation": False, "corrected": False}


def _smooth_noise(x: np.ndarray, cutoff: float) -> np.ndarray:
    """``x`` (shape (T, k)) low-passed at ``cutoff`` Hz (2nd-order Butterworth, both ways)."""
    b, a = butter(2, cutoff / (SIM_RATE / 2))
    return filtfilt(b, a, x, axis=0, padlen=min(3 * max(len(a), len(b)), x.shape[0] - 1))


def _motor_noise(t: np.ndarray, q: np.ndarray, person: Person, rng) -> np.ndarray:
    slow = _smooth_noise(rng.normal(0.0, 1.0, q.shape), 4.0)
    slow /= max(float(slow.std()), 1e-12)
    qd = np.abs(np.gradient(_smooth_noise(q, 8.0), t, axis=0))
    return q + person.noise_gain * slow * (0.002 + 0.006 * qd)


def _view_axis() -> np.ndarray:
    v = np.asarray(CAMERA_TARGET) - np.asarray(CAMERA)
    return v / np.linalg.norm(v)


def _track(t_true: np.ndarray, hand: np.ndarray, rng: np.random.Generator):
    """Frames of the depth tracker: times (first 0) and positions with NaN where not seen."""
    rate = FRAME_RATE * rng.uniform(0.97, 1.03)
    t0 = t_true[0] + 1.0 / 60.0 + rng.uniform(0, 1.0 / rate)
    n = int(np.floor((t_true[-1] - t0) * rate)) + 1
    tf = t0 + np.arange(n) / rate + rng.uniform(-0.006, 0.006, n)
    tf = tf[(tf <= t_true[-1]) & (tf >= t_true[0] + 1.0 / 60.0)]
    keep = rng.random(tf.size) >= 0.04
    keep[[0, -1]] = True
    tf = tf[keep]
    sub = tf[:, None] - np.linspace(0.0, 1.0 / 60.0, 5)[None, :]
    blur = np.stack([np.interp(sub, t_true, hand[:, i]).mean(axis=1) for i in range(3)], axis=1)
    vel = np.gradient(hand, t_true, axis=0)
    speed = np.linalg.norm(
        np.stack([np.interp(tf, t_true, vel[:, i]) for i in range(3)], 1), axis=1
    )
    view = _view_axis()
    side = np.cross(view, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    upc = np.cross(side, view)
    basis = np.stack([side, upc, 2.5 * view])  # rows: camera axes, depth noisier
    ar = np.empty((tf.size, 3))
    ar[0] = rng.normal(0.0, 0.003, 3)
    for k in range(1, tf.size):
        ar[k] = 0.6 * ar[k - 1] + np.sqrt(1 - 0.36) * rng.normal(0.0, 0.003, 3)
    cam = ar + rng.normal(0.0, 1.0, (tf.size, 3)) * (0.012 * speed)[:, None]
    obs = blur + cam @ basis
    # outliers: the other hand, or a flying depth pixel
    out = rng.random(tf.size) < 0.015
    for k in np.flatnonzero(out).tolist():
        if rng.random() < 0.5:
            obs[k] = np.array([-0.05, -0.02, 0.08]) + rng.normal(0.0, 0.03, 3)
        else:
            obs[k] = blur[k] + rng.choice([-1.0, 1.0]) * rng.uniform(0.08, 0.25) * view
    # occlusion bursts
    hidden = np.zeros(tf.size, dtype=bool)
    k = 0
    while k < tf.size:
        behind = blur[k, 2] > 0.40 or blur[k, 1] > 0.30
        if rng.random() < (0.062 if behind else 0.012):
            m = int(rng.geometric(1.0 / 3.0))
            hidden[k : k + m] = True
            k += m
        else:
            k += 1
    hidden[:2] = hidden[-2:] = False
    obs[hidden] = np.nan
    return tf - tf[0], obs, tf[0]


def simulate_trial(label: str, person: Person, rng: np.random.Generator) -> Trial:
    """Simulate one recording of one action by one person, true path and tracker frames.

    Parameters
    ----------
    label : str
        One of :data:`LABELS`.
    person : Person
        The cook (:func:`draw_person`).
    rng : numpy.random.Generator
        Source of randomness.

    Returns
    -------
    Trial
        ``t`` starts at 0; ``t_true`` is on the same clock (negative before the first frame).

    Raises
    ------
    ValueError
        If ``label`` is not one of :data:`LABELS`.
    """
    if label not in LABELS:
        raise ValueError(f"unknown label {label!r}; known: {', '.join(LABELS)}")
    if label in _IN_PLACE:
        t, q, info = _in_place(label, person, rng)
    else:
        t, q, info = _reach_or_carry(label, person, rng)
    hand = forward_kinematics(_motor_noise(t, q, person, rng), person)
    info["midway"] = 0.0
    if label not in _IN_PLACE and rng.random() < MIDWAY_P:
        frac = rng.uniform(*MIDWAY_FRACTION)
        keep = t >= frac * t[-1]
        t, hand = t[keep], hand[keep]
        info["midway"] = float(frac)
    tf, obs, first = _track(t, hand, rng)
    return Trial(label=label, t_true=t - first, hand=hand, t=tf, obs=obs, info=info)


def write_recordings(path, n_per_label: int = 20, seed: int = 0) -> pathlib.Path:
    """Write one CSV in the DEMOS.csv layout: header ``trial,label,t,x,y,z``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (its folder is created).
    n_per_label : int, default 20
        Recordings of every label.
    seed : int, default 0
        One seed is one person (:func:`draw_person`) and their recordings, in a shuffled
        order; the same seed gives the same file.

    Returns
    -------
    pathlib.Path
        ``path``. Rows of a trial are contiguous and in time order; ``t`` is seconds from the
        trial's first frame; ``x, y, z`` are metres with 4 decimals, all three empty where the
        hand was not seen.

    Raises
    ------
    ValueError
        If ``n_per_label`` < 1.
    """
    if int(n_per_label) < 1:
        raise ValueError(f"n_per_label must be >= 1, got {n_per_label!r}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x6B17]))
    person = draw_person(rng)
    order = rng.permutation(np.repeat(np.arange(len(LABELS)), int(n_per_label)))
    lines = ["trial,label,t,x,y,z"]
    for trial, li in enumerate(order, start=1):
        rec = simulate_trial(LABELS[li], person, rng)
        for tk, pk in zip(rec.t, rec.obs, strict=True):
            cells = ",," if np.isnan(pk).any() else ",".join(f"{v:.4f}" for v in pk)
            lines.append(f"{trial},{rec.label},{tk:.4f},{cells}")
    out = pathlib.Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out


__all__ = [
    "DESCRIPTION",
    "DIM",
    "LABELS",
    "NAME",
    "PLACES",
    "Person",
    "Trial",
    "draw_person",
    "forward_kinematics",
    "inverse_kinematics",
    "simulate_trial",
    "write_recordings",
]
