"""The robot's own body model: babbling in the table world, then reaching with what it learned.

**Babbling** (thesis 2.6.2). The arm is put at joint configurations drawn uniformly from its
limits (kinematically, as :func:`mirrorsim.learn.babbling.babble` does on the bare arm); at
each it feels its joints and sees its hand. With ``seeing="camera"`` (the default) it
*watches* its hand: MuJoCo renders the body camera
(:data:`~mirrorsim.sim.table_world.BODY_CAMERA`, which sees the arm's whole reachable
workspace; ``camera="overhead"``: the table's view, which sees about half of it) at the
pose and :func:`mirrorsim.robot.see.see_robot_hand` finds the white finger in the image (the
bare table rendered once as the background) to a fraction of a pixel, back-projected to the
finger's top, whose height the robot feels in its slide joint. Poses where the finger is
lost (out of the camera's view, or too little of it seen) are dropped and counted
(:attr:`BodyModel.lost`). With ``seeing="simulator"`` the finger tip's site is read from the
simulator, a stand-in for seeing (docs/robot.md, Measured: "Session 6"). The chapter-2 learner
(:func:`mirrorsim.learn.kinematics.fit_forward_kinematics`, 50 sigmoid units, iterated
Bayesian MAP updates) fits the forward kinematics ``x = g(q)`` in the arm's frame (cm) to the
seen (or read) positions; its error is measured against the simulator's truth on held-out
configurations the learner never saw: all of them, and those whose finger is in the
overhead camera's view.

**Reaching** (thesis Fig. 2.4). A straight hand path from where the model believes the hand
is to the goal, and the joint path from :func:`mirrorsim.learn.kinematics.infer_joint_trajectory`
(forward-backward Gaussian message passing with the learned network as the only model of the
arm, joint limits as factors). The model's own error at the goal says whether the goal is in
reach: the robot knows it cannot get there before it tries.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.robot.see import VIEW, see_robot_hand
from mirrorsim.sim.table_world import BODY_CAMERA, BODY_VIEW, CAMERAS, TableWorld

__all__ = [
    "HIDDEN",
    "SEEING",
    "Babbled",
    "BodyModel",
    "Reach",
    "babble",
    "learn_body",
    "plan_reach",
    "plan_stroke",
]

Array = NDArray[np.float64]

#: Sigmoid units of the forward-kinematics network (the thesis's 50).
HIDDEN = 50
#: How the babbling robot knows where its hand is: watched in the camera image, or read.
SEEING = ("camera", "simulator")
#: Height of the finger's top above the table at slide 0, m (the finger seen from above).
_FINGER_TOP = 0.155


class BodyModel(NamedTuple):
    """The learned forward kinematics.

    Attributes
    ----------
    spec : NetworkSpec
    weights : ndarray, shape (spec.n_params,)
    train_rms, heldout_rms : float
        RMS Cartesian error (cm) on the babbled samples and on held-out configurations.
    n_babble, n_heldout, n_iter : int
        ``n_babble`` poses babbled (seen or lost).
    seconds : float
        CPU seconds of babbling and learning.
    memory : ndarray, shape (n_seen, 3)
        The babbled configurations whose hand was seen: the poses the robot remembers.
    seeing : str
        One of :data:`SEEING`.
    lost : tuple of str
        One ``"pose k: why"`` for each babbled pose whose hand was not seen (dropped).
    heldout_view_rms : float
        RMS error (cm) on the held-out configurations whose finger is in the overhead
        camera's view (where the objects are seen).
    n_heldout_view : int
        How many of the held-out configurations that is.
    camera : str
        The camera the hand was watched in (one of
        :data:`~mirrorsim.sim.table_world.CAMERAS`; ``seeing="camera"`` only).
    """

    spec: object
    weights: Array
    train_rms: float
    heldout_rms: float
    n_babble: int
    n_heldout: int
    n_iter: int
    seconds: float
    memory: Array
    seeing: str = "camera"
    lost: tuple[str, ...] = ()
    heldout_view_rms: float = float("nan")
    n_heldout_view: int = 0
    camera: str = BODY_CAMERA

    def summary(self) -> dict[str, object]:
        """The body as the report gives it: errors (cm), counts, how the hand was seen."""
        from collections import Counter

        why = Counter(w.split(": ", 1)[1] for w in self.lost)
        seen = self.n_babble - len(self.lost)
        vision = (
            f"finger seen in the {self.camera} camera's image (robot/see.py) at {seen} of "
            f"{self.n_babble} poses, {len(self.lost)} lost and dropped; held-out RMS "
            f"{self.heldout_view_rms:.4f} cm where the finger is in the overhead view"
            if self.seeing == "camera"
            else "hand site read from the simulator (a stand-in for seeing the hand)"
        )
        return {
            "fk_rms_heldout_cm": self.heldout_rms,
            "fk_rms_heldout_in_view_cm": (
                None if np.isnan(self.heldout_view_rms) else self.heldout_view_rms
            ),
            "fk_rms_train_cm": self.train_rms,
            "babbled": self.n_babble,
            "seen": seen,
            "lost": len(self.lost),
            "lost_why": dict(sorted(why.items())),
            "heldout": self.n_heldout,
            "heldout_in_view": self.n_heldout_view,
            "iterations": self.n_iter,
            "seeing": self.seeing,
            "camera": self.camera if self.seeing == "camera" else None,
            "vision": vision,
        }

    def output(self, q: ArrayLike) -> Array:
        from mirrorsim.models.network import forward

        return forward(self.spec, self.weights, q)

    def jacobian(self, q: ArrayLike) -> Array:
        from mirrorsim.models.network import jac_input

        return jac_input(self.spec, self.weights, q)


class Babbled(NamedTuple):
    """What babbling gave: the poses felt, where the hand was seen there, the poses lost.

    Attributes
    ----------
    q : ndarray, shape (n_seen, 3)
        Joint angles of the poses whose hand was seen.
    x : ndarray, shape (n_seen, 2)
        Where the hand was seen (or read), arm frame, cm.
    lost : tuple of str
        ``"pose k: why"`` for each pose (index into the ``n`` babbled) whose hand was lost.
    """

    q: Array
    x: Array
    lost: tuple[str, ...]


def _check_seeing(seeing: str, camera: str = BODY_CAMERA) -> None:
    if seeing not in SEEING:
        raise ValueError(f"seeing must be one of {SEEING}, found {seeing!r}")
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, found {camera!r}")


def _view(camera: str, view: tuple[int, int] | None) -> tuple[int, int]:
    """The image size: as given, else the body camera's or the overhead one's."""
    if view is not None:
        return (int(view[0]), int(view[1]))
    return BODY_VIEW if camera == BODY_CAMERA else VIEW


def babble(
    world: TableWorld,
    n: int,
    rng: np.random.Generator,
    *,
    seeing: str = "camera",
    view: tuple[int, int] | None = None,
    camera: str = BODY_CAMERA,
) -> Babbled:
    """``n`` random configurations and where the hand was seen there (arm frame, cm).

    Parameters
    ----------
    world : TableWorld
        Its arm is put at each pose kinematically, then back where it was.
    n : int
        Poses to babble, >= 1.
    rng : numpy.random.Generator
    seeing : {"camera", "simulator"}
        ``"camera"`` (the default): the finger is watched in ``camera``'s image rendered at each pose
        (:func:`~mirrorsim.robot.see.see_robot_hand`), poses where it is lost are dropped;
        ``"simulator"``: the hand's site is read (nothing is lost).
    view : (int, int), optional
        Image width and height, pixels (``"camera"`` only); by default
        :data:`~mirrorsim.sim.table_world.BODY_VIEW` for the body camera,
        :data:`~mirrorsim.robot.see.VIEW` for the overhead one.
    camera : str
        ``"body"`` (:data:`~mirrorsim.sim.table_world.BODY_CAMERA`, the default: it sees the
        arm's whole workspace) or ``"overhead"`` (the table's view: the finger is out of it
        at about half the poses).

    Returns
    -------
    Babbled
        ``q`` (n_seen, 3), ``x`` (n_seen, 2), ``lost`` (n - n_seen entries).
    """
    from mirrorsim.models.kinematics import sample_configurations

    if n < 1:
        raise ValueError(f"babble needs n >= 1, found {n}")
    _check_seeing(seeing, camera)
    view = _view(camera, view)
    q = sample_configurations(world.chain, n, rng)
    keep = world.joints()
    if seeing == "simulator":
        x = np.array([world.pose_kinematic(qk) for qk in q])
        world.pose_kinematic(keep)
        return Babbled(q, x, ())
    background = world.render(width=view[0], height=view[1], robot=False, camera=camera)
    lift = float(world.data.joint("lift").qpos[0])  # felt in the slide joint
    seen, xs, lost = [], [], []
    for k, qk in enumerate(q):
        world.pose_kinematic(qk)
        s = see_robot_hand(world, lift, view=view, background=background, camera=camera)
        if s.xy is None:
            lost.append(f"pose {k}: {s.why}")
        else:
            seen.append(k)
            xs.append(world.world_to_arm(s.xy))
    world.pose_kinematic(keep)
    return Babbled(q[seen], np.array(xs).reshape(-1, 2), tuple(lost))


def _in_view(world: TableWorld, x_cm: Array, view: tuple[int, int]) -> NDArray[np.bool_]:
    """Whether the finger's top at hand positions ``x_cm`` (arm frame) projects into the image."""
    z = _FINGER_TOP + float(world.data.joint("lift").qpos[0])
    xy = world.arm_to_world(x_cm)
    uv = world.table_to_pixel(np.concatenate([xy, np.full((len(xy), 1), z)], axis=1), *view)
    inside: NDArray[np.bool_] = np.all((uv >= 0) & (uv < np.asarray(view)), axis=1)
    return inside


