"""The fused step of the particle filter against the reference kernels it replaces.

* The normal deviates of the per-chunk xoshiro256++ / ziggurat streams are N(0, 1)
  (moments, Kolmogorov-Smirnov distance, the ziggurat's tail) and the streams of two
  seeds, and successive deviates of one, are uncorrelated.
* Given the noise it drew, the fused kernel moves the particles exactly as
  ``predict_serial`` does and its summaries equal ``weigh``'s and ``kl_divergence``'s;
  serial and parallel runs agree bit for bit.
* The fused systematic resampling picks exactly the ancestors of ``resample_indices``.
* A returned state is never changed by later steps (the work arrays are reused).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.gaussian import Moment, kl_divergence
from mirrorsim.understand.filter import (
    PARALLEL_MIN_PARTICLES,
    STEP_CHUNK,
    FilterConfig,
    filter_step,
    init_state,
    resample_indices,
)
from mirrorsim.understand.filter.impoverishment import kl_small
from mirrorsim.understand.filter.kernels import (
    chunk_bounds,
    combine_chunks,
    field_arrays,
    model_std,
    predict_serial,
    step_parallel,
    step_serial,
    weigh,
)
from mirrorsim.understand.filter.resampling import (
    systematic_parallel,
    systematic_plan,
    systematic_serial,
)
from mirrorsim.understand.filter.rng import stream_normals
from mirrorsim.understand.repertoire import build_repertoire

#: z-score bound of the statistical checks (a failure by chance is ~1e-6 per check).
Z_BOUND = 5.0
#: The tail of the ziggurat starts here.
ZIG_R = 3.6541528853610088


def _phi(x):
    return 0.5 * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))


def test_chunk_normals_are_standard_normal():
    n = 1_000_000
    e = stream_normals(np.uint64(12345), n)
    assert np.all(np.isfinite(e))
    assert abs(e.mean()) < Z_BOUND / math.sqrt(n)
    assert abs(e.var() - 1.0) < Z_BOUND * math.sqrt(2.0 / n)
    assert abs(np.mean(e**3)) < Z_BOUND * math.sqrt(15.0 / n)
    assert abs(np.mean(e**4) - 3.0) < Z_BOUND * math.sqrt(96.0 / n)
    # Kolmogorov-Smirnov on a thinned sample (P(D > 0.0055 sqrt(1e6 / m)) ~ 1e-6 for m draws)
    s = np.sort(e[::10])
    m = s.size
    cdf = _phi(s)
    ks = max(np.max(np.arange(1, m + 1) / m - cdf), np.max(cdf - np.arange(m) / m))
    assert ks < 2.6 / math.sqrt(m), ks
    # the tail beyond r comes from its own branch of the ziggurat
    p_tail = 2.0 * (1.0 - _phi(np.array([ZIG_R]))[0])
    tail = np.mean(np.abs(e) > ZIG_R)
    assert abs(tail - p_tail) < Z_BOUND * math.sqrt(p_tail / n)
    assert np.mean(e > ZIG_R) > 0 and np.mean(e < -ZIG_R) > 0


def test_chunk_streams_are_uncorrelated_and_seeded():
    n = 200_000
    a = stream_normals(np.uint64(1), n)
    b = stream_normals(np.uint64(2), n)
    assert np.array_equal(a, stream_normals(np.uint64(1), n))
    assert abs(np.corrcoef(a, b)[0, 1]) < Z_BOUND / math.sqrt(n)
    assert abs(np.corrcoef(a[:-1], a[1:])[0, 1]) < Z_BOUND / math.sqrt(n)
    # neighbouring seeds give unrelated streams (splitmix64 seeding)
    assert abs(
        np.corrcoef(stream_normals(np.uint64(2**63), n), stream_normals(np.uint64(2**63 + 1), n))[
            0, 1
        ]
    ) < (Z_BOUND / math.sqrt(n))


def _scene(dim):
    targets = [
        {"id": "a", "position": [-0.2, 0.4, 0.1][:dim], "handle": "left"},
        {"id": "b", "position": [0.25, 0.35, 0.05][:dim], "handle": "right"},
    ]
    return build_repertoire({"start": [0.0] * dim, "targets": targets})


def _fused_inputs(rep, n, rng):
    x = rep.start + rng.normal(0.1, 0.15, (n, rep.dim))
    model = rng.integers(0, rep.n_models, n)
    logw = np.log(rng.dirichlet(np.ones(n)))
    z = np.array([0.05, 0.12, 0.02][: rep.dim])
    return x, model, logw, z


def _run_fused(kernel, rep, x, model, logw, z, dt, seeds):
    n, d = x.shape
    bounds = chunk_bounds(n)
    nc = bounds.shape[0] - 1
    out = (
        np.empty((n, d)),
        np.empty(n),
        np.empty(n),
        np.full((nc, rep.n_models), np.nan),
        np.full((nc, 4 + d + 2 * d * d), np.nan),
    )
    std = model_std(rep.sigma_i, rep.sigma_f, dt)
    args = (x, model, logw, *field_arrays(rep), std, dt, z, 1.0 / rep.sigma_o**2)
    kernel(args, out, seeds, bounds)
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_fused_step_equals_the_reference_kernels(dim):
    rep = _scene(dim)
    assert np.any(rep.obstacle_gain != 0)  # the bump of the side approaches is exercised
    rng = np.random.default_rng(dim)
    n, dt = 2 * STEP_CHUNK + 123, 0.03
    x, model, logw, z = _fused_inputs(rep, n, rng)
    bounds = chunk_bounds(n)
    seeds = rng.bit_generator.random_raw(bounds.shape[0] - 1)
    x_out, lw, w, post, acc = _run_fused(step_serial, rep, x, model, logw, z, dt, seeds)

    # the reference: the same noise through predict_serial and weigh
    noise = np.concatenate(
        [
            stream_normals(seeds[c], dim * (bounds[c + 1] - bounds[c])).reshape(-1, dim)
            for c in range(bounds.shape[0] - 1)
        ]
    )
    inv_var = 1.0 / rep.sigma_o**2
    args = (*field_arrays(rep), rep.sigma_i, rep.sigma_f, dt, z, inv_var)
    x_ref, ll = predict_serial(x, model, noise, *args)
    assert_allclose(x_out, x_ref, rtol=0, atol=0)
    assert_allclose(lw, logw + ll, rtol=0, atol=0)
    lw_ref, w_ref, post_ref, mu_ref, cov_ref, sz_ref, ess_ref, mll_ref = weigh(
        logw, ll, x_ref, model, z, rep.n_models
    )
    posterior, mu, cov, ess, mll, lse, kl, f, mass = combine_chunks(post, acc, z, n)
    assert_allclose(posterior, post_ref, rtol=1e-10, atol=1e-15)
    assert_allclose(mu, mu_ref, rtol=1e-12)
    assert_allclose(cov, cov_ref, rtol=1e-8)
    assert_allclose(ess, ess_ref, rtol=1e-10)
    assert mll == mll_ref
    assert_allclose(lw - lse, lw_ref, rtol=1e-12, atol=1e-12)
    w_common = w * np.repeat(f, np.diff(bounds))
    assert_allclose(w_common / w_common.sum(), w_ref, rtol=1e-10, atol=1e-300)
    assert_allclose(mass.sum(), w_common.sum(), rtol=1e-12)
    assert_allclose(
        kl,
        kl_divergence(
            Moment(mu_ref, cov_ref + 1e-12 * np.eye(dim)), Moment(z, sz_ref + 1e-12 * np.eye(dim))
        ),
        rtol=1e-8,
    )

    par = _run_fused(step_parallel, rep, x, model, logw, z, dt, seeds)
    for a, b in zip((x_out, lw, w, post, acc), par, strict=True):
        assert_allclose(a, b, rtol=0, atol=0)


def _chunk_weights(rng, n, zero_chunk):
    """Weights on one scale, and the same on per-chunk scales as the fused kernel keeps them."""
    bounds = chunk_bounds(n)
    nc = bounds.shape[0] - 1
    w = rng.dirichlet(np.full(n, 0.3))
    w[rng.random(n) < 0.2] = 0.0
    if zero_chunk and nc > 1:
        w[bounds[1] : bounds[2]] = 0.0
    if w.sum() == 0:
        w[0] = 1.0
    f = np.exp(-rng.uniform(0, 30, nc))
    w_chunk = w / np.repeat(f, np.diff(bounds))
    mass = np.array([w[bounds[c] : bounds[c + 1]].sum() for c in range(nc)])
    f[mass == 0] = 0.0  # a chunk whose weights all underflowed on the common scale
    return bounds, w, w_chunk, f, mass


@pytest.mark.parametrize("n", [1, 7, STEP_CHUNK, 3 * STEP_CHUNK + 5])
@pytest.mark.parametrize("zero_chunk", [False, True])
def test_fused_systematic_resampling_picks_the_same_ancestors(n, zero_chunk):
    for seed in range(5):
        rng = np.random.default_rng(seed)
        bounds, w, w_chunk, f, mass = _chunk_weights(rng, n, zero_chunk)
        x = rng.normal(size=(n, 2))
        model = rng.integers(0, 9, n)
        idx = resample_indices(w, n, "systematic", np.random.default_rng(100 + seed))
        plan = systematic_plan(mass, f, np.random.default_rng(100 + seed).random(), n)
        for kernel in (systematic_serial, systematic_parallel):
            x_res, m_res = np.empty((n, 2)), np.empty(n, dtype=np.int64)
            kernel((w_chunk, x, model, bounds, x_res, m_res), plan)
            assert np.array_equal(m_res, model[idx])
            assert np.array_equal(x_res, x[idx])


@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_kl_equals_kl_divergence(dim):
    rng = np.random.default_rng(dim)
    floor = 1e-12 * np.eye(dim)
    for _ in range(20):
        a, b = rng.normal(size=(2, dim, dim))
        cp, cq = 1e-4 * a @ a.T, 1e-4 * b @ b.T
        mp, mq = rng.normal(0, 0.01, (2, dim))
        ref = kl_divergence(Moment(mp, cp + floor), Moment(mq, cq + floor))
        assert_allclose(kl_small(mp, cp, mq, cq), ref, rtol=1e-9)
    assert kl_small(mp, cp, mp, cp) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("n", [500, PARALLEL_MIN_PARTICLES + 1000])
@pytest.mark.parametrize("ess_fraction", [0.0, 0.5, 1.0])
def test_steps_never_change_a_returned_state(n, ess_fraction):
    rep = _scene(2)
    cfg = FilterConfig(n_particles=n, ess_fraction=ess_fraction, switching="none")
    rng = np.random.default_rng(4)
    state = init_state(rep, cfg, rng)
    kept = []
    for f in range(6):
        z = np.array([0.01 * f, 0.03 * f])
        state, step = filter_step(rep, cfg, state, z, 0.0 if f == 0 else 0.04, rng)
        assert step.resampled == (ess_fraction == 1.0 or step.ess < ess_fraction * n)
        kept.append((state, (state.x.copy(), state.model.copy(), state.logw.copy())))
    for st, (x, model, logw) in kept:
        assert np.array_equal(st.x, x) and np.array_equal(st.model, model)
        assert np.array_equal(st.logw, logw)
        assert_allclose(np.logaddexp.reduce(st.logw), 0.0, atol=1e-9)
    xs = [id(st.x) for st, _ in kept]
    assert len(set(xs)) == len(xs)
