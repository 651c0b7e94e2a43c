"""The action-understanding particle filter (thesis 3.3.2, 3.5, 3.6.1).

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
