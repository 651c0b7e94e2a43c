"""REPERTOIRE.json: the learned repertoire's containers, its reader and writer (versions 1 and 2).

What :func:`mirrorsim.understand.learned.learn_repertoire` returns and ``mirrorsim
repertoire learn`` writes, and what ``mirrorsim recognize --repertoire`` reads back as the
filter's repertoire (:func:`load_repertoire`). Version 1 holds one potential field per
label (:class:`LearnedModel`); version 2 the phase-indexed models of the hub,
:class:`~mirrorsim.models.primitives.PrimitiveModel` (kinds ``"primitive"`` and
``"in-place"``), with the label posterior's optional ``"temperature"`` (1 when absent).
Written atomically::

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
(``stop``, ``down`` or any user label). A version-2 model is
``{"label", "target", "action", "kind", "components": [{"weight", "log_rate_mean",
"log_rate_std", "mean": [[x, y], ...], "progress" (optional)}, ...], "deviation": {"gain", "q", "initial_std",
"goal_std", "q_scale" (optional: the diffusion along the phase, a factor of q)},
"heldout_loglik", "candidates", "n_trials", "n_frames"}``
(:meth:`~mirrorsim.models.primitives.PrimitiveModel.to_dict`). Bad input raises
:class:`~mirrorsim.io.InputError` naming the file and the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mirrorsim.io import InputError, atomic_write_json, read_json
from mirrorsim.models.inverse import PotentialField
from mirrorsim.models.pairs import FieldPair
from mirrorsim.models.primitives import PRIMITIVE_KINDS, PrimitiveModel

__all__ = [
    "FORMAT",
    "VERSION",
    "READ_VERSIONS",
    "MODEL_KINDS",
    "PHASE_KINDS",
    "ATTRACTOR_KINDS",
    "LearnedModel",
    "LearnedRepertoire",
    "save_repertoire",
    "read_learned",
    "learned_from_dict",
    "model_from_dict",
    "to_repertoire",
    "load_repertoire",
]

Array = NDArray[np.float64]

FORMAT = "mirrorsim-repertoire"
VERSION = 2
#: Versions this mirrorsim reads: 1 (linear attractors / potential fields), 2 (model kinds).
READ_VERSIONS = (1, 2)
#: The model kinds of :func:`~mirrorsim.understand.learned.learn_repertoire`: the version-1
#: attractor, and the phase-indexed kinds of :mod:`mirrorsim.models.primitives`.
MODEL_KINDS = ("attractor", *PRIMITIVE_KINDS)
#: The phase-indexed kinds (REPERTOIRE.json version 2), the default of the CLI and the API.
PHASE_KINDS = PRIMITIVE_KINDS
#: The version-1 learner's kinds (one linear attractor / potential field per label).
ATTRACTOR_KINDS = ("attractor",)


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
    temperature_early : float or None
        Version 2: the temperature up to 10 frames, moving to ``temperature`` at 100
        (optional ``"temperature_early"``; absent: constant).
    """

    models: tuple[Any, ...]
    prior: Array
    start: Array
    start_std: float
    sigma_o: float
    dt: float
    source: Mapping[str, Any] = field(default_factory=dict)
    temperature: float = 1.0
    temperature_early: float | None = None

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(m.label for m in self.models)

    @property
    def version(self) -> int:
        """2 if any model is of a phase-indexed kind, else 1 (the file it is written as)."""
        return 1 if all(isinstance(m, LearnedModel) for m in self.models) else 2

    def to_dict(self) -> dict[str, Any]:
        extra: dict[str, Any] = {}
        if self.version == 2:
            extra["temperature"] = float(self.temperature)
            if self.temperature_early is not None:
                extra["temperature_early"] = float(self.temperature_early)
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


def _split_label(label: str) -> tuple[str | None, str]:
    if "/" in label:
        target, _, action = label.partition("/")
        return target, action
    return None, label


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
    allow_null: bool = False,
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
    models: list[LearnedModel | PrimitiveModel] = []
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
        _num(d, "temperature_early", path, "", positive=True)
        if d.get("temperature_early") is not None
        else None,
    )


def read_learned(path: str | Path) -> LearnedRepertoire:
    """Read and validate REPERTOIRE.json."""
    return learned_from_dict(read_json(path), path)


def to_repertoire(learned: LearnedRepertoire) -> Any:
    """The filter's repertoire of a learned one.

    Version 1: a :class:`~mirrorsim.understand.repertoire.Repertoire` compiled from one
    :class:`~mirrorsim.models.pairs.FieldPair` per model (its
    :class:`~mirrorsim.models.inverse.PotentialField`, with the obstacle it learned, if
    any, and the velocity forward model). Version 2 (phase-indexed models): a
    :class:`~mirrorsim.understand.primitives.PrimitiveRepertoire`, which
    :func:`~mirrorsim.understand.filter.recognize` runs with its own (Rao-Blackwellised) step.
    """
    from mirrorsim.understand.repertoire import repertoire_from_pairs

    if learned.version == 2:
        from mirrorsim.understand.primitives import primitive_repertoire

        return primitive_repertoire(
            learned.models,
            learned.prior,
            sigma_o=learned.sigma_o,
            start=learned.start,
            temperature=learned.temperature,
            temperature_early=learned.temperature_early,
        )
    ms = learned.models
    pairs = [
        FieldPair(
            PotentialField(
                m.goal, m.gain, m.max_speed, m.obstacle, m.obstacle_gain, m.obstacle_radius
            ),
            m.sigma_i,
            m.sigma_f,
        )
        for m in ms
    ]
    p = np.asarray(learned.prior, dtype=float)
    return repertoire_from_pairs(
        [m.label for m in ms],
        pairs,
        prior=p / p.sum(),
        sigma_o=learned.sigma_o,
        start=learned.start,
        start_std=learned.start_std,
        target=[m.target for m in ms],
        action=[m.action for m in ms],
    )


