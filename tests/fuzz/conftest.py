"""Fixtures of the fuzz tests: valid input files of every reader, and an in-process runner.

The runner calls :func:`mirrorsim.cli.main` as the console script does (``sys.argv``, the
standard streams replaced), so an exit code, the printed message and any exception that
escaped (a traceback for the user) are seen exactly as a user would see them, without the
cost of a new interpreter per example.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import traceback
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest


class Outcome(NamedTuple):
    """What one command did.

    Attributes
    ----------
    code : int
        The exit code (0 when the command returned normally).
    out, err : str
        What it wrote to stdout and stderr.
    crash : str or None
        The traceback of an exception that escaped ``main`` (a user would see it), else None.
    """

    code: int
    out: str
    err: str
    crash: str | None


def run_cli(argv: list[str], stdin: bytes = b"") -> Outcome:
    """Run ``mirrorsim ARGV`` in this process; stdin is given as bytes (like a pipe)."""
    from mirrorsim import cli

    out, err = io.StringIO(), io.StringIO()
    fake_in = io.TextIOWrapper(io.BytesIO(stdin), encoding="utf-8")
    old = sys.argv, sys.stdin
    sys.argv, sys.stdin = ["mirrorsim", *argv], fake_in
    code, crash = 0, None
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli.main()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 - what escapes is the finding
        crash = traceback.format_exc()
        code = 1
    finally:
        sys.argv, sys.stdin = old
    return Outcome(code, out.getvalue(), err.getvalue(), crash)


@pytest.fixture(scope="session")
def cli():
    """The in-process runner :func:`run_cli`."""
    return run_cli


def _ok(argv: list[str]) -> None:
    res = run_cli(argv)
    assert res.code == 0 and res.crash is None, (argv, res)


@pytest.fixture(scope="session")
def valid(tmp_path_factory) -> dict[str, Path]:
    """One valid file of every kind the commands read, made by the commands themselves."""
    root = tmp_path_factory.mktemp("fuzz-valid")
    p = {
        "trials": root / "trials.csv",
        "obs": root / "obs.csv",
        "scene": root / "scene.json",
        "demos": root / "demos.csv",
        "repertoire": root / "repertoire.json",
        "image": root / "scene.png",
        "lexicon": root / "lexicon.json",
        "corpus": root / "corpus" / "corpus.jsonl",
    }
    _ok(
        ["learn", "simulate-object", "--out", str(p["trials"]), "--trials", "2"]
        + ["--seconds", "2"]
    )
    _ok(["repertoire", "simulate", "--out", str(p["obs"]), "--scene-out", str(p["scene"])])
    _ok(["repertoire", "demos", "--out", str(p["demos"]), "--trials", "1"])
    _ok(
        ["repertoire", "learn", "--demos", str(p["demos"]), "--out", str(p["repertoire"])]
        + ["--no-refine"]
    )
    _ok(["ground", "corpus", "--out", str(p["corpus"].parent), "--size", "16", "--features"])
    _image_and_lexicon(p["image"], p["lexicon"])
    return p


def _image_and_lexicon(image: Path, lexicon: Path) -> None:
    """A rendered scene of three objects and a hand-made lexicon of their words."""
    from mirrorsim.language.perception import perceive
    from mirrorsim.language.scene import COLOURS, Scene, SceneObject, render_scene
    from mirrorsim.language.understanding import hand_lexicon
    from mirrorsim.sim.shapes_render import write_png

    layout = (
        ("circle", "red", (160.0, 160.0)),
        ("square", "blue", (420.0, 160.0)),
        ("square", "red", (160.0, 360.0)),
    )
    objs = tuple(
        SceneObject(k, c, "large", np.array(xy), 40.0, 0.0, COLOURS[c]) for k, c, xy in layout
    )
    img = render_scene(Scene(640, 480, objs), np.random.default_rng(0), variation=0.3)
    write_png(image, img)
    seen = perceive(img)
    order = [int(np.argmin([np.hypot(*(o.centroid - xy)) for o in seen])) for *_, xy in layout]
    f = [seen[i] for i in order]
    meanings = {
        "red": ("colour", f[0]["colour"], 0.003 * np.eye(3)),
        "blue": ("colour", f[1]["colour"], 0.003 * np.eye(3)),
        "circle": ("shape", f[0]["shape"], 0.004 * np.eye(4)),
        "square": ("shape", (f[1]["shape"] + f[2]["shape"]) / 2, 0.004 * np.eye(4)),
    }
    relations = {"left": ([-1.0, 0.0], 0.05 * np.eye(2))}
    hand_lexicon(meanings, relations).save(lexicon)
    assert json.loads(lexicon.read_text())["format"]
