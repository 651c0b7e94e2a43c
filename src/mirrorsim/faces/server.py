"""``mirrorsim serve``: the page and its websocket protocol (one dialogue per session).

``GET /`` is the page (``page/index.html`` with its script and style under ``/page/``),
``GET /scene.png`` the scene image, and ``/ws`` the websocket of one session. A session
holds its own :class:`~mirrorsim.language.dialogue.DialogueState` (driven by
:func:`~mirrorsim.language.dialogue.respond`, the dialogue's one step function) and, while
a recording plays, its own :class:`~mirrorsim.faces.stream.Follower` (a particle filter
with its own random stream); the :class:`~mirrorsim.faces.world.World` they start from is
immutable, so no session sees another's state.

Protocol (JSON text messages; ``"id"``, a number or a string of at most 64 characters, is
optional and echoed in the answer)::

    server -> page   {"type": "welcome", "session": 3, "scene": {...}, "lexicon": [...],
                      "labels": [...], "targets": [...], "frames": 61, "source": "..."}
    page -> server   {"type": "say", "text": "grasp the red one", "pointing": {...}?, "id": 1}
    server -> page   {"type": "replies", "id": 1, "replies": [{"ask": ..., "points_at": ...}],
                      "pending": true}
    page -> server   {"type": "answer", "answer": "yes" | "no", "id": 2}
    server -> page   {"type": "replies", "id": 2, "replies": [{"act": "grasp", ...}], ...}
    page -> server   {"type": "voice", "on": true}  -> {"type": "voice", "on": .., "can_speak":
                      .., "can_hear": ..}; then each question and saying carries "audio", a
                      base64 16 kHz WAV of espeak-ng saying it
    page -> server   {"type": "hear", "wav": "<base64 16 kHz mono 16-bit WAV>"}
    server -> page   {"type": "replies", "heard": "grasp the red one", "replies": [...], ..}
                     (heard by PocketSphinx as an answer while a question is pending, else
                      as a command; a WAV at another rate is a protocol error saying so)
    page -> server   {"type": "play", "speed": 1.0}   (0 < speed <= 100; 0: as fast as it can)
    server -> page   {"type": "playing", "frames": 61}, then per frame
                     {"type": "frame", "frame": k, "t": .., "posterior": {...}, "decision": ..,
                      "goal": {...}, "goal_decision": ..}, then {"type": "played", ...}
    page -> server   {"type": "stop"}     -> {"type": "stopped"}
    page -> server   {"type": "state"}    -> {"type": "state", "pending": .., "last": .., ...}
    page -> server   {"type": "ping"}     -> {"type": "pong"}
    server -> page   {"type": "error", "error": "...", "id": ..}  (not the protocol: the
                      session goes on)

The dialogue's own complaints (an answer when no question is pending) are replies
``{"error": ...}`` inside ``"replies"``, as in ``mirrorsim dialogue --jsonl``.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import os
from importlib import resources
from typing import Any

import numpy as np
from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, Response

from mirrorsim.faces.world import World, lexicon_json, scene_json

__all__ = ["create_app", "Session", "MAX_MESSAGE", "MAX_TEXT", "PAGE_FILES"]

#: The largest message a session reads (characters), but for ``hear`` (its WAV in base64,
#: up to :data:`MAX_WAV`); a longer one is a protocol error.
MAX_MESSAGE = 16_384
#: The longest command text.
MAX_TEXT = 500
#: The files of the page (package data under ``mirrorsim/faces/page``) and their types.
PAGE_FILES = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}
_TYPES = ("say", "answer", "hear", "voice", "play", "stop", "state", "ping")
#: The largest WAV a ``hear`` message may carry (bytes): 30 s at 16 kHz, 16-bit.
MAX_WAV = 30 * 16_000 * 2 + 44


class ProtocolError(ValueError):
    """A message that is not the protocol (the session answers it and goes on)."""


def _page(name: str) -> str:
    return resources.files("mirrorsim.faces").joinpath("page", name).read_text("utf-8")


def _check_id(msg: dict[str, Any]) -> Any:
    mid = msg.get("id")
    if mid is None:
        return None
    if isinstance(mid, bool) or not isinstance(mid, int | float | str):
        raise ProtocolError('"id" must be a number or a string')
    if isinstance(mid, str) and len(mid) > 64:
        raise ProtocolError('"id" must be at most 64 characters')
    if isinstance(mid, float) and not math.isfinite(mid):
        raise ProtocolError('"id" must be finite')
    return mid


def parse_message(text: str) -> dict[str, Any]:
    """Validate one page message (see the module docstring).

    Raises
    ------
    ProtocolError
        Not JSON, not an object, an unknown ``type``, or a field of the wrong kind.
    """
    if len(text) > 4 * MAX_WAV // 3 + 200:
        raise ProtocolError(f"message too long: {len(text)} characters")
    try:
        msg = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"not JSON ({exc.msg} at character {exc.pos})") from None
    except RecursionError:
        raise ProtocolError("not JSON (nested too deep)") from None
    if not isinstance(msg, dict):
        raise ProtocolError('expected a JSON object such as {"type": "say", "text": "..."}')
    kind = msg.get("type")
    if kind not in _TYPES:
        raise ProtocolError(f'"type" must be one of {", ".join(_TYPES)}; found {kind!r}')
    if kind != "hear" and len(text) > MAX_MESSAGE:
        raise ProtocolError(f"message too long: {len(text)} characters, at most {MAX_MESSAGE}")
    _check_id(msg)
    if kind == "say":
        text_ = msg.get("text")
        if not isinstance(text_, str) or not text_.strip():
            raise ProtocolError('"say" needs "text", a non-empty string')
        if len(text_) > MAX_TEXT:
            raise ProtocolError(f'"text" too long: at most {MAX_TEXT} characters')
        pt = msg.get("pointing")
        if pt is not None:
            _check_pointing(pt)
    elif kind == "answer":
        ans = msg.get("answer")
        if not isinstance(ans, str) or ans.strip().lower() not in ("yes", "no"):
            raise ProtocolError('"answer" must be "yes" or "no"')
    elif kind == "hear":
        wav = msg.get("wav")
        if not isinstance(wav, str) or not wav:
            raise ProtocolError('"hear" needs "wav", a 16 kHz mono WAV in base64')
    elif kind == "voice":
        if not isinstance(msg.get("on"), bool):
            raise ProtocolError('"voice" needs "on": true or false')
    elif kind == "play":
        speed = msg.get("speed", 1.0)
        if (
            isinstance(speed, bool)
            or not isinstance(speed, int | float)
            or not (0 <= speed <= 100)
            or not math.isfinite(speed)
        ):
            raise ProtocolError('"speed" must be a number in [0, 100] (0: as fast as it can)')
    return msg


def _check_pointing(pt: Any) -> None:
    ok = isinstance(pt, dict) and all(
        isinstance(pt.get(k), list)
        and len(pt[k]) == 2
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in pt[k]
        )
        for k in ("origin", "direction")
    )
    if not ok:
        raise ProtocolError('"pointing" must be {"origin": [x, y], "direction": [dx, dy]}')


class Session:
    """One page's dialogue and recognition (all of its mutable state).

    Parameters
    ----------
    world : World
    number : int
        The session's number (seeds its filter with ``[world.seed, number]``).
    """

    def __init__(self, world: World, number: int) -> None:
        from mirrorsim.language.dialogue import DialogueState

        self.world = world
        self.number = number
        self.dialogue = DialogueState(world.language)
        self.held: list[int] = []
        self.voice = False

    def welcome(self) -> dict[str, Any]:
        rep = self.world.repertoire
        return {
            "type": "welcome",
            "session": self.number,
            "worker": os.getpid(),  # session numbers count per worker process
            "scene": scene_json(self.world),
            "lexicon": lexicon_json(self.world.language.lexicon),
            "labels": list(rep.labels),
            "targets": list(dict.fromkeys(t for t in rep.target if t is not None)),
            "frames": int(self.world.t.shape[0]),
            "source": self.world.source,
        }

    def dialogue_step(self, msg: dict[str, Any]) -> dict[str, Any]:
        """A ``say`` or ``answer`` message through the dialogue's step function."""
        from mirrorsim.language.dialogue import pointing_note, respond
        from mirrorsim.language.features import Pointing

        if msg["type"] == "say":
            message: dict[str, Any] = {"say": msg["text"]}
            if msg.get("pointing") is not None:
                message["pointing"] = msg["pointing"]
                try:
                    p = Pointing.make(msg["pointing"]["origin"], msg["pointing"]["direction"])
                except ValueError as exc:
                    raise ProtocolError(f"bad pointing: {exc}") from None
                far = pointing_note(p, self.world.size)
                if far is not None:
                    raise ProtocolError(far)
        else:
            message = {"answer": msg["answer"].strip().lower()}
        self.dialogue, replies = respond(self.dialogue, message)
        for r in replies:
            if r.get("act") == "grasp" and self.dialogue.last is not None:
                self.held.append(int(self.dialogue.last))
        return {
            "type": "replies",
            "replies": replies,
            "pending": self.dialogue.pending is not None,
        }

    def state(self) -> dict[str, Any]:
        d = self.dialogue
        return {
            "type": "state",
            "session": self.number,
            "pending": None
            if d.pending is None
            else {"verb": d.pending.verb, "candidates": [c.index for c in d.pending.candidates]},
            "last": d.last,
            "held": list(self.held),
            "teaching": None if d.teaching is None else d.teaching.word,
        }

    def follower(self):  # noqa: ANN201 - Follower
        from mirrorsim.faces.stream import Follower

        rng = np.random.default_rng([self.world.seed, self.number])
        return Follower(self.world.repertoire, particles=self.world.particles, rng=rng)


