"""Bruno: a second verbs partner, written apart from the verb learner and from Ines (issue 12, item 4).

Bruno is left-handed and sits turned on his chair, so his hand comes out on arcs that bulge to
his left and his first guess of a direction is often turned the way he sits. His movements are
sums of overlapping strokes, each with a lognormal speed profile (the sigma-lognormal model of
handwriting and reaching, Plamondon 1995), travelled along a bent (quadratic Bezier) path:

.. math::

    p(t) = p_0 + \\sum_i B_i\\big(\\Phi((\\ln(t - t_{0,i}) - \\mu_i) / \\sigma_i)\\big),
    \\qquad B_i(s) = 2 s (1 - s) c_i + s^2 d_i,

where :math:`\\Phi` is the standard normal distribution function, :math:`d_i` the stroke's
displacement and :math:`c_i` its control point, :math:`d_i / 2` pushed sideways by a bulge. A
stroke's speed peaks at :math:`t - t_{0,i} = e^{\\mu_i - \\sigma_i^2}` with the value
:math:`|d_i| e^{\\sigma_i^2 / 2 - \\mu_i} / (\\sigma_i \\sqrt{2 \\pi})` (for a straight stroke), so
:math:`\\mu_i` is chosen from the peak speed wanted. A wrong start, an overshoot or a hesitation
is one more stroke whose displacement corrects the earlier ones; physiological tremor (8-12 Hz,
up to a millimetre an axis) rides on every frame, and where the hand ends is scattered by 1-2 cm.

The module imports only numpy and the standard library.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

NAME = "bruno"

DESCRIPTION = (
    "Bruno is a left-handed partner who sits turned about 25 degrees on his chair, so his hand "
    "travels on arcs that bulge to his left and his first move is now and then aimed the way he "
    "sits and then corrected in flight. He is quick and a little careless: he sometimes "
    "overshoots an object and comes back to it, hesitates half-way, points either with the whole "
    "arm from near his rest position or from close to the object, takes by sliding the object "
    "across the table toward himself (slower, since it drags), pushes with a short fast flick, "
    "halts in mid-air when he shows 'stop' and comes home along a curve. He talks casually, with "
    "fillers ('okay', 'um', 'right'), 'watch me', 'let me', 'now I', the odd 'if you don't "
    "mind', and names an object by its size, colour and shape, now and then with the size "
    "said after ('the red cup, the small one')."
)

#: For each verb, the content words Bruno says for it (whole words or phrases).
VERB_WORDS: dict[str, tuple[str, ...]] = {
    "reach": ("reach", "touch"),
    "take": ("take", "grab", "drag"),
    "push": ("push", "shove", "flick"),
    "point": ("point", "aim"),
    "stop": ("stop", "halt", "freeze"),
    "come": ("come back", "return"),
}

#: Seconds between frames (25 fps).
DT = 0.04
#: Fewest and most frames a demonstration has.
MIN_FRAMES, MAX_FRAMES = 10, 150
#: Bruno's chair is turned this far (radians, counter-clockwise in the partner frame).
SEAT_ANGLE = math.radians(25.0)
#: No frame-to-frame hand speed above this (m/s); strokes are slowed down until it holds.
SPEED_CAP = 1.6
#: The closest a pointed-at object may lie to the rest position, and the farthest any object (m).
MIN_POINT_DISTANCE, MAX_DISTANCE = 0.10, 1.2
#: Seconds from the first stroke's command by which a demonstration's motion is done (the rest
#: of the 150 frames: a few still frames before and a hold after).
_MOTION_BUDGET = (MAX_FRAMES - 10) * DT
#: Where a point ends: at least this far short of the object (m, before tremor).
POINT_SHORT = 0.09

_VERBS = tuple(VERB_WORDS)
_OBJECT_VERBS = ("reach", "take", "push", "point")
_SIZES = ("small", "large")
_ERF = np.vectorize(math.erf, otypes=[float])


@dataclass(frozen=True)
class _Stroke:
    """One lognormal stroke: displacement ``disp`` (2,) m, command time ``t0`` s, ``mu``, ``sigma``,
    and ``bulge``, the control point's sideways offset as a fraction of the stroke's length
    (positive: to the left of the direction of travel)."""

    disp: np.ndarray
    t0: float
    mu: float
    sigma: float
    bulge: float

    def end_time(self, z: float = 3.0) -> float:
        """When the stroke is done: the distribution function at ``z`` sigma (3: 99.87 %)."""
        return self.t0 + math.exp(self.mu + z * self.sigma)

    def slowed(self, factor: float) -> _Stroke:
        """The same stroke with time stretched by ``factor`` (> 1 slows it)."""
        return _Stroke(
            self.disp, self.t0 * factor, self.mu + math.log(factor), self.sigma, self.bulge
        )

    def at(self, t: np.ndarray) -> np.ndarray:
        """Displacement so far at times ``t`` (T,); returns (T, 2)."""
        lag = np.maximum(t - self.t0, 1e-9)
        s = 0.5 * (1.0 + _ERF((np.log(lag) - self.mu) / (self.sigma * math.sqrt(2.0))))
        s = np.where(t > self.t0, s, 0.0)[:, None]
        left = np.array([-self.disp[1], self.disp[0]])
        control = 0.5 * self.disp + self.bulge * left
        return 2.0 * s * (1.0 - s) * control + s**2 * self.disp


def _stroke(disp, t0: float, peak_speed: float, sigma: float, bulge: float) -> _Stroke:
    """A stroke of displacement ``disp`` whose (straight-line) speed peaks at ``peak_speed``."""
    disp = np.asarray(disp, dtype=float)
    length = max(float(np.hypot(*disp)), 1e-6)
    mu = math.log(length / (peak_speed * sigma * math.sqrt(2.0 * math.pi))) + 0.5 * sigma**2
    return _Stroke(disp, float(t0), mu, float(sigma), float(bulge))


def _rot(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _scatter(rng: np.random.Generator, sd: float = 0.008, cap: float = 0.02) -> np.ndarray:
    """An end-point error: Gaussian with ``sd`` per axis, its length capped at ``cap`` (m)."""
    e = rng.normal(0.0, sd, 2)
    n = float(np.hypot(*e))
    return e * (cap / n) if n > cap else e


def _speed(rng: np.random.Generator, distance: float, vigour: float) -> float:
    """Peak speed (m/s) for a stroke of ``distance``: longer strokes are faster (Fitts-like)."""
    return float(np.clip(vigour * (0.35 + 1.9 * distance) * rng.uniform(0.85, 1.15), 0.15, 1.35))


def _sigma(rng: np.random.Generator) -> float:
    return float(rng.uniform(0.2, 0.36))


def _outward_bulge(rng: np.random.Generator) -> float:
    """A left-hander's outward arc: mostly to the left of travel, now and then straight or right."""
    return float(rng.choice([1.0, 1.0, 1.0, 1.0, -1.0]) * rng.uniform(0.04, 0.22))


