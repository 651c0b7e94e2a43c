"""``mirrorsim learn ...``: learn forward models from users' recorded data (thesis ch. 2).

Commands
--------
``mirrorsim learn object --data TRIALS.csv --dt DT [--out PARAMS.json]``
    Learn the mass-spring-damper forward model of Eq. 2.75 (weights
    ``w = [-K/M dt, 1 - B/M dt, dt/M]``) from recorded trials with the trajectory learner
    of 2.4 and print M, B, K with their posterior standard deviations.
``mirrorsim learn simulate-object --out TRIALS.csv``
    Write an example TRIALS.csv from the simulated object, to try the command above.

TRIALS.csv has the header ``trial,t,u,y,ydot``: one row per step; ``u`` is the force
applied from ``t`` to ``t + dt``; ``y`` and ``ydot`` are the noisy observed position and
velocity at ``t``. Rows of one trial need not be contiguous but their ``t`` must increase
by ``dt``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, NamedTuple

import numpy as np
import typer

from mirrorsim.io import InputError

__all__ = ["register", "learn_app", "read_trials", "learn_object", "RecordedTrial"]

learn_app = typer.Typer(
    name="learn",
    help="Learn forward models from recorded data (thesis chapter 2).",
    no_args_is_help=True,
)

COLUMNS = ("trial", "t", "u", "y", "ydot")


class RecordedTrial(NamedTuple):
    """One trial read from TRIALS.csv.

    Attributes
    ----------
    label : str
    t : ndarray, shape (N,)
    u : ndarray, shape (N,)
        ``u[k]`` acts from ``t[k]`` to ``t[k] + dt`` (the last one is not used).
    y : ndarray, shape (N, 2)
        Observed position and velocity at ``t``.
    lines : ndarray of int, shape (N,)
        File lines of the rows.
    """

    label: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    lines: np.ndarray


def read_trials(path: Path, dt: float) -> list[RecordedTrial]:
    """Read and validate TRIALS.csv.

    Raises
    ------
    InputError
        Missing file or columns, a value that is not a finite number, ``t`` not increasing
        within a trial, steps of ``t`` that are not ``dt`` (within 1 %), or a trial with a
        single step; each names the file and the line.
    """
    from mirrorsim.io import read_csv_table

    if not (dt > 0 and np.isfinite(dt)):
        raise InputError(f"--dt must be a positive number of seconds, found {dt}", field="--dt")
    table = read_csv_table(path, required=COLUMNS, text=("trial",))
    labels = table["trial"]
    order: dict[str, list[int]] = {}
    for i, lab in enumerate(labels):
        order.setdefault(str(lab), []).append(i)
    trials = []
    for lab, rows in order.items():
        idx = np.asarray(rows)
        t = table["t"][idx]
        if idx.size < 2:
            raise table.error(
                int(idx[0]),
                f"trial {lab!r} has a single step; a trial needs at least two rows (t and t + dt)",
                field="trial",
            )
        dts = np.diff(t)
        bad = np.flatnonzero(dts <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise table.error(
                int(idx[k]),
                f"t must increase within trial {lab!r}: found {t[k]:g} after {t[k - 1]:g}",
                field="t",
            )
        off = np.flatnonzero(np.abs(dts - dt) > 0.01 * dt)
        if off.size:
            k = int(off[0]) + 1
            raise table.error(
                int(idx[k]),
                f"t must advance by dt = {dt:g} s within trial {lab!r}: found a step of "
                f"{dts[k - 1]:g} s (from {t[k - 1]:g} to {t[k]:g})",
                field="t",
            )
        y = np.column_stack([table["y"][idx], table["ydot"][idx]])
        trials.append(RecordedTrial(lab, t, table["u"][idx], y, table.lines[idx]))
    return trials


def _noise_variance(trials: list[RecordedTrial]) -> np.ndarray:
    """Output noise variance per column from second differences (white noise: 6 sigma^2)."""
    d2 = [np.diff(tr.y, n=2, axis=0) for tr in trials if tr.y.shape[0] >= 3]
    if not d2:
        return np.array([1e-2, 1e-2])
    v = np.concatenate(d2).var(axis=0) / 6.0
    return np.maximum(v, 1e-12)


def learn_object(
    trials: list[RecordedTrial],
    dt: float,
    *,
    output_var: np.ndarray | None = None,
    state_var: float = 1e-6,
) -> dict[str, Any]:
    """Learn M, B, K from recorded trials with the trajectory learner (thesis 2.4, Eq. 2.75).

    Parameters
    ----------
    trials : list of RecordedTrial
    dt : float
    output_var : ndarray, shape (2,), optional
        Output noise variances of ``y`` and ``ydot``; estimated from the data's second
        differences if not given.
    state_var : float
        Forward-model covariance ``C`` (times the identity).

    Returns
    -------
    dict
        ``M, B, K`` and their standard deviations, the weights and their covariance, the
        noise used, and the learner's convergence report.
    """
    from mirrorsim.gaussian import Moment
    from mirrorsim.learn.trajectory import Noise, learn_trajectory, make_trial
    from mirrorsim.models.linear import msd_model, params_to_mbk

    q = _noise_variance(trials) if output_var is None else np.asarray(output_var, dtype=float)
    Q = np.diag(q)
    model = msd_model(dt)
    data = [
        make_trial(tr.u[:-1, None], tr.y, Moment(tr.y[0], 100.0 * Q + 1e-9 * np.eye(2)))
        for tr in trials
    ]
    # Start from ordinary least squares of the velocity row on the noisy outputs (biased by
    # the noise in the regressors, but a sensible first linearisation point).
    X = np.concatenate([np.column_stack([tr.y[:-1], tr.u[:-1]]) for tr in trials])
    target = np.concatenate([tr.y[1:, 1] for tr in trials])
    w_ols = np.linalg.lstsq(X, target, rcond=None)[0]
    if not w_ols[2] > 0:
        w_ols = np.array([-dt, 1.0 - dt, dt])  # M = B = K = 1
    prior = Moment(w_ols, np.diag([1.0, 1.0, 1.0]))
    fit = learn_trajectory(model, prior, data, Noise(state_var * np.eye(2), Q), warn=False)
    w, W = fit.posterior
    if not w[2] > 0:
        raise ValueError(
            f"the data do not determine a positive mass (learned dt/M = {w[2]:.3g}); "
            "check the units of u and that the force excites the object"
        )
    mbk = params_to_mbk(w, dt, W)
    return {
        "M": mbk.M,
        "B": mbk.B,
        "K": mbk.K,
        "M_std": float(mbk.std[0]),
        "B_std": float(mbk.std[1]),
        "K_std": float(mbk.std[2]),
        "std": {"M": float(mbk.std[0]), "B": float(mbk.std[1]), "K": float(mbk.std[2])},
        "mbk_cov": mbk.cov,
        "weights": w,
        "weights_names": list(model.names),
        "weights_cov": W,
        "dt": dt,
        "output_noise_var": q,
        "state_noise_var": state_var,
        "n_trials": len(trials),
        "n_steps": int(sum(tr.t.shape[0] for tr in trials)),
        "converged": bool(fit.converged),
        "n_iter": int(fit.n_iter),
        "model": "mass-spring-damper, thesis Eq. 2.75-2.76; learner: mirrorsim.learn.trajectory",
    }


@learn_app.command("object")
def object_command(
    data: Annotated[Path, typer.Option("--data", help="TRIALS.csv with header trial,t,u,y,ydot.")],
    dt: Annotated[float, typer.Option("--dt", help="Time step in seconds (0.01 at 100 Hz).")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the learned model as JSON.")
    ] = None,
    noise_var: Annotated[
        float | None,
        typer.Option(
            "--noise-var", help="Output noise variance of y and ydot (default: estimated)."
        ),
    ] = None,
    state_var: Annotated[
        float, typer.Option("--state-var", help="Forward-model covariance C.")
    ] = 1e-6,
) -> None:
    """Learn an object's M, B, K (Eq. 2.75) from recorded trials and print them."""
    from mirrorsim.io import atomic_write_json

    trials = read_trials(data, dt)
    if noise_var is not None and not noise_var > 0:
        raise InputError(f"--noise-var must be positive, found {noise_var}", field="--noise-var")
    if not state_var > 0:
        raise InputError(f"--state-var must be positive, found {state_var}", field="--state-var")
    try:
        result = learn_object(
            trials,
            dt,
            output_var=None if noise_var is None else np.array([noise_var, noise_var]),
            state_var=state_var,
        )
    except ValueError as exc:
        raise InputError(str(exc), path=data) from None
    q = result["output_noise_var"]
    typer.echo(
        f"{result['n_trials']} trial(s), {result['n_steps']} steps; output noise var {q[0]:.3g} (y), {q[1]:.3g} (ydot)"
    )
    for name, unit in (("M", "kg"), ("B", "N s/m"), ("K", "N/m")):
        typer.echo(f"{name} = {result[name]:.4f} +- {result[name + '_std']:.4f} {unit}")
    if not result["converged"]:
        typer.echo(
            f"warning: the learner stopped after {result['n_iter']} passes without converging",
            err=True,
        )
    if out is not None:
        atomic_write_json(out, result)
        typer.echo(f"wrote {out}")


