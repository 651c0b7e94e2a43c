"""Learning a repertoire of internal models from labelled demonstrations.

The robot learns actions by watching partners (thesis 1.2). By default (``kinds`` a subset
of :data:`PHASE_KINDS`) each label gets the hub's phase-indexed movement primitive
(:mod:`mirrorsim.models.primitives`, fitted by :mod:`mirrorsim.understand.primitive_learning`,
the kind chosen by held-out likelihood): a version-2 repertoire. With :data:`ATTRACTOR_KINDS`
each label gets the goal-directed model of Table 3.1, the hub's
:class:`~mirrorsim.models.inverse.PotentialField` ``u = psi(x) + N(0, sigma_i^2 I)`` coupled
with the forward model ``x_t = x_{t-1} + dt u`` (a :class:`~mirrorsim.models.pairs.FieldPair`),
fitted from the observed velocities in two stages (a version-1 repertoire):

1. **Least squares** (the model of issue #3): ``u = gain (goal - x) + noise``, i.e. the
   linear regression ``v_j = a_j - gain x_j`` over the frames of the homing phase (from
   each segment's peak speed on) and every coordinate, with ``goal = a / gain``. Its
   residual variance is the ML estimate of ``sigma_i^2``. A label whose fitted gain is
   (nearly) zero, or whose hand hardly moves, is a *stop* model.
2. **Potential-field refinement** (optional, on by default): the full potential field of
   the observer's repertoire (``docs/understanding.md``), a saturated attraction plus a
   Gaussian-bump repulsion from an obstacle,
   ``a(x) = gain (goal - x) + k exp(-|x - o|^2 / (2 rho^2)) (x - o) / rho``,
   ``psi(x) = a min(1, vmax / |a|)``, fitted by nonlinear least squares from stage 1
   (the goal is kept from stage 1; gain, vmax and the obstacle are refined; the
   repulsion is fitted in the table plane, ``PotentialField(repel_in_plane=True)``). The
   obstacle term is kept only where it lowers the residual sum of squares by
   ``min_obstacle_gain`` (10 %) or more: side approaches learn the obstacle they went round,
   straight approaches stay plain attractors. Without it, approach-from-left, -straight and
   -right of one cup would learn one and the same model.

Velocities are estimated from positions smoothed by a Savitzky-Golay filter (quadratic,
7 frames) and differentiated with ``numpy.gradient`` (any frame rate). The observation
noise ``sigma_o`` is estimated from the raw second differences (for a smooth path,
``Var(z_{k+1} - 2 z_k + z_{k-1}) = 6 sigma_o^2``), the start distribution from the first
frames of the trials.

The repertoire is REPERTOIRE.json (:mod:`mirrorsim.understand.repertoire_file`, whose
containers, reader and writer this module re-exports); :func:`load_repertoire` reads it
back as the filter's repertoire, which is what ``mirrorsim recognize --repertoire
REPERTOIRE.json`` uses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mirrorsim.io import InputError, read_csv_table
from mirrorsim.models.inverse import PotentialField
from mirrorsim.understand.repertoire_file import (
    ATTRACTOR_KINDS,
    FORMAT,
    MODEL_KINDS,
    PHASE_KINDS,
    READ_VERSIONS,
    VERSION,
    LearnedModel,
    LearnedRepertoire,
    _split_label,
    learned_from_dict,
    load_repertoire,
    read_learned,
    save_repertoire,
    to_repertoire,
)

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
    "fit_label",
    "learn_repertoire",
    "save_repertoire",
    "read_learned",
    "learned_from_dict",
    "to_repertoire",
    "load_repertoire",
]

Array = NDArray[np.float64]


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
        repertoire learn``): phase-indexed models of :mod:`mirrorsim.models.primitives`,
        the kind chosen per label by held-out likelihood, a version-2 file. Or
        :data:`ATTRACTOR_KINDS` (``("attractor",)``, ``--kinds attractor``): one linear
        attractor / potential field per label, a version-1 file (``refine``,
        ``min_obstacle_gain``, ``stop_gain``, ``stop_travel`` and ``sigma_f`` apply to it only).
    seed : int
        Seed of the k-means starts and the held-out halves (version 2).
    calibrate : bool
        Version 2: choose the label posterior's temperature by 3-fold cross-validation
        over the demonstrations (:func:`~mirrorsim.understand.primitive_learning.
        cross_validated_temperature`); off: temperature 1 (plain Bayes).
    schedule : bool
        With ``calibrate``: an early temperature too (up to 10 frames, to the late at 100).
    register, per_phase : bool
        Registration in time and the deviation's diffusion along the phase
        (``fit_component_model``); off by default (docs/real-motion.md, session 6).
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
    schedule: bool = True
    register: bool = False
    per_phase: bool = False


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
        field = PotentialField(**unpack(p, with_obs), repel_in_plane=True)
        return (field.command(x) - v).reshape(-1)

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
    res = v - PotentialField(goal, gain, repel_in_plane=True).command(x)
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


def _learn_phase_indexed(demos: Demonstrations, config: LearnConfig) -> LearnedRepertoire:
    """Version 2: a phase-indexed model per label (:mod:`mirrorsim.understand.primitive_learning`).

    The kind (a primitive with 1, 2, 4 or 8 components, or a motion in place) is chosen
    per label by held-out likelihood; the observation noise ``sigma_o`` is the jitter of
    the positions about their local quadratic fit (Savitzky-Golay, ``smooth_window``), at
    least 1 mm; the model's own errors are in its deviation process, learned from the
    residuals about the mean paths.
    """
    from mirrorsim.understand.primitive_learning import fit_label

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
    options = {"register": config.register, "per_phase": config.per_phase}
    models = tuple(
        fit_label(lab, by_label[lab], sigma_o=sigma_o, rng=rng, kinds=config.kinds, options=options)
        for lab in order
    )
    counts = np.array([m.n_trials for m in models], dtype=float)
    prior = (
        counts / counts.sum()
        if config.prior == "counts"
        else np.full(len(models), 1.0 / len(models))
    )
    temperature, early = 1.0, None
    if config.calibrate:
        from mirrorsim.understand.primitive_learning import cross_validated_temperature

        fitted = cross_validated_temperature(
            by_label, models, sigma_o=sigma_o, prior=prior, rng=rng, schedule=config.schedule,
            options=options,
        )  # fmt: skip
        temperature, early = float(fitted[0]), (fitted[1] if config.schedule else None)
        early = None if early == temperature else early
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
        early,
    )