def learn_body(
    world: TableWorld,
    rng: np.random.Generator,
    *,
    n_babble: int = 500,
    n_heldout: int = 500,
    max_iter: int = 20,
    target_rms: float = 0.003,
    seeing: str = "camera",
    view: tuple[int, int] | None = None,
    camera: str = BODY_CAMERA,
) -> BodyModel:
    """Babble, learn the forward kinematics, and measure it on held-out configurations.

    Parameters
    ----------
    world : TableWorld
    rng : numpy.random.Generator
        The babbling poses, the network's initial weights and the held-out poses.
    n_babble, n_heldout : int
        Poses babbled (seen or lost) and held-out configurations.
    max_iter, target_rms : int, float
        The learner's stopping rule (:class:`~mirrorsim.learn.kinematics.LearnerConfig`).
    seeing : {"camera", "simulator"}
        How the hand is known while babbling (:func:`babble`; the camera by default). The held-out error is always
        against the simulator's truth, over all held-out poses and over those whose finger
        is in the overhead camera's :data:`~mirrorsim.robot.see.VIEW`.
    view : (int, int), optional
        Image width and height, pixels (:func:`babble`).
    camera : str
        The camera the hand is watched in (:func:`babble`).

    Returns
    -------
    BodyModel

    Raises
    ------
    ValueError
        ``seeing`` is not one of :data:`SEEING` or ``camera`` not one of
        :data:`~mirrorsim.sim.table_world.CAMERAS`.
    RuntimeError
        The hand was seen at fewer than ``2 * HIDDEN`` poses (too few to learn from).
    """
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics, rms_error
    from mirrorsim.models.network import NetworkSpec, init_weights

    _check_seeing(seeing, camera)
    c0 = time.process_time()
    b = babble(world, n_babble, rng, seeing=seeing, view=view, camera=camera)
    if len(b.q) < 2 * HIDDEN:
        raise RuntimeError(
            f"babbling saw the hand at {len(b.q)} of {n_babble} poses, fewer than "
            f"{2 * HIDDEN} to learn from (lost: {b.lost[:3]} ...)"
        )
    spec = NetworkSpec(world.chain.n_joints, (HIDDEN,), 2)
    w0 = init_weights(spec, rng, scale=0.5)
    fit = fit_forward_kinematics(
        spec, b.q, b.x, w0, LearnerConfig(max_iter=max_iter, target_rms=target_rms)
    )
    w = fit.belief.mean
    seconds = time.process_time() - c0
    # the simulator's truth, for the error only
    qh, xh, _ = babble(world, n_heldout, rng, seeing="simulator")
    inside = _in_view(world, xh, VIEW)
    return BodyModel(
        spec,
        w,
        float(fit.rms[-1]),
        rms_error(spec, w, qh, xh),
        n_babble,
        n_heldout,
        int(fit.n_iter),
        seconds,
        b.q,
        seeing,
        b.lost,
        rms_error(spec, w, qh[inside], xh[inside]) if inside.any() else float("nan"),
        int(inside.sum()),
        camera,
    )


