"""Feedforward networks with sigmoid hidden layers, analytic Jacobians, flat weights.

The thesis implements the arm's forward kinematics as "a feedforward neural network with
sigmoidal activation function", one hidden layer of 50 units, initial weights uniform in
``[-0.5, 0.5]`` (thesis 2.6.2). The learners of chapter 2 linearise the model in its
parameters (``J_w``, Eq. 2.10-2.14, 2.38-2.45) and in its input (``J_x``/``J_u``, Eq. 2.16-2.22),
so both Jacobians are written here analytically and vectorised over a batch of inputs.

Architecture: ``h_0 = x``; ``h_l = sigmoid(W_{l-1} h_{l-1} + b_{l-1})`` for every hidden
layer; ``y = W_L h_L + b_L`` (linear output units, "real-valued activations", 2.6.2).

Weights are one flat vector ``w`` (so a Gaussian belief over them is one
:class:`mirrorsim.gaussian.Moment`), laid out layer by layer, each layer as its weight
matrix ``W_l`` of shape ``(n_{l+1}, n_l)`` in row-major order followed by its bias
``b_l`` of shape ``(n_{l+1},)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.base import ForwardModelBase

__all__ = [
    "NetworkSpec",
    "init_weights",
    "unpack",
    "pack",
    "forward",
    "jac_input",
    "jac_weights",
    "forward_and_jac_weights",
    "NetworkModel",
    "NetworkOutput",
    "output_and_jac_compiled",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NetworkSpec:
    """The shape of a network: input width, hidden widths, output width.

    Parameters
    ----------
    in_dim : int
        Number of input units (3 joint angles for the arm).
    hidden : tuple of int
        Widths of the sigmoid hidden layers, e.g. ``(50,)``; ``()`` gives a linear map.
    out_dim : int
        Number of linear output units (2 Cartesian coordinates for the arm).
    """

    in_dim: int
    hidden: tuple[int, ...]
    out_dim: int

    def __post_init__(self) -> None:
        hidden = tuple(int(h) for h in np.atleast_1d(self.hidden)) if self.hidden else ()
        object.__setattr__(self, "hidden", hidden)
        for name, value in (("in_dim", self.in_dim), ("out_dim", self.out_dim)):
            if int(value) != value or value < 1:
                raise ValueError(f"NetworkSpec.{name} must be a positive integer, found {value!r}")
        if any(h < 1 for h in hidden):
            raise ValueError(f"NetworkSpec.hidden widths must be positive, found {hidden}")

    @property
    def widths(self) -> tuple[int, ...]:
        """All layer widths ``(n_0, ..., n_{L+1})``, input first."""
        return (self.in_dim, *self.hidden, self.out_dim)

    @property
    def shapes(self) -> list[tuple[int, int]]:
        """Shape ``(n_out, n_in)`` of each weight matrix."""
        w = self.widths
        return [(w[i + 1], w[i]) for i in range(len(w) - 1)]

    @property
    def n_params(self) -> int:
        """Length of the flat weight vector."""
        return int(sum(o * i + o for o, i in self.shapes))


def init_weights(spec: NetworkSpec, rng: np.random.Generator, scale: float = 0.5) -> Array:
    """Initial weights, uniform in ``[-scale, scale]`` (thesis 2.6.2 uses 0.5).

    Parameters
    ----------
    spec : NetworkSpec
    rng : numpy.random.Generator
    scale : float

    Returns
    -------
    ndarray, shape (spec.n_params,)
    """
    return rng.uniform(-scale, scale, size=spec.n_params)


def unpack(spec: NetworkSpec, w: ArrayLike) -> list[tuple[Array, Array]]:
    """Split a flat weight vector into ``[(W_0, b_0), ..., (W_L, b_L)]`` (views, no copy)."""
    w = np.asarray(w, dtype=float)
    if w.shape != (spec.n_params,):
        raise ValueError(f"weights must have shape ({spec.n_params},) for {spec}, found {w.shape}")
    layers = []
    k = 0
    for o, i in spec.shapes:
        W = w[k : k + o * i].reshape(o, i)
        k += o * i
        b = w[k : k + o]
        k += o
        layers.append((W, b))
    return layers


def pack(layers: list[tuple[ArrayLike, ArrayLike]]) -> Array:
    """Inverse of :func:`unpack`: concatenate ``(W_l, b_l)`` into one flat vector."""
    parts = []
    for W, b in layers:
        parts.append(np.asarray(W, dtype=float).ravel())
        parts.append(np.asarray(b, dtype=float).ravel())
    return np.concatenate(parts)


def _sigmoid(a: Array) -> Array:
    # Numerically safe logistic function; exp overflow for large |a| is avoided by clipping.
    return 1.0 / (1.0 + np.exp(-np.clip(a, -500.0, 500.0)))


def _as_batch(spec: NetworkSpec, x: ArrayLike) -> tuple[Array, bool]:
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    X = x[None, :] if single else x
    if X.ndim != 2 or X.shape[1] != spec.in_dim:
        raise ValueError(
            f"inputs must have shape (N, {spec.in_dim}) or ({spec.in_dim},), found {x.shape}"
        )
    return X, single


def _forward_pass(
    spec: NetworkSpec, w: ArrayLike, X: Array
) -> tuple[list[tuple[Array, Array]], list[Array], list[Array], Array]:
    """Activations of every layer: inputs ``h_l`` to each layer and the sigmoid slopes."""
    layers = unpack(spec, w)
    hs = [X]
    slopes = []
    h = X
    for W, b in layers[:-1]:
        s = _sigmoid(h @ W.T + b)
        slopes.append(s * (1.0 - s))
        hs.append(s)
        h = s
    W, b = layers[-1]
    y = h @ W.T + b
    return layers, hs, slopes, y


def forward(spec: NetworkSpec, w: ArrayLike, x: ArrayLike) -> Array:
    """Network output ``y = net(x; w)``.

    Parameters
    ----------
    spec : NetworkSpec
    w : array_like, shape (P,)
    x : array_like, shape (N, in_dim) or (in_dim,)

    Returns
    -------
    ndarray, shape (N, out_dim) or (out_dim,)
    """
    X, single = _as_batch(spec, x)
    y = _forward_pass(spec, w, X)[3]
    out: Array = y[0] if single else y
    return out


def _backward(
    layers: list[tuple[Array, Array]], slopes: list[Array], n: int, out_dim: int
) -> list[Array]:
    """``B_l = dy / d a_l`` for every layer's pre-activation, shape (N, out, n_l), output first."""
    B = np.broadcast_to(np.eye(out_dim), (n, out_dim, out_dim))
    Bs = [B]
    for (W, _), slope in zip(reversed(layers[1:]), reversed(slopes), strict=True):
        B = (B @ W) * slope[:, None, :]
        Bs.append(B)
    return Bs[::-1]  # Bs[l] is dy/da for the pre-activation of layer l's output


