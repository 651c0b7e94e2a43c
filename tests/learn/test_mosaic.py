"""Oracle tests of expectation propagation over paired forward models (thesis 2.5)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.gaussian import Moment, condition_linear
from mirrorsim.learn.mosaic import (
    MosaicConfig,
    context_transition,
    filter_responsibilities,
    fit_mosaic,
    mosaic_command,
    tilted_components,
    tilted_moments_exact,
    tilted_moments_gradient,
)
from mirrorsim.models.linear import mbk_to_params, msd_model, params_to_mbk
from mirrorsim.sim.msd import mosaic_objects

#: Tolerances, declared once.
EXACT = dict(rtol=1e-9, atol=1e-12)  # two forms of the same arithmetic
ENUM = dict(rtol=1e-6, atol=1e-8)  # EP on a tree against brute-force enumeration
LEARNER = dict(rtol=1e-4, atol=1e-6)  # two learners at their own fixed points
STATES_ATOL = 2e-3  # state means of the two learners (output noise std 0.03)
DT = 0.01


def _random_spd(rng, d, scale):
    a = rng.standard_normal((d, d))
    return scale * (a @ a.T / d + 0.5 * np.eye(d))


def _random_tilted(rng, n=3):
    model = msd_model(DT)
    d, p = 2, 3
    cav_prev = Moment(rng.standard_normal(d), _random_spd(rng, d, 0.01))
    cav_next = Moment(rng.standard_normal(d), _random_spd(rng, d, 0.01))
    objs = mosaic_objects()
    cav_w = [
        Moment(o.weights() + 0.01 * rng.standard_normal(p), _random_spd(rng, p, 1e-4))
        for o in objs[:n]
    ]
    log_prior = np.log(rng.dirichlet(np.ones(n)))
    u = rng.standard_normal(1) * 5
    C = _random_spd(rng, d, 1e-3)
    x_lin = cav_prev.mean + 0.01 * rng.standard_normal(d)
    w_lin = [c.mean + 1e-3 * rng.standard_normal(p) for c in cav_w]
    tilted = tilted_components(
        model, u, cav_prev, cav_next, cav_w, log_prior, C, x_lin=x_lin, w_lin=w_lin
    )
    return model, tilted, cav_prev, cav_next, cav_w, u, C, x_lin, w_lin, log_prior


@pytest.mark.parametrize("seed", range(8))
def test_log_z_gradients_equal_exact_moment_matching(seed):
    """ERRATA Eq. 2.55-2.56 (confirmed): derivatives of log Z give the exact mixture moments."""
    rng = np.random.default_rng(seed)
    _, tilted, cav_prev, cav_next, cav_w, *_ = _random_tilted(rng)
    exact = tilted_moments_exact(tilted, cav_w, 2)
    grad = tilted_moments_gradient(tilted, cav_prev, cav_next, cav_w)
    for a, b in [
        (exact.x_next, grad.x_next),
        (exact.x_prev, grad.x_prev),
        *zip(exact.weights, grad.weights, strict=True),
    ]:
        assert_allclose(b.mean, a.mean, **EXACT)
        assert_allclose(b.cov, a.cov, **EXACT)
    # The printed form (gradients of Z instead of log Z) is not the moment match.
    wrong = tilted_moments_gradient(tilted, cav_prev, cav_next, cav_w, use_log=False)
    assert not np.allclose(wrong.x_next.mean, exact.x_next.mean, rtol=1e-3, atol=0)


def test_exact_moments_against_brute_force_mixture():
    """Component posteriors by direct Gaussian conditioning on the joint, mixed by hand."""
    rng = np.random.default_rng(11)
    model, tilted, cav_prev, cav_next, cav_w, u, C, x_lin, w_lin, log_prior = _random_tilted(rng)
    logs, means = [], []
    for i in range(3):
        Jx = model.jac_x(x_lin, u, w_lin[i])
        Jw = model.jac_w(x_lin, u, w_lin[i])
        f0 = model.step(x_lin, u, w_lin[i])
        # Joint of (x_{t-1}, w_i, x_t) under cavity times transition, then condition on
        # x_t's cavity as an observation: the same Z_i and posterior.
        pred_mean = f0 + Jx @ (cav_prev.mean - x_lin) + Jw @ (cav_w[i].mean - w_lin[i])
        pred_cov = C + Jx @ cav_prev.cov @ Jx.T + Jw @ cav_w[i].cov @ Jw.T
        from scipy.stats import multivariate_normal

        logs.append(
            log_prior[i]
            + multivariate_normal(pred_mean, pred_cov + cav_next.cov).logpdf(cav_next.mean)
        )
        post = condition_linear(
            Moment(pred_mean, pred_cov), np.eye(2), None, cav_next.cov, cav_next.mean
        )
        means.append(post.posterior.mean)
    lam = np.exp(np.array(logs) - np.logaddexp.reduce(logs))
    assert_allclose(tilted.responsibilities, lam, **EXACT)
    exact = tilted_moments_exact(tilted, cav_w, 2)
    assert_allclose(exact.x_next.mean, lam @ np.stack(means), **EXACT)


def test_eq_2_69_sign_is_plus():
    """The tilted mean of w_i moves along +lambda_i L_w J_w^T (L^i)^-1 (xbar_t - xbar_i)."""
    rng = np.random.default_rng(3)
    _, tilted, cav_prev, cav_next, cav_w, *_ = _random_tilted(rng)
    exact = tilted_moments_exact(tilted, cav_w, 2)
    for i in range(3):
        r = np.linalg.solve(tilted.innovations_cov[i], cav_next.mean - tilted.predictions[i])
        step = tilted.responsibilities[i] * cav_w[i].cov @ tilted.jac_w[i].T @ r
        assert_allclose(exact.weights[i].mean, cav_w[i].mean + step, **EXACT)
        if np.linalg.norm(step) > 1e-9:
            assert not np.allclose(exact.weights[i].mean, cav_w[i].mean - step, rtol=1e-6, atol=0)


def _simulate(rng, objs, context, noise_var, u_scale=15.0):
    from scipy.ndimage import gaussian_filter1d

    T = context.shape[0]
    us = gaussian_filter1d(u_scale * 3 * rng.standard_normal(T), 3)[:, None]
    x = np.zeros(2)
    xs = [x]
    for t in range(T):
        A, B = objs[context[t]].matrices()
        x = A @ x + B @ us[t]
        xs.append(x)
    xs = np.array(xs)
    ys = xs + np.sqrt(noise_var) * rng.standard_normal(xs.shape)
    return xs, ys, us


@pytest.mark.parametrize("stay", [None, 0.7])
def test_responsibilities_equal_enumeration(stay):
    """Known models, observed states: EP's q(c_t) equals the exact posterior (brute force)."""
    rng = np.random.default_rng(5)
    objs = mosaic_objects()
    T, n = 6, 3
    context = rng.integers(0, n, T)
    xs, _, us = _simulate(rng, objs, context, 0.0)
    C = 2e-5 * np.eye(2)
    xs = xs + 0.0  # exact states; the transition noise makes the posterior non-trivial
    xs[1:] = xs[1:] + np.sqrt(2e-5) * rng.standard_normal((T, 2))
    model = msd_model(DT)
    ws = [o.weights() for o in objs]
    pri = [Moment(w, 1e-14 * np.eye(3)) for w in ws]
    cfg = MosaicConfig(C, 1e-12 * np.eye(2), stay=stay, damping=1.0, max_sweeps=4, tol=1e-12)
    res = fit_mosaic(model, xs, us, pri, cfg, engine="sequential")
    A = context_transition(n, stay, np.full(n, 1 / n))
    from scipy.stats import multivariate_normal

    loglik = np.array(
        [
            [
                multivariate_normal(model.step(xs[k], us[k], ws[i]), C).logpdf(xs[k + 1])
                for i in range(n)
            ]
            for k in range(T)
        ]
    )
    post = np.zeros((T, n))
    total = -np.inf
    logs = []
    seqs = list(itertools.product(range(n), repeat=T))
    for seq in seqs:
        lp = np.log(1 / n) + sum(loglik[k, c] for k, c in enumerate(seq))
        if A is None:
            lp += (T - 1) * np.log(1 / n)
        else:
            lp += sum(np.log(A[a, b]) for a, b in zip(seq[:-1], seq[1:], strict=True))
        logs.append(lp)
    logs = np.array(logs)
    total = np.logaddexp.reduce(logs)
    for seq, lp in zip(seqs, logs, strict=True):
        for k, c in enumerate(seq):
            post[k, c] += np.exp(lp - total)
    assert 0.05 < post.max(axis=1).min() < 0.999  # a non-trivial posterior
    assert_allclose(res.responsibilities, post, **ENUM)