# ---------------------------------------------------------------------------------------------
# The verbs: each returns (strokes, where the hand starts, seconds to hold after the motion).
# ---------------------------------------------------------------------------------------------


def _approach(rng, vigour, disp, t0, overshoot=True):
    """Strokes carrying the hand by ``disp`` from ``t0``: curved, with now and then a wrong start
    turned the way Bruno sits, an overshoot (unless ``overshoot`` is False), or a hesitation.
    Returns (strokes, command time of the last stroke)."""
    disp = np.asarray(disp, dtype=float)
    d = float(np.hypot(*disp))
    style = str(
        rng.choice(["plain", "wrong start", "overshoot", "hesitate"], p=[0.4, 0.2, 0.2, 0.2])
    )
    if style == "overshoot" and not overshoot:
        style = "hesitate"
    if style == "plain" or d < 0.05:
        s = _stroke(disp, t0, _speed(rng, d, vigour), _sigma(rng), _outward_bulge(rng))
        return [s], t0
    if style == "wrong start":
        wrong = _rot(disp, SEAT_ANGLE * rng.uniform(0.9, 1.8)) * rng.uniform(0.7, 1.0)
        first = _stroke(wrong, t0, _speed(rng, d, vigour), _sigma(rng), _outward_bulge(rng))
        t1 = t0 + math.exp(first.mu) * rng.uniform(0.45, 0.8)
        fix = disp - wrong
        second = _stroke(fix, t1, _speed(rng, float(np.hypot(*fix)), vigour), _sigma(rng), 0.0)
        return [first, second], t1
    if style == "overshoot":
        past = disp * (1.0 + rng.uniform(0.05, 0.12)) + _rot(disp, math.pi / 2) * rng.uniform(
            -0.05, 0.05
        )
        first = _stroke(past, t0, _speed(rng, d, vigour) * 1.1, _sigma(rng), _outward_bulge(rng))
        t1 = t0 + math.exp(first.mu) * rng.uniform(0.9, 1.4)
        fix = disp - past
        second = _stroke(fix, t1, _speed(rng, float(np.hypot(*fix)), vigour), _sigma(rng), 0.0)
        return [first, second], t1
    # hesitate: part of the way, a pause, then the rest
    frac = rng.uniform(0.45, 0.75)
    first = _stroke(
        disp * frac, t0, _speed(rng, d * frac, vigour), _sigma(rng), _outward_bulge(rng)
    )
    t1 = first.end_time(2.0) + rng.uniform(0.05, 0.4)  # 98 % there, a pause, then on
    rest = disp * (1.0 - frac)
    second = _stroke(
        rest, t1, _speed(rng, d * (1 - frac), vigour), _sigma(rng), rng.uniform(-0.1, 0.1)
    )
    return [first, second], t1


