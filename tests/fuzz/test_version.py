"""``mirrorsim --version``, and the version in every JSON file the commands write (issue 10,
part 5). That the readers take files with or without it, or from another version, is in
``test_readers.test_files_of_other_versions_and_shapes``."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import version

import mirrorsim


def test_version_option_prints_the_installed_version(cli):
    res = cli(["--version"])
    assert res.code == 0 and res.crash is None
    assert (
        res.out.strip()
        == f"mirrorsim {version('mirrorsim')}"
        == f"mirrorsim {mirrorsim.__version__}"
    )


def test_version_from_the_console_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "mirrorsim.cli", "--version"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and proc.stdout.strip() == f"mirrorsim {mirrorsim.__version__}"


def test_every_json_file_the_commands_write_carries_the_version(valid, cli, tmp_path):
    v = valid
    runs = {
        "model.json": ["learn", "object", "--data", str(v["trials"]), "--dt", "0.01"],
        "result.json": ["recognize", "--scene", str(v["scene"]), "--observations", str(v["obs"])]
        + ["--particles", "30"],
        "scene.json": ["repertoire", "simulate", "--out", str(tmp_path / "obs.csv")]
        + ["--scene-out"],
    }
    written = []
    for name, argv in runs.items():
        out = tmp_path / name
        res = cli([*argv, str(out)] if name == "scene.json" else [*argv, "--out", str(out)])
        assert res.code == 0 and res.crash is None, res
        written.append(out)
    # made by the commands in the fixture: repertoire learn, ground corpus
    written += [v["repertoire"], v["corpus"].parent / "truth.json"]
    for path in written:
        doc = json.loads(path.read_text())
        assert isinstance(doc, dict) and next(iter(doc)) == "mirrorsim_version", path
        assert doc["mirrorsim_version"] == mirrorsim.__version__, path


def test_the_fuzz_runner_skips_with_the_reason_without_atheris(monkeypatch, capsys):
    """``.ci/run`` calls ``fuzz/run.py``; where atheris has no wheel it must not fail CI."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "fuzz" / "run.py"
    spec = importlib.util.spec_from_file_location("fuzz_run", path)
    run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run)
    real = importlib.util.find_spec
    monkeypatch.setattr(
        run.importlib.util, "find_spec", lambda n: None if n == "atheris" else real(n)
    )
    assert run.main(["--seconds", "1"]) == 0
    assert "skipped: atheris is not installed" in capsys.readouterr().out