def jac_input(spec: NetworkSpec, w: ArrayLike, x: ArrayLike) -> Array:
    """Jacobian of the output with respect to the input, ``dy/dx``.

    Returns
    -------
    ndarray, shape (N, out_dim, in_dim) or (out_dim, in_dim)
    """
    X, single = _as_batch(spec, x)
    layers, _, slopes, _ = _forward_pass(spec, w, X)
    B0 = _backward(layers, slopes, X.shape[0], spec.out_dim)[0]
    J: Array = B0 @ layers[0][0]
    return J[0] if single else J


def forward_and_jac_weights(spec: NetworkSpec, w: ArrayLike, x: ArrayLike) -> tuple[Array, Array]:
    """Output and the Jacobian with respect to the flat weights in one pass.

    For layer ``l`` with input ``h_l`` and back-propagated ``B_{l+1} = dy/da_{l+1}``,
    ``dy_i/dW_l[j, k] = B_{l+1}[i, j] h_l[k]`` and ``dy_i/db_l[j] = B_{l+1}[i, j]``.

    Parameters
    ----------
    spec : NetworkSpec
    w : array_like, shape (P,)
    x : array_like, shape (N, in_dim) or (in_dim,)

    Returns
    -------
    y : ndarray, shape (N, out_dim) or (out_dim,)
    J_w : ndarray, shape (N, out_dim, P) or (out_dim, P)
    """
    X, single = _as_batch(spec, x)
    n = X.shape[0]
    layers, hs, slopes, y = _forward_pass(spec, w, X)
    Bs = _backward(layers, slopes, n, spec.out_dim)
    J = np.empty((n, spec.out_dim, spec.n_params))
    k = 0
    for (W, _), h, B in zip(layers, hs, Bs, strict=True):
        o, i = W.shape
        J[:, :, k : k + o * i] = (B[:, :, :, None] * h[:, None, None, :]).reshape(
            n, spec.out_dim, o * i
        )
        k += o * i
        J[:, :, k : k + o] = B
        k += o
    if single:
        return y[0], J[0]
    return y, J


