"""The particle filter of 3.3.2 against exact references.

* With linear goal-directed models (no speed saturation, no obstacle) each model is a
  linear-Gaussian state-space model, so the exact posterior over models is a bank of
  Kalman filters (one per model) combined by Bayes' rule: many particles must approach it.
* Resampling schemes are unbiased (Monte Carlo over seeds) and systematic/residual keep
  every count within one of ``N w``.
* The impoverishment measure (Eq. 3.11-3.13, normalisation fixed) equals a direct
  computation and its closed form for equal weights.
* Underflow never gives a NaN posterior.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.gaussian import Moment, condition_linear, kl_divergence, predict_linear
from mirrorsim.models.pairs import pair_from_forward_model
from mirrorsim.understand.decision import held_above
from mirrorsim.understand.filter import (
    RESAMPLING,
    ActionFilter,
    FilterConfig,
    filter_step,
    init_state,
    kl_impoverishment,
    model_posterior,
    recognize,
    resample_indices,
    weighted_moments,
)
from mirrorsim.understand.filter.kernels import (
    field_arrays,
    gather_parallel,
    predict_parallel,
    predict_serial,
    weigh,
    weigh_chunks,
    weigh_serial,
)
from mirrorsim.understand.repertoire import (
    DT_REF,
    add_pair,
    build_repertoire,
    field_velocity,
    goal_directed_repertoire,
    simulate,
    target_marginal,
    with_prior,
)

#: Monte Carlo tolerance of a 10,000-particle posterior (mean of 4 runs) against the exact one.
POSTERIOR_ATOL = 0.06
#: Exact identities.
EXACT_RTOL = 1e-10
#: z-score bound of the unbiasedness tests (a failure by chance is ~1e-6 per check).
Z_BOUND = 5.0

DT = DT_REF


def linear_repertoire():
    """Stop plus two nearby linear attractors: ambiguous for several frames."""
    return goal_directed_repertoire(
        ["stop", "left", "right"],
        [[0.0, 0.0], [-0.06, 0.3], [0.06, 0.3]],
        [0.0, 2.0, 2.0],
        [0.05, 0.05, 0.05],
        start=[0.0, 0.0],
        sigma_f=0.002,
        sigma_o=0.02,
        start_std=0.01,
        prior=[0.2, 0.4, 0.4],
    )


def kalman_bank(rep, z, dt):
    """Exact ``p(i | z_1:t)`` for linear-Gaussian models: one Kalman filter per model."""
    T, d = z.shape
    I = np.eye(d)
    R = rep.sigma_o**2 * I
    logp = np.log(rep.prior).copy()
    out = np.empty((T, rep.n_models))
    beliefs = [Moment(rep.start.copy(), rep.start_std**2 * I) for _ in range(rep.n_models)]
    for f in range(T):
        for m in range(rep.n_models):
            b = beliefs[m]
            if f > 0:
                g = rep.gain[m]
                F = (1.0 - dt * g) * I
                q = dt**2 * rep.sigma_i[m] ** 2 + rep.sigma_f[m] ** 2 * dt / DT_REF
                b = predict_linear(b, F, dt * g * rep.goal[m], q * I)
            c = condition_linear(b, I, None, R, z[f])
            beliefs[m] = c.posterior
            logp[m] += c.log_likelihood
        p = np.exp(logp - logp.max())
        out[f] = p / p.sum()
    return out


def test_many_particles_approach_the_exact_posterior():
    rep = linear_repertoire()
    _, _, z = simulate(rep, 2, 15, rng=np.random.default_rng(5))
    t = DT * np.arange(z.shape[0])
    exact = kalman_bank(rep, z, DT)
    # the test is only meaningful if the exact posterior is uncertain for a while
    assert exact[:, 2].min() < 0.6 and exact[-1, 2] > 0.9
    cfg = FilterConfig(n_particles=10_000, switching="none")
    est = np.mean(
        [recognize(rep, z, t, cfg, rng=np.random.default_rng(s)).posterior for s in range(4)],
        axis=0,
    )
    assert_allclose(est, exact, atol=POSTERIOR_ATOL)


def test_posterior_error_shrinks_with_particles():
    rep = linear_repertoire()
    _, _, z = simulate(rep, 1, 12, rng=np.random.default_rng(11))
    t = DT * np.arange(z.shape[0])
    exact = kalman_bank(rep, z, DT)
    errs = []
    for n in (100, 10_000):
        cfg = FilterConfig(n_particles=n, switching="none")
        e = [
            np.abs(recognize(rep, z, t, cfg, rng=np.random.default_rng(s)).posterior - exact).mean()
            for s in range(4)
        ]
        errs.append(np.mean(e))
    assert errs[1] < errs[0] / 2


def test_kernel_matches_the_field_and_the_likelihood():
    rep = build_repertoire(
        {
            "start": [0, 0],
            "targets": [{"id": "a", "position": [-0.2, 0.4]}, {"id": "b", "position": [0.3, 0.35]}],
        }
    )
    rng = np.random.default_rng(0)
    N = 64
    x = rng.normal(0.1, 0.2, (N, 2))
    model = rng.integers(0, rep.n_models, N)
    noise = rng.standard_normal((N, 2))
    z = np.array([0.05, 0.1])
    dt = 0.03
    out, ll = predict_serial(
        x,
        model,
        noise,
        *field_arrays(rep),
        rep.sigma_i,
        rep.sigma_f,
        dt,
        z,
        1.0 / rep.sigma_o**2,
    )
    std = np.sqrt(dt**2 * rep.sigma_i[model] ** 2 + rep.sigma_f[model] ** 2 * dt / DT_REF)
    expect = x + dt * field_velocity(rep, x, model) + std[:, None] * noise
    assert_allclose(out, expect, rtol=EXACT_RTOL, atol=1e-14)
    assert_allclose(ll, -0.5 * np.sum((expect - z) ** 2, axis=1) / rep.sigma_o**2, rtol=1e-9)


@pytest.mark.parametrize("method", RESAMPLING)
def test_resampling_is_unbiased(method):
    rng = np.random.default_rng(123)
    w = rng.dirichlet(np.full(12, 0.7))
    n, reps = 50, 3000
    counts = np.zeros((reps, w.size))
    for r in range(reps):
        idx = resample_indices(w, n, method, rng)
        assert np.all(np.diff(idx) >= 0)
        counts[r] = np.bincount(idx, minlength=w.size)
    mean = counts.mean(axis=0)
    # the multinomial variance bounds the variance of all four schemes
    se = np.sqrt(n * w * (1 - w) / reps) + 1e-12
    assert np.all(np.abs(mean - n * w) / se < Z_BOUND), (mean, n * w)


@settings(max_examples=60, deadline=None)
@given(
    w=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30).filter(lambda v: sum(v) > 1e-3),
    n=st.integers(1, 200),
    seed=st.integers(0, 2**32 - 1),
)
def test_systematic_and_residual_counts_stay_within_one(w, n, seed):
    w = np.asarray(w) / np.sum(w)
    rng = np.random.default_rng(seed)
    for method in ("systematic", "residual"):
        c = np.bincount(resample_indices(w, n, method, rng), minlength=w.size)
        assert c.sum() == n
        if method == "systematic":
            assert np.all(np.abs(c - n * w) < 1 + 1e-9)
        else:
            assert np.all(c >= np.floor(n * w))
        assert np.all(c[w == 0] == 0)


def test_weighted_covariance_matches_numpy_aweights():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 3))
    w = rng.random(40)
    m = weighted_moments(x, w)
    assert_allclose(m.mean, np.average(x, axis=0, weights=w), rtol=EXACT_RTOL)
    # Eq. 3.11's normaliser 1 - sum w^2 is numpy's unbiased reliability-weight estimator
    assert_allclose(m.cov, np.cov(x.T, aweights=w), rtol=1e-9)


def test_kl_measure_equals_direct_computation():
    rng = np.random.default_rng(4)
    x = rng.normal([0.1, 0.2], [0.02, 0.05], size=(300, 2))
    w = rng.random(300)
    z = np.array([0.13, 0.15])
    wn = w / w.sum()
    mu_x = wn @ x
    sx = sum(wn[k] * np.outer(x[k] - mu_x, x[k] - mu_x) for k in range(300)) / (1 - np.sum(wn**2))
    sz = sum(np.outer(x[k] - z, x[k] - z) for k in range(300)) / 300
    d = 2
    direct = 0.5 * (
        math.log(np.linalg.det(sz) / np.linalg.det(sx))
        + np.trace(np.linalg.inv(sz) @ sx)
        + (z - mu_x) @ np.linalg.inv(sz) @ (z - mu_x)
        - d
    )
    assert_allclose(kl_impoverishment(x, w, z), direct, rtol=1e-8)
    assert_allclose(kl_divergence(Moment(mu_x, sx), Moment(z, sz)), direct, rtol=1e-8)


@pytest.mark.parametrize("q_target", [0.0, 1.0, 10.0, 100.0])
def test_kl_with_equal_weights_is_half_log_one_plus_mahalanobis(q_target):
    rng = np.random.default_rng(7)
    N = 4000
    x = rng.normal(size=(N, 2)) @ np.array([[0.03, 0.0], [0.01, 0.02]])
    m = x.mean(axis=0)
    S = np.cov(x.T, bias=True)
    direction = np.array([1.0, 0.5])
    direction /= math.sqrt(direction @ np.linalg.solve(S, direction))
    z = m + math.sqrt(q_target) * direction
    q = (z - m) @ np.linalg.solve(S, z - m)
    kl = kl_impoverishment(x, np.ones(N), z)
    assert_allclose(kl, 0.5 * math.log1p(q), atol=2e-3)


def test_kl_threshold_keeps_its_meaning_across_particle_numbers():
    """ERRATA Eq. 3.12: with Sigma_z normalised, copying every particle k times leaves it unchanged."""
    rng = np.random.default_rng(8)
    x = rng.normal(size=(200, 2)) * 0.02
    w = rng.random(200)
    z = np.array([0.03, -0.01])
    k1 = kl_impoverishment(x, w, z)
    k10 = kl_impoverishment(np.tile(x, (10, 1)), np.tile(w, 10), z)
    # only Eq. 3.11's small-sample factor 1/(1 - sum w^2) changes, by < 1 %
    assert abs(k10 - k1) < 0.01 * max(1.0, k1)
    # the printed, unnormalised Sigma_z would shift the measure by about d/2 log 10
    unnorm_shift = 0.5 * 2 * math.log(10)
    assert unnorm_shift > 100 * abs(k10 - k1)


def test_underflow_recovers_without_nan():
    rep = linear_repertoire()
    rng = np.random.default_rng(0)
    cfg = FilterConfig(n_particles=300)
    pf = ActionFilter(rep, cfg, rng=rng)
    pf.update([0.0, 0.0])
    step = pf.update([50.0, -40.0])  # every likelihood is exp(-1e7): 0 in float64
    assert step.underflow and step.injected == cfg.n_particles
    assert np.all(np.isfinite(step.posterior)) and math.isclose(step.posterior.sum(), 1.0)
    assert np.all(np.isfinite(step.mean)) and np.isfinite(step.kl)
    assert_allclose(step.mean, [50.0, -40.0], atol=0.01)
    for _ in range(3):
        s = pf.update([50.0, -40.0])
        assert not s.underflow and np.all(np.isfinite(s.posterior))


def test_prior_allocates_particles_and_cost_is_per_particle():
    M = 1000
    rng = np.random.default_rng(1)
    prior = rng.dirichlet(np.full(M, 0.05))
    rep = goal_directed_repertoire(
        [f"m{k}" for k in range(M)],
        rng.normal(size=(M, 2)),
        np.full(M, 2.0),
        0.05,
        start=[0.0, 0.0],
        prior=prior,
    )
    N = 5000
    st0 = init_state(rep, FilterConfig(n_particles=N), rng)
    counts = np.bincount(st0.model, minlength=M)
    assert np.all(np.abs(counts - N * rep.prior) < 1 + 1e-9)
    assert (counts == 0).sum() > M // 2  # the prior decides which models get particles
    st1, step = filter_step(rep, FilterConfig(n_particles=N), st0, [0.0, 0.01], DT, rng)
    assert st1.x.shape == (N, 2) and step.posterior.shape == (M,)


def test_streaming_equals_batch_and_is_deterministic():
    rep = linear_repertoire()
    _, _, z = simulate(rep, 1, 10, rng=np.random.default_rng(2))
    t = DT * np.arange(z.shape[0])
    res = recognize(rep, z, t, rng=np.random.default_rng(9))
    pf = ActionFilter(rep, rng=np.random.default_rng(9))
    dts = np.diff(t, prepend=t[0])  # recognize's frame intervals, bit for bit
    stream = np.array([pf.update(z[f], dts[f]).posterior for f in range(len(t))])
    assert_allclose(stream, res.posterior, rtol=0, atol=0)
    again = recognize(rep, z, t, rng=np.random.default_rng(9))
    assert_allclose(again.posterior, res.posterior, rtol=0, atol=0)


def test_posteriors_are_distributions_for_all_settings():
    rep = build_repertoire({"start": [0, 0], "targets": [{"id": "a", "position": [0.2, 0.4]}]})
    _, _, z = simulate(rep, 0, 20, rng=np.random.default_rng(3))
    t = DT * np.arange(z.shape[0])
    for switching in ("kl", "fixed", "transition", "none"):
        for method in RESAMPLING:
            cfg = FilterConfig(n_particles=200, switching=switching, resampling=method)
            r = recognize(rep, z, t, cfg, rng=np.random.default_rng(0))
            assert np.all(np.isfinite(r.posterior))
            assert_allclose(r.posterior.sum(axis=1), 1.0, rtol=1e-12)
            if switching == "fixed":
                assert r.injected[1:].mean() == pytest.approx(0.02 * 200, rel=0.35)


def test_switching_goal_is_followed_with_kl_injection():
    """The demonstrator changes goal half way (3.5): KL injection recovers the new model."""
    rep = build_repertoire(
        {
            "start": [0, 0],
            "targets": [
                {"id": "A", "position": [-0.25, 0.4]},
                {"id": "B", "position": [0.25, 0.4]},
            ],
        }
    )
    a, b = rep.index("A/approach-straight"), rep.index("B/approach-straight")
    T, switch = 50, 15
    models = [a] * switch + [b] * (T + 1 - switch)
    ok = 0
    for seed in range(4):
        t, _, z = simulate(rep, models, T, rng=np.random.default_rng(seed))
        r = recognize(rep, z, t, FilterConfig(switching="kl"), rng=np.random.default_rng(seed))
        ids, goal = target_marginal(r.posterior, rep)
        ok += goal[-1, ids.index("B")] > 0.7  # the new goal (the side is ambiguous at rest)
    assert ok >= 3


def test_three_dimensional_scene():
    rep = build_repertoire(
        {
            "start": [0, 0, 0.1],
            "targets": [
                {"id": "a", "position": [-0.2, 0.4, 0.0]},
                {"id": "b", "position": [0.2, 0.4, 0.2]},
            ],
        }
    )
    m = rep.index("b/approach-from-left")
    t, _, z = simulate(rep, m, 40, rng=np.random.default_rng(1))
    r = recognize(rep, z, t, rng=np.random.default_rng(1))
    assert r.decision is not None and r.decision.label == "b/approach-from-left"


def test_config_validation():
    with pytest.raises(ValueError, match="resampling"):
        FilterConfig(resampling="nope").validate()
    with pytest.raises(ValueError, match="n_particles"):
        FilterConfig(n_particles=0).validate()
    with pytest.raises(ValueError, match="stay_probability"):
        FilterConfig(stay_probability=1.5).validate()


def test_model_posterior_sums_weights():
    p = model_posterior([0, 2, 2, 1], [0.1, 0.2, 0.3, 0.4], 4)
    assert_allclose(p, [0.1, 0.4, 0.5, 0.0])


def test_serial_and_parallel_kernels_agree_bit_for_bit():
    rep = build_repertoire({"start": [0, 0], "targets": [{"id": "a", "position": [0.2, 0.4]}]})
    rng = np.random.default_rng(6)
    N = 3000
    args = (
        rng.normal(0.1, 0.2, (N, 2)),
        rng.integers(0, rep.n_models, N),
        rng.standard_normal((N, 2)),
        *field_arrays(rep),
        rep.sigma_i,
        rep.sigma_f,
        0.04,
        np.array([0.1, 0.2]),
        1.0 / rep.sigma_o**2,
    )
    for a, b in zip(predict_serial(*args), predict_parallel(*args), strict=True):
        assert_allclose(a, b, rtol=0, atol=0)


def test_fused_weighting_equals_the_reference_summaries():
    rng = np.random.default_rng(10)
    N, M = 500, 7
    x = rng.normal([0.2, 0.3], 0.05, (N, 2))
    model = rng.integers(0, M, N)
    logw = np.log(rng.dirichlet(np.ones(N)))
    ll = -0.5 * np.sum((x - [0.21, 0.28]) ** 2, axis=1) / 0.01**2
    z = np.array([0.21, 0.28])
    lw, w, post, mu, cov, sz, ess, mll = weigh(logw, ll, x, model, z, M)
    ref_w = np.exp(logw + ll - (logw + ll).max())
    ref_w /= ref_w.sum()
    assert_allclose(w, ref_w, rtol=1e-10)
    assert_allclose(np.exp(lw), ref_w, rtol=1e-10)
    assert_allclose(post, model_posterior(model, ref_w, M), rtol=1e-10)
    ref = weighted_moments(x, ref_w)
    assert_allclose(mu, ref.mean, rtol=1e-12)
    assert_allclose(cov, ref.cov, rtol=1e-9)
    assert_allclose(sz, (x - z).T @ (x - z) / N, rtol=1e-10)
    assert_allclose(ess, 1 / np.sum(ref_w**2), rtol=1e-9)
    assert mll == ll.max()
    floor = 1e-12 * np.eye(2)
    assert_allclose(
        kl_divergence(Moment(mu, cov + floor), Moment(z, sz + floor)),
        kl_impoverishment(x, ref_w, z),
        rtol=1e-8,
    )


@pytest.mark.parametrize("n_chunks", [1, 3, 8])
def test_chunked_weighting_equals_serial(n_chunks):
    rng = np.random.default_rng(12)
    N, M = 2001, 5
    x = rng.normal(0.2, 0.05, (N, 2))
    model = rng.integers(0, M, N)
    logw = np.log(rng.dirichlet(np.ones(N)))
    z = np.array([0.22, 0.18])
    ll = -0.5 * np.sum((x - z) ** 2, axis=1) / 0.01**2
    ser = weigh_serial(logw, ll, x, model, z, M)
    par = weigh_chunks(logw, ll, x, model, z, M, n_chunks)
    for a, b in zip(ser, par, strict=True):
        assert_allclose(a, b, rtol=1e-10, atol=1e-15)
    idx = np.sort(rng.integers(0, N, N))
    xg, mg = gather_parallel(x, model, idx)
    assert_allclose(xg, x[idx], rtol=0, atol=0)
    assert np.array_equal(mg, model[idx])


def test_a_wrong_prior_is_overcome_by_the_observations():
    """3.4.2: a strong prior for cup-A must yield to a reach for cup-B."""
    scene = {
        "start": [0, 0],
        "targets": [{"id": "A", "position": [-0.2, 0.4]}, {"id": "B", "position": [0.2, 0.4]}],
        "prior": {"targets": {"A": 0.95}},
    }
    rep = build_repertoire(scene)
    ids, goal0 = target_marginal(rep.prior[None], rep)
    assert goal0[0, 0] > 0.9 * goal0.sum()  # cup-A is 19 times likelier than cup-B
    ok = 0
    for seed in range(3):
        t, _, z = simulate(
            rep, rep.index("B/approach-straight"), 40, rng=np.random.default_rng(seed)
        )
        r = recognize(rep, z, t, rng=np.random.default_rng(seed))
        ids, goal = target_marginal(r.posterior, rep)
        b = ids.index("B")
        # B wins and stays won (a decision for A in the first frames is allowed)
        ok += held_above(goal[:, [b]], 0.7, 5)[20:, 0].any() and goal[-1, 1 - b] < 0.1
    assert ok == 3


class LinearAttractor:
    """A user's coupled pair: ``u = gain (goal - x)``, ``x' = x + dt u`` (batched)."""

    def __init__(self, goal, gain):
        self.goal = np.asarray(goal, dtype=float)
        self.gain = gain

    def inverse(self, x):
        return self.gain * (self.goal - x)

    def forward(self, x, u, dt):
        return x + dt * u


def test_plugged_pairs_approach_the_exact_posterior():
    """Pluggable models: the same linear attractors as user pairs give the Kalman posterior."""
    ref = linear_repertoire()
    stop = goal_directed_repertoire(
        ["stop"],
        [[0.0, 0.0]],
        [0.0],
        [0.05],
        start=[0.0, 0.0],
        sigma_f=0.002,
        sigma_o=0.02,
        start_std=0.01,
    )
    rep = add_pair(stop, "left", LinearAttractor([-0.06, 0.3], 2.0), sigma_i=0.05, sigma_f=0.002)
    rep = add_pair(rep, "right", LinearAttractor([0.06, 0.3], 2.0), sigma_i=0.05, sigma_f=0.002)
    rep = with_prior(rep, ref.prior)
    assert_allclose(rep.prior, ref.prior, rtol=1e-12)
    _, _, z = simulate(rep, 2, 15, rng=np.random.default_rng(5))
    t = DT * np.arange(z.shape[0])
    exact = kalman_bank(ref, z, DT)
    cfg = FilterConfig(n_particles=10_000, switching="none")
    est = np.mean(
        [recognize(rep, z, t, cfg, rng=np.random.default_rng(s)).posterior for s in range(4)],
        axis=0,
    )
    assert_allclose(est, exact, atol=POSTERIOR_ATOL)


def test_a_forward_model_from_models_plugs_in():
    from mirrorsim.models.base import ForwardModelBase

    class Velocity(ForwardModelBase):
        state_dim, control_dim, param_dim, output_dim = 2, 2, 1, 2

        def step(self, x, u, w):
            return np.asarray(x) + w[0] * np.asarray(u)

    base = build_repertoire(
        {"start": [0, 0], "targets": [{"id": "a", "position": [-0.2, 0.4]}]},
    )
    goal = np.array([0.25, 0.35])
    pair = pair_from_forward_model(Velocity(), [DT], lambda x: np.clip(3.0 * (goal - x), -0.6, 0.6))
    rep = add_pair(base, "b/learned", pair, sigma_i=0.3, target="b", action="approach-straight")
    m = rep.index("b/learned")
    t, _, z = simulate(rep, m, 35, rng=np.random.default_rng(2))
    r = recognize(rep, z, t, FilterConfig(n_particles=300), rng=np.random.default_rng(2))
    assert np.all(np.isfinite(r.posterior))
    assert r.decision is not None and r.decision.label == "b/learned"


def test_large_sets_give_the_same_numbers_on_any_number_of_threads():
    import numba

    rep = build_repertoire({"start": [0, 0], "targets": [{"id": "a", "position": [0.2, 0.4]}]})
    _, _, z = simulate(rep, 0, 4, rng=np.random.default_rng(1))
    t = DT * np.arange(z.shape[0])
    cfg = FilterConfig(n_particles=25_000)
    before = numba.get_num_threads()
    try:
        runs = []
        for threads in sorted({1, before}):
            numba.set_num_threads(threads)
            runs.append(recognize(rep, z, t, cfg, rng=np.random.default_rng(3)).posterior)
    finally:
        numba.set_num_threads(before)
    for r in runs[1:]:  # to rounding: compiled loops may use vectorised exp/sqrt
        assert_allclose(r, runs[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", [1001, 1006, 1009])
def test_segments_follow_the_decision_rule_so_a_slow_start_is_no_down_segment(seed):
    # A minimum-jerk reach creeps for its first ~0.2 s: at a segmentation threshold of 0.5
    # the still hand reads as `down`; at the decision's 0.7 (the default) it does not.
    from mirrorsim.sim.demonstrator import make_recording

    rec = make_recording("simple", np.random.default_rng(seed))
    rep = build_repertoire(rec.scene.to_dict())
    loose = recognize(
        rep, rec.z, rec.t, FilterConfig(), rng=np.random.default_rng(0), segment_threshold=0.5
    )
    default = recognize(rep, rec.z, rec.t, FilterConfig(), rng=np.random.default_rng(0))
    assert [s.label for s in loose.segments][0] == "down"
    assert [s.label for s in default.segments] == [rec.labels[0]]
