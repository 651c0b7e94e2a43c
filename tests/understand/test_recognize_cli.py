"""``mirrorsim recognize``: a good run writes RESULT.json and a plot; bad input exits 2
with the file and the row or field in the message."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mirrorsim import cli
from mirrorsim.understand.repertoire import build_repertoire, simulate

SCENE = {
    "start": [0.0, 0.0],
    "targets": [
        {"id": "cup-A", "position": [-0.2, 0.4], "handle": "none"},
        {"id": "cup-B", "position": [0.2, 0.4], "handle": "none"},
    ],
}


@pytest.fixture
def files(tmp_path):
    scene = tmp_path / "SCENE.json"
    scene.write_text(json.dumps(SCENE))
    rep = build_repertoire(SCENE)
    t, _, z = simulate(
        rep, rep.index("cup-B/approach-from-right"), 40, rng=np.random.default_rng(4)
    )
    obs = tmp_path / "OBS.csv"
    rows = "\n".join(
        f"{a:.4f},{b:.6f},{c:.6f}" for a, b, c in zip(t, z[:, 0], z[:, 1], strict=True)
    )
    obs.write_text("t,x,y\n" + rows + "\n")
    return scene, obs, tmp_path


def run(argv, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["mirrorsim", *argv])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    out = capsys.readouterr()
    return exc.value.code, out.out, flat(out.err)


def flat(text):
    """The message without whitespace: rich wraps long paths anywhere."""
    return "".join(text.split())


def has(needle, err):
    return flat(needle) in err


def test_recognize_writes_result_and_plot(files, capsys, monkeypatch):
    scene, obs, tmp = files
    code, out, _ = run(
        [
            "recognize",
            "--scene",
            str(scene),
            "--observations",
            str(obs),
            "--particles",
            "300",
            "--out",
            str(tmp / "RESULT.json"),
            "--plot",
            str(tmp / "fig.png"),
            "--seed",
            "1",
        ],
        capsys,
        monkeypatch,
    )
    assert code in (0, None)
    doc = json.loads((tmp / "RESULT.json").read_text())
    assert set(doc) == {
        "mirrorsim_version",
        "labels",
        "t",
        "posterior",
        "decision",
        "segments",
        "goal",
    }
    assert len(doc["labels"]) == 8 and len(doc["t"]) == 41
    goal = doc["goal"]
    assert goal["targets"] == ["cup-A", "cup-B"]
    assert np.asarray(goal["posterior"]).shape == (41, 2)
    assert goal["decision"]["label"] == "cup-B"
    assert goal["decision"]["frame"] <= doc["decision"]["frame"]  # the goal is known no later
    assert np.asarray(doc["posterior"]).shape == (41, 8)
    assert np.allclose(np.sum(doc["posterior"], axis=1), 1.0, atol=1e-5)
    assert doc["decision"]["label"] == "cup-B/approach-from-right"
    assert set(doc["decision"]) == {"label", "frame", "t"}
    assert all(set(s) == {"label", "start_t", "end_t"} for s in doc["segments"])
    assert (tmp / "fig.png").stat().st_size > 1000
    assert "decision: cup-B/approach-from-right" in out


def write(tmp, name, text):
    p = tmp / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("obs_text", "needle"),
    [
        ("t,x\n0,0\n", "missing column(s) y"),
        ("t,x,y\n0,0,0\n0.04,inf,0.1\n", "line 3, field 'x'"),
        ("t,x,y\n0,0,0\n0.04,0,0.1\n0.04,0,0.2\n", "line 4, field 't'"),
        ("t,x,y\n", "no data rows"),
        ("", "empty"),
        ("t,x,y\n0,0,0\n0.04,abc,0.1\n", "line 3, field 'x'"),
        ("t,x,y,z\n0,0,0,0\n", "3 coordinates"),
    ],
)
def test_bad_observations_exit_2_naming_file_and_row(files, capsys, monkeypatch, obs_text, needle):
    scene, _, tmp = files
    obs = write(tmp, "BAD.csv", obs_text)
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(obs)], capsys, monkeypatch
    )
    assert code == 2
    assert has("BAD.csv", err) and has(needle, err), err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("scene_doc", "needle"),
    [
        (dict(SCENE, prior={"targets": {"cup-Z": 0.5}}), "prior.targets.cup-Z"),
        ({"start": [0, 0], "targets": [{"id": "a", "position": "here"}]}, "targets[0].position"),
        ({"targets": []}, "field 'start'"),
        (dict(SCENE, actions=["approach-straight", "jump"]), "unknown action 'jump'"),
    ],
)
def test_bad_scenes_exit_2_naming_the_field(files, capsys, monkeypatch, scene_doc, needle):
    _, obs, tmp = files
    scene = write(tmp, "BADSCENE.json", json.dumps(scene_doc))
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(obs)], capsys, monkeypatch
    )
    assert code == 2
    assert has("BADSCENE.json", err) and has(needle, err), err


def test_invalid_json_names_the_line(files, capsys, monkeypatch):
    _, obs, tmp = files
    scene = write(tmp, "BROKEN.json", '{"start": [0, 0],\n "targets": [}\n')
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(obs)], capsys, monkeypatch
    )
    assert code == 2 and has("BROKEN.json, line 2", err)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--particles", "0"], "--particles"),
        (["--threshold", "1.5"], "--threshold"),
        (["--hold", "0"], "--hold"),
    ],
)
def test_bad_options_exit_2(files, capsys, monkeypatch, extra, needle):
    scene, obs, _ = files
    code, _, err = run(
        ["recognize", "--scene", str(scene), "--observations", str(obs), *extra],
        capsys,
        monkeypatch,
    )
    assert code == 2 and has(needle, err)


def test_exit_code_from_a_real_process(files):
    scene, _, tmp = files
    obs = write(tmp, "NAN.csv", "t,x,y\n0,0,0\n0.04,0,inf\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mirrorsim.cli",
            "recognize",
            "--scene",
            str(scene),
            "--observations",
            str(obs),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert has("NAN.csv, line 3, field 'y'", flat(proc.stderr))


def learned_doc(goal_b):
    """A REPERTOIRE.json document (format of mirrorsim.understand.learned) of two goals."""

    def model(label, target, goal):
        return {
            "label": label,
            "target": target,
            "action": "approach-straight",
            "goal": goal,
            "gain": 3.0,
            "max_speed": 0.6,
            "sigma_i": 0.3,
            "sigma_f": 0.003,
            "obstacle": None,
            "n_trials": 3,
            "n_frames": 100,
            "rms_residual": 0.1,
            "r2": 0.9,
        }

    return {
        "format": "mirrorsim-repertoire",
        "version": 1,
        "dim": 2,
        "dt": 0.04,
        "start": [0.0, 0.0],
        "start_std": 0.02,
        "sigma_o": 0.01,
        "models": [
            model("cup-A/approach-straight", "cup-A", [-0.2, 0.4]),
            model("cup-B/approach-straight", "cup-B", goal_b),
        ],
        "prior": {"cup-A/approach-straight": 0.5, "cup-B/approach-straight": 0.5},
        "source": {"demos": "DEMOS.csv", "trials": 6},
    }


def test_recognize_with_a_learned_repertoire(files, capsys, monkeypatch):
    _, obs, tmp = files
    path = write(tmp, "REPERTOIRE.json", json.dumps(learned_doc([0.2, 0.4])))
    out = tmp / "R.json"
    code, _, _ = run(
        ["recognize", "--repertoire", str(path), "--observations", str(obs), "--out", str(out)],
        capsys,
        monkeypatch,
    )
    assert code in (0, None)
    doc = json.loads(out.read_text())
    assert doc["labels"] == ["cup-A/approach-straight", "cup-B/approach-straight"]
    assert doc["decision"]["label"] == "cup-B/approach-straight"


def test_bad_learned_repertoire_exits_2(files, capsys, monkeypatch):
    _, obs, tmp = files
    bad = learned_doc([0.2, 0.4])
    bad["format"] = "something-else"
    path = write(tmp, "BADREP.json", json.dumps(bad))
    code, _, err = run(
        ["recognize", "--repertoire", str(path), "--observations", str(obs)], capsys, monkeypatch
    )
    assert code == 2 and has("BADREP.json", err) and has("format", err)


def test_the_quick_start_of_the_docs_runs(capsys):
    """docs/understanding.md must not drift from the code: its quick start is executed."""
    import re
    from pathlib import Path

    doc = Path(__file__).resolve().parents[2] / "docs" / "understanding.md"
    if not doc.is_file():
        pytest.skip("docs/understanding.md is not beside the tests")
    quick = re.findall(r"```python\n(.*?)```", doc.read_text(), re.S)[0]
    namespace: dict = {}
    exec(compile(quick, str(doc), "exec"), namespace)
    assert namespace["res"].decision.label == "cup-B/approach-straight"
    assert "cup-A/approach-from-left" in capsys.readouterr().out