def test_compiled_engine_equals_reference():
    rng = np.random.default_rng(8)
    objs = mosaic_objects()
    context = np.repeat([0, 2, 1], 6)
    _, ys, us = _simulate(rng, objs, context, 1e-4)
    model = msd_model(DT)
    pri = [
        Moment(o.weights() + 0.01 * rng.standard_normal(3), np.diag([1e-3, 1e-4, 1e-5]))
        for o in objs
    ]
    for moments in ("exact", "gradient"):
        cfg = MosaicConfig(
            1e-6 * np.eye(2), 1e-4 * np.eye(2), stay=0.9, max_sweeps=3, moments=moments
        )
        a = fit_mosaic(model, ys, us, pri, cfg, engine="sequential")
        b = fit_mosaic(model, ys, us, pri, cfg, engine="compiled")
        assert_allclose(b.history, a.history, rtol=1e-8, atol=1e-12)
        assert_allclose(b.responsibilities, a.responsibilities, rtol=1e-7, atol=1e-10)
        assert_allclose(b.state_means, a.state_means, rtol=1e-8, atol=1e-12)


def _swap_run(rng, seg=100, order=(0, 1, 2, 0, 2, 1), noise_var=1e-4):
    objs = mosaic_objects()
    context = np.repeat(order, seg)
    xs, ys, us = _simulate(rng, objs, context, noise_var)
    return objs, context, xs, ys, us


