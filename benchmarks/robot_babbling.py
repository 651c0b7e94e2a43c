"""Benchmark: babbling that watches the hand in the camera against reading it (issue 12).

    python benchmarks/robot_babbling.py --seeds 1,2,3 --seeing camera,simulator
    python benchmarks/robot_babbling.py --seeds 1,2,3 --seeing camera --camera body,overhead
    python benchmarks/robot_babbling.py --seeds 1 --seeing camera --quick
    python benchmarks/robot_babbling.py --seeds 1,2,3 --seeing camera --episodes 14

The body is learned as ``mirrorsim robot run --seed S`` learns it (``default_rng(S)``, 2000
babbled poses and 40 iterations; ``--quick``: 500 and 20, as the quick run), once per
``--seeing`` mode (``camera``: once per ``--camera``, the body camera that sees the arm's whole
workspace by default, or the overhead one). Printed per run: the forward-kinematics RMS against the simulator's truth
on 500 held-out configurations (all, and those whose finger is in the camera's view), the
poses lost and why, and the CPU seconds of babbling and learning. ``--json`` writes the rows.

``--episodes N`` instead runs ``mirrorsim robot run --quick --no-mirror --no-verbs
--episodes N --seed S`` with the body learned in the ``--seeing`` mode (``build_robot``'s
``learn_body`` given ``seeing``; the run has no such option) and prints the body and the
commands carried out.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def run(seed: int, seeing: str, *, quick: bool, camera: str = "body") -> dict:
    """One body learned from ``default_rng(seed)``; its :meth:`BodyModel.summary` and CPU seconds."""
    from mirrorsim.robot.body import learn_body
    from mirrorsim.sim.table_world import TableWorld

    body = learn_body(
        TableWorld(()),
        np.random.default_rng(seed),
        n_babble=500 if quick else 2000,
        max_iter=20 if quick else 40,
        seeing=seeing,
        camera=camera,
    )
    return {"seed": seed, "quick": quick, "cpu_s": round(body.seconds, 1), **body.summary()}


def robot_run(seed: int, seeing: str, episodes: int, camera: str = "body") -> dict:
    """A quick robot run (no mirror, no verbs) whose body is learned with ``seeing``."""
    import functools
    import time

    import mirrorsim.robot.episode as episode
    from mirrorsim.robot.body import learn_body

    c0 = time.process_time()
    episode.learn_body = functools.partial(learn_body, seeing=seeing, camera=camera)
    try:
        rep = episode.run_episodes(
            episodes, seed, quick=True, video=None, mirror=False, verbs=False
        )
    finally:
        episode.learn_body = learn_body
    c, b = rep["commands"], rep["body"]
    return {
        "seed": seed,
        "seeing": seeing,
        "camera": b["camera"],
        "fk_rms_heldout_cm": b["fk_rms_heldout_cm"],
        "fk_rms_heldout_in_view_cm": b["fk_rms_heldout_in_view_cm"],
        "carried_out": c["carried_out_on_intended_object"],
        "commands": c["n"],
        "refusals_said": rep["refusals"]["handled"],
        "refusals": rep["refusals"]["n"],
        "cpu_s": round(time.process_time() - c0, 1),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--seeing", default="camera,simulator")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--episodes", type=int, default=0)
    ap.add_argument("--camera", default="body", help="body, overhead or both (comma)")
    a = ap.parse_args(argv)
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        runs = [
            (seeing, cam)
            for seeing in a.seeing.split(",")
            for cam in (a.camera.split(",") if seeing == "camera" else ["body"])
        ]
        for seeing, cam in runs:
            label = f"{seeing} ({cam})" if seeing == "camera" else seeing
            if a.episodes:
                r = robot_run(seed, seeing, a.episodes, cam)
                line = (
                    f"(in view {r['fk_rms_heldout_in_view_cm']:.3f}); commands carried out "
                    f"{r['carried_out']} of {r['commands']}, refusals said {r['refusals_said']} "
                    f"of {r['refusals']}"
                )
            else:
                r = run(seed, seeing, quick=a.quick, camera=cam)
                line = (
                    f"(in view {r['fk_rms_heldout_in_view_cm']:.3f} cm, {r['heldout_in_view']} of "
                    f"{r['heldout']}), train {r['fk_rms_train_cm']:.3f} cm; seen {r['seen']} of "
                    f"{r['babbled']}, lost {r['lost']} {r['lost_why']}"
                )
            rows.append(r)
            print(
                f"seed {seed} {label:18s}: FK RMS held out {r['fk_rms_heldout_cm']:.3f} cm "
                f"{line}; {r['cpu_s']} s CPU",
                flush=True,
            )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
