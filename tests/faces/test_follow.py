"""``mirrorsim recognize --follow``: one JSON line per frame, answered before the next is read."""

from __future__ import annotations

import json
import os
import selectors
import subprocess
import sys

import numpy as np
import pytest

from mirrorsim.faces.stream import Follower, follow, parse_header
from mirrorsim.io import InputError
from mirrorsim.understand.repertoire import build_repertoire, simulate

SCENE = {
    "start": [0.0, 0.0],
    "targets": [
        {"id": "cup-A", "position": [-0.2, 0.4], "handle": "none"},
        {"id": "cup-B", "position": [0.2, 0.4], "handle": "none"},
    ],
}
REP = build_repertoire(SCENE)
T, _, Z = simulate(REP, REP.index("cup-B/approach-from-right"), 40, rng=np.random.default_rng(4))


def csv_lines():
    return ["t,x,y"] + [f"{t:.4f},{x:.6f},{y:.6f}" for t, (x, y) in zip(T, Z, strict=True)]


def run_follow(lines, seed=0):
    out = []
    f = Follower(REP, particles=300, rng=np.random.default_rng(seed))
    follow(f, iter(lines), out.append)
    return out


def test_follow_matches_a_whole_recognition_frame_by_frame():
    from mirrorsim.understand.filter import FilterConfig, recognize

    lines = csv_lines()
    frames = run_follow(lines)
    tz = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])  # as read
    cfg = FilterConfig(n_particles=300)
    whole = recognize(REP, tz[:, 1:], tz[:, 0], cfg, rng=np.random.default_rng(0))
    assert len(frames) == len(T)
    post = np.array([[f["posterior"][lab] for lab in REP.labels] for f in frames])
    # the same filter and the same random stream: the same posterior (to the rounding)
    np.testing.assert_allclose(post, whole.posterior, atol=1e-6)
    d = whole.decision
    assert d is not None
    k = d.frame
    assert all(f["decision"] is None for f in frames[:k])
    assert frames[k]["decision"] == d.to_json()
    assert frames[-1]["goal_decision"]["label"] == "cup-B"


def test_json_lines_and_csv_give_the_same_frames():
    lines = csv_lines()
    rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
    js = [json.dumps({"t": t, "x": x, "y": y}) for t, x, y in rows]
    a = run_follow(lines)
    b = run_follow(js)
    assert [f["frame"] for f in a] == [f["frame"] for f in b]
    for fa, fb in zip(a, b, strict=True):
        for lab in REP.labels:
            assert fa["posterior"][lab] == fb["posterior"][lab]


def test_bad_lines_get_an_error_line_and_the_stream_goes_on():
    lines = csv_lines()
    bad = lines[:5] + ["0.5,abc,0.1", "1,2", "", "0.01,0.1,0.1", "0.2,nan,0.1"] + lines[5:]
    out = run_follow(bad)
    errors = [o for o in out if "error" in o]
    assert [e["line"] for e in errors] == [6, 7, 9, 10]
    assert "field 'x'" in errors[0]["error"] and "expected 3 cells" in errors[1]["error"]
    assert "t must increase" in errors[2]["error"] and "finite" in errors[3]["error"]
    frames = [o for o in out if "error" not in o]
    assert len(frames) == len(T) and frames[-1]["frame"] == len(T) - 1
    js = run_follow(
        ['{"t": 0, "x": 0, "y": 0}', "[1]", '{"t": 1, "x": 0}', "{", '{"t": 2, "x": 1, "y": true}']
    )
    assert [o.get("line") for o in js] == [None, 2, 3, 4, 5]


@pytest.mark.parametrize(
    "header", ["time,x,y", "t,x", "t,x,y,w", "t,x,x,y", "hello"], ids=lambda h: h
)
def test_a_bad_header_is_an_input_error(header):
    with pytest.raises(InputError, match="line 1"):
        parse_header(header)
    with pytest.raises(InputError):
        run_follow([header, "0,0,0"])