def test_selects_true_object_and_learns_each():
    """Three objects swapped: the responsibilities follow the held object, each model learns its own."""
    rng = np.random.default_rng(21)
    objs, context, _, ys, us = _swap_run(rng)
    model = msd_model(DT)
    # Start each model from a (M, B, K) 30-60 % off, in a shuffled order.
    perm = [2, 0, 1]
    pri = []
    for i in range(3):
        o = objs[perm[i]]
        M, B, K = (v * f for v, f in zip((o.M, o.B, o.K), rng.uniform(0.4, 1.6, 3), strict=True))
        pri.append(Moment(mbk_to_params(M, B, K, DT), np.diag([0.05, 0.02, 0.01]) ** 2))
    cfg = MosaicConfig(1e-6 * np.eye(2), 1e-4 * np.eye(2), stay=0.99, max_sweeps=30, tol=1e-6)
    res = fit_mosaic(model, ys, us, pri, cfg)
    assert res.converged
    picked = res.responsibilities.argmax(axis=1)
    pair = [int(np.bincount(picked[context == j], minlength=3).argmax()) for j in range(3)]
    assert sorted(pair) == [0, 1, 2]
    assert np.mean(np.array(pair)[context] == picked) > 0.97
    for j, o in enumerate(objs):
        est = params_to_mbk(res.weights[pair[j]].mean, DT)
        assert_allclose([est.M, est.B, est.K], [o.M, o.B, o.K], rtol=0.05)


def test_one_model_reduces_to_trajectory_learner():
    """With N = 1 the EP learner and the 2.4 trajectory learner reach the same w.

    Compared with B2's ``update="em"`` (its exact EM step). The fully factorised EP drops the
    correlations between ``x_{t-1}``, ``x_t`` and ``w`` that EM's pairwise smoothed beliefs
    keep, so its parameter covariance is wider (like the messages of Eq. 2.37-2.40); the
    means and the state beliefs agree.
    """
    from mirrorsim.learn.trajectory import Noise, learn_trajectory, make_trial

    rng = np.random.default_rng(4)
    obj = mosaic_objects()[0]
    context = np.zeros(300, dtype=int)
    _, ys, us = _simulate(rng, [obj], context, 1e-3)
    model = msd_model(DT)
    C, Q = 1e-4 * np.eye(2), 1e-3 * np.eye(2)
    prior = Moment(mbk_to_params(0.8, 2.0, 8.0, DT), np.diag([0.05, 0.02, 0.01]) ** 2)
    x0 = Moment(np.zeros(2), 1e4 * np.eye(2))
    ep = fit_mosaic(
        model, ys, us, [prior], MosaicConfig(C, Q, max_sweeps=200, tol=1e-9), x0_prior=x0
    )
    mp = learn_trajectory(
        model, prior, make_trial(us, ys, x0), Noise(C, Q), tol=1e-6, max_iter=300, update="em"
    )
    assert ep.converged and mp.converged
    assert_allclose(ep.weights[0].mean, mp.posterior.mean, **LEARNER)
    assert np.all(np.diag(ep.weights[0].cov) >= np.diag(mp.posterior.cov))
    assert_allclose(ep.state_means, mp.states[0].means, rtol=0, atol=STATES_ATOL)
    assert np.all(ep.responsibilities == 1.0)


