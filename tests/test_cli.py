"""The command line's own behaviour: listing, unknown names, exit codes."""

from __future__ import annotations

import subprocess
import sys

from typer.testing import CliRunner

from mirrorsim.cli import app

runner = CliRunner()


def test_help_lists_commands():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for cmd in ("demo", "experiment", "experiments"):
        assert cmd in result.output


def test_unknown_experiment_exits_2_with_message():
    proc = subprocess.run(
        [sys.executable, "-m", "mirrorsim.cli", "experiment", "no-such-thing"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "unknown experiment 'no-such-thing'" in proc.stderr
    assert "Traceback" not in proc.stderr
