"""``mirrorsim recognize --follow`` on one core (issue 13): does it keep up with 100 frames/s?

    python benchmarks/faces_follow.py [--quick] [--particles 500] [--frames 1000]

* mirrorsim: the command itself, in a subprocess pinned to one core (``sched_setaffinity``;
  numba and BLAS on one thread), fed through a pipe. Two runs: *flood* (every line written at
  once: the throughput, frames per second, after the first answer) and *paced* (a line every
  10 ms, as a 100 fps tracker sends them: the lag from writing a line to reading its answer,
  and the answers left behind at the end).
* peer "whole recording": :func:`mirrorsim.understand.filter.recognize` over the same
  recording in this process on one core, the offline filter without parsing or JSON: the
  floor of the time per frame.

Goal (issue 13): keeps up with 100 frames/s on one core: flood >= 100 frames/s and, paced,
the p95 lag under one frame (10 ms) with no answer left behind.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

SCENE = {
    "start": [0.0, 0.0],
    "targets": [
        {"id": "cup-A", "position": [-0.2, 0.4], "handle": "none"},
        {"id": "cup-B", "position": [0.2, 0.4], "handle": "none"},
    ],
}
ONE_THREAD = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def _recording(frames: int, seed: int):
    from mirrorsim.understand.repertoire import build_repertoire, simulate

    rep = build_repertoire(SCENE)
    # a 100 fps tracker: dt = 10 ms; the reach is repeated in time (the hand goes on moving)
    t, _, z = simulate(
        rep,
        rep.index("cup-B/approach-from-right"),
        frames - 1,
        rng=np.random.default_rng(seed),
        dt=0.01,
    )
    return rep, t, z


def _proc(scene: Path, particles: int, core: int):
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mirrorsim.cli",
            "recognize",
            "--follow",
            "--scene",
            str(scene),
            "--particles",
            str(particles),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        bufsize=1,
        env={**os.environ, **ONE_THREAD},
        preexec_fn=lambda: os.sched_setaffinity(0, {core}),
    )


def _flood(scene, lines, particles, core):
    proc = _proc(scene, particles, core)

    def write():
        proc.stdin.write("t,x,y\n" + "".join(line + "\n" for line in lines))
        proc.stdin.close()

    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    first = proc.stdout.readline()
    t0 = time.perf_counter()
    n = 1 if first else 0
    for _ in proc.stdout:
        n += 1
    seconds = time.perf_counter() - t0
    proc.wait(60)
    return n, (n - 1) / seconds


def _paced(scene, lines, particles, core, period=0.01, timeout=60.0):
    proc = _proc(scene, particles, core)
    proc.stdin.write("t,x,y\n" + lines[0] + "\n")
    proc.stdin.flush()
    proc.stdout.readline()  # started (imports, compiled kernels loaded)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    sent: list[float] = []
    lags: list[float] = []
    start = time.perf_counter()
    for k, line in enumerate(lines[1:]):
        due = start + k * period
        while True:  # read what has come while waiting for the next line's time
            wait = due - time.perf_counter()
            if wait <= 0:
                break
            if sel.select(wait):
                proc.stdout.readline()
                lags.append(time.perf_counter() - sent[len(lags)])
        sent.append(time.perf_counter())
        proc.stdin.write(line + "\n")
        proc.stdin.flush()
    behind = len(sent) - len(lags)
    deadline = time.perf_counter() + timeout
    while len(lags) < len(sent) and time.perf_counter() < deadline:
        if sel.select(1.0):
            proc.stdout.readline()
            lags.append(time.perf_counter() - sent[len(lags)])
    proc.stdin.close()
    proc.wait(60)
    return np.array(lags), behind


def _offline(rep, t, z, particles, core):
    from threadpoolctl import threadpool_limits

    from mirrorsim.understand.filter import FilterConfig, recognize

    os.sched_setaffinity(0, {core})
    with threadpool_limits(1):
        recognize(
            rep, z[:20], t[:20], FilterConfig(n_particles=particles), rng=np.random.default_rng(0)
        )
        t0 = time.perf_counter()
        recognize(rep, z, t, FilterConfig(n_particles=particles), rng=np.random.default_rng(0))
    return len(t) / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="300 frames")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--core", type=int, default=0, help="the core to pin to")
    args = ap.parse_args(argv)
    frames = 300 if args.quick else args.frames
    rep, t, z = _recording(frames, args.seed)
    lines = [f"{a:.4f},{b:.6f},{c:.6f}" for a, (b, c) in zip(t, z, strict=True)]
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "SCENE.json"
        scene.write_text(json.dumps(SCENE))
        n, fps = _flood(scene, lines, args.particles, args.core)
        lags, behind = _paced(scene, lines, args.particles, args.core)
    offline = _offline(rep, t, z, args.particles, args.core)
    p50, p95, worst = (1000 * float(np.percentile(lags, q)) for q in (50, 95, 100))
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(
        f"{frames} frames at 100 fps, {args.particles} particles, one core (core {args.core}); "
        f"load average {load} on {os.cpu_count()} cores"
    )
    print(
        f"flood:  {n} answers, {fps:.0f} frames/s (--follow)  vs  {offline:.0f} frames/s "
        f"(whole recording, in process): {fps / offline:.2f} x the peer"
    )
    print(
        f"paced:  lag p50 {p50:.2f} ms, p95 {p95:.2f} ms, max {worst:.2f} ms; "
        f"{behind} answers outstanding when the last line was written, "
        f"{len(lags)}/{frames - 1} answered"
    )
    met = fps >= 100 and p95 < 10.0 and len(lags) == frames - 1
    print(f"goal: keeps up with 100 frames/s on one core: {'met' if met else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
