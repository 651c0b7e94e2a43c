"""``mirrorsim serve``'s options: the address bound, bad values exit 2, the workers' world."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mirrorsim.cli import app
from mirrorsim.faces.cli import check_host
from mirrorsim.io import InputError


def test_the_host_is_an_address_or_localhost():
    assert check_host("127.0.0.1") == "127.0.0.1"
    assert check_host("::1") == "::1"
    assert check_host("localhost") == "localhost"
    for bad in ("example.com", "127.0.0.1; rm", "", "256.1.1.1"):
        with pytest.raises(InputError, match="--host"):
            check_host(bad)


@pytest.mark.parametrize(
    "args, why",
    [
        (["--host", "my.host"], "--host"),
        (["--port", "0"], "--port"),
        (["--port", "70000"], "--port"),
        (["--workers", "0"], "--workers"),
        (["--lexicon", "x.json"], "--image"),
        (["--scene", "s.json"], "--observations"),
        (["--lexicon", "missing.json", "--image", "missing.png"], "missing.json"),
    ],
)
def test_bad_options_exit_2(args, why, monkeypatch, capsys):
    import sys

    from mirrorsim import cli

    monkeypatch.setattr(sys, "argv", ["mirrorsim", "serve", *args])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 2
    assert why in "".join(capsys.readouterr().err.split())


def test_serve_is_registered():
    res = CliRunner().invoke(app, ["serve", "--help"])
    assert res.exit_code == 0 and "--host" in res.output and "--workers" in res.output


def test_a_worker_loads_the_world_named_in_its_environment(monkeypatch, world, tmp_path):
    import numpy as np

    from mirrorsim.faces.server import WORLD_ENV, app_from_env
    from mirrorsim.faces.world import DEMO_TABLE
    from mirrorsim.understand.repertoire import build_repertoire, simulate

    (tmp_path / "SCENE.json").write_text(json.dumps(DEMO_TABLE))
    rep = build_repertoire(DEMO_TABLE)
    t, _, z = simulate(rep, rep.index("cup-A/approach-straight"), 12, rng=np.random.default_rng(1))
    rows = "\n".join(f"{a!r},{b!r},{c!r}" for a, (b, c) in zip(t.tolist(), z.tolist(), strict=True))
    (tmp_path / "OBS.csv").write_text("t,x,y\n" + rows + "\n")
    spec = {"scene": str(tmp_path / "SCENE.json"), "observations": str(tmp_path / "OBS.csv")}
    monkeypatch.setenv(WORLD_ENV, json.dumps({**spec, "particles": 50, "seed": 0}))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    with TestClient(app_from_env()).websocket_connect("/ws") as ws:
        hello = ws.receive_json()
    assert hello["frames"] == 13 and isinstance(hello["worker"], int)
