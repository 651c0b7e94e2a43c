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
* where the lag goes (``--parts``, on by default): a third paced run of the same loop
  (:func:`mirrorsim.faces.stream.follow` with the command's emit) in a child that stamps
  each line with ``time.perf_counter`` (CLOCK_MONOTONIC, one clock for both processes) when
  it is read, when its step begins and ends and when its answer is flushed. The lag splits
  into: pipe in (written -> read by the child), parse, filter step (the particle filter and
  the decision rule), JSON, write + flush, and pipe out (flushed -> read here, which holds
  this harness's own wake-up).

The harness reads the answers with ``os.read`` on the raw descriptor and counts every whole
line in what arrives: a buffered ``readline`` after ``select`` (what it did before) leaves a
second answer that came in the same read in Python's buffer, invisible to ``select``, so
that answer was timed when the next one arrived, 10 ms later, and once behind the count
stayed behind (an artefact of the harness, not of the command).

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


def _proc(scene: Path, particles: int, core: int, stamps: Path | None = None):
    if stamps is None:  # the command itself
        cmd = [sys.executable, "-m", "mirrorsim.cli", "recognize", "--follow"]
        cmd += ["--scene", str(scene), "--particles", str(particles)]
    else:  # the same loop, stamped (see _child)
        cmd = [sys.executable, __file__, "--child", str(scene), str(particles), str(stamps)]
    return subprocess.Popen(
        cmd,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        bufsize=1,
        env={**os.environ, **ONE_THREAD},
        preexec_fn=lambda: os.sched_setaffinity(0, {core}),
    )


def _child(scene: str, particles: str, stamps: str) -> int:
    """``recognize --follow``'s loop with a time stamp at each stage of each line."""
    from mirrorsim.faces.stream import Follower, follow, warm_up
    from mirrorsim.understand.repertoire import build_repertoire

    rep = build_repertoire(json.loads(Path(scene).read_text()))
    follower = Follower(rep, particles=int(particles), rng=np.random.default_rng(0))
    warm_up(rep)  # as the command does
    clock = time.perf_counter
    rows: list[list[float]] = []
    step = follower.step

    def lines():
        for line in iter(sys.stdin.readline, ""):
            rows.append([clock()])
            yield line

    def timed_step(t, z):
        rows[-1].append(clock())
        report = step(t, z)
        rows[-1].append(clock())
        return report

    def emit(report):
        sys.stdout.write(json.dumps(report) + "\n")
        rows[-1].append(clock())
        sys.stdout.flush()
        rows[-1].append(clock())

    follower.step = timed_step
    follow(follower, lines(), emit)
    Path(stamps).write_text(json.dumps([r for r in rows if len(r) == 5]))
    return 0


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


class _Answers:
    """Answers read from the raw descriptor: each whole line stamped when it arrives."""

    def __init__(self, stream) -> None:
        self.fd = stream.fileno()
        os.set_blocking(self.fd, False)
        self.sel = selectors.DefaultSelector()
        self.sel.register(self.fd, selectors.EVENT_READ)
        self.rest = b""
        self.times: list[float] = []

    def wait(self, seconds: float) -> None:
        """Wait up to ``seconds`` for data; stamp every line that has come."""
        if not self.sel.select(max(seconds, 0.0)):
            return
        now = time.perf_counter()
        while True:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            if not chunk:
                break
            self.rest += chunk
        n = self.rest.count(b"\n")
        self.rest = self.rest[self.rest.rfind(b"\n") + 1 :] if n else self.rest
        self.times.extend([now] * n)


def _paced(scene, lines, particles, core, period=0.01, timeout=60.0, stamps=None):
    proc = _proc(scene, particles, core, stamps)
    proc.stdin.write("t,x,y\n" + lines[0] + "\n")
    proc.stdin.flush()
    proc.stdout.readline()  # started (imports, compiled kernels loaded); nothing buffered yet
    answers = _Answers(proc.stdout)
    sent: list[float] = []
    start = time.perf_counter()
    for k, line in enumerate(lines[1:]):
        due = start + k * period
        while (wait := due - time.perf_counter()) > 0:  # read what comes until the line's time
            answers.wait(wait)
        sent.append(time.perf_counter())
        proc.stdin.write(line + "\n")
        proc.stdin.flush()
    behind = len(sent) - len(answers.times)
    deadline = time.perf_counter() + timeout
    while len(answers.times) < len(sent) and time.perf_counter() < deadline:
        answers.wait(1.0)
    proc.stdin.close()
    proc.wait(60)
    got = answers.times[: len(sent)]
    return np.array(got) - np.array(sent[: len(got)]), behind, np.array(sent), np.array(got)


def _parts(sent, got, stamps: Path):
    """The lag of each line split at the child's stamps (ms): see the module docstring."""
    rows = np.array(json.loads(stamps.read_text()))[1:]  # line 0 answered before the pacing
    n = min(len(rows), len(sent), len(got))
    read, begin, end, written, flushed = rows[:n].T
    return {
        "pipe in": read - sent[:n],
        "parse": begin - read,
        "filter step": end - begin,
        "JSON": written - end,
        "write + flush": flushed - written,
        "pipe out + harness": got[:n] - flushed,
        "lag": got[:n] - sent[:n],
    }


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
    ap.add_argument("--no-parts", action="store_true", help="skip the stamped run")
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child(*args.child)
    frames = 300 if args.quick else args.frames
    rep, t, z = _recording(frames, args.seed)
    lines = [f"{a:.4f},{b:.6f},{c:.6f}" for a, (b, c) in zip(t, z, strict=True)]
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "SCENE.json"
        scene.write_text(json.dumps(SCENE))
        n, fps = _flood(scene, lines, args.particles, args.core)
        lags, behind, _, _ = _paced(scene, lines, args.particles, args.core)
        parts = None
        if not args.no_parts:
            stamps = Path(tmp) / "stamps.json"
            _, _, sent, got = _paced(scene, lines, args.particles, args.core, stamps=stamps)
            parts = _parts(sent, got, stamps)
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
    if parts is not None:
        print("stamped run, where the lag goes (ms):    p50      p95      max")
        for name, v in parts.items():
            q = [1000 * float(np.percentile(v, p)) for p in (50, 95, 100)]
            print(f"  {name:20s} {q[0]:8.2f} {q[1]:8.2f} {q[2]:8.2f}")
    met = fps >= 100 and p95 < 10.0 and len(lags) == frames - 1
    print(f"goal: keeps up with 100 frames/s on one core: {'met' if met else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
