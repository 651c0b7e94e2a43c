"""`mirrorsim learn object` over the range a user brings: right, or refused (issue 10, part 3).

    python benchmarks/msd_robustness.py [--quick] [--seeds N] [--ref-seeds R] [--cells "A;B"]
        [--world euler|exact] [--model zoh|euler]

The world (``--world``): ``euler`` simulates the object with Eq. 2.75 itself (the thesis's
model, which the Euler learner assumes exactly); ``exact`` (the default) samples the
continuous object exactly (zero-order hold, :func:`mirrorsim.sim.msd.zoh_matrices`), as a
real object recorded at 100 Hz is. The Cramer-Rao bound and the output-error fit use the
world's true model. ``--model`` is the model ``learn object`` fits (its ``--model``).

Cells: the base cell (object M, B, K = 1, 2, 8; multisine forces of 3-5 sinusoids in
0.2-3 Hz, 5 N std; 3 trials of 500 steps at 100 Hz; noise variance 0.1 on y and on ydot),
and from it one factor at a time over the range of issue 10: noise variances 0.01-1.0 on y
and ydot independently, 1-30 trials of 100-5,000 steps, objects with M 0.1-10 kg,
B 0.05-10 N s/m, K 0.5-100 N/m, forces that are multisines, steps, chirps, white noise, the
closed loop of control by inference, and forces written in the wrong unit (mN: the truth
is then M, B, K x 1000). Each cell is run over ``--seeds`` data sets (default 8).

Per cell and each of M, B, K:

* ``bound``: the Cramer-Rao bound, relative std, from the Fisher information of the outputs
  at the true parameters with the initial state of every trial unknown (a nuisance, as for
  the learner: Schur complement), RMS over the seeds' data;
* mirrorsim (:func:`mirrorsim.learn.identification.identify_object` and the exit code of
  the command line, :func:`~mirrorsim.learn.identification.verdict`): outcome of each
  seed (accepted, refused with exit 2 or 3; ``unc``: refused for a relative posterior std
  above 20 %), the std of the accepted estimates in units of each seed's own bound, its
  95 % confidence bounds, and |bias| / std;
* ``post std/bnd``: the fit's own relative posterior std over the seed's bound (median of
  the accepted fits): whether the std ``learn object`` reports is the bound;
* OLS of the velocity row on the noisy outputs (errors in variables) and the output-error
  maximum-likelihood fit (``scipy.optimize.least_squares`` on the simulated output error,
  weighted by the true noise, initial states solved for at each weight, started at the
  truth: an upper bound on what a peer can do), their std / bound. The output-error fit and
  the bound cost milliseconds, so in the cells whose bound is below 20 % they are run on
  ``--ref-seeds`` data sets (default 100) for the confidence bounds (:func:`judge`).

Goal (issue 10): where the bound of each of M, B, K is below 20 %, std <= 1.5x the bound and
|bias| <= 2 std for each of M, B, K (over the accepted seeds), judged on 95 % confidence
bounds (``met``, ``NOT met`` or ``undecided``, :func:`judge`); elsewhere a refusal, never a
wrong number with exit 0. A number is **wrong** when it is accepted (exit 0), not flagged in
the output (neither undetermined nor poorly determined) and off by more than 3x the bound
or more than 50 %. The report also sets the refusal rule of ``learn object`` (relative
posterior std above 20 %, which a user can apply without knowing the bound) against the
goal's split by the bound: fits refused for their std where the bound is below 20 %, fits
accepted where it is not. The heat map ``msd_robustness_WORLD_MODEL.png`` shows per cell the worst over
M, B, K of std / bound (determined cells) or the refusals and wrong numbers (the others).
The wrong numbers are counted in every cell; in the determined cells (where a 3x-bound
error is a tail event of an estimator at the bound) they are reported but not part of the
goal.
"""

from __future__ import annotations

import argparse
import time
import warnings
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy import optimize, stats

from mirrorsim.learn.closed_loop import closed_loop
from mirrorsim.learn.continuous import zoh_cramer_rao
from mirrorsim.learn.identification import UNCERTAIN_KINDS, NotExcited, identify_object, verdict
from mirrorsim.models.linear import mbk_jacobian, mbk_to_params, params_to_mbk
from mirrorsim.sim.msd import (
    MassSpringDamper,
    euler_responses,
    make_force,
    simulate,
    sum_of_sinusoids,
    zoh_responses,
)

