"""``mirrorsim learn ...``: learn forward models from users' recorded data (thesis ch. 2).

Commands
--------
``mirrorsim learn object --data TRIALS.csv --dt DT [--out PARAMS.json] [--model zoh|euler]``
    Learn the physical M, B, K of a mass-spring-damper from recorded trials and print them
    with their posterior standard deviations, whether the fit converged and how well the
    model explains the data (innovation whiteness and NIS). ``--model zoh`` (the default):
    the continuous object sampled exactly with ``u`` held from ``t`` to ``t + dt``, by
    maximum likelihood (:mod:`mirrorsim.learn.continuous`); ``--model euler``: the thesis's
    Eq. 2.75 (weights ``w = [-K/M dt, 1 - B/M dt, dt/M]``) with the trajectory learner of 2.4.
    Exit code 2 for bad input or data that do not excite the object, 3 for an estimate it
    refuses (non-physical unless ``--allow-nonphysical``; M, B or K with a relative std
    above 20 % unless ``--allow-uncertain``; not converged; with ``--model zoh``, innovations
    that are not white: a misfit); see
    :mod:`mirrorsim.learn.identification` and docs/object-learning.md.
``mirrorsim learn simulate-object --out TRIALS.csv [--discretisation exact|euler]``
    Write an example TRIALS.csv from the simulated object, to try the command above; by
    default the continuous object sampled exactly (a physical object is continuous),
    ``--discretisation euler`` for the thesis's Eq. 2.75.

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


def learn_object(
    trials: list[RecordedTrial],
    dt: float,
    *,
    output_var: np.ndarray | None = None,
    state_var: float = 1e-6,
    max_iter: int = 100,
    model: str = "zoh",
) -> dict[str, Any]:
    """Learn M, B, K from recorded trials (the exact model, or the thesis's Eq. 2.75).

    The checks of :func:`mirrorsim.learn.identification.identify_object` decide whether the
    answer can be believed: a consistent start, several starts when the first answer is
    suspicious, innovation diagnostics, physical and identifiability checks.

    Parameters
    ----------
    trials : list of RecordedTrial
    dt : float
    output_var : ndarray, shape (2,), optional
        Output noise variances of ``y`` and ``ydot``; estimated from the data if not given.
    state_var : float
        Forward-model covariance ``C`` (times the identity).
    max_iter : int
        Passes of the learner (BFGS iterations for ``"zoh"``) per start.
    model : {"zoh", "euler"}
        See :func:`mirrorsim.learn.identification.identify_object`.

    Returns
    -------
    dict
        ``M, B, K`` and their standard deviations, the weights and their covariance, the
        noise used, the convergence report (``converged``, ``n_iter``, ``monotone``,
        ``start``), the innovation diagnostics, ``physical``, ``undetermined`` and
        ``problems`` (each with ``kind``, ``message``, ``parameters``).

    Raises
    ------
    mirrorsim.learn.identification.NotExcited
        The data do not determine M, B, K (the message says what is missing).
    """
    from mirrorsim.learn.identification import POOR_REL_STD, identify_object
    from mirrorsim.models.linear import msd_model

    fit = identify_object(
        [tr.u[:-1] for tr in trials],
        [tr.y for tr in trials],
        dt,
        output_var=output_var,
        state_var=state_var,
        max_iter=max_iter,
        model=model,
    )
    d = fit.diagnostics
    euler = fit.model == "euler"
    return {
        "M": fit.M,
        "B": fit.B,
        "K": fit.K,
        "M_std": float(fit.std[0]),
        "B_std": float(fit.std[1]),
        "K_std": float(fit.std[2]),
        "std": {"M": float(fit.std[0]), "B": float(fit.std[1]), "K": float(fit.std[2])},
        "mbk_cov": fit.cov,
        "weights": fit.weights,
        "weights_names": list(msd_model(dt).names) if euler else ["M", "B", "K"],
        "weights_cov": fit.weights_cov,
        "dt": dt,
        "output_noise_var": fit.output_noise_var,
        "state_noise_var": state_var,
        "n_trials": len(trials),
        "n_steps": int(sum(tr.t.shape[0] for tr in trials)),
        "converged": fit.converged,
        "n_iter": fit.n_iter,
        "monotone": fit.monotone,
        "log_posterior": fit.log_posterior,
        "starts": list(fit.starts),
        "start": fit.start,
        "innovations": {
            "n": d.n,
            "ljung_box": d.ljung_box,
            "ljung_box_lags": d.lags,
            "ljung_box_p": d.ljung_box_p,
            "white": d.white,
            "nis": d.nis,
            "nis_interval": list(d.nis_interval),
            "nis_ok": d.nis_ok,
        },
        "relative_std": {n: float(v) for n, v in zip("MBK", fit.relative_std, strict=True)},
        "uncertainty_threshold": POOR_REL_STD,
        "information_condition": fit.relative_cond,
        "physical": fit.physical,
        "undetermined": list(fit.undetermined),
        "problems": [
            {"kind": p.kind, "message": p.message, "parameters": list(p.parameters)}
            for p in fit.problems
        ],
        "model": fit.model,
        "model_description": (
            "mass-spring-damper, thesis Eq. 2.75-2.76 (Euler); learner: mirrorsim.learn.trajectory"
            if euler
            else "mass-spring-damper M x'' + B x' + K x = u sampled exactly, u held from t to "
            "t + dt (zero-order hold); maximum likelihood: mirrorsim.learn.continuous"
        ),
    }


#: Exit code of ``learn object`` when it refuses an estimate (non-physical, M or K not
#: determined, not converged); bad or non-exciting input is exit code 2.
EXIT_REFUSED = 3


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
    allow_nonphysical: Annotated[
        bool,
        typer.Option(
            "--allow-nonphysical",
            help="Write a non-physical estimate (M <= 0, B < 0 or K < 0) anyway, flagged.",
        ),
    ] = False,
    allow_uncertain: Annotated[
        bool,
        typer.Option(
            "--allow-uncertain",
            help="Write an estimate whose M, B or K has a relative std above 20 % (or above "
            "100 %: undetermined) anyway, flagged.",
        ),
    ] = False,
    model: Annotated[
        str,
        typer.Option(
            "--model",
            help="zoh: the physical M, B, K of the continuous object, u held from t to t + dt "
            "(default); euler: the thesis's Eq. 2.75 with the trajectory learner.",
        ),
    ] = "zoh",
) -> None:
    """Learn an object's physical M, B, K from recorded trials and print them.

    Exit codes: 0 the estimate is accepted; 2 bad input, or data that do not excite the
    object (the message says what is missing); 3 the estimate is refused: non-physical
    (unless --allow-nonphysical), M, B or K with a relative std above 20 % by the fit's
    own posterior (unless --allow-uncertain; nothing written), not converged, or (--model
    zoh) innovations that are not white, Ljung-Box p < 0.001: the model does not explain the
    data (the JSON, when written, carries the flags).
    """
    from mirrorsim.io import atomic_write_json
    from mirrorsim.learn.identification import (
        POOR_REL_STD,
        UNCERTAIN_KINDS,
        NotExcited,
        Problem,
        verdict,
    )

    trials = read_trials(data, dt)
    if noise_var is not None and not (noise_var > 0 and np.isfinite(noise_var)):
        raise InputError(f"--noise-var must be positive, found {noise_var}", field="--noise-var")
    if not (state_var > 0 and np.isfinite(state_var)):
        raise InputError(f"--state-var must be positive, found {state_var}", field="--state-var")
    if model not in ("zoh", "euler"):
        raise InputError(f"--model must be zoh or euler, found {model!r}", field="--model")
    try:
        result = learn_object(
            trials,
            dt,
            output_var=None if noise_var is None else np.array([noise_var, noise_var]),
            state_var=state_var,
            model=model,
        )
    except (NotExcited, ValueError) as exc:
        raise InputError(str(exc), path=data) from None
    q = result["output_noise_var"]
    typer.echo(
        f"{result['n_trials']} trial(s), {result['n_steps']} steps; output noise var {q[0]:.3g} (y), "
        f"{q[1]:.3g} (ydot); model {result['model']}"
    )
    flags = {n: "" for n in "MBK"}
    for p in result["problems"]:
        for n in p["parameters"]:
            flags[n] += f"  [{p['kind']}]"
    for name, unit in (("M", "kg"), ("B", "N s/m"), ("K", "N/m")):
        s = result[name + "_std"]
        s = f"{s:.4f}" if not np.isnan(s) else "undefined"  # nan: no posterior std
        typer.echo(f"{name} = {result[name]:.4f} +- {s} {unit}{flags[name]}")
    inn = result["innovations"]
    lo, hi = inn["nis_interval"]
    typer.echo(
        f"learner: {'converged' if result['converged'] else 'NOT converged'} after "
        f"{result['n_iter']} passes (start {result['start']}, {len(result['starts'])} tried); "
        f"innovations: Ljung-Box p = {inn['ljung_box_p']:.3g} "
        f"({'white' if inn['white'] else 'NOT white'}), NIS {inn['nis']:.3f} "
        f"(expected {lo:.3f}-{hi:.3f}{'' if inn['nis_ok'] else ', OUTSIDE'})"
    )

    problems = [
        Problem(p["kind"], p["message"], tuple(p["parameters"])) for p in result["problems"]
    ]
    nonphysical = [p for p in problems if p.kind == "nonphysical"]
    for p in problems:
        typer.echo(f"{p.kind}: {p.message}", err=True)
    if nonphysical and not allow_nonphysical:
        typer.echo(
            "refused (exit 3): the estimate is non-physical; nothing written "
            "(--allow-nonphysical writes it, flagged)",
            err=True,
        )
        raise typer.Exit(EXIT_REFUSED)
    uncertain = [p for p in problems if p.kind in UNCERTAIN_KINDS]
    if uncertain and not allow_uncertain:
        rel = result["relative_std"]
        names = sorted({n for p in uncertain for n in p.parameters}, key="MBK".index)
        typer.echo(
            "refused (exit 3): the data do not determine "
            + ", ".join(f"{n} (relative std {100 * rel[n]:.3g} %)" for n in names)
            + f" to within the accepted {100 * POOR_REL_STD:.3g} %; nothing written "
            "(--allow-uncertain writes it, flagged; longer or more varied trials, "
            "or less noise, determine it better)",
            err=True,
        )
        raise typer.Exit(EXIT_REFUSED)
    code, reasons = verdict(
        problems, allow_nonphysical=allow_nonphysical, allow_uncertain=allow_uncertain
    )
    if out is not None:
        atomic_write_json(out, result)
        typer.echo(f"wrote {out}" + (" (flagged)" if problems else ""))
    if code:
        typer.echo(f"refused (exit 3): {'; '.join(p.kind for p in reasons)}", err=True)
        raise typer.Exit(EXIT_REFUSED)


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
    discretisation: Annotated[
        str,
        typer.Option(
            "--discretisation",
            help="exact: the continuous object sampled exactly, the force held over each step "
            "(default: a physical object); euler: the thesis's Eq. 2.75.",
        ),
    ] = "exact",
) -> None:
    """Write an example TRIALS.csv: the object pushed by random smooth forces.

    By default the continuous object ``M x'' + B x' + K x = u`` sampled exactly (zero-order
    hold: the force of a row held until the next), which is what a recording of a physical
    object is and what ``learn object`` assumes by default; ``--discretisation euler``
    writes the thesis's Eq. 2.75 instead (learn it with ``learn object --model euler``).
    """
    from mirrorsim.io import atomic_write_text
    from mirrorsim.sim.msd import MassSpringDamper, simulate, sum_of_sinusoids

    if trials < 1 or seconds <= 0 or dt <= 0:
        raise InputError("--trials must be >= 1 and --seconds, --dt positive", field="--trials")
    try:
        plant = MassSpringDamper(
            M, B, K, dt=dt, output_noise_var=noise_var, discretisation=discretisation
        )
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
        f"wrote {out}: {trials} trial(s) of {n} steps, M={M}, B={B}, K={K}, noise var "
        f"{noise_var}, {discretisation} discretisation"
    )
    model = "" if discretisation == "exact" else " --model euler"
    typer.echo(f"try: mirrorsim learn object --data {out} --dt {dt}{model}")


def register(app: typer.Typer) -> None:
    """Add the ``learn`` group to the main application."""
    app.add_typer(learn_app, name="learn")
