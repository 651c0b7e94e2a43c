"""The robot's report: success rates, the learned body, words, verbs and acts, in Markdown.

Split from :mod:`mirrorsim.robot.episode` (which runs the loop; this module summarises and
writes what it did): :func:`summarise` (by command kind, questions against the bound, the
body's error), the report's line writers and :func:`write_report` (REPORT.md and
report.json, atomically).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mirrorsim.robot.episode import Robot

__all__ = ["summarise", "mirror_lines", "verb_lines", "act_lines", "write_report"]


def summarise(robot: Robot, episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success rates by kind, questions against the bound, the body's error."""
    by_kind: dict[str, dict[str, int]] = {}
    for e in episodes:
        k = by_kind.setdefault(e["kind"], {"episodes": 0, "success": 0})
        k["episodes"] += 1
        k["success"] += int(e["success"])
    cmd = [e for e in episodes if e["kind"] in ("clear", "ambiguous")]
    right = sum(e["right_object"] for e in cmd)
    done = sum(e["right_object"] and e["outcome"]["done"] for e in cmd)
    asked = [e["dialogue"]["questions"] for e in cmd]
    within = sum(e["dialogue"]["questions"] <= e["dialogue"]["question_bound"] for e in cmd)
    within_m = sum(e["dialogue"]["questions"] <= e["dialogue"]["matching_bound"] for e in cmd)
    fail = [e for e in episodes if e["kind"] not in ("clear", "ambiguous")]
    acts: dict[str, dict[str, Any]] = {}
    for e in cmd:
        a = acts.setdefault(str(e["dialogue"].get("act")), {"n": 0, "done_on_intended": 0})
        a["n"] += 1
        a["done_on_intended"] += int(e["right_object"] and e["outcome"]["done"])
    pushes = [e["outcome"]["measured"] for e in cmd if e["dialogue"].get("act") == "push"]
    pushes = [m for m in pushes if "moved_m" in m]
    pred = [(m["predicted_m"], m["moved_m"]) for m in pushes if m.get("predicted_m") is not None]
    if pushes:
        acts.setdefault("push", {})["moved_m"] = [m["moved_m"] for m in pushes]
    if pred:
        err = np.array([p - a for p, a in pred])
        acts["push"]["prediction_rms_m"] = round(float(np.sqrt(np.mean(err**2))), 4)
    takes = [e["outcome"]["measured"] for e in cmd if e["dialogue"].get("act") == "take"]
    if takes := [m for m in takes if "to_partner_hand_m" in m]:
        acts.setdefault("take", {})["to_partner_hand_m"] = [m["to_partner_hand_m"] for m in takes]
        acts["take"]["held_throughout"] = sum(bool(m["held_throughout"]) for m in takes)
    return {
        "body": robot.body.summary(),
        "words": {
            "teacher": "table teacher on rendered MuJoCo scenes (perceived features)",
            "utterances": robot.n_utterances,
            "words": sorted(robot.lexicon.items),
        },
        "commands": {
            "n": len(cmd),
            "on_intended_object": right,
            "carried_out_on_intended_object": done,
            "rate": done / len(cmd) if cmd else None,
            "questions_total": int(sum(asked)),
            "questions_max": int(max(asked, default=0)),
            "within_ceil_log2_n": within,
            "within_ceil_log2_matching": within_m,
        },
        "refusals": {
            "n": len(fail),
            "handled": sum(e["success"] for e in fail),
        },
        "acts": acts,
        "objects": robot.objects_report,
        "by_kind": by_kind,
        "episodes": list(episodes),
    }


def mirror_lines(m: dict[str, Any]) -> list[str]:
    """The mirror's comparison as Markdown lines (robot.md)."""
    lines = [
        "## The mirror: the partner's goal read with the robot's own models",
        "",
        f"{m['tables']} tables of {m['objects_per_table']} objects, {m['particles']} particles; "
        f"the learned repertoire from {m['demonstrations_learned_from']} demonstrations; "
        f"observations: {m['observations']}.",
        "",
        "| partner | observer | right | accuracy | undecided | decision time (s, right ones) | ms per frame |",
        "|---|---|---|---|---|---|---|",
    ]
    for partner, g in m["summary"].items():
        for obs in ("own", "hand-written", "learned"):
            o = g[obs]
            lines.append(
                f"| {partner} | {obs} | {o['right']} / {o['n']} | {o['accuracy']} | {o['undecided']} | "
                f"{o['decision_s']} | {o['ms_per_frame']} |"
            )
    lines.append("")
    for partner, g in m["summary"].items():
        d = g["own_minus_hand_written_s"]
        lines.append(
            f"- {partner}: own minus hand-written decision time {d['mean']} s (sd {d['sd']}, "
            f"{d['n']} reaches both right; goal {d['goal']}: {'met' if d['met'] else 'NOT met'})"
        )
    for p, why in m.get("skipped", {}).items():
        lines.append(f"- {p} skipped: {why}")
    return lines


