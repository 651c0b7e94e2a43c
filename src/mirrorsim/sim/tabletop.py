"""The reaching table top of thesis Fig. 3.3: cups with handles, obstacles, a start.

The demonstrator's hand starts at ``start`` and reaches for one of the target objects
(coffee cups) on the table. An *imaginary obstacle* sits in front of each object (between
it and the start, thesis 3.4.2), so that an approach from the left or from the right must
pass beside it: the side approaches go through a via point left or right of the obstacle,
the straight approach goes through it (it is imaginary: it only shapes the repertoire).

Coordinates are metres on the table plane, ``x`` to the demonstrator's right and ``y``
away from the demonstrator; "left" is ``-x``. The same geometry works in 3-D
(``position`` of length 3; via points are offset in ``x`` and ``y`` only).

A scene is written as the SCENE.json of issue #3::

    {"start": [x, y],
     "targets": [{"id": "cup-A", "position": [x, y], "handle": "left" | "right" | "none"}, ...],
     "actions": ["approach-from-left", "approach-straight", "approach-from-right", "stop", "down"],
     "prior": {"targets": {"cup-A": 0.8, ...}, "actions": {"approach-from-right": 0.9, ...}}}

``actions`` and ``prior`` are optional (defaults: all five actions, uniform prior). The
prior's numbers are probabilities (unlisted ids share the rest). :meth:`Scene.to_dict` writes
the file; the one reader is :func:`mirrorsim.understand.io.read_scene` (``sim/`` imports no
wing, so the reading is done there), and :func:`mirrorsim.understand.io.tabletop_scene` turns
what it reads into this module's :class:`Scene`.

Seeded factories build the scenes of the experiments: :func:`thesis_scene` (the two
cups of Fig. 3.3), :func:`simple_scene` (two targets at random places, like the 'simple'
recordings of 3.4.1), :func:`complex_scene` (three to five targets, the 'complex' group).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACTIONS",
    "APPROACHES",
    "HANDLES",
    "DT",
    "SCENARIO_STEPS",
    "Geometry",
    "Target",
    "Scene",
    "obstacle_center",
    "via_point",
    "make_from_registry",
    "action_labels",
    "thesis_scene",
    "simple_scene",
    "complex_scene",
    "large_scene",
    "SCENES",
    "make_scene",
]

Array = NDArray[np.float64]

#: The approach actions instantiated for every target (thesis Fig. 3.3: 1-3 and 4-6).
APPROACHES: tuple[str, ...] = ("approach-from-left", "approach-straight", "approach-from-right")
#: The whole default repertoire: the approaches plus *stop* and *down* (return to start).
ACTIONS: tuple[str, ...] = (*APPROACHES, "stop", "down")
HANDLES: tuple[str, ...] = ("left", "right", "none")
#: Frame period of the recordings, s (25 fps, thesis 3.4.1).
DT: float = 0.04
#: Length of a simulated demonstration in the context experiments (thesis 3.4.2).
SCENARIO_STEPS: int = 250


@dataclass(frozen=True)
class Geometry:
    """Sizes of the table top, metres.

    Attributes
    ----------
    obstacle_distance : float
        Distance of the imaginary obstacle's centre from the object, towards the start.
    obstacle_radius : float
    via_lateral : float
        Sideways offset of a side approach's via point from the obstacle's centre.
    """

    obstacle_distance: float = 0.10
    obstacle_radius: float = 0.04
    via_lateral: float = 0.09


@dataclass(frozen=True)
class Target:
    """A target object (a cup).

    Attributes
    ----------
    id : str
    position : ndarray, shape (d,)
    handle : {"left", "right", "none"}
        The side of its handle: the affordance that makes that approach likelier.
    """

    id: str
    position: Array
    handle: str = "none"

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "position": [float(v) for v in self.position], "handle": self.handle}


@dataclass(frozen=True)
class Scene:
    """A table top: where the hand starts, the targets, the repertoire and the prior.

    Attributes
    ----------
    start : ndarray, shape (d,)
    targets : tuple of Target
    actions : tuple of str
        Subset of :data:`ACTIONS`.
    prior_targets : dict or None
        Prior probability per target id (unlisted ids share the rest); None = uniform.
    prior_actions : dict or None
        Prior probability per action name (unlisted actions share the rest); None = uniform.
    geometry : Geometry
    """

    start: Array
    targets: tuple[Target, ...]
    actions: tuple[str, ...] = ACTIONS
    prior_targets: Mapping[str, float] | None = None
    prior_actions: Mapping[str, float] | None = None
    geometry: Geometry = field(default_factory=Geometry)

    @property
    def dim(self) -> int:
        return int(self.start.shape[0])

    def target(self, target_id: str) -> Target:
        for t in self.targets:
            if t.id == target_id:
                return t
        raise KeyError(target_id)

    def with_prior(
        self,
        targets: Mapping[str, float] | None = None,
        actions: Mapping[str, float] | None = None,
    ) -> Scene:
        """A copy with another prior (None = uniform)."""
        return Scene(self.start, self.targets, self.actions, targets, actions, self.geometry)

    def affordance_prior(self, weight: float = 0.9) -> Scene:
        """A copy whose action prior follows the handles (thesis Simulation 1).

        When every target's handle points the same way, the matching approach gets
        ``weight`` and the other two approaches share ``1 - weight``; with mixed handles
        the prior over actions stays uniform (a per-target prior needs the repertoire's
        ``p(i | c)``, which :func:`action_prior_table` gives).
        """
        sides = {t.handle for t in self.targets}
        if len(sides) == 1 and sides != {"none"}:
            side = sides.pop()
            match = f"approach-from-{side}"
            others = [a for a in APPROACHES if a != match]
            acts = {match: weight, **{a: (1.0 - weight) / len(others) for a in others}}
            return self.with_prior(self.prior_targets, acts)
        return self

    def to_dict(self) -> dict[str, Any]:
        """The SCENE.json dictionary."""
        d: dict[str, Any] = {
            "start": [float(v) for v in self.start],
            "targets": [t.to_dict() for t in self.targets],
            "actions": list(self.actions),
        }
        prior: dict[str, Any] = {}
        if self.prior_targets is not None:
            prior["targets"] = {k: float(v) for k, v in self.prior_targets.items()}
        if self.prior_actions is not None:
            prior["actions"] = {k: float(v) for k, v in self.prior_actions.items()}
        if prior:
            d["prior"] = prior
        return d


def obstacle_center(scene: Scene, target: Target) -> Array:
    """Centre of the imaginary obstacle in front of ``target`` (towards the start)."""
    p = np.asarray(target.position, dtype=float)
    s = np.asarray(scene.start, dtype=float)
    v = s - p
    v[2:] = 0.0
    n = np.linalg.norm(v)
    if n < 1e-9:
        return p.copy()
    return p + scene.geometry.obstacle_distance * v / n


def via_point(scene: Scene, target: Target, action: str) -> Array | None:
    """The via point of an approach, or None for the straight approach.

    The via point lies beside the obstacle, ``via_lateral`` to the left (``-x`` when
    the target is straight ahead) or to the right of its centre, perpendicular to the
    start-to-object line.
    """
    if action == "approach-straight":
        return None
    if action not in ("approach-from-left", "approach-from-right"):
        raise ValueError(f"no via point for action {action!r}")
    c = obstacle_center(scene, target)
    fwd = np.asarray(target.position, dtype=float) - np.asarray(scene.start, dtype=float)
    fwd[2:] = 0.0
    n = np.linalg.norm(fwd[:2])
    fwd2 = fwd[:2] / n if n > 1e-9 else np.array([0.0, 1.0])
    right = np.zeros_like(c)
    right[:2] = [fwd2[1], -fwd2[0]]  # forward rotated clockwise: +x when forward is +y
    sign = -1.0 if action == "approach-from-left" else 1.0
    return c + sign * scene.geometry.via_lateral * right


def action_labels(scene: Scene) -> list[str]:
    """The labels of the scene's internal models: ``"<target id>/<action>"``, ``stop``, ``down``."""
    labels = [f"{t.id}/{a}" for t in scene.targets for a in APPROACHES if a in scene.actions]
    labels += [a for a in ("stop", "down") if a in scene.actions]
    return labels