def jac_weights(spec: NetworkSpec, w: ArrayLike, x: ArrayLike) -> Array:
    """Jacobian of the output with respect to the flat weights, ``dy/dw`` (the thesis's J_w).

    Returns
    -------
    ndarray, shape (N, out_dim, P) or (out_dim, P)
    """
    return forward_and_jac_weights(spec, w, x)[1]


def _check_weights(spec: NetworkSpec, w: ArrayLike) -> Array:
    """The flat weights as a contiguous float array (ValueError naming the shape)."""
    wa = np.ascontiguousarray(np.asarray(w, dtype=float))
    if wa.shape != (spec.n_params,):
        raise ValueError(f"weights must have shape ({spec.n_params},) for {spec}, found {wa.shape}")
    return wa


def _mlp_row_py(
    w: Array,
    widths: NDArray[np.int64],
    q: Array,
    y: Array,
    J: Array,
    h: Array,
    hn: Array,
    M: Array,
    Mn: Array,
) -> None:  # pragma: no cover - compiled
    """One row of the network: ``y = net(q)`` and ``J = dy/dq`` by forward-mode derivatives.

    ``h``, ``hn`` (max width,) and ``M``, ``Mn`` (max width, in_dim) are scratch: the
    activations and their derivatives of the current and the next layer. The same
    arithmetic as :func:`forward` and :func:`jac_input` (sums in another order: equal to
    round-off).
    """
    c = widths[0]
    n_layers = widths.shape[0] - 1
    for i in range(c):
        h[i] = q[i]
    ofs = 0
    n_in = c
    for layer in range(n_layers):
        n_out = widths[layer + 1]
        bofs = ofs + n_out * n_in
        last = layer == n_layers - 1
        for j in range(n_out):
            a = 0.0
            row = ofs + j * n_in
            if layer == 0:  # dh_0/dq = I
                for i in range(n_in):
                    a += w[row + i] * h[i]
                    Mn[j, i] = w[row + i]
            else:  # one pass over the row of W: the activation and its derivatives
                for k in range(c):
                    Mn[j, k] = 0.0
                for i in range(n_in):
                    wji = w[row + i]
                    a += wji * h[i]
                    for k in range(c):
                        Mn[j, k] += wji * M[i, k]
            a += w[bofs + j]
            if last:
                y[j] = a
                for k in range(c):
                    J[j, k] = Mn[j, k]
            else:
                a = min(max(a, -500.0), 500.0)
                sg = 1.0 / (1.0 + np.exp(-a))
                hn[j] = sg
                slope = sg * (1.0 - sg)
                for k in range(c):
                    Mn[j, k] *= slope
        if not last:
            for j in range(n_out):
                h[j] = hn[j]
                for k in range(c):
                    M[j, k] = Mn[j, k]
        ofs = bofs + n_out
        n_in = n_out


#: :func:`_mlp_row_py` compiled (numba), for use inside other kernels.
mlp_row = njit(cache=True)(_mlp_row_py)


def _mlp_rows_py(
    w: Array, widths: NDArray[np.int64], q: Array, y: Array, J: Array
) -> None:  # pragma: no cover - compiled
    h, hn = np.empty(widths.max()), np.empty(widths.max())
    M, Mn = np.empty((widths.max(), widths[0])), np.empty((widths.max(), widths[0]))
    for r in range(q.shape[0]):
        mlp_row(w, widths, q[r], y[r], J[r], h, hn, M, Mn)


_mlp_rows = njit(cache=True)(_mlp_rows_py)


def output_and_jac_compiled(spec: NetworkSpec, w: ArrayLike, q: ArrayLike) -> tuple[Array, Array]:
    """:func:`forward` and :func:`jac_input` of a batch in one compiled pass (numba).

    For the many small batches of a filter's step, where numpy's per-call cost dominates;
    equal to the two numpy functions to round-off (tested).

    Parameters
    ----------
    spec : NetworkSpec
    w : array_like, shape (P,)
    q : array_like, shape (N, in_dim)

    Returns
    -------
    y : ndarray, shape (N, out_dim)
    J : ndarray, shape (N, out_dim, in_dim)
    """
    Q, _ = _as_batch(spec, q)
    wa = _check_weights(spec, w)
    y = np.empty((Q.shape[0], spec.out_dim))
    J = np.empty((Q.shape[0], spec.out_dim, spec.in_dim))
    _mlp_rows(wa, np.array(spec.widths, dtype=np.int64), np.ascontiguousarray(Q), y, J)
    return y, J