DT = 0.01


class Cell(NamedTuple):
    name: str
    mbk: tuple[float, float, float] = (1.0, 2.0, 8.0)
    noise: tuple[float, float] = (0.1, 0.1)
    trials: int = 3
    steps: int = 500
    force: str = "multisine"
    scale: float = 5.0
    unit: float = 1.0  # the force as written = unit x the force in N


BASE = Cell("base")
CELLS = [
    BASE,
    BASE._replace(name="noise y,ydot 0.01", noise=(0.01, 0.01)),
    BASE._replace(name="noise y 0.01, ydot 1", noise=(0.01, 1.0)),
    BASE._replace(name="noise y 1, ydot 0.01", noise=(1.0, 0.01)),
    BASE._replace(name="noise 1, 1", noise=(1.0, 1.0)),
    BASE._replace(name="1 trial x 100", trials=1, steps=100),
    BASE._replace(name="1 trial x 5000", trials=1, steps=5000),
    BASE._replace(name="15 trials x 500, var 0.5", trials=15, noise=(0.5, 0.5)),
    BASE._replace(name="M B K 0.1 0.05 0.5", mbk=(0.1, 0.05, 0.5), scale=0.5),
    BASE._replace(name="M B K 10 10 100", mbk=(10.0, 10.0, 100.0), scale=50.0),
    BASE._replace(name="M B K 0.1 1 100", mbk=(0.1, 1.0, 100.0), scale=50.0),
    BASE._replace(name="M B K 10 0.05 0.5", mbk=(10.0, 0.05, 0.5)),
    BASE._replace(name="steps", force="steps"),
    BASE._replace(name="chirp", force="chirp"),
    BASE._replace(name="white", force="white"),
    BASE._replace(name="closed loop", force="closed-loop"),
    BASE._replace(name="force in mN", unit=1000.0),
    BASE._replace(name="weak force 0.3 N, var 0.5", scale=0.3, noise=(0.5, 0.5), trials=15),
]
QUICK = ["base", "1 trial x 100", "M B K 10 0.05 0.5", "white", "force in mN"]


def make_data(cell: Cell, rng: np.random.Generator, world: str = "euler"):
    plant = MassSpringDamper(*cell.mbk, dt=DT, discretisation=world)
    us, ys = [], []
    q = np.asarray(cell.noise)
    for _ in range(cell.trials):
        if cell.force == "closed-loop":
            amp = cell.scale / max(cell.mbk[2], 1.0)
            y_star = sum_of_sinusoids(cell.steps, DT, rng, amplitude=amp, max_freq=1.5)[1:]
            noisy = plant.with_noise(float(np.mean(q)))  # feedback on the noisy outputs
            sim = closed_loop(noisy, y_star, rng, exploration=0.2 * cell.scale)
            us.append(cell.unit * sim.controls[:, 0])
            ys.append(sim.outputs)
            continue
        else:
            u = make_force(cell.force, cell.steps, DT, rng, cell.scale)
            x = simulate(plant, u).states
        y = x + np.sqrt(q) * rng.standard_normal(x.shape)
        us.append(cell.unit * u)
        ys.append(y)
    return us, ys


def truth(cell: Cell) -> np.ndarray:
    return np.asarray(cell.mbk) * cell.unit


def _schur_info(sens, free, qi) -> np.ndarray:
    """Information (s, s) of the parameters with the initial state a nuisance (Schur)."""
    Iww = np.einsum("jti,i,kti->jk", sens, qi, sens)
    Iwx = np.einsum("jti,i,kti->jk", sens, qi, free)
    Ixx = np.einsum("jti,i,kti->jk", free, qi, free)
    return Iww - Iwx @ np.linalg.solve(Ixx, Iwx.T)


