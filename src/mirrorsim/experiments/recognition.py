"""Recognising the goal of a reach, against an ideal observer (thesis Fig. 3.1, 3.2, Table 3.2).

The thesis recorded 30 clips at 25 fps of a person reaching for one of several objects,
'simple' (two targets) and 'complex' (up to five), about 1.5 s long, and compared the
instant at which its 500-particle filter held the correct model above 0.7 for five frames
with the instant at which most of five human observers named the target. We have no
human observers; we compare with an *ideal observer*, the same filter with 100,000
particles (10,000 in quick mode), on recordings of the human-like demonstrator
(:mod:`mirrorsim.sim.demonstrator`, minimum-jerk reaches, not the observer's own models).

As in the human task ("which object is being reached for?"), the decision is taken on the
posterior of the *target*, the sum of the posteriors of its three approach models; the
approach side is reported as well (:mod:`mirrorsim.understand.evaluation`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.understand.decision import HOLD, THRESHOLD, THRESHOLDS
from mirrorsim.understand.evaluation import Trial, run_filter, target_decision

NAME = "recognition"
TITLE = "Recognising the goal of a reach: response times against an ideal observer"
THESIS = "Fig. 3.1, 3.2, Table 3.2"
CHAPTER = 3

#: Table 3.2: mean and std of the response-time difference (system - humans), ms.
THESIS_TABLE = {"simple": (-70.0, 150.9967), "complex": (40.0, 56.5685)}


def _summary_stats(ours: list[Trial], ideal: list[Trial]) -> dict[str, Any]:
    diffs = np.array([a.rt_target - b.rt_target for a, b in zip(ours, ideal, strict=True)])
    both = np.isfinite(diffs)
    return {
        "n": len(ours),
        "accuracy_ours": float(np.mean([tr.decision == tr.true_target for tr in ours])),
        "accuracy_ideal": float(np.mean([tr.decision == tr.true_target for tr in ideal])),
        "side_accuracy_ours": float(
            np.mean([tr.labels[int(np.argmax(tr.post[-1]))] == tr.true_label for tr in ours])
        ),
        "side_accuracy_ideal": float(
            np.mean([tr.labels[int(np.argmax(tr.post[-1]))] == tr.true_label for tr in ideal])
        ),
        "rt_ours_s": float(np.nanmean([tr.rt_target for tr in ours])),
        "rt_ideal_s": float(np.nanmean([tr.rt_target for tr in ideal])),
        "rt_diff_mean_ms": float(np.mean(diffs[both]) * 1000) if both.any() else float("nan"),
        "rt_diff_std_ms": float(np.std(diffs[both], ddof=1) * 1000)
        if both.sum() > 1
        else float("nan"),
        "rt_diff_abs_mean_ms": float(np.mean(np.abs(diffs[both])) * 1000)
        if both.any()
        else float("nan"),
        "both_decided": int(both.sum()),
        "length_s": float(np.mean([tr.t[-1] for tr in ours])),
    }


def _curve(trials: list[Trial]):
    from mirrorsim.understand.decision import threshold_sensitivity

    return threshold_sensitivity(
        [tr.target_post for tr in trials],
        [tr.t for tr in trials],
        [tr.targets.index(tr.true_target) for tr in trials],
        THRESHOLDS,
        hold=HOLD,
    )


def main(
    seed: int = 0, out: Path = Path("out"), quick: bool = False, particles: int = 500
) -> ExperimentResult:
    """Fig. 3.1-3.2 and Table 3.2; ``particles`` is our filter's size (a sweep's setting)."""
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track
    from mirrorsim.sim.demonstrator import make_recording
    from mirrorsim.understand.repertoire import build_repertoire

    out = Path(out)
    n_rec = 5 if quick else 15
    n_ideal = 10_000 if quick else 100_000
    n_ours = int(particles)
    rng = np.random.default_rng(seed)
    trials: dict[str, tuple[list[Trial], list[Trial]]] = {"simple": ([], []), "complex": ([], [])}
    jobs = [(kind, k) for kind in trials for k in range(n_rec)]
    for kind, _k in track(jobs, "recognition: recordings"):
        rec = make_recording(kind, rng)
        rep = build_repertoire(rec.scene.to_dict())
        seeds = rng.integers(2**32, size=2)
        ours = run_filter(rep, rec, n_ours, np.random.default_rng(seeds[0]))
        ideal = run_filter(rep, rec, n_ideal, np.random.default_rng(seeds[1]))
        trials[kind][0].append(target_decision(ours, rep, rec.label, kind))
        trials[kind][1].append(target_decision(ideal, rep, rec.label, kind))

    stats = {kind: _summary_stats(*trials[kind]) for kind in trials}
    curves = {
        kind: {"ours": _curve(trials[kind][0]), "ideal": _curve(trials[kind][1])} for kind in trials
    }

    # Fig. 3.1: posterior of the true target over time, one complex recording.
    plots = []
    ex_ours, ex_ideal = trials["complex"][0][0], trials["complex"][1][0]
    fig, ax = new_figure(width=7, height=4)
    j = ex_ours.targets.index(ex_ours.true_target)
    ax.plot(
        ex_ours.t,
        ex_ours.target_post[:, j],
        "r-",
        lw=2,
        label=f"{n_ours} particles: p({ex_ours.true_target})",
    )
    ax.plot(
        ex_ideal.t,
        ex_ideal.target_post[:, j],
        "k--",
        lw=1.5,
        label=f"ideal observer ({n_ideal:,} particles)",
    )
    for jj, tid in enumerate(ex_ours.targets):
        if jj != j:
            ax.plot(ex_ours.t, ex_ours.target_post[:, jj], lw=0.8, alpha=0.6, label=f"p({tid})")
    ax.axhline(THRESHOLD, color="0.5", ls=":", lw=1)
    for tr, style in ((ex_ours, "r"), (ex_ideal, "k")):
        if np.isfinite(tr.rt_target):
            ax.axvline(tr.rt_target, color=style, lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("posterior of the target")
    ax.set_title(f"complex recording, {len(ex_ours.targets)} targets, true {ex_ours.true_label}")
    ax.legend(fontsize=7, loc="center right")
    plots.append(save_figure(fig, out / "recognition_posterior.png"))

    # Fig. 3.2: threshold sensitivity, simple and complex.
    fig, axes = new_figure(1, 2, width=5, height=4)
    for ax, kind in zip(axes, ("simple", "complex"), strict=True):
        for who, style in (("ours", "r-o"), ("ideal", "k--s")):
            c = curves[kind][who]
            ax.plot(c.thresholds, c.accuracy, style, ms=4, label=f"correct ({who})")
            ax.plot(
                c.thresholds,
                c.wrong,
                style.replace("o", "x").replace("s", "x"),
                ms=4,
                alpha=0.5,
                label=f"wrong ({who})",
            )
        ax2 = ax.twinx()
        ax2.plot(
            curves[kind]["ours"].thresholds,
            curves[kind]["ours"].mean_response_time,
            "b:",
            label=f"response time ({n_ours})",
        )
        ax2.set_ylabel("mean response time [s]", color="b")
        ax.set_xlabel("decision threshold")
        ax.set_ylabel("fraction of recordings")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{kind} condition")
        ax.legend(fontsize=7, loc="center left")
    plots.append(save_figure(fig, out / "recognition_threshold.png", dpi=100))

    comparisons = []
    for kind in ("simple", "complex"):
        s = stats[kind]
        th_mean, th_std = THESIS_TABLE[kind]
        comparisons.append(
            Comparison(
                f"{kind}: response-time difference, our filter - ideal observer (mean)",
                round(s["rt_diff_mean_ms"], 1),
                f"{th_mean:g} (system - humans)",
                "ms",
                "|mean| <= 40 (one frame)",
                bool(abs(s["rt_diff_mean_ms"]) <= 40.0),
                f"{n_ours} particles; std {s['rt_diff_std_ms']:.1f} ms (thesis {th_std:.1f}); "
                f"mean |difference| "
                f"{s['rt_diff_abs_mean_ms']:.1f} ms; {s['both_decided']}/{s['n']} recordings decided by both",
            )
        )
        comparisons.append(
            Comparison(
                f"{kind}: target recognised (decision at 0.7 held 5 frames), our filter",
                round(s["accuracy_ours"], 3),
                None,
                "fraction",
                "",
                None,
                f"{n_ours} particles; ideal observer {s['accuracy_ideal']:.3f}; final approach side "
                f"correct "
                f"{s['side_accuracy_ours']:.2f} (ideal {s['side_accuracy_ideal']:.2f}); "
                f"mean response time {s['rt_ours_s']:.2f} s of {s['length_s']:.2f} s recordings",
            )
        )
    summary = (
        f"{n_rec} simple and {n_rec} complex recordings of the human-like demonstrator (minimum-jerk "
        f"reaches with via points, trial-to-trial variability, 4 mm sensor noise) were recognised by "
        f"the filter with {n_ours} particles and by an ideal observer with {n_ideal:,}. Decisions "
        f"are taken on the target posterior (threshold {THRESHOLD}, held {HOLD} frames). "
        f"Response-time difference ({n_ours} - ideal): simple {stats['simple']['rt_diff_mean_ms']:.0f} ± "
        f"{stats['simple']['rt_diff_std_ms']:.0f} ms, complex {stats['complex']['rt_diff_mean_ms']:.0f} ± "
        f"{stats['complex']['rt_diff_std_ms']:.0f} ms (thesis, system - humans: -70 ± 151 and 40 ± 57 ms)."
    )
    figures = {
        "stats": stats,
        "threshold_curves": {
            kind: {who: c._asdict() for who, c in curves[kind].items()} for kind in curves
        },
        "example": {
            "t": ex_ours.t,
            "targets": ex_ours.targets,
            "true": ex_ours.true_label,
            "posterior_ours": ex_ours.target_post,
            "posterior_ideal": ex_ideal.target_post,
        },
        "response_times": {
            kind: {
                "ours": [tr.rt_target for tr in trials[kind][0]],
                "ideal": [tr.rt_target for tr in trials[kind][1]],
                "true": [tr.true_label for tr in trials[kind][0]],
            }
            for kind in trials
        },
        "n_particles": n_ours,
        "n_ideal": n_ideal,
    }
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
