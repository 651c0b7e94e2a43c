"""Forward-kinematics network: how few MAP iterations reach an RMS error of 0.01 cm? (issue #2)

    python benchmarks/fk_iterations.py [--quick] [--seeds N] [--samples N]

The thesis (2.6.2) reports 31.66 -> 0.01 after 4 iterations. This script measures, on the
same problem as ``benchmarks/fk_network.py`` (3-50-2 sigmoid network, weights uniform in
[-0.5, 0.5], random configurations of the thesis's arm, links 30/25/15 cm, targets from
Eq. 2.77), how many iterations variants of the iterated MAP update need, over several
seeds. An *iteration* is one Jacobian, i.e. one linearisation of the network and one MAP
update of the weight belief (Eq. 2.10 summed over the samples), always followed by the
exact output-layer block; trial steps that are evaluated but not taken are counted
separately as function evaluations (``fev``: one forward pass and one block solve each).

Variants (all start with the exact output-layer block at the initial weights, iteration 1,
unless stated):

* ``levenberg``: the library's learner, :func:`mirrorsim.learn.kinematics.fit_forward_kinematics`
  (lambda x4 after a rejected trial, x0.5 after an accepted step);
* ``nielsen``: Nielsen's damping update (lambda scaled by ``max(1/3, 1 - (2 rho - 1)^3)``
  with the gain ratio ``rho``; x2, x4, x8 ... after rejections);
* ``geodesic``: Levenberg-Marquardt with geodesic acceleration (Transtrum and Sethna 2012:
  a second-order correction from the directional second derivative, one extra forward
  pass; lambda /3 and x2, the acceleration limited to 0.75 of the velocity);
* ``line search``: the Levenberg direction, then the best of the step lengths 0.5, 1, 2;
* ``oracle``: at every iteration the best of a grid of 6 lambdas x 7 step lengths, judged
  on the training error itself (42 function evaluations per iteration): an optimistic bound
  for any damping schedule or line search along Levenberg directions;
* ``first step = full MAP``: no block-only first iteration; the first update is a full MAP
  update from the initial weights;
* ``passes of mini-batches``: an iteration is one pass over the data in mini-batches of
  200, each mini-batch one MAP update whose prior precision is lambda I plus the information
  of the earlier mini-batches of the pass (the incremental Gauss-Newton method / extended
  Kalman filter with the information reset each pass), then the block; the inner MAP
  updates are counted;
* the library's learner with other numbers of samples (held-out RMS on 5000 fresh
  configurations shows what the training error means there).
"""

from __future__ import annotations

import argparse
import os
import sys


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="3 seeds, 1000 samples")
    p.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (default 5, quick 3)")
    p.add_argument("--samples", type=int, default=None, help="training samples (default 2000)")
    return p.parse_args(argv)


ARGS = _parse(sys.argv[1:]) if __name__ == "__main__" else None
if ARGS is not None:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"

import time  # noqa: E402
from typing import NamedTuple  # noqa: E402

import numpy as np  # noqa: E402
from scipy import linalg  # noqa: E402

TARGET = 0.01  # cm
MAX_ITER = 40


class Run(NamedTuple):
    rms: list[float]  # before the first and after each iteration
    n_fev: int  # trial evaluations in all (taken or not)
    n_inner: int  # MAP updates in all (differs from iterations only for mini-batch passes)
    seconds: float  # CPU time
    test_rms: float | None = None


def problem(seed: int, n: int):
    """The data and initial weights of ``benchmarks/fk_network.py`` and ``arm-kinematics``."""
    from mirrorsim.models.kinematics import THESIS_ARM, forward_kinematics, sample_configurations
    from mirrorsim.models.network import NetworkSpec, init_weights

    rng = np.random.default_rng(seed)
    spec = NetworkSpec(3, (50,), 2)
    Q = sample_configurations(THESIS_ARM, n, rng)
    X = forward_kinematics(THESIS_ARM, Q)
    w0 = init_weights(spec, rng, scale=0.5)
    return spec, Q, X, w0, rng


def _sse(spec, w, Q, X) -> float:
    from mirrorsim.models.network import forward

    r = X - forward(spec, w, Q)
    return float(np.sum(r * r))


