"""``mirrorsim repertoire``: learn a repertoire from labelled demonstrations, or simulate some.

    mirrorsim repertoire demos --out DEMOS.csv [--scene SCENE.json] [--trials 5] [--seed 0]
    mirrorsim repertoire learn --demos DEMOS.csv --out REPERTOIRE.json [--prior uniform]
    mirrorsim recognize --repertoire REPERTOIRE.json --observations OBS.csv

Heavy imports stay inside the commands so ``mirrorsim --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from mirrorsim.io import InputError, atomic_write_json, atomic_write_text

__all__ = ["register", "repertoire_app"]

repertoire_app = typer.Typer(
    help="Learn goal-directed models from labelled demonstrations (thesis 1.2, 3.3).",
    no_args_is_help=True,
)


@repertoire_app.command("learn")
def learn_command(
    demos: Annotated[Path, typer.Option(help="Labelled demonstrations: trial,label,t,x,y[,z].")],
    out: Annotated[Path, typer.Option(help="REPERTOIRE.json to write.")],
    prior: Annotated[
        str, typer.Option(help="Prior over the models: uniform or counts.")
    ] = "uniform",
    refine: Annotated[
        bool,
        typer.Option(
            help="Fit the full potential field (saturation, obstacle) after least squares."
        ),
    ] = True,
    kinds: Annotated[
        str,
        typer.Option(
            help="Model kinds to choose from per label by held-out likelihood: "
            "'primitive,in-place' (phase-indexed, version 2) or 'attractor' (version 1)."
        ),
    ] = "primitive,in-place",
    seed: Annotated[int, typer.Option(help="Seed of k-means and the held-out halves.")] = 0,
    calibrate: Annotated[
        bool,
        typer.Option(
            help="Version 2: the label posterior's temperature by 3-fold cross-validation "
            "over the demonstrations (off: 1, plain Bayes)."
        ),
    ] = True,
) -> None:
    """Fit each label's internal model; write REPERTOIRE.json atomically."""
    from mirrorsim.understand.learned import (
        LearnConfig,
        learn_repertoire,
        read_demos,
        save_repertoire,
    )

    if prior not in ("uniform", "counts"):
        raise InputError(f"expected 'uniform' or 'counts', found {prior!r}", field="--prior")
    from mirrorsim.understand.learned import MODEL_KINDS

    kind_list = tuple(k.strip() for k in kinds.split(",") if k.strip())
    if (
        not kind_list
        or any(k not in MODEL_KINDS for k in kind_list)
        or ("attractor" in kind_list and len(kind_list) > 1)
    ):
        raise InputError(
            f"expected 'attractor' or a comma list of 'primitive', 'in-place', found {kinds!r}",
            field="--kinds",
        )
    data = read_demos(demos)
    rep = learn_repertoire(
        data,
        LearnConfig(refine=refine, prior=prior, kinds=kind_list, seed=seed, calibrate=calibrate),
    )
    save_repertoire(out, rep)
    if rep.version == 2:
        for m in rep.models:
            typer.echo(
                f"{m.label:32s} {m.kind:9s} {len(m.weights)} component(s)  held-out "
                f"log-lik {m.heldout_loglik:6.2f}/frame  deviation g {m.dev_gain:.2f}/s "
                f"q {m.dev_q * 1000:.1f} mm/sqrt(s)  [{m.n_trials} recordings]"
            )
        typer.echo(
            f"sigma_o {rep.sigma_o * 1000:.1f} mm, dt {rep.dt * 1000:.0f} ms, posterior "
            f"temperature {rep.temperature:.3g}"
            + ("" if rep.temperature_early is None else f" (early {rep.temperature_early:.3g})")
            + f"; wrote {out}"
        )
        return
    for m in rep.models:
        goal = ", ".join(f"{v:+.3f}" for v in m.goal)
        extra = "" if m.obstacle is None else "  obstacle"
        typer.echo(
            f"{m.label:32s} goal ({goal})  gain {m.gain:5.2f}/s  sigma_i {m.sigma_i:.3f} m/s  "
            f"R2 {m.r2:5.2f}  [{m.n_trials} segments]{extra}"
        )
    typer.echo(f"sigma_o {rep.sigma_o * 1000:.1f} mm, dt {rep.dt * 1000:.0f} ms; wrote {out}")


@repertoire_app.command("demos")
def demos_command(
    out: Annotated[Path, typer.Option(help="DEMOS.csv to write.")],
    scene: Annotated[
        Path | None, typer.Option(help="SCENE.json; default: the two cups of thesis Fig. 3.3.")
    ] = None,
    trials: Annotated[int, typer.Option(help="Demonstrations per approach action.")] = 5,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    retreat: Annotated[bool, typer.Option(help="Each trial: reach, stop, then down.")] = True,
    scene_out: Annotated[
        Path | None, typer.Option(help="Also write the scene as SCENE.json.")
    ] = None,
) -> None:
    """Simulate labelled demonstrations by the human-like demonstrator (minimum-jerk reaches)."""
    from mirrorsim.sim.demonstrator import demonstrations, write_demos
    from mirrorsim.sim.tabletop import thesis_scene
    from mirrorsim.understand.io import read_scene, tabletop_scene

    if trials < 1:
        raise InputError(f"expected at least 1 trial, found {trials}", field="--trials")
    sc = thesis_scene() if scene is None else tabletop_scene(read_scene(scene))
    if not sc.targets:
        raise InputError("expected at least one target to demonstrate", path=scene, field="targets")
    recs = demonstrations(sc, trials, np.random.default_rng(seed), with_retreat=retreat)
    write_demos(out, recs)
    if scene_out is not None:
        atomic_write_json(scene_out, sc.to_dict())
    typer.echo(f"wrote {len(recs)} trials ({sum(len(r.t) for r in recs)} frames) to {out}")


@repertoire_app.command("simulate")
def simulate_command(
    out: Annotated[Path, typer.Option(help="OBS.csv to write (t,x,y).")],
    scene_out: Annotated[Path, typer.Option(help="SCENE.json of the recording's table top.")],
    kind: Annotated[
        str, typer.Option(help="simple, complex, switching, sequence or context.")
    ] = "simple",
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    labels_out: Annotated[
        Path | None, typer.Option(help="Also write the true label of each frame (t,label).")
    ] = None,
) -> None:
    """Simulate one recording of the human-like demonstrator, to try `mirrorsim recognize` on."""
    from mirrorsim.sim.demonstrator import SCENARIOS, make_recording, write_observations

    if kind not in SCENARIOS:
        raise InputError(f"expected one of {', '.join(SCENARIOS)}, found {kind!r}", field="--kind")
    rec = make_recording(kind, np.random.default_rng(seed))
    write_observations(out, rec)
    atomic_write_json(scene_out, rec.scene.to_dict())
    if labels_out is not None:
        atomic_write_text(
            labels_out,
            "t,label\n"
            + "".join(f"{t:.4f},{lab}\n" for t, lab in zip(rec.t, rec.labels, strict=True)),
        )
    segs = ", ".join(f"{lab} {t0:.2f}-{t1:.2f} s" for lab, t0, t1 in rec.segments())
    typer.echo(f"wrote {len(rec.t)} frames to {out} and the scene to {scene_out}; truth: {segs}")


def register(app: typer.Typer) -> None:
    """Add the ``repertoire`` group to the main app."""
    app.add_typer(repertoire_app, name="repertoire")