@learn_app.command("simulate-object")
def simulate_object_command(
    out: Annotated[Path, typer.Option("--out", help="Where to write TRIALS.csv.")],
    M: Annotated[float, typer.Option("--M", help="Mass (kg).")] = 1.0,
    B: Annotated[float, typer.Option("--B", help="Damping (N s/m).")] = 2.0,
    K: Annotated[float, typer.Option("--K", help="Spring constant (N/m).")] = 8.0,
    noise_var: Annotated[float, typer.Option("--noise-var", help="Output noise variance.")] = 0.1,
    trials: Annotated[int, typer.Option("--trials", help="Number of trials.")] = 3,
    seconds: Annotated[float, typer.Option("--seconds", help="Length of a trial (s).")] = 5.0,
    dt: Annotated[float, typer.Option("--dt", help="Time step (s).")] = 0.01,
    seed: Annotated[int, typer.Option("--seed", help="Random seed.")] = 0,
) -> None:
    """Write an example TRIALS.csv: the object of Eq. 2.75 pushed by random smooth forces."""
    from mirrorsim.io import atomic_write_text
    from mirrorsim.sim.msd import MassSpringDamper, simulate, sum_of_sinusoids

    if trials < 1 or seconds <= 0 or dt <= 0:
        raise InputError("--trials must be >= 1 and --seconds, --dt positive", field="--trials")
    try:
        plant = MassSpringDamper(M, B, K, dt=dt, output_noise_var=noise_var)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    rng = np.random.default_rng(seed)
    n = int(round(seconds / dt))
    lines = [",".join(COLUMNS)]
    for k in range(trials):
        force = (
            5.0
            * sum_of_sinusoids(n - 1, dt, rng, n_components=4, amplitude=K / 2 + 1, max_freq=2.0)[
                :, 0
            ]
        )
        force = force + rng.normal(0.0, 1.0, force.shape)
        sim = simulate(plant, force, rng.normal(0.0, 0.1, 2), rng)
        u = np.append(sim.controls[:, 0], 0.0)  # the last row's force acts after the record
        for i in range(n):
            lines.append(
                f"{k + 1},{i * dt:.6f},{u[i]:.6f},{sim.outputs[i, 0]:.6f},{sim.outputs[i, 1]:.6f}"
            )
    atomic_write_text(out, "\n".join(lines) + "\n")
    typer.echo(
        f"wrote {out}: {trials} trial(s) of {n} steps, M={M}, B={B}, K={K}, noise var {noise_var}"
    )
    typer.echo(f"try: mirrorsim learn object --data {out} --dt {dt}")


def register(app: typer.Typer) -> None:
    """Add the ``learn`` group to the main application."""
    app.add_typer(learn_app, name="learn")