def _reach(rng, vigour, start, obj, forward):
    goal = obj + _scatter(rng)
    strokes, _ = _approach(rng, vigour, goal - start, rng.uniform(-0.15, 0.1))
    return strokes, start, rng.uniform(0.5, 1.4)


def _point(rng, vigour, start, obj, forward):
    to_obj = obj - start
    d = float(np.hypot(*to_obj))
    u = to_obj / d
    if rng.random() < 0.5:  # the whole arm, from near the rest position
        short = max(POINT_SHORT, d * rng.uniform(0.45, 0.7))
    else:  # leaning in, close to the object
        short = min(d - 0.01, rng.uniform(POINT_SHORT, 0.13))
    short = max(short, POINT_SHORT)
    end = obj - u * short
    # the scatter is sideways only, so it never brings the end closer than ``short``
    end = end + _rot(u, math.pi / 2) * float(np.clip(rng.normal(0.0, 0.008), -0.02, 0.02))
    strokes, _ = _approach(rng, vigour, end - start, rng.uniform(-0.15, 0.1), overshoot=False)
    return strokes, start, rng.uniform(0.7, 1.6)


def _to_the_object(rng, vigour, start, obj, short, sd, cap):
    """The approach to a point ``short`` (m, drawn from its (low, high)) before ``obj`` on the line
    from ``start``, scattered by ``sd`` capped at ``cap``. Returns (unit direction from ``start``
    to ``obj`` (2,), the point aimed at (2,), the strokes)."""
    u = (obj - start) / float(np.hypot(*(obj - start)))
    aim = obj - u * rng.uniform(*short) + _scatter(rng, sd, cap)
    strokes, _ = _approach(rng, vigour, aim - start, rng.uniform(-0.15, 0.1))
    return u, aim, strokes


def _push(rng, vigour, start, obj, forward):
    _, contact, strokes = _to_the_object(rng, vigour, start, obj, (0.015, 0.03), 0.004, 0.008)
    arrive = strokes[-1]
    # the flick goes through the object's centre, give or take a few degrees
    through = (obj - contact) / float(np.hypot(*(obj - contact)))
    turn = float(np.clip(rng.normal(0.0, math.radians(5.0)), -0.15, 0.15))
    size, speed, sigma = rng.uniform(0.07, 0.14), rng.uniform(0.7, 1.25), rng.uniform(0.18, 0.3)
    flick = _stroke(_rot(through, turn) * size, 0.0, speed, sigma, 0.0)
    onset = math.exp(flick.mu - 2.0 * flick.sigma)  # it visibly starts this long after its command
    if rng.random() < 0.5:  # straight through: it sets off as the approach is 93-99 % done
        t_flick = arrive.end_time(rng.uniform(1.5, 2.5)) - onset
    else:  # touch, a beat, then the flick
        t_flick = arrive.end_time(2.5) - onset + rng.uniform(0.05, 0.3)
    strokes.append(_Stroke(flick.disp, t_flick, flick.mu, flick.sigma, 0.0))
    return strokes, start, rng.uniform(0.3, 0.9)


