"""Planar n-link kinematic chains: forward kinematics (thesis Eq. 2.77) and Jacobians.

For joint angles ``q = (q_1, ..., q_n)`` (each relative to the previous link) and link
lengths ``l_1, ..., l_n`` the end effector is at

    x_1 = sum_i l_i cos(q_1 + ... + q_i),     x_2 = sum_i l_i sin(q_1 + ... + q_i),

which for ``n = 3`` is Eq. 2.77. With ``phi_i = q_1 + ... + q_i``,

    dx_1/dq_j = -sum_{i >= j} l_i sin(phi_i),   dx_2/dq_j = sum_{i >= j} l_i cos(phi_i),
    dx_1/dl_i = cos(phi_i),                     dx_2/dl_i = sin(phi_i).

Everything is vectorised over leading batch axes of ``q``.

The thesis gives the joint limits of its arm, ``[-pi/2, pi/2], [0, pi], [0, pi]``, but not
its link lengths; :data:`THESIS_ARM` uses ``(30, 25, 15)`` (centimetres: a human-sized
upper arm, forearm and hand, reach 70 cm), and every experiment states them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.base import ForwardModelBase

__all__ = [
    "PlanarChain",
    "THESIS_ARM",
    "forward_kinematics",
    "jacobian",
    "jacobian_lengths",
    "joint_positions",
    "sample_configurations",
    "clip_to_limits",
    "within_limits",
    "KinematicChainModel",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PlanarChain:
    """A planar serial chain of revolute joints.

    Parameters
    ----------
    lengths : tuple of float
        Link lengths ``l_1..l_n`` (any unit; the Cartesian output is in the same unit).
    lower, upper : tuple of float
        Joint limits in radians, one per joint.
    unit : str
        Name of the length unit, for reports.
    """

    lengths: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    unit: str = "cm"

    def __post_init__(self) -> None:
        lengths = tuple(float(v) for v in np.atleast_1d(self.lengths))
        lower = tuple(float(v) for v in np.atleast_1d(self.lower))
        upper = tuple(float(v) for v in np.atleast_1d(self.upper))
        if not lengths or any(not np.isfinite(v) or v <= 0 for v in lengths):
            raise ValueError(f"link lengths must be positive and finite, found {lengths}")
        if len(lower) != len(lengths) or len(upper) != len(lengths):
            raise ValueError(
                f"need one limit per joint ({len(lengths)}), found {len(lower)} lower and {len(upper)} upper"
            )
        if any(lo > hi for lo, hi in zip(lower, upper, strict=True)):
            raise ValueError(f"lower limits must not exceed upper limits, found {lower} > {upper}")
        object.__setattr__(self, "lengths", lengths)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def n_joints(self) -> int:
        return len(self.lengths)

    @property
    def reach(self) -> float:
        """Workspace radius: the sum of the link lengths."""
        return float(sum(self.lengths))

    @property
    def lower_array(self) -> Array:
        return np.array(self.lower)

    @property
    def upper_array(self) -> Array:
        return np.array(self.upper)


#: The thesis's three-joint arm (2.6.2): limits from the thesis, link lengths ours (cm).
THESIS_ARM = PlanarChain(
    lengths=(30.0, 25.0, 15.0),
    lower=(-np.pi / 2, 0.0, 0.0),
    upper=(np.pi / 2, np.pi, np.pi),
    unit="cm",
)


def _check_q(chain: PlanarChain, q: ArrayLike) -> Array:
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != chain.n_joints:
        raise ValueError(
            f"joint angles must have last axis {chain.n_joints}, found shape {q.shape}"
        )
    return q


def _lengths(chain: PlanarChain, lengths: ArrayLike | None) -> Array:
    return np.asarray(chain.lengths if lengths is None else lengths, dtype=float)


def forward_kinematics(chain: PlanarChain, q: ArrayLike, lengths: ArrayLike | None = None) -> Array:
    """End-effector position (Eq. 2.77).

    Parameters
    ----------
    chain : PlanarChain
    q : array_like, shape (..., n)
    lengths : array_like, shape (n,), optional
        Link lengths to use instead of ``chain.lengths`` (the model parameters ``w``).

    Returns
    -------
    ndarray, shape (..., 2)
    """
    q = _check_q(chain, q)
    phi = np.cumsum(q, axis=-1)
    L = _lengths(chain, lengths)
    return np.stack([np.sum(L * np.cos(phi), axis=-1), np.sum(L * np.sin(phi), axis=-1)], axis=-1)


def jacobian(chain: PlanarChain, q: ArrayLike, lengths: ArrayLike | None = None) -> Array:
    """``dx/dq`` of Eq. 2.77.

    Returns
    -------
    ndarray, shape (..., 2, n)
    """
    q = _check_q(chain, q)
    phi = np.cumsum(q, axis=-1)
    L = _lengths(chain, lengths)
    # Reverse cumulative sums: column j collects the links i >= j.
    dx = -np.flip(np.cumsum(np.flip(L * np.sin(phi), -1), -1), -1)
    dy = np.flip(np.cumsum(np.flip(L * np.cos(phi), -1), -1), -1)
    return np.stack([dx, dy], axis=-2)


def jacobian_lengths(chain: PlanarChain, q: ArrayLike) -> Array:
    """``dx/dl``: the Jacobian of Eq. 2.77 with respect to the link lengths.

    Returns
    -------
    ndarray, shape (..., 2, n)
    """
    phi = np.cumsum(_check_q(chain, q), axis=-1)
    return np.stack([np.cos(phi), np.sin(phi)], axis=-2)


def joint_positions(chain: PlanarChain, q: ArrayLike, lengths: ArrayLike | None = None) -> Array:
    """Positions of the base, every joint and the end effector, for drawing the arm.

    Returns
    -------
    ndarray, shape (..., n + 1, 2)
    """
    q = _check_q(chain, q)
    phi = np.cumsum(q, axis=-1)
    L = _lengths(chain, lengths)
    seg = np.stack([L * np.cos(phi), L * np.sin(phi)], axis=-1)
    pts = np.cumsum(seg, axis=-2)
    zeros = np.zeros(pts.shape[:-2] + (1, 2))
    return np.concatenate([zeros, pts], axis=-2)


def sample_configurations(chain: PlanarChain, n: int, rng: np.random.Generator) -> Array:
    """``n`` joint configurations uniform in the joint-limit box (thesis 2.6.2).

    Returns
    -------
    ndarray, shape (n, n_joints)
    """
    return rng.uniform(chain.lower_array, chain.upper_array, size=(int(n), chain.n_joints))


def clip_to_limits(chain: PlanarChain, q: ArrayLike) -> Array:
    """Project joint angles onto the joint-limit box."""
    return np.clip(_check_q(chain, q), chain.lower_array, chain.upper_array)


def within_limits(chain: PlanarChain, q: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
    """Whether every joint of each configuration is inside its limits (shape ``q.shape[:-1]``)."""
    q = _check_q(chain, q)
    inside: NDArray[np.bool_] = np.all(
        (q >= chain.lower_array - tol) & (q <= chain.upper_array + tol), axis=-1
    )
    return inside


class KinematicChainModel(ForwardModelBase):
    """The chain as a static :class:`~mirrorsim.models.base.ForwardModel`.

    ``x_t = f(x_{t-1}, u_{t-1}, w) = FK(u_{t-1}; l = w)``: the command is the joint
    configuration, the state the hand position, the parameters the link lengths (so the
    lengths themselves can be learned with the MAP update of Eq. 2.10). ``y = x``.

    Parameters
    ----------
    chain : PlanarChain
        Gives the joint count and limits; ``w`` replaces its lengths.
    """

    def __init__(self, chain: PlanarChain) -> None:
        self.chain = chain
        self.state_dim = 2
        self.output_dim = 2
        self.control_dim = chain.n_joints
        self.param_dim = chain.n_joints

    def step(self, x: Array, u: Array, w: Array) -> Array:
        return forward_kinematics(self.chain, u, w)

    def step_batch(self, x: ArrayLike, u: ArrayLike, w: ArrayLike) -> Array:
        """``FK(u_k; l = w)`` for a batch of configurations ``u`` (n, n_joints): (n, 2)."""
        return np.atleast_2d(forward_kinematics(self.chain, np.atleast_2d(u), w))

    def jac_x(self, x: Array, u: Array, w: Array) -> Array:
        return np.zeros((2, 2))

    def jac_u(self, x: Array, u: Array, w: Array) -> Array:
        return jacobian(self.chain, u, w)

    def jac_w(self, x: Array, u: Array, w: Array) -> Array:
        return jacobian_lengths(self.chain, u)

    def jac_g(self, x: Array) -> Array:
        return np.eye(2)
