"""Learning the forward kinematics of the three-joint planar arm (thesis 2.6.2).

Joint configurations are drawn uniformly from the joint limits
``[-pi/2, pi/2] x [0, pi] x [0, pi]``; the MuJoCo arm (:mod:`mirrorsim.sim.arm`) is put in
each and its end-effector site read, giving the training pairs ``(q, x)``. A network with
one layer of 50 sigmoid units, weights uniform in ``[-0.5, 0.5]``, is fitted by the iterated
Bayesian MAP update of :func:`mirrorsim.learn.kinematics.fit_forward_kinematics`, and, for
comparison, by the same update without the exact output-layer block (plain Levenberg).

The thesis gives no link lengths; we use 30, 25 and 15 cm (reach 70 cm), which put the
untrained network's RMS error at about 36 cm, near the thesis's 31.66.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.learn.babbling import HIDDEN, TARGET_RMS, learn_arm

NAME = "arm-kinematics"
TITLE = "Learning the planar arm's forward kinematics with a sigmoid network"
THESIS = "Sec. 2.6.2"
CHAPTER = 2

THESIS_INITIAL_RMS = 31.66
THESIS_ITERATIONS = 4


def _first_at_or_below(values: np.ndarray, level: float) -> int | None:
    hits = np.flatnonzero(np.asarray(values) <= level)
    return int(hits[0]) if hits.size else None


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.learn.kinematics import LearnerConfig, fit_forward_kinematics, rms_error
    from mirrorsim.models.kinematics import THESIS_ARM, forward_kinematics, sample_configurations
    from mirrorsim.models.network import forward
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track

    out = Path(out)
    n_train = 300 if quick else 2000
    n_test = 500 if quick else 5000
    max_iter = 20 if quick else 60
    plain_iter = 10 if quick else 150

    stages = track(["MAP + exact output block", "plain Levenberg"], "arm-kinematics: learning")
    next(stages)
    spec, fit, q, x, rng, w0 = learn_arm(seed, n_train, max_iter, target_rms=0.0)
    next(stages)
    plain = fit_forward_kinematics(
        spec, q, x, w0, LearnerConfig(max_iter=plain_iter, separable=False)
    )
    for _ in stages:  # close the bar
        pass
    q_test = sample_configurations(THESIS_ARM, n_test, rng)
    x_test = forward_kinematics(THESIS_ARM, q_test)
    test_rms = rms_error(spec, fit.belief.mean, q_test, x_test)
    reach = THESIS_ARM.reach

    it_sep = _first_at_or_below(fit.rms, TARGET_RMS)
    it_plain = _first_at_or_below(plain.rms, TARGET_RMS)
    rms4 = float(fit.rms[min(4, len(fit.rms) - 1)])
    t_sep = None if it_sep is None else float(fit.seconds[it_sep])
    posterior_sd = np.sqrt(np.diag(fit.belief.cov))

    fig, ax = new_figure()
    ax.semilogy(
        np.arange(len(fit.rms)), fit.rms, "o-", ms=3, label="Bayesian MAP + exact output block"
    )
    ax.semilogy(
        np.arange(len(plain.rms)),
        plain.rms,
        "s-",
        ms=2,
        alpha=0.7,
        label="Bayesian MAP (plain Levenberg)",
    )
    ax.axhline(TARGET_RMS, color="k", ls=":", lw=1, label=f"{TARGET_RMS} cm (thesis asymptote)")
    ax.plot(
        [0, THESIS_ITERATIONS],
        [THESIS_INITIAL_RMS, TARGET_RMS],
        "r*",
        ms=10,
        label="thesis: 31.66 -> 0.01 in 4",
    )
    ax.set_xlabel("iteration (accepted MAP update)")
    ax.set_ylabel("training RMS Cartesian error (cm)")
    ax.set_title(
        f"{HIDDEN} sigmoid units, {n_train} samples, links {THESIS_ARM.lengths} cm", fontsize=10
    )
    ax.legend(fontsize=8)
    plot_rms = save_figure(fig, out / "arm_kinematics_rms.png")

    err = np.linalg.norm(forward(spec, fit.belief.mean, q_test) - x_test, axis=1)
    fig, ax = new_figure(width=5.0, height=5.0)
    sc = ax.scatter(x_test[:, 0], x_test[:, 1], c=np.log10(err + 1e-12), s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="log10 |error| (cm)")
    ax.set_aspect("equal")
    ax.set_xlabel("x1 (cm)")
    ax.set_ylabel("x2 (cm)")
    ax.set_title("held-out error over the workspace")
    plot_map = save_figure(fig, out / "arm_kinematics_error_map.png")

    comparisons = [
        Comparison(
            "initial RMS Cartesian error",
            round(float(fit.rms[0]), 3),
            THESIS_INITIAL_RMS,
            "cm",
            note=f"weights U[-0.5, 0.5]; links {THESIS_ARM.lengths} cm (ours: the thesis gives none); "
            f"{fit.rms[0] / reach:.3f} of the reach {reach:g} cm",
        ),
        Comparison(
            "RMS error after 4 iterations",
            round(rms4, 5),
            TARGET_RMS,
            "cm",
            goal=f"<= {TARGET_RMS}",
            met=bool(rms4 <= TARGET_RMS),
            note=f"{rms4 / reach:.2e} of the reach",
        ),
        Comparison(
            "iterations to RMS 0.01 cm",
            "not reached" if it_sep is None else it_sep,
            THESIS_ITERATIONS,
            "",
            goal=f"<= {THESIS_ITERATIONS}",
            met=bool(it_sep is not None and it_sep <= THESIS_ITERATIONS),
            note=f"separable MAP update; {fit.n_rejected} rejected Levenberg trials in all; "
            + ("" if t_sep is None else f"{t_sep:.2f} s wall time; ")
            + f"plain Levenberg: {'not within ' + str(plain_iter) if it_plain is None else it_plain} iterations",
        ),
        Comparison(
            "final training RMS error",
            round(float(fit.rms[-1]), 5),
            TARGET_RMS,
            "cm",
            note=f"after {fit.n_iter} iterations; {fit.rms[-1] / reach:.2e} of the reach",
        ),
        Comparison(
            "held-out RMS error",
            round(test_rms, 5),
            None,
            "cm",
            note=f"{n_test} fresh configurations; {test_rms / reach:.2e} of the reach",
        ),
    ]
    summary = (
        f"A {HIDDEN}-unit sigmoid network learned the forward kinematics of the 3-joint arm "
        f"(links {THESIS_ARM.lengths} cm, reach {reach:g} cm, thesis joint limits) from {n_train} random "
        f"configurations measured on the MuJoCo arm. The training RMS error went from {fit.rms[0]:.2f} cm "
        f"(thesis 31.66) to {rms4:.4f} cm after 4 iterations and {fit.rms[-1]:.5f} cm after {fit.n_iter}; "
        + (
            f"it reached 0.01 cm after {it_sep} iterations (thesis: 4). "
            if it_sep is not None
            else "it did not reach 0.01 cm (thesis: after 4 iterations). "
        )
        + f"Held-out RMS {test_rms:.4f} cm ({test_rms / reach:.1e} of the reach). Plain Levenberg without the "
        f"exact output-layer block: {plain.rms[-1]:.3f} cm after {plain.n_iter} iterations."
    )
    return ExperimentResult(
        name=NAME,
        title=TITLE,
        thesis=THESIS,
        summary=summary,
        figures={
            "link_lengths_cm": list(THESIS_ARM.lengths),
            "reach_cm": reach,
            "n_train": n_train,
            "n_test": n_test,
            "hidden_units": HIDDEN,
            "rms_per_iteration": fit.rms,
            "seconds_per_iteration": fit.seconds,
            "lambda_per_iteration": fit.lam,
            "rms_per_iteration_plain_levenberg": plain.rms,
            "iterations_to_0.01": it_sep,
            "iterations_to_0.01_plain": it_plain,
            "rejected_trials": fit.n_rejected,
            "test_rms": test_rms,
            "test_rms_fraction_of_reach": test_rms / reach,
            "posterior_sd_median": float(np.median(posterior_sd)),
        },
        comparisons=comparisons,
        plots=[plot_rms, plot_map],
    )
