"""Single time-slice learning of a forward model's parameters (thesis 2.3.1 and 2.3.3).

From one training triple ``(x_{t-1}, u_{t-1}, y_t)`` and a Gaussian parameter prior
``P(w) = N(w | w_hat, H^-1)`` (Eq. 2.9, ``H`` the *learning-rate* matrix), the forward model
``N(x_t | f(x_{t-1}, u_{t-1}, w), C)`` (Eq. 2.7) and the output model
``N(y_t | g(x_t), Q)`` (Eq. 2.8) give, after linearising ``f`` in ``w`` and ``g`` in ``x``,
a Gaussian posterior over ``w``::

    J  = J_g J_f                      A = J_g C J_g^T + Q
    w_MAP = w_hat + (J^T A^-1 J + H)^-1 J^T A^-1 (y_t - y_hat_t)          (Eq. 2.10)
          = w_hat + J# (y_t - y_hat_t),   J# = H^-1 J^T (J H^-1 J^T + A)^-1  (Eq. 2.11-2.12)
    cov   = (J^T A^-1 J + H)^-1

This is one Kalman measurement update of ``w`` with observation matrix ``J`` and noise
``A``, so it is computed by :func:`mirrorsim.gaussian.condition_linear` ("moment" form,
Eq. 2.12), or, where the prior precision ``H`` may be singular (the Gauss-Newton limit
``H = 0``), by a Cholesky solve of the normal equations ("information" form, Eq. 2.10).

Two linearisations of ``f`` are offered (2.3.1):

* ``"delta"``: ``f ≈ x_hat_t + J_f (w - w_hat)`` gives Eq. 2.10 / 2.12;
* ``"absolute"``: ``f ≈ x_hat_t + J_f w`` gives Eq. 2.14,
  ``w_MAP = (I - J# J) w_hat + J# (y_t - y_hat_t)``. Note that with ``x_hat_t`` the
  prediction at ``w_hat``, this form counts ``J_f w_hat`` twice; it is what the thesis
  prints and is kept for comparison, but only ``"delta"`` is the Kalman update.

The output function is linearised at ``x_{t-1}`` as in the thesis (``g(x_t) ≈ J_g x_t +
y_tilde_t``, ``J_g`` at ``x_{t-1}``, so ``y_hat_t = g(x_{t-1}) + J_g (x_hat_t - x_{t-1})``),
or at the prediction ``x_hat_t`` (``output_at="predicted"``, the usual extended-Kalman
choice). For a linear output both are exact and equal.

Special cases (2.3.3, all tested): with ``C = I``, ``Q = 0`` and ``J_g = I`` the update is a
Gauss-Newton step for ``H -> 0`` and a Levenberg step for ``H = lambda I`` (Eq. 2.23); the
posterior precision is the incremental Fisher information ``J_f^T J_f + H`` (Eq. 2.24) and
its inverse is given by Woodbury as ``H^-1 - H^-1 J^T (I + J H^-1 J^T)^-1 J H^-1``.
ERRATA Eq. 2.25 is CONFIRMED: the printed form has a minus inside the bracket (and mixes
``J_f`` with ``J``); ``tests/learn/test_single_slice.py`` checks that the corrected form
equals the inverse of Eq. 2.24 and that the printed one does not.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import linalg

from mirrorsim._checks import check_square, check_vector
from mirrorsim.gaussian import (
    Moment,
    cholesky,
    condition_linear,
    predict_linear,
    psd_inv,
    symmetrize,
)
from mirrorsim.models.base import ForwardModel
from mirrorsim.models.linear import LinearModel

__all__ = [
    "SliceLinearisation",
    "SliceUpdate",
    "linearise_slice",
    "single_slice_update",
    "single_slice_update_information",
    "prior_from_learning_rate",
    "SequenceResult",
    "Learner",
    "learn_sequence",
    "slice_learner",
]

Array = NDArray[np.float64]
Linearisation = Literal["delta", "absolute"]
OutputAt = Literal["previous", "predicted"]


class SliceLinearisation(NamedTuple):
    """The linear-Gaussian observation model of ``w`` for one slice.

    ``y_t = J w + b + v``, ``v ~ N(0, A)``.

    Attributes
    ----------
    J : ndarray, shape (p, s)
        ``J_g J_f`` (Eq. 2.22 analogue for parameters).
    b : ndarray, shape (p,)
        Offset: ``y_hat - J w_hat`` for ``"delta"``, ``y_hat`` for ``"absolute"``.
    A : ndarray, shape (p, p)
        ``J_g C J_g^T + Q``.
    y_hat : ndarray, shape (p,)
        Predicted output at ``w_hat``.
    x_hat : ndarray, shape (n,)
        Predicted state ``f(x_{t-1}, u_{t-1}, w_hat)``.
    """

    J: Array
    b: Array
    A: Array
    y_hat: Array
    x_hat: Array


class SliceUpdate(NamedTuple):
    """Result of :func:`single_slice_update`.

    Attributes
    ----------
    belief : Moment
        Posterior ``N(w | w_MAP, (J^T A^-1 J + H)^-1)``, dimension s.
    gain : ndarray, shape (s, p)
        ``J#`` of Eq. 2.11.
    innovation : ndarray, shape (p,)
        ``y_t - y_hat_t``.
    log_likelihood : float
        ``log N(y_t | J w_hat + b, J H^-1 J^T + A)`` (``nan`` in information form).
    """

    belief: Moment
    gain: Array
    innovation: Array
    log_likelihood: float


def prior_from_learning_rate(w_hat: ArrayLike, H: ArrayLike) -> Moment:
    """The parameter prior ``N(w | w_hat, H^-1)`` of Eq. 2.9 (``H`` scalar or (s, s))."""
    w_hat = np.atleast_1d(np.asarray(w_hat, dtype=float))
    Hm = check_square(H, w_hat.shape[0], "H")
    return Moment(w_hat, psd_inv(Hm))


def linearise_slice(
    model: ForwardModel,
    w_hat: ArrayLike,
    x_prev: ArrayLike,
    u_prev: ArrayLike,
    C: ArrayLike,
    Q: ArrayLike,
    *,
    linearisation: Linearisation = "delta",
    output_at: OutputAt = "previous",
) -> SliceLinearisation:
    """Linearise one slice about ``(x_{t-1}, u_{t-1}, w_hat)`` (2.3.1).

    Parameters
    ----------
    model : ForwardModel
    w_hat : array_like, shape (s,)
    x_prev : array_like, shape (n,)
    u_prev : array_like, shape (m,)
    C : array_like, shape (n, n) or scalar
        Covariance of the forward model (Eq. 2.7).
    Q : array_like, shape (p, p) or scalar
        Covariance of the output model (Eq. 2.8).
    linearisation : {"delta", "absolute"}
    output_at : {"previous", "predicted"}
        Where ``g`` is linearised: at ``x_{t-1}`` (the thesis) or at ``x_hat_t``.
    """
    n, p = model.state_dim, model.output_dim
    w_hat = check_vector(w_hat, model.param_dim, "w_hat")
    x_prev = check_vector(x_prev, n, "x_prev")
    u_prev = check_vector(u_prev, model.control_dim, "u_prev")
    Cm = check_square(C, n, "C")
    Qm = check_square(Q, p, "Q")
    x_hat = np.asarray(model.step(x_prev, u_prev, w_hat), dtype=float)
    J_f = np.asarray(model.jac_w(x_prev, u_prev, w_hat), dtype=float)
    if output_at == "previous":
        J_g = np.asarray(model.jac_g(x_prev), dtype=float)
        y_hat = np.asarray(model.output(x_prev), dtype=float) + J_g @ (x_hat - x_prev)
    elif output_at == "predicted":
        J_g = np.asarray(model.jac_g(x_hat), dtype=float)
        y_hat = np.asarray(model.output(x_hat), dtype=float)
    else:
        raise ValueError(f"output_at must be 'previous' or 'predicted', found {output_at!r}")
    J = J_g @ J_f
    A = symmetrize(J_g @ Cm @ J_g.T + Qm)
    if linearisation == "delta":
        b = y_hat - J @ w_hat
    elif linearisation == "absolute":
        b = y_hat
    else:
        raise ValueError(f"linearisation must be 'delta' or 'absolute', found {linearisation!r}")
    return SliceLinearisation(J, b, A, y_hat, x_hat)


def single_slice_update(
    model: ForwardModel,
    prior: Moment,
    x_prev: ArrayLike,
    u_prev: ArrayLike,
    y: ArrayLike,
    C: ArrayLike,
    Q: ArrayLike,
    *,
    linearisation: Linearisation = "delta",
    output_at: OutputAt = "previous",
) -> SliceUpdate:
    """The MAP update of Eq. 2.10 / 2.12 (``"delta"``) or 2.14 (``"absolute"``), moment form.

    Parameters
    ----------
    model : ForwardModel
    prior : Moment
        ``N(w | w_hat, H^-1)`` (Eq. 2.9); see :func:`prior_from_learning_rate`.
    x_prev : array_like, shape (n,)
    u_prev : array_like, shape (m,)
    y : array_like, shape (p,)
        Observed output ``y_t``.
    C, Q : array_like
        Forward-model and output covariances, (n, n) and (p, p), or scalars.
    linearisation, output_at : see :func:`linearise_slice`.

    Returns
    -------
    SliceUpdate
    """
    lin = linearise_slice(
        model, prior.mean, x_prev, u_prev, C, Q, linearisation=linearisation, output_at=output_at
    )
    y = check_vector(y, model.output_dim, "y")
    res = condition_linear(prior, lin.J, lin.b, lin.A, y)
    return SliceUpdate(res.posterior, res.gain, res.innovation, res.log_likelihood)


def single_slice_update_information(
    model: ForwardModel,
    w_hat: ArrayLike,
    H: ArrayLike,
    x_prev: ArrayLike,
    u_prev: ArrayLike,
    y: ArrayLike,
    C: ArrayLike,
    Q: ArrayLike,
    *,
    linearisation: Linearisation = "delta",
    output_at: OutputAt = "previous",
) -> SliceUpdate:
    """Eq. 2.10 in information form: works with a singular learning rate ``H`` (even 0).

    ``P = J^T A^-1 J + H`` and ``w_MAP = w_hat + P^-1 J^T A^-1 (y - J w_hat - b)`` are
    solved with Cholesky factors of ``A`` and ``P``; ``P`` must be positive definite.

    Parameters
    ----------
    H : array_like, shape (s, s) or scalar
        Prior precision (learning-rate matrix); ``0`` gives Gauss-Newton (Eq. 2.23).
    Other parameters as in :func:`single_slice_update`.
    """
    w_hat = np.atleast_1d(np.asarray(w_hat, dtype=float))
    s = w_hat.shape[0]
    Hm = check_square(H, s, "H")
    lin = linearise_slice(
        model, w_hat, x_prev, u_prev, C, Q, linearisation=linearisation, output_at=output_at
    )
    y = check_vector(y, model.output_dim, "y")
    LA = cholesky(lin.A)
    AiJ = linalg.cho_solve((LA, True), lin.J)  # A^-1 J
    P = symmetrize(lin.J.T @ AiJ + Hm)
    LP = cholesky(P)
    innovation = y - lin.J @ w_hat - lin.b
    gain = linalg.cho_solve((LP, True), AiJ.T)  # P^-1 J^T A^-1 = J#
    mean = w_hat + gain @ innovation
    cov = symmetrize(linalg.cho_solve((LP, True), np.eye(s)))
    return SliceUpdate(Moment(mean, cov), gain, innovation, float("nan"))


# --------------------------------------------------------------------------- a trial, slice by slice


class SequenceResult(NamedTuple):
    """Result of :func:`learn_sequence`.

    Attributes
    ----------
    belief : Moment
        The parameter belief after the last slice.
    means : ndarray, shape (T, s)
        The parameter mean after each slice.
    states : ndarray, shape (T + 1, n)
        The state estimates ``x_0 .. x_T`` used as ``x_{t-1}`` (filtered, or from outputs).
    """

    belief: Moment
    means: Array
    states: Array


def learn_sequence(
    model: ForwardModel,
    prior: Moment,
    controls: ArrayLike,
    outputs: ArrayLike,
    x0: ArrayLike,
    C: ArrayLike,
    Q: ArrayLike,
    *,
    state: Literal["joint", "filter", "output"] = "joint",
    x0_cov: ArrayLike | None = None,
    linearisation: Linearisation = "delta",
) -> SequenceResult:
    """Apply the single-slice update to every slice of a trial, in time order.

    The learner sees only controls and outputs (2.2), so the ``x_{t-1}`` of each slice is
    not known. Three ways to handle it:

    * ``state="joint"`` (default): keep a joint Gaussian over ``(x_{t-1}, w)`` and apply the
      slice update to it: predict ``(x_t, w)`` through the linearised forward model (Eq. 2.7,
      ``x_t ≈ f + J_x (x_{t-1} - x^) + J_w (w - w^)``), then condition on ``y_t`` (Eq. 2.8)
      with :func:`~mirrorsim.gaussian.condition_linear`. It is the update of Eq. 2.10 with
      the uncertain state integrated out instead of fixed, and keeps the correlation of
      ``x`` and ``w`` that the state estimate inherits from earlier slices (a joint extended
      Kalman filter). With ``x_{t-1}`` known exactly it is :func:`single_slice_update`
      (tested).
    * ``state="filter"``: a separate extended Kalman filter on the state with the current
      parameter mean; each slice uses its mean as ``x_{t-1}`` and adds its uncertainty
      ``J_x P J_x^T`` to ``C``, ignoring the correlation with ``w``.
    * ``state="output"``: ``x_{t-1}`` is the least-squares inverse of the last output (the
      naive choice, biased by the output noise: errors in variables).

    The belief after slice ``t`` is the prior of slice ``t + 1`` (sequential Bayes).

    Parameters
    ----------
    model : ForwardModel
    prior : Moment, dimension s
    controls : array_like, shape (T, m)
        ``u_0 .. u_{T-1}``.
    outputs : array_like, shape (T, p)
        ``y_1 .. y_T``; ``outputs[t]`` follows ``controls[t]``.
    x0 : array_like, shape (n,)
        Initial state.
    C, Q : array_like
        Forward-model and output covariances.
    state : {"joint", "filter", "output"}
    x0_cov : array_like, shape (n, n), optional
        Uncertainty of ``x0`` for the filter (zeros by default).
    linearisation : {"delta", "absolute"}
        Only for ``"filter"`` and ``"output"``; ``"joint"`` uses the delta form.
    """
    n, m, p = model.state_dim, model.control_dim, model.output_dim
    us = np.asarray(controls, dtype=float).reshape(-1, m)
    ys = np.asarray(outputs, dtype=float).reshape(-1, p)
    if us.shape[0] != ys.shape[0]:
        raise ValueError(
            f"controls and outputs must have the same length T, found {us.shape[0]} and {ys.shape[0]}"
        )
    Cm = check_square(C, n, "C")
    Qm = check_square(Q, p, "Q")
    if state not in ("joint", "filter", "output"):
        raise ValueError(f"state must be 'joint', 'filter' or 'output', found {state!r}")
    if linearisation not in ("delta", "absolute"):
        raise ValueError(f"linearisation must be 'delta' or 'absolute', found {linearisation!r}")
    T = us.shape[0]
    x = np.asarray(x0, dtype=float).reshape(n)
    P = np.zeros((n, n)) if x0_cov is None else check_square(x0_cov, n, "x0_cov")
    if state == "joint":
        if isinstance(model, LinearModel):
            return _joint_sequence_linear(model, prior, us, ys, x, P, Cm, Qm)
        return _joint_sequence(model, prior, us, ys, x, P, Cm, Qm)
    if isinstance(model, LinearModel):
        return _learn_sequence_linear(model, prior, us, ys, x, P, Cm, Qm, state, linearisation)
    belief = prior
    means = np.empty((T, prior.dim))
    states = np.empty((T + 1, n))
    states[0] = x
    for t in range(T):
        Jx = np.asarray(model.jac_x(x, us[t], belief.mean), dtype=float)
        C_eff = Cm + Jx @ P @ Jx.T if state == "filter" else Cm
        upd = single_slice_update(
            model, belief, x, us[t], ys[t], C_eff, Qm, linearisation=linearisation
        )
        belief = upd.belief
        means[t] = belief.mean
        if state == "filter":
            # EKF step on the state with the updated parameter mean.
            w = belief.mean
            Jx = np.asarray(model.jac_x(x, us[t], w), dtype=float)
            pred = predict_linear(
                Moment(x, P), Jx, model.step(x, us[t], w) - Jx @ x, Cm + 1e-12 * np.eye(n)
            )
            Jg = np.asarray(model.jac_g(pred.mean), dtype=float)
            post = condition_linear(
                pred, Jg, model.output(pred.mean) - Jg @ pred.mean, Qm, ys[t]
            ).posterior
            x, P = post.mean, post.cov
        else:
            Jg = np.asarray(model.jac_g(x), dtype=float)
            x = np.linalg.lstsq(Jg, ys[t] - model.output(x) + Jg @ x, rcond=None)[0]
        states[t + 1] = x
    return SequenceResult(belief, means, states)


def _joint_start(prior: Moment, x: Array, P: Array) -> Moment:
    n, s = x.shape[0], prior.dim
    cov = np.zeros((n + s, n + s))
    cov[:n, :n] = P
    cov[n:, n:] = prior.cov
    return Moment(np.concatenate([x, prior.mean]), cov)


def _joint_sequence(
    model: ForwardModel,
    prior: Moment,
    us: Array,
    ys: Array,
    x: Array,
    P: Array,
    C: Array,
    Q: Array,
) -> SequenceResult:
    """``state="joint"`` for any model: predict and condition the belief over ``(x, w)``."""
    T = us.shape[0]
    n, s = model.state_dim, prior.dim
    z = _joint_start(prior, x, P)
    noise = np.zeros((n + s, n + s))
    noise[:n, :n] = C
    means = np.empty((T, s))
    states = np.empty((T + 1, n))
    states[0] = x
    for t in range(T):
        xm, w = z.mean[:n], z.mean[n:]
        F = np.eye(n + s)
        F[:n, :n] = model.jac_x(xm, us[t], w)
        F[:n, n:] = model.jac_w(xm, us[t], w)
        mean_next = np.concatenate([model.step(xm, us[t], w), w])
        pred = predict_linear(z, F, mean_next - F @ z.mean, noise)
        x_hat = pred.mean[:n]
        Jg = np.asarray(model.jac_g(x_hat), dtype=float)
        H = np.hstack([Jg, np.zeros((Jg.shape[0], s))])
        z = condition_linear(pred, H, model.output(x_hat) - Jg @ x_hat, Q, ys[t]).posterior
        means[t] = z.mean[n:]
        states[t + 1] = z.mean[:n]
    belief = Moment(z.mean[n:], symmetrize(z.cov[n:, n:]))
    return SequenceResult(belief, means, states)


def _joint_sequence_linear(
    model: LinearModel,
    prior: Moment,
    us: Array,
    ys: Array,
    x: Array,
    P: Array,
    C: Array,
    Q: Array,
) -> SequenceResult:
    """:func:`_joint_sequence` for a :class:`LinearModel` with small dense solves (tested equal)."""
    T = us.shape[0]
    n, s = model.state_dim, model.param_dim
    Co = model.C_out
    A0, B0 = model.A0, model.B0
    m_ = B0.shape[1]
    EA = model.EA.reshape(s, n * n)
    EB = model.EB.reshape(s, n * m_)
    z0 = _joint_start(prior, x, P)
    z, Pz = z0.mean.copy(), z0.cov
    H = np.hstack([Co, np.zeros((Co.shape[0], s))])
    F = np.eye(n + s)
    means = np.empty((T, s))
    states = np.empty((T + 1, n))
    states[0] = x
    for t in range(T):
        xm, w, u = z[:n], z[n:], us[t]
        A = A0 + (w @ EA).reshape(n, n)
        B = B0 + (w @ EB).reshape(n, m_)
        F[:n, :n] = A
        F[:n, n:] = (model.EA @ xm + model.EB @ u).T
        z = np.concatenate([A @ xm + B @ u, w])
        Pz = F @ Pz @ F.T
        Pz[:n, :n] += C
        PHt = Pz @ H.T
        S = H @ PHt + Q
        gain = np.linalg.solve(S, PHt.T).T
        z = z + gain @ (ys[t] - H @ z)
        Pz = Pz - gain @ S @ gain.T
        Pz = 0.5 * (Pz + Pz.T)
        means[t] = z[n:]
        states[t + 1] = z[:n]
    return SequenceResult(Moment(z[n:], Pz[n:, n:].copy()), means, states)


def _learn_sequence_linear(
    model: LinearModel,
    prior: Moment,
    us: Array,
    ys: Array,
    x: Array,
    P: Array,
    C: Array,
    Q: Array,
    state: str,
    linearisation: str,
) -> SequenceResult:
    """:func:`learn_sequence` for a :class:`LinearModel`, without per-call overhead.

    The same arithmetic as the generic loop (single_slice_update + an EKF step, which for a
    linear model is a Kalman step), written with small dense solves; the test suite checks
    that both paths agree.
    """
    T = us.shape[0]
    n, s = model.state_dim, model.param_dim
    Co = model.C_out
    A0, B0 = model.A0, model.B0
    m_ = B0.shape[1]
    EA = model.EA.reshape(s, n * n)
    EB = model.EB.reshape(s, n * m_)
    w, Pw = prior.mean.copy(), prior.cov.copy()
    means = np.empty((T, s))
    states = np.empty((T + 1, n))
    states[0] = x
    C_pred = C + 1e-12 * np.eye(n)
    Co_pinv = np.linalg.pinv(Co) if state == "output" else None
    for t in range(T):
        u, y = us[t], ys[t]
        A = A0 + (w @ EA).reshape(n, n)
        B = B0 + (w @ EB).reshape(n, m_)
        Jf = (model.EA @ x + model.EB @ u).T
        x_hat = A @ x + B @ u
        J = Co @ Jf
        C_eff = C + A @ P @ A.T if state == "filter" else C
        Aobs = Co @ C_eff @ Co.T + Q
        y_hat = Co @ x_hat
        b = y_hat - J @ w if linearisation == "delta" else y_hat
        PJt = Pw @ J.T
        S = J @ PJt + Aobs
        gain = np.linalg.solve(S, PJt.T).T
        w = w + gain @ (y - J @ w - b)
        Pw = Pw - gain @ S @ gain.T
        Pw = 0.5 * (Pw + Pw.T)
        means[t] = w
        if state == "filter":
            A = A0 + (w @ EA).reshape(n, n)
            B = B0 + (w @ EB).reshape(n, m_)
            xm = A @ x + B @ u
            Pp = A @ P @ A.T + C_pred
            PCt = Pp @ Co.T
            S2 = Co @ PCt + Q
            K2 = np.linalg.solve(S2, PCt.T).T
            x = xm + K2 @ (y - Co @ xm)
            P = Pp - K2 @ S2 @ K2.T
            P = 0.5 * (P + P.T)
        else:
            x = Co_pinv @ y
        states[t + 1] = x
    return SequenceResult(Moment(w, Pw), means, states)


Learner = Callable[[ForwardModel, Moment, Array, Array, Array], Moment]


def slice_learner(
    C: ArrayLike,
    Q: ArrayLike,
    *,
    state: Literal["joint", "filter", "output"] = "joint",
    linearisation: Linearisation = "delta",
) -> Learner:
    """A learner ``(model, w_belief, controls, outputs, x0) -> new belief`` for distal learning.

    It runs :func:`learn_sequence` over the trial with the given covariances.
    """

    def learner(
        model: ForwardModel, belief: Moment, controls: Array, outputs: Array, x0: Array
    ) -> Moment:
        return learn_sequence(
            model, belief, controls, outputs, x0, C, Q, state=state, linearisation=linearisation
        ).belief

    return learner
