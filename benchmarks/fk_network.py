"""Forward-kinematics network: iterations and CPU time to an RMS error of 0.01 cm.

    python benchmarks/fk_network.py [--quick] [--seed S] [--threads N] [--adam-seconds T]

Same network (3-50-2, sigmoid hidden units, weights uniform in [-0.5, 0.5]), same data
(random configurations of the thesis's arm, links 30/25/15 cm, targets from Eq. 2.77), same
initial weights for every method:

* mirrorsim: :func:`mirrorsim.learn.kinematics.fit_forward_kinematics` (the iterated
  Bayesian MAP update with the exact output-layer block), and the same update without the
  block (plain Levenberg);
* the incremental reading of 2.3.3, :func:`mirrorsim.learn.kinematics.fit_sequential`: one
  single-slice update per sample (an extended Kalman filter on the weights), an iteration
  being one pass over the data;
* ``scipy.optimize.least_squares(method="lm")`` (MINPACK Levenberg-Marquardt) with the
  analytic Jacobian; an iteration is one Jacobian evaluation;
* full-batch Adam (written here in numpy, backpropagation gradient), the best of three
  learning rates, stopped at the target or after ``--adam-seconds`` per learning rate.

Time is CPU time of this process (``time.process_time``) from the same start (weights
given, data in memory) to the first iterate whose training RMS error is at or below
0.01 cm; the Adam budget is CPU time too. BLAS runs single-threaded by default
(``--threads``), so CPU time is about the wall time of an idle machine and, unlike wall
time, does not grow with the load of a shared one.
Goals (issue #2): RMS 0.01 in at most 4 iterations; at least 5x faster than Adam.
"""

from __future__ import annotations

import argparse
import os
import sys


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="smaller data and time budgets")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="BLAS threads (default 1)")
    p.add_argument(
        "--adam-seconds", type=float, default=None, help="time budget per Adam learning rate"
    )
    return p.parse_args(argv)


ARGS = _parse(sys.argv[1:]) if __name__ == "__main__" else None
if ARGS is not None:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.threads)

import time  # noqa: E402

import numpy as np  # noqa: E402

TARGET = 0.01  # cm


def adam(spec, w0, Q, X, lr, seconds, *, beta1=0.9, beta2=0.999, eps=1e-8, max_iter=10**7):
    """Full-batch Adam on the mean squared error; returns (iterations to target or None, time, final rms, iters)."""
    from mirrorsim.models.network import unpack

    (W1, b1), (W2, b2) = (tuple(a.copy() for a in layer) for layer in unpack(spec, w0))
    params = [W1, b1, W2, b2]
    m = [np.zeros_like(p) for p in params]
    v = [np.zeros_like(p) for p in params]
    n = Q.shape[0]
    start = time.process_time()
    rms = np.inf
    for it in range(1, max_iter + 1):
        a = Q @ W1.T + b1
        h = 1.0 / (1.0 + np.exp(-a))
        r = h @ W2.T + b2 - X
        rms = float(np.sqrt(np.sum(r * r) / n))  # RMS at the current weights (before this step)
        if rms <= TARGET:
            return it - 1, time.process_time() - start, rms, it - 1
        if time.process_time() - start > seconds:
            break
        g_out = (2.0 / n) * r
        dW2 = g_out.T @ h
        db2 = g_out.sum(0)
        da = (g_out @ W2) * h * (1.0 - h)
        dW1 = da.T @ Q
        db1 = da.sum(0)
        for k, g in enumerate((dW1, db1, dW2, db2)):
            m[k] = beta1 * m[k] + (1 - beta1) * g
            v[k] = beta2 * v[k] + (1 - beta2) * g * g
            mhat = m[k] / (1 - beta1**it)
            vhat = v[k] / (1 - beta2**it)
            params[k] -= lr * mhat / (np.sqrt(vhat) + eps)
    return None, time.process_time() - start, rms, it


def scipy_lm(spec, w0, Q, X, max_nfev):
    """MINPACK LM with the analytic Jacobian; returns (jac evals to target or None, time, final rms, njev)."""
    from scipy.optimize import least_squares

    from mirrorsim.models.network import forward, jac_weights

    n = Q.shape[0]
    state = {"njev": 0, "hit": None, "t_hit": None, "best": np.inf}
    start = time.process_time()

    class Reached(Exception):
        pass

    def fun(w):
        r = (forward(spec, w, Q) - X).ravel()
        rms = float(np.sqrt(r @ r / n))
        state["best"] = min(state["best"], rms)
        if rms <= TARGET and state["hit"] is None:
            state["hit"] = state["njev"]
            state["t_hit"] = time.process_time() - start
            raise Reached  # stop MINPACK at the target, as the other methods stop
        return r

    def jac(w):
        state["njev"] += 1
        return jac_weights(spec, w, Q).reshape(-1, spec.n_params)

    try:
        least_squares(
            fun, w0, jac=jac, method="lm", max_nfev=max_nfev, xtol=1e-15, ftol=1e-15, gtol=1e-15
        )
    except Reached:
        pass
    elapsed = time.process_time() - start
    t_hit = state["t_hit"] if state["t_hit"] is not None else elapsed
    return state["hit"], t_hit, state["best"], state["njev"]


