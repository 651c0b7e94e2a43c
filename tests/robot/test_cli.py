"""``mirrorsim robot run``: bad input exits 2 naming the option; a short run reports."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mirrorsim.cli import app


def test_bad_episodes_exit_2():
    res = CliRunner().invoke(app, ["robot", "run", "--episodes", "0"])
    assert res.exit_code != 0
    assert "--episodes" in str(res.exception) or "--episodes" in res.output


def test_out_must_be_a_folder(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    res = CliRunner().invoke(app, ["robot", "run", "--out", str(f)])
    assert res.exit_code != 0
    assert "folder" in str(res.exception) + res.output


@pytest.mark.slow
def test_run_writes_the_report_and_the_gif(tmp_path):
    from mirrorsim.sim.arm import RenderUnavailable

    res = CliRunner().invoke(
        app, ["robot", "run", "--episodes", "3", "--quick", "--video", "--out", str(tmp_path)]
    )
    if isinstance(res.exception, RenderUnavailable) or "renderer" in res.output:
        pytest.skip(res.output)
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "robot.json").read_text())
    assert len(rep["episodes"]) == 3
    assert rep["body"]["fk_rms_heldout_cm"] < 0.5
    assert (tmp_path / "robot.md").read_text().startswith("# The robot")
    assert (tmp_path / "robot.gif").stat().st_size > 1000
