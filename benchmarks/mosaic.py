"""MOSAIC by EP against switching least squares and an oracle, on swapped objects.

    python benchmarks/mosaic.py [--quick] [--seed S]

The plant holds one of the three objects of ``sim.msd.mosaic_objects()``, swapped every
second, driven by a smoothed random force; outputs are observed with noise variance 1e-3.
Three learners get the same data and the same starting (M, B, K) (30-60 % off, shuffled):

* ours: ``learn.mosaic.fit_mosaic`` (EP, sticky contexts), contexts unknown;
* hard-EM switching least squares: assign each step to the model with the smallest
  prediction error of the observed velocity, refit each model by ordinary least squares on
  its steps, repeat (the usual non-Bayesian baseline);
* oracle least squares: ordinary least squares per object with the *true* contexts given.

Printed: relative errors of M, B, K, context accuracy and CPU time (process time, so that
a shared machine's load does not count), and the ratios of the peers to ours. Goals (from issue #2's "each pair learns its own object"): context accuracy
>= 95 % and every M, B, K within 5 %; reported as met / not met with the numbers.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import linear_sum_assignment

from mirrorsim.gaussian import Moment
from mirrorsim.learn.mosaic import MosaicConfig, fit_mosaic
from mirrorsim.models.linear import mbk_to_params, msd_model, params_to_mbk
from mirrorsim.sim.msd import mosaic_objects

DT = 0.01
NOISE = 1e-3


def simulate(rng, seg, n_segments):
    objs = mosaic_objects()
    order = [int(rng.integers(3))]
    while len(order) < n_segments:
        order.append(int(rng.choice([j for j in range(3) if j != order[-1]])))
    context = np.repeat(order, seg)
    T = context.size
    us = gaussian_filter1d(45.0 * rng.standard_normal(T), 3)[:, None]
    x = np.zeros(2)
    xs = [x]
    for t in range(T):
        A, B = objs[context[t]].matrices()
        x = A @ x + B @ us[t]
        xs.append(x)
    ys = np.array(xs) + np.sqrt(NOISE) * rng.standard_normal((T + 1, 2))
    return objs, context, ys, us


def ols(ys, us, mask):
    """Velocity row of Eq. 2.75 by least squares on the noisy outputs: v' = w . (x, v, u)."""
    X = np.column_stack([ys[:-1][mask], us[mask]])
    return np.linalg.lstsq(X, ys[1:, 1][mask], rcond=None)[0]


def hard_em(ys, us, w0, iters=50):
    ws = np.array(w0, dtype=float)
    X = np.column_stack([ys[:-1], us])
    labels = None
    for _ in range(iters):
        err = (X @ ws.T - ys[1:, 1][:, None]) ** 2
        new = err.argmin(axis=1)
        if labels is not None and np.array_equal(new, labels):
            break
        labels = new
        for i in range(ws.shape[0]):
            if np.sum(labels == i) > 3:
                ws[i] = ols(ys, us, labels == i)
    return ws, labels


def score(ws, labels, objs, context):
    """Pair models with objects (Hungarian on co-occurrence); errors and accuracy."""
    overlap = np.array(
        [[np.sum((labels == i) & (context == j)) for j in range(3)] for i in range(3)]
    )
    rows, cols = linear_sum_assignment(-overlap)
    pair = np.zeros(3, dtype=int)
    pair[cols] = rows
    errs = []
    for j, o in enumerate(objs):
        w = ws[pair[j]]
        if w[2] <= 0:
            errs.append([np.inf] * 3)
            continue
        est = params_to_mbk(w, DT)
        errs.append([abs(est.M - o.M) / o.M, abs(est.B - o.B) / o.B, abs(est.K - o.K) / o.K])
    return np.array(errs), float(np.mean(pair[context] == labels))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    seg, n_seg = (100, 6) if args.quick else (100, 18)
    objs, context, ys, us = simulate(rng, seg, n_seg)
    model = msd_model(DT)
    perm = rng.permutation(3)
    starts = []
    for i in range(3):
        o = objs[perm[i]]
        M, B, K = (v * f for v, f in zip((o.M, o.B, o.K), rng.uniform(0.4, 1.6, 3), strict=True))
        starts.append(mbk_to_params(M, B, K, DT))
    rows = {}

    t0 = time.process_time()
    pri = [Moment(w, np.diag([0.05, 0.02, 0.01]) ** 2) for w in starts]
    cfg = MosaicConfig(1e-6 * np.eye(2), NOISE * np.eye(2), stay=0.99, max_sweeps=40, tol=1e-6)
    fit_mosaic(model, ys[:20], us[:19], pri, cfg)  # compile (cached) outside the timing
    t0 = time.process_time()
    fit = fit_mosaic(model, ys, us, pri, cfg)
    t_ep = time.process_time() - t0
    w_ep = np.stack([w.mean[:3] for w in fit.weights])
    rows["ours: EP (fit_mosaic)"] = (
        *score(w_ep, fit.responsibilities.argmax(1), objs, context),
        t_ep,
    )

    t0 = time.process_time()
    w_hard, lab = hard_em(ys, us, [w for w in starts])
    rows["hard-EM switching least squares"] = (
        *score(w_hard, lab, objs, context),
        time.process_time() - t0,
    )

    t0 = time.process_time()
    w_or = np.stack([ols(ys, us, context == j) for j in range(3)])
    rows["oracle least squares (true contexts)"] = (
        *score(w_or, context, objs, context),
        time.process_time() - t0,
    )

    print(
        f"T = {context.size} steps, {n_seg} segments, output noise variance {NOISE:g}, seed {args.seed}"
    )
    print(
        f"{'learner':40s} {'max rel. err M,B,K':>20s} {'mean rel. err':>14s} {'ctx acc':>8s} {'CPU s':>8s}"
    )
    ours = rows["ours: EP (fit_mosaic)"]
    for name, (errs, acc, t) in rows.items():
        print(f"{name:40s} {np.max(errs):20.4f} {np.mean(errs):14.4f} {acc:8.3f} {t:8.3f}")
    print("ratios to ours (peer / ours):")
    for name, (errs, _acc, t) in rows.items():
        if name.startswith("ours"):
            continue
        print(
            f"  {name:38s} mean error x{np.mean(errs) / np.mean(ours[0]):.2f}, "
            f"time x{t / ours[2]:.3f}"
        )
    ok_acc = ours[1] >= 0.95
    ok_err = np.max(ours[0]) <= 0.05
    print(f"goal: context accuracy >= 95 %: {'met' if ok_acc else 'NOT met'} ({ours[1]:.1%})")
    print(
        f"goal: every M, B, K within 5 %: {'met' if ok_err else 'NOT met'} (largest {np.max(ours[0]):.2%})"
    )


if __name__ == "__main__":
    main()
