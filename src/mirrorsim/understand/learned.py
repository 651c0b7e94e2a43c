"""Learning a repertoire of goal-directed models from labelled demonstrations.

The robot learns actions by watching partners (thesis 1.2): for each label of a set of
labelled demonstrations it fits the goal-directed model of Table 3.1, an inverse model
``u = psi(x) + N(0, sigma_i^2 I)`` coupled with the forward model
``x_t = x_{t-1} + dt u``, from the observed velocities. The fit has two stages:

1. **Least squares** (the model of issue #3): ``u = gain (goal - x) + noise``, i.e. the
   linear regression ``v_j = a_j - gain x_j`` over the frames of the homing phase (from
   each segment's peak speed on) and every coordinate, with ``goal = a / gain``. Its residual variance is the ML estimate of ``sigma_i^2``. A label
   whose fitted gain is (nearly) zero, or whose hand hardly moves, is a *stop* model.
2. **Potential-field refinement** (optional, on by default): the full potential field of
   the observer's repertoire (``docs/understanding.md``), a saturated attraction plus a
   Gaussian-bump repulsion from an obstacle,
   ``a(x) = gain (goal - x) + k exp(-|x - o|^2 / (2 rho^2)) (x - o) / rho``,
   ``psi(x) = a min(1, vmax / |a|)``, fitted by nonlinear least squares from stage 1
   (the goal is kept from stage 1; gain, vmax and the obstacle are refined). The
   obstacle term is kept only where it lowers the residual sum of squares by
   ``min_obstacle_gain`` (10 %) or more: side approaches learn the obstacle they went round,
   straight approaches stay plain attractors. Without it, approach-from-left, -straight and
   -right of one cup would learn one and the same model.

Velocities are estimated from positions smoothed by a Savitzky-Golay filter (quadratic,
7 frames) and differentiated with ``numpy.gradient`` (any frame rate). The observation
noise ``sigma_o`` is estimated from the raw second differences (for a smooth path,
``Var(z_{k+1} - 2 z_k + z_{k-1}) = 6 sigma_o^2``), the start distribution from the first
frames of the trials.

REPERTOIRE.json (version 1), written atomically::

    {"format": "mirrorsim-repertoire", "version": 1,
     "dim": 2, "dt": 0.04, "start": [x, y], "start_std": 0.01, "sigma_o": 0.004,
     "models": [{"label": "cup-A/approach-from-left", "target": "cup-A",
                 "action": "approach-from-left", "goal": [x, y], "gain": 2.1,
                 "max_speed": 0.6 | null, "sigma_i": 0.08, "sigma_f": 0.002,
                 "obstacle": {"position": [x, y], "gain": 0.3, "radius": 0.05} | null,
                 "n_trials": 5, "n_frames": 180, "rms_residual": 0.08, "r2": 0.9}, ...],
     "prior": {"cup-A/approach-from-left": 0.125, ...},
     "source": {"demos": "DEMOS.csv", "trials": 40}}

``max_speed: null`` means no saturation; ``target`` is null for labels without a ``/``
(``stop``, ``down`` or any user label). :func:`load_repertoire` reads it back as the
filter's :class:`~mirrorsim.understand.repertoire.Repertoire`, which is what
``mirrorsim recognize --repertoire REPERTOIRE.json`` uses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mirrorsim.io import InputError, atomic_write_json, read_csv_table, read_json

__all__ = [
    "FORMAT",
    "VERSION",
    "READ_VERSIONS",
    "MODEL_KINDS",
    "PHASE_KINDS",
    "ATTRACTOR_KINDS",
    "Demonstrations",
    "LearnConfig",
    "LearnedModel",
    "LearnedRepertoire",
    "read_demos",
    "demos_from_recordings",
    "potential_field",
    "fit_label",
    "learn_repertoire",
    "save_repertoire",
    "read_learned",
    "learned_from_dict",
    "to_repertoire",
    "load_repertoire",
]

Array = NDArray[np.float64]

FORMAT = "mirrorsim-repertoire"
VERSION = 2
#: Versions this mirrorsim reads: 1 (linear attractors / potential fields), 2 (model kinds).
READ_VERSIONS = (1, 2)
#: The model kinds of :func:`learn_repertoire`: the version-1 attractor, and the
#: phase-indexed kinds of :mod:`mirrorsim.understand.primitives`.
MODEL_KINDS = ("attractor", "primitive", "in-place")
#: The phase-indexed kinds (REPERTOIRE.json version 2), the default of the CLI and the API.
PHASE_KINDS = ("primitive", "in-place")
#: The version-1 learner's kinds (one linear attractor / potential field per label).
ATTRACTOR_KINDS = ("attractor",)


@dataclass(frozen=True)
class Demonstrations:
    """Labelled demonstrations, one row per frame.

    Attributes
    ----------
    trial : ndarray of int, shape (n,)
    label : ndarray of str, shape (n,)
    t : ndarray, shape (n,)
    z : ndarray, shape (n, d)
    lines : ndarray of int, shape (n,)
        File line of each row (for error messages); 0 when not from a file.
    path : str or None
    """

    trial: NDArray[np.int64]
    label: NDArray[np.str_]
    t: Array
    z: Array
    lines: NDArray[np.int64]
    path: str | None = None

    @property
    def dim(self) -> int:
        return int(self.z.shape[1])

    def segments(self) -> list[tuple[str, int, slice]]:
        """Contiguous runs of one label inside one trial: ``(label, trial, rows)``."""
        out = []
        n = len(self.t)
        start = 0
        for k in range(1, n + 1):
            if k == n or self.trial[k] != self.trial[start] or self.label[k] != self.label[start]:
                out.append((str(self.label[start]), int(self.trial[start]), slice(start, k)))
                start = k
        return out


@dataclass(frozen=True)
class LearnConfig:
    """Settings of :func:`learn_repertoire`.

    Attributes
    ----------
    refine : bool
        Run the potential-field refinement (stage 2).
    min_obstacle_gain : float
        Relative drop of the residual sum of squares needed to keep an obstacle.
    stop_gain : float
        Gains below this (1/s) make a stop model.
    stop_travel : float
        A label whose hand travels less than this (m, median over its segments) is stop.
    sigma_f : float
        Forward-model noise per 25-fps frame given to every model, m.
    smooth_window : int
        Savitzky-Golay window (odd, frames).
    prior : {"uniform", "counts"}
        Prior over the learned models: uniform, or proportional to the number of trials.
    kinds : tuple of str
        Any non-empty subset of :data:`PHASE_KINDS` (the default, as in ``mirrorsim
        repertoire learn``): phase-indexed models of :mod:`mirrorsim.understand.primitives`,
        the kind chosen per label by held-out likelihood, a version-2 file. Or
        :data:`ATTRACTOR_KINDS` (``("attractor",)``, ``--kinds attractor``): one linear
        attractor / potential field per label, a version-1 file (``refine``,
        ``min_obstacle_gain``, ``stop_gain``, ``stop_travel`` and ``sigma_f`` apply to it only).
    seed : int
        Seed of the k-means starts and the held-out halves (version 2).
    calibrate : bool
        Version 2: choose the label posterior's temperature by 3-fold cross-validation
        over the demonstrations (:func:`~mirrorsim.understand.primitives.
        cross_validated_temperature`); off: temperature 1 (plain Bayes).
    """

    refine: bool = True
    min_obstacle_gain: float = 0.10
    stop_gain: float = 0.05
    stop_travel: float = 0.02
    sigma_f: float = 0.002
    smooth_window: int = 7
    prior: str = "uniform"
    kinds: tuple[str, ...] = PHASE_KINDS
    seed: int = 0
    calibrate: bool = True


@dataclass(frozen=True)
class LearnedModel:
    """One learned goal-directed model (one label).

    Attributes
    ----------
    label, target, action : str, str or None, str
    goal : ndarray, shape (d,)
    gain : float
        1/s; 0 for a stop model.
    max_speed : float
        m/s; ``inf`` = no saturation.
    sigma_i : float
        Inverse-model noise, m/s (RMS velocity residual per coordinate).
    sigma_f : float
    obstacle : ndarray, shape (d,), or None
    obstacle_gain, obstacle_radius : float
    n_trials, n_frames : int
    rms_residual, r2 : float
        Fit quality on the velocities.
    """

    label: str
    target: str | None
    action: str
    goal: Array
    gain: float
    max_speed: float
    sigma_i: float
    sigma_f: float
    obstacle: Array | None = None
    obstacle_gain: float = 0.0
    obstacle_radius: float = 0.05
    n_trials: int = 0
    n_frames: int = 0
    rms_residual: float = math.nan
    r2: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "target": self.target,
            "action": self.action,
            "goal": [float(v) for v in self.goal],
            "gain": float(self.gain),
            "max_speed": None if not math.isfinite(self.max_speed) else float(self.max_speed),
            "sigma_i": float(self.sigma_i),
            "sigma_f": float(self.sigma_f),
            "obstacle": None
            if self.obstacle is None
            else {
                "position": [float(v) for v in self.obstacle],
                "gain": float(self.obstacle_gain),
                "radius": float(self.obstacle_radius),
            },
            "n_trials": int(self.n_trials),
            "n_frames": int(self.n_frames),
            "rms_residual": float(self.rms_residual),
            "r2": float(self.r2),
        }


@dataclass(frozen=True)
class LearnedRepertoire:
    """What :func:`learn_repertoire` returns and REPERTOIRE.json holds.

    Attributes
    ----------
    models : tuple of LearnedModel
    prior : ndarray, shape (M,)
    start : ndarray, shape (d,)
    start_std, sigma_o, dt : float
    source : dict
    temperature : float
        Version 2: the label posterior's temperature (1 = plain Bayes; REPERTOIRE.json's
        optional ``"temperature"``, 1 when absent).
    """

    models: tuple[Any, ...]
    prior: Array
    start: Array
    start_std: float
    sigma_o: float
    dt: float
    source: Mapping[str, Any] = field(default_factory=dict)
    temperature: float = 1.0

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(m.label for m in self.models)

    @property
    def version(self) -> int:
        """2 if any model is of a phase-indexed kind, else 1 (the file it is written as)."""
        return 1 if all(isinstance(m, LearnedModel) for m in self.models) else 2

    def to_dict(self) -> dict[str, Any]:
        extra = {"temperature": float(self.temperature)} if self.version == 2 else {}
        return {
            "format": FORMAT,
            "version": self.version,
            **extra,
            "dim": int(self.start.shape[0]),
            "dt": float(self.dt),
            "start": [float(v) for v in self.start],
            "start_std": float(self.start_std),
            "sigma_o": float(self.sigma_o),
            "models": [m.to_dict() for m in self.models],
            "prior": {m.label: float(p) for m, p in zip(self.models, self.prior, strict=True)},
            "source": dict(self.source),
        }


# ---------------------------------------------------------------------------- reading


def read_demos(path: str | Path) -> Demonstrations:
    """Read DEMOS.csv: header ``trial,label,t,x,y`` (optional ``z``).

    An empty or ``nan`` cell of ``x``, ``y`` or ``z`` is a frame the tracker did not see
    (the frame's positions are NaN): the version-2 learner skips such frames, the
    version-1 learner (``kinds=("attractor",)``) fills them by interpolation.

    Raises
    ------
    InputError
        Missing columns, non-numeric or non-integer ``trial``, NaN in ``t``, ``t`` not
        strictly increasing within a trial, a trial split over non-adjacent rows, an
        empty file; each names the file, line and field.
    """
    table = read_csv_table(
        path,
        ["trial", "label", "t", "x", "y"],
        optional=["z"],
        text=["label"],
        unseen=["x", "y", "z"],
    )
    trial_f = table["trial"]
    for row, v in enumerate(trial_f):
        if v != round(v):
            raise table.error(row, f"expected an integer trial number, found {v:g}", "trial")
    trial = trial_f.astype(np.int64)
    cols = ["x", "y", "z"] if "z" in table.columns else ["x", "y"]
    z = np.stack([table[c] for c in cols], axis=1)
    z[~np.all(np.isfinite(z), axis=1)] = np.nan  # a frame not seen (empty cells)
    t = table["t"]
    seen: set[int] = set()
    for row in range(len(t)):
        if row == 0 or trial[row] != trial[row - 1]:
            if int(trial[row]) in seen:
                raise table.error(
                    row,
                    f"trial {trial[row]} appears again after other trials; keep its rows together",
                    "trial",
                )
            seen.add(int(trial[row]))
        elif not t[row] > t[row - 1]:
            raise table.error(
                row, f"t must increase within a trial: {t[row]:g} after {t[row - 1]:g}", "t"
            )
    labels = np.asarray([str(s) for s in table["label"]])
    return Demonstrations(trial, labels, t, z, table.lines.astype(np.int64), str(table.path))


def demos_from_recordings(recordings: Sequence[Any]) -> Demonstrations:
    """Demonstrations from :class:`mirrorsim.sim.demonstrator.Recording` objects (no file)."""
    trial, label, t, z = [], [], [], []
    for k, rec in enumerate(recordings):
        trial.append(np.full(len(rec.t), k))
        label.extend(rec.labels)
        t.append(rec.t)
        z.append(rec.z)
    tt = np.concatenate(t)
    return Demonstrations(
        np.concatenate(trial).astype(np.int64),
        np.asarray(label),
        tt,
        np.concatenate(z),
        np.zeros(len(tt), np.int64),
    )


# ---------------------------------------------------------------------------- fitting


def potential_field(
    x: Array,
    goal: Array,
    gain: float,
    max_speed: float = math.inf,
    obstacle: Array | None = None,
    obstacle_gain: float = 0.0,
    obstacle_radius: float = 0.05,
) -> Array:
    """The observer's inverse model ``psi(x)`` (``docs/understanding.md``), shape (n, d).

    ``a(x) = gain (goal - x) + k exp(-|x - o|^2 / (2 rho^2)) (x - o) / rho``,
    ``psi = a min(1, max_speed / |a|)``. The repulsion acts in the table plane (x, y).
    """
    x = np.atleast_2d(x)
    a = gain * (goal - x)
    if obstacle is not None and obstacle_gain != 0.0:
        diff = x - obstacle
        diff[:, 2:] = 0.0
        r2 = np.sum(diff**2, axis=1, keepdims=True)
        a = a + obstacle_gain * np.exp(-r2 / (2 * obstacle_radius**2)) * diff / obstacle_radius
    if math.isfinite(max_speed):
        speed = np.linalg.norm(a, axis=1, keepdims=True)
        a = a * np.minimum(1.0, max_speed / np.maximum(speed, 1e-300))
    return a


def _savgol(z: Array, window: int) -> Array:
    """Savitzky-Golay smoothing (quadratic), edges by the end windows' fits, shape (n, d).

    Written with numpy (a local least-squares quadratic per window) because importing
    ``scipy.signal`` costs seconds; equal to ``scipy.signal.savgol_filter(z, window, 2,
    axis=0, mode="interp")`` (tested).
    """
    n = z.shape[0]
    w = min(window, n if n % 2 == 1 else n - 1)
    if w < 5:
        return z
    h = w // 2
    V = np.vander(np.arange(-h, h + 1, dtype=float), 3, increasing=True)  # (w, 3)
    P = np.linalg.pinv(V)  # (3, w): window values -> polynomial coefficients
    windows = np.lib.stride_tricks.sliding_window_view(z, w, axis=0)  # (n - w + 1, d, w)
    out = np.empty_like(z, dtype=float)
    out[h : n - h] = windows @ P[0]
    for edge, rows in ((windows[0], np.arange(h)), (windows[-1], np.arange(n - h, n))):
        coef = edge @ P.T  # (d, 3)
        s = rows - (h if rows[0] == 0 else n - h - 1)
        out[rows] = np.vander(s.astype(float), 3, increasing=True) @ coef.T
    return out


def _segment_samples(demos: Demonstrations, rows: slice, window: int) -> tuple[Array, Array]:
    """Smoothed positions and velocities of one segment, shapes (n, d)."""
    z = demos.z[rows]
    t = demos.t[rows]
    ok = np.all(np.isfinite(z), axis=1)
    if len(t) < 3 or ok.sum() < 2:
        return np.empty((0, demos.dim)), np.empty((0, demos.dim))
    if not ok.all():  # frames not seen: interpolated (the version-1 learner needs every frame)
        z = np.stack([np.interp(t, t[ok], z[ok, j]) for j in range(z.shape[1])], axis=1)
    zs = _savgol(z, window)
    v = np.gradient(zs, t, axis=0)
    return zs, v


def _linear_fit(x: Array, v: Array) -> tuple[Array, float, Array]:
    """LS of ``v_j = a_j - gain x_j``: returns (a (d,), gain, residuals (n, d))."""
    n, d = x.shape
    A = np.zeros((n * d, d + 1))
    for j in range(d):
        A[j::d, j] = 1.0
    A[:, d] = -x.reshape(-1)
    theta, *_ = np.linalg.lstsq(A, v.reshape(-1), rcond=None)
    res = v.reshape(-1) - A @ theta
    return theta[:d], float(theta[d]), res.reshape(n, d)


def _refine(
    x: Array, v: Array, goal: Array, gain: float, config: LearnConfig
) -> tuple[dict[str, Any], Array]:
    """Nonlinear LS of the potential field, with and without an obstacle; the better kept.

    The goal stays at its stage-1 estimate (free, it wanders off to let the obstacle
    term mimic the bell-shaped start of a reach); gain, saturation speed and the
    obstacle's place, strength and radius are fitted.
    """
    from scipy.optimize import least_squares

    d = x.shape[1]
    speed = np.linalg.norm(v, axis=1)
    vmax0 = max(float(np.quantile(speed, 0.95)), 1e-3)

    def unpack(p: Array, with_obs: bool) -> dict[str, Any]:
        out = {"goal": goal, "gain": math.exp(p[0]), "max_speed": math.exp(p[1])}
        if with_obs:
            o = np.zeros(d)
            o[:2] = p[2:4]
            o[2:] = goal[2:]
            out.update(obstacle=o, obstacle_gain=math.exp(p[4]), obstacle_radius=math.exp(p[5]))
        return out

    def resid(p: Array, with_obs: bool) -> Array:
        return (potential_field(x, **unpack(p, with_obs)) - v).reshape(-1)

    p0 = np.array([math.log(max(gain, 0.1)), math.log(vmax0)])
    plain = least_squares(resid, p0, args=(False,), method="trf", max_nfev=100)
    best = unpack(plain.x, False)
    best_res = plain.fun.reshape(-1, d)
    sse_plain = float(np.sum(plain.fun**2))
    # An obstacle where the path bulges most from the start-goal chord, on the chord.
    g = best["goal"]
    s = x[0]
    chord = g[:2] - s[:2]
    length = np.linalg.norm(chord)
    if length > 1e-3:
        u = chord / length
        rel = x[:, :2] - s[:2]
        along = rel @ u
        perp = rel - along[:, None] * u
        dev = np.linalg.norm(perp, axis=1)
        k = int(np.argmax(dev))
        if dev[k] > 0.02:
            o0 = s[:2] + along[k] * u
            rho0 = float(np.clip(dev[k], 0.03, 0.1))
            # The obstacle is held near the chord point where the path bulges most:
            # unbounded, it slides behind the start and serves as a launching push.
            lo = np.array([-np.inf, -np.inf, *(o0 - 0.05), math.log(0.01), math.log(0.02)])
            hi = np.array([np.inf, np.inf, *(o0 + 0.05), math.log(5.0), math.log(0.12)])
            q0 = np.concatenate([plain.x, o0, [math.log(0.5), math.log(rho0)]])
            fit = least_squares(
                resid, q0, args=(True,), method="trf", bounds=(lo, hi), max_nfev=200
            )
            sse = float(np.sum(fit.fun**2))
            if sse < (1.0 - config.min_obstacle_gain) * sse_plain:
                best, best_res = unpack(fit.x, True), fit.fun.reshape(-1, d)
    return best, best_res


def _homing(sample: tuple[Array, Array]) -> tuple[Array, Array]:
    """The frames of a segment from its peak speed on."""
    x, v = sample
    if len(x) == 0:
        return x, v
    k = int(np.argmax(np.linalg.norm(v, axis=1)))
    return x[k:], v[k:]


def _split_label(label: str) -> tuple[str | None, str]:
    if "/" in label:
        target, _, action = label.partition("/")
        return target, action
    return None, label


def fit_label(
    label: str,
    samples: Sequence[tuple[Array, Array]],
    config: LearnConfig = LearnConfig(),
) -> LearnedModel:
    """Fit one label's goal-directed model from its segments' (positions, velocities)."""
    x = np.concatenate([s[0] for s in samples])
    v = np.concatenate([s[1] for s in samples])
    target, action = _split_label(label)
    travel = np.median([np.linalg.norm(s[0][-1] - s[0][0]) if len(s[0]) else 0.0 for s in samples])
    d = x.shape[1]
    n_frames = x.shape[0]
    var_v = float(np.sum((v - v.mean(axis=0)) ** 2))

    def stop_model() -> LearnedModel:
        rms = float(np.sqrt(np.mean(v**2)))
        return LearnedModel(
            label,
            target,
            action,
            x.mean(axis=0),
            0.0,
            math.inf,
            max(rms, 1e-4),
            config.sigma_f,
            None,
            0.0,
            0.05,
            len(samples),
            n_frames,
            rms,
            0.0,
        )

    if n_frames < d + 2 or travel < config.stop_travel or action == "stop":
        return stop_model()
    # Stage 1 on the homing phase of each segment (from its peak speed on), where a
    # potential field describes a reach: the bell-shaped start of a human reach has
    # small velocities far from the goal, which no attractor explains (it would drag
    # the gain to zero); the refinement then fits every frame with a saturated field.
    homing = [_homing(s) for s in samples]
    xh = np.concatenate([h[0] for h in homing])
    vh = np.concatenate([h[1] for h in homing])
    if xh.shape[0] < d + 2:
        return stop_model()
    a, gain, _ = _linear_fit(xh, vh)
    if gain < config.stop_gain:
        return stop_model()
    goal = a / gain
    res = v - potential_field(x, goal, gain)
    fit: dict[str, Any] = {"goal": goal, "gain": gain, "max_speed": math.inf}
    if config.refine:
        fit, res = _refine(x, v, goal, gain, config)
    rms = float(np.sqrt(np.mean(res**2)))
    r2 = 1.0 - float(np.sum(res**2)) / var_v if var_v > 0 else 0.0
    return LearnedModel(
        label,
        target,
        action,
        np.asarray(fit["goal"], dtype=float),
        float(fit["gain"]),
        float(fit["max_speed"]),
        max(rms, 1e-4),
        config.sigma_f,
        fit.get("obstacle"),
        float(fit.get("obstacle_gain", 0.0)),
        float(fit.get("obstacle_radius", 0.05)),
        len(samples),
        n_frames,
        rms,
        r2,
    )


def learn_repertoire(
    demos: Demonstrations, config: LearnConfig = LearnConfig()
) -> LearnedRepertoire:
    """Fit every label of ``demos``: phase-indexed models (default) or attractors.

    With ``config.kinds`` a subset of :data:`PHASE_KINDS` (the default) each label gets the
    phase-indexed model that explains held-out demonstrations best (a version-2
    repertoire, see :func:`_learn_phase_indexed`); with :data:`ATTRACTOR_KINDS` a linear
    attractor (stage 1 least squares, stage 2 potential field; a version-1 repertoire).

    Parameters
    ----------
    demos : Demonstrations
    config : LearnConfig

    Returns
    -------
    LearnedRepertoire
        Models in order of first appearance of their labels, those with a target
        (``"<target>/<action>"``) before the others (``stop``, ``down``).
    """
    if config.prior not in ("uniform", "counts"):
        raise ValueError(f"prior must be 'uniform' or 'counts', found {config.prior!r}")
    bad = [k for k in config.kinds if k not in MODEL_KINDS]
    if bad or not config.kinds or ("attractor" in config.kinds and len(config.kinds) > 1):
        raise ValueError(
            f"kinds must be ('attractor',) or a non-empty subset of ('primitive', 'in-place'), "
            f"found {config.kinds!r}"
        )
    if config.kinds != ("attractor",):
        return _learn_phase_indexed(demos, config)
    by_label: dict[str, list[tuple[Array, Array]]] = {}
    for label, _trial, rows in demos.segments():
        xs, vs = _segment_samples(demos, rows, config.smooth_window)
        if len(xs):
            by_label.setdefault(label, []).append((xs, vs))
    if not by_label:
        raise InputError(
            "no label has a segment of 3 or more frames to learn from", path=demos.path
        )
    # Goal-directed labels first (in order of appearance), then those without a target.
    order = sorted(by_label, key=lambda lab: "/" not in lab)
    models = tuple(fit_label(lab, by_label[lab], config) for lab in order)
    counts = np.array([m.n_trials for m in models], dtype=float)
    prior = (
        counts / counts.sum()
        if config.prior == "counts"
        else np.full(len(models), 1.0 / len(models))
    )
    # Start: the first frame of every trial; sigma_o from second differences.
    firsts = np.flatnonzero(np.r_[True, demos.trial[1:] != demos.trial[:-1]])
    starts = demos.z[firsts]
    starts = starts[np.all(np.isfinite(starts), axis=1)]  # a first frame not seen is left out
    if len(starts) == 0:
        starts = demos.z[np.all(np.isfinite(demos.z), axis=1)][:1]
    start_std = max(
        float(np.sqrt(np.mean(np.var(starts, axis=0)))) if len(starts) > 1 else 0.01, 0.005
    )
    second = []
    dts = []
    for _label, _trial, rows in demos.segments():
        z = demos.z[rows]
        if len(z) >= 3:
            second.append(z[2:] - 2 * z[1:-1] + z[:-2])
        if len(z) >= 2:
            dts.append(np.diff(demos.t[rows]))
    sec = np.concatenate(second) if second else np.zeros((1, demos.dim))
    sec = (
        sec[np.all(np.isfinite(sec), axis=1)]
        if np.isfinite(sec).any()
        else np.zeros((1, demos.dim))
    )
    sigma_o = max(
        float(np.sqrt(np.median(sec**2) / 0.4549 / 6.0)), 1e-4
    )  # median of chi2_1 = 0.4549
    dt = float(np.median(np.concatenate(dts))) if dts else 0.04
    source = {"demos": demos.path, "trials": int(len(np.unique(demos.trial)))}
    return LearnedRepertoire(models, prior, starts.mean(axis=0), start_std, sigma_o, dt, source)


# ------------------------------------------------------------------ saving and loading


def save_repertoire(path: str | Path, rep: LearnedRepertoire) -> Path:
    """Write REPERTOIRE.json atomically."""
    atomic_write_json(path, rep.to_dict())
    return Path(path)


def _num(
    d: Mapping[str, Any],
    key: str,
    path: Any,
    where: str,
    *,
    positive: bool = False,
    allow_null=False,
) -> float:
    if key not in d:
        raise InputError(f"missing key {key!r}", path=path, field=f"{where}.{key}")
    v = d[key]
    if v is None and allow_null:
        return math.inf
    if (
        not isinstance(v, (int, float))
        or isinstance(v, bool)
        or not math.isfinite(v)
        or (positive and v <= 0)
        or v < 0
    ):
        want = "a positive number" if positive else "a non-negative number"
        raise InputError(f"expected {want}, found {v!r}", path=path, field=f"{where}.{key}")
    return float(v)


def _vec(v: Any, dim: int, path: Any, where: str) -> Array:
    if (
        not isinstance(v, list)
        or len(v) != dim
        or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)
    ):
        raise InputError(f"expected a list of {dim} numbers, found {v!r}", path=path, field=where)
    arr = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"expected finite numbers, found {v!r}", path=path, field=where)
    return arr


def _learn_phase_indexed(demos: Demonstrations, config: LearnConfig) -> LearnedRepertoire:
    """Version 2: a phase-indexed model per label (:mod:`mirrorsim.understand.primitives`).

    The kind (a primitive with 1, 2, 4 or 8 components, or a motion in place) is chosen
    per label by held-out likelihood; the observation noise ``sigma_o`` is the jitter of
    the positions about their local quadratic fit (Savitzky-Golay, ``smooth_window``), at
    least 1 mm; the model's own errors are in its deviation process, learned from the
    residuals about the mean paths.
    """
    from mirrorsim.understand.primitives import fit_label

    rng = np.random.default_rng(config.seed)
    by_label: dict[str, list[tuple[Array, Array]]] = {}
    jitter = []
    for label, _trial, rows in demos.segments():
        t, z = demos.t[rows], demos.z[rows]
        if np.sum(np.all(np.isfinite(z), axis=1)) >= 2:
            by_label.setdefault(label, []).append((t, z))
            seen = z[np.all(np.isfinite(z), axis=1)]
            if len(seen) >= 7:
                jitter.append(seen - _savgol(seen, config.smooth_window))
    if not by_label:
        raise InputError("no label has a segment of 2 or more seen frames", path=demos.path)
    jit = np.concatenate(jitter) if jitter else np.zeros((1, demos.dim))
    sigma_o = max(float(np.sqrt(np.median(jit**2) / 0.4549)), 1e-3)
    order = sorted(by_label, key=lambda lab: "/" not in lab)
    models = tuple(
        fit_label(lab, by_label[lab], sigma_o=sigma_o, rng=rng, kinds=config.kinds) for lab in order
    )
    counts = np.array([m.n_trials for m in models], dtype=float)
    prior = (
        counts / counts.sum()
        if config.prior == "counts"
        else np.full(len(models), 1.0 / len(models))
    )
    temperature = 1.0
    if config.calibrate:
        from mirrorsim.understand.primitives import cross_validated_temperature

        temperature, _ = cross_validated_temperature(
            by_label, models, sigma_o=sigma_o, prior=prior, rng=rng
        )
    firsts = [z[np.all(np.isfinite(z), axis=1)][0] for lab in order for _, z in by_label[lab]]
    starts = np.stack(firsts)
    start_std = max(float(np.sqrt(np.mean(np.var(starts, axis=0)))), 0.005)
    dts = np.concatenate([np.diff(t) for lab in order for t, _ in by_label[lab]])
    source = {"demos": demos.path, "trials": int(len(np.unique(demos.trial)))}
    return LearnedRepertoire(
        models,
        prior,
        starts.mean(axis=0),
        start_std,
        sigma_o,
        float(np.median(dts)),
        source,
        temperature,
    )


def learned_from_dict(d: Any, path: Any = None) -> LearnedRepertoire:
    """Validate a REPERTOIRE.json dictionary (version 1 or 2)."""
    if not isinstance(d, Mapping) or d.get("format") != FORMAT:
        raise InputError(
            f'not a repertoire file: expected "format": "{FORMAT}"', path=path, field="format"
        )
    version = d.get("version")
    if version not in READ_VERSIONS or isinstance(version, bool):
        raise InputError(
            f"unsupported version {version!r}; this mirrorsim reads versions 1 and 2",
            path=path,
            field="version",
        )
    dim = d.get("dim")
    if dim not in (2, 3):
        raise InputError(f"expected dim 2 or 3, found {dim!r}", path=path, field="dim")
    models_raw = d.get("models")
    if not isinstance(models_raw, list) or not models_raw:
        raise InputError("expected a non-empty list of models", path=path, field="models")
    models = []
    for k, m in enumerate(models_raw):
        where = f"models[{k}]"
        if not isinstance(m, Mapping) or not isinstance(m.get("label"), str) or not m["label"]:
            raise InputError("expected an object with a non-empty 'label'", path=path, field=where)
        kind = m.get("kind", "attractor")
        if kind not in MODEL_KINDS or (version == 1 and kind != "attractor"):
            allowed = MODEL_KINDS if version == 2 else ("attractor",)
            raise InputError(
                f"expected a kind in {allowed} (version {version}), found {kind!r}",
                path=path,
                field=f"{where}.kind",
            )
        if kind != "attractor":
            from mirrorsim.understand.primitives import model_from_dict

            models.append(model_from_dict(m, dim, path, where))
            continue
        obs = m.get("obstacle")
        if obs is not None:
            if not isinstance(obs, Mapping):
                raise InputError(
                    f"expected an object or null, found {obs!r}",
                    path=path,
                    field=f"{where}.obstacle",
                )
            o = _vec(obs.get("position"), dim, path, f"{where}.obstacle.position")
            og = _num(obs, "gain", path, f"{where}.obstacle")
            orad = _num(obs, "radius", path, f"{where}.obstacle", positive=True)
        else:
            o, og, orad = None, 0.0, 0.05
        target, action = _split_label(m["label"])
        for key in ("target", "action"):
            if not isinstance(m.get(key, ""), str | None):
                raise InputError(
                    f"expected a string or null, found {m[key]!r}",
                    path=path,
                    field=f"{where}.{key}",
                )
        for key in ("n_trials", "n_frames", "rms_residual", "r2"):  # descriptive, optional
            v = m.get(key)
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
            ):
                raise InputError(
                    f"expected a finite number or null, found {v!r}",
                    path=path,
                    field=f"{where}.{key}",
                )
        models.append(
            LearnedModel(
                m["label"],
                m.get("target", target),
                m.get("action", action),
                _vec(m.get("goal"), dim, path, f"{where}.goal"),
                _num(m, "gain", path, where),
                _num(m, "max_speed", path, where, positive=True, allow_null=True),
                _num(m, "sigma_i", path, where, positive=True),
                _num(m, "sigma_f", path, where, positive=True),
                o,
                og,
                orad,
                int(m.get("n_trials") or 0),
                int(m.get("n_frames") or 0),
                float(m.get("rms_residual") or math.nan),
                float(m.get("r2") or math.nan),
            )
        )
    labels = [m.label for m in models]
    if len(set(labels)) != len(labels):
        raise InputError("duplicate model labels", path=path, field="models")
    if len({isinstance(m, LearnedModel) for m in models}) > 1:
        raise InputError(
            "attractor models cannot be mixed with primitive / in-place ones in one repertoire",
            path=path,
            field="models",
        )
    prior_raw = d.get("prior") or {}
    if not isinstance(prior_raw, Mapping):
        raise InputError("expected an object {label: probability}", path=path, field="prior")
    for key in prior_raw:
        if key not in labels:
            raise InputError(f"unknown label {key!r} in the prior", path=path, field=f"prior.{key}")
    prior = np.array(
        [_num(prior_raw, lab, path, "prior") if lab in prior_raw else math.nan for lab in labels]
    )
    if np.all(np.isnan(prior)):
        prior = np.full(len(labels), 1.0 / len(labels))
    else:
        rest = max(0.0, 1.0 - float(np.nansum(prior)))
        n_missing = int(np.sum(np.isnan(prior)))
        prior = np.where(np.isnan(prior), rest / max(n_missing, 1), prior)
        if prior.sum() <= 0:
            raise InputError("the prior sums to zero", path=path, field="prior")
        prior = prior / prior.sum()
    return LearnedRepertoire(
        tuple(models),
        prior,
        _vec(d.get("start"), dim, path, "start"),
        _num(d, "start_std", path, "", positive=True),
        _num(d, "sigma_o", path, "", positive=True),
        _num(d, "dt", path, "", positive=True),
        dict(d.get("source") or {}),
        _num(d, "temperature", path, "", positive=True) if "temperature" in d else 1.0,
    )


def read_learned(path: str | Path) -> LearnedRepertoire:
    """Read and validate REPERTOIRE.json."""
    return learned_from_dict(read_json(path), path)


def to_repertoire(learned: LearnedRepertoire):
    """The filter's :class:`~mirrorsim.understand.repertoire.Repertoire` of a learned one.

    Built with ``goal_directed_repertoire`` and, for models that learned an obstacle,
    the obstacle fields set on the returned NamedTuple. A version-2 repertoire (phase-indexed
    models) gives a :class:`~mirrorsim.understand.primitives.PrimitiveRepertoire`, which
    :func:`~mirrorsim.understand.filter.recognize` runs with its own (Rao-Blackwellised) step.
    """
    from mirrorsim.understand.repertoire import goal_directed_repertoire

    if learned.version == 2:
        from mirrorsim.understand.primitives import primitive_repertoire

        return primitive_repertoire(
            learned.models,
            learned.prior,
            sigma_o=learned.sigma_o,
            start=learned.start,
            temperature=learned.temperature,
        )
    ms = learned.models
    rep = goal_directed_repertoire(
        [m.label for m in ms],
        np.stack([m.goal for m in ms]),
        np.array([m.gain for m in ms]),
        np.array([m.sigma_i for m in ms]),
        start=learned.start,
        max_speed=np.array([m.max_speed for m in ms]),
        sigma_f=np.array([m.sigma_f for m in ms]),
        sigma_o=learned.sigma_o,
        start_std=learned.start_std,
        prior=learned.prior,
        target=[m.target for m in ms],
        action=[m.action for m in ms],
    )
    if any(m.obstacle is not None for m in ms):
        obstacle = np.stack([m.obstacle if m.obstacle is not None else m.goal for m in ms])
        rep = rep._replace(
            obstacle=obstacle,
            obstacle_gain=np.array([m.obstacle_gain for m in ms]),
            obstacle_radius=np.array([m.obstacle_radius for m in ms]),
        )
    return rep


def load_repertoire(path: str | Path):
    """Read REPERTOIRE.json as the filter's Repertoire (what ``recognize --repertoire`` calls)."""
    return to_repertoire(read_learned(path))
