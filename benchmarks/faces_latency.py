"""The page's answers under load (issue 13): 20 websocket sessions x 50 messages on 127.0.0.1.

    python benchmarks/faces_latency.py [--quick] [--sessions 20] [--messages 50] [--think 0.5]

* mirrorsim serve: the command as a person runs it (``mirrorsim serve --seed S`` on the demo
  world, in its own process on a free port of 127.0.0.1). Each session sends commands from
  :data:`mirrorsim.faces.load.COMMANDS` one after the other (and the answer when the robot
  asks); the latency is the time from sending a message to its answer.
* in-process: the same app (:func:`mirrorsim.faces.server.create_app`) served by uvicorn in
  a thread of this process, as the tests do: the 20 clients and the server then share one
  interpreter lock (the earlier measurements were of this row only; it was not the slower
  row in every run, so sharing the lock is not what set their p95).
* mirrorsim xN: ``mirrorsim serve --workers N`` in a subprocess (N uvicorn worker processes,
  each with its own sessions), so the sessions' commands use both cores.
* peer "bare echo": the same stack (FastAPI, uvicorn, websockets, the same client) with a
  handler that parses the message and answers at once: the floor the stack itself sets.

Two loads: back to back (every session sends its next message as soon as it has its answer:
all 20 always waiting, the hardest load) and paced (``--think`` seconds between an answer
and the next message, as a person who reads the answer and types). Also the dialogue's own
time per command (:func:`mirrorsim.language.dialogue.respond`, no network), which bounds the
back-to-back latency from below: 20 waiting sessions on one event loop wait for each other.

Goal (issue 13): p95 < 200 ms with 20 sessions, every message answered. Wall times on a
shared 2-core machine: other processes' load shows in them.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from contextlib import contextmanager

from fastapi import FastAPI, WebSocket  # at the top: FastAPI reads annotations by name


def _echo_app():
    app = FastAPI()

    @app.websocket("/ws")
    async def ws_echo(ws: WebSocket) -> None:
        await ws.accept()
        await ws.send_text(json.dumps({"type": "welcome", "session": id(ws)}))
        while True:
            raw = await ws.receive()
            if raw["type"] == "websocket.disconnect":
                break
            msg = json.loads(raw["text"])
            await ws.send_text(json.dumps({"type": "replies", "id": msg.get("id"), "replies": []}))

    return app


def _cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) of a process and all its descendants, from /proc."""
    tick = os.sysconf("SC_CLK_TCK")
    stats = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    family, total = {pid}, 0.0
    for _ in range(4):  # uvicorn's workers are children of the supervisor: two levels deep
        family |= {p for p, (ppid, _) in stats.items() if ppid in family}
    for p in family:
        total += stats.get(p, (0, 0.0))[1]
    return total


@contextmanager
def _served_by_workers(workers: int, seed: int, timeout: float = 120.0):
    """``mirrorsim serve --workers N`` in a subprocess on a free port of 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "mirrorsim.cli", "serve", "--host", "127.0.0.1"]
    cmd += ["--port", str(port), "--workers", str(workers), "--seed", str(seed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("mirrorsim serve --workers did not start") from None
                time.sleep(0.2)
        yield f"127.0.0.1:{port}", proc.pid
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()


def _respond_ms(world, repeats: int) -> tuple[float, float]:
    """The dialogue's wall and CPU milliseconds per command (``respond``, no network)."""
    from mirrorsim.faces.load import COMMANDS
    from mirrorsim.language.dialogue import DialogueState, respond

    state = DialogueState(world.language)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(repeats):
        for c in COMMANDS:
            respond(state, {"say": c})
    n = repeats * len(COMMANDS)
    return 1000 * (time.perf_counter() - t0) / n, 1000 * (time.process_time() - c0) / n


def _row(name, res, cpu=None):
    return {
        "cpu_ms_per_message": None if cpu is None else round(1000 * cpu / max(res.answered, 1), 2),
        "name": name,
        "sent": res.sent,
        "answered": res.answered,
        "errors": res.errors,
        "p50_ms": round(1000 * res.percentile(50), 1),
        "p95_ms": round(1000 * res.percentile(95), 1),
        "max_ms": round(1000 * float(res.latencies.max()), 1),
        "seconds": round(res.seconds, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 sessions x 10 messages")
    ap.add_argument("--sessions", type=int, default=20)
    ap.add_argument("--messages", type=int, default=50)
    ap.add_argument("--think", type=float, default=0.5, help="seconds between messages, paced")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the extra row")
    ap.add_argument("--json", action="store_true", help="print the table as JSON")
    ap.add_argument("--only", help="servers to run, comma-separated (the bare echo always)")
    args = ap.parse_args(argv)
    if args.quick:
        args.messages = 10

    from mirrorsim.faces.load import run_load, serve_in_thread
    from mirrorsim.faces.server import create_app
    from mirrorsim.faces.world import demo_world

    world = demo_world(args.seed)
    per_command = _respond_ms(world, 3 if args.quick else 10)
    rows = []
    servers = [
        ("mirrorsim serve", lambda: _served_by_workers(1, args.seed)),
        ("in-process", lambda: serve_in_thread(create_app(world))),
        (f"mirrorsim x{args.workers}", lambda: _served_by_workers(args.workers, args.seed)),
        ("bare echo", lambda: serve_in_thread(_echo_app())),
    ]
    if args.only:
        servers = [s for s in servers if s[0] in args.only.split(",") or s[0] == "bare echo"]
    for name, served in servers:
        with served() as where:
            address, pid = where if isinstance(where, tuple) else (where, None)
            run_load(address, sessions=2, messages=3)  # warm up (numba, imports)
            for load, think in (("back to back", 0.0), (f"paced {args.think:g} s", args.think)):
                cpu0 = None if pid is None else _cpu_seconds(pid)
                res = run_load(address, sessions=args.sessions, messages=args.messages, think=think)
                cpu = None if pid is None else _cpu_seconds(pid) - cpu0
                rows.append({"load": load, **_row(name, res, cpu)})
    if args.json:
        print(json.dumps({"respond_ms": per_command, "rows": rows}))
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"load average {load} on {os.cpu_count()} cores")
    print(
        f"dialogue alone: {per_command[0]:.1f} ms per command, {per_command[1]:.2f} ms of CPU "
        "(respond, no network)"
    )
    print(f"{args.sessions} sessions x {args.messages} messages on 127.0.0.1")
    print(
        f"{'server':16s} {'load':14s} {'answered':>9s} {'p50 ms':>8s} {'p95 ms':>8s} "
        f"{'max ms':>8s} {'server CPU ms/msg':>18s}"
    )
    for r in rows:
        cpu = r["cpu_ms_per_message"]
        print(
            f"{r['name']:16s} {r['load']:14s} {r['answered']:>4d}/{r['sent']:<4d} "
            f"{r['p50_ms']:8.1f} {r['p95_ms']:8.1f} {r['max_ms']:8.1f} "
            f"{'-' if cpu is None else f'{cpu:.2f}':>18s}"
        )
    peer = {r["load"]: r for r in rows if r["name"] == "bare echo"}
    for r in rows:
        if r["name"] == "bare echo":
            continue
        ratio = r["p95_ms"] / max(peer[r["load"]]["p95_ms"], 1e-3)
        met = r["p95_ms"] < 200 and r["answered"] == r["sent"]
        print(
            f"{r['name']}, {r['load']}: p95 {r['p95_ms']:.1f} ms = {ratio:.1f} x the bare "
            f"echo's; goal p95 < 200 ms, all answered: {'met' if met else 'NOT met'}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
