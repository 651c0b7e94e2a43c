"""The mass-spring-damper object held by the hand (thesis 2.6.1, Eq. 2.75-2.76).

The plant is the "world" the learners act on. Its physics is Eq. 2.75, the explicit Euler
discretisation of ``M x'' + B x' + K x = u`` at ``dt`` (100 Hz by default)::

    [x_t, xdot_t] = [[1, dt], [-K/M dt, 1 - B/M dt]] [x_{t-1}, xdot_{t-1}] + [0, dt/M] u_{t-1}

and its output (Eq. 2.76) is the state seen through white Gaussian noise of variance
``output_noise_var`` on each component (the thesis uses 0.1, 0.3 and 0.5). Setting
``discretisation="exact"`` uses the zero-order-hold solution instead, which a forward
model of the form of Eq. 2.75 can then only approximate.

Objects come from seeded factories in a registry (:data:`OBJECTS`, :func:`make_object`),
so that a run names its objects and reproduces them; :func:`mosaic_objects` gives the three
objects of different (M, B, K) that the multiple-model experiment swaps. Desired
trajectories for tracking are smooth: sums of sinusoids and minimum-jerk moves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import linalg, signal

__all__ = [
    "MassSpringDamper",
    "Simulation",
    "simulate",
    "euler_responses",
    "zoh_matrices",
    "zoh_responses",
    "OBJECTS",
    "make_object",
    "random_object",
    "mosaic_objects",
    "sum_of_sinusoids",
    "minimum_jerk",
    "multisine_force",
    "step_force",
    "chirp_force",
    "white_force",
    "FORCES",
    "make_force",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MassSpringDamper:
    """A mass-spring-damper object (Eq. 2.75-2.76).

    Parameters
    ----------
    M : float
        Mass (kg), > 0.
    B : float
        Damping (N s / m), >= 0.
    K : float
        Spring constant (N / m), >= 0.
    dt : float
        Time step (s); 0.01 is the thesis's 100 Hz.
    output_noise_var : float
        Variance of the Gaussian noise on each output component (position and velocity).
    process_noise_var : float
        Variance of Gaussian noise added to each state component per step (0 in the thesis).
    discretisation : {"euler", "exact"}
        ``"euler"`` is Eq. 2.75 itself; ``"exact"`` is the zero-order-hold discretisation.
    """

    M: float = 1.0
    B: float = 2.0
    K: float = 8.0
    dt: float = 0.01
    output_noise_var: float = 0.0
    process_noise_var: float = 0.0
    discretisation: Literal["euler", "exact"] = "euler"

    def __post_init__(self) -> None:
        checks = (
            ("M", self.M > 0, "positive"),
            ("B", self.B >= 0, "non-negative"),
            ("K", self.K >= 0, "non-negative"),
            ("dt", self.dt > 0, "positive"),
            ("output_noise_var", self.output_noise_var >= 0, "non-negative"),
            ("process_noise_var", self.process_noise_var >= 0, "non-negative"),
        )
        for name, ok, what in checks:
            value = getattr(self, name)
            if not (ok and np.isfinite(value)):
                raise ValueError(f"{name} must be finite and {what}, found {value}")
        if self.discretisation not in ("euler", "exact"):
            raise ValueError(
                f"discretisation must be 'euler' or 'exact', found {self.discretisation!r}"
            )

    @property
    def state_dim(self) -> int:
        return 2

    @property
    def control_dim(self) -> int:
        return 1

    def matrices(self) -> tuple[Array, Array]:
        """The discrete-time ``(A, B)`` of the plant, shapes (2, 2) and (2, 1)."""
        M, Bd, K, dt = self.M, self.B, self.K, self.dt
        if self.discretisation == "euler":
            A = np.array([[1.0, dt], [-K / M * dt, 1.0 - Bd / M * dt]])
            Bm = np.array([[0.0], [dt / M]])
            return A, Bm
        A, b = zoh_matrices(M, Bd, K, dt)
        return A, b[:, None]

    def weights(self) -> Array:
        """The true weights ``[-K/M dt, 1 - B/M dt, dt/M]`` (3,) of the Euler forward model."""
        return np.array(
            [-self.K / self.M * self.dt, 1.0 - self.B / self.M * self.dt, self.dt / self.M]
        )

    def with_noise(self, output_noise_var: float) -> MassSpringDamper:
        """The same object observed with another output noise variance."""
        return MassSpringDamper(
            self.M,
            self.B,
            self.K,
            self.dt,
            output_noise_var,
            self.process_noise_var,
            self.discretisation,
        )


class Simulation(NamedTuple):
    """What the plant did.

    Attributes
    ----------
    states : ndarray, shape (T + 1, 2)
        True states ``x_0 .. x_T`` (position, velocity).
    outputs : ndarray, shape (T + 1, 2)
        Noisy observations ``y_0 .. y_T`` of the states (Eq. 2.76 plus noise).
    controls : ndarray, shape (T, 1)
        The forces ``u_0 .. u_{T-1}``; ``u_t`` acts from ``t`` to ``t + dt``.
    """

    states: Array
    outputs: Array
    controls: Array


def simulate(
    plant: MassSpringDamper,
    controls: ArrayLike,
    x0: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
) -> Simulation:
    """Run the plant under a force sequence.

    Parameters
    ----------
    plant : MassSpringDamper
    controls : array_like, shape (T,) or (T, 1)
        Forces ``u_0 .. u_{T-1}``.
    x0 : array_like, shape (2,), optional
        Initial state; zeros by default.
    rng : numpy.random.Generator, optional
        Source of the output (and process) noise; required when the plant has noise.

    Returns
    -------
    Simulation
    """
    u = np.asarray(controls, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    if u.ndim != 2 or u.shape[1] != 1:
        raise ValueError(f"controls must have shape (T,) or (T, 1), found {np.shape(controls)}")
    if not np.all(np.isfinite(u)):
        raise ValueError("controls must be finite")
    x = np.zeros(2) if x0 is None else np.asarray(x0, dtype=float).reshape(2)
    noisy = plant.output_noise_var > 0 or plant.process_noise_var > 0
    if noisy and rng is None:
        raise ValueError("a plant with noise needs rng (a numpy.random.Generator)")
    A, Bm = plant.matrices()
    T = u.shape[0]
    states = np.empty((T + 1, 2))
    states[0] = x
    sq = np.sqrt(plant.process_noise_var)
    for t in range(T):
        x = A @ x + Bm @ u[t]
        if sq > 0:
            x = x + sq * rng.standard_normal(2)
        states[t + 1] = x
    outputs = states.copy()
    if plant.output_noise_var > 0:
        outputs = outputs + np.sqrt(plant.output_noise_var) * rng.standard_normal(states.shape)
    return Simulation(states, outputs, u)


# --------------------------------------------------------------------------- registry

#: Named objects. Each value is a seeded factory ``(rng, **overrides) -> MassSpringDamper``;
#: the fixed ones ignore ``rng``. The three "mosaic" objects differ in all of M, B and K.
OBJECTS: dict[str, Callable[..., MassSpringDamper]] = {}


def euler_responses(a: float, c: float, v: ArrayLike, dt: float) -> tuple[Array, Array]:
    """States of the Euler object of Eq. 2.75 driven through its velocity row, by IIR filters.

    The recursion ``x1_{t+1} = x1_t + dt x2_t``, ``x2_{t+1} = a x1_t + c x2_t + v_t``
    (``a = -K/M dt``, ``c = 1 - B/M dt``, ``v_t = dt/M u_t`` for a force ``u``) is linear in
    its initial state and its input, so its states are the sum of a forced response (from
    rest) and of the responses to the two unit initial states. Both are computed by
    :func:`scipy.signal.lfilter` on the position's second-order recursion (no Python loop
    over time steps), for the output-error fits and Cramer-Rao bounds of
    ``benchmarks/msd_robustness.py`` and the output-error start of
    :func:`mirrorsim.learn.identification.identify_object`.

    Parameters
    ----------
    a, c : float
        The velocity row's weights on ``x1_t`` and ``x2_t``.
    v : array_like, shape (..., T)
        Inputs of the velocity row; leading axes are independent sequences.
    dt : float

    Returns
    -------
    forced : ndarray, shape (..., T + 1, 2)
        ``(x1_t, x2_t)`` for ``t = 0 .. T`` from ``x_0 = 0``.
    free : ndarray, shape (2, T + 1, 2)
        The unforced states from ``x_0 = (1, 0)`` and from ``x_0 = (0, 1)``.
    """
    v = np.asarray(v, dtype=float)
    T = v.shape[-1]
    den = np.array([1.0, -(1.0 + c), c - a * dt])
    # x1 = dt z^-2 / den(z^-1) v, one step past T for the last velocity (x2_T = diff / dt)
    drive = np.zeros(v.shape[:-1] + (T + 2,))
    drive[..., 2:] = dt * v
    x1 = signal.lfilter([1.0], den, drive, axis=-1)
    # unforced: x1_0 = x0[0], x1_1 = x0[0] + dt x0[1], as impulses through the same filter
    imp = np.zeros((2, T + 2))
    imp[0, 0], imp[0, 1] = 1.0, -c
    imp[1, 1] = dt
    g1 = signal.lfilter([1.0], den, imp, axis=-1)

    def states(pos: Array) -> Array:
        return np.stack([pos[..., :-1], np.diff(pos, axis=-1) / dt], axis=-1)

    return states(x1), states(g1)


def zoh_matrices(M: float, B: float, K: float, dt: float) -> tuple[Array, Array]:
    """The zero-order-hold discretisation ``(A, b)``, shapes (2, 2) and (2,), of
    ``M x'' + B x' + K x = u`` with ``u`` held constant from ``t`` to ``t + dt``.

    ``[[A, b], [0, 1]] = expm([[Ac, bc], [0, 0]] dt)`` with ``Ac = [[0, 1], [-K/M, -B/M]]``,
    ``bc = [0, 1/M]`` (:func:`scipy.linalg.expm`): the exact sampled states of the
    continuous object, ``x_{t+1} = A x_t + b u_t``.
    """
    big = np.zeros((3, 3))
    big[0, 1] = 1.0
    big[1, 0] = -K / M
    big[1, 1] = -B / M
    big[1, 2] = 1.0 / M
    E = linalg.expm(big * dt)
    return E[:2, :2], E[:2, 2].copy()


def zoh_responses(M: float, B: float, K: float, u: ArrayLike, dt: float) -> tuple[Array, Array]:
    """States of the zero-order-hold object (:func:`zoh_matrices`), by IIR filters.

    The counterpart of :func:`euler_responses` for the continuous object sampled exactly:
    ``x_{t+1} = A x_t + b u_t`` is linear in its initial state and its input, so its states
    are a forced response (from rest, :func:`scipy.signal.lfilter` of the transfer functions
    ``(zI - A)^-1 b``) plus the free responses ``A^t e_j`` (the same denominator,
    ``det(zI - A)``, by Cayley-Hamilton). No Python loop over time steps.

    Parameters
    ----------
    M, B, K : float
    u : array_like, shape (..., T)
        Forces ``u_0 .. u_{T-1}``; leading axes are independent sequences.
    dt : float

    Returns
    -------
    forced : ndarray, shape (..., T + 1, 2)
        ``x_t`` for ``t = 0 .. T`` from ``x_0 = 0``.
    free : ndarray, shape (2, T + 1, 2)
        The unforced states from ``x_0 = (1, 0)`` and from ``x_0 = (0, 1)``.
    """
    u = np.asarray(u, dtype=float)
    T = u.shape[-1]
    A, b = zoh_matrices(M, B, K, dt)
    den = np.array([1.0, -np.trace(A), np.linalg.det(A)])
    # (zI - A)^-1 b = adj(zI - A) b / den: numerators z^-1 (b_i) + z^-2 (adj part)
    adj0 = np.array([b[0], -A[1, 1] * b[0] + A[0, 1] * b[1]])
    adj1 = np.array([b[1], A[1, 0] * b[0] - A[0, 0] * b[1]])
    drive = np.zeros(u.shape[:-1] + (T + 1,))
    drive[..., :T] = u
    forced = np.stack(
        [
            signal.lfilter(np.array([0.0, adj0[0], adj0[1]]), den, drive, axis=-1),
            signal.lfilter(np.array([0.0, adj1[0], adj1[1]]), den, drive, axis=-1),
        ],
        axis=-1,
    )
    # free: s_t = (A^t)_{ij} obeys s_t - tr(A) s_{t-1} + det(A) s_{t-2} = 0 from s_0, s_1
    s0 = np.eye(2).reshape(4, 1)
    s1 = A.reshape(4, 1)
    imp = np.zeros((4, T + 1))
    imp[:, :1] = s0
    if T >= 1:
        imp[:, 1:2] = s1 - np.trace(A) * s0
    powers = signal.lfilter([1.0], den, imp, axis=-1).reshape(2, 2, T + 1)  # (i, j, t)
    free = np.transpose(powers, (1, 2, 0))  # (j, t, i): x_t from e_j
    return forced, free


def _register(
    name: str,
) -> Callable[[Callable[..., MassSpringDamper]], Callable[..., MassSpringDamper]]:
    def deco(f: Callable[..., MassSpringDamper]) -> Callable[..., MassSpringDamper]:
        OBJECTS[name] = f
        return f

    return deco


def _fixed(M: float, B: float, K: float) -> Callable[..., MassSpringDamper]:
    def factory(rng: np.random.Generator | None = None, **overrides: object) -> MassSpringDamper:
        kw: dict[str, object] = {"M": M, "B": B, "K": K}
        kw.update(overrides)
        return MassSpringDamper(**kw)  # type: ignore[arg-type]

    factory.__doc__ = f"Object with M={M}, B={B}, K={K}."
    return factory


OBJECTS["default"] = _fixed(1.0, 2.0, 8.0)
OBJECTS["light"] = _fixed(0.5, 1.0, 5.0)
OBJECTS["medium"] = _fixed(1.5, 3.0, 2.0)
OBJECTS["heavy"] = _fixed(4.0, 2.0, 10.0)


@_register("random")
def random_object(
    rng: np.random.Generator,
    *,
    M_range: tuple[float, float] = (0.5, 5.0),
    B_range: tuple[float, float] = (0.5, 5.0),
    K_range: tuple[float, float] = (1.0, 10.0),
    **overrides: object,
) -> MassSpringDamper:
    """An object with M, B, K drawn uniformly from the given ranges."""
    if rng is None:
        raise ValueError("random_object needs rng (a numpy.random.Generator)")
    M = float(rng.uniform(*M_range))
    Bd = float(rng.uniform(*B_range))
    K = float(rng.uniform(*K_range))
    return MassSpringDamper(M, Bd, K, **overrides)  # type: ignore[arg-type]


def make_object(
    name: str, rng: np.random.Generator | None = None, **overrides: object
) -> MassSpringDamper:
    """Build a registered object by name; ``overrides`` set ``dt``, noise and so on.

    Raises
    ------
    KeyError
        If ``name`` is not in :data:`OBJECTS` (the message lists the names).
    """
    if name not in OBJECTS:
        raise KeyError(f"unknown object {name!r}; known: {', '.join(sorted(OBJECTS))}")
    return OBJECTS[name](rng, **overrides)


def mosaic_objects(
    **overrides: object,
) -> tuple[MassSpringDamper, MassSpringDamper, MassSpringDamper]:
    """The three objects of different (M, B, K) that a MOSAIC run swaps: light, medium, heavy."""
    return tuple(make_object(n, **overrides) for n in ("light", "medium", "heavy"))  # type: ignore[return-value]


# --------------------------------------------------------------------------- desired trajectories


def sum_of_sinusoids(
    n_steps: int,
    dt: float = 0.01,
    rng: np.random.Generator | None = None,
    *,
    n_components: int = 3,
    amplitude: float = 1.0,
    max_freq: float = 1.0,
    min_freq: float = 0.1,
) -> Array:
    """A smooth desired trajectory ``[y*, ydot*]`` (n_steps + 1, 2) as a sum of sinusoids.

    ``y*(t) = sum_i a_i sin(2 pi f_i t + phi_i)`` with frequencies in ``[min_freq,
    max_freq]`` Hz, phases in ``[0, 2 pi)`` and amplitudes ``amplitude / n_components``
    (drawn from ``rng``; with ``rng=None`` a fixed set: ``f_i`` evenly spaced, phase 0).
    The velocity column is the exact derivative.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, found {n_steps}")
    t = np.arange(n_steps + 1) * dt
    if rng is None:
        f = np.linspace(min_freq, max_freq, n_components)
        phi = np.zeros(n_components)
    else:
        f = rng.uniform(min_freq, max_freq, n_components)
        phi = rng.uniform(0.0, 2.0 * np.pi, n_components)
    a = amplitude / n_components
    arg = 2.0 * np.pi * f[None, :] * t[:, None] + phi[None, :]
    y = a * np.sin(arg).sum(axis=1)
    ydot = a * (2.0 * np.pi * f[None, :] * np.cos(arg)).sum(axis=1)
    return np.stack([y, ydot], axis=1)