def crb(cell: Cell, us, ys, world: str = "euler") -> np.ndarray:
    """Relative Cramer-Rao std (3,) of (M, B, K), initial states unknown (nuisance).

    Euler world: the output sensitivities to the weights are the object's own responses to
    the inputs ``x1_t``, ``x2_t``, ``u_t`` of its velocity row
    (:func:`mirrorsim.sim.msd.euler_responses`), those to the initial state its free
    responses; the information of the weights is the Schur complement of the initial
    states'. Exact world: the sensitivities of the zero-order-hold states
    (:func:`mirrorsim.sim.msd.zoh_responses`) to ``log M, log B, log K`` by central
    differences (:func:`mirrorsim.learn.continuous.zoh_cramer_rao`), the same Schur
    complement; the std of a log is the relative std.
    """
    true = truth(cell)
    qi = 1.0 / np.asarray(cell.noise)
    if world == "exact":
        return zoh_cramer_rao(true, us, cell.noise, DT)
    w = mbk_to_params(*true, dt=DT)
    info = np.zeros((3, 3))
    for u, _ in zip(us, ys, strict=True):
        forced, free = euler_responses(w[0], w[1], w[2] * u, DT)
        sens = euler_responses(w[0], w[1], np.stack([forced[:-1, 0], forced[:-1, 1], u]), DT)[0]
        info += _schur_info(sens, free, qi)
    G = mbk_jacobian(w, DT)
    try:
        cov = G @ np.linalg.inv(info) @ G.T
    except np.linalg.LinAlgError:
        return np.full(3, np.inf)
    return np.sqrt(np.clip(np.diag(cov), 0, None)) / true


def to_mbk(w) -> np.ndarray:
    m = params_to_mbk(w, DT, require_positive_mass=False)
    return np.array([m.M, m.B, m.K])


def fit_ols(us, ys) -> np.ndarray:
    X = np.concatenate([np.column_stack([y[:-1], u]) for u, y in zip(us, ys, strict=True)])
    target = np.concatenate([y[1:, 1] for y in ys])
    return to_mbk(np.linalg.lstsq(X, target, rcond=None)[0])


def fit_oe(cell: Cell, us, ys, world: str = "euler") -> np.ndarray:
    """Output-error ML: the world's model (Eq. 2.75, or the zero-order hold over
    ``log M, log B, log K`` in the exact world) from a free x0 per trial, least squares
    weighted by the true noise, started at the truth. The initial states enter linearly and
    are solved for at every weight (variable projection: the same minimum as over weights
    and states together), the weights by ``scipy.optimize.least_squares``."""
    sq = 1.0 / np.sqrt(np.asarray(cell.noise))
    exact = world == "exact"
    w_true = np.log(truth(cell)) if exact else mbk_to_params(*truth(cell), dt=DT)

    def resid(w):
        out = []
        for u, y in zip(us, ys, strict=True):
            if exact:
                forced, free = zoh_responses(*np.exp(w), u, DT)
            else:
                forced, free = euler_responses(w[0], w[1], w[2] * u, DT)
            G = (free * sq).reshape(2, -1).T
            r = ((forced - y) * sq).ravel()
            x0 = np.linalg.lstsq(G, -r, rcond=None)[0]
            out.append(r + G @ x0)
        return np.concatenate(out)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimize.least_squares(
            resid,
            w_true,
            x_scale=1.0 if exact else np.maximum(np.abs(w_true), 1e-6),
            max_nfev=200,
        )
    return np.exp(res.x) if exact else to_mbk(res.x)


class Outcome(NamedTuple):
    code: int  # 0 accepted, 2 or 3 refused
    est: np.ndarray  # (3,) NaN when refused with exit 2
    flagged: np.ndarray  # (3,) bool: undetermined or poorly determined in the output
    reason: str
    seconds: float
    uncertain: bool = False  # refused (exit 3) for its relative std (alone or with others)
    rel_std: np.ndarray = np.full(3, np.nan)  # (3,) the fit's own relative posterior std


def fit_ours(us, ys, model: str = "zoh") -> Outcome:
    t0 = time.perf_counter()
    try:
        fit = identify_object(us, ys, DT, model=model)
    except NotExcited as exc:
        return Outcome(2, np.full(3, np.nan), np.ones(3, bool), str(exc), time.perf_counter() - t0)
    code, reasons = verdict(fit.problems)
    flagged = np.array(
        [
            any(
                n in p.parameters
                for p in fit.problems
                if p.kind in ("undetermined", "poorly-determined")
            )
            for n in "MBK"
        ]
    )
    return Outcome(
        code,
        np.array([fit.M, fit.B, fit.K]),
        flagged,
        "; ".join(f"{p.kind}: {p.message}" for p in reasons),
        time.perf_counter() - t0,
        any(p.kind in UNCERTAIN_KINDS for p in reasons),
        np.asarray(fit.relative_std, float),
    )


