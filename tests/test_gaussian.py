"""Property tests of the Gaussian algebra: every identity of appendix A, and scipy.stats."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy import stats

from mirrorsim import gaussian as G

RTOL = 1e-8
ATOL = 1e-9


def random_spd(rng: np.random.Generator, d: int, cond: float = 30.0) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    eig = np.exp(rng.uniform(0, np.log(cond), size=d))
    return G.symmetrize(Q @ np.diag(eig) @ Q.T)


def random_moment(rng, d):
    return G.Moment(rng.standard_normal(d), random_spd(rng, d))


seeds = st.integers(0, 2**31 - 1)
dims = st.integers(1, 5)


@settings(max_examples=40, deadline=None)
@given(seeds, dims)
def test_logpdf_matches_scipy(seed, d):
    rng = np.random.default_rng(seed)
    g = random_moment(rng, d)
    x = rng.standard_normal((7, d))
    assert_allclose(
        G.logpdf(x, g.mean, g.cov),
        stats.multivariate_normal(g.mean, g.cov).logpdf(x).reshape(7),
        rtol=RTOL,
        atol=ATOL,
    )
    assert G.logpdf(x[0], g.mean, g.cov) == pytest.approx(
        stats.multivariate_normal(g.mean, g.cov).logpdf(x[0]), rel=1e-10
    )


@settings(max_examples=40, deadline=None)
@given(seeds, dims)
def test_symmetry_and_canonical_round_trip(seed, d):
    """N(x|a,A) = N(a|x,A) (A.1); N(x|a,A) = N[x|A^-1 a, A^-1] (A.3, A.4)."""
    rng = np.random.default_rng(seed)
    g = random_moment(rng, d)
    x = rng.standard_normal(d)
    assert G.logpdf(x, g.mean, g.cov) == pytest.approx(G.logpdf(g.mean, x, g.cov), rel=1e-12)
    c = G.to_canonical(g)
    assert_allclose(c.prec @ g.mean, c.eta, rtol=1e-7, atol=1e-9)
    assert G.canonical_logpdf(x, c) == pytest.approx(G.logpdf(x, g.mean, g.cov), rel=1e-8, abs=1e-8)
    back = G.to_moment(c)
    assert_allclose(back.mean, g.mean, rtol=1e-7, atol=1e-8)
    assert_allclose(back.cov, g.cov, rtol=1e-7, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(seeds, dims)
def test_products_A5_A6_A7(seed, d):
    rng = np.random.default_rng(seed)
    p, q = random_moment(rng, d), random_moment(rng, d)
    x = rng.standard_normal((5, d))
    lhs = G.logpdf(x, p.mean, p.cov) + G.logpdf(x, q.mean, q.cov)
    # A.6: N(x|a,A) N(x|b,B) = N[x|A^-1 a + B^-1 b, A^-1 + B^-1] N(a|b,A+B)
    post, log_z = G.product_moment(p, q)
    assert log_z == pytest.approx(G.logpdf(p.mean, q.mean, p.cov + q.cov), rel=1e-10)
    assert_allclose(lhs, G.logpdf(x, post.mean, post.cov) + log_z, rtol=1e-7, atol=1e-7)
    cp, cq = G.to_canonical(p), G.to_canonical(q)
    prod = G.product(cp, cq)
    assert_allclose(G.canonical_logpdf(x, prod) + log_z, lhs, rtol=1e-7, atol=1e-7)
    # A.5: N[x|a,A] N[x|b,B] = N[x|a+b,A+B] N(A^-1 a | B^-1 b, A^-1 + B^-1)
    const = G.logpdf(p.mean, q.mean, p.cov + q.cov)
    assert_allclose(
        G.canonical_logpdf(x, cp) + G.canonical_logpdf(x, cq),
        G.canonical_logpdf(x, prod) + const,
        rtol=1e-7,
        atol=1e-7,
    )
    # A.7: N(x|a,A) N[x|b,B] = N[x|A^-1 a + b, A^-1 + B] N(a|B^-1 b, A + B^-1)
    mixed = G.Canonical(cp.eta + cq.eta, cp.prec + cq.prec)
    assert_allclose(
        G.logpdf(x, p.mean, p.cov) + G.canonical_logpdf(x, cq),
        G.canonical_logpdf(x, mixed) + G.logpdf(p.mean, q.mean, p.cov + q.cov),
        rtol=1e-7,
        atol=1e-7,
    )


@settings(max_examples=40, deadline=None)
@given(seeds, dims)
def test_division_A11_inverts_product(seed, d):
    rng = np.random.default_rng(seed)
    cp, cq = G.to_canonical(random_moment(rng, d)), G.to_canonical(random_moment(rng, d))
    back = G.divide(G.product(cp, cq), cq)
    assert_allclose(back.eta, cp.eta, rtol=1e-9, atol=1e-9)
    assert_allclose(back.prec, cp.prec, rtol=1e-9, atol=1e-9)
    assert_allclose(G.product(G.Canonical.uniform(d), cp).prec, cp.prec)


@settings(max_examples=30, deadline=None)
@given(seeds, dims)
def test_linear_transforms_A8_A9_A10(seed, d):
    rng = np.random.default_rng(seed)
    g = random_moment(rng, d)
    F = rng.standard_normal((d, d)) + 3 * np.eye(d)
    f = rng.standard_normal(d)
    x = rng.standard_normal((4, d))
    y = x @ F.T + f
    log_abs_det = np.linalg.slogdet(F)[1]
    # A.8: N(Fx+f|a,A) = N(x | F^-1(a-f), F^-1 A F^-T) / |F|
    Finv_mean = np.linalg.solve(F, g.mean - f)
    Finv_cov = np.linalg.solve(F, np.linalg.solve(F, g.cov).T)
    assert_allclose(
        G.logpdf(y, g.mean, g.cov),
        G.logpdf(x, Finv_mean, Finv_cov) - log_abs_det,
        rtol=1e-6,
        atol=1e-6,
    )
    # A.9: ... = N[x | F^T A^-1 (a-f), F^T A^-1 F] / |F|
    c9 = G.Canonical(F.T @ G.psd_solve(g.cov, g.mean - f), F.T @ G.psd_solve(g.cov, F))
    assert_allclose(
        G.logpdf(y, g.mean, g.cov), G.canonical_logpdf(x, c9) - log_abs_det, rtol=1e-6, atol=1e-6
    )
    # A.10: N[Fx+f|a,A] = N[x | F^T(a - A f), F^T A F], up to the constant that depends on a, A
    c = G.to_canonical(g)
    c10 = G.Canonical(F.T @ (c.eta - c.prec @ f), F.T @ c.prec @ F)
    diff = G.canonical_logpdf(y, c) - G.canonical_logpdf(x, c10)
    assert_allclose(diff, diff[0], rtol=1e-6, atol=1e-6)  # same function of x up to a constant


@settings(max_examples=30, deadline=None)
@given(seeds, st.integers(2, 6))
def test_marginal_and_condition_match_scipy_and_joint(seed, d):
    rng = np.random.default_rng(seed)
    g = random_moment(rng, d)
    idx = [0, d - 1]
    m = G.marginal(g, idx)
    samples = stats.multivariate_normal(g.mean, g.cov).rvs(size=1, random_state=1)
    assert_allclose(m.mean, g.mean[idx])
    # p(x) = p(x_b) p(x_a | x_b)
    b = [d - 1]
    a = list(range(d - 1))
    cond = G.condition(g, b, samples[b])
    full = G.logpdf(samples, g.mean, g.cov)
    parts = G.logpdf(samples[b], g.mean[b], g.cov[np.ix_(b, b)]) + G.logpdf(
        samples[a], cond.mean, cond.cov
    )
    assert full == pytest.approx(parts, rel=1e-8, abs=1e-8)


@settings(max_examples=30, deadline=None)
@given(seeds, dims, st.integers(1, 4))
def test_condition_linear_equals_joint_conditioning(seed, d, k):
    rng = np.random.default_rng(seed)
    prior = random_moment(rng, d)
    H = rng.standard_normal((k, d))
    b = rng.standard_normal(k)
    R = random_spd(rng, k)
    y = rng.standard_normal(k)
    res = G.condition_linear(prior, H, b, R, y)
    joint = G.joint_linear(prior, H, b, R)
    ref = G.condition(joint, list(range(d, d + k)), y)
    assert_allclose(res.posterior.mean, ref.mean, rtol=1e-7, atol=1e-8)
    assert_allclose(res.posterior.cov, ref.cov, rtol=1e-7, atol=1e-8)
    assert res.log_likelihood == pytest.approx(
        G.logpdf(y, H @ prior.mean + b, H @ prior.cov @ H.T + R), rel=1e-8
    )
    # the same posterior from the canonical product of prior and likelihood message
    lik = G.Canonical(H.T @ G.psd_solve(R, y - b), H.T @ G.psd_solve(R, H))
    post = G.to_moment(G.product(G.to_canonical(prior), lik))
    assert_allclose(post.mean, ref.mean, rtol=1e-6, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(seeds, dims)
def test_kl_bhattacharyya_mahalanobis(seed, d):
    rng = np.random.default_rng(seed)
    p, q = random_moment(rng, d), random_moment(rng, d)
    assert G.kl_divergence(p, p) == pytest.approx(0.0, abs=1e-9)
    assert G.kl_divergence(p, q) >= -1e-12
    # KL(p||q) = E_p[log p - log q], checked by quadrature-free Monte Carlo with many samples
    xs = (
        stats.multivariate_normal(p.mean, p.cov)
        .rvs(size=200_000, random_state=seed % 1000)
        .reshape(-1, d)
    )
    mc = np.mean(G.logpdf(xs, p.mean, p.cov) - G.logpdf(xs, q.mean, q.cov))
    assert G.kl_divergence(p, q) == pytest.approx(mc, rel=0.05, abs=0.05)
    db = G.bhattacharyya_distance(p, q)
    assert db >= -1e-12 and G.bhattacharyya_distance(p, p) == pytest.approx(0.0, abs=1e-9)
    assert db == pytest.approx(G.bhattacharyya_distance(q, p), rel=1e-9)
    # D_B = -log ∫ sqrt(p q): the coefficient is a Gaussian integral, check by importance sampling
    bc_mc = np.mean(np.exp(0.5 * (G.logpdf(xs, q.mean, q.cov) - G.logpdf(xs, p.mean, p.cov))))
    assert np.exp(-db) == pytest.approx(bc_mc, rel=0.05, abs=0.01)
    assert 0.0 <= G.bhattacharyya_error_bound(p, q) <= 0.5
    x = rng.standard_normal(d)
    ref = np.sqrt((x - p.mean) @ np.linalg.solve(p.cov, x - p.mean))
    assert G.mahalanobis(x, p) == pytest.approx(ref, rel=1e-8)
    from scipy.spatial.distance import mahalanobis as sp_maha

    assert G.mahalanobis(x, p) == pytest.approx(sp_maha(x, p.mean, np.linalg.inv(p.cov)), rel=1e-7)


def test_bhattacharyya_error_bound_bounds_bayes_error_1d():
    p, q = G.Moment(np.array([0.0]), np.eye(1)), G.Moment(np.array([2.0]), np.eye(1))
    bayes_error = stats.norm.cdf(-1.0)  # equal priors, threshold at 1
    assert bayes_error <= G.bhattacharyya_error_bound(p, q)
    assert G.bhattacharyya_distance(p, q) == pytest.approx(4.0 / 8.0)


def test_moment_match_of_mixture():
    rng = np.random.default_rng(3)
    comps = [random_moment(rng, 2) for _ in range(3)]
    w = np.array([0.2, 0.5, 0.3])
    m = G.moment_match(w, comps)
    k = rng.choice(3, size=300_000, p=w)
    xs = np.stack([rng.multivariate_normal(comps[i].mean, comps[i].cov) for i in range(3)])
    xs = np.concatenate(
        [
            rng.multivariate_normal(comps[i].mean, comps[i].cov, size=(k == i).sum())
            for i in range(3)
        ]
    )
    assert_allclose(m.mean, xs.mean(0), atol=0.02)
    assert_allclose(m.cov, np.cov(xs.T), atol=0.05)
    with pytest.raises(ValueError):
        G.moment_match([-1, 2, 0], comps)


def test_cholesky_jitter_and_failure():
    a = np.array([[1.0, 1.0], [1.0, 1.0 - 1e-17]])
    L = G.cholesky(a)
    assert np.all(np.isfinite(L))
    with pytest.raises(np.linalg.LinAlgError):
        G.cholesky(np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(np.linalg.LinAlgError):
        G.to_moment(G.Canonical.uniform(2))


def test_batched_steps_equal_the_single_forms():
    """batch_logpdf / batch_predict_linear / batch_condition_linear against the single forms."""
    rng = np.random.default_rng(7)
    n, d, k = 5, 3, 2
    means = rng.normal(size=(n, d))
    A = rng.normal(size=(n, d, d))
    covs = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(d)
    H = rng.normal(size=(n, k, d))
    b = rng.normal(size=(n, k))
    Rm = rng.normal(size=(k, k))
    R = Rm @ Rm.T + 0.2 * np.eye(k)
    y = rng.normal(size=(n, k))
    F = rng.normal(size=(d, d))
    Q = 0.3 * np.eye(d)
    batch = G.batch_condition_linear(means, covs, H, b, R, y)
    pm, pc = G.batch_predict_linear(means, covs, F, None, Q)
    x = rng.normal(size=(n, d))
    lp = G.batch_logpdf(x, means, covs)
    for i in range(n):
        one = G.condition_linear(G.Moment(means[i], covs[i]), H[i], b[i], R, y[i])
        np.testing.assert_allclose(batch.mean[i], one.posterior.mean, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(batch.cov[i], one.posterior.cov, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(batch.log_likelihood[i], one.log_likelihood, rtol=1e-10)
        np.testing.assert_allclose(batch.gain[i], one.gain, rtol=1e-10, atol=1e-12)
        pred = G.predict_linear(G.Moment(means[i], covs[i]), F, None, Q)
        np.testing.assert_allclose(pm[i], pred.mean, rtol=1e-12)
        np.testing.assert_allclose(pc[i], pred.cov, rtol=1e-12)
        np.testing.assert_allclose(lp[i], G.logpdf(x[i], means[i], covs[i]), rtol=1e-10)


def test_batch_update_linear_equals_single_form_and_batch_condition_linear():
    """The lean batched update: the single condition_linear per element, the fields of
    batch_condition_linear, and an unobserved element keeps its prior."""
    rng = np.random.default_rng(11)
    for n, d, k in ((6, 3, 2), (4, 2, 3), (3, 5, 1)):
        means = rng.normal(size=(n, d))
        A = rng.normal(size=(n, d, d))
        covs = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(d)
        H = rng.normal(size=(n, k, d))
        b = rng.normal(size=(n, k))
        Rm = rng.normal(size=(n, k, k))
        R = Rm @ np.swapaxes(Rm, -1, -2) + 0.2 * np.eye(k)
        y = rng.normal(size=(n, k))
        up = G.batch_update_linear(means, covs, H, b, R, y)
        full = G.batch_condition_linear(means, covs, H, b, R, y)
        for got, want in (
            (up.mean, full.mean),
            (up.cov, full.cov),
            (up.gain, full.gain),
            (up.innovation, full.innovation),
            (up.S, full.S),
        ):
            assert_allclose(got, want, rtol=1e-12, atol=1e-14)
        for i in range(n):
            one = G.condition_linear(G.Moment(means[i], covs[i]), H[i], b[i], R[i], y[i])
            assert_allclose(up.mean[i], one.posterior.mean, rtol=1e-10, atol=1e-12)
            assert_allclose(up.cov[i], one.posterior.cov, rtol=1e-10, atol=1e-12)
            assert_allclose(up.gain[i], one.gain, rtol=1e-10, atol=1e-12)
            assert_allclose(up.innovation[i], one.innovation, rtol=1e-12, atol=1e-14)
        assert_allclose(up.cov, np.swapaxes(up.cov, -1, -2), rtol=0, atol=0)
        # no batch axes at all: the single form's shapes
        one = G.batch_update_linear(means[0], covs[0], H[0], None, R[0], y[0])
        ref = G.condition_linear(G.Moment(means[0], covs[0]), H[0], None, R[0], y[0])
        assert_allclose(one.mean, ref.posterior.mean, rtol=1e-10, atol=1e-12)
        assert_allclose(one.cov, ref.posterior.cov, rtol=1e-10, atol=1e-12)
        # a mask: unobserved elements keep their prior, with zero gain and innovation
        seen = np.arange(n) % 2 == 0
        masked = G.batch_update_linear(means, covs, H, b, R, y, observed=seen)
        assert_allclose(masked.mean[seen], up.mean[seen], rtol=1e-12, atol=1e-14)
        assert_allclose(masked.cov[seen], up.cov[seen], rtol=1e-12, atol=1e-14)
        assert_allclose(masked.mean[~seen], means[~seen], rtol=0, atol=0)
        assert_allclose(masked.cov[~seen], covs[~seen], rtol=1e-15, atol=1e-15)
        assert not masked.gain[~seen].any() and not masked.innovation[~seen].any()


def test_psd_solve_in_the_one_thread_range_is_exact_and_restores_blas_threads(monkeypatch):
    """d = 128 and a wide right-hand side run on one BLAS thread, a small solve on the
    caller's setting; the caller's setting is back afterwards."""
    threadpoolctl = pytest.importorskip("threadpoolctl")

    def threads():  # the BLAS libraries only: an OpenMP runtime others loaded keeps its own
        return [
            lib["num_threads"]
            for lib in threadpoolctl.threadpool_info()
            if lib["user_api"] == "blas"
        ]

    before = threads()
    seen = []
    real = G.linalg.cho_solve

    def spy(*args, **kwargs):
        seen.append(threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(G.linalg, "cho_solve", spy)
    rng = np.random.default_rng(5)
    for d, k in ((128, 3), (2, 6000), (8, 2)):
        A = rng.normal(size=(d, d))
        A = A @ A.T + d * np.eye(d)
        b = rng.normal(size=(d, k))
        assert_allclose(G.psd_solve(A, b), np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
        assert_allclose(G.cholesky(A) @ G.cholesky(A).T, A, rtol=1e-12, atol=1e-10)
    assert seen == [[1] * len(before), [1] * len(before), before]
    x = rng.normal(size=(6000, 2))  # a wide triangular solve in logpdf
    cov = np.array([[1.0, 0.3], [0.3, 0.5]])
    want = stats.multivariate_normal(np.zeros(2), cov).logpdf(x)
    assert_allclose(G.logpdf(x, np.zeros(2), cov), want, rtol=1e-12)
    assert threads() == before