class NetworkModel(ForwardModelBase):
    """A network as a :class:`~mirrorsim.models.base.ForwardModel` (thesis Eq. 2.4).

    Two wirings:

    * ``inputs="u"`` (a static map): ``x_t = net(u_{t-1}; w)``. The "command" is what the
      network reads (the joint angles ``q`` for the arm), the state is its outcome (the hand
      position). ``J_x = 0``.
    * ``inputs="xu"`` (a dynamic model): ``x_t = net([x_{t-1}, u_{t-1}]; w)``; the network's
      input width must then be ``out_dim + control_dim``.

    The output function is the identity, ``y = x`` (override with your own ``g``).

    Parameters
    ----------
    spec : NetworkSpec
    inputs : {"u", "xu"}
    control_dim : int, optional
        Needed for ``inputs="xu"``; for ``"u"`` it is ``spec.in_dim``.
    """

    def __init__(
        self, spec: NetworkSpec, inputs: str = "u", control_dim: int | None = None
    ) -> None:
        if inputs not in ("u", "xu"):
            raise ValueError(f"inputs must be 'u' or 'xu', found {inputs!r}")
        self.spec = spec
        self.inputs = inputs
        self.state_dim = spec.out_dim
        self.output_dim = spec.out_dim
        self.param_dim = spec.n_params
        if inputs == "u":
            self.control_dim = spec.in_dim
        else:
            if control_dim is None or spec.out_dim + control_dim != spec.in_dim:
                raise ValueError(
                    f"inputs='xu' needs control_dim with out_dim + control_dim == in_dim ({spec.in_dim}), found {control_dim}"
                )
            self.control_dim = int(control_dim)

    def _input(self, x: Array, u: Array) -> Array:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        if self.inputs == "u":
            return u
        return np.concatenate([np.atleast_1d(np.asarray(x, dtype=float)), u])

    def step(self, x: Array, u: Array, w: Array) -> Array:
        return forward(self.spec, w, self._input(x, u))

    def step_batch(self, x: ArrayLike, u: ArrayLike, w: ArrayLike) -> Array:
        """``net(u_k)`` or ``net([x_k, u_k])`` for a batch, one pass: shape (n, out_dim)."""
        ua = np.atleast_2d(np.asarray(u, dtype=float))
        if self.inputs == "xu":
            xa = np.asarray(x, dtype=float).reshape(ua.shape[0], self.state_dim)
            ua = np.hstack([xa, ua])
        return np.atleast_2d(forward(self.spec, w, ua))

    def jac_x(self, x: Array, u: Array, w: Array) -> Array:
        if self.inputs == "u":
            return np.zeros((self.state_dim, self.state_dim))
        return jac_input(self.spec, w, self._input(x, u))[:, : self.state_dim]

    def jac_u(self, x: Array, u: Array, w: Array) -> Array:
        J = jac_input(self.spec, w, self._input(x, u))
        return J if self.inputs == "u" else J[:, self.state_dim :]

    def jac_w(self, x: Array, u: Array, w: Array) -> Array:
        return jac_weights(self.spec, w, self._input(x, u))

    def jac_g(self, x: Array) -> Array:
        return np.eye(self.state_dim)


@dataclass(frozen=True)
class NetworkOutput:
    """A network with fixed weights used as an output function ``y = g(q)`` (Eq. 2.2).

    Control by inference (Eq. 2.16-2.22, Fig. 2.4) needs ``g`` and ``J_g = dg/dq`` only;
    this wraps a learned network for that use.

    Parameters
    ----------
    spec : NetworkSpec
    weights : ndarray, shape (spec.n_params,)
    """

    spec: NetworkSpec
    weights: Array

    @property
    def input_dim(self) -> int:
        return self.spec.in_dim

    @property
    def output_dim(self) -> int:
        return self.spec.out_dim

    def output(self, q: ArrayLike) -> Array:
        """``g(q)``, shape (out_dim,) or (N, out_dim)."""
        return forward(self.spec, self.weights, q)

    def jac_g(self, q: ArrayLike) -> Array:
        """``dg/dq``, shape (out_dim, in_dim) or (N, out_dim, in_dim)."""
        return jac_input(self.spec, self.weights, q)
