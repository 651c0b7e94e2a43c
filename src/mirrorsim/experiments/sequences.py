"""Recognising a sequence of actions: reach, stop, then retreat (thesis Fig. 3.9, 3.5.2).

The demonstrator reaches for a cup, holds still, and returns to the start
(:func:`mirrorsim.sim.demonstrator.sequence`). The observer's full repertoire (three
approaches per cup, ``stop`` and ``down``) runs with KL-triggered injection, so that it
can leave a model when the demonstrator changes action; the posterior is then cut into
ordered segments (a new segment starts where another model stays above 0.5 for 5 frames,
:func:`mirrorsim.understand.decision.segment`). A recording counts as recognised when its
segments, with the approach judged by its target, read ``<target>, stop, down`` in order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "sequences"
TITLE = "Recognising a sequence of actions: reach, stop, retreat"
THESIS = "Fig. 3.9"
CHAPTER = 3


def _coarse(label: str) -> str:
    """A label as judged in a sequence: the target of an approach, else the action."""
    return label.split("/")[0] if "/" in label else label


def _collapse(labels: list[str]) -> list[str]:
    out: list[str] = []
    for lab in labels:
        if not out or out[-1] != lab:
            out.append(lab)
    return out


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.experiments.plotting import new_figure, save_figure
    from mirrorsim.experiments.switching import KL_THRESHOLD
    from mirrorsim.progress import track
    from mirrorsim.sim.demonstrator import sequence
    from mirrorsim.sim.tabletop import APPROACHES, simple_scene
    from mirrorsim.understand.filter import FilterConfig, recognize
    from mirrorsim.understand.repertoire import build_repertoire

    out = Path(out)
    rng = np.random.default_rng(seed)
    n_rec = 5 if quick else 20
    cfg = FilterConfig(n_particles=500, switching="kl", kl_threshold=KL_THRESHOLD)
    rows = []
    example = None
    for k in track(range(n_rec), "sequences: recordings"):
        scene = simple_scene(rng)
        label = f"{scene.targets[int(rng.integers(2))].id}/{APPROACHES[int(rng.integers(3))]}"
        rec = sequence(scene, label, rng)
        rep = build_repertoire(scene.to_dict())
        res = recognize(rep, rec.z, rec.t, cfg, rng=np.random.default_rng([seed, k]))
        truth = [s[0] for s in rec.segments()]
        found = [s.label for s in res.segments]
        coarse = _collapse([_coarse(s) for s in found])
        ok = coarse == [_coarse(s) for s in truth]
        exact = found == truth
        # Reach then retreat, the hold aside: near its goal an attractor predicts (almost)
        # no motion, so while the hand rests on the cup "stop" and the arrived approach
        # explain the frames equally well; the stop segment is scored separately.
        reach_down = _collapse([c for c in coarse if c != "stop"]) == [_coarse(truth[0]), "down"]
        stop_found = "stop" in found
        # Boundary errors: recognised start of stop and of down against the true ones.
        true_start = {s[0]: s[1] for s in rec.segments()}
        errs = {}
        for act in ("stop", "down"):
            starts = [s.start_t for s in res.segments if s.label == act]
            errs[act] = (starts[0] - true_start[act]) if starts else float("nan")
        # Frame-wise accuracy of the most probable model, coarse labels.
        best = [_coarse(rep.labels[int(m)]) for m in np.argmax(res.posterior, axis=1)]
        frame_acc = float(np.mean([b == _coarse(t) for b, t in zip(best, rec.labels, strict=True)]))
        rows.append(
            {
                "ok": ok,
                "exact": exact,
                "reach_down": reach_down,
                "stop_found": stop_found,
                "err_stop": errs["stop"],
                "err_down": errs["down"],
                "frame_acc": frame_acc,
                "truth": truth,
                "found": found,
            }
        )
        if example is None:
            example = (rec, res, rep)

    ok = float(np.mean([r["ok"] for r in rows]))
    exact = float(np.mean([r["exact"] for r in rows]))
    reach_down = float(np.mean([r["reach_down"] for r in rows]))
    stop_found = float(np.mean([r["stop_found"] for r in rows]))
    frame_acc = float(np.mean([r["frame_acc"] for r in rows]))
    err_stop = np.array([r["err_stop"] for r in rows])
    err_down = np.array([r["err_down"] for r in rows])

    rec, res, rep = example
    fig, axes = new_figure(1, 2, width=5.5, height=4)
    order = np.argsort(-res.posterior.max(axis=0))[:6]
    for m in order:
        axes[0].plot(rec.t, res.posterior[:, m], lw=1.5, label=rep.labels[m])
    for lab, t0, t1 in rec.segments():
        axes[0].axvspan(t0, t1, alpha=0.08, color={"stop": "r", "down": "b"}.get(lab, "g"))
        axes[0].annotate(f"true: {lab}", ((t0 + t1) / 2, 1.03), ha="center", fontsize=6)
    for s in res.segments:
        axes[0].axvline(s.start_t, color="k", ls=":", lw=0.8)
    axes[0].set_ylim(-0.02, 1.08)
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("p(i_t | z_1:t)")
    axes[0].legend(fontsize=6, loc="center right")
    axes[0].set_title("posterior; dotted: recognised segment starts", fontsize=8)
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

    comparisons = [
        Comparison(
            "sequences recognised as <target>, stop, down in order",
            round(ok, 3),
            "correctly recognised",
            "fraction",
            "",
            None,
            f"{n_rec} recordings; with the exact approach side too: {exact:.2f}; frame-wise accuracy "
            f"of the most probable model {frame_acc:.2f}",
        ),
        Comparison(
            "reach then retreat recognised in order (the hold scored apart)",
            round(reach_down, 3),
            None,
            "fraction",
            "",
            None,
            f"a stop segment was found in {stop_found:.2f} of the recordings (at the cup an arrived "
            "approach model predicts no motion, like stop)",
        ),
        Comparison(
            "segment start error, stop / down (recognised - true, mean)",
            f"{np.nanmean(err_stop) * 1000:.0f} / {np.nanmean(err_down) * 1000:.0f}",
            None,
            "ms",
            "",
            None,
            "positive: recognised later than the demonstrator changed action",
        ),
    ]
    summary = (
        f"{n_rec} reach-stop-retreat recordings; {ok:.0%} recognised in order (target, stop, down), "
        f"{reach_down:.0%} as reach then retreat with the hold aside (stop found in {stop_found:.0%}), "
        f"{exact:.0%} with the exact approach side; stop found {np.nanmean(err_stop) * 1000:.0f} ms and down "
        f"{np.nanmean(err_down) * 1000:.0f} ms after they began."
    )
    figures = {
        "recordings": rows,
        "example": {
            "t": rec.t,
            "labels": rep.labels,
            "posterior": res.posterior,
            "truth": rec.labels,
        },
    }
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
