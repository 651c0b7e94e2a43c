"""Bayesian distal learning (thesis 2.3.4): plan, act, observe, re-estimate; repeat.

Each trial
1. plans the controls that track the desired outputs with the *current* forward model
   (control by inference over the horizon, :func:`mirrorsim.learn.control.plan`, the
   AICO step of 2.6.1);
2. executes them on the plant (the "world", e.g. :class:`mirrorsim.sim.msd.MassSpringDamper`)
   and observes its noisy outputs;
3. re-estimates the parameter belief from the pairs ``{u_{t-1}, y_t}`` with a pluggable
   learner, by default the single-slice learner run along the trial
   (:func:`mirrorsim.learn.single_slice.slice_learner`); the trajectory learner of 2.4
   plugs in with the same signature.

A learner is any callable ``learner(model, w_belief, controls, outputs, x0) -> Moment``
with ``controls`` (T, m) = ``u_0 .. u_{T-1}``, ``outputs`` (T, p) = ``y_1 .. y_T``
(``outputs[t]`` follows ``controls[t]``) and ``x0`` (n,) the initial state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.gaussian import Moment
from mirrorsim.learn.control import plan, slice_controls
from mirrorsim.learn.single_slice import Learner, slice_learner
from mirrorsim.models.base import ForwardModel
from mirrorsim.progress import track
from mirrorsim.sim.msd import MassSpringDamper, simulate

__all__ = ["Trial", "DistalResult", "distal_learning", "Plant"]

Array = NDArray[np.float64]

#: A plant: ``plant(controls (T, m), x0 (n,), rng) -> result`` where ``result.outputs`` is
#: (T + 1, p) (``y_0 .. y_T``) and ``result.states`` (T + 1, n), if present, the true states.
Plant = Callable[[Array, Array, np.random.Generator], Any]


class Trial(NamedTuple):
    """One trial of distal learning.

    Attributes
    ----------
    belief : Moment
        The parameter belief after learning from this trial.
    controls : ndarray, shape (T, m)
        The planned controls that were executed.
    outputs : ndarray, shape (T + 1, p)
        The observed (noisy) outputs ``y_0 .. y_T``.
    true_outputs : ndarray or None, shape (T + 1, p)
        ``C_out x_t`` of the plant's true states, where the plant reports them.
    mse : ndarray, shape (p,)
        Tracking MSE per output component over ``t = 1..T``, of the true outputs where
        known, else of the observed ones.
    mse_observed : ndarray, shape (p,)
        Tracking MSE of the observed outputs.
    """

    belief: Moment
    controls: Array
    outputs: Array
    true_outputs: Array | None
    mse: Array
    mse_observed: Array


class DistalResult(NamedTuple):
    """Result of :func:`distal_learning`.

    Attributes
    ----------
    means : ndarray, shape (n_trials + 1, s)
        Parameter means, the prior first.
    covs : ndarray, shape (n_trials + 1, s, s)
    mse : ndarray, shape (n_trials, p)
        Tracking MSE per trial and output component (see :class:`Trial`).
    trials : list of Trial
    """

    means: Array
    covs: Array
    mse: Array
    trials: list[Trial]

    @property
    def belief(self) -> Moment:
        """The final parameter belief."""
        return Moment(self.means[-1], self.covs[-1])


def _mse(y: Array, target: Array) -> Array:
    """Mean squared error per component over the steps that have a target (NaN: none)."""
    ok = ~np.isnan(target)
    sq = np.where(ok, (y - np.nan_to_num(target)) ** 2, 0.0)
    count = ok.sum(axis=0)
    return np.where(count > 0, sq.sum(axis=0) / np.maximum(count, 1), np.nan)


def _as_plant(plant: Plant | MassSpringDamper) -> Plant:
    if isinstance(plant, MassSpringDamper):
        return lambda u, x0, rng: simulate(plant, u, x0, rng)
    if not callable(plant):
        raise TypeError("plant must be a MassSpringDamper or a callable (controls, x0, rng)")
    return plant


def distal_learning(
    model: ForwardModel,
    prior: Moment,
    plant: Plant | MassSpringDamper,
    desired: ArrayLike,
    *,
    n_trials: int = 15,
    rng: np.random.Generator,
    x0: ArrayLike | None = None,
    task_cov: ArrayLike = 1e-4,
    control_metric: ArrayLike = 1e-4,
    plan_cov: ArrayLike | None = None,
    planner: Literal["horizon", "slice"] = "horizon",
    learner: Learner | None = None,
    learner_C: ArrayLike = 1e-6,
    learner_Q: ArrayLike = 0.1,
    learning_rate: ArrayLike | None = None,
    progress: bool = True,
) -> DistalResult:
    """Run Bayesian distal learning for ``n_trials`` trials.

    Parameters
    ----------
    model : ForwardModel
        The forward model whose parameters are learned (e.g.
        :func:`mirrorsim.models.linear.msd_model`).
    prior : Moment, dimension s
        Initial parameter belief ``N(w | w_hat, H^-1)``.
    plant : MassSpringDamper or callable
        The world; see :data:`Plant`.
    desired : array_like, shape (T, p)
        Desired outputs ``y*_1 .. y*_T`` (NaN: no target for that component and step).
    n_trials : int
    rng : numpy.random.Generator
        Source of the plant's noise.
    x0 : array_like, shape (n,), optional
        Initial state of every trial (zeros by default).
    task_cov : array_like, shape (p, p) or scalar
        How tightly the plan should track ``y*`` (``Qs`` of :func:`plan`).
    control_metric : array_like, shape (m, m) or scalar
        Precision of the control prior (``K``).
    plan_cov : array_like, optional
        Process-noise covariance used by the planner (``C``; zero by default).
    planner : {"horizon", "slice"}
        ``"horizon"``: control by inference over the whole trial (:func:`plan`, AICO);
        ``"slice"``: Eq. 2.19 step by step (:func:`slice_controls`, greedy), as 2.3.4
        describes it; ``plan_cov`` (or 1e-8) is its ``C`` and ``task_cov`` its ``Q``.
    learner : callable, optional
        ``learner(model, w_belief, controls, outputs, x0) -> Moment``; by default
        :func:`slice_learner` with ``learner_C`` and ``learner_Q``.
    learner_C, learner_Q : array_like
        Forward-model and output covariances of the default learner.
    learning_rate : array_like, shape (s, s) or scalar, optional
        If given, every trial starts from ``N(w | current mean, learning_rate)``: the fixed
        learning-rate matrix ``H^-1`` of 2.6.1 (the thesis uses 0.01). By default the
        posterior of one trial is the prior of the next (sequential Bayes).
    progress : bool
        Show a progress bar over trials.

    Returns
    -------
    DistalResult
    """
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, found {n_trials}")
    desired = np.atleast_2d(np.asarray(desired, dtype=float))
    T, p = desired.shape
    if p != model.output_dim:
        raise ValueError(f"desired must have {model.output_dim} columns, found {p}")
    if T < 1:
        raise ValueError("desired must have at least one step")
    n = model.state_dim
    x_init = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
    act = _as_plant(plant)
    learn = learner if learner is not None else slice_learner(learner_C, learner_Q)
    belief = prior
    means = [prior.mean]
    covs = [prior.cov]
    mses = []
    trials: list[Trial] = []
    steps = range(n_trials)
    iterator = track(steps, "distal learning") if progress else steps
    if planner not in ("horizon", "slice"):
        raise ValueError(f"planner must be 'horizon' or 'slice', found {planner!r}")
    for _ in iterator:
        if planner == "horizon":
            controls = plan(
                model, belief.mean, x_init, desired, task_cov, control_metric, C=plan_cov,
                marginals=False,
            ).controls  # fmt: skip
        else:
            controls, _ = slice_controls(
                model, belief.mean, x_init, desired, 1e-8 if plan_cov is None else plan_cov,
                task_cov, K=control_metric,
            )  # fmt: skip
        res = act(controls, x_init, rng)
        outputs = np.asarray(res.outputs, dtype=float)
        if outputs.shape != (T + 1, p):
            raise ValueError(f"plant outputs must have shape {(T + 1, p)}, found {outputs.shape}")
        states = getattr(res, "states", None)
        true_out = None
        if states is not None:
            states = np.asarray(states, dtype=float)
            if states.ndim == 2 and states.shape[1] == n:
                true_out = np.array([model.output(x) for x in states])
        mse_obs = _mse(outputs[1:], desired)
        mse = mse_obs if true_out is None else _mse(true_out[1:], desired)
        if learning_rate is not None:
            s_dim = belief.dim
            lr = np.asarray(learning_rate, dtype=float)
            belief = Moment(belief.mean, lr * np.eye(s_dim) if lr.ndim == 0 else lr)
        belief = learn(model, belief, controls, outputs[1:], x_init)
        means.append(belief.mean)
        covs.append(belief.cov)
        mses.append(mse)
        trials.append(Trial(belief, controls, outputs, true_out, mse, mse_obs))
    return DistalResult(np.array(means), np.array(covs), np.array(mses), trials)