def library(spec, Q, X, w0, *, rng=None) -> Run:
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics, rms_error
    from mirrorsim.models.kinematics import THESIS_ARM, forward_kinematics, sample_configurations

    t = time.process_time()
    fit = fit_forward_kinematics(
        spec, Q, X, w0, LearnerConfig(target_rms=TARGET, max_iter=MAX_ITER)
    )
    secs = time.process_time() - t
    test = None
    if rng is not None:
        q_test = sample_configurations(THESIS_ARM, 5000, rng)
        test = rms_error(spec, fit.belief.mean, q_test, forward_kinematics(THESIS_ARM, q_test))
    return Run(list(fit.rms), fit.n_iter + fit.n_rejected, fit.n_iter, secs, test)


def damped(spec, Q, X, w0, *, rule: str, first_block: bool = True) -> Run:
    """Levenberg-type MAP iterations with the exact block and a choice of damping rule.

    ``rule``: ``"levenberg"``, ``"nielsen"``, ``"geodesic"``, ``"line search"`` or ``"oracle"``.
    """
    from mirrorsim.learn.kinematics import output_layer_update
    from mirrorsim.models.network import forward, forward_and_jac_weights

    t0 = time.process_time()
    n, p = Q.shape[0], spec.n_params
    eye = np.eye(p)
    w = np.array(w0, dtype=float)
    sse = _sse(spec, w, Q, X)
    rms = [np.sqrt(sse / n)]
    n_fev = 0
    if first_block:
        w = output_layer_update(spec, w, Q, X)
        sse = _sse(spec, w, Q, X)
        rms.append(np.sqrt(sse / n))
        n_fev += 1
    lam, nu = (1.0 if rule == "geodesic" else 0.1), 2.0
    lam_grid = 10.0 ** np.arange(-4.0, 2.0)
    steps = (0.5, 1.0, 2.0) if rule == "line search" else (1.0,)
    t_grid = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)

    def trial(step):
        nonlocal n_fev
        n_fev += 1
        w_try = output_layer_update(spec, w + step, Q, X)
        return _sse(spec, w_try, Q, X), w_try

    while len(rms) - 1 < MAX_ITER and rms[-1] > TARGET:
        y, J = forward_and_jac_weights(spec, w, Q)
        J = J.reshape(-1, p)
        r = (X - y).reshape(-1)
        info, grad = J.T @ J, J.T @ r
        if rule == "oracle":
            best = (np.inf, None)
            for lam_k in lam_grid:
                v = linalg.solve(info + lam_k * eye, grad, assume_a="pos")
                for t in t_grid:
                    best = min(best, trial(t * v), key=lambda b: b[0])
            if not best[0] < sse:
                break
            sse, w = best
            rms.append(np.sqrt(sse / n))
            continue
        while True:
            chol = linalg.cho_factor(info + lam * eye)
            v = linalg.cho_solve(chol, grad)
            step = v
            if rule == "geodesic":
                h = 0.1  # finite-difference second directional derivative of the network
                n_fev += 1
                r_h = (X - forward(spec, w + h * v, Q)).reshape(-1)
                f_vv = (2.0 / h) * ((r - r_h) / h - J @ v)
                acc = -linalg.cho_solve(chol, J.T @ f_vv)
                step = v + 0.5 * acc if np.linalg.norm(acc) <= 0.75 * np.linalg.norm(v) else None
            if step is not None:
                sse_try, w_try = min((trial(t * step) for t in steps), key=lambda b: b[0])
            if step is not None and sse_try < sse:
                predicted = sse - float(np.sum((r - J @ step) ** 2))
                gain = (sse - sse_try) / max(predicted, 1e-300)
                w, sse = w_try, sse_try
                rms.append(np.sqrt(sse / n))
                if rule == "nielsen":
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * min(gain, 1.5) - 1.0) ** 3)
                    nu = 2.0
                else:
                    lam /= 3.0 if rule == "geodesic" else 2.0
                lam = max(lam, 1e-12)
                break
            if rule == "nielsen":
                lam, nu = lam * nu, 2.0 * nu
            else:
                lam *= 2.0 if rule == "geodesic" else 4.0
            if lam > 1e10:
                return Run(rms, n_fev, len(rms) - 1, time.process_time() - t0)
    return Run(rms, n_fev, len(rms) - 1, time.process_time() - t0)


