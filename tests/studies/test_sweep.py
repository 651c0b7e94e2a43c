"""Sweeps on Dask distributed: planning, bad input, resuming, a dying worker, serial equality."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from mirrorsim.io import InputError
from mirrorsim.studies.aggregate import figures_of, summarise, write_report
from mirrorsim.studies.sweep import Task, parse_seeds, parse_setting, plan, sweep

HERE = Path(__file__).parent
TINY = "tiny_experiment"


@pytest.fixture
def tiny(monkeypatch):
    """The tiny experiment importable here and in worker processes (through PYTHONPATH)."""
    monkeypatch.syspath_prepend(str(HERE))
    path = os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
    monkeypatch.setenv("PYTHONPATH", path)
    monkeypatch.setenv("MIRRORSIM_PROGRESS", "0")
    sys.modules.pop(TINY, None)
    return TINY


def _figures(results):
    return [(d["task"], figures_of(d["result"])) for d in results]


def test_parse_seeds():
    assert parse_seeds("0:100") == range(100)
    assert parse_seeds("7") == range(7, 8)
    assert parse_seeds("0:10:5") == range(0, 10, 5)
    for bad in ("5:1", "3:3", "a:b", "1:2:3:4", "0:4:0", "-2:3"):
        with pytest.raises(InputError, match="--seeds"):
            parse_seeds(bad)


def test_parse_setting():
    assert parse_setting("particles=100,500") == ("particles", [100, 500])
    assert parse_setting("quick=true") == ("quick", [True])
    assert parse_setting("scale=0.5,2") == ("scale", [0.5, 2])
    for bad in ("particles", "=3", "k="):
        with pytest.raises(InputError, match="--set"):
            parse_setting(bad)


def test_plan_checks_settings(tiny):
    tasks = plan(tiny, range(3), {"scale": [1, 2.5], "quick": [True]})
    assert len(tasks) == 6
    assert {t.settings for t in tasks} == {
        (("quick", True), ("scale", 1.0)),
        (("quick", True), ("scale", 2.5)),
    }
    assert len({t.key for t in tasks}) == 6
    with pytest.raises(InputError, match="no setting 'particles'.*quick, scale"):
        plan(tiny, range(2), {"particles": [3]})
    with pytest.raises(InputError, match="expected a number"):
        plan(tiny, range(2), {"scale": ["big"]})
    with pytest.raises(InputError, match="expected true or false"):
        plan(tiny, range(2), {"quick": [3]})
    with pytest.raises(InputError, match="unknown experiment 'nope'"):
        plan("nope", range(2))
    with pytest.raises(InputError, match="no setting"):
        plan("recognition", range(2), {"nonsense": [1]})


def test_task_key_depends_on_every_input():
    a = Task("tiny", 0, (("scale", 1.0),))
    assert a.key == Task("tiny", 0, (("scale", 1.0),)).key
    assert a.key != Task("tiny", 1, (("scale", 1.0),)).key
    assert a.key != Task("tiny", 0, (("scale", 2.0),)).key
    assert a.key != Task("other", 0, (("scale", 1.0),)).key


def test_serial_sweep_resumes(tiny, tmp_path):
    tasks = plan(tiny, range(4), {"quick": [True]})
    environ = dict(os.environ)
    first = sweep(tasks, tmp_path)
    # run here, a task leaves the caller's threads alone (it once set NUMBA_NUM_THREADS=1 and
    # OMP_NUM_THREADS=1 in this process: numba then refused its next compilation)
    assert dict(os.environ) == environ
    assert first.resumed == 0 and len(first.results) == 4
    stored = sorted(p.name for p in (tmp_path / "tasks").glob("*.json"))
    assert stored == sorted(f"{t.key}.json" for t in tasks)
    again = sweep(plan(tiny, range(6), {"quick": [True]}), tmp_path)
    assert again.resumed == 4 and len(again.results) == 6
    assert _figures(again.results[:4]) == _figures(first.results)
    # a damaged stored result is run again, not trusted
    (tmp_path / "tasks" / f"{tasks[0].key}.json").write_text("{not json")
    third = sweep(tasks, tmp_path)
    assert third.resumed == 3
    assert _figures(third.results) == _figures(first.results)


def test_aggregate_statistics(tiny, tmp_path):
    tasks = plan(tiny, range(5), {"quick": [True], "scale": [1.0, 3.0]})
    res = sweep(tasks, tmp_path)
    summary = summarise(res.tasks, res.results)
    assert set(summary) == {"quick=True, scale=1.0", "quick=True, scale=3.0"}
    draws = [
        np.random.default_rng(s).normal(size=50).max() for s in range(5)
    ]  # the tiny experiment's "largest draw" at scale 1
    st = summary["quick=True, scale=1.0"]["figures"]["largest draw"]
    assert st["n"] == 5
    np.testing.assert_allclose(st["mean"], np.mean(draws))
    np.testing.assert_allclose(st["sd"], np.std(draws, ddof=1))
    assert st["ci95_low"] < st["mean"] < st["ci95_high"]
    np.testing.assert_allclose(
        summary["quick=True, scale=3.0"]["figures"]["largest draw"]["mean"], 3 * np.mean(draws)
    )
    assert summary["quick=True, scale=1.0"]["figures"]["right"]["mean"] == 0.75
    paths = write_report(
        tiny, res.tasks, res.results, tmp_path, wall_seconds=1.0, workers=None, resumed=0
    )
    doc = json.loads(paths["json"].read_text())
    assert doc["tasks"] == 10 and doc["seeds"] == [0, 1, 2, 3, 4]
    assert "| largest draw | 5 |" in paths["report"].read_text()
    assert paths["plot"].stat().st_size > 1000


def test_cluster_equals_serial_and_survives_a_dying_worker(tiny, tmp_path, monkeypatch):
    """Two workers; the task of seed 3 kills its worker once; the sweep still finishes."""
    from mirrorsim.studies.executor import connect

    tasks = plan(tiny, range(6), {"quick": [True]})
    serial = sweep(tasks, tmp_path / "serial")
    flag = tmp_path / "die-once"
    flag.write_text("")
    monkeypatch.setenv("MIRRORSIM_TEST_DIE", str(flag))
    environ = dict(os.environ)
    with connect(workers=2) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        res = sweep(tasks, tmp_path / "cluster", client)
    assert not flag.exists(), "the task of seed 3 did not kill its worker"
    assert res.resumed == 0 and len(res.results) == 6
    assert _figures(res.results) == _figures(serial.results)
    # Dask's nannies write OMP_NUM_THREADS=1 and the like into this process before each spawn
    assert dict(os.environ) == environ


def test_cli_bad_input_exit_2_before_work(tmp_path, monkeypatch, capsys):
    from mirrorsim.cli import main

    out = str(tmp_path / "a")
    cases = [
        (["nope"], "unknown experiment 'nope'"),
        (["recognition", "--seeds", "9:2"], "is reversed"),
        (["recognition", "--seeds", "4:4"], "is empty"),
        (["recognition", "--set", "colour=red"], "no setting 'colour'"),
    ]
    for argv, msg in cases:
        monkeypatch.setattr(sys, "argv", ["mirrorsim", "sweep", *argv, "--out", out])
        with pytest.raises(SystemExit) as exc:
            main()
        assert exc.value.code == 2, argv
        assert msg in " ".join(capsys.readouterr().err.split()), argv
    assert not (tmp_path / "a").exists()


def test_unreachable_scheduler_is_input_error():
    from mirrorsim.studies.executor import connect

    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        with connect("tcp://127.0.0.1:9", timeout=1.0):
            pass