def minimum_jerk(start: float, end: float, duration: float, dt: float = 0.01) -> Array:
    """A minimum-jerk move from ``start`` to ``end`` in ``duration`` s: ``[y*, ydot*]``.

    ``y(s) = start + (end - start) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t / duration``.

    Returns
    -------
    ndarray, shape (round(duration / dt) + 1, 2)
    """
    if not duration > 0:
        raise ValueError(f"duration must be positive, found {duration}")
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    s = np.clip(t / duration, 0.0, 1.0)
    d = end - start
    y = start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    ydot = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    return np.stack([y, ydot], axis=1)


# --------------------------------------------------------------------------- forces
#
# Force sequences u_0 .. u_{n-1} (shape (n,)) that excite an object for identification; all
# are seeded by a Generator and scaled to a given standard deviation ``scale`` (N), so that
# an experiment can fix the force level and vary its shape.


def _scaled(u: Array, scale: float) -> Array:
    sd = float(np.std(u))
    return u * (scale / sd) if sd > 0 else u


def multisine_force(
    n: int,
    dt: float,
    rng: np.random.Generator,
    *,
    scale: float = 1.0,
    n_components: tuple[int, int] = (3, 5),
    freq: tuple[float, float] = (0.2, 3.0),
) -> Array:
    """A sum of ``n_components`` (drawn in the range, inclusive) sinusoids, shape (n,).

    Frequencies uniform in ``freq`` Hz, phases uniform; scaled to standard deviation
    ``scale`` (N).
    """
    k = int(rng.integers(n_components[0], n_components[1] + 1))
    f = rng.uniform(freq[0], freq[1], k)
    phi = rng.uniform(0.0, 2.0 * np.pi, k)
    t = np.arange(n) * dt
    return _scaled(np.sin(2.0 * np.pi * f[None] * t[:, None] + phi[None]).sum(axis=1), scale)