def _take(rng, vigour, start, obj, forward):
    u, arrive, strokes = _to_the_object(rng, vigour, start, obj, (0.0, 0.02), 0.005, 0.015)
    t_there = strokes[-1].end_time(2.0)  # 98 % of the way there
    # closing the hand: a small settle onto the object's centre
    grip = obj - arrive
    t_grip = t_there + rng.uniform(-0.1, 0.1)
    strokes.append(_stroke(grip, t_grip, rng.uniform(0.05, 0.12), rng.uniform(0.2, 0.3), 0.0))
    t_slide = strokes[-1].end_time(2.0) + rng.uniform(0.05, 0.4)
    # sliding it home, slower since it drags, on an arc that stays on his left
    home = start + u * rng.uniform(0.0, 0.02) + _scatter(rng, 0.008, 0.015)
    back = home - obj
    d = float(np.hypot(*back))
    slow = _speed(rng, d, vigour) * rng.uniform(0.55, 0.8)
    sigma = float(rng.uniform(0.2, 0.3))
    bulge = -float(rng.uniform(0.05, 0.25))
    deadline = min(s.t0 for s in strokes) + _MOTION_BUDGET
    pull = _stroke(back, t_slide, slow, sigma, bulge)
    if rng.random() < 0.3:  # a pull, then a short tug to finish
        frac = rng.uniform(0.75, 0.9)
        pull = _stroke(back * frac, t_slide, slow, sigma, bulge)
        t_tug = t_slide + math.exp(pull.mu) * rng.uniform(1.3, 1.8)
        tug = _stroke(back * (1 - frac), t_tug, slow * 0.6, _sigma(rng), 0.0)
        if tug.end_time() <= deadline:
            return strokes + [pull, tug], start, rng.uniform(0.2, 0.6)
        pull = _stroke(back, t_slide, slow, sigma, bulge)  # no time for the tug: one pull
    if pull.end_time() > deadline:  # a far object: he drags it home quicker to be done in time
        mu = math.log(max(deadline - t_slide, 1.0)) - 3.0 * sigma
        pull = _Stroke(pull.disp, pull.t0, mu, sigma, bulge)
    strokes.append(pull)
    return strokes, start, rng.uniform(0.2, 0.6)


def _stop(rng, vigour, start, objects, forward):
    if rng.random() < 0.5:  # from the rest position, setting off toward somewhere
        begin = start
    else:  # the hand already out over the table
        begin = start + _rot(forward, rng.uniform(-0.8, 0.8)) * rng.uniform(0.15, 0.35)
    if objects and rng.random() < 0.6:
        aim = np.asarray(objects[rng.integers(len(objects))]["position"], dtype=float)
    else:
        aim = begin + _rot(forward, rng.uniform(-1.2, 1.2)) * rng.uniform(0.2, 0.4)
    way = aim - begin
    if float(np.hypot(*way)) < 0.1:
        way = _rot(forward, rng.uniform(-1.0, 1.0)) * 0.25
    # he halts after part of the way: a quick stroke with a narrow (abrupt) speed profile
    part = way * rng.uniform(0.25, 0.6)
    d = float(np.hypot(*part))
    strokes = [
        _stroke(
            part,
            rng.uniform(-0.1, 0.2),
            _speed(rng, d, vigour) * 1.2,
            rng.uniform(0.18, 0.26),
            _outward_bulge(rng),
        )
    ]
    if rng.random() < 0.4:  # a small recoil as the hand brakes
        recoil = -part / d * rng.uniform(0.004, 0.012)
        strokes.append(_stroke(recoil, strokes[0].end_time() - 0.2, 0.05, 0.25, 0.0))
    return strokes, begin, rng.uniform(1.2, 2.2)


