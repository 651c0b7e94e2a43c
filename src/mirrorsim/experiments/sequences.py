"""Recognising a sequence of actions: reach, stop, then retreat (thesis Fig. 3.9, 3.5.2).

The demonstrator reaches for a cup, holds still, and returns to the start
(:func:`mirrorsim.sim.demonstrator.sequence`). The observer's full repertoire (three
approaches per cup, ``stop`` and ``down``) has to leave a model when the demonstrator
changes action, so it needs a way to put particles on models that have none. Observers
compared, 500 particles each:

* ``kl``: KL-triggered injection (3.5) at the filter's default threshold (0.7);
* ``kl-1.0``: the same at the switching experiment's threshold (1.0);
* ``transition``: the explicit sticky transition model ``p(i_t | i_{t-1})`` (3.5);
* ``fixed``: a fixed injection of 2 % per frame; ``none``: plain resampling;

and an ideal observer (100,000 particles, 5,000 in quick mode, transition model).

Why the hold is the hard part: once the hand rests on the cup, the approach that brought
it there predicts almost no motion and, with its broad velocity noise (0.3 m/s), its
particle cloud covers the still hand. ``stop`` explains the same frames with ten times
less noise, so by Bayesian Occam's razor it wins within a few frames, *if it has
particles*. The KL test of Eq. 3.13 only asks whether the observation lies outside the
cloud, so it cannot see that a simpler model would do better: at 1.0 it fires on few of
the hold's frames and ``stop`` is rarely found. Any steady supply of particles
(transition model, fixed injection, or KL at a lower threshold, which then fires on
about half the frames) lets the evidence decide.

The posterior is then cut into ordered segments with the decision rule of 3.4.1 (a model
recognised when its posterior stays above 0.7 for 5 frames, as in the ``recognition``
and ``switching`` experiments), on the question the recording is judged by: the goal.
The approaches to one cup are pooled (:func:`mirrorsim.understand.decision.pool`),
``stop`` and ``down`` stay their own, and a recording counts as recognised when its
segments read ``<target>, stop, down`` in order.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "sequences"
TITLE = "Recognising a sequence of actions: reach, stop, retreat"
THESIS = "Fig. 3.9"
CHAPTER = 3

METHODS = ("kl", "kl-1.0", "transition", "fixed", "none")
#: The goal of issue #3 for this experiment: the full order in most recordings.
GOAL_ORDER = 0.8


def _coarse(label: str) -> str:
    """A label as judged in a sequence: the target of an approach, else the action."""
    return label.split("/")[0] if "/" in label else label


def _collapse(labels: list[str]) -> list[str]:
    out: list[str] = []
    for lab in labels:
        if not out or out[-1] != lab:
            out.append(lab)
    return out


def moved_frame(x: np.ndarray, start: int, distance: float) -> int:
    """First frame from ``start`` on where the hand is ``distance`` from where it was at
    ``start - 1`` (the last frame of the hold); the last frame if it never is."""
    dev = np.linalg.norm(x[start:] - x[start - 1], axis=1)
    f = np.flatnonzero(dev > distance)
    return start + int(f[0]) if f.size else len(x) - 1


def score(rec, rep, posterior: np.ndarray, threshold: float, hold: int) -> dict:
    """Segments of one recognised recording against the demonstrator's labels.

    Returns the goal-level segments, whether they read ``<target>, stop, down`` in order,
    the boundary errors (recognised start - labelled start) and the response times (when
    the decision rule completes its hold) of ``stop`` and ``down``.
    """
    from mirrorsim.understand.decision import pool, segment
    from mirrorsim.understand.evaluation import EVIDENCE_M

    names, goal = pool(posterior, rep.labels, _coarse)
    segs = segment(goal, rec.t, names, threshold=threshold, hold=hold)
    truth = rec.segments()
    true_start = {lab: t0 for lab, t0, _t1 in truth}
    coarse = _collapse([s.label for s in segs])
    ok = coarse == [_coarse(s[0]) for s in truth]
    reach_down = _collapse([c for c in coarse if c != "stop"]) == [_coarse(truth[0][0]), "down"]
    # The stop and the down that follow the reach (a still hand at the start, before
    # the reach shows, may also read as one of them).
    first = next((k for k, s in enumerate(segs) if s.label not in ("stop", "down")), len(segs))
    after = segs[first:]
    # The rule before: one segment per model (approach sides apart) at 0.5.
    per_model = segment(posterior, rec.t, rep.labels, threshold=0.5, hold=hold)
    ok_per_model = _collapse([_coarse(s.label) for s in per_model]) == [
        _coarse(s[0]) for s in truth
    ]
    out = {
        "ok": ok,
        "ok_per_model_05": ok_per_model,
        "reach_down": reach_down,
        "found": [(s.label, s.start_t) for s in segs],
    }
    for act in ("stop", "down"):
        starts = [s.start_frame for s in after if s.label == act]
        out[f"{act}_found"] = bool(starts)
        if starts:
            f0 = starts[0]
            out[f"err_{act}"] = float(rec.t[f0] - true_start[act])
            out[f"rt_{act}"] = float(rec.t[min(f0 + hold - 1, len(rec.t) - 1)] - true_start[act])
        else:
            out[f"err_{act}"] = out[f"rt_{act}"] = float("nan")
    # When the kinematics reveal the retreat: the hand 2 sensor-noise SDs (8 mm) from
    # where it held.
    f_down = rec.labels.index("down")
    out["down_evidence"] = float(rec.t[moved_frame(rec.x, f_down, EVIDENCE_M)] - rec.t[f_down])
    out["rt_down_after_evidence"] = out["rt_down"] - out["down_evidence"]
    # The approach side at the end of the reach: the most probable approach to the
    # recognised target just before the hold.
    f_stop = rec.labels.index("stop")
    approaches = [k for k, lab in enumerate(rep.labels) if "/" in lab]
    side = rep.labels[approaches[int(np.argmax(posterior[f_stop - 1, approaches]))]]
    out["exact"] = ok and side == truth[0][0]
    best = [_coarse(rep.labels[int(m)]) for m in np.argmax(posterior, axis=1)]
    out["frame_acc"] = float(
        np.mean([b == _coarse(t) for b, t in zip(best, rec.labels, strict=True)])
    )
    return out


def _mean(rows: list[dict], key: str) -> float | None:
    v = np.array([r[key] for r in rows], dtype=float)
    return float(np.nanmean(v)) if np.isfinite(v).any() else None


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v * 1000:.0f}"


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track
    from mirrorsim.sim.demonstrator import sequence
    from mirrorsim.sim.tabletop import APPROACHES, simple_scene
    from mirrorsim.understand.decision import HOLD, THRESHOLD, pool
    from mirrorsim.understand.evaluation import KL_THRESHOLD
    from mirrorsim.understand.filter import FilterConfig, recognize
    from mirrorsim.understand.repertoire import build_repertoire

    out = Path(out)
    rng = np.random.default_rng(seed)
    n_rec = 5 if quick else 20
    n_ideal = 5_000 if quick else 100_000
    observers = {m: FilterConfig(n_particles=500, switching=m) for m in METHODS if "-" not in m}
    observers["kl-1.0"] = FilterConfig(n_particles=500, switching="kl", kl_threshold=KL_THRESHOLD)
    observers["ideal"] = FilterConfig(n_particles=n_ideal, switching="transition")
    recs = []
    for _ in range(n_rec):
        scene = simple_scene(rng)
        label = f"{scene.targets[int(rng.integers(2))].id}/{APPROACHES[int(rng.integers(3))]}"
        recs.append(sequence(scene, label, rng))
    warm = recs[0]
    for cfg in observers.values():  # load the compiled kernels before timing
        rep = build_repertoire(warm.scene.to_dict())
        recognize(rep, warm.z[:3], warm.t[:3], cfg, rng=np.random.default_rng(0))
    rows: dict[str, list[dict]] = {m: [] for m in observers}
    example = None
    for k, rec in enumerate(track(recs, "sequences: recordings")):
        rep = build_repertoire(rec.scene.to_dict())
        hold = np.array([lab == "stop" for lab in rec.labels])
        for name, cfg in observers.items():
            t0 = time.process_time()
            res = recognize(rep, rec.z, rec.t, cfg, rng=np.random.default_rng([seed, k]))
            cpu = time.process_time() - t0
            row = score(rec, rep, res.posterior, THRESHOLD, HOLD)
            row["ms_per_frame"] = 1000 * cpu / len(rec.t)
            row["injected"] = float(np.mean(res.injected))
            row["inject_in_hold"] = float(np.mean(res.injected[hold] > 0))
            rows[name].append(row)
            if k == 0 and name == "kl":
                example = (rec, res, rep)

    stats = {}
    for name, r in rows.items():
        stats[name] = {
            "ordered": float(np.mean([x["ok"] for x in r])),
            "ordered_per_model_05": float(np.mean([x["ok_per_model_05"] for x in r])),
            "exact": float(np.mean([x["exact"] for x in r])),
            "reach_down": float(np.mean([x["reach_down"] for x in r])),
            "stop_found": float(np.mean([x["stop_found"] for x in r])),
            "down_found": float(np.mean([x["down_found"] for x in r])),
            "frame_acc": float(np.mean([x["frame_acc"] for x in r])),
            **{
                k: _mean(r, k)
                for k in ("err_stop", "err_down", "rt_stop", "rt_down", "rt_down_after_evidence")
            },
            "ms_per_frame": float(np.mean([x["ms_per_frame"] for x in r])),
            "injected_per_frame": float(np.mean([x["injected"] for x in r])),
            "inject_in_hold": float(np.mean([x["inject_in_hold"] for x in r])),
        }
    evidence = float(np.mean([x["down_evidence"] for x in rows["kl"]]))

    rec, res, rep = example
    names, goal = pool(res.posterior, rep.labels, _coarse)
    segs = score(rec, rep, res.posterior, THRESHOLD, HOLD)["found"]
    fig, axes = new_figure(1, 2, width=5.5, height=4)
    for j, n in enumerate(names):
        axes[0].plot(rec.t, goal[:, j], lw=1.5, label=n)
    for lab, t0, t1 in rec.segments():
        axes[0].axvspan(t0, t1, alpha=0.08, color={"stop": "r", "down": "b"}.get(lab, "g"))
        axes[0].annotate(f"true: {_coarse(lab)}", ((t0 + t1) / 2, 1.03), ha="center", fontsize=6)
    for _lab, t0 in segs:
        axes[0].axvline(t0, color="k", ls=":", lw=0.8)
    axes[0].axhline(THRESHOLD, color="0.5", ls="--", lw=0.8)
    axes[0].set_ylim(-0.02, 1.08)
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("p(goal | z_1:t), approaches pooled per cup")
    axes[0].legend(fontsize=6, loc="center right")
    axes[0].set_title("posterior (KL injection); dotted: recognised segment starts", fontsize=8)
    best = np.argmax(res.posterior, axis=1)
    sc = axes[1].scatter(rec.z[:, 0], rec.z[:, 1], c=best, cmap="tab10", vmin=0, vmax=9, s=10)
    for tgt in rec.scene.targets:
        axes[1].plot(*tgt.position, "ks", ms=9, mfc="none")
        axes[1].annotate(
            tgt.id, tgt.position, xytext=(4, 6), textcoords="offset points", fontsize=7
        )
    axes[1].set_aspect("equal")
    axes[1].set_title("observations coloured by the most probable model", fontsize=8)
    handles = [
        axes[1].scatter([], [], color=sc.cmap(sc.norm(m)), s=10, label=rep.labels[m])
        for m in sorted(set(best))
    ]
    axes[1].legend(handles=handles, fontsize=6)
    plots = [save_figure(fig, out / "sequences.png", dpi=100)]

    kl, ideal = stats["kl"], stats["ideal"]
    comparisons = [
        Comparison(
            "KL injection: sequences recognised as <target>, stop, down in order",
            round(kl["ordered"], 3),
            "correctly recognised",
            "fraction",
            f">= {GOAL_ORDER}",
            bool(kl["ordered"] >= GOAL_ORDER),
            f"{n_rec} recordings, 500 particles, segments by the rule of 3.4.1 (0.7, 5 frames) on "
            f"the goal posterior; with the exact approach side too {kl['exact']:.2f}; stop found "
            f"{kl['stop_found']:.2f}; frame-wise accuracy {kl['frame_acc']:.2f}",
        ),
        Comparison(
            "KL injection: stop / down recognised after they began (response time, hold complete)",
            f"{_ms(kl['rt_stop'])} / {_ms(kl['rt_down'])}",
            None,
            "ms",
            "",
            None,
            f"segment starts {_ms(kl['err_stop'])} / {_ms(kl['err_down'])} ms after the labelled "
            f"ones; the hand is 8 mm from where it held {evidence * 1000:.0f} ms after the "
            f"retreat began (a minimum-jerk start), down known {_ms(kl['rt_down_after_evidence'])} "
            f"ms after that; ideal observer {_ms(ideal['rt_stop'])} / {_ms(ideal['rt_down'])} ms",
        ),
    ]
    for name, s in stats.items():
        comparisons.append(
            Comparison(
                f"{name}: in order / stop found / reach then retreat (hold aside)",
                f"{s['ordered']:.2f} / {s['stop_found']:.2f} / {s['reach_down']:.2f}",
                None,
                "fraction",
                "",
                None,
                f"in order with per-model segments at 0.5: {s['ordered_per_model_05']:.2f}; stop / down response time {_ms(s['rt_stop'])} / {_ms(s['rt_down'])} ms; "
                f"{s['ms_per_frame']:.2f} CPU ms per frame; {s['injected_per_frame']:.1f} injected "
                f"per frame, injection on {s['inject_in_hold']:.2f} of the hold's frames",
            )
        )
    summary = (
        f"{n_rec} reach-stop-retreat recordings, 500 particles; KL injection (threshold 0.7): "
        f"{kl['ordered']:.0%} recognised in order (target, stop, down), stop found in "
        f"{kl['stop_found']:.0%}, {kl['exact']:.0%} with the exact approach side; stop known "
        f"{_ms(kl['rt_stop'])} ms and down {_ms(kl['rt_down'])} ms after they began. At KL "
        f"threshold 1.0: {stats['kl-1.0']['ordered']:.0%} (stop found in "
        f"{stats['kl-1.0']['stop_found']:.0%}: injection fires on "
        f"{stats['kl-1.0']['inject_in_hold']:.0%} of the hold's frames); transition model "
        f"{stats['transition']['ordered']:.0%}; no injection {stats['none']['ordered']:.0%}; "
        f"ideal observer {ideal['ordered']:.0%}."
    )
    figures = {
        "stats": stats,
        "down_evidence_s": evidence,
        "recordings": {
            name: [
                {k: v for k, v in x.items() if k in ("ok", "found", "err_stop", "err_down")}
                for x in r
            ]
            for name, r in rows.items()
        },
        "truth": [[(lab, t0) for lab, t0, _t1 in rec_.segments()] for rec_ in recs],
        "example": {
            "t": rec.t,
            "labels": rep.labels,
            "posterior": res.posterior,
            "truth": rec.labels,
        },
    }
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
