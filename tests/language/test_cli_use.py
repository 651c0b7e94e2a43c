"""``mirrorsim ground understand | describe`` and ``mirrorsim dialogue``: JSON, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from mirrorsim.cli import app
from mirrorsim.io import InputError
from mirrorsim.language.perception import perceive
from mirrorsim.language.scene import COLOURS, Scene, SceneObject, render_scene
from mirrorsim.language.understanding import hand_lexicon
from mirrorsim.sim.shapes_render import write_png

# (kind, colour, centre): a red circle left of a blue square, a red square below the circle
LAYOUT = (
    ("circle", "red", (160.0, 160.0)),
    ("square", "blue", (420.0, 160.0)),
    ("square", "red", (160.0, 360.0)),
)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli_use")
    objs = tuple(
        SceneObject(k, c, "large", np.array(xy), 40.0, 0.0, COLOURS[c]) for k, c, xy in LAYOUT
    )
    img = render_scene(Scene(640, 480, objs), np.random.default_rng(0), variation=0.3)
    write_png(root / "scene.png", img)
    seen = perceive(img)
    assert len(seen) == 3
    order = [int(np.argmin([np.hypot(*(o.centroid - xy)) for o in seen])) for _, _, xy in LAYOUT]
    f = [seen[i] for i in order]
    meanings = {
        "red": ("colour", f[0]["colour"], 0.003 * np.eye(3)),
        "blue": ("colour", f[1]["colour"], 0.003 * np.eye(3)),
        "circle": ("shape", f[0]["shape"], 0.004 * np.eye(4)),
        "square": ("shape", (f[1]["shape"] + f[2]["shape"]) / 2, 0.004 * np.eye(4)),
    }
    hand_lexicon(meanings).save(root / "lexicon.json")
    blank = np.asarray(render_scene(Scene(640, 480, ()), np.random.default_rng(1), variation=0.3))
    write_png(root / "empty.png", blank)
    (root / "broken.png").write_bytes(b"not an image")
    return root, [seen[i].centroid for i in order]


def run(args):
    return CliRunner().invoke(app, args)


def test_understand_prints_the_referent(files):
    root, xy = files
    args = ["ground", "understand", "--lexicon", str(root / "lexicon.json")]
    args += ["--image", str(root / "scene.png"), "the red circle"]
    res = run(args)
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert set(doc) >= {"referent", "candidates", "query", "ambiguous"}
    np.testing.assert_allclose(doc["referent"]["centroid"], xy[0], atol=0.01)
    assert len(doc["referent"]["bbox"]) == 4
    assert doc["query"] == "red(X), circle(X)" and doc["ambiguous"] is False
    assert doc["kb_answers"] == [doc["candidates"][0]["index"]]


def test_understand_spatial_and_pointing(files):
    root, xy = files
    base = ["ground", "understand", "--lexicon", str(root / "lexicon.json")]
    base += ["--image", str(root / "scene.png")]
    doc = json.loads(run([*base, "the square right of the red circle"]).output)
    np.testing.assert_allclose(doc["referent"]["centroid"], xy[1], atol=0.01)
    assert doc["query"] == "square(X), right(X, Y), red(Y), circle(Y)"
    doc = json.loads(run([*base, "the red object"]).output)
    assert doc["ambiguous"] is True
    # pointing from the left at the red square settles it
    doc = json.loads(run([*base, "the red object", "--pointing", "20,380,1,-0.14"]).output)
    np.testing.assert_allclose(doc["referent"]["centroid"], xy[2], atol=0.01)
    assert doc["ambiguous"] is False


def test_understand_unknown_words_and_empty_scene(files):
    root, _ = files
    base = ["ground", "understand", "--lexicon", str(root / "lexicon.json")]
    # an unknown content word is skipped: "the" says nothing against any object (issue 8)
    res = run([*base, "--image", str(root / "scene.png"), "the flibbertigibbet"])
    assert res.exit_code == 0
    doc = json.loads(res.output)
    assert doc["ambiguous"] is True and len(doc["candidates"]) == 3
    assert doc["unknown_words"] == ["flibbertigibbet"] and "error" not in doc
    res = run([*base, "--image", str(root / "scene.png"), "flibbertigibbet"])
    assert res.exit_code == 1
    doc = json.loads(res.output)
    assert doc["referent"] is None and doc["unknown_words"] == ["flibbertigibbet"]
    assert "none of the words is known" in doc["error"]
    res = run([*base, "--image", str(root / "empty.png"), "the red circle"])
    assert res.exit_code == 1 and "no objects" in json.loads(res.output)["error"]


@pytest.mark.parametrize(
    "extra, field",
    [
        (["--image", "MISSING.png", "red"], "--image"),
        (["--image", "broken.png", "red"], "--image"),
        (["--image", "scene.png", "red", "--pointing", "1,2,3"], "--pointing"),
        (["--image", "scene.png", "red", "--pointing", "1,2,0,0"], "--pointing"),
    ],
)
def test_understand_bad_input_is_an_input_error(files, extra, field):
    root, _ = files
    extra = [str(root / e) if e.endswith(".png") else e for e in extra]
    res = run(["ground", "understand", "--lexicon", str(root / "lexicon.json"), *extra])
    assert isinstance(res.exception, InputError)
    assert res.exception.field == field


def test_bad_lexicon_file_exits_2(files, monkeypatch, capsys):
    from mirrorsim import cli

    root, _ = files
    (root / "not_lexicon.json").write_text('{"format": "something else"}')
    argv = ["mirrorsim", "ground", "understand", "--lexicon", str(root / "not_lexicon.json")]
    monkeypatch.setattr(sys, "argv", [*argv, "--image", str(root / "scene.png"), "red"])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "not a lexicon" in err and "Traceback" not in err


def test_describe(files):
    root, xy = files
    base = ["ground", "describe", "--lexicon", str(root / "lexicon.json")]
    base += ["--image", str(root / "scene.png")]
    for i, expected in enumerate((("the circle", "the red circle"), ("the blue square",))):
        res = run([*base, "--target", f"{xy[i][0]:.0f},{xy[i][1]:.0f}"])
        assert res.exit_code == 0, res.output
        doc = json.loads(res.output)
        assert doc["description"] in expected and doc["resolved"] is True
        np.testing.assert_allclose(doc["target"]["centroid"], xy[i], atol=0.01)
    res = run([*base, "--target", f"{xy[2][0]:.0f},{xy[2][1]:.0f}"])
    assert json.loads(res.output)["description"] in ("the red square", "the square")
    res = run([*base, "--target", "5,5"])
    assert res.exit_code == 1 and "no object at pixel" in json.loads(res.output)["error"]
    res = run([*base, "--target", "five,5"])
    assert isinstance(res.exception, InputError) and res.exception.field == "--target"


def dialogue_jsonl(lexicon, image, lines):
    """The replies of ``mirrorsim dialogue --jsonl`` (a subprocess) to ``lines``."""
    stdin = "\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines) + "\n"
    proc = subprocess.run(
        [sys.executable, "-m", "mirrorsim.cli", "dialogue", "--lexicon", str(lexicon)]
        + ["--image", str(image), "--jsonl"],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return [json.loads(x) for x in proc.stdout.splitlines()]


def test_dialogue_jsonl_subprocess(files):
    root, xy = files
    lines = [
        {"say": "grasp the red one"},
        {"answer": "maybe"},
        {"answer": "no"},
        "this is not json",
        {"say": "point at the blue square"},
        {"say": "point at purple unicorns"},  # no known word: a message, nothing pending
        {"say": "grasp the red one", "pointing": {"origin": [20, 380], "direction": [1, -0.14]}},
        {"answer": "yes"},
    ]
    replies = dialogue_jsonl(root / "lexicon.json", root / "scene.png", lines)
    assert "ask" in replies[0] and replies[0]["ask"].startswith("Is it the red")
    assert len(replies[0]["points_at"]) == 2
    assert "error" in replies[1]  # "maybe" is no answer; the question is still pending
    # "no" to the first red object: only one red one is left, so the robot acts on it
    assert replies[2]["act"] == "grasp"
    first = replies[0]["points_at"]
    assert replies[2]["target"] != first
    assert "error" in replies[3]
    assert replies[4] == {"act": "point", "target": [round(float(v), 2) for v in xy[1]]}
    assert "purple" in replies[5]["say"] or "unicorn" in replies[5]["say"]
    # pointing at the red square: sure enough to act, or one question about it
    tail = replies[6:]
    acted = [r for r in tail if "act" in r]
    assert acted and np.allclose(acted[-1]["target"], xy[2], atol=0.01)


def test_dialogue_jsonl_unknown_words_teaching_and_saving(files, tmp_path):
    """Issue 8: act on the known words, learn a word explained on the spot, save it as a new
    version of the lexicon file (the old one kept), reject a hand far outside the image."""
    from mirrorsim.language.lexicon import Lexicon

    root, xy = files
    lex = tmp_path / "LEXICON.json"
    lex.write_text((root / "lexicon.json").read_text())
    lines = [
        {"say": "please grasp the object which is blue"},
        {"say": "crimson is a colour"},
        {"say": "point at the crimson square"},
        {"say": "point at the red one", "pointing": {"origin": [5000, 20], "direction": [-1, 0]}},
        {"say": "grasp flibbertigibbet"},
        {"say": "point at the blue square"},
    ]
    replies = dialogue_jsonl(lex, root / "scene.png", lines)
    blue = [round(float(v), 2) for v in xy[1]]
    assert replies[0] == {"act": "grasp", "target": blue, "unknown_words": ["which"]}
    learned = replies[1]["learned"]
    assert learned["word"] == "crimson" and learned["channel"] == "colour"
    assert learned["saved"] == str(lex) and learned["previous"] == str(tmp_path / "LEXICON.v1.json")
    assert replies[2] == {"act": "point", "target": blue}  # the word is used at once
    assert "error" in replies[3] and "line 4" in replies[3]["error"]
    assert "outside" in replies[3]["error"]
    assert replies[4]["say"] == "I do not know the word 'flibbertigibbet'."
    assert replies[5] == {"act": "point", "target": blue}  # the session went on
    assert "crimson" in Lexicon.load(lex).items
    assert "crimson" not in Lexicon.load(tmp_path / "LEXICON.v1.json").items
    assert Lexicon.load(lex).meta["revision"] == 2


def test_understand_rejects_a_hand_far_outside_the_image(files):
    root, _ = files
    args = ["ground", "understand", "--lexicon", str(root / "lexicon.json")]
    args += ["--image", str(root / "scene.png"), "the red circle", "--pointing", "9000,9000,1,0"]
    res = run(args)
    assert isinstance(res.exception, InputError) and res.exception.field == "--pointing"
    assert "outside the 640x480 image" in str(res.exception)


def test_dialogue_on_an_empty_scene_answers_every_line(files):
    root, _ = files
    lines = [{"say": "grasp the red one"}, "not json", {"say": "point at the blue square"}]
    replies = dialogue_jsonl(root / "lexicon.json", root / "empty.png", lines)
    assert replies[0] == {"say": "The scene has no objects."}
    assert "error" in replies[1] and replies[2] == replies[0]


def test_dialogue_at_the_terminal_learns_a_word_shown_by_pointing(files, tmp_path):
    root, xy = files
    lex = tmp_path / "LEXICON.json"
    lex.write_text((root / "lexicon.json").read_text())
    x, y = xy[1]
    typed = f"crimson is a colour\n@ {x:.0f},470,0,-1\npoint at the crimson one\n"
    res = CliRunner().invoke(
        app, ["dialogue", "--lexicon", str(lex), "--image", str(root / "scene.png")], input=typed
    )
    assert res.exit_code == 0, res.output
    assert "Show me something crimson" in res.output
    assert "Now I know 'crimson' (a colour word" in res.output
    assert f"I point the object at ({x:.0f}, {y:.0f})" in res.output
    assert (tmp_path / "LEXICON.v1.json").is_file()
