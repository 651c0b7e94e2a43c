"""The robot: one loop from motor babbling to spoken commands, in a MuJoCo table top (issue 12).

The robot babbles (random joint configurations of the chapter-2 arm in the table world, its
hand watched in the body camera's image) and learns its forward kinematics
with the chapter-2 network learner; a teacher points at objects on rendered table scenes and
names them, and the robot learns the words from what its overhead camera perceives; then it
carries out scripted spoken commands ("push the small red box", "touch the cylinder") with
yes/no questions when they are ambiguous (an oracle answers), its own inverse kinematics by
message passing on the learned network, and the outcome checked in the physics. Commands
with unknown words, absent objects and objects out of reach must be refused in words.
Then the mirror (chapter 3): the partner's hand (the MuJoCo mocap body) reaches for objects
and the robot recognises the goal with a repertoire built from its own learned forward
kinematics and reach, mapped into the partner's frame, side by side with the hand-written
potential fields and models learned from the partner's demonstrations
(:mod:`mirrorsim.robot`, :mod:`mirrorsim.robot.mirror`.) The partner teaches six verbs
before the commands, and what the robot learned a command's verb means (its internal-model
kinds) decides the act: push, touch (a reach) or take (a reach and back: grasp, carry to the
partner, let go). While babbling the robot also pushes one object of each shape and learns
its dynamics with the chapter-2 trajectory learner; a commanded push uses that model to
choose the finger's speed and when to stop (:mod:`mirrorsim.robot.objects`).
"""

from __future__ import annotations