# ----------------------------------------------------------------------------- factories


def thesis_scene(handles: tuple[str, str] = ("right", "right")) -> Scene:
    """The two coffee cups of Fig. 3.3: cup-A on the left, cup-B on the right."""
    return Scene(
        start=np.array([0.0, 0.0]),
        targets=(
            Target("cup-A", np.array([-0.15, 0.40]), handles[0]),
            Target("cup-B", np.array([0.15, 0.40]), handles[1]),
        ),
    )


def _place_targets(rng: np.random.Generator, n: int, min_sep: float = 0.13) -> list[Array]:
    """``n`` positions on the far half of the table, at least ``min_sep`` apart."""
    for _ in range(1000):
        pts: list[Array] = []
        for _ in range(200 * n):
            if len(pts) == n:
                break
            r = rng.uniform(0.30, 0.48)
            ang = rng.uniform(-np.pi / 3, np.pi / 3)  # from straight ahead
            p = np.array([r * np.sin(ang), r * np.cos(ang)])
            if all(np.linalg.norm(p - q) >= min_sep for q in pts):
                pts.append(p)
        if len(pts) == n:
            return sorted(pts, key=lambda p: p[0])
    raise RuntimeError(f"could not place {n} targets")  # pragma: no cover


def simple_scene(rng: np.random.Generator) -> Scene:
    """Two cups at random places with random handles ('simple' group of 3.4.1)."""
    pts = _place_targets(rng, 2, min_sep=0.2)
    handles = rng.choice(HANDLES, size=2)
    return Scene(
        np.zeros(2),
        tuple(Target(f"cup-{'AB'[k]}", pts[k], str(handles[k])) for k in range(2)),
    )


