"""Inverse kinematics with the learned forward model alone (thesis Fig. 2.4).

The 50-unit network of ``arm-kinematics`` is learned first (on MuJoCo arm data). Then a
Cartesian figure-eight starting at the hand is given as targets, and the joint-angle path is
inferred by forward-backward Gaussian message passing with the network as the only model of
the arm (:func:`mirrorsim.learn.kinematics.infer_joint_trajectory`), 12 iterations as in the
thesis. The inferred joints are then put on the MuJoCo arm, kinematically (where the hand
really is) and dynamically (servoing through them, one target every 0.1 s), and the tracking error is
measured against the targets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "arm-inverse"
TITLE = "Inferring the joint path that tracks a Cartesian trajectory with the learned model"
THESIS = "Fig. 2.4"
CHAPTER = 2

ITERATIONS = 12
Q0 = (0.3, 1.2, 0.8)  # start configuration, rad
SERVO_KP, SERVO_DAMPING, SERVO_DT = 500.0, 20.0, 0.1  # N m/rad, N m s/rad, s per target


def figure_eight(start: np.ndarray, T: int, ax: float = 12.0, ay: float = 8.0) -> np.ndarray:
    """A figure-eight of half-widths ``ax``, ``ay`` (cm) through ``start``; shape (T, 2)."""
    s = np.linspace(0.0, 1.0, T + 1)[1:]
    return start + np.stack([ax * np.sin(2 * np.pi * s), ay * np.sin(4 * np.pi * s)], axis=1)


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.learn.babbling import TARGET_RMS, learn_arm
    from mirrorsim.learn.kinematics import InverseConfig, infer_joint_trajectory
    from mirrorsim.models.kinematics import THESIS_ARM, joint_positions, within_limits
    from mirrorsim.models.network import NetworkOutput
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track
    from mirrorsim.sim.arm import ArmSim, ArmSpec, RenderUnavailable, write_png

    out = Path(out)
    n_train = 300 if quick else 2000
    T = 50 if quick else 100
    stages = track(["learn the network", "infer the joint path"], "arm-inverse")
    next(stages)
    spec, fit, _, _, _, _ = learn_arm(seed, n_train, 15 if quick else 40, target_rms=TARGET_RMS / 3)
    next(stages)
    g = NetworkOutput(spec, fit.belief.mean)
    sim = ArmSim()
    q0 = np.array(Q0)
    targets = figure_eight(sim.forward_kinematics(q0), T)
    cfg = InverseConfig(iterations=ITERATIONS)
    res = infer_joint_trajectory(
        g.output, g.jac_g, targets, q0, THESIS_ARM, cfg, true_kinematics=sim.forward_kinematics
    )
    for _ in stages:  # close the bar
        pass
    true_err = res.true_error
    reach = THESIS_ARM.reach
    final = float(true_err[-1])
    # the first sweep after which the error stays within 1 % (or 1e-4 cm) of its final value
    settle_tol = max(0.01 * final, 1e-4)
    settled = (
        int(np.flatnonzero(np.abs(true_err - final) > settle_tol)[-1] + 1)
        if np.any(np.abs(true_err - final) > settle_tol)
        else 0
    )
    x_true = sim.forward_kinematics(res.q)
    x_model = g.output(res.q)
    # The same joint path executed dynamically on a stiffly servoed arm, 10 Hz targets.
    dyn = ArmSim(ArmSpec(kp=SERVO_KP, damping=SERVO_DAMPING))
    dyn.reset(q0)
    _, x_dyn = dyn.track(res.q, dt=SERVO_DT)
    dyn_err = float(np.sqrt(np.mean(np.sum((x_dyn - targets) ** 2, axis=1))))
    limits_ok = bool(within_limits(THESIS_ARM, res.q).all())

    # ---- Fig. 2.4: desired vs approximated trajectory, arm poses, hand beliefs
    fig, ax = new_figure(width=6.0, height=6.0)
    ax.plot(targets[:, 0], targets[:, 1], "k-", lw=2, label="desired (target) trajectory")
    ax.plot(x_model[:, 0], x_model[:, 1], "b:", lw=2, label="belief: learned model g(q_t)")
    ax.plot(x_true[:, 0], x_true[:, 1], "r--", lw=1, label="true hand (MuJoCo) at q_t")
    ax.plot(
        x_dyn[:, 0], x_dyn[:, 1], "-", color="orange", lw=1, alpha=0.8, label="executed dynamically"
    )
    poses = np.linspace(0, T - 1, 6).astype(int)
    for k, t in enumerate(poses):
        pts = joint_positions(THESIS_ARM, res.q[t])
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            "o-",
            color="0.4",
            lw=1.5,
            ms=3,
            alpha=0.8,
            label="mean arm poses" if k == 0 else None,
        )
        J = g.jac_g(res.q[t])
        S = J @ res.cov[t] @ J.T
        vals, vecs = np.linalg.eigh(S)
        ang = np.linspace(0, 2 * np.pi, 60)
        ell = (
            x_model[t]
            + (
                vecs
                @ (
                    2.0
                    * np.sqrt(np.maximum(vals, 0))[:, None]
                    * np.stack([np.cos(ang), np.sin(ang)])
                )
            ).T
        )
        ax.plot(ell[:, 0], ell[:, 1], "b-", lw=0.8, alpha=0.6)
    pts0 = joint_positions(THESIS_ARM, q0)
    ax.plot(pts0[:, 0], pts0[:, 1], "o-", color="green", lw=1.5, ms=3, label="start pose")
    ax.set_aspect("equal")
    ax.set_xlabel("x1 (cm)")
    ax.set_ylabel("x2 (cm)")
    ax.set_title(
        f"after {ITERATIONS} iterations: RMS {final:.3g} cm (true kinematics)", fontsize=10
    )
    ax.legend(fontsize=7, loc="lower left")
    plot_traj = save_figure(fig, out / "arm_inverse_trajectory.png")

    fig, ax = new_figure()
    it = np.arange(len(true_err))
    ax.semilogy(it, true_err, "o-", label="true kinematics (MuJoCo)")
    ax.semilogy(it, res.model_error, "s--", label="learned model")
    ax.set_xlabel("iteration (forward-backward sweep)")
    ax.set_ylabel("RMS tracking error (cm)")
    ax.legend()
    plot_err = save_figure(fig, out / "arm_inverse_error.png")

    fig, ax = new_figure()
    tt = np.arange(1, T + 1)
    for j in range(3):
        (line,) = ax.plot(tt, res.q[:, j], label=f"q{j + 1}")
        ax.axhline(THESIS_ARM.lower[j], color=line.get_color(), ls=":", lw=0.8)
        ax.axhline(THESIS_ARM.upper[j], color=line.get_color(), ls=":", lw=0.8)
    ax.set_xlabel("time step")
    ax.set_ylabel("joint angle (rad); dotted: limits")
    ax.legend()
    plot_joints = save_figure(fig, out / "arm_inverse_joints.png")
    plots = [plot_traj, plot_err, plot_joints]

    render_note = ""
    try:
        frames = sim.render_frames(res.q[poses[1::2]], targets[poses[1::2]], width=200, height=200)
        path = out / "arm_inverse_mujoco.png"
        write_png(path, np.concatenate(list(frames), axis=1))
        plots.append(path)
    except RenderUnavailable as exc:
        render_note = f" (MuJoCo render skipped: {exc})"

    comparisons = [
        Comparison(
            f"RMS tracking error after {ITERATIONS} iterations (true kinematics)",
            round(final, 5),
            "tracks (Fig. 2.4, no number)",
            "cm",
            note=f"{final / reach:.2e} of the reach; learned model alone, trained to {fit.rms[-1]:.4f} cm RMS",
        ),
        Comparison(
            "iterations until the tracking error settles (within 1 %)",
            settled,
            ITERATIONS,
            "",
            goal=f"<= {ITERATIONS}",
            met=bool(settled <= ITERATIONS),
            note=f"error per iteration (cm): {', '.join(f'{e:.3g}' for e in true_err)}",
        ),
        Comparison(
            "joint limits respected along the path",
            str(limits_ok),
            "[-pi/2, pi/2], [0, pi], [0, pi]",
            "",
            goal="True",
            met=limits_ok,
        ),
        Comparison(
            "RMS error executing the path dynamically on the MuJoCo arm",
            round(dyn_err, 4),
            None,
            "cm",
            note=f"position servos kp={SERVO_KP:g} N m/rad, damping {SERVO_DAMPING:g} N m s/rad, one target "
            f"every {SERVO_DT:g} s (servo lag included)",
        ),
    ]
    summary = (
        f"The joint path for a {T}-step figure-eight (half-widths 12 x 8 cm) was inferred with the learned "
        f"50-unit network alone, {ITERATIONS} forward-backward sweeps of Gaussian messages with the smoothness "
        f"prior q_t ~ N(q_(t-1), {cfg.joint_var} I). The hand, placed by MuJoCo at the inferred joints, "
        f"tracked the targets with RMS {final:.4f} cm ({final / reach:.1e} of the reach) after {ITERATIONS} "
        f"iterations, settling after {settled}; start error {true_err[0]:.2f} cm. All joints stayed within "
        f"the thesis's limits: {limits_ok}. Executed dynamically, RMS {dyn_err:.3f} cm.{render_note}"
    )
    return ExperimentResult(
        name=NAME,
        title=TITLE,
        thesis=THESIS,
        summary=summary,
        figures={
            "link_lengths_cm": list(THESIS_ARM.lengths),
            "T": T,
            "q0": list(Q0),
            "targets": targets,
            "q": res.q,
            "hand_true": x_true,
            "hand_model": x_model,
            "hand_dynamic": x_dyn,
            "true_error_per_iteration": true_err,
            "model_error_per_iteration": res.model_error,
            "network_training_rms": float(fit.rms[-1]),
            "settled_after": settled,
            "dynamic_rms": dyn_err,
        },
        comparisons=comparisons,
        plots=plots,
    )