def test_command_is_responsibility_weighted_inverse():
    """Eq. 2.74: the command is ubar + sum_i lambda_i (u_i - ubar), u_i each model's inverse."""
    model = msd_model(DT)
    objs = mosaic_objects()
    ws = [o.weights() for o in objs]
    x = Moment(np.array([0.1, -0.2]), 1e-6 * np.eye(2))
    target = Moment(np.array([0.1 - 0.002, 0.3]), np.diag([1.0, 1e-6]))
    C = 1e-8 * np.eye(2)
    u_prior = Moment(np.zeros(1), 1e6 * np.eye(1))
    # A certain context: the command makes that model reach the target velocity.
    for i in range(3):
        log_p = np.log(np.where(np.arange(3) == i, 1.0, 1e-300))
        cmd = mosaic_command(model, ws, log_p, x, u_prior, target, C)
        assert_allclose(model.step(x.mean, cmd.u.mean, ws[i])[1], 0.3, rtol=1e-4)
    # Mixed contexts: the responsibility-weighted mean of the individual commands.
    cmd = mosaic_command(model, ws, np.log([0.5, 0.3, 0.2]), x, u_prior, target, C)
    assert_allclose(cmd.u.mean, cmd.responsibilities @ cmd.commands, **EXACT)
    assert_allclose(cmd.responsibilities.sum(), 1.0, **EXACT)


def test_bad_input_is_refused():
    model = msd_model(DT)
    pri = [Moment(np.zeros(3), np.eye(3))]
    cfg = MosaicConfig(1e-6 * np.eye(2), 1e-4 * np.eye(2))
    with pytest.raises(ValueError, match="us must have shape"):
        fit_mosaic(model, np.zeros((5, 2)), np.zeros((5, 1)), pri, cfg)
    with pytest.raises(ValueError, match="finite"):
        fit_mosaic(model, np.full((5, 2), np.nan), np.zeros((4, 1)), pri, cfg)
    with pytest.raises(ValueError, match="damping"):
        fit_mosaic(model, np.zeros((5, 2)), np.zeros((4, 1)), pri, cfg._replace(damping=0.0))
    with pytest.raises(ValueError, match="observes the whole state"):
        partial = msd_model(DT, C_out=np.array([[1.0, 0.0]]))
        fit_mosaic(
            partial,
            np.zeros((5, 1)),
            np.zeros((4, 1)),
            pri,
            MosaicConfig(1e-6 * np.eye(2), 1e-4 * np.eye(1)),
        )


def test_online_filter_equals_tilted_components():
    rng = np.random.default_rng(9)
    model, tilted, cav_prev, cav_next, cav_w, u, C, _, _, log_prior = _random_tilted(rng)
    ref = tilted_components(model, u, cav_prev, cav_next, cav_w, log_prior, C)
    got = filter_responsibilities(model, cav_w, cav_prev, u, cav_next, log_prior, C)
    assert_allclose(got.responsibilities, ref.responsibilities, **EXACT)
    assert_allclose(got.predictions, ref.predictions, **EXACT)
    assert_allclose(got.innovations_cov, ref.innovations_cov, **EXACT)


def _command_problem(rng):
    """The three objects' models, a state belief, a desired state, a control prior, C."""
    model = msd_model(DT)
    ws = [o.weights() for o in mosaic_objects()]
    x = Moment(rng.standard_normal(2), _random_spd(rng, 2, 1e-3))
    target = Moment(rng.standard_normal(2), _random_spd(rng, 2, 1e-2))
    u_prior = Moment(rng.standard_normal(1), np.array([[4.0]]))
    C = 1e-4 * np.eye(2)
    return model, ws, x, target, u_prior, C