def test_a_3d_scene_needs_z_in_the_header():
    scene3 = {
        "start": [0.0, 0.0, 0.0],
        "targets": [{"id": "c", "position": [0.2, 0.4, 0.0], "handle": "none"}],
    }
    f = Follower(build_repertoire(scene3), particles=50, rng=np.random.default_rng(0))
    with pytest.raises(InputError, match="z"):
        follow(f, iter(["t,x,y", "0,0,0"]), [].append)


def _cli(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "mirrorsim.cli", "recognize", "--follow", *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        bufsize=1,
        env={**os.environ, "NUMBA_NUM_THREADS": "1"},
    )


def _readline(proc, timeout):
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    ready = sel.select(timeout)
    sel.close()
    assert ready, "no answer line within the timeout"
    return proc.stdout.readline()


def test_the_command_answers_each_line_before_the_next_arrives(tmp_path):
    scene = tmp_path / "SCENE.json"
    scene.write_text(json.dumps(SCENE))
    proc = _cli("--scene", str(scene), "--particles", "200")
    try:
        proc.stdin.write("t,x,y\n")
        proc.stdin.flush()
        got = []
        for line in csv_lines()[1:12]:
            proc.stdin.write(line + "\n")
            proc.stdin.flush()  # the next line is written only once this one is answered
            got.append(json.loads(_readline(proc, 60)))
        proc.stdin.write("oops\n")
        proc.stdin.flush()
        err = json.loads(_readline(proc, 60))
        proc.stdin.close()
        assert proc.wait(60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert [g["frame"] for g in got] == list(range(11))
    assert err == {"line": 13, "error": "expected 3 cells (t,x,y), found 1"}


def test_the_command_exits_2_on_a_bad_header_and_on_clashing_options(tmp_path):
    scene = tmp_path / "SCENE.json"
    scene.write_text(json.dumps(SCENE))
    proc = _cli("--scene", str(scene))
    out, err = proc.communicate("time,x,y\n0,0,0\n", timeout=120)
    assert proc.returncode == 2 and "line 1" in err and out == ""
    proc = _cli("--scene", str(scene), "--out", str(tmp_path / "r.json"))
    _, err = proc.communicate("", timeout=120)
    assert proc.returncode == 2 and "--out" in err


def test_the_command_ends_quietly_when_the_reader_goes(tmp_path):
    scene = tmp_path / "SCENE.json"
    scene.write_text(json.dumps(SCENE))
    data = "\n".join(csv_lines()) + "\n"
    cmd = (
        f"{sys.executable} -m mirrorsim.cli recognize --follow --scene {scene} "
        "--particles 100 | head -n 2"
    )
    res = subprocess.run(cmd, shell=True, input=data, capture_output=True, text=True, timeout=120)
    lines = res.stdout.splitlines()
    assert len(lines) == 2 and json.loads(lines[1])["frame"] == 1
    assert "Traceback" not in res.stderr


def test_follow_reads_lazily():
    """``follow`` answers a line before it asks for the next (a generator shows the order)."""
    seen = []

    def lines():
        for line in csv_lines()[:4]:
            seen.append(("read", line))
            yield line

    f = Follower(REP, particles=50, rng=np.random.default_rng(0))
    follow(f, lines(), lambda r: seen.append(("emit", r["frame"])))
    kinds = [k for k, _ in seen]
    assert kinds == ["read", "read", "emit", "read", "emit", "read", "emit"]


def test_warm_up_changes_nothing_that_follows():
    """The throwaway filter of ``warm_up`` leaves a follower's frames as they were."""
    from mirrorsim.faces.stream import warm_up

    cold = run_follow(csv_lines())
    assert warm_up(REP, frames=30, particles=16) > 0
    assert run_follow(csv_lines()) == cold
    with pytest.raises(ValueError):
        warm_up(REP, frames=0)