def _come(rng, vigour, start, objects, target, forward):
    if target is not None and rng.random() < 0.7:  # the hand is at the object it was busy with
        begin = np.asarray(objects[target]["position"], dtype=float) + _scatter(rng, 0.01, 0.02)
    else:
        begin = start + _rot(forward, rng.uniform(-0.9, 0.9)) * rng.uniform(0.2, 0.45)
    home = start + _scatter(rng, 0.006, 0.015)
    back = home - begin
    d = float(np.hypot(*back))
    t0 = rng.uniform(0.1, 0.5)  # a moment out there before he sets off
    bulge = -rng.uniform(0.1, 0.3)  # coming back on a curve that stays on his left
    if rng.random() < 0.35:  # most of the way, then homing in
        frac = rng.uniform(0.8, 0.92)
        main = _stroke(back * frac, t0, _speed(rng, d, vigour), _sigma(rng), bulge)
        t1 = t0 + math.exp(main.mu) * rng.uniform(1.1, 1.5)
        rest = back * (1 - frac)
        homing = _stroke(rest, t1, _speed(rng, d * (1 - frac), vigour), _sigma(rng), 0.0)
        strokes = [main, homing]
    else:
        strokes = [_stroke(back, t0, _speed(rng, d, vigour), _sigma(rng), bulge)]
    return strokes, begin, rng.uniform(0.3, 0.9)


# ---------------------------------------------------------------------------------------------
# From strokes to frames
# ---------------------------------------------------------------------------------------------


def _tremor(rng: np.random.Generator, n: int) -> np.ndarray:
    """Physiological tremor (n, 2): two 8-12 Hz components per axis, 0.2-0.5 mm each."""
    t = np.arange(n) * DT
    out = np.zeros((n, 2))
    for axis in range(2):
        for _ in range(2):
            f, a, phase = (
                rng.uniform(8.0, 12.0),
                rng.uniform(0.0002, 0.0005),
                rng.uniform(0, 2 * math.pi),
            )
            out[:, axis] += a * np.sin(2 * math.pi * f * t + phase)
    return out


class _TooLong(RuntimeError):
    """The strokes do not fit in 150 frames under the speed cap (the caller tries again, brisker)."""


def _frames(
    strokes: list[_Stroke], begin: np.ndarray, hold: float, rng: np.random.Generator
) -> np.ndarray:
    """Render the strokes from ``begin`` at 25 fps, holding ``hold`` s after the last one ends;
    slowed down where a frame-to-frame speed would pass :data:`SPEED_CAP`."""
    lead = min(s.t0 for s in strokes)
    strokes = [_Stroke(s.disp, s.t0 - lead, s.mu, s.sigma, s.bulge) for s in strokes]
    pre = rng.integers(0, 4) * DT  # a few still frames before he moves
    strokes = [_Stroke(s.disp, s.t0 + pre, s.mu, s.sigma, s.bulge) for s in strokes]
    tremor_seed = rng.integers(2**63)
    for _ in range(20):
        motion_end = max(s.end_time() for s in strokes)
        n_motion = int(math.ceil(motion_end / DT)) + 1
        n = min(MAX_FRAMES, max(MIN_FRAMES, n_motion + int(round(hold / DT))))
        t = np.arange(n) * DT
        path = begin + sum((s.at(t) for s in strokes), np.zeros((n, 2)))
        path = path + _tremor(np.random.default_rng(tremor_seed), n)
        vmax = float(np.max(np.hypot(*np.diff(path, axis=0).T)) / DT)
        if vmax <= SPEED_CAP and n_motion <= MAX_FRAMES - 3:
            return path
        if vmax > SPEED_CAP:
            strokes = [s.slowed(vmax / SPEED_CAP * 1.02) for s in strokes]
        else:  # too long: squeeze time (the speed is checked again)
            strokes = [s.slowed((MAX_FRAMES - 4) * DT / motion_end) for s in strokes]
    raise _TooLong("bruno: could not fit the motion in 150 frames under the speed cap")


# ---------------------------------------------------------------------------------------------
# What he says
# ---------------------------------------------------------------------------------------------

_OPENERS = ("", "", "okay, ", "so, ", "right, ", "um, ", "alright, ", "look, ", "hey, ")
_CLOSERS = ("", "", "", ", see?", ", like that", ", okay?", ". there.", ", got it?")
_FRAMES_OBJ = (
    "watch me {v} {o}",
    "now I {v} {o}",
    "let me {v} {o}",
    "I {v} {o}",
    "I'm gonna {v} {o}",
    "if you don't mind, I'll {v} {o}",
    "{v} {o}, like this",
    "this is how I {v} {o}",
)
_VERB_PHRASES = {
    "reach": ("reach for", "reach", "touch"),
    "take": ("take", "grab", "drag"),
    "push": ("push", "shove", "flick"),
    "point": ("point at", "point to", "aim at"),
}
_STOP_LINES = (
    "{x}watch me stop{c}",
    "{x}and... stop{c}",
    "{x}now I halt, right here{c}",
    "{x}freeze! like this{c}",
    "{x}let me stop here{c}",
    "{x}I just stop{c}",
    "{x}halt{c}",
)
_COME_LINES = (
    "{x}now I come back{c}",
    "{x}watch me come back{c}",
    "{x}let me return to my spot{c}",
    "{x}and I return{c}",
    "{x}come back, like this{c}",
    "{x}I return home now{c}",
)