def verb_lines(v: dict[str, Any]) -> list[str]:
    """The verbs' grounding as Markdown lines (robot.md)."""
    lines = [
        "## Verbs grounded in the robot's own internal models",
        "",
        f"{v['demonstrations']} demonstrations; the verb channel: {v['channel']}; "
        f"{v['grounded_right']} of {v['of']} verbs grounded right.",
        "",
        "| verb | names | learned | right |",
        "|---|---|---|---|",
    ]
    for verb, r in v["verbs"].items():
        lines.append(
            f"| {verb} | {', '.join(r['names'])} | {', '.join(r['learned']) or '-'} | "
            f"{'yes' if r['right'] else 'NO'} |"
        )
    said = {r.get("word", k) for k, r in v["verbs"].items()}  # "point at": the verb's unit
    other = {w: m["kinds"] for w, m in v["words"].items() if m["kinds"] and w not in said}
    lines += ["", f"- other words with a meaning on the verb channel: {other or 'none'}"]
    return lines


def act_lines(report: dict[str, Any]) -> list[str]:
    """The verbs' meanings used, the acts, and the objects' dynamics as Markdown lines."""
    lines = []
    vm = report.get("verb_meanings")
    if vm:
        lines.append(
            f"- verbs ({vm['source']}): "
            + ", ".join(f"{v} -> {'+'.join(k) or '-'}" for v, k in vm["meanings"].items())
        )
    for act, a in report.get("acts", {}).items():
        extra = ""
        if "moved_m" in a:
            extra += f"; moved {min(a['moved_m']):.3f}-{max(a['moved_m']):.3f} m"
        if "prediction_rms_m" in a:
            extra += f", the model's prediction off by {a['prediction_rms_m']} m RMS"
        if "to_partner_hand_m" in a:
            extra += (
                f"; held throughout {a['held_throughout']} of {len(a['to_partner_hand_m'])}, "
                f"put down {min(a['to_partner_hand_m']):.3f}-{max(a['to_partner_hand_m']):.3f} m "
                "from the partner's hand"
            )
        lines.append(f"- act {act}: {a.get('done_on_intended', 0)} of {a.get('n', 0)} done{extra}")
    o = report.get("objects")
    if o:
        lines.append(
            f"- object dynamics from {o['pushes']} babbling pushes ({o['model']}): held-out "
            f"final displacement RMS {o['heldout_rms_m']} m over {o['heldout_pushes']} pushes"
        )
        for r in o["objects"]:
            lines.append(
                f"  - {r['object']}: M {r['M_kg']} +- {r['M_std']} kg (true {r['true_mass_kg']}), "
                f"B {r['B_N_s_per_m']} +- {r['B_std']} N s/m, F {r['F_N']} +- {r['F_std']} N; "
                f"coasts {r['coast_from_5_cm_s_m']} m from 5 cm/s"
            )
    return lines


def write_report(report: dict[str, Any], out: Path) -> tuple[Path, Path]:
    """Write ``out/robot.json`` and ``out/robot.md``; returns their paths."""
    from mirrorsim.io import atomic_write_json, atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jp, mp = out / "robot.json", out / "robot.md"
    atomic_write_json(jp, report)
    c, b = report["commands"], report["body"]
    lines = [
        "# The robot: babbling to spoken commands",
        "",
        f"seed {report.get('seed')}, {len(report['episodes'])} episodes"
        + (" (quick)" if report.get("quick") else ""),
        "",
        f"- forward kinematics after babbling {b['babbled']} poses: held-out RMS "
        f"{b['fk_rms_heldout_cm']:.4f} cm ({b['heldout']} configurations; {b['vision']})",
        f"- commands carried out on the intended object: {c['carried_out_on_intended_object']} of {c['n']}"
        f" (referent right {c['on_intended_object']}); questions {c['questions_total']} in all, at most "
        f"{c['questions_max']}; within ceil(log2 n), n objects seen, in {c['within_ceil_log2_n']} of {c['n']}; "
        f"within ceil(log2 m), m objects the description fits, in {c['within_ceil_log2_matching']} of {c['n']}",
        f"- unknown words, absent and unreachable objects said and not acted on: "
        f"{report['refusals']['handled']} of {report['refusals']['n']}",
        f"- words learned from {report['words']['utterances']} utterances of the table teacher: "
        + ", ".join(report["words"]["words"]),
        *act_lines(report),
        "",
        "| # | kind | command | settled on | intended | questions | said | success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in report["episodes"]:
        d = e.get("dialogue", {})
        lines.append(
            f"| {e['episode']} | {e['kind']} | {e['command']} | {d.get('settled_on')} | {e['intended']} | "
            f"{d.get('questions', 0)} | {e['outcome']['said']} | {'yes' if e['success'] else 'NO'} |"
        )
    if report.get("mirror"):
        lines += ["", *mirror_lines(report["mirror"])]
    if report.get("verbs"):
        lines += ["", *verb_lines(report["verbs"])]
    if report.get("seconds"):
        lines += ["", "CPU seconds: " + ", ".join(f"{k} {v}" for k, v in report["seconds"].items())]
    atomic_write_text(mp, "\n".join(lines) + "\n")
    return jp, mp
