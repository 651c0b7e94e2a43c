"""The action-understanding particle filter (thesis 3.3.2, 3.5, 3.6.1).

Each particle ``k`` is a hypothesis ``(x^k, i^k, w^k)``: a position, the index of the
internal model that drives it and a log weight. One step of the filter is

1. (switching="transition" only) each particle keeps its model with probability
   ``stay_probability``, else draws a new one from ``p(i | c)``: the explicit transition
   model ``p(i_t | i_{t-1})`` of 3.5;
2. importance sampling, Eq. 3.9: ``u ~ p(u | x_{t-1}, i)`` through the inverse model and
   ``x_t ~ p(x_t | x_{t-1}, u, i)`` through the forward model, drawn as their sum
   ``x_t = x_{t-1} + dt psi_i(x_{t-1}) + e``, ``e ~ N(0, (dt^2 sigma_i^2 + sigma_f^2 dt/0.04) I)``,
   which has exactly the distribution of the two draws (user pairs added with
   :func:`mirrorsim.understand.repertoire.add_pair` draw ``u`` then ``x`` through one
   vectorised call per pair);
3. weights, Eq. 3.10, in log space: ``log w_t = log w_{t-1} + log N(z_t | x_t, sigma_o^2 I)``;
4. the posterior over actions ``p(i_t | z_1:t) = sum_k w^k [i^k = i]`` (Monte Carlo
   marginalisation, 3.3.1), the belief moments (Eq. 3.11) and the impoverishment measure
   (Eq. 3.12-3.13, normalisation fixed: see :func:`kl_impoverishment`);
5. resampling (systematic, stratified, residual or multinomial) when the effective
   sample size falls below ``ess_fraction * N``;
6. injection (3.5): with switching="kl", when the KL exceeds ``kl_threshold``, a fraction
   ``inject_fraction`` of the particles is replaced by draws ``i ~ p(i | c)``,
   ``x ~ N_x`` (the current belief); with switching="fixed", ``inject_rate`` of them every
   step.

The filter state is per particle (model index and position), so the cost of a step is
O(particles), whatever the number of models: the prior decides which models get
particles (3.6.1). Steps 2-4 run fused in one numba kernel over chunks of
:data:`STEP_CHUNK` particles: each chunk draws its own noise (a xoshiro256++ stream
seeded from ``rng``), moves, weighs and sums its particles while they are in cache, and
systematic resampling is a branch-free O(N) merge per chunk. The chunks are parallel above
:data:`PARALLEL_MIN_PARTICLES` (serial below, where waking threads costs more than it
saves) and depend on N only, so a seed gives the same numbers on any number of threads.
The first frame (``dt = 0``), user pairs and the underflow recovery take the reference
kernels (``_predict_*``, ``_weigh``, numpy noise), which the tests hold the fused kernel
equal to. When every particle's likelihood underflows (all log-likelihoods below
``underflow_loglik``) the filter recovers by re-drawing all particles from ``p(i | c)``
around the observation, so the posterior is never NaN.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Sequence
from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from mirrorsim.gaussian import Moment
from mirrorsim.progress import track
from mirrorsim.small_linalg import cholesky_small
from mirrorsim.understand.decision import HOLD, THRESHOLD, Decision, Segment, decide, segment
from mirrorsim.understand.repertoire import DT_REF, Repertoire, propagate_pairs

__all__ = [
    "RESAMPLING",
    "SWITCHING",
    "FilterConfig",
    "FilterState",
    "FilterStep",
    "Recognition",
    "ActionFilter",
    "init_state",
    "filter_step",
    "recognize",
    "resample_indices",
    "weighted_moments",
    "kl_impoverishment",
    "effective_sample_size",
    "gaussian_kl",
    "model_posterior",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

RESAMPLING = ("systematic", "stratified", "residual", "multinomial")
SWITCHING = ("kl", "fixed", "transition", "none")

#: Floor added to the belief covariances in the KL (m^2): a cloud collapsed onto one point
#: gives a large, finite divergence instead of a failed Cholesky factor.
_COV_FLOOR = 1e-12


class FilterConfig(NamedTuple):
    """Settings of the particle filter.

    Attributes
    ----------
    n_particles : int
        ``N_s``; 500 in the thesis.
    resampling : str
        One of :data:`RESAMPLING`.
    ess_fraction : float
        Resample when the effective sample size is below ``ess_fraction * N`` (adaptive
        resampling); 1.0 resamples every step, 0.0 never (unless injecting).
    switching : str
        One of :data:`SWITCHING`: KL-triggered injection (3.5), a fixed injection rate, an
        explicit sticky transition model, or nothing.
    kl_threshold : float
        Injection is triggered when the KL of Eq. 3.13 exceeds it (switching="kl"). With
        the fixed normalisation the KL is about ``0.5 log(1 + q)``, ``q`` the squared
        Mahalanobis distance of the observation from the cloud, so 0.7 means the
        observation lies about 1.8 cloud-widths out. Chosen on human-like recordings
        (``mirrorsim.sim.demonstrator``, 500 particles; target decisions, or segments in
        the right order): 0.7 scored simple 17/20, complex 16/20, sequences 14/16,
        switches followed 20/20; 1.0 scored 19/20, 14/20, 7/16, 20/20; 2.0 followed
        only 14/20 switches (the reference kernels' random stream, per-model segments at
        0.5; the fused step's stream gives 0.7: 20/20, 18/20, 16/16 by the goal-level
        segments of docs/understanding.md, 20/20; 2.0: 17/20). A cloud that explains the hand well but with the wrong model
        (an approach holding still on its cup, where ``stop`` is right) is only noticed at
        a low threshold.
    inject_fraction : float
        Fraction of particles injected when triggered (switching="kl").
    inject_rate : float
        Fraction injected every step (switching="fixed").
    stay_probability : float
        ``p(i_t = i_{t-1})`` of the transition model (switching="transition"); a switch
        draws the new model from ``p(i | c)``.
    underflow_loglik : float
        If every particle's log-likelihood (relative to the density's peak) is below this,
        the likelihoods have underflowed (``exp(-745)`` is 0 in float64) and the filter
        re-draws its particles.
    dt : float
        Frame interval used by :meth:`ActionFilter.update` when none is given [s].
    observation : {"gaussian", "student-t"}
        Observation model of a phase-indexed repertoire
        (:mod:`mirrorsim.understand.primitives`): Gaussian, or Student-t with ``dof``
        degrees of freedom for trackers with outliers. The compiled potential-field
        kernels are Gaussian only (a ValueError names this).
    dof : float
        Degrees of freedom of the Student-t.
    start : {"beginning", "anywhere"}
        Initial phase of a phase-indexed repertoire: 0, or uniform (recordings that start
        in the middle of an action).
    """

    n_particles: int = 500
    resampling: str = "systematic"
    ess_fraction: float = 0.5
    switching: str = "kl"
    kl_threshold: float = 0.7
    inject_fraction: float = 0.1
    inject_rate: float = 0.02
    stay_probability: float = 0.98
    underflow_loglik: float = -745.0
    dt: float = DT_REF
    observation: str = "gaussian"
    dof: float = 4.0
    start: str = "beginning"

    def validate(self) -> FilterConfig:
        """Return self, or raise ValueError naming the bad setting."""
        if int(self.n_particles) != self.n_particles or self.n_particles < 1:
            raise ValueError(f"n_particles must be an integer >= 1, found {self.n_particles}")
        if self.resampling not in RESAMPLING:
            raise ValueError(f"resampling must be one of {RESAMPLING}, found {self.resampling!r}")
        if self.switching not in SWITCHING:
            raise ValueError(f"switching must be one of {SWITCHING}, found {self.switching!r}")
        for name in ("ess_fraction", "inject_fraction", "inject_rate", "stay_probability"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], found {v}")
        if not self.kl_threshold > 0 or not self.dt > 0:
            raise ValueError("kl_threshold and dt must be > 0")
        if self.observation not in ("gaussian", "student-t"):
            raise ValueError(
                f"observation must be 'gaussian' or 'student-t', found {self.observation!r}"
            )
        if self.start not in ("beginning", "anywhere"):
            raise ValueError(f"start must be 'beginning' or 'anywhere', found {self.start!r}")
        if not self.dof > 0:
            raise ValueError(f"dof must be > 0, found {self.dof}")
        return self


#: The default settings (500 particles, systematic, KL injection).
DEFAULT_CONFIG = FilterConfig()


class FilterState(NamedTuple):
    """The particle set; the filter never changes its arrays in place.

    The filter's ``logw`` is read-only; after resampling it is one array shared by all
    states of that size.

    Attributes
    ----------
    x : ndarray, shape (N, d)
        Positions.
    model : ndarray of int64, shape (N,)
        Internal-model index of each particle.
    logw : ndarray, shape (N,)
        Normalised log weights (``logsumexp(logw) = 0``).
    """

    x: Array
    model: IntArray
    logw: Array


class FilterStep(NamedTuple):
    """What one update reports.

    Attributes
    ----------
    posterior : ndarray, shape (M,)
        ``p(i_t | z_1:t)`` after weighting with ``z_t`` (before any injection).
    mean : ndarray, shape (d,)
        Weighted state mean ``mu_x`` (Eq. 3.11).
    cov : ndarray, shape (d, d)
        Weighted state covariance ``Sigma_x`` (Eq. 3.11).
    ess : float
        Effective sample size ``1 / sum w^2`` before resampling.
    kl : float
        Impoverishment measure, Eq. 3.13 (normalised; see :func:`kl_impoverishment`).
    injected : int
        Number of particles injected at the end of this step.
    resampled : bool
    underflow : bool
        Every particle's likelihood had underflowed; the particles were re-drawn.
    """

    posterior: Array
    mean: Array
    cov: Array
    ess: float
    kl: float
    injected: int
    resampled: bool
    underflow: bool


# --------------------------------------------------------------------------- kernels


# The two kernels below are the same code, with prange and with range: a shared helper
# inlined into the serial loop ran 6x slower, and numba's cache cannot hold one Python
# function compiled twice. tests/understand/test_filter.py checks they agree bit for bit.


@njit(parallel=True, fastmath=False, cache=True)
def _predict_parallel(
    x, model, noise, goal, gain, vmax, obst, kobs, rho, sig_i, sig_f, dt, z, inv_var_o
):  # pragma: no cover - compiled
    """Eq. 3.9 + 3.10 for all particles: new positions and log-likelihoods (peak = 0).

    ``x_t = x + dt psi_i(x) + std_i e`` with ``std_i^2 = dt^2 sigma_i^2 + sigma_f^2 dt/0.04``
    and ``e = noise[k]``; ``ll = -|z - x_t|^2 / (2 sigma_o^2)``.
    """
    N, d = x.shape
    out = np.empty((N, d))
    ll = np.empty(N)
    for k in prange(N):
        m = model[k]
        r2 = 0.0
        for j in range(d):
            diff = x[k, j] - obst[m, j]
            r2 += diff * diff
        bump = 0.0
        if kobs[m] != 0.0:
            bump = kobs[m] * np.exp(-r2 / (2.0 * rho[m] * rho[m])) / rho[m]
        s2 = 0.0
        for j in range(d):
            a = gain[m] * (goal[m, j] - x[k, j]) + bump * (x[k, j] - obst[m, j])
            out[k, j] = a
            s2 += a * a
        scale = 1.0
        if s2 > vmax[m] * vmax[m]:
            scale = vmax[m] / np.sqrt(s2)
        std = np.sqrt(dt * dt * sig_i[m] * sig_i[m] + sig_f[m] * sig_f[m] * (dt / 0.04))
        q = 0.0
        for j in range(d):
            v = x[k, j] + dt * scale * out[k, j] + std * noise[k, j]
            out[k, j] = v
            e = z[j] - v
            q += e * e
        ll[k] = -0.5 * q * inv_var_o
    return out, ll


@njit(fastmath=False, cache=True)
def _predict_serial(
    x, model, noise, goal, gain, vmax, obst, kobs, rho, sig_i, sig_f, dt, z, inv_var_o
):  # pragma: no cover - compiled
    """The serial twin of :func:`_predict_parallel` (for small particle sets)."""
    N, d = x.shape
    out = np.empty((N, d))
    ll = np.empty(N)
    for k in range(N):
        m = model[k]
        r2 = 0.0
        for j in range(d):
            diff = x[k, j] - obst[m, j]
            r2 += diff * diff
        bump = 0.0
        if kobs[m] != 0.0:
            bump = kobs[m] * np.exp(-r2 / (2.0 * rho[m] * rho[m])) / rho[m]
        s2 = 0.0
        for j in range(d):
            a = gain[m] * (goal[m, j] - x[k, j]) + bump * (x[k, j] - obst[m, j])
            out[k, j] = a
            s2 += a * a
        scale = 1.0
        if s2 > vmax[m] * vmax[m]:
            scale = vmax[m] / np.sqrt(s2)
        std = np.sqrt(dt * dt * sig_i[m] * sig_i[m] + sig_f[m] * sig_f[m] * (dt / 0.04))
        q = 0.0
        for j in range(d):
            v = x[k, j] + dt * scale * out[k, j] + std * noise[k, j]
            out[k, j] = v
            e = z[j] - v
            q += e * e
        ll[k] = -0.5 * q * inv_var_o
    return out, ll


#: Below this many particles the serial kernel is used: waking threads costs more than it
#: saves (and a busy machine makes spinning threads much worse).
PARALLEL_MIN_PARTICLES = 20_000


@njit(cache=True)
def _sorted_inverse_cdf(weights, u):  # pragma: no cover - compiled
    """Indices ``idx[n] = min{k : cumsum(w)[k] > u[n]}`` for sorted ``u`` in [0, 1), O(N)."""
    N = weights.shape[0]
    n_out = u.shape[0]
    idx = np.empty(n_out, dtype=np.int64)
    total = 0.0
    for k in range(N):
        total += weights[k]
    k = 0
    c = weights[0] / total
    for n in range(n_out):
        while u[n] >= c and k < N - 1:
            k += 1
            c += weights[k] / total
        idx[n] = k
    return idx


@njit(cache=True)
def _chunk_max(logw_prev, ll, lw, lo, hi):  # pragma: no cover - compiled
    mx = -np.inf
    mll = -np.inf
    for k in range(lo, hi):
        v = logw_prev[k] + ll[k]
        lw[k] = v
        if v > mx:
            mx = v
        if ll[k] > mll:
            mll = ll[k]
    return mx, mll


@njit(cache=True)
def _chunk_sumexp(lw, mx, lo, hi):  # pragma: no cover - compiled
    tot = 0.0
    for k in range(lo, hi):
        tot += np.exp(lw[k] - mx)
    return tot


@njit(cache=True)
def _chunk_normalise(lw, w, x, model, lse, lo, hi, post, mu):  # pragma: no cover - compiled
    d = x.shape[1]
    sw2 = 0.0
    for k in range(lo, hi):
        lw[k] -= lse
        wk = np.exp(lw[k])
        w[k] = wk
        sw2 += wk * wk
        post[model[k]] += wk
        for i in range(d):
            mu[i] += wk * x[k, i]
    return sw2


@njit(cache=True)
def _chunk_scatter(w, x, mu, z, lo, hi, cov, sz):  # pragma: no cover - compiled
    d = x.shape[1]
    for k in range(lo, hi):
        wk = w[k]
        for i in range(d):
            ei = x[k, i] - mu[i]
            fi = x[k, i] - z[i]
            for j in range(i + 1):
                cov[i, j] += wk * ei * (x[k, j] - mu[j])
                sz[i, j] += fi * (x[k, j] - z[j])


@njit(parallel=True, cache=True)
def _weigh_chunks(logw_prev, ll, x, model, z, n_models, n_chunks):  # pragma: no cover
    """Eq. 3.10 and the summaries of the weighted set, in ``n_chunks`` parallel chunks.

    Returns the normalised log weights and weights, the posterior over models, the belief
    moments of Eq. 3.11, the observation spread of Eq. 3.12 (normalised), the ESS and the
    largest log-likelihood: the same as :func:`model_posterior`, :func:`weighted_moments`
    and the ``Sigma_z`` of :func:`kl_impoverishment` (tested). Each chunk writes its own
    partial sums, which are then added, so the result does not depend on the threads.
    """
    N, d = x.shape
    bounds = np.linspace(0, N, n_chunks + 1).astype(np.int64)
    lw = np.empty(N)
    w = np.empty(N)
    cmx = np.empty(n_chunks)
    cmll = np.empty(n_chunks)
    for c in prange(n_chunks):
        cmx[c], cmll[c] = _chunk_max(logw_prev, ll, lw, bounds[c], bounds[c + 1])
    mx = cmx.max()
    csum = np.empty(n_chunks)
    for c in prange(n_chunks):
        csum[c] = _chunk_sumexp(lw, mx, bounds[c], bounds[c + 1])
    lse = mx + np.log(csum.sum())
    cpost = np.zeros((n_chunks, n_models))
    cmu = np.zeros((n_chunks, d))
    csw2 = np.empty(n_chunks)
    for c in prange(n_chunks):
        csw2[c] = _chunk_normalise(lw, w, x, model, lse, bounds[c], bounds[c + 1], cpost[c], cmu[c])
    post = cpost.sum(axis=0)
    post /= post.sum()
    mu = cmu.sum(axis=0)
    sw2 = csw2.sum()
    ccov = np.zeros((n_chunks, d, d))
    csz = np.zeros((n_chunks, d, d))
    for c in prange(n_chunks):
        _chunk_scatter(w, x, mu, z, bounds[c], bounds[c + 1], ccov[c], csz[c])
    cov = ccov.sum(axis=0)
    sz = csz.sum(axis=0)
    norm = 1.0 - sw2
    for i in range(d):
        for j in range(i + 1):
            cv = cov[i, j] / norm if norm > 1e-12 else 0.0
            cov[i, j] = cv
            cov[j, i] = cv
            q = sz[i, j] / N
            sz[i, j] = q
            sz[j, i] = q
    return lw, w, post, mu, cov, sz, 1.0 / sw2, cmll.max()


@njit(cache=True)
def _weigh_serial(logw_prev, ll, x, model, z, n_models):  # pragma: no cover - compiled
    """:func:`_weigh_chunks` in one chunk, without waking the thread pool."""
    N, d = x.shape
    lw = np.empty(N)
    w = np.empty(N)
    mx, mll = _chunk_max(logw_prev, ll, lw, 0, N)
    lse = mx + np.log(_chunk_sumexp(lw, mx, 0, N))
    post = np.zeros(n_models)
    mu = np.zeros(d)
    sw2 = _chunk_normalise(lw, w, x, model, lse, 0, N, post, mu)
    post /= post.sum()
    cov = np.zeros((d, d))
    sz = np.zeros((d, d))
    _chunk_scatter(w, x, mu, z, 0, N, cov, sz)
    norm = 1.0 - sw2
    for i in range(d):
        for j in range(i + 1):
            cv = cov[i, j] / norm if norm > 1e-12 else 0.0
            cov[i, j] = cv
            cov[j, i] = cv
            q = sz[i, j] / N
            sz[i, j] = q
            sz[j, i] = q
    return lw, w, post, mu, cov, sz, 1.0 / sw2, mll


#: Chunks of the parallel weighting: fixed, so that a seed gives the same numbers (to
#: rounding) whatever the number of threads (the partial sums are added in one order).
WEIGH_CHUNKS = 16


def _weigh(logw_prev, ll, x, model, z, n_models):
    """Serial below :data:`PARALLEL_MIN_PARTICLES`, in :data:`WEIGH_CHUNKS` chunks above."""
    if x.shape[0] >= PARALLEL_MIN_PARTICLES:
        return _weigh_chunks(logw_prev, ll, x, model, z, n_models, WEIGH_CHUNKS)
    return _weigh_serial(logw_prev, ll, x, model, z, n_models)


def _field_arrays(rep: Repertoire) -> tuple[Array, ...]:
    """The potential fields' arrays in the kernels' order: goal, gain, vmax, obstacle, its gain, rho."""
    return (
        rep.goal,
        rep.gain,
        rep.max_speed,
        rep.obstacle,
        rep.obstacle_gain,
        rep.obstacle_radius,
    )


def _weigh_at(logw_prev, x, model, z, inv_var_o, n_models):
    """The step without the fused kernel: log-likelihoods of ``x``, :func:`_weigh`, the KL."""
    e = x - z
    ll = -0.5 * inv_var_o * np.einsum("ij,ij->i", e, e)
    lw, w, posterior, mu, cov, sz, ess, max_ll = _weigh(logw_prev, ll, x, model, z, n_models)
    return lw, w, posterior, mu, cov, ess, max_ll, _kl_small(mu, cov, z, sz)


@njit(parallel=True, cache=True)
def _gather_parallel(x, model, idx):  # pragma: no cover - compiled
    """``x[idx], model[idx]`` on all threads (the resampling copy)."""
    n = idx.shape[0]
    d = x.shape[1]
    xo = np.empty((n, d))
    mo = np.empty(n, dtype=np.int64)
    for k in prange(n):
        a = idx[k]
        mo[k] = model[a]
        for j in range(d):
            xo[k, j] = x[a, j]
    return xo, mo


# --------------------------------------------------------------------------- fused step
#
# The common step (dt > 0, no user pairs) runs in chunks of :data:`STEP_CHUNK` particles;
# each chunk draws its own noise, moves and weighs its particles and adds up its partial
# sums while they are in cache (one pass to move, one to exponentiate). The chunks depend
# on N only, so a seed gives the same numbers on any number of threads.
#
# Normal deviates come from a per-chunk xoshiro256++ stream (Blackman and Vigna 2021)
# seeded through splitmix64 from one 64-bit draw of the caller's Generator per chunk and
# step, turned into N(0, 1) by numpy's own 256-layer ziggurat (the algorithm of
# ``Generator.standard_normal``). Inline in the loop this costs ~3 ns a deviate here,
# against ~10 ns for a call into a numpy bit generator (tested for the distribution).

#: Particles per chunk of the fused step (serial below :data:`PARALLEL_MIN_PARTICLES`).
STEP_CHUNK = 2048

_ZIG_R = 3.6541528853610087963519472518  # the start of the ziggurat's tail


def _ziggurat_tables() -> tuple[NDArray[np.uint64], Array, Array]:
    """``ki, wi, fi`` of the 256-layer ziggurat for 52-bit magnitudes (Marsaglia and Tsang 2000).

    Each layer, and the base with the tail beyond ``r``, has the area ``v`` under
    ``f(x) = exp(-x^2 / 2)``; the tables match numpy's to 1e-13 (numpy rounded ``v``).
    """
    r = _ZIG_R

    def f(x: float) -> float:
        return math.exp(-0.5 * x * x)

    v = r * f(r) + math.sqrt(math.pi / 2.0) * math.erfc(r / math.sqrt(2.0))
    scale = 2.0**52
    ki = np.zeros(256, dtype=np.uint64)
    wi = np.zeros(256)
    fi = np.zeros(256)
    q = v / f(r)
    ki[0] = int(r / q * scale)
    wi[0], wi[255] = q / scale, r / scale
    fi[0], fi[255] = 1.0, f(r)
    dn = tn = r
    for i in range(254, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + f(dn)))
        ki[i + 1] = int(dn / tn * scale)
        tn = dn
        fi[i] = f(dn)
        wi[i] = dn / scale
    return ki, wi, fi


_ZIG_KI, _ZIG_WI, _ZIG_FI = _ziggurat_tables()
_U64 = np.uint64


@njit(cache=True)
def _splitmix64(z):  # pragma: no cover - compiled
    """The next splitmix64 state and output."""
    z = z + _U64(0x9E3779B97F4A7C15)
    y = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    y = (y ^ (y >> _U64(27))) * _U64(0x94D049BB133111EB)
    return z, y ^ (y >> _U64(31))


@njit(cache=True)
def _xoshiro_seed(seed):  # pragma: no cover - compiled
    """A xoshiro256++ state from a 64-bit seed (four splitmix64 outputs, as its authors advise)."""
    z, s0 = _splitmix64(_U64(seed))
    z, s1 = _splitmix64(z)
    z, s2 = _splitmix64(z)
    z, s3 = _splitmix64(z)
    return s0, s1, s2, s3


@njit(inline="always")
def _xoshiro_next(s0, s1, s2, s3):  # pragma: no cover - compiled
    """xoshiro256++: ``(output, new state)``."""
    a = s0 + s3
    out = ((a << _U64(23)) | (a >> _U64(41))) + s0
    t = s1 << _U64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _U64(45)) | (s3 >> _U64(19))
    return out, s0, s1, s2, s3


@njit(inline="always")
def _xoshiro_uniform(s0, s1, s2, s3):  # pragma: no cover - compiled
    """A uniform in [0, 1) with 53 random bits."""
    r, s0, s1, s2, s3 = _xoshiro_next(s0, s1, s2, s3)
    return (r >> _U64(11)) * (1.0 / 9007199254740992.0), s0, s1, s2, s3


@njit(inline="always")
def _ziggurat_decode(r):  # pragma: no cover - compiled
    """Layer, 52-bit magnitude and signed candidate of one 64-bit draw (numpy's layout)."""
    idx = r & _U64(0xFF)
    r >>= _U64(8)
    rabs = (r >> _U64(1)) & _U64(0x000FFFFFFFFFFFFF)
    # the sign as a factor: a branch on a random bit mispredicts half the time
    return idx, rabs, rabs * _ZIG_WI[idx] * (1.0 - 2.0 * (r & _U64(1)))


@njit(inline="always")
def _xoshiro_normal(s0, s1, s2, s3):  # pragma: no cover - compiled
    """A standard normal deviate by numpy's ziggurat; ``(value, new state)``.

    The common case (98.8 % of draws) inline, the rest in :func:`_xoshiro_normal_rare`.
    """
    r, s0, s1, s2, s3 = _xoshiro_next(s0, s1, s2, s3)
    idx, rabs, x = _ziggurat_decode(r)
    if rabs < _ZIG_KI[idx]:
        return x, s0, s1, s2, s3
    return _xoshiro_normal_rare(idx, rabs, x, s0, s1, s2, s3)


@njit(cache=True)
def _xoshiro_normal_rare(idx, rabs, x, s0, s1, s2, s3):  # pragma: no cover - compiled
    """The ziggurat's tail and wedges for a draw outside its rectangles; redraws on rejection."""
    while True:
        if idx == 0:  # the tail beyond r (Marsaglia 1964)
            while True:
                u1, s0, s1, s2, s3 = _xoshiro_uniform(s0, s1, s2, s3)
                u2, s0, s1, s2, s3 = _xoshiro_uniform(s0, s1, s2, s3)
                xx = -math.log1p(-u1) / _ZIG_R
                yy = -math.log1p(-u2)
                if yy + yy > xx * xx:
                    t = _ZIG_R + xx
                    return (-t if (rabs >> _U64(8)) & _U64(1) else t), s0, s1, s2, s3
        u, s0, s1, s2, s3 = _xoshiro_uniform(s0, s1, s2, s3)
        if (_ZIG_FI[idx - 1] - _ZIG_FI[idx]) * u + _ZIG_FI[idx] < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        r, s0, s1, s2, s3 = _xoshiro_next(s0, s1, s2, s3)
        idx, rabs, x = _ziggurat_decode(r)
        if rabs < _ZIG_KI[idx]:
            return x, s0, s1, s2, s3


@njit(cache=True)
def _normals(seed, n):  # pragma: no cover - compiled
    """``n`` deviates of the stream seeded by ``seed`` (for the tests)."""
    s0, s1, s2, s3 = _xoshiro_seed(seed)
    out = np.empty(n)
    for k in range(n):
        out[k], s0, s1, s2, s3 = _xoshiro_normal(s0, s1, s2, s3)
    return out


@njit(cache=True)
def _step_chunk(p, out, c, seed, lo, hi):  # pragma: no cover - compiled
    """Move, weigh and sum particles ``lo:hi`` (Eq. 3.9, 3.10, 3.11, 3.12); d = 2 or 3.

    The arithmetic of :func:`_predict_serial` with the chunk's own noise, then
    ``w = exp(lw - max_chunk lw)`` and the partial sums ``acc = [max lw, max ll, sum w,
    sum w^2, sum w e, sum w e e^T, sum e e^T]`` (``e = x - z``; the d x d sums row-major,
    lower triangle filled) and ``post[i] = sum w [model = i]``. Scalars throughout: sums
    kept in arrays cost a store-to-load round trip per particle and term.

    ``p = (x, model, logw, goal, gain, vmax, obst, kobs, rho, std, dt, z, inv_var_o)``
    (``std`` per model, :func:`_model_std`); ``out = (x_out, lw, w, post, acc)``, the
    last two with one row per chunk (``c``).
    """
    x, model, logw, goal, gain, vmax, obst, kobs, rho, std, dt, z, inv_var_o = p
    x_out, lw, w, post, acc = out[0], out[1], out[2], out[3][c], out[4][c]
    d = x.shape[1]
    three = d == 3
    z0, z1 = z[0], z[1]
    z2 = z[2] if three else 0.0
    s0, s1, s2, s3 = _xoshiro_seed(seed)
    mx = -np.inf
    mll = -np.inf
    for k in range(lo, hi):
        m = model[k]
        x0, x1 = x[k, 0], x[k, 1]
        x2 = x[k, 2] if three else 0.0
        bump = 0.0
        if kobs[m] != 0.0:
            o0, o1 = x0 - obst[m, 0], x1 - obst[m, 1]
            o2 = x2 - obst[m, 2] if three else 0.0
            r2 = o0 * o0 + o1 * o1 + o2 * o2
            bump = kobs[m] * np.exp(-r2 / (2.0 * rho[m] * rho[m])) / rho[m]
        g = gain[m]
        a0 = g * (goal[m, 0] - x0) + bump * (x0 - obst[m, 0])
        a1 = g * (goal[m, 1] - x1) + bump * (x1 - obst[m, 1])
        a2 = g * (goal[m, 2] - x2) + bump * (x2 - obst[m, 2]) if three else 0.0
        sq = a0 * a0 + a1 * a1 + a2 * a2
        step = dt
        if sq > vmax[m] * vmax[m]:
            step = dt * (vmax[m] / np.sqrt(sq))
        sd = std[m]
        e0, s0, s1, s2, s3 = _xoshiro_normal(s0, s1, s2, s3)
        e1, s0, s1, s2, s3 = _xoshiro_normal(s0, s1, s2, s3)
        v0 = x0 + step * a0 + sd * e0
        v1 = x1 + step * a1 + sd * e1
        x_out[k, 0] = v0
        x_out[k, 1] = v1
        r0, r1 = z0 - v0, z1 - v1
        q = r0 * r0 + r1 * r1
        if three:
            e2, s0, s1, s2, s3 = _xoshiro_normal(s0, s1, s2, s3)
            v2 = x2 + step * a2 + sd * e2
            x_out[k, 2] = v2
            q += (z2 - v2) * (z2 - v2)
        ll = -0.5 * q * inv_var_o
        v = logw[k] + ll
        lw[k] = v
        mx = max(mx, v)
        mll = max(mll, ll)
    t0 = t2 = m0 = m1 = m2 = 0.0
    c00 = c10 = c11 = c20 = c21 = c22 = 0.0
    q00 = q10 = q11 = q20 = q21 = q22 = 0.0
    post[:] = 0.0
    for k in range(lo, hi):
        wk = np.exp(lw[k] - mx)
        w[k] = wk
        t0 += wk
        t2 += wk * wk
        post[model[k]] += wk
        e0, e1 = x_out[k, 0] - z0, x_out[k, 1] - z1
        e2 = x_out[k, 2] - z2 if three else 0.0
        m0 += wk * e0
        m1 += wk * e1
        p00, p10, p11 = e0 * e0, e1 * e0, e1 * e1
        c00 += wk * p00
        c10 += wk * p10
        c11 += wk * p11
        q00 += p00
        q10 += p10
        q11 += p11
        if three:
            m2 += wk * e2
            p20, p21, p22 = e2 * e0, e2 * e1, e2 * e2
            c20 += wk * p20
            c21 += wk * p21
            c22 += wk * p22
            q20 += p20
            q21 += p21
            q22 += p22
    acc[:] = 0.0
    acc[0], acc[1], acc[2], acc[3] = mx, mll, t0, t2
    acc[4], acc[5] = m0, m1
    c, q = acc[4 + d : 4 + d + d * d], acc[4 + d + d * d :]
    c[0], c[d], c[d + 1] = c00, c10, c11
    q[0], q[d], q[d + 1] = q00, q10, q11
    if three:
        acc[6] = m2
        c[6], c[7], c[8] = c20, c21, c22
        q[6], q[7], q[8] = q20, q21, q22


@functools.lru_cache(maxsize=8)
def _chunk_bounds(n: int) -> IntArray:
    """The chunks of the fused step for ``n`` particles: ``ceil(n / STEP_CHUNK)`` near-equal."""
    nc = -(-n // STEP_CHUNK)
    bounds = np.arange(nc + 1, dtype=np.int64) * n // nc
    bounds.flags.writeable = False
    return bounds


@njit(cache=True)
def _model_std(sig_i, sig_f, dt):  # pragma: no cover - compiled
    """``std_i = sqrt(dt^2 sigma_i^2 + sigma_f^2 dt / 0.04)`` per model."""
    out = np.empty(sig_i.shape[0])
    for m in range(sig_i.shape[0]):
        out[m] = np.sqrt(dt * dt * sig_i[m] * sig_i[m] + sig_f[m] * sig_f[m] * (dt / 0.04))
    return out


@njit(parallel=True, cache=True)
def _step_parallel(p, out, seeds, bounds):  # pragma: no cover - compiled
    """All chunks of :func:`_step_chunk` on all threads."""
    for c in prange(seeds.shape[0]):
        _step_chunk(p, out, c, seeds[c], bounds[c], bounds[c + 1])


@njit(cache=True)
def _step_serial(p, out, seeds, bounds):  # pragma: no cover - compiled
    """The serial twin of :func:`_step_parallel`."""
    for c in range(seeds.shape[0]):
        _step_chunk(p, out, c, seeds[c], bounds[c], bounds[c + 1])


@njit(cache=True)
def _kl_small(mu_p, cov_p, mu_q, cov_q):  # pragma: no cover - compiled
    """:func:`gaussian_kl` compiled, with the floor ``_COV_FLOOR I`` added to both covariances.

    ``KL = [|Lq^-1 Lp|_F^2 + |Lq^-1 (mu_q - mu_p)|^2 - d + 2 log(|Lq| / |Lp|)] / 2``
    (tested equal to :func:`gaussian_kl`); numpy's linalg calls took ~60 us a frame.
    """
    d = mu_p.shape[0]
    lp = cholesky_small(cov_p + _COV_FLOOR * np.eye(d), -np.inf)
    lq = cholesky_small(cov_q + _COV_FLOOR * np.eye(d), -np.inf)
    r = mu_q - mu_p
    tr = 0.0
    for c in range(d):  # column c of Lq^-1 Lp by forward substitution
        col = np.zeros(d)
        for i in range(d):
            t = lp[i, c]
            for k in range(i):
                t -= lq[i, k] * col[k]
            col[i] = t / lq[i, i]
            tr += col[i] * col[i]
    rr = 0.0
    for i in range(d):
        t = r[i]
        for k in range(i):
            t -= lq[i, k] * r[k]
        r[i] = t / lq[i, i]
        rr += r[i] * r[i]
    ld = 0.0
    for i in range(d):
        ld += np.log(lq[i, i]) - np.log(lp[i, i])
    return 0.5 * (tr + rr - d + 2.0 * ld)


@njit(cache=True)
def _combine_chunks(post, acc, z, n):  # pragma: no cover - compiled
    """The chunks' partial sums of :func:`_step_chunk` added in chunk order.

    Returns the posterior over models, the belief moments of Eq. 3.11, the ESS, the
    largest log-likelihood, ``logsumexp(lw)``, the KL of Eq. 3.13 (:func:`_kl_small`),
    each chunk's factor ``exp(max_c - max)`` (its weights times it are on one scale) and
    its mass.
    The covariance is taken about ``z``, ``sum w (x - z)(x - z)^T / sum w - (mu - z)(mu - z)^T``:
    the cloud lies near the observation, so this loses no digits that matter (the
    rounding is ``eps |mu - z|^2``, against the floor of 1e-12 m^2 added in the KL).
    """
    nc, n_models = post.shape
    d = z.shape[0]
    mx = -np.inf
    mll = -np.inf
    for c in range(nc):
        mx = max(mx, acc[c, 0])
        mll = max(mll, acc[c, 1])
    f = np.exp(acc[:, 0] - mx)
    mass = acc[:, 2] * f
    sums = np.zeros(acc.shape[1])
    p = np.zeros(n_models)
    for c in range(nc):
        fc = f[c]
        sums[2] += acc[c, 2] * fc
        sums[3] += acc[c, 3] * fc * fc
        for i in range(4, 4 + d + d * d):
            sums[i] += acc[c, i] * fc
        for i in range(4 + d + d * d, acc.shape[1]):
            sums[i] += acc[c, i]
        for i in range(n_models):
            p[i] += post[c, i] * fc
    s0, s2 = sums[2], sums[3]
    p /= p.sum()
    dm = sums[4 : 4 + d] / s0
    mu = z + dm
    norm = 1.0 - s2 / (s0 * s0)
    cov = np.zeros((d, d))
    sz = np.zeros((d, d))
    for i in range(d):
        for j in range(i + 1):
            cv = (sums[4 + d + i * d + j] / s0 - dm[i] * dm[j]) / norm if norm > 1e-12 else 0.0
            cov[i, j] = cv
            cov[j, i] = cv
            q = sums[4 + d + d * d + i * d + j] / n
            sz[i, j] = q
            sz[j, i] = q
    kl = _kl_small(mu, cov, z, sz)
    return p, mu, cov, s0 * s0 / s2, mll, mx + np.log(s0), kl, f, mass


@njit(cache=True)
def _systematic_chunk(p, plan, c):  # pragma: no cover - compiled
    """Outputs ``n_lo:n_hi`` of systematic resampling, all falling in chunk ``lo:hi``.

    Output ``i`` copies the particle whose cumulative weight first exceeds
    ``(u0 + i) / N * total`` (the chunk's weights times ``f[c]`` are on the common scale;
    ``start[c]`` is the common-scale mass before the chunk). Without branches on the
    weights: particle ``k`` owns outputs ``[e_{k-1}, e_k)``, ``e_k = ceil(C_k N / total - u0)``,
    so each particle marks ``e_{k-1}`` (a later particle with the same ``e`` overwrites
    the mark of one that owns nothing) and a running maximum over the marks spreads the
    owners; a loop that walks the cumulative sum mispredicts about once a particle and
    took three times as long. ``p = (w, x, model, bounds, x_res, m_res)``, ``plan`` from
    :func:`_systematic_plan`.
    """
    w, x, model, bounds, x_res, m_res = p
    start, first, total, f, u0 = plan
    lo, hi, n_lo, n_hi = bounds[c], bounds[c + 1], first[c], first[c + 1]
    if n_lo == n_hi:
        return
    n, d = x_res.shape
    a = n / total * f[c]
    b = start[c] * n / total - u0
    for i in range(n_lo, n_hi):
        m_res[i] = -1
    cum = 0.0
    e = n_lo
    for k in range(lo, hi):
        if e < n_hi:
            m_res[e] = k
        cum += w[k]
        e = min(max(math.ceil(cum * a + b), e), n_hi)
    k = lo
    for i in range(n_lo, n_hi):
        k = max(k, m_res[i])
        m_res[i] = model[k]
        for j in range(d):
            x_res[i, j] = x[k, j]


@njit(cache=True)
def _systematic_plan(mass, f, u0, n):  # pragma: no cover - compiled
    """Each chunk's mass before it, its first output index (``n`` outputs in all), the total."""
    nc = mass.shape[0]
    start = np.zeros(nc + 1)
    for c in range(nc):
        start[c + 1] = start[c] + mass[c]
    total = start[nc]
    first = np.empty(nc + 1, dtype=np.int64)
    first[0] = 0
    first[nc] = n
    for c in range(1, nc):
        v = math.ceil(start[c] / total * n - u0)
        first[c] = min(max(v, first[c - 1]), n)
    return start, first, total, f, u0


@njit(parallel=True, cache=True)
def _systematic_parallel(p, plan):  # pragma: no cover - compiled
    """Systematic resampling of the fused step and the copy of the survivors, on all threads."""
    for c in prange(plan[3].shape[0]):
        _systematic_chunk(p, plan, c)


@njit(cache=True)
def _systematic_serial(p, plan):  # pragma: no cover - compiled
    """The serial twin of :func:`_systematic_parallel`."""
    for c in range(plan[3].shape[0]):
        _systematic_chunk(p, plan, c)


class _Scratch(threading.local):
    """Per-thread work arrays of the fused step, reused from frame to frame.

    Fresh multi-megabyte arrays each frame cost more than the arithmetic: freed at once,
    glibc returns them to the system and the next frame page-faults them back (~3 us a
    4-KiB page on this VM, 5 ns per particle for each 8-byte-per-particle array). Only
    arrays that never leave :func:`filter_step` live here.
    """

    def __init__(self) -> None:
        self.arrays: dict[str, Array] = {}


_SCRATCH = _Scratch()


@functools.lru_cache(maxsize=8)
def _uniform_logw(n: int) -> Array:
    """``log(1/n)`` n times, read-only and shared by every state of ``n`` equal weights.

    States are never changed in place, and a fresh 8-byte-per-particle array each frame
    page-faults (see :class:`_Scratch`).
    """
    logw = np.full(n, -math.log(n))
    logw.flags.writeable = False
    return logw


def _scratch(name: str, shape: tuple[int, ...]) -> Array:
    """The calling thread's work array ``name`` of ``shape`` (contents undefined)."""
    a = _SCRATCH.arrays.get(name)
    if a is None or a.shape != shape:
        a = np.empty(shape)
        _SCRATCH.arrays[name] = a
    return a


# --------------------------------------------------------------------------- pieces


def resample_indices(weights: ArrayLike, n: int, method: str, rng: np.random.Generator) -> IntArray:
    """Ancestor indices drawn according to ``weights`` (normalised here).

    Parameters
    ----------
    weights : array_like, shape (N,)
        Non-negative, positive sum.
    n : int
        Number of indices to draw.
    method : str
        ``"systematic"`` (one uniform, ``u_n = (U + n) / n``), ``"stratified"`` (one uniform
        per stratum), ``"multinomial"`` (sorted i.i.d. uniforms) or ``"residual"``
        (``floor(n w)`` copies, then multinomial on the residuals). All are unbiased:
        ``E[count_k] = n w_k``.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int64, shape (n,), sorted
    """
    w = np.ascontiguousarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0 or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError("weights must be a non-empty 1-D array, finite, >= 0, positive sum")
    w = w / w.sum()
    if method == "systematic":
        u = (rng.random() + np.arange(n)) / n
    elif method == "stratified":
        u = (rng.random(n) + np.arange(n)) / n
    elif method == "multinomial":
        u = np.sort(rng.random(n))
    elif method == "residual":
        nw = n * w
        counts = np.floor(nw).astype(np.int64)
        rest = int(n - counts.sum())
        if rest > 0:
            resid = nw - counts
            extra = _sorted_inverse_cdf(resid, np.sort(rng.random(rest)))
            counts += np.bincount(extra, minlength=w.size)
        return np.repeat(np.arange(w.size, dtype=np.int64), counts)
    else:
        raise ValueError(f"method must be one of {RESAMPLING}, found {method!r}")
    return _sorted_inverse_cdf(w, u)


def effective_sample_size(weights: ArrayLike) -> float:
    """``1 / sum w^2`` of normalised weights."""
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    return float(1.0 / np.sum(w * w))


def model_posterior(model: ArrayLike, weights: ArrayLike, n_models: int) -> Array:
    """``p(i | z) = sum_k w_k [i_k = i]``, shape (n_models,), sums to 1."""
    w = np.asarray(weights, dtype=float)
    p = np.bincount(np.asarray(model, dtype=np.int64), weights=w, minlength=n_models)
    return p / p.sum()


def weighted_moments(x: ArrayLike, weights: ArrayLike) -> Moment:
    """The belief ``N_x`` of Eq. 3.11.

    ``mu = sum_k w_k x_k``, ``Sigma = sum_k w_k (x_k - mu)(x_k - mu)^T / (1 - sum_k w_k^2)``.
    ERRATA Eq. 3.11: the normaliser ``N = 1 - sum w^2`` is CONFIRMED correct: it is the
    unbiased weighted covariance with reliability weights (it reduces to ``1/(N_s - 1)``
    for equal weights; tested against numpy.cov with ``aweights``). When one particle
    carries all the weight the normaliser is 0 and the covariance is returned as zero.

    Parameters
    ----------
    x : array_like, shape (N, d)
    weights : array_like, shape (N,), normalised here
    """
    x = np.asarray(x, dtype=float)
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    mu = w @ x
    diff = x - mu
    norm = 1.0 - float(np.sum(w * w))
    cov = (diff * w[:, None]).T @ diff
    cov = cov / norm if norm > 1e-12 else np.zeros_like(cov)
    return Moment(mu, 0.5 * (cov + cov.T))


def kl_impoverishment(x: ArrayLike, weights: ArrayLike, z: ArrayLike) -> float:
    """Particle impoverishment measure of Eq. 3.11-3.13, with the normalisation fixed.

    ``N_x = N(mu_x, Sigma_x)`` is the weighted belief (Eq. 3.11, :func:`weighted_moments`);
    ``N_z = N(z, Sigma_z)`` with ``Sigma_z = (1/N_s) sum_k (x_k - z)(x_k - z)^T`` the spread
    of the particles around the observation (Eq. 3.12); the measure is
    ``KL(N_x || N_z) = [log(|Sigma_z|/|Sigma_x|) + tr(Sigma_z^-1 Sigma_x)
    + (mu_z - mu_x)^T Sigma_z^-1 (mu_z - mu_x) - d] / 2`` (Eq. 3.13).

    ERRATA, both CONFIRMED: Eq. 3.12 prints ``Sigma_z`` without the ``1/N_s``, which makes
    it grow with the number of particles (a fixed threshold would change meaning with N_s);
    and Eq. 3.13 subtracts ``N``, which must be the state dimension ``d`` (otherwise the KL
    of a Gaussian with itself is not 0). With equal weights the fixed measure reduces to
    ``0.5 log(1 + q) + O(1/N_s)``, ``q = (z - m)^T S^-1 (z - m)`` the Mahalanobis distance
    of the observation from the cloud (mean m, covariance S): it is large exactly when the
    observation falls outside the particles. Both identities are tested.

    Parameters
    ----------
    x : array_like, shape (N, d)
    weights : array_like, shape (N,)
    z : array_like, shape (d,)

    Returns
    -------
    float
    """
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    bel = weighted_moments(x, weights)
    dz = x - z
    sz = dz.T @ dz / x.shape[0]
    floor = _COV_FLOOR * np.eye(x.shape[1])
    return gaussian_kl(Moment(bel.mean, bel.cov + floor), Moment(z, sz + floor))


def gaussian_kl(p: Moment, q: Moment) -> float:
    """``KL(p || q)`` for the small (d <= 3) covariances of the filter, numpy only.

    The same formula as :func:`mirrorsim.gaussian.kl_divergence` (tested equal), written
    with ``numpy.linalg`` because scipy's threaded triangular solve cost ~10 ms per call
    for a 2x2 matrix on a loaded 2-core machine, against microseconds here.
    """
    Lq = np.linalg.cholesky(q.cov)
    Lp = np.linalg.cholesky(p.cov)
    A = np.linalg.solve(Lq, Lp)
    r = np.linalg.solve(Lq, q.mean - p.mean)
    ld = 2.0 * float(np.sum(np.log(np.diagonal(Lq))) - np.sum(np.log(np.diagonal(Lp))))
    return 0.5 * (float(np.sum(A * A)) + float(r @ r) - p.mean.shape[0] + ld)


def _draw_models(prior: Array, n: int, rng: np.random.Generator, *, systematic: bool) -> IntArray:
    """``n`` model indices from ``p(i | c)``; systematic draws give counts within 1 of n p_i."""
    if systematic:
        idx = _sorted_inverse_cdf(prior, (rng.random() + np.arange(n)) / n)
        return rng.permutation(idx)
    return _sorted_inverse_cdf(prior, np.sort(rng.random(n)))[rng.permutation(n)]


def _draw_gaussian(mean: Array, cov: Array, n: int, rng: np.random.Generator) -> Array:
    d = mean.shape[0]
    c = 0.5 * (cov + cov.T) + _COV_FLOOR * np.eye(d)
    w, V = np.linalg.eigh(c)
    root = V * np.sqrt(np.clip(w, 0.0, None))
    return mean + rng.standard_normal((n, d)) @ root.T


def init_state(rep: Repertoire, config: FilterConfig, rng: np.random.Generator) -> FilterState:
    """Initialisation, Eq. 3.8: ``x_0 ~ N(start, start_std^2 I)``, ``i ~ p(i | c)``.

    Models are allocated to particles by the prior with systematic sampling, so each model
    gets ``N p_i`` particles to within one and a model of negligible prior gets none: the
    cost never depends on the number of models (3.6.1).
    """
    config.validate()
    N, d = int(config.n_particles), rep.dim
    model = _draw_models(rep.prior, N, rng, systematic=True)
    x = rep.start + rep.start_std * rng.standard_normal((N, d))
    return FilterState(x, model, _uniform_logw(N))


def filter_step(
    rep: Repertoire,
    config: FilterConfig,
    state: FilterState,
    z: ArrayLike,
    dt: float,
    rng: np.random.Generator,
) -> tuple[FilterState, FilterStep]:
    """One step of the filter (see the module docstring); pure: returns a new state.

    Parameters
    ----------
    rep : Repertoire
    config : FilterConfig
    state : FilterState
    z : array_like, shape (d,)
        The observation ``z_t``.
    dt : float
        Time since the previous frame [s]; 0 conditions on ``z_t`` without moving.
    rng : numpy.random.Generator

    Returns
    -------
    (FilterState, FilterStep)
    """
    z = np.asarray(z, dtype=float).reshape(rep.dim)
    if not (dt >= 0 and math.isfinite(dt)):
        raise ValueError("dt must be finite and >= 0")
    if config.observation != "gaussian":
        raise ValueError(
            "the potential-field filter has a Gaussian observation model only; "
            "observation='student-t' needs a phase-indexed repertoire (REPERTOIRE.json version 2)"
        )
    N, d = state.x.shape
    M = rep.n_models
    model = state.model
    seen = bool(np.isfinite(z).all())
    if not seen:
        # Not seen (NaN): a prediction-only step. The likelihood is flat (inverse variance
        # 0), so the weights stay as they are; z is set to the particles' mean only so the
        # kernels' arithmetic stays finite, and no KL injection follows.
        w0 = np.exp(state.logw - state.logw.max())
        z = (w0 @ state.x) / w0.sum()
    if config.switching == "transition" and dt > 0 and config.stay_probability < 1:
        jump = np.flatnonzero(rng.random(N) >= config.stay_probability)
        if jump.size:
            model = model.copy()
            model[jump] = _draw_models(rep.prior, jump.size, rng, systematic=False)
    inv_var = 1.0 / (rep.sigma_o * rep.sigma_o) if seen else 0.0
    parallel = N >= PARALLEL_MIN_PARTICLES and numba.get_num_threads() > 1
    fused = dt > 0 and not rep.pairs
    if fused:
        bounds = _chunk_bounds(N)
        nc = bounds.shape[0] - 1
        # one raw 64-bit draw of the caller's generator per chunk (rng.integers: 15 us)
        seeds = rng.bit_generator.random_raw(nc)
        x, lw, w = _scratch("x", (N, d)), _scratch("lw", (N,)), _scratch("w", (N,))
        cpost, acc = _scratch("post", (nc, M)), _scratch("acc", (nc, 4 + d + 2 * d * d))
        field = _field_arrays(rep)
        std = _model_std(rep.sigma_i, rep.sigma_f, float(dt))
        args = (state.x, model, state.logw, *field, std, float(dt), z, inv_var)
        (_step_parallel if parallel else _step_serial)(args, (x, lw, w, cpost, acc), seeds, bounds)
        posterior, mu, cov, ess, max_ll, lse, kl, chunk_f, chunk_mass = _combine_chunks(
            cpost, acc, z, N
        )
    elif dt > 0:
        noise = rng.standard_normal((N, d))
        kernel = _predict_parallel if parallel else _predict_serial
        x, ll = kernel(
            state.x,
            model,
            noise,
            *_field_arrays(rep),
            rep.sigma_i,
            rep.sigma_f,
            float(dt),
            z,
            inv_var,
        )
        # user-supplied coupled pairs: one vectorised call per pair
        propagate_pairs(rep, state.x, model, x, float(dt), rng)
        lw, w, posterior, mu, cov, ess, max_ll, kl = _weigh_at(state.logw, x, model, z, inv_var, M)
    else:
        x = state.x
        lw, w, posterior, mu, cov, ess, max_ll, kl = _weigh_at(state.logw, x, model, z, inv_var, M)
    underflow = not max_ll > config.underflow_loglik
    if underflow:
        # Every likelihood is 0 in float64: the particles have lost the hand. Recover by
        # injecting all of them, models from p(i | c), positions around the observation
        # (the belief itself is what failed).
        model = _draw_models(rep.prior, N, rng, systematic=True)
        x = z + rep.sigma_o * rng.standard_normal((N, d))
        flat = _uniform_logw(N)
        lw, w, posterior, mu, cov, ess, max_ll, kl = _weigh_at(flat, x, model, z, inv_var, M)
        fused = False
    bel = Moment(mu, cov)
    if not seen:
        kl = 0.0

    n_inject = 0
    if not underflow and seen:
        if config.switching == "kl" and kl > config.kl_threshold:
            n_inject = int(round(config.inject_fraction * N))
        elif config.switching == "fixed" and dt > 0:
            # stochastic rounding keeps the expected rate exact for small N
            n_inject = int(math.floor(config.inject_rate * N + rng.random()))
    resampled = ess < config.ess_fraction * N or n_inject > 0
    if resampled and fused and config.resampling == "systematic":
        plan = _systematic_plan(chunk_mass, chunk_f, rng.random(), N)
        x_res, m_res = np.empty((N, d)), np.empty(N, dtype=np.int64)
        (_systematic_parallel if parallel else _systematic_serial)(
            (w, x, model, bounds, x_res, m_res), plan
        )
        x, model = x_res, m_res
    elif resampled:
        if fused:  # the chunks' weights on one scale
            w = w * np.repeat(chunk_f, np.diff(bounds))
        idx = resample_indices(w, N, config.resampling, rng)
        x, model = _gather_parallel(x, model, idx) if parallel else (x[idx], model[idx])
    if resampled:
        logw = _uniform_logw(N)
    elif fused:
        logw = lw - lse
        del _SCRATCH.arrays["x"]  # the new state owns it now
    else:
        logw = lw
    if n_inject > 0:
        slots = rng.choice(N, size=n_inject, replace=False)
        x = x.copy() if x is state.x else x
        model = model.copy() if model is state.model else model
        model[slots] = _draw_models(rep.prior, n_inject, rng, systematic=True)
        x[slots] = _draw_gaussian(bel.mean, bel.cov, n_inject, rng)
    report = FilterStep(
        posterior=posterior,
        mean=bel.mean,
        cov=bel.cov,
        ess=ess,
        kl=kl,
        injected=N if underflow else n_inject,
        resampled=bool(resampled),
        underflow=bool(underflow),
    )
    logw.flags.writeable = False  # one array type for the kernels, and states stay as they are
    return FilterState(x, model, logw), report


class ActionFilter:
    """Streaming action understanding for a perception loop.

    Parameters
    ----------
    repertoire : Repertoire or PrimitiveRepertoire
        A phase-indexed repertoire streams through
        :func:`mirrorsim.understand.primitives.primitive_step` (its ``FilterStep`` has
        ``cov`` NaN, ``kl`` 0, ``injected`` 0); ``state`` is then a ``PrimitiveState``.
    config : FilterConfig
    rng : numpy.random.Generator

    Examples
    --------
    >>> pf = ActionFilter(rep, FilterConfig(), rng=np.random.default_rng(0))  # doctest: +SKIP
    >>> step = pf.update(z_t, dt=0.04)  # doctest: +SKIP
    >>> step.posterior  # p(i_t | z_1:t), shape (M,)  # doctest: +SKIP
    """

    def __init__(
        self,
        repertoire: Repertoire,
        config: FilterConfig = DEFAULT_CONFIG,
        *,
        rng: np.random.Generator,
    ) -> None:
        self.repertoire = repertoire
        self.config = config.validate()
        self._rng = rng
        self._first = True
        if isinstance(repertoire, Repertoire):
            self._phase = None
            self._state = init_state(repertoire, config, rng)
        else:  # a phase-indexed repertoire (REPERTOIRE.json version 2)
            from mirrorsim.understand.primitives import PrimitiveConfig, init_primitive_state

            self._phase = PrimitiveConfig(
                n_particles=config.n_particles,
                ess_fraction=config.ess_fraction,
                start=config.start,
                observation=config.observation,
                dof=config.dof,
            )
            self._state = init_primitive_state(repertoire, self._phase, rng)

    @property
    def state(self) -> FilterState:
        """The current particle set (a snapshot; the filter never changes it in place)."""
        return self._state

    def update(self, z: ArrayLike, dt: float | None = None) -> FilterStep:
        """Assimilate the observation ``z_t`` (shape (d,)) taken ``dt`` s after the last one.

        The first call conditions on ``z`` without moving (``dt = 0``); later calls default
        to ``config.dt``.
        """
        if dt is None:
            dt = 0.0 if self._first else self.config.dt
        self._first = False
        if self._phase is not None:
            from mirrorsim.understand.primitives import primitive_step

            self._state, post, mean, ess, _ = primitive_step(
                self.repertoire, self._phase, self._state, z, float(dt), self._rng
            )
            d = self.repertoire.dim
            return FilterStep(post, mean, np.full((d, d), np.nan), ess, 0.0, 0, False, False)
        self._state, step = filter_step(
            self.repertoire, self.config, self._state, z, float(dt), self._rng
        )
        return step


class Recognition(NamedTuple):
    """The filter run over a whole recording.

    Attributes
    ----------
    labels : tuple of str, length M
    t : ndarray, shape (T,)
    posterior : ndarray, shape (T, M)
    decision : Decision or None
    segments : list of Segment
    mean : ndarray, shape (T, d)
    ess : ndarray, shape (T,)
    kl : ndarray, shape (T,)
    injected : ndarray of int, shape (T,)
    snapshots : dict[int, FilterState]
        Particle sets after the requested frames.
    """

    labels: tuple[str, ...]
    t: Array
    posterior: Array
    decision: Decision | None
    segments: list[Segment]
    mean: Array
    ess: Array
    kl: Array
    injected: NDArray[np.int64]
    snapshots: dict[int, FilterState]

    def to_json(self) -> dict:
        """The RESULT.json document of ``mirrorsim recognize``."""
        return {
            "labels": list(self.labels),
            "t": [float(v) for v in self.t],
            "posterior": np.round(self.posterior, 6).tolist(),
            "decision": None if self.decision is None else self.decision.to_json(),
            "segments": [s.to_json() for s in self.segments],
        }


def _recognize_phase_indexed(rep, z, tt, config, rng, threshold, hold, segment_threshold):
    """``recognize`` for a :class:`~mirrorsim.understand.primitives.PrimitiveRepertoire`."""
    from mirrorsim.understand.primitives import PrimitiveConfig, run_primitive_filter

    if z.ndim != 2 or z.shape[1] != rep.dim or tt.shape != (z.shape[0],):
        raise ValueError(
            f"observations must be (T, {rep.dim}) and t (T,), found {z.shape}, {tt.shape}"
        )
    if z.shape[0] == 0:
        raise ValueError("empty recording")
    if np.any(np.diff(tt) <= 0) or not np.isfinite(tt).all():
        raise ValueError("t must be finite and strictly increasing")
    config = config.validate()
    pc = PrimitiveConfig(
        n_particles=config.n_particles,
        ess_fraction=config.ess_fraction,
        start=config.start,
        observation=config.observation,
        dof=config.dof,
    )
    post, mean, ess, _ = run_primitive_filter(rep, z, tt, pc, rng=rng)
    T = z.shape[0]
    dec = decide(post, tt, rep.labels, threshold=threshold, hold=hold)
    seg_thr = threshold if segment_threshold is None else segment_threshold
    segs = segment(post, tt, rep.labels, threshold=seg_thr, hold=hold)
    return Recognition(
        rep.labels, tt, post, dec, segs, mean, ess, np.zeros(T), np.zeros(T, np.int64), {}
    )


def recognize(
    repertoire: Repertoire,
    observations: ArrayLike,
    t: ArrayLike,
    config: FilterConfig = DEFAULT_CONFIG,
    *,
    rng: np.random.Generator,
    threshold: float = THRESHOLD,
    hold: int = HOLD,
    segment_threshold: float | None = None,
    snapshots: Sequence[int] = (),
) -> Recognition:
    """Run the filter over a recording and decide (3.4.1) and segment (3.5.2).

    Parameters
    ----------
    repertoire : Repertoire or PrimitiveRepertoire
        A phase-indexed repertoire (REPERTOIRE.json version 2) runs the Rao-Blackwellised
        step of :mod:`mirrorsim.understand.primitives` (``config``'s ``n_particles``,
        ``ess_fraction``, ``observation``, ``dof`` and ``start`` apply; its ``kl``
        and ``injected`` are zeros).
    observations : array_like, shape (T, d)
        A row of NaN is a frame where the hand was not seen: a prediction-only step.
    t : array_like, shape (T,)
        Strictly increasing times [s]; any frame rate, uneven steps.
    config : FilterConfig
    rng : numpy.random.Generator
    threshold, hold : the decision rule (0.7, 5 frames in the thesis)
    segment_threshold : float, optional
        Threshold of the segmentation; by default the decision's ``threshold``, so that
        segments follow the rule of 3.4.1 (at 0.5 the still hand at the start of half the
        simple reaches made a ``stop``/``down`` segment; sequences in order 15/20 against 18/20
        at 0.7, seeds 3000-3019).
    snapshots : frame indices whose particle sets to keep

    Returns
    -------
    Recognition
    """
    z = np.asarray(observations, dtype=float)
    tt = np.asarray(t, dtype=float)
    if not isinstance(repertoire, Repertoire):
        return _recognize_phase_indexed(
            repertoire, z, tt, config, rng, threshold, hold, segment_threshold
        )
    if z.ndim != 2 or z.shape[1] != repertoire.dim or tt.shape != (z.shape[0],):
        raise ValueError(
            f"observations must be (T, {repertoire.dim}) and t (T,), found {z.shape}, {tt.shape}"
        )
    if z.shape[0] == 0:
        raise ValueError("empty recording")
    if np.any(np.diff(tt) <= 0):
        raise ValueError("t must be strictly increasing")
    config = config.validate()
    if config.observation != "gaussian" or config.start != "beginning":
        raise ValueError(
            "observation='student-t' and start='anywhere' need a phase-indexed repertoire "
            "(REPERTOIRE.json version 2); the potential-field filter is Gaussian from the start"
        )
    T, M = z.shape[0], repertoire.n_models
    state = init_state(repertoire, config, rng)
    post = np.empty((T, M))
    mean = np.empty((T, repertoire.dim))
    ess = np.empty(T)
    kl = np.empty(T)
    injected = np.zeros(T, dtype=np.int64)
    keep = set(int(s) for s in snapshots)
    snaps: dict[int, FilterState] = {}
    frames = range(T)
    if T * config.n_particles > 5_000_000:  # more than about a second
        frames = track(frames, f"recognize ({config.n_particles:,} particles)")
    for f in frames:
        dt = 0.0 if f == 0 else float(tt[f] - tt[f - 1])
        state, step = filter_step(repertoire, config, state, z[f], dt, rng)
        post[f] = step.posterior
        mean[f] = step.mean
        ess[f] = step.ess
        kl[f] = step.kl
        injected[f] = step.injected
        if f in keep:
            snaps[f] = state
    dec = decide(post, tt, repertoire.labels, threshold=threshold, hold=hold)
    if segment_threshold is None:
        segment_threshold = threshold
    segs = segment(post, tt, repertoire.labels, threshold=segment_threshold, hold=hold)
    return Recognition(repertoire.labels, tt, post, dec, segs, mean, ess, kl, injected, snaps)