class _Voice:
    """The page's voice, shared by the sessions but holding none of their state.

    espeak-ng runs as a subprocess per reply; the PocketSphinx decoder is made at the first
    ``hear`` and used under a lock (one utterance at a time; it keeps nothing between them).
    """

    def __init__(self, world: World) -> None:
        import importlib.util
        import threading

        from mirrorsim.faces.speech import espeak_path

        self.world = world
        self.can_speak = espeak_path() is not None
        self.can_hear = importlib.util.find_spec("pocketsphinx") is not None
        self._hearing: Any = None
        self._lock = threading.Lock()

    def hear(self, wav_b64: str, expect: str) -> str:
        """The words in a base64 WAV (thread-safe). Raises ProtocolError for a bad WAV."""
        import base64
        import binascii

        from mirrorsim.faces.speech import Hearing
        from mirrorsim.io import InputError

        if not self.can_hear:
            raise ProtocolError("this server cannot hear: pocketsphinx is not installed")
        try:
            data = base64.b64decode(wav_b64, validate=True)
        except (binascii.Error, ValueError):
            raise ProtocolError('"wav" is not base64') from None
        with self._lock:
            if self._hearing is None:
                self._hearing = Hearing(self.world.language.lexicon)
            try:
                return self._hearing.hear(data, name="the WAV", expect=expect)
            except InputError as exc:
                raise ProtocolError(str(exc)) from None

    async def add_audio(self, replies: list[dict[str, Any]]) -> None:
        """Add ``"audio"`` (a base64 WAV of espeak-ng saying it) to questions and sayings."""
        import base64

        from mirrorsim.faces.speech import speak

        for r in replies:
            text = r.get("ask") or r.get("say")
            if text:
                try:
                    wav = await asyncio.to_thread(speak, str(text))
                except RuntimeError:
                    continue
                r["audio"] = base64.b64encode(wav).decode("ascii")


