"""The robot's own body model: babbling in the table world, then reaching with what it learned.

**Babbling** (thesis 2.6.2). The arm is put at joint configurations drawn uniformly from its
limits (kinematically, as :func:`mirrorsim.learn.babbling.babble` does on the bare arm); at
each it feels its joints and sees its hand. *Seeing* is a stand-in: the finger tip's site
position is read from the simulator, not found in the camera image. The chapter-2 learner
(:func:`mirrorsim.learn.kinematics.fit_forward_kinematics`, 50 sigmoid units, iterated
Bayesian MAP updates) fits the forward kinematics ``x = g(q)`` in the arm's frame (cm); its
error is measured on held-out configurations the learner never saw.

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

from mirrorsim.sim.table_world import TableWorld

__all__ = ["HIDDEN", "BodyModel", "Reach", "babble", "learn_body", "plan_reach", "plan_stroke"]

Array = NDArray[np.float64]

#: Sigmoid units of the forward-kinematics network (the thesis's 50).
HIDDEN = 50


class BodyModel(NamedTuple):
    """The learned forward kinematics.

    Attributes
    ----------
    spec : NetworkSpec
    weights : ndarray, shape (spec.n_params,)
    train_rms, heldout_rms : float
        RMS Cartesian error (cm) on the babbled samples and on held-out configurations.
    n_babble, n_heldout, n_iter : int
    seconds : float
        CPU seconds of babbling and learning.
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
    """The babbled configurations, shape (n_babble, 3): the poses the robot remembers."""

    def output(self, q: ArrayLike) -> Array:
        from mirrorsim.models.network import forward

        return forward(self.spec, self.weights, q)

    def jacobian(self, q: ArrayLike) -> Array:
        from mirrorsim.models.network import jac_input

        return jac_input(self.spec, self.weights, q)


def babble(world: TableWorld, n: int, rng: np.random.Generator) -> tuple[Array, Array]:
    """``n`` random configurations and where the hand was there (arm frame, cm).

    Returns
    -------
    q : ndarray, shape (n, 3)
    x : ndarray, shape (n, 2)
    """
    from mirrorsim.models.kinematics import sample_configurations

    if n < 1:
        raise ValueError(f"babble needs n >= 1, found {n}")
    q = sample_configurations(world.chain, n, rng)
    keep = world.joints()
    x = np.array([world.pose_kinematic(qk) for qk in q])
    world.pose_kinematic(keep)
    return q, x


def learn_body(
    world: TableWorld,
    rng: np.random.Generator,
    *,
    n_babble: int = 500,
    n_heldout: int = 500,
    max_iter: int = 20,
    target_rms: float = 0.003,
) -> BodyModel:
    """Babble, learn the forward kinematics, and measure it on held-out configurations."""
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics, rms_error
    from mirrorsim.models.network import NetworkSpec, init_weights

    c0 = time.process_time()
    q, x = babble(world, n_babble, rng)
    spec = NetworkSpec(world.chain.n_joints, (HIDDEN,), 2)
    w0 = init_weights(spec, rng, scale=0.5)
    fit = fit_forward_kinematics(
        spec, q, x, w0, LearnerConfig(max_iter=max_iter, target_rms=target_rms)
    )
    w = fit.belief.mean
    qh, xh = babble(world, n_heldout, rng)
    return BodyModel(
        spec,
        w,
        float(fit.rms[-1]),
        rms_error(spec, w, qh, xh),
        n_babble,
        n_heldout,
        int(fit.n_iter),
        time.process_time() - c0,
        q,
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