def step_force(
    n: int,
    dt: float,
    rng: np.random.Generator,
    *,
    scale: float = 1.0,
    hold: tuple[float, float] = (0.3, 1.5),
) -> Array:
    """Piecewise-constant force: levels ``N(0, scale^2)`` held for ``hold`` s (uniform), shape (n,)."""
    u = np.empty(n)
    i = 0
    while i < n:
        m = max(1, int(round(rng.uniform(*hold) / dt)))
        u[i : i + m] = rng.normal(0.0, scale)
        i += m
    return u


def chirp_force(
    n: int,
    dt: float,
    rng: np.random.Generator,
    *,
    scale: float = 1.0,
    freq: tuple[float, float] = (0.1, 5.0),
) -> Array:
    """A logarithmic chirp from ``freq[0]`` to ``freq[1]`` Hz with a random phase, shape (n,)."""
    T = max(n - 1, 1) * dt
    t = np.arange(n) * dt
    f0, f1 = freq
    k = np.log(f1 / f0) / T
    phase = 2.0 * np.pi * f0 * (np.exp(k * t) - 1.0) / k + rng.uniform(0.0, 2.0 * np.pi)
    return _scaled(np.sin(phase), scale)


def white_force(n: int, dt: float, rng: np.random.Generator, *, scale: float = 1.0) -> Array:
    """White Gaussian force of standard deviation ``scale``, shape (n,)."""
    return rng.normal(0.0, scale, n)


#: Force generators ``(n, dt, rng, *, scale) -> (n,)`` by name.
FORCES: dict[str, Callable[..., Array]] = {
    "multisine": multisine_force,
    "steps": step_force,
    "chirp": chirp_force,
    "white": white_force,
}


def make_force(name: str, n: int, dt: float, rng: np.random.Generator, scale: float = 1.0) -> Array:
    """A force of a registered kind (:data:`FORCES`), shape (n,).

    Raises
    ------
    KeyError
        If ``name`` is unknown (the message lists the names).
    """
    if name not in FORCES:
        raise KeyError(f"unknown force {name!r}; known: {', '.join(sorted(FORCES))}")
    return FORCES[name](n, dt, rng, scale=scale)
