"""Learning an object's dynamics by Bayesian distal learning (thesis 2.6.1, Fig. 2.5).

The hand holds an unknown mass-spring-damper object (Eq. 2.75-2.76, 100 Hz) and must track a
desired trajectory. Each trial (5 s) plans the forces by control by inference over the whole
trial with the current forward model (:func:`mirrorsim.learn.control.plan`), applies them to
the object, observes its noisy position and velocity, and re-learns the forward model's three
weights ``w = [-K/M dt, 1 - B/M dt, dt/M]`` with the trajectory learner of 2.4
(:func:`mirrorsim.learn.trajectory.trajectory_learner`); the posterior of one trial is the
prior of the next. The start is random (M, B, K drawn uniformly), the output noise variance
is 0.1, 0.3 and 0.5, and M, B, K are read off the weights (with delta-method errors).

The thesis reports that the estimates "converged over 15 trials to very good
approximations" (Fig. 2.5a, variance 0.1) and shows the tracking MSE falling (Fig. 2.5b).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "object-dynamics"
TITLE = "Learning an object's dynamics (M, B, K) by distal learning"
THESIS = "Fig. 2.5"
CHAPTER = 2

#: The held object (kg, N s/m, N/m).
TRUE_MBK = (1.0, 2.0, 8.0)
VARIANCES = (0.1, 0.3, 0.5)
#: An estimate has "converged" when M, B and K all stay within this relative error.
CONVERGED_WITHIN = 0.05


def _first_converged(rel_err: np.ndarray, within: float) -> int | None:
    """First trial (1-based) from which every later trial has all errors <= within."""
    ok = np.all(rel_err <= within, axis=1)
    for k in range(len(ok)):
        if ok[k:].all():
            return k + 1
    return None


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.gaussian import Moment
    from mirrorsim.learn.distal import distal_learning
    from mirrorsim.learn.trajectory import trajectory_learner
    from mirrorsim.models.linear import mbk_to_params, msd_model, params_to_mbk
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.sim.msd import MassSpringDamper, sum_of_sinusoids

    out = Path(out)
    rng = np.random.default_rng(seed)
    dt = 0.01
    n_trials = 3 if quick else 15
    seconds = 2.0 if quick else 5.0
    T = int(round(seconds / dt))
    model = msd_model(dt)
    M, B, K = TRUE_MBK
    truth = np.array(TRUE_MBK)
    desired = sum_of_sinusoids(T, dt, rng, n_components=3, amplitude=1.0, max_freq=1.0)
    # Random start (thesis: "started from randomly selected initial condition").
    start = (rng.uniform(0.3, 3.0), rng.uniform(0.5, 5.0), rng.uniform(1.0, 15.0))
    w_start = mbk_to_params(*start, dt=dt)
    prior = Moment(w_start, 0.01 * np.eye(3))  # H^-1 = 0.01, as in 2.6.1

    curves: dict[str, dict[str, list]] = {}
    comparisons: list[Comparison] = []
    for var in VARIANCES:
        plant = MassSpringDamper(M, B, K, dt=dt, output_noise_var=var)
        res = distal_learning(
            model,
            prior,
            plant,
            desired[1:],
            n_trials=n_trials,
            rng=rng,
            x0=desired[0],
            learner=trajectory_learner(1e-6, var, x0_cov=1e-6),
            progress=False,
        )
        est, std = [], []
        for k in range(n_trials + 1):
            try:
                mbk = params_to_mbk(res.means[k], dt, res.covs[k])
                est.append([mbk.M, mbk.B, mbk.K])
                std.append(list(mbk.std))
            except ValueError:  # a non-physical weight (dt/M <= 0): no M, B, K
                est.append([np.nan] * 3)
                std.append([np.nan] * 3)
        est_a = np.array(est)
        rel = np.abs(est_a[1:] - truth) / truth
        rel = np.where(np.isnan(rel), np.inf, rel)
        mse = res.mse.mean(axis=1)
        conv = _first_converged(rel, CONVERGED_WITHIN)
        curves[str(var)] = {
            "M": est_a[:, 0].tolist(),
            "B": est_a[:, 1].tolist(),
            "K": est_a[:, 2].tolist(),
            "std": std,
            "mse": mse.tolist(),
            "relative_error_final": rel[-1].tolist(),
            "converged_trial": conv,
        }
        comparisons.append(
            Comparison(
                quantity=f"trial from which M, B, K stay within {CONVERGED_WITHIN:.0%} (var {var})",
                ours=float("nan") if conv is None else conv,
                thesis="within 15 trials",
                unit="trial",
                goal=f"<= {n_trials}",
                met=conv is not None,
                note=f"{n_trials} trials of {seconds:g} s at 100 Hz; true M, B, K = {TRUE_MBK}",
            )
        )
        comparisons.append(
            Comparison(
                quantity=f"largest relative error of M, B, K after trial {n_trials} (var {var})",
                ours=round(float(rel[-1].max()), 4),
                thesis="'very good approximations'",
                unit="",
                note="start " + ", ".join(f"{v:.2f}" for v in start),
            )
        )
        comparisons.append(
            Comparison(
                quantity=f"tracking MSE first -> last trial (var {var})",
                ours=f"{mse[0]:.4g} -> {mse[-1]:.4g}",
                thesis="decreasing (Fig. 2.5b)",
                unit="",
                goal="last < first",
                met=bool(mse[-1] < mse[0]),
                note="MSE of the true outputs against the desired ones, mean of y and ydot",
            )
        )

    plots = []
    trials = np.arange(n_trials + 1)
    fig, axes = new_figure(1, 3, width=4.2, height=3.4)
    for ax, name, true_v in zip(axes, "MBK", truth, strict=True):
        for var in VARIANCES:
            ax.plot(trials, curves[str(var)][name], marker="o", ms=3, label=f"var {var}")
        ax.axhline(true_v, color="k", ls="--", lw=1, label="true")
        ax.set_xlabel("trial")
        ax.set_title(name)
    axes[0].legend(fontsize=8)
    fig.suptitle("Fig. 2.5a: parameter estimates per trial")
    plots.append(save_figure(fig, out / "object-dynamics-parameters.png"))
    fig, ax = new_figure(width=5.0, height=3.4)
    for var in VARIANCES:
        ax.plot(
            np.arange(1, n_trials + 1),
            curves[str(var)]["mse"],
            marker="o",
            ms=3,
            label=f"var {var}",
        )
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("tracking MSE")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 2.5b: total error (MSE) during training")
    plots.append(save_figure(fig, out / "object-dynamics-mse.png"))

    finals = "; ".join(
        f"var {v}: M={curves[str(v)]['M'][-1]:.3f}, B={curves[str(v)]['B'][-1]:.3f}, "
        f"K={curves[str(v)]['K'][-1]:.3f}"
        for v in VARIANCES
    )
    summary = (
        f"An object with M, B, K = {TRUE_MBK} is learned from the random start "
        f"({start[0]:.2f}, {start[1]:.2f}, {start[2]:.2f}) over {n_trials} trials of {seconds:g} s "
        "at 100 Hz; each trial plans by control by inference with the current model and "
        f"re-learns the weights with the trajectory learner. After the last trial: {finals}."
    )
    return ExperimentResult(
        name=NAME,
        title=TITLE,
        thesis=THESIS,
        summary=summary,
        figures={
            "true": list(TRUE_MBK),
            "start": list(start),
            "variances": list(VARIANCES),
            "curves": curves,
        },
        comparisons=comparisons,
        plots=plots,
    )