def stats_of(est: np.ndarray, true: np.ndarray, bound: np.ndarray) -> dict:
    """std / bound and |bias| / std (3,) of estimates (n, 3); NaN when fewer than 2."""
    e = est[np.all(np.isfinite(est), axis=1)]
    if e.shape[0] < 2:
        nan = np.full(3, np.nan)
        return {"n": e.shape[0], "std_ratio": nan, "bias_std": nan}
    rel = e / true - 1.0
    std = rel.std(axis=0, ddof=1)
    bias = rel.mean(axis=0)
    return {"n": e.shape[0], "std_ratio": std / bound, "bias_std": np.abs(bias) / std}


#: Overall one-sided level of the verdict's bounds is 95 %; from :data:`MIN_DIRECT` seeds of
#: our learner on there are two (paired and direct), each at :data:`LEVEL`, and the better
#: of them is a 95 % bound (Bonferroni over the two); below it the paired bound alone.
LEVEL = 0.975
#: Seeds of our learner from which its std is also bounded directly (bootstrap).
MIN_DIRECT = 20


def _part_level(n: int) -> float:
    """The level of each of the paired bound's two parts (their sum is a bound at the
    level of the paired bound: 95 % alone, :data:`LEVEL` beside the direct one)."""
    paired = LEVEL if n >= MIN_DIRECT else 0.95
    return 1 - (1 - paired) / 2


def _std_upper(z: np.ndarray, level: float) -> np.ndarray:
    """One-sided upper ``level`` bound (3,) of the population std of rows z (n, 3) (chi-square)."""
    n = z.shape[0]
    return z.std(axis=0, ddof=1) * np.sqrt((n - 1) / stats.chi2.ppf(1 - level, n - 1))


def _std_lower(z: np.ndarray, level: float) -> np.ndarray:
    n = z.shape[0]
    return z.std(axis=0, ddof=1) * np.sqrt((n - 1) / stats.chi2.ppf(level, n - 1))


def _mean_halfwidth(z: np.ndarray, level: float) -> np.ndarray:
    n = z.shape[0]
    return stats.t.ppf(level, n - 1) * z.std(axis=0, ddof=1) / np.sqrt(n)