def load_repertoire(path: str | Path) -> Any:
    """Read REPERTOIRE.json as the filter's repertoire (what ``recognize --repertoire`` calls)."""
    return to_repertoire(read_learned(path))


def _nonneg(v: float, path: Any, where: str) -> float:
    if v < 0:
        raise InputError(
            f"expected a non-negative number, found {v!r}",
            path=path,
            field=f"{where}.deviation.goal_std",
        )
    return v


def model_from_dict(m: Mapping[str, Any], dim: int, path: Any, where: str) -> PrimitiveModel:
    """Validate one REPERTOIRE.json (version 2) model of kind "primitive" or "in-place".

    Parameters
    ----------
    m : mapping
        The file's ``models[k]`` object (its ``label`` already checked).
    dim : int
        The file's ``dim``.
    path : str or Path or None
        The file, for the error messages.
    where : str
        ``"models[k]"``, for the error messages.

    Returns
    -------
    PrimitiveModel

    Raises
    ------
    InputError
        Naming the file and the field (``models[k].components[j].mean``, ...).
    """

    def num(obj: Any, key: str, field: str, positive: bool = True) -> float:
        v = obj.get(key) if isinstance(obj, Mapping) else None
        if (
            not isinstance(v, (int, float))
            or isinstance(v, bool)
            or not math.isfinite(v)
            or (positive and v <= 0)
        ):
            want = "a positive number" if positive else "a finite number"
            raise InputError(f"expected {want}, found {v!r}", path=path, field=f"{field}.{key}")
        return float(v)

    kind = m.get("kind")
    comps = m.get("components")
    if not isinstance(comps, list) or not comps:
        raise InputError(
            "expected a non-empty list of components", path=path, field=f"{where}.components"
        )
    means, w, lm, ls, progress = [], [], [], [], []
    for k, c in enumerate(comps):
        cw = f"{where}.components[{k}]"
        if not isinstance(c, Mapping):
            raise InputError("expected an object", path=path, field=cw)
        w.append(num(c, "weight", cw))
        lm.append(num(c, "log_rate_mean", cw, positive=False))
        ls.append(num(c, "log_rate_std", cw))
        mu = c.get("mean")
        try:
            arr = np.asarray(mu, dtype=float)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.ndim != 2 or arr.shape[1] != dim or arr.shape[0] < 2 or not np.isfinite(arr).all():
            raise InputError(
                f"expected a list of 2 or more [{dim} numbers] phase points",
                path=path,
                field=f"{cw}.mean",
            )
        means.append(arr)
        if c.get("progress") is not None:
            try:
                b = np.asarray(c["progress"], dtype=float)
            except (TypeError, ValueError):
                b = np.zeros(0)
            if b.shape != arr.shape[:1] or not np.all(np.isfinite(b) & (b >= 0) & (b <= 1)):
                raise InputError(
                    f"expected a list of {arr.shape[0]} numbers in [0, 1] (one per phase point)",
                    path=path,
                    field=f"{cw}.progress",
                )
            progress.append(b)
    if progress and len(progress) != len(means):
        raise InputError(
            "either every component has a progress or none",
            path=path,
            field=f"{where}.components",
        )
    if len({a.shape[0] for a in means}) != 1:
        raise InputError(
            "every component needs the same number of phase points",
            path=path,
            field=f"{where}.components",
        )
    dev = m.get("deviation")
    if not isinstance(dev, Mapping):
        raise InputError("expected an object", path=path, field=f"{where}.deviation")
    q_scale = None
    if dev.get("q_scale") is not None:
        try:
            q_scale = np.asarray(dev["q_scale"], dtype=float)
        except (TypeError, ValueError):
            q_scale = np.zeros(0)
        if (
            q_scale.ndim != 1
            or q_scale.size < 2
            or not np.all(np.isfinite(q_scale) & (q_scale > 0))
        ):
            raise InputError(
                "expected a list of 2 or more positive numbers",
                path=path,
                field=f"{where}.deviation.q_scale",
            )
    weights = np.asarray(w)
    label = m["label"]
    tgt, act = (label.partition("/")[0], label.partition("/")[2]) if "/" in label else (None, label)
    h = m.get("heldout_loglik")
    return PrimitiveModel(
        label,
        m.get("target", tgt),
        m.get("action", act),
        str(kind),
        np.stack(means),
        weights / weights.sum(),
        np.asarray(lm),
        np.asarray(ls),
        num(dev, "gain", f"{where}.deviation"),
        num(dev, "q", f"{where}.deviation"),
        num(dev, "initial_std", f"{where}.deviation"),
        _nonneg(num(dev, "goal_std", f"{where}.deviation", positive=False), path, where)
        if "goal_std" in dev
        else 0.0,
        float(h) if isinstance(h, (int, float)) and not isinstance(h, bool) else math.nan,
        dict(m.get("candidates") or {}),
        int(m.get("n_trials", 0) or 0),
        int(m.get("n_frames", 0) or 0),
        q_scale,
        np.stack(progress) if progress else None,
    )
