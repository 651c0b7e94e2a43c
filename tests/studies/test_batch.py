"""Batch recognition on the studies' executor equals `mirrorsim recognize`, file by file."""

from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest

from mirrorsim.io import InputError, atomic_write_json
from mirrorsim.sim.demonstrator import APPROACHES, reach, write_observations
from mirrorsim.sim.tabletop import simple_scene
from mirrorsim.studies.batch import recognize_batch

N_REC = 4


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Four reaches on one scene, its SCENE.json, and a folder holding them."""
    root = tmp_path_factory.mktemp("batch")
    rng = np.random.default_rng(11)
    scene = simple_scene(rng)
    atomic_write_json(root / "scene.json", scene.to_dict())
    obs = root / "obs"
    obs.mkdir()
    labels = {}
    for k in range(N_REC):
        target = scene.targets[k % len(scene.targets)]
        rec = reach(scene, f"{target.id}/{APPROACHES[k % len(APPROACHES)]}", rng, kind="simple")
        write_observations(obs / f"rec{k}.csv", rec)
        labels[f"rec{k}.csv"] = rec.label
    return root, labels


def _run_cli(monkeypatch, argv):
    from mirrorsim.cli import main

    monkeypatch.setattr(sys, "argv", ["mirrorsim", *argv])
    try:
        main()
    except SystemExit as exc:
        return exc.code
    return 0


def test_batch_equals_single_runs_and_resumes(recordings, tmp_path, monkeypatch):
    root, _ = recordings
    monkeypatch.setenv("MIRRORSIM_PROGRESS", "0")
    out = tmp_path / "res"
    summary = recognize_batch(
        root / "obs", out, scene=root / "scene.json", particles=200, seed=3, serial=True
    )
    assert summary.done == N_REC and summary.resumed == 0 and not summary.errors
    for k in (0, 2):
        single = tmp_path / f"single{k}.json"
        code = _run_cli(
            monkeypatch,
            [
                "recognize",
                "--scene",
                str(root / "scene.json"),
                "--observations",
                str(root / "obs" / f"rec{k}.csv"),
                "--particles",
                "200",
                "--seed",
                "3",
                "--out",
                str(single),
            ],
        )
        assert code == 0
        a = json.loads(single.read_text())
        b = json.loads((out / f"rec{k}.json").read_text())
        np.testing.assert_allclose(a["posterior"], b["posterior"])
        assert a["decision"] == b["decision"] and a["goal"] == b["goal"]
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["file"] for r in rows] == [f"rec{k}.csv" for k in range(N_REC)]
    again = recognize_batch(
        root / "obs", out, scene=root / "scene.json", particles=200, seed=3, serial=True
    )
    assert again.resumed == N_REC and again.done == N_REC


def test_batch_on_two_workers_sets_a_bad_file_aside(recordings, tmp_path, monkeypatch):
    root, _ = recordings
    monkeypatch.setenv("MIRRORSIM_PROGRESS", "0")
    obs = tmp_path / "obs"
    obs.mkdir()
    for k in range(2):
        (obs / f"rec{k}.csv").write_bytes((root / "obs" / f"rec{k}.csv").read_bytes())
    (obs / "broken.csv").write_text("t,x,y\n0.1,0.0,0.0\n0.0,0.1,0.1\n")  # time goes back
    serial = recognize_batch(
        obs, tmp_path / "s", scene=root / "scene.json", particles=200, serial=True
    )
    par = recognize_batch(obs, tmp_path / "p", scene=root / "scene.json", particles=200, workers=2)
    assert set(par.errors) == {"broken.csv"} and "line 3" in par.errors["broken.csv"]
    assert par.errors == serial.errors and par.done == 2
    for k in range(2):
        a = json.loads((tmp_path / "s" / f"rec{k}.json").read_text())
        b = json.loads((tmp_path / "p" / f"rec{k}.json").read_text())
        assert a["posterior"] == b["posterior"]
    assert json.loads((tmp_path / "p" / "errors.json").read_text())["errors"] == par.errors
    code = _run_cli(
        monkeypatch,
        [
            "recognize",
            "--scene",
            str(root / "scene.json"),
            "--batch",
            str(obs),
            "--out",
            str(tmp_path / "c"),
            "--serial",
            "--particles",
            "200",
        ],
    )
    assert code == 2  # a recording was set aside: said, and exit 2


def test_batch_bad_input(recordings, tmp_path, monkeypatch):
    root, _ = recordings
    with pytest.raises(InputError, match="no \\*.csv"):
        recognize_batch(tmp_path, tmp_path / "o", scene=root / "scene.json", serial=True)
    with pytest.raises(InputError, match="expected a folder"):
        recognize_batch(tmp_path / "missing", tmp_path / "o", scene=root / "scene.json")
    bad_scene = tmp_path / "scene.json"
    bad_scene.write_text("{}")
    with pytest.raises(InputError):
        recognize_batch(root / "obs", tmp_path / "o", scene=bad_scene, serial=True)
    assert not (tmp_path / "o").exists()
    code = _run_cli(
        monkeypatch,
        [
            "recognize",
            "--scene",
            str(root / "scene.json"),
            "--batch",
            str(root / "obs"),
            "--observations",
            str(root / "obs" / "rec0.csv"),
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert code == 2
