"""Switching actions: following a change of goal (thesis Fig. 3.7, 3.8, 3.5).

The demonstrator reaches for one cup and, about a third of the way, changes to another
(the double-step minimum-jerk model of :func:`mirrorsim.sim.demonstrator.switching`,
about 2 s recordings, as the thesis's 20 switching clips). Once the particles follow one
model, resampling leaves none for the new goal (particle impoverishment). Four ways to
keep the filter open are compared, cost and accuracy side by side, with 500 particles:

* ``kl``: inject a preset fraction of particles from ``p(i | c)`` and the state belief when
  the KL divergence of Eq. 3.11-3.13 (normalisation fixed, see ERRATA) exceeds a threshold
  (the thesis's method);
* ``fixed``: inject a fixed fraction every frame;
* ``transition``: an explicit transition model ``p(i_t | i_{t-1})`` (a sticky random walk);
* ``none``: plain resampling;

and an ideal observer: 100,000 particles (10,000 in quick mode) with the transition model,
the generative model of a switching demonstrator. The *time to
follow a switch* is the time from the demonstrator's change of goal until the new target's
posterior has stayed above 0.7 for 5 frames (the decision rule of 3.4.1); goal: 0.4 s.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.understand.decision import HOLD, THRESHOLD, THRESHOLDS
from mirrorsim.understand.evaluation import EVIDENCE_M, KL_THRESHOLD, follow_time

NAME = "switching"
TITLE = "Following a change of goal: KL-triggered injection, fixed injection, transition model"
THESIS = "Fig. 3.7, 3.8"
CHAPTER = 3

METHODS = ("kl", "fixed", "transition", "none")
GOAL_FOLLOW_S = 0.4
#: The thesis's mean response-time difference in the switching condition (system - humans).
THESIS_DIFF_MS = (33.3, 99.33)


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track
    from mirrorsim.sim.demonstrator import make_recording
    from mirrorsim.understand.filter import FilterConfig, recognize
    from mirrorsim.understand.repertoire import build_repertoire, target_marginal

    out = Path(out)
    rng = np.random.default_rng(seed)
    n_rec = 4 if quick else 20
    n_ideal = 10_000 if quick else 100_000
    recs = [make_recording("switching", rng) for _ in range(n_rec)]
    observers = {
        m: FilterConfig(n_particles=500, switching=m, kl_threshold=KL_THRESHOLD) for m in METHODS
    }
    observers["ideal"] = FilterConfig(n_particles=n_ideal, switching="transition")
    warm = recs[0]
    for cfg in observers.values():  # load the compiled kernels before timing
        recognize(
            build_repertoire(warm.scene.to_dict()),
            warm.z[:3],
            warm.t[:3],
            cfg,
            rng=np.random.default_rng(0),
        )
    results: dict[str, dict[str, list]] = {
        m: {"follow": [], "final_ok": [], "ms_per_frame": [], "injected": [], "marg": []}
        for m in observers
    }
    # When the kinematics first reveal the switch: the hand is 2 sensor-noise SDs (8 mm)
    # away from where it would have been without it.
    evidence = []
    for rec in recs:
        sw = next(f for f in range(len(rec.labels)) if rec.labels[f] != rec.labels[0])
        dev = np.linalg.norm(rec.x - rec.x_unswitched, axis=1)
        f = next((k for k in range(sw, len(dev)) if dev[k] > EVIDENCE_M), len(dev) - 1)
        evidence.append(float(rec.t[f] - rec.t[sw]))
    evidence = np.array(evidence)
    example = None
    for k, rec in enumerate(track(recs, "switching: recordings")):
        rep = build_repertoire(rec.scene.to_dict())
        sw = next(f for f in range(len(rec.labels)) if rec.labels[f] != rec.labels[0])
        new_target = rec.labels[-1].split("/")[0]
        for name, cfg in observers.items():
            t0 = time.process_time()
            res = recognize(rep, rec.z, rec.t, cfg, rng=np.random.default_rng([seed, k]))
            cpu = time.process_time() - t0
            ids, marg = target_marginal(res.posterior, rep)
            j = ids.index(new_target)
            r = results[name]
            r["follow"].append(follow_time(marg, rec.t, j, sw, THRESHOLD, HOLD))
            r["final_ok"].append(int(np.argmax(marg[-1])) == j)
            r["ms_per_frame"].append(1000 * cpu / len(rec.t))
            r["injected"].append(float(np.mean(res.injected)))
            r["marg"].append((marg, j, sw, ids))
            if k == 0 and name == "kl":
                example = (rec, res, rep, ids, marg, sw)

    stats = {}
    for name, r in results.items():
        f = np.array(r["follow"])
        stats[name] = {
            "followed_fraction": float(np.mean(np.isfinite(f))),
            "follow_mean_s": float(np.nanmean(f)) if np.isfinite(f).any() else None,
            "follow_after_evidence_mean_s": float(np.nanmean(f - evidence))
            if np.isfinite(f).any()
            else None,
            "follow_median_s": float(np.nanmedian(f)) if np.isfinite(f).any() else None,
            "final_correct": float(np.mean(r["final_ok"])),
            "ms_per_frame": float(np.mean(r["ms_per_frame"])),
            "injected_per_frame": float(np.mean(r["injected"])),
        }
    # Fig. 3.8: fraction of switches followed (and time) against the threshold.
    curves = {}
    for name, r in results.items():
        frac, mean_t = [], []
        for th in THRESHOLDS:
            ft = np.array(
                [
                    follow_time(m, recs[i].t, j, sw, float(th), HOLD)
                    for i, (m, j, sw, _ids) in enumerate(r["marg"])
                ]
            )
            frac.append(float(np.mean(np.isfinite(ft))))
            mean_t.append(float(np.nanmean(ft)) if np.isfinite(ft).any() else float("nan"))
        curves[name] = {"thresholds": THRESHOLDS, "followed": frac, "mean_follow_s": mean_t}

    plots = []
    rec, res, rep, ids, marg, sw = example
    fig, ax = new_figure(width=7, height=4)
    for jj, tid in enumerate(ids):
        ax.plot(
            rec.t,
            marg[:, jj],
            lw=2 if tid == rec.labels[-1].split("/")[0] else 1,
            label=f"p({tid})",
        )
    ax.axvline(rec.t[sw], color="k", ls="--", lw=1, label="demonstrator switches")
    ax.axhline(THRESHOLD, color="0.5", ls=":", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("posterior of the target (KL injection, 500 particles)")
    ax.set_title(f"{rec.labels[0]} -> {rec.labels[-1]}")
    ax.legend(fontsize=7)
    plots.append(save_figure(fig, out / "switching_posterior.png"))

    fig, axes = new_figure(1, 2, width=5, height=4)
    for name, c in curves.items():
        axes[0].plot(c["thresholds"], c["followed"], "-o", ms=3, label=name)
        axes[1].plot(c["thresholds"], c["mean_follow_s"], "-o", ms=3, label=name)
    axes[0].set_xlabel("decision threshold")
    axes[0].set_ylabel("fraction of switches followed")
    axes[1].set_xlabel("decision threshold")
    axes[1].set_ylabel("mean time to follow [s]")
    axes[1].axhline(GOAL_FOLLOW_S, color="r", ls=":", lw=1, label="goal 0.4 s")
    for ax in axes:
        ax.legend(fontsize=7)
    plots.append(save_figure(fig, out / "switching_threshold.png", dpi=100))

    fig, ax = new_figure(width=6, height=4)
    names = list(stats)
    xs = [stats[n]["ms_per_frame"] for n in names]
    ys = [stats[n]["followed_fraction"] for n in names]
    ax.scatter(xs, ys)
    for n, x_, y_ in zip(names, xs, ys, strict=True):
        ax.annotate(n, (x_, y_), xytext=(4, 4), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_xlabel("CPU ms per frame")
    ax.set_ylabel("fraction of switches followed (0.7, 5 frames)")
    ax.set_title("cost and accuracy")
    plots.append(save_figure(fig, out / "switching_cost.png"))

    kl = stats["kl"]
    comparisons = [
        Comparison(
            "KL injection: mean time to follow a switch of goal (500 particles)",
            None if kl["follow_mean_s"] is None else round(kl["follow_mean_s"], 3),
            None,
            "s",
            f"<= {GOAL_FOLLOW_S}",
            None if kl["follow_mean_s"] is None else bool(kl["follow_mean_s"] <= GOAL_FOLLOW_S),
            f"median {kl['follow_median_s']}; followed in {kl['followed_fraction']:.2f} of {n_rec} recordings; "
            f"ideal observer: mean {stats['ideal']['follow_mean_s']}; the kinematics reveal the switch "
            f"{evidence.mean():.2f} s after it (8 mm off the unswitched path) and the 5-frame hold adds 0.16 s",
        ),
        Comparison(
            "KL injection: time to follow, counted from when the kinematics reveal the switch",
            None
            if kl["follow_after_evidence_mean_s"] is None
            else round(kl["follow_after_evidence_mean_s"], 3),
            None,
            "s",
            "",
            None,
            f"ideal observer {stats['ideal']['follow_after_evidence_mean_s']}",
        ),
    ]
    for name in METHODS:
        s = stats[name]
        comparisons.append(
            Comparison(
                f"{name}: switches followed / CPU per frame / injected per frame",
                f"{s['followed_fraction']:.2f} / {s['ms_per_frame']:.2f} ms / {s['injected_per_frame']:.1f}",
                None,
                "",
                "",
                None,
                f"mean follow time {s['follow_mean_s']} s; final target correct {s['final_correct']:.2f}",
            )
        )
    d = [a - b for a, b in zip(results["kl"]["follow"], results["ideal"]["follow"], strict=True)]
    d = np.array([v for v in d if np.isfinite(v)])
    comparisons.append(
        Comparison(
            "KL injection, 500 particles - ideal observer: follow-time difference (mean)",
            round(float(np.mean(d)) * 1000, 1) if d.size else None,
            f"{THESIS_DIFF_MS[0]} (system - humans)",
            "ms",
            "",
            None,
            f"std {float(np.std(d, ddof=1)) * 1000:.1f} ms (thesis {THESIS_DIFF_MS[1]})"
            if d.size > 1
            else "",
        )
    )
    summary = (
        f"{n_rec} switching recordings (about 2 s, change of target at 30-45 % of the first reach). "
        + "; ".join(
            f"{n}: followed {stats[n]['followed_fraction']:.0%}, mean {stats[n]['follow_mean_s'] or float('nan'):.2f} s, "
            f"{stats[n]['ms_per_frame']:.2f} ms/frame"
            for n in stats
        )
        + "."
    )
    figures = {
        "stats": stats,
        "threshold_curves": curves,
        "follow_times": {n: r["follow"] for n, r in results.items()},
        "evidence_s": evidence,
        "example": {"t": rec.t, "targets": ids, "posterior": marg, "switch_t": float(rec.t[sw])},
    }
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
