"""Benchmark: the robot watching the partner, seeing the hand in the image or reading it (issue 12).

    python benchmarks/robot_watching.py --seed 1 --part mirror --seeing camera,simulator --out out/watch
    python benchmarks/robot_watching.py --seed 1 --part verbs --seeing camera --out out/watch
    python benchmarks/robot_watching.py --summary out/watch/mirror-t5-camera-s1.json ...
    python benchmarks/robot_watching.py --part seeing --seed 0
    python benchmarks/robot_watching.py --regrade out/watch/verbs-camera-s1.json --channel mass

The robot's body is learned as ``mirrorsim robot run --seed S`` learns it (2000 babbled
poses, 40 iterations, ``default_rng(S)``), then ``--part mirror`` runs
:func:`mirrorsim.robot.mirror.compare_observers` with ``default_rng([S, 12])`` (``--tables``,
5 by default as in the full run, 6 reaches a partner, 500 particles) and ``--part verbs``
:func:`mirrorsim.robot.verbs.learn_verbs` with ``default_rng([S, 4])`` (10 demonstrations a
verb), once for each ``--seeing`` mode; the two modes see the same reaches. Each result is
written to ``OUT/<part>-<seeing>-s<S>.json``. ``--summary`` pools mirror files (over seeds) and
prints :func:`mirrorsim.robot.mirror.summarise_mirror` of them. ``--part seeing`` measures
the hands seen in still images against the simulator (:func:`seeing_accuracy`).
``--channel`` picks the verb channel (:data:`mirrorsim.robot.verbs.CHANNELS`),
``--per-verb`` the demonstrations a verb and ``--point-fractions`` the robot's point family
(:data:`mirrorsim.robot.verbs.POINT_FRACTIONS` by default; ``0.4`` is session 5's one point). ``--regrade`` grounds the verbs of verbs files again
from the filter's posteriors they keep (``traces``) with ``--channel`` (:func:`regrade`): the
demonstrations and the filter runs are the same, only the channel differs (``--no-units``,
``--all-lifted``, ``--from-start``: each word alone, every lifted kind, the decision from the
first frame, as until session 6).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def seeing_accuracy(seed: int, n: int = 60) -> dict:
    """The hands seen in still images against the simulator's truth (cm).

    The partner's hand at ``n`` uniform places of its workspace (partner frame x in +-0.35 m,
    y 0.1-0.6 m) over three tables of :func:`partner_table`; the robot's raised finger at
    ``n`` uniform joint configurations, scored where its top projects 10 pixels or more
    inside the image.
    """
    from mirrorsim.robot.mirror import partner_table
    from mirrorsim.robot.see import VIEW, see_partner_hand, see_robot_hand
    from mirrorsim.sim.table_world import TableWorld, WorldSpec

    rng = np.random.default_rng(seed)
    spec = WorldSpec()
    err, lost = [], []
    for _ in range(3):
        w = TableWorld(partner_table(spec, rng, 3)[0], spec)
        for _ in range(n // 3):
            p = np.array([rng.uniform(-0.35, 0.35), rng.uniform(0.1, 0.6)])
            w.set_partner(w.partner_to_world(p))
            s = see_partner_hand(w)
            if s.xy is None:
                lost.append(s.why)
            else:
                err.append(100 * np.linalg.norm(s.xy - w.partner_hand()))
        w.close()
    out = {"partner": _stats(err, lost, n)}
    w = TableWorld(partner_table(spec, rng, 3)[0], spec)
    bg = w.render(width=VIEW[0], height=VIEW[1], robot=False)
    err, lost, inside = [], [], 0
    for _ in range(n):
        w.pose_kinematic(rng.uniform(spec.chain.lower_array, spec.chain.upper_array))
        uv = w.table_to_pixel(np.r_[w.hand(), 0.155 + 0.12], *VIEW)
        if not np.all((uv > 10) & (uv < np.array(VIEW) - 10)):
            continue
        inside += 1
        s = see_robot_hand(w, 0.12, background=bg)
        if s.xy is None:
            lost.append(s.why)
        else:
            err.append(100 * np.linalg.norm(s.xy - w.hand()))
    w.close()
    out["robot_finger"] = _stats(err, lost, inside)
    return out


def regrade(
    result: dict, channel: str, units: bool = True, one_per_part: bool = True, leave: bool = True
) -> dict:
    """Ground the verbs of a :func:`~mirrorsim.robot.verbs.learn_verbs` result again.

    The same demonstrations and filter posteriors (the result's ``traces``), another
    channel (:func:`~mirrorsim.robot.verbs.channel_of`; the decided channel starts after the
    hand left its start where the traces keep the observations, ``z``, since session 6),
    with or without word units and one kind a part, the decided channel from the hand's
    leaving its start or not (``leave``); the partner's own words score its verbs as in
    ``learn_verbs``.
    """
    from types import SimpleNamespace

    from mirrorsim.robot.verbs import channel_of, ground_verbs, score_verbs

    traces = result["traces"]
    X = [
        channel_of(
            channel,
            SimpleNamespace(action=tr["action"], labels=tr.get("labels")),
            np.array(tr["posterior"]),
            np.array(tr["z"], dtype=float) if leave and "z" in tr else None,
        )
        for tr in traces
    ]
    meanings = ground_verbs(
        [tr["words"] for tr in traces], X, units=units, one_per_part=one_per_part
    )
    vw = None
    if not result["partner"].startswith("the project"):
        from mirrorsim.robot.partners import load

        vw = load(result["partner"]).VERB_WORDS
    verbs = score_verbs(meanings, vw)
    return {
        "grounded_right": sum(v["right"] for v in verbs.values()),
        "wrong": {v: x["learned"] for v, x in verbs.items() if not x["right"]},
        "verbs": verbs,
    }


def _stats(err: list, lost: list, n: int) -> dict:
    e = np.asarray(err)
    return {
        "shown": n,
        "seen": int(e.size),
        "lost": lost,
        "mean_cm": round(float(e.mean()), 3) if e.size else None,
        "p90_cm": round(float(np.percentile(e, 90)), 3) if e.size else None,
        "max_cm": round(float(e.max()), 3) if e.size else None,
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--part", choices=("mirror", "verbs", "seeing"), default="mirror")
    ap.add_argument("--seeing", default="camera,simulator")
    ap.add_argument(
        "--tables", type=int, default=5, help="mirror: tables (6 reaches a partner each)"
    )
    ap.add_argument("--partner", default=None, help="verbs: a module of robot/partners")
    ap.add_argument("--out", type=Path, default=Path("out/watch"))
    ap.add_argument("--summary", nargs="*", type=Path)
    ap.add_argument("--channel", default="decided", help="verbs: decided or mass")
    ap.add_argument("--per-verb", type=int, default=10, help="verbs: demonstrations a verb")
    ap.add_argument("--regrade", nargs="*", type=Path, help="verbs files to ground again")
    ap.add_argument(
        "--no-units", action="store_true", help="regrade: each word alone, no units ('pick up')"
    )
    ap.add_argument(
        "--all-lifted", action="store_true", help="regrade: every lifted kind, not one a part"
    )
    ap.add_argument(
        "--from-start",
        action="store_true",
        help="regrade: the first decision from the first frame, not from the hand's leaving",
    )
    ap.add_argument(
        "--point-fractions",
        default=None,
        help="verbs: the point family's fractions, comma-separated (0.4: session 5's one point)",
    )
    a = ap.parse_args(argv)
    if a.regrade:
        for f in a.regrade:
            r = regrade(
                json.loads(f.read_text()),
                a.channel,
                units=not a.no_units,
                one_per_part=not a.all_lifted,
                leave=not a.from_start,
            )
            print(f, a.channel, r["grounded_right"], "wrong:", json.dumps(r["wrong"]))
        return 0
    from mirrorsim.robot.mirror import SEEING, summarise_mirror

    if a.summary:
        recs = [r for f in a.summary for r in json.loads(f.read_text())["reaches"]]
        print(json.dumps(summarise_mirror(recs), indent=1))
        return 0
    if a.part == "seeing":
        print(json.dumps(seeing_accuracy(a.seed), indent=1))
        return 0
    modes = a.seeing.split(",")
    for m in modes:
        if m not in SEEING:
            print(f"--seeing: {m!r} is not one of {SEEING}", file=sys.stderr)
            return 2
    from mirrorsim.robot.body import learn_body
    from mirrorsim.sim.table_world import TableWorld

    body = learn_body(TableWorld(()), np.random.default_rng(a.seed), n_babble=2000, max_iter=40)
    a.out.mkdir(parents=True, exist_ok=True)
    for m in modes:
        t0 = time.perf_counter()
        if a.part == "mirror":
            from mirrorsim.robot.mirror import compare_observers

            r = compare_observers(
                body, np.random.default_rng([a.seed, 12]), n_tables=a.tables, seeing=m
            )
        else:
            from mirrorsim.robot.verbs import learn_verbs

            kw = {}
            if a.point_fractions:
                fr = [float(v) for v in a.point_fractions.split(",")]
                kw["point_fractions"] = fr[0] if len(fr) == 1 else fr
            if a.partner:
                import importlib

                kw["partner"] = importlib.import_module(f"mirrorsim.robot.partners.{a.partner}")
            r = learn_verbs(
                body,
                np.random.default_rng([a.seed, 4]),
                per_verb=a.per_verb,
                seeing=m,
                channel=a.channel,
                **kw,
            )
        r["wall_s"] = round(time.perf_counter() - t0, 1)
        tag = f"-{a.partner}" if a.partner else (f"-t{a.tables}" if a.part == "mirror" else "")
        if a.part == "verbs" and a.per_verb != 10:
            tag += f"-v{a.per_verb}"
        if a.part == "verbs" and a.point_fractions:
            tag += f"-p{a.point_fractions.replace(',', '_')}"
        f = a.out / f"{a.part}{tag}-{m}-s{a.seed}.json"
        f.write_text(json.dumps(r, indent=1, default=str))
        print(f, r["wall_s"], "s wall", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
