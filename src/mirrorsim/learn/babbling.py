"""Motor babbling: the arm moves to random joint configurations, sees its hand, and learns.

The robot's own forward kinematics (thesis 2.6.2) is learned from what it sees of itself:
joint configurations drawn uniformly from the joint limits ``[-pi/2, pi/2] x [0, pi] x
[0, pi]``, the MuJoCo arm (:mod:`mirrorsim.sim.arm`) put in each and its end-effector site
read (:func:`babble`); a network of one layer of :data:`HIDDEN` sigmoid units fitted by the
iterated Bayesian MAP update of :func:`mirrorsim.learn.kinematics.fit_forward_kinematics`
(:func:`learn_arm`). Used by the experiments ``arm-kinematics`` and ``arm-inverse``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HIDDEN", "TARGET_RMS", "babble", "learn_arm"]

#: Sigmoid units of the forward-kinematics network (the thesis's 50).
HIDDEN = 50
#: RMS error the thesis's learner reaches, cm.
TARGET_RMS = 0.01


def babble(n: int, rng: np.random.Generator):
    """``n`` random joint configurations and the MuJoCo arm's end-effector positions there.

    Returns
    -------
    q : ndarray, shape (n, 3)
    x : ndarray, shape (n, 2), cm
    sim : ArmSim
    """
    from mirrorsim.models.kinematics import THESIS_ARM, sample_configurations
    from mirrorsim.sim.arm import ArmSim

    sim = ArmSim()
    q = sample_configurations(THESIS_ARM, n, rng)
    return q, sim.forward_kinematics(q), sim


def learn_arm(
    seed: int, n_train: int, max_iter: int, *, separable: bool = True, target_rms: float = 0.0
):
    """Train the network on ``n_train`` babbled samples: returns (spec, fit, q, x, rng, w0)."""
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics
    from mirrorsim.models.network import NetworkSpec, init_weights

    rng = np.random.default_rng(seed)
    q, x, _ = babble(n_train, rng)
    spec = NetworkSpec(3, (HIDDEN,), 2)
    w0 = init_weights(spec, rng, scale=0.5)
    cfg = LearnerConfig(max_iter=max_iter, target_rms=target_rms, separable=separable)
    fit = fit_forward_kinematics(spec, q, x, w0, cfg)
    return spec, fit, q, x, rng, w0