def complex_scene(rng: np.random.Generator, n_targets: int | None = None) -> Scene:
    """Three to five cups ('complex' group of 3.4.1: up to five targets)."""
    n = int(rng.integers(3, 6)) if n_targets is None else int(n_targets)
    if not 1 <= n <= 5:
        raise ValueError(f"a complex scene has 1 to 5 targets, asked for {n}")
    pts = _place_targets(rng, n)
    handles = rng.choice(HANDLES, size=n)
    return Scene(
        np.zeros(2),
        tuple(Target(f"cup-{'ABCDE'[k]}", pts[k], str(handles[k])) for k in range(n)),
    )


def large_scene(rng: np.random.Generator, n_targets: int) -> Scene:
    """``n_targets`` objects scattered over a wide table (the scale experiment: 200 x 5 models).

    Positions are uniform in a 1.6 m x 0.9 m area in front of the start, without a
    minimum separation (a cluttered shelf rather than a tidy table).
    """
    xs = rng.uniform(-0.8, 0.8, size=n_targets)
    ys = rng.uniform(0.25, 1.15, size=n_targets)
    handles = rng.choice(HANDLES, size=n_targets)
    return Scene(
        np.zeros(2),
        tuple(
            Target(f"obj-{k:03d}", np.array([xs[k], ys[k]]), str(handles[k]))
            for k in range(n_targets)
        ),
    )


_Made = TypeVar("_Made")

#: Seeded scene factories by name (contract-tested in ``tests/sim/test_tabletop.py``).
SCENES = {
    "thesis": lambda rng: thesis_scene(),
    "simple": simple_scene,
    "complex": complex_scene,
}


def make_from_registry(
    registry: Mapping[str, Callable[[np.random.Generator], _Made]],
    kind: str,
    name: str,
    rng: np.random.Generator,
) -> _Made:
    """Call the seeded factory ``name`` of ``registry`` with ``rng`` (scenes, scenarios).

    Raises
    ------
    ValueError
        ``unknown <kind> 'name'; expected one of ...`` for a name not in the registry.
    """
    try:
        factory = registry[name]
    except KeyError:
        raise ValueError(
            f"unknown {kind} {name!r}; expected one of {', '.join(registry)}"
        ) from None
    return factory(rng)


def make_scene(name: str, rng: np.random.Generator) -> Scene:
    """Build the scene ``name`` of :data:`SCENES` with ``rng``."""
    return make_from_registry(SCENES, "scene", name, rng)
