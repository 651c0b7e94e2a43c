"""Hundreds or thousands of internal models with bounded resources (thesis 3.2.3, 3.6.1).

The thesis claims that the particle filter lets a repertoire of hundreds or thousands of
coupled models run with limited resources, the prior deciding which models get particles.
Here a cluttered table of up to 333 objects (three approaches each, plus stop and down:
up to 1,001 models; :func:`mirrorsim.sim.tabletop.large_scene`) is recognised, measuring

* the CPU time per frame on **one core** (numba limited to one thread) against the number
  of models (11 to 1,001) and of particles (100 to 100,000); goal: 1,000 models x 100
  particles each (100,000 particles) within 40 ms, i.e. 25 fps in real time;
* the recognition accuracy (target decided at 0.7 held 5 frames) against the number of
  models, with a uniform prior and with a *context* prior that puts 90 % of the mass on 20
  objects (one of them the true target), as a scene would when only some objects afford
  the action.

The cost per particle does not depend on the number of models: each particle carries one
model index (Eq. 3.8-3.10), so the prior, not the repertoire's size, decides the work.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "scale"
TITLE = "Time per frame and accuracy against the number of internal models and particles"
THESIS = "3.2.3, 3.6.1"
CHAPTER = 3

GOAL_MS = 40.0


def _context_scene(scene, true_target: str, rng: np.random.Generator, n_likely: int = 20) -> dict:
    """SCENE.json of ``scene`` with 90 % prior mass on ``n_likely`` targets (the true one among them)."""
    ids = [t.id for t in scene.targets]
    others = [i for i in ids if i != true_target]
    likely = [true_target, *rng.choice(others, size=min(n_likely - 1, len(others)), replace=False)]
    d = scene.to_dict()
    d["prior"] = {"targets": {i: 0.9 / len(likely) for i in likely}}
    return d


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    import numba

    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track
    from mirrorsim.sim.demonstrator import reach
    from mirrorsim.sim.tabletop import APPROACHES, large_scene
    from mirrorsim.understand.evaluation import run_filter, target_decision, time_per_frame
    from mirrorsim.understand.repertoire import build_repertoire

    out = Path(out)
    rng = np.random.default_rng(seed)
    n_targets = [3, 33, 333] if quick else [3, 10, 33, 100, 333]
    particles = [100, 1_000, 10_000, 100_000]
    n_frames = 5 if quick else 25
    n_acc = 3 if quick else 10
    acc_particles = [500] if quick else [500, 5_000, 100_000]

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        timing = {}
        scenes = {}
        for nt in track(n_targets, "scale: timing"):
            scene = large_scene(rng, nt)
            scenes[nt] = scene
            rep = build_repertoire(scene.to_dict())
            rec = reach(scene, f"{scene.targets[0].id}/approach-straight", rng)
            time_per_frame(rep, rec, 100, 2, rng)  # load the compiled kernels
            timing[rep.n_models] = {
                n: time_per_frame(rep, rec, n, n_frames, rng) for n in particles
            }
    finally:
        numba.set_num_threads(threads)

    accuracy = {}
    for nt in track(n_targets, "scale: accuracy"):
        scene = scenes[nt]
        rep_u = build_repertoire(scene.to_dict())
        M = rep_u.n_models
        accuracy[M] = {}
        hits = {(n, p): [] for n in acc_particles for p in ("uniform", "context")}
        for _ in range(n_acc):
            tgt = scene.targets[int(rng.integers(nt))]
            label = f"{tgt.id}/{APPROACHES[int(rng.integers(3))]}"
            rec = reach(scene, label, rng)
            rep_c = build_repertoire(_context_scene(scene, tgt.id, rng)) if nt > 20 else rep_u
            for n in acc_particles:
                for pname, rep in (("uniform", rep_u), ("context", rep_c)):
                    res = run_filter(rep, rec, n, np.random.default_rng(rng.integers(2**32)))
                    tr = target_decision(res, rep, label)
                    hits[(n, pname)].append(tr.decision == tr.true_target)
        for (n, pname), h in hits.items():
            accuracy[M][f"{pname} {n}"] = float(np.mean(h))

    models = sorted(timing)
    fig, axes = new_figure(1, 2, width=5.2, height=4)
    for n in particles:
        axes[0].plot(models, [timing[m][n] for m in models], "-o", ms=4, label=f"{n:,} particles")
    axes[0].axhline(GOAL_MS, color="r", ls=":", label="40 ms (25 fps)")
    axes[0].set_xscale("log")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("internal models")
    axes[0].set_ylabel("CPU ms per frame, one core")
    axes[0].legend(fontsize=7)
    for key in accuracy[models[0]]:
        axes[1].plot(models, [accuracy[m][key] for m in models], "-o", ms=4, label=key)
    axes[1].set_xscale("log")
    axes[1].set_xlabel("internal models")
    axes[1].set_ylabel("target recognised (0.7, 5 frames)")
    axes[1].set_ylim(-0.02, 1.02)
    axes[1].legend(fontsize=7)
    plots = [save_figure(fig, out / "scale.png", dpi=100)]

    big = models[-1]
    ms_big = timing[big][100_000]
    per_update_ns = 1e6 * ms_big / 100_000
    comparisons = [
        Comparison(
            f"{big} models x 100 particles each (100,000 particles): CPU time per frame, one core",
            round(ms_big, 2),
            "thousands of models with bounded resources",
            "ms",
            f"<= {GOAL_MS:g}",
            bool(ms_big <= GOAL_MS),
            f"{per_update_ns:.0f} ns per particle update; 11 models at 100,000 particles: "
            f"{timing[models[0]][100_000]:.2f} ms",
        ),
    ]
    for key in accuracy[big]:
        comparisons.append(
            Comparison(
                f"{big} models: target recognised, {key} particles",
                round(accuracy[big][key], 3),
                None,
                "fraction",
                "",
                None,
                f"{n_acc} reaches; with {models[0]} models: {accuracy[models[0]][key]:.2f}",
            )
        )
    summary = (
        f"One core: {big} models x 100,000 particles take {ms_big:.1f} ms per frame (goal 40 ms); time per "
        "frame grows with the particles, not with the models. Accuracy (target, 500 particles) with "
        + ", ".join(f"{m} models {accuracy[m]['uniform 500']:.2f}" for m in models)
        + f" (uniform prior); with a context prior on 20 objects, {accuracy[big]['context 500']:.2f} at {big}."
    )
    figures = {
        "ms_per_frame": {str(m): {str(n): v for n, v in timing[m].items()} for m in models},
        "accuracy": {str(m): accuracy[m] for m in models},
        "frames_timed": n_frames,
        "reaches_per_point": n_acc,
    }
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
