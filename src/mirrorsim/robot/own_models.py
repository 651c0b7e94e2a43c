"""The robot's own learned models seen in the partner's frame (the mirror's repertoire, thesis 3.3).

The partner's frame (:meth:`~mirrorsim.sim.table_world.TableWorld.world_to_partner`) is the
robot's own table frame turned by 180 degrees, so the partner's hand in the partner's frame
is where the robot's hand would be in its own: :class:`BodyFramePair` maps a state
(partner frame, metres) into the robot's arm frame (cm) and back.

* the inverse model :class:`OwnReach` is the robot's reach: the posture that puts the
  *learned* hand on the state (the nearest remembered babbling pose, refined by the
  single-slice control step of :class:`mirrorsim.models.inverse.KinematicReach`), then the
  next joint configuration towards the goal (the same control step: Eq. 2.19-2.20);
* the forward model is the learned forward-kinematics network
  (:class:`mirrorsim.models.network.NetworkModel`, ``inputs="u"``), coupled through
  :func:`mirrorsim.models.pairs.pair_from_forward_model`.

The filter therefore adds its command noise to joint angles (``sigma_i`` in radians) and
calls the pairs once per frame on their particles. :class:`OwnReach` is an adapter written
here because :meth:`KinematicReach.posture` starts every state from one rest posture and
misses far states (a median 6.4 cm off over the arm's workspace with 8 steps, seed 0); the
robot's memory of babbled poses gives a start from which two steps are within 0.03 cm.
:func:`own_repertoire` builds the repertoire: for each object the kinds asked for
(:data:`OWN_APPROACHES`: straight, and round an imaginary obstacle on either side, the
approaches of 3.4; ``push``, ``point`` for the verbs), and ``stop`` and ``down``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.robot.body import BodyModel

__all__ = ["OWN_APPROACHES", "OwnReach", "BodyFramePair", "own_repertoire"]

Array = NDArray[np.float64]

OWN_APPROACHES = ("reach", "reach-left", "reach-right")

_DT = 0.04  # frame interval, s (25 fps)


def _body_cm(p: Array) -> Array:
    """Partner frame (m) -> the robot's arm frame (cm): x forward, y to the left."""
    return np.stack([100.0 * p[..., 1], -100.0 * p[..., 0]], axis=-1)


def _partner_m(a: Array) -> Array:
    """The robot's arm frame (cm) -> partner frame (m)."""
    return np.stack([-a[..., 1] / 100.0, a[..., 0] / 100.0], axis=-1)


@dataclass(frozen=True)
class OwnReach:
    """The robot's own reach as an inverse model: hand positions (cm) -> next joint angles.

    Parameters
    ----------
    reach : KinematicReach
        The goal, gain, speed limit, joint limits and the control step (Eq. 2.19-2.20) on
        the learned network.
    memory_q : ndarray, shape (K, c)
        Remembered babbling poses.
    memory_x : ndarray, shape (K, d)
        Where the learned model puts the hand at each of them (cm).
    refine : int
        Control steps from the nearest remembered pose to the posture of a state.
    obstacle : ndarray, shape (d,), optional
        An imaginary obstacle the hand goes round (3.4.2, cm), with its repulsion
        ``obstacle_gain`` (cm/s) and width ``obstacle_radius`` (cm): the side approaches. The
        hand's desired velocity is then the field of
        :func:`mirrorsim.models.inverse.field_command`; the joints still come from the
        learned model.
    """

    reach: Any
    memory_q: Array
    memory_x: Array
    refine: int = 2
    obstacle: Array | None = None
    obstacle_gain: float = 0.0
    obstacle_radius: float = 1.0

    def __post_init__(self) -> None:
        from scipy.spatial import cKDTree

        if self.memory_q.shape[0] != self.memory_x.shape[0] or self.memory_q.shape[0] == 0:
            raise ValueError(
                f"OwnReach memory must be non-empty and paired, found {self.memory_q.shape} "
                f"and {self.memory_x.shape}"
            )
        object.__setattr__(self, "_tree", cKDTree(self.memory_x))

    def posture(self, x: Array) -> Array:
        """Joint angles whose learned hand is at ``x`` (n, d) -> (n, c)."""
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        _, idx = self._tree.query(xa)  # type: ignore[attr-defined]
        q = self.memory_q[idx]
        for _ in range(self.refine):
            q = self.reach.control_step(q, xa)
        out: Array = q
        return out

    def command(self, x: Array) -> Array:
        """The next joint configuration towards the goal, shape (n, c), for ``x`` (n, d) cm."""
        from mirrorsim.models.inverse import field_command

        xa = np.atleast_2d(np.asarray(x, dtype=float))
        r = self.reach
        o = r.goal if self.obstacle is None else self.obstacle
        v = field_command(
            xa, r.goal, r.gain, r.max_speed, o, self.obstacle_gain, self.obstacle_radius
        )
        out: Array = r.control_step(self.posture(xa), xa + r.dt * v)
        return out


