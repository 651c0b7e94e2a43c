"""Mass-spring-damper parameters: trajectory learner vs least squares, next to Cramer-Rao.

    python benchmarks/msd_parameters.py [--quick] [--seeds N] [--trials N]

Data (the same for every method, per Monte Carlo seed): the object of Eq. 2.75 with
M, B, K = 1, 2, 8 at 100 Hz, zero process noise, known start x_0 = 0, ``--trials`` trials
of 5 s pushed by random smooth forces (sum of sinusoids plus white noise), position and
velocity observed with Gaussian noise of variance 0.1 and 0.5.

Methods, all estimating the weights ``w = [-K/M dt, 1 - B/M dt, dt/M]`` and reading M, B, K
off them:

* mirrorsim: :func:`mirrorsim.learn.trajectory.learn_trajectory` (state sweeps + parameter
  update, Fisher scoring; C = 1e-8 I, Q = var I) from a wrong start (M, B, K = 2, 4, 4) with
  a vague prior;
* OLS: ordinary least squares of the velocity row of Eq. 2.75 on the *noisy* outputs (the
  regressors are noisy too, so it is biased towards zero: errors in variables);
* ``scipy.optimize.least_squares``: the output-error fit, simulating Eq. 2.75 from x_0 and
  minimising the squared output residuals over w (the maximum-likelihood estimate here),
  from the same start;
* the Cramer-Rao bound: the inverse Fisher information ``sum_t S_t^T Q^-1 S_t`` of the
  outputs (``S_t = dx_t/dw``, sensitivities at the true w), mapped to M, B, K by the delta
  method.

Goals (issue #2): recover M, B, K within 2 % in at most 5 trials at variance 0.1, with an
error variance within 1.5x the Cramer-Rao bound (Monte Carlo over seeds); beat least
squares at variance 0.5.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import optimize

from mirrorsim.gaussian import Moment
from mirrorsim.learn.trajectory import Noise, learn_trajectory, make_trial
from mirrorsim.models.linear import mbk_jacobian, mbk_to_params, msd_model, params_to_mbk
from mirrorsim.sim.msd import MassSpringDamper, simulate, sum_of_sinusoids

DT = 0.01
TRUE = np.array([1.0, 2.0, 8.0])
START = (2.0, 4.0, 4.0)


def make_data(rng, var, n_trials, T):
    plant = MassSpringDamper(*TRUE, dt=DT, output_noise_var=var)
    out = []
    for _ in range(n_trials):
        force = (
            5.0
            * sum_of_sinusoids(T - 1, DT, rng, n_components=4, amplitude=5.0, max_freq=2.0)[:, 0]
        )
        force = force + rng.normal(0.0, 1.0, force.shape)
        sim = simulate(plant, force, np.zeros(2), rng)
        out.append((sim.controls, sim.outputs))
    return out


def fit_mirrorsim(data, var):
    model = msd_model(DT)
    trials = [make_trial(u, y, Moment(np.zeros(2), 1e-10 * np.eye(2))) for u, y in data]
    prior = Moment(mbk_to_params(*START, dt=DT), np.eye(3))
    fit = learn_trajectory(
        model,
        prior,
        trials,
        Noise(1e-8 * np.eye(2), var * np.eye(2)),
        warn=False,
        covariance="fisher",
    )
    return fit.posterior.mean, fit.converged


def fit_ols(data):
    X = np.concatenate([np.column_stack([y[:-1], u]) for u, y in data])
    target = np.concatenate([y[1:, 1] for u, y in data])
    return np.linalg.lstsq(X, target, rcond=None)[0]


def _simulate(w, u):
    model = msd_model(DT)
    return model.rollout(np.zeros(2), u, w)


def fit_scipy(data):
    def resid(w):
        return np.concatenate([(_simulate(w, u) - y[1:]).ravel() for u, y in data])

    res = optimize.least_squares(resid, mbk_to_params(*START, dt=DT), x_scale=[1e-2, 1e-2, 1e-3])
    return res.x


def crb_mbk(data, var):
    """Cramer-Rao bound on (M, B, K) from the Fisher information of the outputs."""
    model = msd_model(DT)
    w = mbk_to_params(*TRUE, dt=DT)
    A = model.A(w)
    info = np.zeros((3, 3))
    for u, _ in data:
        xs = np.vstack([np.zeros(2), _simulate(w, u)])
        S = np.zeros((2, 3))
        for t in range(u.shape[0]):
            S = A @ S + model.jac_w(xs[t], u[t], w)
            info += S.T @ S / var
    G = mbk_jacobian(w, DT)
    return G @ np.linalg.inv(info) @ G.T


def to_mbk(w):
    try:
        m = params_to_mbk(w, DT)
        return np.array([m.M, m.B, m.K])
    except ValueError:
        return np.full(3, np.nan)


def run(var, n_seeds, n_trials, T, seed0=0):
    est = {"mirrorsim": [], "OLS": [], "scipy least_squares": []}
    secs = {k: 0.0 for k in est}
    crb = []
    for s in range(n_seeds):
        rng = np.random.default_rng(1000 * seed0 + s)
        data = make_data(rng, var, n_trials, T)
        for name, fn in (
            ("mirrorsim", lambda d: fit_mirrorsim(d, var)[0]),
            ("OLS", fit_ols),
            ("scipy least_squares", fit_scipy),
        ):
            t0 = time.perf_counter()
            w = fn(data)
            secs[name] += time.perf_counter() - t0
            est[name].append(to_mbk(w))
        crb.append(np.diag(crb_mbk(data, var)))
    crb = np.mean(crb, axis=0)
    rows = {}
    for name, e in est.items():
        e = np.array(e)
        err = e - TRUE
        rows[name] = {
            "rms_rel": np.sqrt(np.nanmean((err / TRUE) ** 2, axis=0)),
            "bias_rel": np.nanmean(err / TRUE, axis=0),
            "err_var": np.nanvar(err, axis=0),
            "mse": np.nanmean(err**2, axis=0),
            "within2": float(np.mean(np.all(np.abs(err / TRUE) <= 0.02, axis=1))),
            "seconds": secs[name] / n_seeds,
        }
    return rows, crb


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer Monte Carlo seeds (10)")
    p.add_argument(
        "--seeds", type=int, default=None, help="Monte Carlo seeds (default 100, quick 10)"
    )
    p.add_argument("--trials", type=int, default=5, help="trials per data set (default 5)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    n_seeds = a.seeds or (10 if a.quick else 100)
    T = 500
    print(
        f"M, B, K = {TRUE.tolist()}; {a.trials} trials of {T * DT:g} s at 100 Hz; {n_seeds} seeds\n"
    )
    results = {}
    for var in (0.1, 0.5):
        rows, crb = run(var, n_seeds, a.trials, T, a.seed)
        results[var] = (rows, crb)
        print(f"output noise variance {var}")
        print(
            f"  {'method':22s} {'RMS rel err M/B/K (%)':>24s} {'bias (%)':>20s} {'err var / CRB':>22s} {'all<2%':>7s} {'s/fit':>7s}"
        )
        for name, r in rows.items():
            rms = "/".join(f"{100 * v:.2f}" for v in r["rms_rel"])
            bias = "/".join(f"{100 * v:+.2f}" for v in r["bias_rel"])
            ratio = "/".join(f"{v:.2f}" for v in r["err_var"] / crb)
            print(
                f"  {name:22s} {rms:>24s} {bias:>20s} {ratio:>22s} {r['within2']:7.0%} {r['seconds']:7.3f}"
            )
        print(
            f"  {'Cramer-Rao bound std':22s} "
            + "/".join(f"{100 * np.sqrt(c) / t:.2f}" for c, t in zip(crb, TRUE, strict=True))
            + " (% of M/B/K)"
        )
        ours = rows["mirrorsim"]["mse"]
        for other in ("OLS", "scipy least_squares"):
            ratio = ours / rows[other]["mse"]
            print(
                f"  MSE ratio mirrorsim / {other}: "
                + "/".join(f"{v:.3g}" for v in ratio)
                + " (M/B/K; < 1: mirrorsim better)"
            )
        print()

    rows01, crb01 = results[0.1]
    rows05, _ = results[0.5]
    g1 = bool(np.all(rows01["mirrorsim"]["rms_rel"] <= 0.02))
    ratio = rows01["mirrorsim"]["err_var"] / crb01
    g2 = bool(np.all(ratio <= 1.5))
    g3 = bool(np.all(rows05["mirrorsim"]["mse"] < rows05["OLS"]["mse"]))
    g3b = bool(np.all(rows05["mirrorsim"]["mse"] <= 1.05 * rows05["scipy least_squares"]["mse"]))
    print("goals")
    rms = "/".join(f"{100 * v:.2f}" for v in rows01["mirrorsim"]["rms_rel"])
    print(
        f"  M, B, K within 2 % (RMS) in {a.trials} trials at var 0.1: {rms} % -> {'met' if g1 else 'NOT met'}"
    )
    print(
        "  error variance <= 1.5x Cramer-Rao at var 0.1: "
        + "/".join(f"{v:.2f}" for v in ratio)
        + f" -> {'met' if g2 else 'NOT met'}"
    )
    print(f"  beat OLS at var 0.5 (MSE of each of M, B, K): {'met' if g3 else 'NOT met'}")
    print(
        f"  match scipy least_squares (ML) at var 0.5 within 5 % MSE: {'met' if g3b else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
