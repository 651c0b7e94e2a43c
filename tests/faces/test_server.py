"""``mirrorsim serve``: the page's files, the websocket protocol, isolation and a bounded load."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

with warnings.catch_warnings():  # starlette's note about httpx, not about this code
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from mirrorsim.faces.world import DEMO_LAYOUT

XY = {f"{c} {k}": np.array(xy) for k, c, xy in DEMO_LAYOUT}


def near(point, name, tol=4.0):
    return float(np.hypot(*(np.asarray(point, dtype=float) - XY[name]))) < tol


@pytest.fixture
def client(app):
    return TestClient(app)


def talk(ws, msg):
    ws.send_text(msg if isinstance(msg, str) else json.dumps(msg))
    return ws.receive_json()


def test_page_and_image_are_served(client, world):
    page = client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    for element in ('id="scene-image"', 'id="overlay"', 'id="command"', 'id="yes"', 'id="bars"'):
        assert element in page.text
    js = client.get("/page/app.js")
    assert js.status_code == 200 and "new WebSocket" in js.text
    assert client.get("/page/style.css").status_code == 200
    assert client.get("/page/../cli.py").status_code == 404
    assert client.get("/page/secret.txt").status_code == 404
    png = client.get("/scene.png")
    assert png.headers["content-type"] == "image/png" and png.content == world.png


def test_welcome_shows_scene_lexicon_and_labels(client, world):
    with client.websocket_connect("/ws") as ws:
        hello = ws.receive_json()
    assert hello["type"] == "welcome"
    objs = hello["scene"]["objects"]
    assert len(objs) == len(DEMO_LAYOUT)
    for o in objs:  # each object outlined around its centre and named by the lexicon
        pts = np.array(o["outline"])
        assert pts.shape[1] == 2 and len(pts) >= 16
        np.testing.assert_allclose(pts.mean(axis=0), o["centroid"], atol=6.0)
        assert o["name"].startswith("the ")
    names = {o["name"] for o in objs}
    assert {"the red circle", "the blue square", "the yellow triangle"} <= names
    lex = {e["word"]: e for e in hello["lexicon"]}
    assert lex["red"]["channel"] == "colour" and lex["red"]["swatch"].startswith("#")
    r, g, b = (int(lex["red"]["swatch"][i : i + 2], 16) for i in (1, 3, 5))
    assert r > 2 * g and r > 2 * b
    assert lex["circle"]["channel"] == "shape" and len(lex["circle"]["outline"]) >= 16
    assert hello["labels"] == list(world.repertoire.labels)
    assert hello["frames"] == world.t.shape[0]


def test_clear_command_acts_and_vague_one_asks(client):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        r = talk(ws, {"type": "say", "text": "point at the blue square", "id": 1})
        assert r["id"] == 1 and r["pending"] is False
        assert r["replies"][-1]["act"] == "point" and near(
            r["replies"][-1]["target"], "blue square"
        )
        r = talk(ws, {"type": "say", "text": "grasp the red one", "id": "two"})
        assert r["id"] == "two" and r["pending"] is True
        ask = r["replies"][-1]
        assert "ask" in ask and ask["points_at"]
        first = ask["points_at"]
        r = talk(ws, {"type": "answer", "answer": "no", "id": 3})
        assert r["pending"] is False
        act = r["replies"][-1]
        assert act["act"] == "grasp" and act["target"] != first
        assert near(act["target"], "red circle") or near(act["target"], "red square")
        state = talk(ws, {"type": "state"})
        assert state["held"] and state["pending"] is None


BAD = [
    ("not json", "not JSON"),
    ("[1, 2]", "JSON object"),
    ('{"type": "dance"}', '"type" must be one of'),
    ('{"text": "point at the red circle"}', '"type" must be one of'),
    ('{"type": "say"}', "non-empty string"),
    ('{"type": "say", "text": "   "}', "non-empty string"),
    ('{"type": "say", "text": 5}', "non-empty string"),
    ('{"type": "say", "text": "point at it", "pointing": [1, 2]}', '"pointing" must be'),
    (
        '{"type": "say", "text": "x", "pointing": {"origin": [0, 0], "direction": [0, 0]}}',
        "pointing",
    ),
    (
        '{"type": "say", "text": "x", "pointing": {"origin": [1e6, 0], "direction": [1, 0]}}',
        "far outside",
    ),
    ('{"type": "answer", "answer": "maybe"}', '"yes" or "no"'),
    ('{"type": "play", "speed": -1}', '"speed"'),
    ('{"type": "play", "speed": true}', '"speed"'),
    ('{"type": "ping", "id": {"a": 1}}', '"id"'),
    ('{"type": "ping", "id": "' + "x" * 65 + '"}', '"id"'),
    ('{"type": "say", "text": "' + "a" * 600 + '"}', "too long"),
    ("[" * 5000 + "]" * 5000, "not JSON"),
    ("x" * 20000, "not JSON"),
    ('{"type": "ping", "pad": "' + "x" * 20000 + '"}', "too long"),
    ("x" * 1_400_000, "too long"),
    ('{"type": "hear"}', '"wav"'),
    ('{"type": "hear", "wav": "not base64!"}', "not base64"),
    ('{"type": "voice"}', '"on"'),
]


def test_every_bad_message_gets_a_protocol_error_and_the_session_goes_on(client):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        for text, why in BAD:
            r = talk(ws, text)
            assert r["type"] == "error" and why in r["error"], (text[:60], r)
        ws.send_bytes(b"\x00\x01")
        r = ws.receive_json()
        assert r["type"] == "error" and "binary" in r["error"]
        assert talk(ws, {"type": "ping", "id": 9}) == {"type": "pong", "id": 9}
        # the dialogue's own complaint (an answer with no question pending) is a reply
        r = talk(ws, {"type": "answer", "answer": "yes"})
        assert r["type"] == "replies" and "no question is pending" in r["replies"][0]["error"]
        r = talk(ws, {"type": "say", "text": "point at the red circle"})
        assert near(r["replies"][-1]["target"], "red circle")


def test_sessions_do_not_see_each_others_state(client):
    with client.websocket_connect("/ws") as a, client.websocket_connect("/ws") as b:
        na, nb = a.receive_json()["session"], b.receive_json()["session"]
        assert na != nb
        ra = talk(a, {"type": "say", "text": "grasp the red one"})
        assert ra["pending"] is True
        sb = talk(b, {"type": "state"})
        assert sb["pending"] is None and sb["held"] == [] and sb["session"] == nb
        # b's answer is not taken as a's: b has no question pending
        rb = talk(b, {"type": "answer", "answer": "yes"})
        assert "no question is pending" in rb["replies"][0]["error"]
        assert talk(a, {"type": "state"})["pending"] is not None
        rb = talk(b, {"type": "say", "text": "take the green circle"})
        assert rb["replies"][-1]["act"] == "grasp"
        ra = talk(a, {"type": "answer", "answer": "yes"})
        assert ra["replies"][-1]["act"] == "grasp"
        held_a, held_b = talk(a, {"type": "state"})["held"], talk(b, {"type": "state"})["held"]
        assert len(held_a) == 1 and len(held_b) == 1 and held_a != held_b


def _play(ws, speed=0):
    ws.send_text(json.dumps({"type": "play", "speed": speed, "id": "p"}))
    frames, end = [], None
    for _ in range(10_000):
        m = ws.receive_json()
        if m["type"] == "frame":
            frames.append(m)
        elif m["type"] == "played":
            end = m
            break
    return frames, end


def test_play_streams_a_posterior_per_frame_and_decides(client, world):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        frames, end = _play(ws)
    assert len(frames) == world.t.shape[0]
    assert [f["frame"] for f in frames] == list(range(len(frames)))
    for f in frames:
        assert set(f["posterior"]) == set(world.repertoire.labels)
        assert abs(sum(f["posterior"].values()) - 1.0) < 1e-4
    # the demo partner reaches for cup-B; the goal is decided, and stays decided
    assert end["goal_decision"]["label"] == "cup-B"
    k = end["goal_decision"]["frame"]
    assert all(f["goal_decision"] is None for f in frames[:k])
    assert all(f["goal_decision"] == end["goal_decision"] for f in frames[k:])


def test_two_sessions_play_with_their_own_filters(client):
    with client.websocket_connect("/ws") as a, client.websocket_connect("/ws") as b:
        a.receive_json(), b.receive_json()
        fa, _ = _play(a)
        fb, _ = _play(b)
    # own random streams: the posteriors differ somewhere, the frame count does not
    assert len(fa) == len(fb)
    assert any(x["posterior"] != y["posterior"] for x, y in zip(fa, fb, strict=True))


def test_a_bounded_load_on_loopback_is_answered_in_full(app):
    from mirrorsim.faces.load import run_load, serve_in_thread

    with serve_in_thread(app) as address:
        assert address.startswith("127.0.0.1:")
        res = run_load(address, sessions=8, messages=10, timeout=20.0)
    assert res.sent == res.answered == 80 and res.errors == 0
    assert len(set(res.sessions)) == 8
    assert np.all(res.latencies > 0)


def test_the_load_refuses_other_addresses():
    from mirrorsim.faces.load import run_load

    with pytest.raises(ValueError, match="loopback"):
        run_load("10.0.0.1:80", sessions=1, messages=1)


def test_voice_and_hearing_over_the_websocket(client):
    import base64
    import io
    import wave

    from mirrorsim.faces import speech

    if speech.espeak_path() is None:
        pytest.skip("espeak-ng is not installed (apt-get install espeak-ng)")
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        v = talk(ws, {"type": "voice", "on": True})
        assert v["on"] is True and v["can_hear"] is True
        wav = speech.speak("grasp the red one", voice="en-us+f2")
        r = talk(ws, {"type": "hear", "wav": base64.b64encode(wav).decode()})
        assert r["heard"] == "grasp the red one" and r["pending"] is True
        ask = r["replies"][-1]
        assert "ask" in ask
        with wave.open(io.BytesIO(base64.b64decode(ask["audio"]))) as w:  # the question, said
            assert w.getframerate() == 16000 and w.getnframes() > 8000
        r = talk(ws, {"type": "hear", "wav": base64.b64encode(speech.speak("yes")).decode()})
        assert r["heard"] == "yes" and r["replies"][-1]["act"] == "grasp"
        buf = io.BytesIO()
        with wave.open(buf, "wb") as w:
            w.setnchannels(1), w.setsampwidth(2), w.setframerate(44100)
            w.writeframes(bytes(8820))
        r = talk(ws, {"type": "hear", "wav": base64.b64encode(buf.getvalue()).decode()})
        assert r["type"] == "error" and "44100 Hz" in r["error"] and "16000 Hz" in r["error"]
        assert talk(ws, {"type": "voice", "on": False})["on"] is False
        r = talk(ws, {"type": "say", "text": "point at the blue square"})
        assert all("audio" not in x for x in r["replies"])