def _describe(objects: list[dict], target: int, rng: np.random.Generator) -> str:
    """The target by its size, colour and shape, in one of a few orders."""
    o = objects[target]
    det = "that" if rng.random() < 0.2 else "the"
    form = rng.random()
    if form < 0.2:
        return f"{det} {o['colour']} {o['shape']}, the {o['size']} one"
    if form < 0.3:
        return f"{det} {o['shape']}, the {o['size']} {o['colour']} one"
    return f"{det} {o['size']} {o['colour']} {o['shape']}"


def _say(verb: str, objects: list[dict], target: int | None, rng: np.random.Generator) -> str:
    opener = str(rng.choice(_OPENERS))
    closer = str(rng.choice(_CLOSERS))
    if verb == "stop":
        return str(rng.choice(_STOP_LINES)).format(x=opener, c=closer)
    if verb == "come":
        return str(rng.choice(_COME_LINES)).format(x=opener, c=closer)
    assert target is not None  # _check gave every object verb its target
    phrase = str(rng.choice(_VERB_PHRASES[verb]))
    line = str(rng.choice(_FRAMES_OBJ)).format(v=phrase, o=_describe(objects, target, rng))
    return opener + line + closer


def says(utterance: str, verb: str) -> bool:
    """Whether ``utterance`` contains one of ``VERB_WORDS[verb]`` as whole words.

    Parameters
    ----------
    utterance : str
    verb : str
        One of the six verbs.

    Returns
    -------
    bool
    """
    if verb not in VERB_WORDS:
        raise ValueError(f"bruno: unknown verb {verb!r}; known: {', '.join(_VERBS)}")
    text = utterance.lower()
    return any(re.search(rf"\b{re.escape(w)}\b", text) for w in VERB_WORDS[verb])


# ---------------------------------------------------------------------------------------------
# The interface
# ---------------------------------------------------------------------------------------------


def _check(verb, start, objects, target, rng):
    if verb not in VERB_WORDS:
        raise ValueError(
            f"bruno.demonstrate: verb: unknown verb {verb!r}; known: {', '.join(_VERBS)}"
        )
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"bruno.demonstrate: rng: expected a numpy.random.Generator, got {type(rng).__name__}"
        )
    start = np.asarray(start, dtype=float)
    if start.shape != (2,) or not np.all(np.isfinite(start)):
        raise ValueError(
            f"bruno.demonstrate: start: expected a finite (2,) position, got {start!r}"
        )
    if not isinstance(objects, (list, tuple)):
        raise ValueError(
            f"bruno.demonstrate: objects: expected a list of dicts, got {type(objects).__name__}"
        )
    for i, o in enumerate(objects):
        if not isinstance(o, dict):
            raise ValueError(
                f"bruno.demonstrate: objects[{i}]: expected a dict, got {type(o).__name__}"
            )
        for field in ("position", "colour", "shape", "size"):
            if field not in o:
                raise ValueError(f"bruno.demonstrate: objects[{i}]: missing field {field!r}")
        p = np.asarray(o["position"], dtype=float)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"bruno.demonstrate: objects[{i}]['position'] expected finite [x, y], got {o['position']!r}"
            )
        for field in ("colour", "shape"):
            if not isinstance(o[field], str) or not o[field]:
                raise ValueError(
                    f"bruno.demonstrate: objects[{i}][{field!r}]: expected a word, got {o[field]!r}"
                )
        if o["size"] not in _SIZES:
            raise ValueError(
                f"bruno.demonstrate: objects[{i}]['size']: expected 'small' or 'large', got {o['size']!r}"
            )
    needs_object = verb in _OBJECT_VERBS
    if target is None and not needs_object:
        return start, None
    if isinstance(target, (bool, np.bool_)) or not isinstance(target, (int, np.integer)):
        raise ValueError(
            f"bruno.demonstrate: target: expected an integer object index, got {target!r}"
        )
    target = int(target)
    if not objects and not needs_object:
        return start, None  # "stop" / "come" need no object: an index into no objects is ignored
    if not 0 <= target < len(objects):
        raise ValueError(
            f"bruno.demonstrate: target: {target} is not an index into the {len(objects)} objects"
        )
    if needs_object:
        d = float(np.hypot(*(np.asarray(objects[target]["position"], dtype=float) - start)))
        least = MIN_POINT_DISTANCE if verb == "point" else 0.03
        if not least <= d <= MAX_DISTANCE:
            raise ValueError(
                f"bruno.demonstrate: objects[{target}] lies {d:.3f} m from start; "
                f"{verb!r} needs {least:.2f}-{MAX_DISTANCE:.2f} m"
            )
    return start, target