from pathlib import Path

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "robot"
TITLE = "The robot: from motor babbling to spoken commands at a MuJoCo table"
THESIS = "Ch. 2, 3 and 4 (issue 12)"
CHAPTER = 4
QUICK_SECONDS = 60.0


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.robot.episode import run_episodes, write_report

    out = Path(out)
    n = 8 if quick else 50
    report = run_episodes(n, seed, quick=quick)
    write_report(report, out / "episodes")  # out/robot.json is the runner's
    c, r, b = report["commands"], report["refusals"], report["body"]
    rate = c["rate"] if c["rate"] is not None else float("nan")
    comparisons = [
        Comparison(
            "commands carried out on the intended object",
            round(100 * rate, 1),
            None,
            "%",
            goal=">= 95",
            met=bool(c["n"] and rate >= 0.95),
            note=f"{c['carried_out_on_intended_object']} of {c['n']} clear or ambiguous commands; "
            f"referent right in {c['on_intended_object']}; push: moved >= 5 cm away from the shoulder, "
            "touch: finger within 2 cm, take: held through the carry and put down within 5 cm of "
            "the partner's hand (MuJoCo); the act is the one the verb's learned meaning names ("
            + ", ".join(
                f"{a}: {v.get('done_on_intended', 0)}/{v.get('n', 0)}"
                for a, v in report["acts"].items()
            )
            + ")",
        ),
        Comparison(
            "commands with at most ceil(log2 n) questions (n objects seen)",
            f"{c['within_ceil_log2_n']} of {c['n']}",
            None,
            "",
            goal="all",
            met=bool(c["within_ceil_log2_n"] == c["n"]),
            note=f"{c['questions_total']} questions in all, at most {c['questions_max']} for one command",
        ),
        Comparison(
            "commands with at most ceil(log2 m) questions (m objects the description fits)",
            f"{c['within_ceil_log2_matching']} of {c['n']}",
            None,
            "",
            goal="all",
            met=bool(c["within_ceil_log2_matching"] == c["n"]),
            note="m from the truth: how many objects on the table share the words of the command",
        ),
        Comparison(
            "forward-kinematics RMS after babbling (held-out configurations)",
            round(b["fk_rms_heldout_cm"], 4),
            0.01,
            "cm",
            goal="< 0.5",
            met=bool(b["fk_rms_heldout_cm"] < 0.5),
            note=f"{b['babbled']} babbled poses, {b['heldout']} held out; {b['vision']}",
        ),
        Comparison(
            "unknown words, absent and unreachable objects said, not acted on",
            f"{r['handled']} of {r['n']}",
            None,
            "",
            goal="all",
            met=bool(r["handled"] == r["n"]),
        ),
    ]
    o = report.get("objects")
    if o:
        comparisons.append(
            Comparison(
                "object dynamics from babbling pushes: held-out final displacement RMS",
                o["heldout_rms_m"],
                None,
                "m",
                note=f"{o['model']}; {o['pushes']} pushes of {len(o['objects'])} objects, "
                f"{o['heldout_pushes']} held out; "
                + "; ".join(
                    f"{r['object']}: M {r['M_kg']}+-{r['M_std']} kg (true {r['true_mass_kg']}), "
                    f"B {r['B_N_s_per_m']}+-{r['B_std']}, F {r['F_N']}+-{r['F_std']} N"
                    for r in o["objects"]
                ),
            )
        )
    push = report["acts"].get("push", {})
    if push.get("moved_m"):
        moved = push["moved_m"]
        comparisons.append(
            Comparison(
                "commanded pushes that moved the object >= 5 cm the right way (model-chosen stroke)",
                f"{sum(m >= 0.05 for m in moved)} of {len(moved)}",
                None,
                "",
                goal="all",
                met=bool(all(m >= 0.05 for m in moved)),
                note=f"moved {min(moved):.3f}-{max(moved):.3f} m; the model's predicted rest off by "
                f"{push.get('prediction_rms_m')} m RMS",
            )
        )
    comparisons += _mirror_comparisons(report.get("mirror"))
    v = report.get("verbs")
    if v:
        comparisons.append(
            Comparison(
                "verbs grounded in the right internal model (filter posterior as the verb channel)",
                f"{v['grounded_right']} of {v['of']}",
                None,
                "",
                goal=">= 5 of 6",
                met=bool(v["grounded_right"] >= 5),
                note=f"{v['demonstrations']} demonstrations; "
                + ", ".join(
                    f"{k} -> {'+'.join(r['learned']) or '-'}" for k, r in v["verbs"].items()
                ),
            )
        )
    secs = report["seconds"]
    summary = (
        f"{n} scripted episodes at the MuJoCo table (seed {seed}). After babbling {b['babbled']} poses the "
        f"learned forward kinematics had a held-out RMS of {b['fk_rms_heldout_cm']:.4f} cm. The words were "
        f"learned from {report['words']['utterances']} utterances of a teacher at the table, on the "
        f"perceived overhead images. Of {c['n']} clear or ambiguous commands, "
        f"{c['carried_out_on_intended_object']} were carried out on the intended object (checked in the "
        f"physics), with {c['questions_total']} yes/no questions in all; {r['handled']} of {r['n']} "
        f"commands about unknown words, absent or unreachable objects were refused in words. CPU seconds: "
        f"babbling {secs['babbling']}, words {secs['words']}, episodes {secs['episodes_cpu']}."
    )
    m = report.get("mirror")
    if m:
        parts = []
        for partner, g in m["summary"].items():
            d = g["own_minus_hand_written_s"]
            parts.append(
                f"{partner}: own {g['own']['right']}/{g['own']['n']}, hand-written "
                f"{g['hand-written']['right']}/{g['hand-written']['n']}, learned "
                f"{g['learned']['right']}/{g['learned']['n']}, own minus hand-written "
                f"{'n/a' if d['mean'] is None else round(1000 * d['mean'])} ms"
            )
        summary += (
            " The mirror: the partner's reaches recognised with the robot's own learned models "
            "in the partner's frame (goals right; decision-time difference) - "
            + "; ".join(parts)
            + "."
        )
    return ExperimentResult(
        name=NAME,
        title=TITLE,
        thesis=THESIS,
        summary=summary,
        figures={k: v for k, v in report.items() if k != "episodes"}
        | {
            "episodes": [
                {k: v for k, v in e.items() if k != "dialogue"} for e in report["episodes"]
            ]
        },
        comparisons=comparisons,
        plots=[],
    )


def _mirror_comparisons(m) -> list[Comparison]:
    """The mirror's rows: own models against the hand-written and learned repertoires."""
    if not m:
        return []
    out = []
    for partner, g in m["summary"].items():
        own, hand, learned = g["own"], g["hand-written"], g["learned"]
        d = g["own_minus_hand_written_s"]
        out.append(
            Comparison(
                f"partner's goal ({partner}): own models' decision time minus the hand-written repertoire's",
                "n/a" if d["mean"] is None else round(1000 * d["mean"], 1),
                None,
                "ms",
                goal="<= 40",
                met=bool(d["met"]),
                note=f"mean over {d['n']} reaches both got right (sd "
                f"{'n/a' if d['sd'] is None else round(1000 * d['sd'], 1)} ms); goal right: own "
                f"{own['right']}/{own['n']}, hand-written {hand['right']}/{hand['n']}, learned from "
                f"demonstrations {learned['right']}/{learned['n']}; mean decision time (right ones) "
                f"{own['decision_s']} / {hand['decision_s']} / {learned['decision_s']} s; CPU ms per "
                f"frame {own['ms_per_frame']} / {hand['ms_per_frame']} / {learned['ms_per_frame']}",
            )
        )
    for p, why in m.get("skipped", {}).items():
        out.append(Comparison(f"partner {p}", "skipped", None, "", note=why))
    return out
