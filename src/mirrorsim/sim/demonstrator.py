"""A human-like demonstrator on the table top: minimum-jerk reaches with via points.

The demonstrator must not be the observer's own internal models, or recognition would
be trivially exact. The observer (``mirrorsim.understand``) re-enacts potential fields,
``u = gain (goal - x) + noise``; the demonstrator moves like a person instead:

* **Minimum-jerk reaches** (Flash and Hogan 1985): the path from rest to rest that
  minimises the integrated squared jerk, passing through a via point beside the
  imaginary obstacle for the side approaches. It is computed on a fine grid as an
  equality-constrained least-squares problem (squared third differences subject to the
  start, the via point and the end), whose straight-line solution is the closed-form
  quintic ``x0 + (x1 - x0)(10 s^3 - 15 s^4 + 6 s^5)`` (an oracle test checks it).
  Velocity profiles are therefore bell-shaped, not the exponential decay of a potential
  field.
* **Trial-to-trial variability**: movement duration, via point (sideways and in depth),
  time of passing the via point and the endpoint scatter from trial to trial.
* **Sensor noise**: isotropic Gaussian noise on the observed positions (a low-cost motion
  capture device, thesis 3.4).
* **Switching** (thesis 3.5.1): a change of target mid-way is the superposition of the
  first reach and a second minimum-jerk displacement started at the switch (Flash and
  Henis 1991, the double-step model).
* **Sequences** (thesis 3.5.2): reach, stop (hold with physiological tremor), then retreat
  to the start (``down``).

Every :class:`Recording` carries the ground-truth label of each frame, written as the
observer's labels: ``"<target id>/<action>"`` for approaches, ``"stop"`` and ``"down"``.
Writers produce OBS.csv (``t,x,y``) and the demonstrations CSV (``trial,label,t,x,y``) read
by ``mirrorsim recognize`` and ``mirrorsim repertoire learn``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mirrorsim.io import atomic_write_text
from mirrorsim.sim.tabletop import (
    APPROACHES,
    DT,
    SCENARIO_STEPS,
    Scene,
    complex_scene,
    make_from_registry,
    simple_scene,
    thesis_scene,
    via_point,
)

__all__ = [
    "DemonstratorParams",
    "Recording",
    "minimum_jerk",
    "minimum_jerk_quintic",
    "reach",
    "switching",
    "sequence",
    "context_demo",
    "SCENARIOS",
    "make_recording",
    "demonstrations",
    "observations_csv",
    "demos_csv",
    "write_observations",
    "write_demos",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DemonstratorParams:
    """How a person reaches, with its trial-to-trial variability.

    Attributes
    ----------
    duration : float
        Mean movement time of a reach, s (the recordings of 3.4.1 last about 1.5 s).
    duration_cv : float
        Coefficient of variation of the movement time.
    via_time : tuple of float
        Range of the fraction of the movement at which the via point is passed.
    via_jitter : float
        Standard deviation of the via point's position, m.
    endpoint_scatter : float
        Standard deviation of the final position around the object, m.
    sensor_noise : float
        Standard deviation of the observation noise, m.
    tremor : float
        Standard deviation of the hand's jitter while holding still, m.
    dt : float
        Frame period, s.
    """

    duration: float = 1.5
    duration_cv: float = 0.1
    via_time: tuple[float, float] = (0.45, 0.6)
    via_jitter: float = 0.015
    endpoint_scatter: float = 0.008
    sensor_noise: float = 0.004
    tremor: float = 0.001
    dt: float = DT


@dataclass(frozen=True)
class Recording:
    """One demonstration as the observer sees it.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Frame times, s, from 0.
    z : ndarray, shape (T, d)
        Observed positions (with sensor noise), m.
    x : ndarray, shape (T, d)
        True hand positions, m.
    labels : tuple of str, length T
        Ground-truth label of each frame.
    scene : Scene
    kind : str
        The scenario that made it ('simple', 'complex', 'switching', ...).
    x_unswitched : ndarray, shape (T, d), or None
        For a switching recording, the path the hand would have taken without the switch
        (to tell when the kinematics first reveal it).
    """

    t: Array
    z: Array
    x: Array
    labels: tuple[str, ...]
    scene: Scene
    kind: str = ""
    x_unswitched: Array | None = None

    @property
    def label(self) -> str:
        """The label of the first frame (the only one except in switching and sequences)."""
        return self.labels[0]

    def segments(self) -> list[tuple[str, float, float]]:
        """Runs of equal labels as ``(label, start_t, end_t)``."""
        out: list[tuple[str, float, float]] = []
        start = 0
        for k in range(1, len(self.labels) + 1):
            if k == len(self.labels) or self.labels[k] != self.labels[start]:
                out.append((self.labels[start], float(self.t[start]), float(self.t[k - 1])))
                start = k
        return out


# ------------------------------------------------------------------ minimum-jerk paths


@lru_cache(maxsize=256)
def _jerk_factor(n: int, via_idx: tuple[int, ...]) -> tuple[Array, Array, Array, Array]:
    """Banded Cholesky factor of the free-variable normal equations of the jerk problem.

    The objective ``|D x|^2`` (``D`` the third-difference operator on ``n`` samples) with
    the samples ``fixed`` held has the normal equations ``A_ff x_f = -A_fx x_x`` with
    ``A = D^T D``, a symmetric matrix of bandwidth 3 (still 3 after removing fixed rows
    and columns). Solved in banded form: no dense solve, no threaded BLAS.
    """
    from scipy.linalg import cholesky_banded

    A = np.zeros((n, n))
    c = np.array([-1.0, 3.0, -3.0, 1.0])
    k = np.arange(n - 3)
    for i in range(4):
        for j in range(4):
            A[k + i, k + j] += c[i] * c[j]
    fixed = np.array(sorted({0, 1, 2, n - 3, n - 2, n - 1, *via_idx}))
    free = np.setdiff1d(np.arange(n), fixed)
    A_ff = A[np.ix_(free, free)]
    ab = np.zeros((4, len(free)))
    for off in range(4):
        ab[3 - off, off:] = np.diagonal(A_ff, off)
    return cholesky_banded(ab), A[np.ix_(free, fixed)], free, fixed


def minimum_jerk(
    points: Array, times: Sequence[float], t: Array, *, fine_dt: float = 0.01
) -> Array:
    """Rest-to-rest minimum-jerk path through ``points`` at ``times``, sampled at ``t``.

    Minimises the sum of squared third differences of the path on a grid of step
    ``fine_dt`` (a discretisation of the integrated squared jerk, Flash and Hogan 1985),
    subject to starting at ``points[0]`` and ending at ``points[-1]`` with zero velocity
    and acceleration, and passing each intermediate point at its time. Before
    ``times[0]`` the hand rests at the start, after ``times[-1]`` at the end.

    Parameters
    ----------
    points : ndarray, shape (m, d)
        Start, via points, end (m >= 2).
    times : sequence of float, length m
        Increasing times of the points, s.
    t : ndarray, shape (T,)
        Times to sample, s.
    fine_dt : float
        Grid step of the optimisation, s.

    Returns
    -------
    ndarray, shape (T, d)
    """
    points = np.asarray(points, dtype=float)
    times = np.asarray(times, dtype=float)
    t0, t1 = float(times[0]), float(times[-1])
    n = max(8, int(round((t1 - t0) / fine_dt)) + 1)
    grid = np.linspace(t0, t1, n)
    via_idx = tuple(
        int(np.clip(round((tv - t0) / (t1 - t0) * (n - 1)), 3, n - 4)) for tv in times[1:-1]
    )
    from scipy.linalg import cho_solve_banded

    chol, A_fx, free, fixed = _jerk_factor(n, via_idx)
    values = {
        0: points[0],
        1: points[0],
        2: points[0],
        n - 3: points[-1],
        n - 2: points[-1],
        n - 1: points[-1],
    }
    values.update({i: p for i, p in zip(via_idx, points[1:-1], strict=True)})
    x_fixed = np.stack([values[i] for i in fixed])
    path = np.empty((n, points.shape[1]))
    path[fixed] = x_fixed
    path[free] = cho_solve_banded((chol, False), -(A_fx @ x_fixed))
    return np.stack([np.interp(t, grid, path[:, j]) for j in range(points.shape[1])], axis=1)


def minimum_jerk_quintic(x0: Array, x1: Array, duration: float, t: Array) -> Array:
    """The closed-form straight minimum-jerk reach (Flash and Hogan 1985), shape (T, d)."""
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)[:, None]
    return np.asarray(x0) + (np.asarray(x1) - np.asarray(x0)) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _frames(duration: float, dt: float) -> Array:
    return np.arange(int(np.ceil(duration / dt)) + 1) * dt


def _plan(
    scene: Scene,
    start: Array,
    target_id: str,
    action: str,
    duration: float,
    t: Array,
    params: DemonstratorParams,
    rng: np.random.Generator,
) -> Array:
    """A varied minimum-jerk path from ``start`` to the target by ``action``, sampled at ``t``."""
    target = scene.target(target_id)
    end = np.asarray(target.position, dtype=float) + params.endpoint_scatter * rng.standard_normal(
        scene.dim
    )
    sub = Scene(start, scene.targets, scene.actions, geometry=scene.geometry)
    via = via_point(sub, target, action)
    if via is None:
        pts, times = np.stack([start, end]), [0.0, duration]
    else:
        via = via + params.via_jitter * rng.standard_normal(scene.dim)
        tv = rng.uniform(*params.via_time) * duration
        pts, times = np.stack([start, via, end]), [0.0, tv, duration]
    return minimum_jerk(pts, times, t)


def _observe(x: Array, params: DemonstratorParams, rng: np.random.Generator) -> Array:
    return x + params.sensor_noise * rng.standard_normal(x.shape)


def _duration(params: DemonstratorParams, rng: np.random.Generator, scale: float = 1.0) -> float:
    return float(
        scale
        * params.duration
        * np.clip(1.0 + params.duration_cv * rng.standard_normal(), 0.6, 1.4)
    )


def _split(label: str) -> tuple[str, str]:
    target_id, _, action = label.partition("/")
    if action not in APPROACHES:
        raise ValueError(f"expected a label '<target id>/<approach>', found {label!r}")
    return target_id, action


# ----------------------------------------------------------------------- recordings


def reach(
    scene: Scene,
    label: str,
    rng: np.random.Generator,
    params: DemonstratorParams = DemonstratorParams(),
    *,
    kind: str = "reach",
) -> Recording:
    """One reach for ``label`` = ``"<target id>/<approach>"``, recorded until it ends."""
    target_id, action = _split(label)
    duration = _duration(params, rng)
    t = _frames(duration, params.dt)
    x = _plan(scene, np.asarray(scene.start, float), target_id, action, duration, t, params, rng)
    return Recording(t, _observe(x, params, rng), x, (label,) * len(t), scene, kind)


def switching(
    scene: Scene,
    first: str,
    second: str,
    rng: np.random.Generator,
    params: DemonstratorParams = DemonstratorParams(),
    *,
    switch_fraction: tuple[float, float] = (0.3, 0.45),
    total: float = 2.0,
) -> Recording:
    """A reach for ``first`` that changes to ``second`` mid-way (thesis 3.5.1, about 2 s).

    The double-step model of Flash and Henis (1991): the first minimum-jerk reach runs on
    unchanged, and from the switch time a second minimum-jerk displacement, from the
    first reach's end to the new target (through its via point), is added to it. The
    labels change at the switch.
    """
    t1, a1 = _split(first)
    t2, a2 = _split(second)
    d1 = _duration(params, rng)
    ts = rng.uniform(*switch_fraction) * d1
    d2 = _duration(params, rng, scale=0.8)
    t = _frames(max(total, ts + d2), params.dt)
    start = np.asarray(scene.start, float)
    x1 = _plan(scene, start, t1, a1, d1, t, params, rng)
    end1 = x1[-1].copy()
    tau = np.clip(t - ts, 0.0, None)
    second_path = _plan(scene, end1, t2, a2, d2, tau, params, rng)
    x = x1 + (second_path - end1)
    labels = tuple(first if tk < ts else second for tk in t)
    return Recording(t, _observe(x, params, rng), x, labels, scene, "switching", x1)


def sequence(
    scene: Scene,
    label: str,
    rng: np.random.Generator,
    params: DemonstratorParams = DemonstratorParams(),
    *,
    hold: tuple[float, float] = (0.5, 0.8),
) -> Recording:
    """Reach for ``label``, stop (hold still with tremor), then retreat to the start (3.5.2)."""
    target_id, action = _split(label)
    d1 = _duration(params, rng, scale=0.8)
    dh = rng.uniform(*hold)
    d2 = _duration(params, rng, scale=0.7)
    dt = params.dt
    t_reach = _frames(d1, dt)
    x1 = _plan(scene, np.asarray(scene.start, float), target_id, action, d1, t_reach, params, rng)
    n_hold = int(round(dh / dt))
    drift = np.cumsum(params.tremor * rng.standard_normal((n_hold, scene.dim)), axis=0) * 0.3
    x_hold = x1[-1] + drift + params.tremor * rng.standard_normal((n_hold, scene.dim))
    t_back = _frames(d2, dt)[1:]
    home = np.asarray(scene.start, float) + params.endpoint_scatter * rng.standard_normal(scene.dim)
    x_back = minimum_jerk_quintic(x_hold[-1], home, d2, t_back)
    x = np.concatenate([x1, x_hold, x_back])
    t = np.arange(len(x)) * dt
    labels = (label,) * len(x1) + ("stop",) * n_hold + ("down",) * len(x_back)
    return Recording(t, _observe(x, params, rng), x, labels, scene, "sequence")


def context_demo(
    scene: Scene,
    label: str,
    rng: np.random.Generator,
    params: DemonstratorParams = DemonstratorParams(),
    *,
    steps: int = SCENARIO_STEPS,
    duration: float = 2.0,
) -> Recording:
    """A 250-step simulated demonstration (thesis 3.4.2) at the frame rate of ``params``.

    A deliberate reach of about ``duration`` seconds (2 s, 50 frames at 25 fps: the
    thesis's Fig. 3.5 resolves its ambiguity at about step 30), then the hand rests on
    the cup for the remaining steps.
    """
    target_id, action = _split(label)
    t = np.arange(steps) * params.dt
    d = _duration(params, rng, scale=duration / params.duration)
    x = _plan(scene, np.asarray(scene.start, float), target_id, action, d, t, params, rng)
    return Recording(t, _observe(x, params, rng), x, (label,) * steps, scene, "context")


# --------------------------------------------------------------------- the registry


def _random_label(scene: Scene, rng: np.random.Generator) -> str:
    target = scene.targets[int(rng.integers(len(scene.targets)))]
    return f"{target.id}/{APPROACHES[int(rng.integers(len(APPROACHES)))]}"


def _simple(rng: np.random.Generator) -> Recording:
    scene = simple_scene(rng)
    return reach(scene, _random_label(scene, rng), rng, kind="simple")


def _complex(rng: np.random.Generator) -> Recording:
    scene = complex_scene(rng)
    return reach(scene, _random_label(scene, rng), rng, kind="complex")


def _switching(rng: np.random.Generator) -> Recording:
    scene = simple_scene(rng) if rng.random() < 0.5 else complex_scene(rng)
    first = _random_label(scene, rng)
    others = [t.id for t in scene.targets if t.id != first.split("/")[0]]
    second = f"{others[int(rng.integers(len(others)))]}/{APPROACHES[int(rng.integers(3))]}"
    return switching(scene, first, second, rng)


def _sequence(rng: np.random.Generator) -> Recording:
    scene = simple_scene(rng)
    return sequence(scene, _random_label(scene, rng), rng)


def _context(rng: np.random.Generator) -> Recording:
    scene = thesis_scene()
    return context_demo(scene, _random_label(scene, rng), rng)


#: Seeded recording factories by name (contract-tested in ``tests/sim/test_demonstrator.py``).
SCENARIOS: dict[str, Callable[[np.random.Generator], Recording]] = {
    "simple": _simple,
    "complex": _complex,
    "switching": _switching,
    "sequence": _sequence,
    "context": _context,
}


def make_recording(name: str, rng: np.random.Generator) -> Recording:
    """A recording of scenario ``name`` of :data:`SCENARIOS` drawn with ``rng``."""
    return make_from_registry(SCENARIOS, "scenario", name, rng)


def demonstrations(
    scene: Scene,
    trials_per_label: int,
    rng: np.random.Generator,
    params: DemonstratorParams = DemonstratorParams(),
    *,
    with_retreat: bool = True,
) -> list[Recording]:
    """Labelled demonstrations of every approach of ``scene`` (for repertoire learning).

    With ``with_retreat`` each trial is a :func:`sequence` (reach, stop, down), so the
    demonstrations also hold examples of ``stop`` and ``down``.
    """
    recs = []
    for target in scene.targets:
        for action in APPROACHES:
            for _ in range(trials_per_label):
                label = f"{target.id}/{action}"
                recs.append(
                    sequence(scene, label, rng, params)
                    if with_retreat
                    else reach(scene, label, rng, params)
                )
    return recs


# -------------------------------------------------------------------------- writers


def _coord_names(d: int) -> list[str]:
    return ["x", "y", "z"][:d]


def observations_csv(rec: Recording) -> str:
    """OBS.csv text: header ``t,x,y`` (``z`` in 3-D), one row per frame."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", *_coord_names(rec.z.shape[1])])
    for tk, zk in zip(rec.t, rec.z, strict=True):
        w.writerow([f"{tk:.4f}", *(f"{v:.6f}" for v in zk)])
    return buf.getvalue()


def demos_csv(recs: Sequence[Recording]) -> str:
    """Demonstrations CSV text: header ``trial,label,t,x,y`` (``z`` in 3-D)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    d = recs[0].z.shape[1] if recs else 2
    w.writerow(["trial", "label", "t", *_coord_names(d)])
    for trial, rec in enumerate(recs):
        for tk, zk, lab in zip(rec.t, rec.z, rec.labels, strict=True):
            w.writerow([trial, lab, f"{tk:.4f}", *(f"{v:.6f}" for v in zk)])
    return buf.getvalue()


def write_observations(path: str | Path, rec: Recording) -> Path:
    """Write ``rec`` as OBS.csv atomically."""
    atomic_write_text(path, observations_csv(rec))
    return Path(path)


def write_demos(path: str | Path, recs: Sequence[Recording]) -> Path:
    """Write labelled demonstrations as DEMOS.csv atomically."""
    atomic_write_text(path, demos_csv(recs))
    return Path(path)