def demonstrate(
    verb: str, start, objects: list[dict], target: int | None, rng: np.random.Generator
) -> tuple[np.ndarray, str]:
    """Bruno shows ``verb`` with his hand and says what he does.

    Parameters
    ----------
    verb : str
        One of "reach", "take", "push", "point", "stop", "come".
    start : array_like, shape (2,)
        Bruno's hand rest position on the table plane (m, partner frame).
    objects : list of dict
        Each ``{"position": [x, y], "colour": str, "shape": str, "size": "small" | "large"}``, the
        position in the frame of ``start``; for "point" the target must lie 0.10-1.2 m from
        ``start``, for the other object verbs 0.03-1.2 m (leaning over).
    target : int or None
        Index into ``objects`` of the object the action is about; "stop" and "come" do not need
        one (None, or ignored when ``objects`` is empty).
    rng : numpy.random.Generator
        All of the demonstration's randomness.

    Returns
    -------
    path : ndarray, shape (T, 2)
        The hand every 0.04 s, 10 <= T <= 150, frame-to-frame speed at most 1.6 m/s. "reach" ends
        within about 2 cm of the object, "point" at least 9 cm short of it (before a tremor under
        2 mm), "push" about 4-13 cm beyond its centre away from ``start``, "take" and "come" within about
        3.5 cm and 1.5 cm of ``start``; "stop" halts part of the way and holds still 1.2-2.2 s.
    utterance : str
        What he says, with one of ``VERB_WORDS[verb]`` and, for the object verbs, the target's
        size, colour and shape words.

    Raises
    ------
    ValueError
        An unknown verb, a malformed ``start`` or object (naming the index and field), a target
        that is not an index into ``objects``, or a target too close or too far.
    TypeError
        ``rng`` is not a numpy Generator.
    RuntimeError
        The motion did not fit in 150 frames under the speed cap even after eight ever brisker
        tries (not seen for objects up to 1.2 m away).
    """
    start, target = _check(verb, start, objects, target, rng)
    vigour = float(rng.lognormal(0.0, 0.2))  # quicker or slower today
    positions = [np.asarray(o["position"], dtype=float) for o in objects]
    if positions:
        centre = np.mean(positions, axis=0) - start
        n = float(np.hypot(*centre))
        forward = centre / n if n > 1e-6 else _rot(np.array([1.0, 0.0]), SEAT_ANGLE)
    else:
        forward = _rot(np.array([1.0, 0.0]), rng.uniform(-math.pi, math.pi))
    for _ in range(8):  # a far object and a dawdling plan may not fit in 150 frames: brisker then
        if verb in _OBJECT_VERBS:
            build = {"reach": _reach, "take": _take, "push": _push, "point": _point}[verb]
            strokes, begin, hold = build(rng, vigour, start, positions[target], forward)
        elif verb == "stop":
            strokes, begin, hold = _stop(rng, vigour, start, objects, forward)
        else:
            strokes, begin, hold = _come(rng, vigour, start, objects, target, forward)
        try:
            path = _frames(strokes, np.asarray(begin, dtype=float), float(hold), rng)
        except _TooLong:
            vigour *= 1.25
            continue
        return path, _say(verb, objects, target, rng)
    raise _TooLong(f"bruno.demonstrate: {verb!r} does not fit in {MAX_FRAMES} frames here")
