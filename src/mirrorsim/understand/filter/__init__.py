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
   :func:`mirrorsim.understand.repertoire.add_pair`, :mod:`mirrorsim.models.pairs`, draw
   ``u`` then ``x`` through one vectorised call per pair);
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
kernels (:mod:`.kernels`' ``predict_*`` and ``weigh``, numpy noise), which the tests hold the fused kernel
equal to. When every particle's likelihood underflows (all log-likelihoods below
``underflow_loglik``) the filter recovers by re-drawing all particles from ``p(i | c)``
around the observation, so the posterior is never NaN.

A package by concern:

* :mod:`.api`: the settings, the state, one step (:func:`filter_step`), the streaming
  :class:`ActionFilter` and :func:`recognize` over a recording;
* :mod:`.kernels`: the compiled predict / weigh / fused-step kernels;
* :mod:`.rng`: the xoshiro256++ streams and ziggurat of the fused step;
* :mod:`.resampling`: the resampling schemes, the fused systematic resampling, the ESS;
* :mod:`.impoverishment`: the belief moments, the posterior over models and the KL of
  Eq. 3.13.

The names below are the public API; ``from mirrorsim.understand.filter import recognize``
and the like work as before.
"""

from mirrorsim.understand.filter.api import (
    DEFAULT_CONFIG,
    SWITCHING,
    ActionFilter,
    FilterConfig,
    FilterState,
    FilterStep,
    Recognition,
    filter_step,
    init_state,
    recognize,
)
from mirrorsim.understand.filter.impoverishment import (
    kl_impoverishment,
    model_posterior,
    weighted_moments,
)
from mirrorsim.understand.filter.kernels import PARALLEL_MIN_PARTICLES, STEP_CHUNK, WEIGH_CHUNKS
from mirrorsim.understand.filter.resampling import (
    RESAMPLING,
    effective_sample_size,
    resample_indices,
)

__all__ = [
    "RESAMPLING",
    "SWITCHING",
    "DEFAULT_CONFIG",
    "PARALLEL_MIN_PARTICLES",
    "STEP_CHUNK",
    "WEIGH_CHUNKS",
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
    "model_posterior",
]