def ours(spec, w0, Q, X, separable, max_iter):
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics

    start = time.process_time()
    fit = fit_forward_kinematics(
        spec, Q, X, w0, LearnerConfig(target_rms=TARGET, max_iter=max_iter, separable=separable)
    )
    elapsed = time.process_time() - start
    hit = fit.n_iter if fit.converged else None
    return hit, elapsed, float(fit.rms[-1]), fit.n_iter, fit.n_rejected


def sequential(spec, w0, Q, X, epochs):
    from mirrorsim.learn.kinematics import fit_sequential

    start = time.process_time()
    fit = fit_sequential(spec, Q, X, w0, epochs=epochs, rng=np.random.default_rng(0))
    cpu = time.process_time() - start
    hits = np.flatnonzero(fit.rms <= TARGET)
    hit = int(hits[0]) if hits.size else None
    # fit.seconds is wall time per epoch: scale it to the CPU time of the whole call
    t = cpu if hit is None else cpu * float(fit.seconds[hit] / fit.seconds[-1])
    return hit, t, float(fit.rms.min()), epochs


def main(args: argparse.Namespace) -> int:
    from mirrorsim.models.kinematics import THESIS_ARM, forward_kinematics, sample_configurations
    from mirrorsim.models.network import NetworkSpec, init_weights

    n_train = 500 if args.quick else 2000
    adam_seconds = (
        args.adam_seconds if args.adam_seconds is not None else (3.0 if args.quick else 60.0)
    )
    lrs = (3e-3, 1e-2, 3e-2)
    rng = np.random.default_rng(args.seed)
    spec = NetworkSpec(3, (50,), 2)
    Q = sample_configurations(THESIS_ARM, n_train, rng)
    X = forward_kinematics(THESIS_ARM, Q)
    w0 = init_weights(spec, rng, scale=0.5)
    print(
        f"3-50-2 sigmoid network ({spec.n_params} weights), {n_train} samples, links {THESIS_ARM.lengths} cm, "
        f"target training RMS {TARGET} cm, seed {args.seed}, BLAS threads {args.threads}"
    )
    rows = []
    hit, t, rms, iters, rej = ours(spec, w0, Q, X, True, 200)
    rows.append(
        ("mirrorsim MAP + exact output block", hit, t, rms, f"{iters} it, {rej} rejected trials")
    )
    t_ours, hit_ours = t, hit
    hit, t, rms, iters, rej = ours(spec, w0, Q, X, False, 60 if args.quick else 400)
    rows.append(
        ("mirrorsim MAP, plain Levenberg", hit, t, rms, f"{iters} it, {rej} rejected trials")
    )
    hit, t, rms, epochs = sequential(spec, w0, Q, X, 2 if args.quick else 4)
    rows.append(
        ("mirrorsim sequential (Eq. 2.12 per sample)", hit, t, rms, f"{epochs} epochs = iterations")
    )
    hit, t, rms, njev = scipy_lm(spec, w0, Q, X, 300 if args.quick else 2000)
    rows.append(('scipy least_squares(method="lm")', hit, t, rms, f"{njev} Jacobians"))
    best_adam = None
    for lr in lrs:
        hit, t, rms, iters = adam(spec, w0, Q, X, lr, adam_seconds)
        rows.append(
            (
                f"Adam full batch, lr={lr:g}",
                hit,
                t,
                rms,
                f"{iters} steps" + ("" if hit else f" in {adam_seconds:g} s budget"),
            )
        )
        key = (hit is None, t if hit is not None else rms)
        if best_adam is None or key < best_adam[0]:
            best_adam = (key, hit, t, rms, lr)

    print(
        f"\n{'method':38s} {'iters to 0.01':>14s} {'CPU s':>9s} {'final RMS':>11s} {'time / ours':>12s}  notes"
    )
    for name, hit, t, rms, note in rows:
        it_s = "not reached" if hit is None else str(hit)
        t_s = f"{t:9.2f}" if hit is not None else f">{t:8.1f}"
        ratio = (">" if hit is None else "") + f"{t / t_ours:.1f}x"
        print(f"{name:38s} {it_s:>14s} {t_s} {rms:11.5f} {ratio:>12s}  {note}")

    print("\ngoals (issue #2):")
    met_iters = hit_ours is not None and hit_ours <= 4
    print(
        f"  RMS 0.01 in <= 4 iterations: {'met' if met_iters else 'NOT met'} (measured: {hit_ours} iterations)"
    )
    _, a_hit, a_t, a_rms, a_lr = best_adam
    if a_hit is None:
        speed = a_t / t_ours
        print(
            f"  >= 5x faster than Adam: {'met' if speed >= 5 else 'NOT met'} (Adam did not reach 0.01 in "
            f"{a_t:.1f} s, best RMS {a_rms:.4f} at lr={a_lr:g}; ours {t_ours:.2f} s: at least {speed:.1f}x)"
        )
    else:
        speed = a_t / t_ours
        print(
            f"  >= 5x faster than Adam: {'met' if speed >= 5 else 'NOT met'} ({speed:.1f}x: Adam {a_t:.2f} s, ours {t_ours:.2f} s)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(ARGS))