def test_command_components_equal_condition_linear():
    model, ws, x, target, u_prior, C = _command_problem(np.random.default_rng(10))
    cmd = mosaic_command(model, ws, np.log([0.2, 0.5, 0.3]), x, u_prior, target, C)
    for i, w in enumerate(ws):
        Jx, Ju = model.jac_x(x.mean, u_prior.mean, w), model.jac_u(x.mean, u_prior.mean, w)
        f0 = model.step(x.mean, u_prior.mean, w)
        ref = condition_linear(
            u_prior, Ju, f0 - Ju @ u_prior.mean, C + Jx @ x.cov @ Jx.T + target.cov, target.mean
        )
        assert_allclose(cmd.commands[i], ref.posterior.mean, **EXACT)


def test_mosaic_modules_are_hub_pairs_and_their_inverses_give_the_gated_commands():
    from mirrorsim.learn.mosaic import mosaic_pairs, pairs_command
    from mirrorsim.models.inverse import ForwardInversion, InverseModel
    from mirrorsim.models.pairs import CoupledPair, ModelPair

    rng = np.random.default_rng(11)
    model, ws, x, target, u_prior, C = _command_problem(rng)
    pairs = mosaic_pairs(model, ws, C)
    log_p = np.log([0.2, 0.5, 0.3])
    cmd = pairs_command(pairs, log_p, x, u_prior, target)
    old = mosaic_command(model, ws, log_p, x, u_prior, target, C)
    assert_allclose(cmd.commands, old.commands, rtol=0, atol=0)
    assert_allclose(cmd.u.mean, old.u.mean, rtol=0, atol=0)
    states = rng.standard_normal((4, 2))
    for i, (pair, w) in enumerate(zip(pairs, ws, strict=True)):
        assert isinstance(pair, ModelPair) and isinstance(pair, CoupledPair)
        inv = pair.controller.given(target, u_prior, x.cov)
        assert isinstance(inv, ForwardInversion) and isinstance(inv, InverseModel)
        # the pair's own inverse model, at the state belief, is module i's command
        assert_allclose(inv.command(x.mean[None])[0], cmd.commands[i], **EXACT)
        # its forward model is the learned one
        u = rng.standard_normal((4, 1))
        rows = np.stack([model.step(s, uk, w) for s, uk in zip(states, u, strict=True)])
        assert_allclose(pair.forward(states, u, DT), rows, **EXACT)
        # batched over states: one conditioning per state
        for s, c in zip(states, inv.command(states), strict=True):
            one = mosaic_command(model, [w], [0.0], Moment(s, x.cov), u_prior, target, C)
            assert_allclose(c, one.commands[0], **EXACT)
    with pytest.raises(ValueError, match="given"):
        pairs[0].controller.command(x.mean[None])
    with pytest.raises(TypeError, match="ForwardInversion"):
        pairs_command([ModelPair(model, ws[0], lambda s: s[:, :1])], [0.0], x, u_prior, target)


def test_mosaic_experiment_quick(tmp_path):
    from mirrorsim import experiments

    assert "mosaic" in experiments.available()
    result = experiments.run("mosaic", seed=0, out=tmp_path, quick=True)
    assert (tmp_path / "mosaic.json").is_file()
    assert all(p.is_file() for p in result.plots)
    assert len(result.figures["steps_to_pick_online"]) == 5  # 6 segments, 5 swaps
    assert result.comparisons[0].met is not None
    assert sorted(result.figures["pairing"]) == [0, 1, 2]


def test_learner_wrapper_warns_without_convergence():
    from mirrorsim.learn.mosaic import ConvergenceWarning, MosaicLearner

    rng = np.random.default_rng(2)
    objs, context, _, ys, us = _swap_run(rng, seg=30, order=(0, 1))
    pri = [Moment(o.weights() * 1.1, np.diag([0.05, 0.02, 0.01]) ** 2) for o in objs[:2]]
    cfg = MosaicConfig(1e-6 * np.eye(2), 1e-4 * np.eye(2), stay=0.95, max_sweeps=1)
    learner = MosaicLearner(msd_model(DT), pri, cfg)
    with pytest.warns(ConvergenceWarning):
        assert learner.fit(ys, us) is learner
    assert learner.n_sweeps_ == 1 and not learner.converged_
    assert learner.predict().shape == (context.size,)
