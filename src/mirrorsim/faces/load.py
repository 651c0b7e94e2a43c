"""A bounded load on ``mirrorsim serve`` over 127.0.0.1: sessions at once, latency per answer.

Used by ``benchmarks/faces_latency.py`` and ``tests/faces``. :func:`serve_in_thread` starts
uvicorn on a socket bound to ``127.0.0.1`` (a free port) in a thread; :func:`run_load` opens
``sessions`` websockets at once, each sending ``messages`` messages one after the other
(commands, and the answer when the robot asks), and times each until its answer (the reply
whose ``id`` is the message's) arrives. Every loop is bounded in count and by ``timeout``.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np

__all__ = ["LoadResult", "serve_in_thread", "run_load", "COMMANDS"]

#: The commands of the load: clear ones (the robot acts) and vague ones (it asks).
COMMANDS: tuple[str, ...] = (
    "point at the red circle",
    "grasp the red one",
    "point at the blue square",
    "show me the square left of the yellow triangle",
    "point at the circle",
    "take the green circle",
    "point at the square",
)


class LoadResult(NamedTuple):
    """What :func:`run_load` measured.

    Attributes
    ----------
    latencies : ndarray, shape (n,)
        Seconds from sending each message to its answer.
    sent, answered, errors : int
        Messages sent, answered with their id, answered with a protocol error.
    sessions : tuple of int
        The session number each websocket was given (all different when isolated).
    seconds : float
        Wall time of the whole load.
    """

    latencies: np.ndarray
    sent: int
    answered: int
    errors: int
    sessions: tuple[int, ...]
    seconds: float

    def percentile(self, q: float) -> float:
        return float(np.percentile(self.latencies, q)) if self.latencies.size else float("nan")


@contextmanager
def serve_in_thread(app: Any, *, timeout: float = 20.0) -> Iterator[str]:
    """Serve ``app`` on 127.0.0.1 at a free port in a thread; yields ``"127.0.0.1:PORT"``."""
    import uvicorn

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    config = uvicorn.Config(app, log_level="warning", ws="websockets", lifespan="off")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            server.should_exit = True
            raise RuntimeError("the server did not start")
        time.sleep(0.02)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout)
        sock.close()


async def _session(
    address: str,
    messages: int,
    commands: Sequence[str],
    offset: int,
    timeout: float,
    think: float,
) -> tuple[list[float], int, int, int, int]:
    from websockets.asyncio.client import connect

    lat: list[float] = []
    errors = 0
    pending = False
    async with connect(f"ws://{address}/ws", max_size=2**22, open_timeout=timeout) as ws:
        welcome = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        for k in range(messages):
            if think > 0 and k:
                await asyncio.sleep(think)
            if pending:
                msg: dict[str, Any] = {"type": "answer", "answer": "yes" if k % 2 else "no"}
            else:
                msg = {"type": "say", "text": commands[(offset + k) % len(commands)]}
            msg["id"] = k
            t0 = time.perf_counter()
            await ws.send(json.dumps(msg))
            while True:
                reply = json.loads(await asyncio.wait_for(ws.recv(), timeout))
                if reply.get("id") == k:
                    break
            lat.append(time.perf_counter() - t0)
            errors += reply["type"] == "error"
            pending = bool(reply.get("pending"))
    return lat, messages, len(lat), errors, int(welcome["session"])


async def _load(address, sessions, messages, commands, timeout, think):
    return await asyncio.wait_for(
        asyncio.gather(
            *(_session(address, messages, commands, i, timeout, think) for i in range(sessions))
        ),
        timeout * 4 + think * messages,
    )


def run_load(
    address: str,
    *,
    sessions: int = 20,
    messages: int = 50,
    commands: Sequence[str] = COMMANDS,
    timeout: float = 30.0,
    think: float = 0.0,
) -> LoadResult:
    """``sessions`` websockets at once, ``messages`` each (see the module docstring).

    ``think`` seconds pass between an answer and the session's next message (0: back to
    back, every session always waiting, the hardest load; a person typing takes seconds).

    Raises
    ------
    TimeoutError
        An answer took longer than ``timeout`` s, or the whole load longer than 4 times it
        (plus the thinking).
    """
    if not address.startswith(("127.", "localhost")):
        raise ValueError(f"the load goes to this machine's loopback only, not {address}")
    t0 = time.perf_counter()
    results = asyncio.run(_load(address, sessions, messages, commands, timeout, think))
    seconds = time.perf_counter() - t0
    lat = np.array([v for r in results for v in r[0]])
    return LoadResult(
        lat,
        sum(r[1] for r in results),
        sum(r[2] for r in results),
        sum(r[3] for r in results),
        tuple(r[4] for r in results),
        seconds,
    )