@dataclass(frozen=True)
class BodyFramePair:
    """A coupled pair of the robot's body (arm frame, cm) seen in the partner's frame (m).

    ``inverse(x)`` maps partner-frame states into the robot's arm frame and asks the inner
    pair for its command (joint angles); ``forward(x, u, dt)`` maps the inner pair's next
    hand position back. The mirror: the partner's shoulder takes the place of the robot's.

    Parameters
    ----------
    inner : CoupledPair
        A pair whose states are hand positions in the arm frame (cm).
    sigma_i : float
        Command noise the filter adds (joint angles, rad).
    sigma_f : float
        State noise per 25-fps frame (partner frame, m).
    """

    inner: Any
    sigma_i: float
    sigma_f: float

    def inverse(self, x: Array) -> Array:
        """The inner pair's command for the states ``x`` (n, 2) m: shape (n, c)."""
        return np.asarray(self.inner.inverse(_body_cm(np.asarray(x, dtype=float))), dtype=float)

    def forward(self, x: Array, u: Array, dt: float) -> Array:
        """The next hand position in the partner's frame, shape (n, 2) m."""
        a = self.inner.forward(_body_cm(np.asarray(x, dtype=float)), u, dt)
        return _partner_m(np.asarray(a, dtype=float))


def own_repertoire(
    body: BodyModel,
    goals: Sequence[tuple[str, ArrayLike]],
    start: ArrayLike,
    chain,
    *,
    sigma_i: float = 0.03,
    sigma_f: float = 0.003,
    sigma_o: float = 0.01,
    start_std: float = 0.02,
    gain: float = 3.0,
    max_speed: float = 0.6,
    kinds: Sequence[str] = ("reach",),
    x0: ArrayLike | None = None,
    push_beyond: float = 0.12,
    point_fraction: float | Sequence[float] = 0.4,
):
    """The repertoire of the robot's own learned models in the partner's frame.

    Parameters
    ----------
    body : BodyModel
        The learned forward kinematics and the remembered babbling poses.
    goals : sequence of (str, array_like of shape (2,))
        Object ids and positions in the partner's frame (m): one model of each of
        ``kinds`` each (``"<id>/<kind>"``).
    start : array_like, shape (2,)
        The partner's hand at rest (partner frame, m): ``down`` returns there; ``stop``
        holds still (gain 0).
    kinds : sequence of {"reach", "reach-left", "reach-right", "push", "point"}
        The object-directed models: ``reach`` ends at the object (straight), ``reach-left``
        and ``reach-right`` too, round an imaginary obstacle before it (the geometry of
        :class:`~mirrorsim.understand.repertoire.FieldParams`, as the hand-written
        approaches), ``push`` goes ``push_beyond`` m past it (away from ``start``), ``point``
        stops at ``point_fraction`` of the way from ``start`` to it.
    point_fraction : float or sequence of float
        Where ``point`` stops (0-1 of the way). A sequence makes ``point`` a **family**: one
        model a fraction (``"<id>/point@0.40"``, kind ``point``), the object's point prior
        shared among them, so how far short the hand stops is a latent the filter infers
        with the model, as the goal is.
    x0 : array_like, shape (2,), optional
        Where the filter's state starts (``p(x_0)``); ``start`` by default.
    chain : PlanarChain
        The joint limits of the robot's arm (the only thing not learned: its servo's range).
    sigma_i : float
        Command noise, rad (about 1.2 cm of hand motion a frame at 40 cm/rad).
    sigma_f, sigma_o, start_std : float
        State noise per frame, observation noise and the spread of the start, m.
    gain, max_speed : float
        The reach's attraction (1/s) and speed limit (m/s), as the hand-written fields'.

    Returns
    -------
    Repertoire
        With ``len(goals) * len(kinds) + 2`` Python pairs (:func:`repertoire_from_pairs`),
        ``len(point_fraction) - 1`` more a goal for a point family.
    """
    from mirrorsim.models.inverse import KinematicReach
    from mirrorsim.models.network import NetworkModel, NetworkOutput
    from mirrorsim.models.pairs import pair_from_forward_model
    from mirrorsim.understand.repertoire import FieldParams, repertoire_from_pairs

    field = FieldParams()
    out = NetworkOutput(body.spec, body.weights)  # type: ignore[arg-type]
    net = NetworkModel(body.spec, inputs="u")  # type: ignore[arg-type]
    memory_x = body.output(body.memory)
    s = np.asarray(start, dtype=float).reshape(2)
    s_cm = _body_cm(s)
    rest = body.memory[int(np.argmin(np.linalg.norm(memory_x - s_cm, axis=1)))]

    def pair(goal_m: Array, g: float, side: str | None = None) -> BodyFramePair:
        kr = KinematicReach(
            out,
            _body_cm(np.asarray(goal_m, dtype=float)),
            rest,
            chain.lower_array,
            chain.upper_array,
            gain=g,
            max_speed=100.0 * max_speed,
            dt=_DT,
        )
        extra: dict[str, Any] = {}
        if side is not None:
            extra = dict(
                obstacle=_body_cm(_side_obstacle(s, np.asarray(goal_m, dtype=float), side)),
                obstacle_gain=100.0 * field.obstacle_gain,
                obstacle_radius=100.0 * field.obstacle_radius,
            )
        own = OwnReach(kr, body.memory, memory_x, **extra)
        inner = pair_from_forward_model(net, body.weights, own)
        return BodyFramePair(inner, sigma_i, sigma_f)

    def kind_goal(kind: str, g: Array) -> Array:
        if kind in ("reach", "reach-left", "reach-right"):
            return g
        if kind == "push":
            return g + push_beyond * (g - s) / max(float(np.linalg.norm(g - s)), 1e-9)
        if kind == "point":
            return s + float(family[0]) * (g - s)
        raise ValueError(
            f"own_repertoire kinds must be reach, reach-left, reach-right, push or point, found {kind!r}"
        )

    family = np.atleast_1d(np.asarray(point_fraction, dtype=float))
    if family.ndim != 1 or family.size == 0 or not np.all((family > 0) & (family < 1)):
        raise ValueError(
            f"own_repertoire: point_fraction must be in (0, 1), found {point_fraction!r}"
        )
    labels, pairs, target, action, weight = [], [], [], [], []
    for tid, pos in goals:
        g = np.asarray(pos, dtype=float)
        for kind in kinds:
            if kind == "point" and not np.isscalar(point_fraction):
                for f in family:  # the family: one model a fraction, one model's prior
                    labels.append(f"{tid}/point@{f:.2f}")
                    pairs.append(pair(s + f * (g - s), gain))
                    target.append(tid)
                    action.append(kind)
                    weight.append(1.0 / family.size)
                continue
            labels.append(f"{tid}/{kind}")
            side = kind[6:] if kind.startswith("reach-") else None
            pairs.append(pair(kind_goal(kind, g), gain, side))
            target.append(tid)
            action.append(kind)
            weight.append(1.0)
    for act, g in (("stop", 0.0), ("down", gain)):
        labels.append(act)
        pairs.append(pair(s, g))
        target.append(None)
        action.append(act)
        weight.append(1.0)
    w = np.asarray(weight)
    return repertoire_from_pairs(
        labels,
        pairs,
        start=s if x0 is None else np.asarray(x0, dtype=float).reshape(2),
        sigma_o=sigma_o,
        start_std=start_std,
        prior=None if np.all(w == 1.0) else w / w.sum(),
        target=target,
        action=action,
    )


def _side_obstacle(start: Array, goal: Array, side: str) -> Array:
    """The imaginary obstacle of an approach from ``side`` (partner frame, m), as in 3.4.2.

    On the start-goal line ``obstacle_front`` before the goal (at most 0.6 of the way),
    shifted ``obstacle_offset`` to the other side (:class:`FieldParams`' defaults).
    """
    from mirrorsim.understand.repertoire import FieldParams

    f = FieldParams()
    d = goal - start
    norm = max(float(np.linalg.norm(d)), 1e-9)
    along = d / norm
    left = np.array([-along[1], along[0]])
    front = goal - min(f.obstacle_front, 0.6 * norm) * along
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', found {side!r}")
    sign = -1.0 if side == "left" else 1.0  # the obstacle on the other side
    out: Array = front + sign * f.obstacle_offset * left
    return out