def minibatch_passes(spec, Q, X, w0, *, batch: int = 200, seed: int = 0) -> Run:
    """One iteration = one pass of mini-batch MAP updates (incremental Gauss-Newton), then the block."""
    from mirrorsim.learn.kinematics import output_layer_update
    from mirrorsim.models.network import forward_and_jac_weights

    t0 = time.process_time()
    n, p = Q.shape[0], spec.n_params
    order_rng = np.random.default_rng(seed)
    w = output_layer_update(spec, w0, Q, X)
    rms = [np.sqrt(_sse(spec, w0, Q, X) / n)]
    sse = _sse(spec, w, Q, X)
    rms.append(np.sqrt(sse / n))
    lam, inner, n_fev = 0.1, 0, 1
    while len(rms) - 1 < MAX_ITER and rms[-1] > TARGET and lam < 1e10:
        w_try = w.copy()
        info = lam * np.eye(p)
        for idx in np.array_split(order_rng.permutation(n), max(1, n // batch)):
            y, J = forward_and_jac_weights(spec, w_try, Q[idx])
            J = J.reshape(-1, p)
            info = info + J.T @ J
            w_try = w_try + linalg.solve(info, J.T @ (X[idx] - y).reshape(-1), assume_a="pos")
            inner += 1
        w_try = output_layer_update(spec, w_try, Q, X)
        n_fev += 1
        sse_try = _sse(spec, w_try, Q, X)
        if sse_try < sse:
            w, sse = w_try, sse_try
            rms.append(np.sqrt(sse / n))
            lam *= 0.5
        else:
            lam *= 4.0
    return Run(rms, n_fev, inner, time.process_time() - t0)


def model_check(seed: int, n: int, stop: float = 0.1) -> None:
    """How far the Gauss-Newton model can be trusted, where the learner first reaches ``stop`` cm.

    Prints the singular-value range of the stacked Jacobian ``J`` (N*2, P), the largest
    output weight, and for several Levenberg lambdas (SVD solve, accurate even where
    ``J^T J`` is singular to machine precision): the RMS the linearised model predicts after
    the step, the RMS really reached (without and with the exact block), and the step's norm.
    """
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics
    from mirrorsim.learn.kinematics import output_layer_update as block
    from mirrorsim.models.network import forward, forward_and_jac_weights, unpack

    spec, Q, X, w0, _ = problem(seed, n)
    fit = fit_forward_kinematics(spec, Q, X, w0, LearnerConfig(target_rms=stop, max_iter=60))
    w = fit.belief.mean
    y, J = forward_and_jac_weights(spec, w, Q)
    J = J.reshape(-1, spec.n_params)
    r = (X - y).reshape(-1)
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    g = U.T @ r
    w_out = unpack(spec, w)[-1][0]
    print(
        f"\nGauss-Newton model at iteration {fit.n_iter} (seed {seed}, RMS {fit.rms[-1]:.4f} cm): "
        f"singular values of J {sv[0]:.3g} .. {sv[-1]:.3g} (condition {sv[0] / sv[-1]:.2g}), "
        f"largest output weight {np.abs(w_out).max():.3g}, largest hidden weight "
        f"{np.abs(w[: w.size - w_out.size - spec.out_dim]).max():.3g}"
    )
    print(
        f"{'lambda':>8s} {'predicted RMS':>14s} {'RMS after step':>15s} {'+ block':>9s} {'|step|':>9s}"
    )
    rms = lambda v: np.sqrt(np.sum((X - forward(spec, v, Q)) ** 2) / n)  # noqa: E731
    for lam in (1e-12, 1e-8, 1e-4, 1e-2, 1e-1, 1.0, 10.0):
        step = Vt.T @ (sv / (sv * sv + lam) * g)
        pred = np.sqrt(np.sum((r - J @ step) ** 2) / n)
        print(
            f"{lam:8.0e} {pred:14.5f} {rms(w + step):15.4g} {rms(block(spec, w + step, Q, X)):9.4f} "
            f"{np.linalg.norm(step):9.3g}"
        )


def _first(rms, level=TARGET):
    hits = np.flatnonzero(np.asarray(rms) <= level)
    return int(hits[0]) if hits.size else None


def _row(name: str, runs: list[Run]) -> tuple[str, list[int | None], float]:
    its = [_first(r.rms) for r in runs]
    it_s = ", ".join("-" if i is None else str(i) for i in its)
    at4 = [r.rms[min(4, len(r.rms) - 1)] for r in runs]
    to01 = [_first(r.rms, 0.1) for r in runs]
    to01_s = ", ".join("-" if i is None else str(i) for i in to01)
    fev = sum(r.n_fev for r in runs) / len(runs)
    inner = sum(r.n_inner for r in runs) / len(runs)
    cpu = sum(r.seconds for r in runs) / len(runs)
    tests = [r.test_rms for r in runs if r.test_rms is not None]
    test_s = f"{np.median(tests):8.3f}" if tests else f"{'':8s}"
    print(
        f"{name:34s} {it_s:>22s} {np.median(at4):9.3f} {to01_s:>18s} {fev:7.1f} {inner:7.1f} "
        f"{cpu:7.2f} {test_s}"
    )
    return name, its, float(np.median(at4))


def main(args: argparse.Namespace) -> int:
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else 5)
    n = args.samples if args.samples is not None else (1000 if args.quick else 2000)
    seeds = range(n_seeds)
    print(
        f"3-50-2 sigmoid network, {n} samples, seeds 0-{n_seeds - 1}, target training RMS {TARGET} cm; "
        f"an iteration = one Jacobian + one MAP update + the exact output block (at most {MAX_ITER})"
    )
    print(
        f"\n{'variant':34s} {'iterations to 0.01':>22s} {'RMS at 4':>9s} {'iterations to 0.1':>18s} "
        f"{'fev':>7s} {'MAPs':>7s} {'CPU s':>7s} {'held-out':>8s}"
    )
    print(
        f"{'':34s} {'(per seed)':>22s} {'(median)':>9s} {'(per seed)':>18s} "
        + " ".join(f"{'(mean)':>7s}" for _ in range(3))
        + f" {'(median)':>8s}"
    )
    problems = [problem(s, n) for s in seeds]
    library(*problem(0, 50)[:4])  # warm up (imports, first BLAS calls) before timing
    rows = [_row("levenberg (library default)", [library(*pr[:4], rng=pr[4]) for pr in problems])]
    for rule in ("nielsen", "geodesic", "line search", "oracle"):
        rows.append(_row(rule, [damped(*pr[:4], rule=rule) for pr in problems]))
    rows.append(
        _row(
            "first step = full MAP",
            [damped(*pr[:4], rule="levenberg", first_block=False) for pr in problems],
        )
    )
    rows.append(
        _row(
            "passes of mini-batches of 200",
            [
                minibatch_passes(*pr[:4], seed=100 + s)
                for s, pr in zip(seeds, problems, strict=True)
            ],
        )
    )
    for m in (50, 500) if args.quick else (50, 500, 8000):
        runs = []
        for s in seeds:
            spec, Q, X, w0, rng = problem(s, m)
            runs.append(library(spec, Q, X, w0, rng=rng))
        row = _row(f"levenberg, {m} samples", runs)
        if m >= 500:  # enough samples to learn the map (held-out error near the training error)
            rows.append(row)
    model_check(0, n)
    print(
        "\n'-': not reached within the iteration limit. fev: trial evaluations (forward pass + block), "
        "taken or not. MAPs: MAP updates (= iterations except for mini-batch passes). held-out: "
        "RMS cm on 5000 fresh configurations (library runs only)."
    )
    hits = [(name, its) for name, its, _ in rows if any(i is not None and i <= 4 for i in its)]
    best = min(rows, key=lambda row: row[2])
    print(
        "\ngoal (issue #2): RMS 0.01 in <= 4 iterations, with >= 500 samples: "
        + (f"met by {', '.join(h[0] for h in hits)}" if hits else "NOT met by any variant")
        + f" (lowest median RMS after 4 iterations: {best[2]:.3f} cm, {best[0]})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(ARGS))
