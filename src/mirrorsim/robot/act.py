"""The robot's verbs, carried out with its own learned model in the physics, and checked there.

Every move is planned with :func:`mirrorsim.robot.body.plan_reach` (the learned network and
message passing only) and executed by the joint servos of the MuJoCo arm; the finger is raised
while the hand travels (it passes over every object) and lowered only beside the object.

* ``touch``: raised to a point 3 cm before the object (on the line from the shoulder through
  the object's centre), lowered, then moved towards it until the finger feels a contact
  (:meth:`~mirrorsim.sim.table_world.TableWorld.finger_contact`, the touch sense; the aim is
  2.5 cm inside the seen edge, since a tall object's silhouette from above is enlarged by
  the perspective).
  Success: the finger's surface within :data:`TOUCH_TOL` of the object's (``mj_geomDistance``).
* ``push``: the same approach, then a stroke through the object's centre to 4 cm beyond it,
  away from the shoulder. Success: the object moved at least :data:`PUSH_MIN` along that
  direction.

Before it moves, the robot imagines the whole act with its model
(:func:`mirrorsim.robot.body.plan_stroke`): from which remembered pose the approach and the
straight stroke can be done. Where the learned model says the hand cannot get there (its own
predicted error above :data:`REACH_TOL` at the approach point or at the stroke's end), the
robot does not move and says so.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.robot.body import BodyModel, plan_stroke
from mirrorsim.sim.table_world import TableWorld

__all__ = [
    "HOME",
    "PUSH_MIN",
    "TOUCH_TOL",
    "REACH_TOL",
    "Outcome",
    "carry_out",
    "go_home",
]

Array = NDArray[np.float64]

#: The arm's rest posture (rad).
HOME = (0.0, 1.2, 1.2)
#: Least displacement of a pushed object along the push, m.
PUSH_MIN = 0.05
#: Largest finger-object distance that counts as a touch, m.
TOUCH_TOL = 0.02
#: Largest predicted error at a goal that the robot accepts as "I can reach it", cm.
REACH_TOL = 1.0
_FINGER_R = 0.015
_APPROACH = 0.03  # gap before the object where the finger is lowered, m
_PRESS = 0.025  # a touch aims this far inside the seen edge and stops at the first contact, m
_BEYOND = 0.04  # the push stroke ends this far past the object's centre, m
_DT = 0.04  # time per planned joint target, s

Frame = Callable[[TableWorld], None]


class Outcome(NamedTuple):
    """What happened when the robot carried out a verb.

    Attributes
    ----------
    verb : str
    done : bool
        The verb's physical check passed.
    said : str
        What the robot says about it.
    measured : dict
        ``hand_distance_m`` (touch), ``moved_m`` (push, along the push), ``reach_error_cm``
        (the hand's execution error at the approach point, seen), ``unreachable`` (True when
        the robot did not try), ``others_moved_m`` (the largest displacement of another
        object).
    """

    verb: str
    done: bool
    said: str
    measured: dict[str, Any]


def _joint_line(q0: ArrayLike, q1: ArrayLike, n: int) -> Array:
    s = np.linspace(0.0, 1.0, n + 1)[1:, None]
    return np.asarray(q0, dtype=float) + s * (
        np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
    )


def _follow(
    world: TableWorld,
    path: Array,
    lift: float,
    dt: float,
    on_step: Frame | None,
    until_touch: bool = False,
) -> None:
    for q in path:
        world.step(q, lift, dt)
        if on_step is not None:
            on_step(world)
        if until_touch and world.finger_contact():
            world.step(world.joints(), lift, 0.1)  # stop where it felt the object
            break


def _settle(world: TableWorld, lift: float, seconds: float, on_step: Frame | None) -> None:
    q = world.data.ctrl[:3].copy()
    for _ in range(max(1, round(seconds / 0.1))):
        world.step(q, lift, 0.1)
        if on_step is not None:
            on_step(world)


def go_home(world: TableWorld, on_step: Frame | None = None) -> None:
    """Raise the finger and servo back to :data:`HOME` in joint space."""
    _settle(world, 1.0, 0.3, on_step)
    _follow(world, _joint_line(world.joints(), HOME, 10), 1.0, 0.08, on_step)


def carry_out(
    world: TableWorld,
    body: BodyModel,
    verb: str,
    name: str,
    where: ArrayLike,
    radius: float,
    label: str,
    *,
    on_step: Frame | None = None,
) -> Outcome:
    """Carry out ``verb`` ("push" or "touch") on the object ``name`` seen at ``where``.

    Parameters
    ----------
    world : TableWorld
    body : BodyModel
        The learned forward kinematics (the only model of the arm used).
    verb : str
    name : str
        The body of the object (to check the outcome in the physics; not used to act).
    where : array_like, shape (2,)
        The object's position as the robot perceived it, world metres.
    radius : float
        Its perceived half width, m.
    label : str
        How the robot names it ("the small red box").
    on_step : callable, optional
        Called with the world after every servo interval (to record video frames).
    """
    if verb not in ("push", "touch"):
        raise ValueError(f"verb must be 'push' or 'touch', found {verb!r}")
    p = np.asarray(where, dtype=float)
    base = np.asarray(world.spec.base)
    d = (p - base) / np.linalg.norm(p - base)
    before = world.object_positions()
    contact = radius + _FINGER_R
    approach = world.world_to_arm(p - (contact + _APPROACH) * d)
    end = world.world_to_arm(p - (contact - _PRESS) * d if verb == "touch" else p + _BEYOND * d)
    pose, lead, stroke = plan_stroke(body, approach, end, world.chain, tol=REACH_TOL)
    measured: dict[str, Any] = {"unreachable": False}
    if not (lead.ok and stroke.ok):
        short = max(lead.goal_error, stroke.goal_error)
        measured.update(unreachable=True, model_error_cm=round(short, 2))
        return Outcome(
            verb,
            False,
            f"I cannot reach {label}: my hand would stay {short:.0f} cm short of it.",
            measured,
        )
    _follow(world, _joint_line(world.joints(), pose, 12), 1.0, 0.08, on_step)
    _follow(world, lead.q, 1.0, _DT, on_step)
    measured["reach_error_cm"] = round(float(np.linalg.norm(world.hand_arm() - approach)), 3)
    _settle(world, 0.0, 0.5, on_step)
    _follow(world, stroke.q, 0.0, 0.06, on_step, until_touch=verb == "touch")
    _settle(world, 0.0, 0.2, on_step)
    if verb == "touch":
        dist = world.finger_distance(name)
        measured["hand_distance_m"] = round(dist, 4)
        done = dist <= TOUCH_TOL
        said = (
            f"I touched {label}."
            if done
            else f"I tried to touch {label}, but my hand stayed {100 * dist:.1f} cm away."
        )
    go_home(world, on_step)
    after = world.object_positions()
    others = [float(np.linalg.norm(after[k] - before[k])) for k in before if k != name]
    measured["others_moved_m"] = round(max(others, default=0.0), 4)
    if verb == "push":
        moved = float((after[name] - before[name]) @ d)
        measured["moved_m"] = round(moved, 4)
        done = moved >= PUSH_MIN
        said = (
            f"I pushed {label} {100 * moved:.0f} cm away from me."
            if done
            else f"I tried to push {label}, but it moved only {100 * moved:.1f} cm away from me."
        )
    return Outcome(verb, bool(done), said, measured)
