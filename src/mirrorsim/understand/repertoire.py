"""The observer's repertoire of coupled inverse-forward models (thesis Table 3.1, 3.4).

Each internal model ``i`` is a goal-directed inverse model ``p(u | x, i)`` (a potential
field with noise ``sigma_i``) coupled with the shared velocity forward model
``p(x_t | x_{t-1}, u, i) = N(x_{t-1} + dt u, sigma_f)``; the observation model is
``p(z | x) = N(x, sigma_o)``. A :class:`Repertoire` holds the parameters of all ``M`` models
in arrays, so that the particle filter's step vectorises over particles and models at
once; the context prior ``p(i | c)`` (3.2.2, 3.4.2) is the ``prior`` field.

The potential field of model ``i`` at the state ``x`` (``d`` = 2 or 3)::

    a(x)   = gain_i (goal_i - x) + k_i exp(-|x - o_i|^2 / (2 rho_i^2)) (x - o_i) / rho_i
    psi(x) = a(x) min(1, vmax_i / |a(x)|)

a saturated attraction to the goal and a Gaussian-bump repulsion from an imaginary
obstacle ``o_i`` placed in front of the target to force the side of the approach (3.4.2).
``stop`` has ``gain = k = 0``; ``down`` is attracted by the start position. Any
goal-directed model (goal, gain, noise), for example one learned from demonstrations,
fits the same arrays through :func:`goal_directed_repertoire`.

The internal models themselves live in :mod:`mirrorsim.models` (the hub): each model is a
coupled pair (:mod:`mirrorsim.models.pairs`). :func:`repertoire_from_pairs` compiles
:class:`~mirrorsim.models.pairs.FieldPair` s into the arrays the particle filter's kernels
read (each pair hands over its :meth:`~mirrorsim.models.pairs.FieldPair.kernel_params`) and
keeps any other :class:`~mirrorsim.models.pairs.CoupledPair` (a forward model learned in
chapter 2 with its inverse model, for one) as a pair that the filter calls once per step;
:func:`build_repertoire`, :func:`goal_directed_repertoire` and :func:`add_pair` all go
through it. What a pair hands the kernels, and its checks, are the hub's
(:func:`~mirrorsim.models.pairs.pair_kernel_row`).

(Above 600 lines, 270 of them docstrings: the container, its constructors and the table-top
fields share one array layout and one validation, :func:`_check`, so they stay together.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.inverse import PotentialField, field_command
from mirrorsim.models.pairs import (
    DT_REF,
    CoupledPair,
    FieldPair,
    KernelArrays,
    check_pair_indices,
    pair_kernel_row,
    stack_kernel_params,
)
from mirrorsim.understand.io import APPROACHES, FIELD_PRESETS, Scene, scene_from_dict

__all__ = [
    "DT_REF",
    "FieldParams",
    "Repertoire",
    "build_repertoire",
    "scene_field",
    "goal_directed_repertoire",
    "context_prior",
    "concat_repertoires",
    "with_prior",
    "field_velocity",
    "target_marginal",
    "simulate",
    "repertoire_from_pairs",
    "add_pair",
]

Array = NDArray[np.float64]


class FieldParams(NamedTuple):
    """Parameters of the table-top potential fields and noises (3.4).

    The obstacle geometry was chosen so that the noise-free side approaches follow the
    paths of a person's minimum-jerk reach round a via point (``mirrorsim.sim.demonstrator``,
    thesis scene): it minimises the mean distance between the two paths (0.013 m against
    0.054 m for a first guess, obstacle offset kept >= 2 cm so the side is robust to noise).
    ``sigma_i`` is large (0.3 m/s) because a person's bell-shaped speed profile differs
    from a potential field's: the approaches must survive the slow start of a reach.

    Attributes
    ----------
    gain : float
        Attraction gain [1/s].
    max_speed : float
        Speed saturation [m/s].
    down_gain : float
        Gain of ``down`` (return to the start) [1/s].
    obstacle_front : float
        Distance of the imaginary obstacle before the target, along the start-target line
        [m]; at most 0.6 of the start-target distance.
    obstacle_offset : float
        Its sideways shift, away from the side of the approach [m].
    obstacle_gain : float
        Repulsion strength ``k`` [m/s].
    obstacle_radius : float
        Width ``rho`` of the repulsive bump [m].
    sigma_i : float
        Inverse-model (velocity) noise [m/s].
    sigma_f : float
        Forward-model noise per 25-fps frame [m].
    sigma_o : float
        Observation noise [m].
    start_std : float
        Spread of the initial state around the start, ``p(x_0)`` of Eq. 3.8 [m].
    still_sigma_i : float
        Velocity noise of ``stop`` and ``down`` [m/s]. Small: staying still (and going
        home) is done with little spare motion; with the approaches' noise these two
        fields, both near zero at the start, would track any slow movement and take the
        early posterior from the approaches.
    """

    gain: float = 3.0
    max_speed: float = 0.6
    down_gain: float = 3.0
    obstacle_front: float = 0.25
    obstacle_offset: float = 0.05
    obstacle_gain: float = 2.8
    obstacle_radius: float = 0.062
    sigma_i: float = 0.3
    sigma_f: float = 0.003
    sigma_o: float = 0.01
    start_std: float = 0.02
    still_sigma_i: float = 0.03


#: The table-top defaults.
DEFAULT_FIELD = FieldParams()


class Repertoire(NamedTuple):
    """``M`` coupled inverse-forward models in arrays (Table 3.1).

    Attributes
    ----------
    labels : tuple of str, length M
        ``"<target id>/<action>"`` for approaches, ``"stop"``, ``"down"`` (or any unique
        names for learned models).
    target : tuple of (str or None), length M
        The target id of each model (None for stop/down).
    action : tuple of str, length M
    goal : ndarray, shape (M, d)
    gain : ndarray, shape (M,)
        [1/s]; 0 for stop.
    max_speed : ndarray, shape (M,)
        [m/s]; ``inf`` for no saturation.
    obstacle : ndarray, shape (M, d)
    obstacle_gain : ndarray, shape (M,)
        [m/s]; 0 for no obstacle.
    obstacle_radius : ndarray, shape (M,)
        [m], > 0.
    sigma_i : ndarray, shape (M,)
        Inverse-model velocity noise [m/s].
    sigma_f : ndarray, shape (M,)
        Forward-model noise per 25-fps frame [m]; the per-step variance is
        ``sigma_f^2 dt / DT_REF``.
    prior : ndarray, shape (M,)
        ``p(i | c)``, sums to 1.
    sigma_o : float
        Observation noise [m].
    start : ndarray, shape (d,)
    start_std : float
        ``p(x_0) = N(start, start_std^2 I)`` (Eq. 3.8).
    pairs : tuple of (int, CoupledPair)
        User-supplied coupled pairs (see :func:`add_pair`) and the model index each one
        drives; their rows of the field arrays are unused placeholders.
    """

    labels: tuple[str, ...]
    target: tuple[str | None, ...]
    action: tuple[str, ...]
    goal: Array
    gain: Array
    max_speed: Array
    obstacle: Array
    obstacle_gain: Array
    obstacle_radius: Array
    sigma_i: Array
    sigma_f: Array
    prior: Array
    sigma_o: float
    start: Array
    start_std: float
    pairs: tuple[tuple[int, CoupledPair], ...] = ()

    @property
    def n_models(self) -> int:
        return len(self.labels)

    @property
    def dim(self) -> int:
        return int(self.goal.shape[1])

    def index(self, label: str) -> int:
        """The model index of ``label`` (ValueError if absent)."""
        return self.labels.index(label)


def _check(rep: Repertoire) -> Repertoire:
    M = len(rep.labels)
    check_pair_indices(rep.pairs, M)
    if M == 0:
        raise ValueError("a repertoire needs at least one model")
    if len(set(rep.labels)) != M:
        raise ValueError("repertoire labels must be unique")
    if rep.goal.ndim != 2 or rep.goal.shape[0] != M or rep.goal.shape[1] not in (2, 3):
        raise ValueError(f"goal must have shape ({M}, 2 or 3), found {rep.goal.shape}")
    d = rep.goal.shape[1]
    for name in (*(f for f in KernelArrays._fields if f not in ("goal", "obstacle")), "prior"):
        a = getattr(rep, name)
        if a.shape != (M,):
            raise ValueError(f"{name} must have shape ({M},), found {a.shape}")
    if rep.obstacle.shape != (M, d) or rep.start.shape != (d,):
        raise ValueError("obstacle must be (M, d) and start (d,)")
    if np.any(rep.obstacle_radius <= 0) or np.any(rep.sigma_i < 0) or np.any(rep.sigma_f < 0):
        raise ValueError("obstacle_radius must be > 0 and sigma_i, sigma_f >= 0")
    if np.any(rep.max_speed <= 0):
        raise ValueError("max_speed must be > 0 (inf for no saturation)")
    if not (rep.sigma_o > 0) or not (rep.start_std >= 0):
        raise ValueError("sigma_o must be > 0 and start_std >= 0")
    if np.any(rep.prior < 0) or not np.isclose(rep.prior.sum(), 1.0):
        raise ValueError(f"prior must be >= 0 and sum to 1, found sum {rep.prior.sum():.6g}")
    return rep


def field_velocity(rep: Repertoire, x: ArrayLike, model: ArrayLike) -> Array:
    """The noise-free inverse model ``psi_i(x)`` (the mean of ``p(u | x, i)``), vectorised.

    Parameters
    ----------
    rep : Repertoire
    x : array_like, shape (n, d)
    model : array_like of int, shape (n,)

    Returns
    -------
    ndarray, shape (n, d)
        Velocities [m/s].
    """
    m = np.asarray(model, dtype=np.int64)
    return field_command(
        x,
        rep.goal[m],
        rep.gain[m],
        rep.max_speed[m],
        rep.obstacle[m],
        rep.obstacle_gain[m],
        rep.obstacle_radius[m],
    )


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


def repertoire_from_pairs(
    labels: Sequence[str],
    pairs: Sequence[CoupledPair],
    *,
    start: ArrayLike,
    sigma_o: float = DEFAULT_FIELD.sigma_o,
    start_std: float = DEFAULT_FIELD.start_std,
    prior: ArrayLike | None = None,
    target: Sequence[str | None] | None = None,
    action: Sequence[str] | None = None,
) -> Repertoire:
    """A repertoire of ``M`` coupled pairs from the hub, :mod:`mirrorsim.models.pairs`.

    Field pairs (:class:`~mirrorsim.models.pairs.FieldPair`) become rows of the arrays
    that the filter's compiled kernels read; any other :class:`CoupledPair` (for example
    :func:`~mirrorsim.models.pairs.pair_from_forward_model` of a model learned in chapter
    2 and its inverse model) is kept in ``pairs`` and called by the filter once per step
    on its particles. Its noises are its ``sigma_i`` and ``sigma_f`` attributes
    (``sigma_f`` defaults to the table top's).

    Parameters
    ----------
    labels : sequence of str, length M
        Unique.
    pairs : sequence of CoupledPair, length M
    start : array_like, shape (d,)
        ``p(x_0)`` is ``N(start, start_std^2 I)`` (Eq. 3.8).
    sigma_o, start_std : float
        Observation noise; the spread of the initial state.
    prior : array_like, shape (M,), optional
        ``p(i | c)``, summing to 1; uniform if omitted.
    target, action : optional per-model annotations (default: None and the label).

    Returns
    -------
    Repertoire
    """
    labels = tuple(labels)
    M = len(labels)
    if len(pairs) != M:
        raise ValueError(f"{M} labels but {len(pairs)} pairs")
    if M == 0:
        raise ValueError("a repertoire needs at least one model")
    x0 = np.asarray(start, dtype=float).reshape(-1)
    rows, python = [], []
    for k, pair in enumerate(pairs):
        row, is_python = pair_kernel_row(
            pair, x0, label=labels[k], default_sigma_f=DEFAULT_FIELD.sigma_f
        )
        rows.append(row)
        if is_python:
            python.append((k, pair))
    arr = stack_kernel_params(rows)
    p = np.full(M, 1.0 / M) if prior is None else np.asarray(prior, dtype=float).reshape(M)
    rep = Repertoire(
        labels=labels,
        target=tuple(target) if target is not None else (None,) * M,
        action=tuple(action) if action is not None else labels,
        **arr._asdict(),
        prior=p,
        sigma_o=float(sigma_o),
        start=x0,
        start_std=float(start_std),
        pairs=tuple(python),
    )
    return _check(rep)


def with_prior(rep: Repertoire, prior: ArrayLike) -> Repertoire:
    """The same models under another ``p(i | c)`` (normalised here)."""
    p = np.asarray(prior, dtype=float).reshape(rep.n_models)
    if np.any(p < 0) or p.sum() <= 0:
        raise ValueError("prior must be >= 0 with a positive sum")
    return _check(rep._replace(prior=p / p.sum()))


def concat_repertoires(
    a: Repertoire, b: Repertoire, prior_weights: tuple[float, float] = (0.5, 0.5)
) -> Repertoire:
    """Join two repertoires (same dimension and observation model); priors are mixed."""
    if a.dim != b.dim:
        raise ValueError("repertoires must have the same dimension")
    wa, wb = prior_weights
    cat = {f: np.concatenate([getattr(a, f), getattr(b, f)]) for f in KernelArrays._fields}
    prior = np.concatenate([wa * a.prior, wb * b.prior])
    return _check(
        a._replace(
            labels=a.labels + b.labels,
            target=a.target + b.target,
            action=a.action + b.action,
            prior=prior / prior.sum(),
            pairs=a.pairs + tuple((i + a.n_models, p) for i, p in b.pairs),
            **cat,
        )
    )


def add_pair(
    rep: Repertoire,
    label: str,
    pair: CoupledPair,
    *,
    sigma_i: float | None = None,
    sigma_f: float | None = None,
    prior_weight: float | None = None,
    target: str | None = None,
    action: str | None = None,
) -> Repertoire:
    """Append a coupled pair of :mod:`mirrorsim.models.pairs` as one more internal model.

    A :class:`~mirrorsim.models.pairs.FieldPair` joins the compiled arrays; any other pair
    is called by the filter once per step on its particles.

    Parameters
    ----------
    rep : Repertoire
    label : str
        Its (unique) label.
    pair : CoupledPair
        Batched ``inverse(x)`` and ``forward(x, u, dt)``.
    sigma_i, sigma_f : float, optional
        Command noise and state noise per 25-fps frame added around a Python pair; by
        default its ``sigma_i`` / ``sigma_f`` attributes (``sigma_f``: the table top's).
        A field pair carries its own.
    prior_weight : float, optional
        Its prior mass after the addition (the others are scaled by ``1 - prior_weight``);
        default ``1 / (M + 1)``.
    target, action : optional annotations (default None and the label).
    """
    M = rep.n_models
    w = 1.0 / (M + 1) if prior_weight is None else float(prior_weight)
    if not 0 < w < 1:
        raise ValueError("prior_weight must lie in (0, 1)")
    row, is_python = pair_kernel_row(
        pair,
        rep.start,
        label=label,
        default_sigma_f=DEFAULT_FIELD.sigma_f,
        sigma_i=sigma_i,
        sigma_f=sigma_f,
    )
    arr = stack_kernel_params([row])
    return _check(
        rep._replace(
            labels=(*rep.labels, label),
            target=(*rep.target, target),
            action=(*rep.action, action if action is not None else label),
            **{f: np.concatenate([getattr(rep, f), v]) for f, v in arr._asdict().items()},
            prior=np.concatenate([(1 - w) * rep.prior, [w]]),
            pairs=(*rep.pairs, (M, pair)) if is_python else rep.pairs,
        )
    )


def target_marginal(posterior: ArrayLike, rep: Repertoire) -> tuple[tuple[str, ...], Array]:
    """The posterior over goals: the model posterior summed per target (stop/down dropped).

    Parameters
    ----------
    posterior : array_like, shape (..., M)

    Returns
    -------
    ids : tuple of str, length n_targets
    marginal : ndarray, shape (..., n_targets)
    """
    post = np.asarray(posterior, dtype=float)
    ids = tuple(dict.fromkeys(t for t in rep.target if t is not None))
    out = np.zeros((*post.shape[:-1], len(ids)))
    for j, tid in enumerate(ids):
        cols = [k for k, t in enumerate(rep.target) if t == tid]
        out[..., j] = post[..., cols].sum(axis=-1)
    return ids, out


def simulate(
    rep: Repertoire,
    model: int | Sequence[int],
    n_steps: int,
    *,
    rng: np.random.Generator,
    dt: float = DT_REF,
    x0: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:
    """Run the generative model of Table 3.1 (for tests and the observer's own imagination).

    Parameters
    ----------
    rep : Repertoire
    model : int or sequence of int (length n_steps + 1)
        The active model per frame (a sequence switches models).
    n_steps : int
        Number of transitions; ``n_steps + 1`` frames are returned.
    rng : numpy.random.Generator
    dt : float
    x0 : array_like, shape (d,), optional
        Initial state; drawn from ``p(x_0)`` if omitted.

    Returns
    -------
    t : ndarray, shape (n_steps + 1,)
    x : ndarray, shape (n_steps + 1, d)
        Hidden states.
    z : ndarray, shape (n_steps + 1, d)
        Observations.
    """
    d = rep.dim
    models = np.broadcast_to(np.asarray(model, dtype=np.int64), (n_steps + 1,))
    x = np.empty((n_steps + 1, d))
    x[0] = rep.start + rep.start_std * rng.standard_normal(d) if x0 is None else x0
    pairs = dict(rep.pairs)
    for k in range(1, n_steps + 1):
        m = int(models[k])
        prev = x[k - 1][None]
        if m in pairs:
            u = np.asarray(pairs[m].inverse(prev), dtype=float)
            u = u + rep.sigma_i[m] * rng.standard_normal(u.shape)
            mean = pairs[m].forward(prev, u, dt)[0]
        else:
            u = field_velocity(rep, prev, [m]) + rep.sigma_i[m] * rng.standard_normal((1, d))
            mean = x[k - 1] + dt * u[0]
        x[k] = mean + rep.sigma_f[m] * np.sqrt(dt / DT_REF) * rng.standard_normal(d)
    z = x + rep.sigma_o * rng.standard_normal(x.shape)
    return dt * np.arange(n_steps + 1), x, z