def create_app(world: World) -> FastAPI:
    """The FastAPI application serving ``world`` (see the module docstring).

    FastAPI reads the handlers' annotations by name, so ``WebSocket`` is imported at the
    module's top.
    """
    app = FastAPI(title="mirrorsim faces", docs_url=None, redoc_url=None, openapi_url=None)
    numbers = itertools.count(1)
    voice = _Voice(world)
    pages = {name: _page(name) for name in PAGE_FILES}

    @app.get("/")
    def index() -> HTMLResponse:
        return HTMLResponse(pages["index.html"])

    @app.get("/page/{name}")
    def page(name: str) -> Response:
        if name not in pages:
            return Response("not found", status_code=404, media_type="text/plain")
        return Response(pages[name], media_type=PAGE_FILES[name])

    @app.get("/scene.png")
    def scene_png() -> Response:
        return Response(world.png, media_type="image/png")

    @app.websocket("/ws")
    async def websocket(ws: WebSocket) -> None:
        await ws.accept()
        session = Session(world, next(numbers))
        lock = asyncio.Lock()
        playing: asyncio.Task | None = None

        async def send(obj: dict[str, Any]) -> None:
            async with lock:
                await ws.send_text(json.dumps(obj))

        async def play(speed: float, mid: Any) -> None:
            follower = session.follower()
            t, z = world.t, world.z
            await send({"type": "playing", "id": mid, "frames": int(t.shape[0])})
            report: dict[str, Any] = {}
            for k in range(t.shape[0]):
                if k and speed > 0:
                    await asyncio.sleep(float(t[k] - t[k - 1]) / speed)
                else:
                    await asyncio.sleep(0)
                report = follower.step(float(t[k]), z[k])
                await send({"type": "frame", **report})
            await send(
                {
                    "type": "played",
                    "id": mid,
                    "decision": report.get("decision"),
                    "goal_decision": report.get("goal_decision"),
                }
            )

        async def hear(wav: str) -> dict[str, Any]:
            expect = "answer" if session.dialogue.pending is not None else "command"
            heard = await asyncio.to_thread(voice.hear, wav, expect)
            if not heard:
                out: dict[str, Any] = {
                    "type": "replies",
                    "replies": [{"say": "I did not catch that. Please say it again."}],
                    "pending": session.dialogue.pending is not None,
                }
            elif expect == "answer":
                out = session.dialogue_step({"type": "answer", "answer": heard})
            else:
                out = session.dialogue_step({"type": "say", "text": heard})
            out["heard"] = heard
            if session.voice:
                await voice.add_audio(out["replies"])
            return out

        await send(session.welcome())
        try:
            while True:
                raw = await ws.receive()
                if raw["type"] == "websocket.disconnect":
                    break
                mid = None
                try:
                    if raw.get("text") is None:
                        raise ProtocolError("expected a text message holding JSON, found binary")
                    msg = parse_message(raw["text"])
                    mid = msg.get("id")
                    kind = msg["type"]
                    if kind == "hear":
                        out = await hear(msg["wav"])
                    elif kind in ("say", "answer"):
                        out = session.dialogue_step(msg)
                        if session.voice:
                            await voice.add_audio(out["replies"])
                    elif kind == "voice":
                        session.voice = bool(msg["on"]) and voice.can_speak
                        out = {
                            "type": "voice",
                            "on": session.voice,
                            "can_speak": voice.can_speak,
                            "can_hear": voice.can_hear,
                        }
                    elif kind == "play":
                        if playing is not None and not playing.done():
                            playing.cancel()
                        playing = asyncio.create_task(play(float(msg.get("speed", 1.0)), mid))
                        continue
                    elif kind == "stop":
                        if playing is not None:
                            playing.cancel()
                        out = {"type": "stopped"}
                    elif kind == "state":
                        out = session.state()
                    else:
                        out = {"type": "pong"}
                except ProtocolError as exc:
                    out = {"type": "error", "error": str(exc)}
                if mid is not None:
                    out["id"] = mid
                await send(out)
        except WebSocketDisconnect:
            pass
        finally:
            if playing is not None:
                playing.cancel()

    return app


#: The environment variable through which ``mirrorsim serve --workers N`` tells each worker
#: process which world to load (JSON of :func:`~mirrorsim.faces.world.load_world`'s arguments).
WORLD_ENV = "MIRRORSIM_FACES_WORLD"


def app_from_env() -> FastAPI:
    """The app of one worker process of ``mirrorsim serve --workers N`` (a uvicorn factory).

    Each worker loads its own world and holds its own sessions (a websocket stays with the
    worker that accepted it).
    """
    from pathlib import Path

    from mirrorsim.faces.world import load_world

    spec = json.loads(os.environ.get(WORLD_ENV, "{}"))
    for key in ("lexicon", "image", "scene", "observations"):
        if spec.get(key) is not None:
            spec[key] = Path(spec[key])
    return create_app(load_world(**spec))
