"""Context priors in action understanding (thesis Fig. 3.4-3.6, 3.4.2).

Two coffee cups (cup-A on the left, cup-B on the right, Fig. 3.3) and a demonstrator who
approaches cup-A from the right in a 250-step simulated demonstration (25 fps: a 2-s
reach, then the hand rests on the cup). The
observer's prior ``p(i | c)`` changes between four settings:

* **affordance** (Simulation 1, Fig. 3.4): both handles point right, so approach-from-right
  is likelier for either cup (the handle affordance of the repertoire's context prior);
* **no prior** (Simulation 2, Fig. 3.5): the observer cannot see the cups; uniform prior;
* **goal preference** (Simulation 3, Fig. 3.6): cup-A holds decaffeinated coffee and it is
  evening, so cup-A is likelier (prior 0.8 on its models), whichever approach;
* **wrong prior**: the observer believes cup-B is wanted (0.9) while the demonstrator reaches
  for cup-A; the observations must overcome it (the thesis reports this was achieved).

For each, the posterior ``p(i_t | z_1:t)`` over the 250 steps and the particles at steps 0
and 15 (state and model, as in the thesis's panels b and c), plus statistics over several
demonstrations: the posterior of the true model at step 0 and 15, the step at which the
cup-B models drop out (target posterior below 0.05; thesis: about 20 steps with no prior),
the step at which the true model is recognised (0.7 held for 5 steps; thesis: ambiguity
until about step 30) and, for the wrong prior, whether the target is right at the end
(once the hand rests on the cup its three approach models explain it equally well, so the
approach side is judged by the recognition during the reach, not by the last frame).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "context"
TITLE = "Affordances, no prior and goal preferences as context priors"
THESIS = "Fig. 3.4-3.6"
CHAPTER = 3

TRUE_LABEL = "cup-A/approach-from-right"
SNAPSHOTS = (0, 15)


def settings() -> dict[str, dict[str, Any]]:
    """The SCENE.json dictionaries of the four prior settings and their affordance weight."""
    from mirrorsim.sim.tabletop import APPROACHES, thesis_scene

    # As in 3.4.2, the repertoire holds the three approaches of each cup (six models).
    right = {**thesis_scene(("right", "right")).to_dict(), "actions": list(APPROACHES)}
    unseen = {**thesis_scene(("none", "none")).to_dict(), "actions": list(APPROACHES)}
    return {
        "affordance": {"scene": right, "affordance": 8.0},
        "no prior": {"scene": unseen, "affordance": 1.0},
        "goal preference": {
            "scene": {**unseen, "prior": {"targets": {"cup-A": 0.8}}},
            "affordance": 1.0,
        },
        "wrong prior": {
            "scene": {**unseen, "prior": {"targets": {"cup-B": 0.9}}},
            "affordance": 1.0,
        },
    }


def _first_below(x: np.ndarray, level: float, hold: int = 5) -> int | None:
    """First step from which ``x`` stays below ``level`` for ``hold`` steps."""
    below = x < level
    for k in range(len(x) - hold + 1):
        if below[k : k + hold].all():
            return k
    return None


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track
    from mirrorsim.sim.demonstrator import context_demo
    from mirrorsim.sim.tabletop import thesis_scene
    from mirrorsim.understand.decision import HOLD, THRESHOLD, response_time
    from mirrorsim.understand.filter import FilterConfig, recognize
    from mirrorsim.understand.repertoire import build_repertoire, target_marginal

    out = Path(out)
    rng = np.random.default_rng(seed)
    n_demo = 3 if quick else 12
    world = thesis_scene(("right", "right"))
    demos = [context_demo(world, TRUE_LABEL, rng) for _ in range(n_demo)]
    cfg = FilterConfig(n_particles=500)
    stats: dict[str, dict[str, Any]] = {}
    examples: dict[str, Any] = {}
    for name, s in track(list(settings().items()), "context: prior settings"):
        rep = build_repertoire(s["scene"], affordance=s["affordance"])
        true = rep.index(TRUE_LABEL)
        p0, p15, drop_b, rts, final_ok = [], [], [], [], []
        for k, rec in enumerate(demos):
            res = recognize(
                rep, rec.z, rec.t, cfg, rng=np.random.default_rng([seed, k]), snapshots=SNAPSHOTS
            )
            ids, marg = target_marginal(res.posterior, rep)
            p0.append(res.posterior[0, true])
            p15.append(res.posterior[15, true])
            db = _first_below(marg[:, ids.index("cup-B")] / marg.sum(axis=1), 0.05)
            drop_b.append(np.nan if db is None else db)
            rts.append(response_time(res.posterior, np.arange(len(rec.t)), true, THRESHOLD, HOLD))
            final_ok.append(marg[-1, ids.index("cup-A")] > 0.5)
            if k == 0:
                examples[name] = (rep, res, rec)
        stats[name] = {
            "prior_true": float(rep.prior[true]),
            "p_true_step0": float(np.mean(p0)),
            "p_true_step15": float(np.mean(p15)),
            "cup_b_out_step": float(np.nanmean(drop_b)) if np.isfinite(drop_b).any() else None,
            "recognised_step": float(np.nanmean(rts)) if np.isfinite(rts).any() else None,
            "recognised_fraction": float(np.mean(np.isfinite(rts))),
            "final_correct": float(np.mean(final_ok)),
        }

    plots = []
    colors = None
    for name, (rep, res, rec) in examples.items():
        fig, axes = new_figure(1, 3, width=4.2, height=3.8)
        if colors is None:
            cmap = __import__("matplotlib").colormaps["tab10"]
            colors = [cmap(m % 10) for m in range(rep.n_models)]
        steps = np.arange(len(rec.t))
        for m, lab in enumerate(rep.labels):
            axes[0].plot(
                steps,
                res.posterior[:, m],
                color=colors[m],
                lw=2.2 if lab == TRUE_LABEL else 1.0,
                label=lab,
            )
        axes[0].set_xlabel("time step (25 fps)")
        axes[0].set_xlim(0, 100)
        axes[0].set_ylabel("p(i_t | z_1:t)")
        axes[0].set_title(f"{name}")
        axes[0].set_ylim(-0.02, 1.02)
        axes[0].legend(fontsize=6, loc="center right")
        for ax, step in zip(axes[1:], SNAPSHOTS, strict=True):
            st = res.snapshots[step]
            for m in range(rep.n_models):
                sel = st.model == m
                if sel.any():
                    ax.scatter(st.x[sel, 0], st.x[sel, 1], s=4, color=colors[m], alpha=0.6)
            for tgt in world.targets:
                ax.plot(*tgt.position, "ks", ms=9, mfc="none")
                ax.annotate(
                    tgt.id, tgt.position, xytext=(4, 6), textcoords="offset points", fontsize=7
                )
            ax.plot(rec.x[:, 0], rec.x[:, 1], "k-", lw=0.6, alpha=0.5)
            ax.plot(*rec.z[step], "r+", ms=10)
            counts = np.bincount(st.model, minlength=rep.n_models)
            ax.set_title(
                f"particles at step {step} (true model: {counts[rep.index(TRUE_LABEL)]})",
                fontsize=8,
            )
            ax.set_xlim(-0.3, 0.3)
            ax.set_ylim(-0.06, 0.5)
            ax.set_aspect("equal")
        slug = name.replace(" ", "_")
        plots.append(save_figure(fig, out / f"context_{slug}.png", dpi=90))

    a, n, g, w = (stats[k] for k in ("affordance", "no prior", "goal preference", "wrong prior"))
    comparisons = [
        Comparison(
            "affordance: posterior of the true model (approach-from-right) at step 0",
            round(a["p_true_step0"], 3),
            "preferred from the very beginning",
            "",
            f"> no prior ({n['p_true_step0']:.3f})",
            bool(a["p_true_step0"] > n["p_true_step0"]),
            f"prior {a['prior_true']:.3f}; recognised at step {a['recognised_step']}",
        ),
        Comparison(
            "no prior: step at which the cup-B models drop out (target posterior < 0.05)",
            n["cup_b_out_step"] if n["cup_b_out_step"] is None else round(n["cup_b_out_step"], 1),
            "about 20",
            "steps",
            "",
            None,
            f"mean of {n_demo} demonstrations (25 fps); true model recognised at step "
            f"{n['recognised_step']} (thesis: ambiguity until about step 30)",
        ),
        Comparison(
            "goal preference: posterior of cup-A's models at step 0 vs no prior",
            round(g["p_true_step0"], 3),
            "prior biases the initial particles",
            "",
            f"> no prior ({n['p_true_step0']:.3f})",
            bool(g["p_true_step0"] > n["p_true_step0"]),
            f"recognised at step {g['recognised_step']} (no prior: {n['recognised_step']})",
        ),
        Comparison(
            "wrong prior (cup-B 0.9): demonstrations ending with cup-A the likelier target",
            round(w["final_correct"], 3),
            "successfully disambiguated",
            "fraction",
            "== 1",
            bool(w["final_correct"] == 1.0),
            f"recognised (0.7 held 5 steps) in {w['recognised_fraction']:.2f} of them, at step "
            f"{w['recognised_step']} on average",
        ),
    ]
    summary = (
        f"{n_demo} 250-step demonstrations of {TRUE_LABEL} (minimum-jerk, 25 fps) seen under four "
        f"priors, 500 particles. Step-0 posterior of the true model: affordance "
        f"{a['p_true_step0']:.2f}, no prior {n['p_true_step0']:.2f}, goal preference {g['p_true_step0']:.2f}, "
        f"wrong prior {w['p_true_step0']:.2f}; the wrong prior is overcome in {w['final_correct']:.0%} of "
        "the demonstrations."
    )
    figures = {
        "stats": stats,
        "examples": {
            name: {
                "labels": rep.labels,
                "posterior": res.posterior,
                "prior": rep.prior,
                "particles": {
                    str(s): {"x": res.snapshots[s].x, "model": res.snapshots[s].model}
                    for s in SNAPSHOTS
                },
            }
            for name, (rep, res, _rec) in examples.items()
        },
    }
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