def _std_bootstrap(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided :data:`LEVEL` lower and upper bounds (3,) of the std of rows z, BCa bootstrap.

    Unlike the chi-square bound it does not assume Gaussian errors: a heavy tail of the
    errors (a few seeds several bounds off) widens it as it should.
    """
    res = stats.bootstrap(
        (z,),
        lambda x, axis: np.std(x, axis=axis, ddof=1),
        confidence_level=2 * LEVEL - 1,
        method="BCa",
        n_resamples=4999,
        random_state=np.random.default_rng(0),
    )
    return res.confidence_interval.low, res.confidence_interval.high


def judge(z_ours: np.ndarray, z_oe_paired: np.ndarray, z_oe_ref: np.ndarray) -> dict:
    """The goal judged on 95 % confidence bounds, per M, B, K.

    ``z = (estimate / truth - 1) / bound`` of each seed (the error in units of that seed's
    own Cramer-Rao bound), so ``std(z)`` is the std / bound ratio. Two bounds of our
    learner's std, each one-sided at :data:`LEVEL` (97.5 %), so the better of the two is a
    95 % bound:

    * **paired**: through the output-error ML fit on the same data, which is cheap and so
      run on many more seeds (``z_oe_ref``): ``std(ours) <= std(OE) + std(ours - OE)``
      (the std is a norm), each part by its chi-square bound (:func:`_part_level`);
    * **direct** (from :data:`MIN_DIRECT` seeds of ours): a BCa bootstrap bound of
      ``std(z_ours)`` alone, which needs many seeds of our learner but not the two fits
      to agree seed by seed.

    The bias likewise (paired). A cell is ``met`` when the upper bound of std / bound is
    at most 1.5 and the upper bound of |bias| at most 2 std (point estimate); ``NOT met``
    when the lower bound of std / bound exceeds 1.5 or the lower bound of |bias| exceeds
    2x the upper bound of the std; otherwise ``undecided`` (more seeds are needed). The
    bounds are for the population's std, so the std of the few seeds our learner runs on
    may lie outside them.
    """
    n = z_ours.shape[0]
    if n < 3 or z_oe_ref.shape[0] < 3:
        nan = np.full(3, np.nan)
        return {"ratio": nan, "upper": nan, "lower": nan, "bias": nan, "verdict": "undecided"}
    d = z_ours - z_oe_paired
    ratio = z_ours.std(axis=0, ddof=1)
    part = _part_level(n)
    upper = _std_upper(z_oe_ref, part) + _std_upper(d, part)
    lower = _std_lower(z_oe_ref, part) - _std_upper(d, part)  # std(OE) - std(ours - OE)
    if n >= MIN_DIRECT:  # ours alone, bootstrap
        lo, hi = _std_bootstrap(z_ours)
        upper = np.minimum(upper, hi)
        lower = np.maximum(lower, lo)
    mean = z_oe_ref.mean(axis=0) + d.mean(axis=0)
    half = _mean_halfwidth(z_oe_ref, part) + _mean_halfwidth(d, part)
    bias_hi = np.abs(mean) + half
    bias_lo = np.clip(np.abs(mean) - half, 0, None)
    if np.all(upper <= 1.5) and np.all(bias_hi <= 2.0 * ratio):
        verdict = "met"
    elif np.any(lower > 1.5) or np.any(bias_lo > 2.0 * upper):
        verdict = "NOT met"
    else:
        verdict = "undecided"
    return {
        "ratio": ratio,
        "upper": upper,
        "lower": lower,
        "bias": np.abs(z_ours.mean(axis=0)) / ratio,
        "bias_hi": bias_hi / ratio,
        "verdict": verdict,
    }


def run_cell(
    cell: Cell,
    seeds: int,
    seed0: int,
    ref_seeds: int = 0,
    world: str = "euler",
    model: str = "zoh",
) -> dict:
    """Run the four methods on ``seeds`` data sets of a cell, and, where the bound is below
    20 % (a determined cell), the output-error fit and the bound alone on ``ref_seeds`` in
    all (the first ``seeds`` shared) for the confidence bounds of :func:`judge`."""
    true = truth(cell)
    outs, ols, oe, bounds = [], [], [], []
    t_oe = 0.0
    s = 0
    while True:
        if s >= seeds:
            rms = np.sqrt(np.mean(np.square(bounds), axis=0))
            if s >= ref_seeds or not np.all(rms < 0.2):
                break
        rng = np.random.default_rng([seed0, s, zlib.crc32(cell.name.encode())])
        us, ys = make_data(cell, rng, world)
        bounds.append(crb(cell, us, ys, world))
        if s < seeds:
            outs.append(fit_ours(us, ys, model))
            ols.append(fit_ols(us, ys))
        t0 = time.perf_counter()
        oe.append(fit_oe(cell, us, ys, world))
        t_oe += time.perf_counter() - t0
        s += 1
    bounds_all = np.array(bounds)
    oe_all = np.array(oe)
    n_ref = bounds_all.shape[0]
    bounds, oe = bounds_all[:seeds], oe_all[:seeds]
    bound = np.sqrt(np.mean(np.square(bounds), axis=0))
    est = np.array([o.est for o in outs])
    codes = np.array([o.code for o in outs])
    accepted = codes == 0
    rel_err = np.abs(est / true - 1.0)
    flagged = np.array([o.flagged for o in outs])
    wrong = accepted[:, None] & ~flagged & ((rel_err > 3 * bound) | (rel_err > 0.5))
    determined = bool(np.all(bound < 0.2))
    ours = stats_of(est[accepted], true, bound)
    z_oe = (oe_all / true - 1.0) / bounds_all
    z_ours = (est[accepted] / true - 1.0) / bounds[accepted]
    ci = judge(z_ours, z_oe[:seeds][accepted], z_oe)
    uncertain = np.array([o.uncertain for o in outs])
    if determined:
        met = ci["verdict"]
    else:
        met = "met" if not wrong.any() else "NOT met"
    return {
        "cell": cell,
        "bound": bound,
        "determined": determined,
        "codes": codes,
        "reasons": [o.reason for o in outs if o.code],
        "uncertain": int(uncertain.sum()),
        "ours": ours,
        "ci": ci,
        "n_ref": n_ref,
        "ols": stats_of(np.array(ols), true, bound),
        "oe": stats_of(oe, true, bound),
        "oe_ref": _std_upper(z_oe, LEVEL) if n_ref >= 3 else np.full(3, np.nan),
        "wrong": int(wrong.any(axis=1).sum()),
        "met": met,
        "sec_ours": float(np.mean([o.seconds for o in outs])),
        # the fit's own posterior std against the seed's bound (median over accepted fits)
        "post_bound": (
            np.median(np.array([o.rel_std for o in outs])[accepted] / bounds[accepted], axis=0)
            if accepted.any()
            else np.full(3, np.nan)
        ),
        "sec_oe": t_oe / n_ref,
    }


def _fmt(v) -> str:
    return "/".join("  -  " if not np.isfinite(x) else f"{x:5.2f}" for x in v)


def heat_map(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vals = np.full((len(rows), 3), np.nan)
    for i, r in enumerate(rows):
        if r["determined"]:
            vals[i] = r["ci"]["ratio"]
    fig, ax = plt.subplots(figsize=(7, 0.35 * len(rows) + 1.5))
    im = ax.imshow(vals, cmap="viridis", vmin=0.5, vmax=2.0, aspect="auto")
    for i, r in enumerate(rows):
        for j in range(3):
            if r["determined"]:
                txt = f"{vals[i, j]:.2f}" if np.isfinite(vals[i, j]) else "refused"
            else:
                n = len(r["codes"])
                txt = f"ref {int(np.sum(r['codes'] != 0))}/{n}, wrong {r['wrong']}"
                if j != 1:
                    txt = ""
            color = "w" if np.isfinite(vals[i, j]) else "k"
            ax.text(j, i, txt, ha="center", va="center", fontsize=7, color=color)
    ax.set_xticks(range(3), ["M", "B", "K"])
    ax.set_yticks(range(len(rows)), [r["cell"].name + ("" if r["met"] == "met" else f" ({r['met']})")
                                      for r in rows], fontsize=7)  # fmt: skip
    ax.set_title("std / Cramer-Rao bound (bound < 20 %); elsewhere refusals, wrong numbers")
    fig.colorbar(im, ax=ax, label="std / bound")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="5 cells x 3 seeds (about a minute of CPU)")
    p.add_argument("--seeds", type=int, default=None, help="seeds per cell (default 8, quick 3)")
    p.add_argument(
        "--ref-seeds",
        type=int,
        default=None,
        help="seeds of the output-error fit and the bound in a determined cell, for the "
        "confidence bounds of the verdict (default 100, quick 30)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--out", type=Path, default=Path("out/benchmarks"), help="where the heat map goes"
    )
    p.add_argument("--cells", default=None, help="cell names separated by ';' (default: all)")
    p.add_argument(
        "--world",
        choices=("euler", "exact"),
        default="exact",
        help="how the object is simulated: Eq. 2.75 itself (euler) or the continuous object "
        "sampled exactly (exact, zero-order hold; the default)",
    )
    p.add_argument(
        "--model",
        choices=("zoh", "euler"),
        default="zoh",
        help="the model learn object fits (its --model; default zoh)",
    )
    a = p.parse_args(argv)
    seeds = a.seeds or (3 if a.quick else 8)
    ref_seeds = a.ref_seeds if a.ref_seeds is not None else (30 if a.quick else 100)
    cells = [c for c in CELLS if c.name in QUICK] if a.quick else CELLS
    if a.cells:
        wanted = [n.strip() for n in a.cells.split(";")]
        unknown = sorted(set(wanted) - {c.name for c in CELLS})
        if unknown:
            p.error(f"unknown cell(s) {unknown}; known: {[c.name for c in CELLS]}")
        cells = [c for c in CELLS if c.name in wanted]
    start = time.perf_counter()
    cpu0 = time.process_time()
    rows = []
    print(f"world {a.world}, learn object --model {a.model}")
    print(
        f"{len(cells)} cells x {seeds} seeds (output-error fit and bound on {ref_seeds} seeds "
        "where the bound is below 20 %); std / bound and |bias| / std for M/B/K; 'ours std/bnd "
        "95 %' is the std of the errors in units of each seed's bound, with its 95 % "
        "confidence interval\n"
    )
    head = (
        f"{'cell':28s} {'bound %':>17s} {'acc/2/3':>8s} {'unc':>3s} {'ours std/bnd':>17s} "
        f"{'ours 95 % upper':>17s} {'ours 95 % lower':>17s} {'ours |bias|/std':>17s} "
        f"{'OE-ML std/bnd':>17s} {'OE-ML upper':>17s} {'OLS std/bnd':>17s} "
        f"{'wrong':>5s} {'goal':>9s} {'s ours/OE':>10s} {'post std/bnd':>17s}"
    )
    print(head)
    for cell in cells:
        r = run_cell(cell, seeds, a.seed, ref_seeds, a.world, a.model)
        rows.append(r)
        c = r["codes"]
        ci = r["ci"]
        det = r["determined"]
        print(
            f"{cell.name:28s} {_fmt(100 * r['bound']):>17s} "
            f"{int(np.sum(c == 0))}/{int(np.sum(c == 2))}/{int(np.sum(c == 3)):<4d} "
            f"{r['uncertain']:3d} "
            f"{_fmt(ci['ratio'] if det else r['ours']['std_ratio']):>17s} "
            f"{_fmt(ci['upper'] if det else np.full(3, np.nan)):>17s} "
            f"{_fmt(ci['lower'] if det else np.full(3, np.nan)):>17s} "
            f"{_fmt(ci['bias'] if det else r['ours']['bias_std']):>17s} "
            f"{_fmt(r['oe']['std_ratio']):>17s} {_fmt(r['oe_ref']):>17s} "
            f"{_fmt(r['ols']['std_ratio']):>17s} {r['wrong']:5d} "
            f"{r['met']:>9s} "
            f"{r['sec_ours']:5.2f}/{r['sec_oe']:4.2f} {_fmt(r['post_bound']):>17s}",
            flush=True,
        )
    a.out.mkdir(parents=True, exist_ok=True)
    png = a.out / f"msd_robustness_{a.world}_{a.model}.png"
    heat_map(rows, png)
    print("\nrefusal reasons (first per cell):")
    for r in rows:
        if r["reasons"]:
            print(f"  {r['cell'].name}: {r['reasons'][0][:200]}")
    det = [r for r in rows if r["determined"]]
    other = [r for r in rows if not r["determined"]]

    def names(rs, v):
        return ", ".join(r["cell"].name for r in rs if r["met"] == v)

    print("\ngoal")
    n_met = sum(r["met"] == "met" for r in det)
    print(
        f"  bound < 20 % for M, B, K: std <= 1.5x bound and |bias| <= 2 std, on 95 % bounds: "
        f"{n_met}/{len(det)} cells met"
        + "".join(f"; {v}: {names(det, v)}" for v in ("NOT met", "undecided") if names(det, v))
    )
    print(
        f"  elsewhere: refused or right, no wrong number with exit 0: "
        f"{sum(r['met'] == 'met' for r in other)}/{len(other)} cells met"
        + (f" (NOT met: {names(other, 'NOT met')})" if names(other, "NOT met") else "")
    )
    unc_det = sum(r["uncertain"] for r in det)
    acc_other = sum(int(np.sum(r["codes"] == 0)) for r in other)
    print(
        "  the refusal rule (relative posterior std above 20 %) against the goal: "
        f"{unc_det} of {sum(len(r['codes']) for r in det)} fits refused for their std in the "
        f"cells whose bound is below 20 %; {acc_other} of {sum(len(r['codes']) for r in other)} "
        "fits accepted (exit 0) in the others"
    )
    total_wrong = sum(r["wrong"] for r in rows)
    print(f"  wrong numbers with exit 0 over all {len(rows) * seeds} fits: {total_wrong}")
    print(
        f"  heat map: {png}; {time.perf_counter() - start:.0f} s wall, "
        f"{time.process_time() - cpu0:.0f} s CPU"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
