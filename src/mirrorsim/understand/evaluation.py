"""Measuring recognition: one recording through the filter, target decisions, follow times.

Shared by the chapter-3 experiments and the benchmarks (they never import each other): a
recording (:class:`mirrorsim.sim.demonstrator.Recording`) is recognised with
:func:`run_filter` under the decision rule of 3.4.1 (:data:`~mirrorsim.understand.decision.
THRESHOLD`, :data:`~mirrorsim.understand.decision.HOLD`); :func:`target_decision` decides on the
posterior of the *target* (the sum over its approach models), as the human task of the thesis
asks "which object is being reached for?"; :func:`follow_time` measures how soon a switch of
goal is followed (3.5); :func:`time_per_frame` the CPU cost of one filter step.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.understand.decision import HOLD, THRESHOLD, decide, response_time

__all__ = [
    "EVIDENCE_M",
    "KL_THRESHOLD",
    "Trial",
    "follow_time",
    "run_filter",
    "target_decision",
    "time_per_frame",
]

# ERRATA 3.11-3.13, as verified in mirrorsim.understand.filter (see docs/understanding.md):
# 3.13's "- N" refuted as printed (it is the state dimension d, or KL(p||p) != 0); 3.12's
# unnormalised Sigma_z confirmed a typo (1/N_s added). Only with that normalisation does a
# fixed threshold such as KL_THRESHOLD mean the same for 500 and for 100,000 particles.
#: KL threshold of the switching observers: a scan on 12 other switching recordings (seed 7)
#: followed 12/12 switches at 0.5 and 1.0 (mean 0.67 s, 0.68 s) against 10/12 at the
#: filter's default 2.0 (0.62 s), with 10 % injected each time.
KL_THRESHOLD = 1.0
#: Deviation from the unswitched path that reveals a switch (2 x the 4-mm sensor noise), m.
EVIDENCE_M = 0.008


class Trial(NamedTuple):
    """One recording seen by one observer."""

    kind: str
    true_target: str
    true_label: str
    t: np.ndarray
    targets: tuple[str, ...]
    target_post: np.ndarray  # (T, n_targets)
    labels: tuple[str, ...]
    post: np.ndarray  # (T, M)
    rt_target: float  # response time of the true target (NaN if never)
    rt_label: float
    decision: str | None  # decided target
    decision_t: float


def run_filter(rep, rec, n_particles: int, rng: np.random.Generator, **config: Any):
    """``recognize`` a recording with ``n_particles`` (other FilterConfig fields by keyword)."""
    from mirrorsim.understand.filter import FilterConfig, recognize

    cfg = FilterConfig(n_particles=n_particles, **config)
    return recognize(rep, rec.z, rec.t, cfg, rng=rng, threshold=THRESHOLD, hold=HOLD)


def target_decision(res, rep, true_label: str, kind: str = "") -> Trial:
    """Target-level decision and response times of one recognition result."""
    from mirrorsim.understand.repertoire import target_marginal

    ids, marg = target_marginal(res.posterior, rep)
    true_target = true_label.split("/")[0]
    d = decide(marg, res.t, ids, threshold=THRESHOLD, hold=HOLD)
    rt_t = (
        response_time(marg, res.t, ids.index(true_target), THRESHOLD, HOLD)
        if true_target in ids
        else np.nan
    )
    rt_l = (
        response_time(res.posterior, res.t, rep.labels.index(true_label), THRESHOLD, HOLD)
        if true_label in rep.labels
        else np.nan
    )
    return Trial(
        kind,
        true_target,
        true_label,
        np.asarray(res.t),
        tuple(ids),
        marg,
        tuple(rep.labels),
        np.asarray(res.posterior),
        rt_t,
        rt_l,
        None if d is None else d.label,
        np.nan if d is None else d.t,
    )


def follow_time(
    marg: np.ndarray, t: np.ndarray, new_index: int, switch_frame: int, threshold: float, hold: int
) -> float:
    """Seconds from the switch until target ``new_index`` is held above ``threshold``; NaN if never."""
    rt = response_time(marg[switch_frame:], t[switch_frame:], new_index, threshold, hold)
    return rt - float(t[switch_frame]) if np.isfinite(rt) else float("nan")


def time_per_frame(rep, rec, n_particles: int, n_frames: int, rng: np.random.Generator) -> float:
    """CPU milliseconds per frame of ``filter_step`` (the first, conditioning-only frame excluded)."""
    from mirrorsim.understand.filter import FilterConfig, filter_step, init_state

    cfg = FilterConfig(n_particles=n_particles)
    state = init_state(rep, cfg, rng)
    state, _ = filter_step(rep, cfg, state, rec.z[0], 0.0, rng)
    frames = range(1, min(n_frames + 1, len(rec.t)))
    t0 = time.process_time()
    for f in frames:
        state, _ = filter_step(rep, cfg, state, rec.z[f], float(rec.t[f] - rec.t[f - 1]), rng)
    return 1000.0 * (time.process_time() - t0) / len(frames)
