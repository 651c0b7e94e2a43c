"""Repertoires of potential fields: the table top of 3.4 from a scene, and goal-directed models.

:func:`build_repertoire` makes the table-top repertoire of Fig. 3.3 (approaches round an
imaginary obstacle, ``stop``, ``down``) from a SCENE.json scene with its context prior
(:func:`context_prior`) and field parameters (:func:`scene_field`);
:func:`goal_directed_repertoire` any set of saturated attractors (a model learned from
demonstrations, the Kalman-bank oracle of the tests). Both hand the hub's
:class:`~mirrorsim.models.pairs.FieldPair` s to
:func:`~mirrorsim.understand.repertoire_pairs.repertoire_from_pairs`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mirrorsim.models.inverse import PotentialField
from mirrorsim.models.pairs import CoupledPair, FieldPair
from mirrorsim.understand.io import APPROACHES, FIELD_PRESETS, Scene, scene_from_dict
from mirrorsim.understand.repertoire_container import (
    DEFAULT_FIELD,
    Array,
    FieldParams,
    Repertoire,
)
from mirrorsim.understand.repertoire_pairs import repertoire_from_pairs

__all__ = ["context_prior", "scene_field", "build_repertoire", "goal_directed_repertoire"]


def _normalise(weights: Mapping[str, float], names: Sequence[str]) -> dict[str, float]:
    """Given masses for some names; the unlisted share the remainder equally."""
    given = {n: float(weights[n]) for n in names if n in weights}
    rest = [n for n in names if n not in given]
    remainder = max(0.0, 1.0 - sum(given.values()))
    out = dict(given)
    for n in rest:
        out[n] = remainder / len(rest)
    total = sum(out.values())
    if total <= 0:
        return {n: 1.0 / len(names) for n in names}
    return {n: v / total for n, v in out.items()}


def context_prior(
    scene: Scene,
    targets: Sequence[str | None],
    actions: Sequence[str],
    *,
    affordance: float = 4.0,
    prior_floor: float = 1e-3,
) -> Array:
    """The contextual induction ``p(i | c)`` of 3.2.2 and 3.4.2.

    ``p(i) ∝ p_target(target) p_action(action) a(i)`` for an approach and
    ``p_action(action)`` for stop/down, where the approach masses are renormalised per target
    after multiplying the approach that matches the target's handle side by ``affordance``
    (object affordances: a handle on the left makes approach-from-left likelier). Given
    masses come from the scene's prior; unlisted targets/actions share what is left. The
    result is mixed with a uniform floor, ``(1 - prior_floor) p + prior_floor / M``, so that
    no model is impossible and a wrong prior can be overcome by the observations.

    Parameters
    ----------
    scene : Scene
    targets, actions : sequences of length M
        The target id (None for stop/down) and action of each model.
    affordance : float
        Multiplier (>= 1) for the approach on the handle's side; 1 disables affordances.
    prior_floor : float
        Uniform mixing weight in [0, 1).

    Returns
    -------
    ndarray, shape (M,), sums to 1
    """
    if affordance <= 0 or not 0 <= prior_floor < 1:
        raise ValueError("affordance must be > 0 and prior_floor in [0, 1)")
    M = len(actions)
    p_target = _normalise(scene.prior_targets, [t.id for t in scene.targets] or ["-"])
    p_action = _normalise(scene.prior_actions, list(scene.actions))
    handle = {t.id: t.handle for t in scene.targets}
    p = np.zeros(M)
    for k, (tgt, act) in enumerate(zip(targets, actions, strict=True)):
        if tgt is None:
            p[k] = p_action.get(act, 0.0)
            continue
        approaches = [a for a in APPROACHES if a in scene.actions]
        mass = sum(p_action[a] for a in approaches)
        side = {"left": "approach-from-left", "right": "approach-from-right"}.get(handle[tgt])
        raw = {a: p_action[a] * (affordance if a == side else 1.0) for a in approaches}
        total = sum(raw.values())
        share = raw[act] / total * mass if total > 0 else 0.0
        p[k] = p_target[tgt] * share
    if p.sum() <= 0:
        p = np.ones(M)
    p = p / p.sum()
    return (1.0 - prior_floor) * p + prior_floor / M


def scene_field(scene: Scene, params: FieldParams | None = None) -> FieldParams:
    """The field parameters of a scene: ``params`` (default :data:`DEFAULT_FIELD`) with the
    scene's ``field`` preset (:data:`mirrorsim.understand.io.FIELD_PRESETS`) and then its
    single values on top."""
    out = DEFAULT_FIELD if params is None else params
    preset = scene.field.get("preset")
    if preset is not None:
        out = out._replace(**FIELD_PRESETS[preset])
    values = {k: float(v) for k, v in scene.field.items() if k != "preset"}
    return out._replace(**values) if values else out


def build_repertoire(
    scene: Scene | Mapping[str, Any],
    params: FieldParams | None = None,
    *,
    affordance: float = 4.0,
    prior_floor: float = 1e-3,
) -> Repertoire:
    """The table-top repertoire of 3.4 (Fig. 3.3) from a scene.

    For each target and each approach action in ``scene.actions``, one model; then
    ``stop`` and ``down`` if listed. Approach-from-left/right place the imaginary obstacle
    ``obstacle_front`` before the target on the start-target line, shifted by
    ``obstacle_offset`` to the right (from-left) or to the left (from-right) of the
    direction of motion in the x-y plane, so the hand must go round it on the named side.

    Parameters
    ----------
    scene : Scene or SCENE.json dict
        A scene whose start is ``"first-seen"`` must first have it set
        (:func:`mirrorsim.understand.io.with_seen_start`).
    params : FieldParams, optional
        The fields' parameters; default :data:`DEFAULT_FIELD` (the table top's) with the
        scene's ``field`` (a preset, then single values) on top (:func:`scene_field`).
    affordance, prior_floor : see :func:`context_prior`

    Returns
    -------
    Repertoire
    """
    if not isinstance(scene, Scene):
        scene = scene_from_dict(scene)
    if scene.start_seen:
        raise ValueError(
            'the scene\'s start is "first-seen": set it from the recording first '
            "(mirrorsim.understand.io.with_seen_start)"
        )
    params = scene_field(scene, params)
    d = scene.dim
    labels: list[str] = []
    targets: list[str | None] = []
    actions: list[str] = []
    pairs: list[CoupledPair] = []

    def add(label: str, tgt: str | None, act: str, field: PotentialField) -> None:
        still = act in ("stop", "down")
        sigma_i = params.still_sigma_i if still else params.sigma_i
        labels.append(label)
        targets.append(tgt)
        actions.append(act)
        pairs.append(FieldPair(field, sigma_i, params.sigma_f))

    for tgt in scene.targets:
        direction = tgt.position - scene.start
        planar = direction[:2]
        norm = float(np.hypot(*planar))
        a2 = planar / norm if norm > 1e-9 else np.array([0.0, 1.0])
        left = np.zeros(d)
        left[:2] = (-a2[1], a2[0])  # left of the direction of motion
        along = np.zeros(d)
        along[:2] = a2
        for act in APPROACHES:
            if act not in scene.actions:
                continue
            front = tgt.position - min(params.obstacle_front, 0.6 * norm) * along
            if act == "approach-straight":
                obstacle, k = front, 0.0
            else:
                sign = -1.0 if act == "approach-from-left" else 1.0  # obstacle on the other side
                obstacle, k = front + sign * params.obstacle_offset * left, params.obstacle_gain
            field = PotentialField(
                tgt.position, params.gain, params.max_speed, obstacle, k, params.obstacle_radius
            )
            add(f"{tgt.id}/{act}", tgt.id, act, field)
    for act, gain in (("stop", 0.0), ("down", params.down_gain)):
        if act in scene.actions:
            field = PotentialField(
                scene.start, gain, params.max_speed, scene.start, 0.0, params.obstacle_radius
            )
            add(act, None, act, field)
    prior = context_prior(scene, targets, actions, affordance=affordance, prior_floor=prior_floor)
    return repertoire_from_pairs(
        labels,
        pairs,
        prior=prior,
        sigma_o=params.sigma_o,
        start=scene.start,
        start_std=params.start_std,
        target=targets,
        action=actions,
    )


def goal_directed_repertoire(
    labels: Sequence[str],
    goals: ArrayLike,
    gains: ArrayLike,
    sigma_i: ArrayLike,
    *,
    start: ArrayLike,
    max_speed: ArrayLike = np.inf,
    sigma_f: ArrayLike = DEFAULT_FIELD.sigma_f,
    sigma_o: float = DEFAULT_FIELD.sigma_o,
    start_std: float = DEFAULT_FIELD.start_std,
    prior: ArrayLike | None = None,
    target: Sequence[str | None] | None = None,
    action: Sequence[str] | None = None,
) -> Repertoire:
    """A repertoire of plain goal-directed models ``u = gain (goal - x)`` (saturated), no obstacles.

    This is the form of a model learned from demonstrations (goal position, gain, noise)
    and of any linear attractor; ``gain = 0`` is a stop model. With ``max_speed = inf``
    every model is linear-Gaussian, so the exact posterior is a bank of Kalman filters
    (used as the oracle in the tests).

    Parameters
    ----------
    labels : sequence of str, length M
    goals : array_like, shape (M, d)
    gains, sigma_i : array_like, shape (M,) or scalar
    start : array_like, shape (d,)
    max_speed, sigma_f : array_like, shape (M,) or scalar
    sigma_o, start_std : float
    prior : array_like, shape (M,), optional
        Normalised here; uniform if omitted.
    target, action : optional per-model annotations (default: None and the label).
    """
    labels = tuple(labels)
    M = len(labels)
    goals = np.asarray(goals, dtype=float).reshape(M, -1)
    d = goals.shape[1]

    def vec(v) -> Array:
        return np.broadcast_to(np.asarray(v, dtype=float), (M,)).copy()

    p = np.ones(M) if prior is None else vec(prior)
    if np.any(p < 0) or p.sum() <= 0:
        raise ValueError("prior must be >= 0 with a positive sum")
    gain, vmax, sig_i, sig_f = vec(gains), vec(max_speed), vec(sigma_i), vec(sigma_f)
    pairs = [
        FieldPair(PotentialField(goals[k], gain[k], vmax[k]), sig_i[k], sig_f[k]) for k in range(M)
    ]
    return repertoire_from_pairs(
        labels,
        pairs,
        prior=p / p.sum(),
        sigma_o=sigma_o,
        start=np.asarray(start, dtype=float).reshape(d),
        start_std=start_std,
        target=target,
        action=action,
    )