class Reach(NamedTuple):
    """A planned reach.

    Attributes
    ----------
    q : ndarray, shape (T, 3)
        Joint path (inside the limits).
    predicted : ndarray, shape (T, 2)
        Where the learned model says the hand will be, arm frame, cm.
    goal_error : float
        The model's distance from the last predicted hand position to the goal, cm.
    ok : bool
        ``goal_error <= tol``: the model believes it can get there.
    """

    q: Array
    predicted: Array
    goal_error: float
    ok: bool


def plan_reach(
    body: BodyModel,
    q0: ArrayLike,
    goal_cm: ArrayLike,
    chain,
    *,
    steps: int = 20,
    tol: float = 1.0,
    iterations: int = 12,
    via_memory: bool = False,
) -> Reach:
    """The joint path that moves the hand in a straight line from ``g(q0)`` to ``goal_cm``.

    With ``via_memory`` the hand need not move straight: the arm first moves in joint space
    to the remembered babbling pose whose predicted hand (by the learned model) is nearest
    the goal, then straight from there (half the steps each). Straight lines from far away
    run into the joint limits (the elbows bend one way) and the message passing stops in a
    local optimum on about 12 % of reachable goals from the rest posture; from the nearest
    remembered pose on none of 200 (seed 0).
    """
    from mirrorsim.learn.kinematics import InverseConfig, infer_joint_trajectory

    q0 = np.asarray(q0, dtype=float)
    goal = np.asarray(goal_cm, dtype=float)
    lead = np.zeros((0, q0.size))
    if via_memory:
        k = int(np.argmin(np.linalg.norm(body.output(body.memory) - goal, axis=1)))
        n_lead = steps // 2
        s = np.linspace(0.0, 1.0, n_lead + 1)[1:, None]
        lead = q0 + s * (body.memory[k] - q0)
        q0, steps = lead[-1], steps - n_lead
    start = body.output(q0)
    s = np.linspace(0.0, 1.0, steps + 1)[1:, None]
    targets = start + s * (goal - start)
    res = infer_joint_trajectory(
        body.output,
        body.jacobian,
        targets,
        q0,
        chain,
        InverseConfig(iterations=iterations, task_var=0.01, joint_var=0.01),
    )
    path = np.concatenate([lead, res.q])
    pred = body.output(path)
    err = float(np.linalg.norm(pred[-1] - goal))
    return Reach(path, pred, err, bool(err <= tol))


def plan_stroke(
    body: BodyModel,
    start_cm: ArrayLike,
    goal_cm: ArrayLike,
    chain,
    *,
    steps: int = 25,
    tol: float = 1.0,
    tries: int = 8,
) -> tuple[Array, Reach, Reach]:
    """Imagine a straight stroke ``start -> goal`` before moving: where to start it from.

    For each of the ``tries`` remembered babbling poses whose predicted hand is nearest the
    start, the learned model plans a short reach from the pose to ``start`` and then the
    straight stroke; the first pair that the model believes ends within ``tol`` of both
    points is returned (else the one with the smallest stroke error). The elbows bend one
    way, so which branch of the arm begins the stroke decides whether it can be done.

    Returns
    -------
    pose : ndarray, shape (3,)
        The remembered pose to move to first (in joint space, finger raised).
    lead : Reach
        From ``pose`` to ``start``.
    stroke : Reach
        From the end of ``lead`` to ``goal``, the hand in a straight line.
    """
    start = np.asarray(start_cm, dtype=float)
    goal = np.asarray(goal_cm, dtype=float)
    d = np.linalg.norm(body.output(body.memory) - start, axis=1)
    best = None
    for k in np.argsort(d)[: int(tries)]:
        pose = body.memory[k]
        lead = plan_reach(body, pose, start, chain, steps=8, tol=tol)
        stroke = plan_reach(body, lead.q[-1], goal, chain, steps=steps, tol=tol)
        if lead.ok and stroke.ok:
            return pose, lead, stroke
        if best is None or stroke.goal_error + lead.goal_error < best[3]:
            best = (pose, lead, stroke, stroke.goal_error + lead.goal_error)
    assert best is not None
    return best[0], best[1], best[2]
