"""``mirrorsim ground understand | describe`` and ``mirrorsim dialogue`` (thesis 4.3.5, 4.5.2).

Bad files and malformed options raise :class:`~mirrorsim.io.InputError` (exit code 2).
Questions the robot cannot answer (unknown words, an utterance that names nothing it knows,
an empty scene, a target pixel on no object) print JSON with an ``"error"`` field and exit
with code 1. Heavy imports stay inside the commands so that ``mirrorsim --help`` is fast.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from mirrorsim.io import InputError
from mirrorsim.language.cli_group import ground

__all__ = ["register", "load_scene", "parse_pointing", "parse_xy", "understand_json"]


def _load_lexicon(path: Path):  # noqa: ANN202 - Lexicon
    from mirrorsim.language.lexicon import Lexicon

    if not path.is_file():
        raise InputError("lexicon file not found", path=path, field="--lexicon")
    return Lexicon.load(path)


def _read_image(path: Path):  # noqa: ANN202 - ndarray (h, w, 3)
    import cv2

    from mirrorsim.sim.shapes_render import read_png

    if not path.is_file():
        raise InputError("image file not found", path=path, field="--image")
    try:
        img = read_png(path)
    except cv2.error as exc:  # e.g. a header that claims more pixels than OpenCV allows
        detail = str(exc).strip().splitlines()[-1]
        raise InputError(
            f"cannot decode the image ({detail}): expected an RGB picture of objects on a table",
            path=path,
            field="--image",
        ) from None
    if img is None:
        raise InputError(
            "not a readable PNG/JPEG image: expected an RGB picture of objects on a table",
            path=path,
            field="--image",
        )
    return img


def load_scene(path: Path, *, with_size: bool = False):  # noqa: ANN201
    """Perceive the objects of a PNG/JPEG image (InputError if it cannot be read).

    Returns the objects (a list of ObjectFeatures), and with ``with_size`` also the image's
    ``(width, height)``.
    """
    from mirrorsim.language.perception import perceive

    img = _read_image(path)
    try:
        objects = perceive(img)
    except ValueError as exc:  # e.g. an image under 8 x 8 pixels
        raise InputError(str(exc), path=path, field="--image") from None
    return (objects, (int(img.shape[1]), int(img.shape[0]))) if with_size else objects


def _numbers(text: str, n: int, name: str) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != n or not all(v == v and abs(v) != float("inf") for v in vals):
        raise InputError(
            f"{name}: expected {n} comma-separated numbers, found {text!r}", field=name
        )
    return vals


def parse_pointing(text: str | None):  # noqa: ANN201 - Pointing or None
    """``"ox,oy,dx,dy"`` -> Pointing (InputError on anything else)."""
    if text is None:
        return None
    from mirrorsim.language.features import Pointing

    ox, oy, dx, dy = _numbers(text, 4, "--pointing")
    try:
        return Pointing.make([ox, oy], [dx, dy])
    except ValueError as exc:
        raise InputError(f"--pointing: {exc}", field="--pointing") from None


def parse_xy(text: str) -> tuple[float, float]:
    """``"X,Y"`` -> (x, y) pixels (InputError on anything else)."""
    x, y = _numbers(text, 2, "--target")
    return x, y


def _object_json(o: Any) -> dict[str, list[float]]:
    return {
        "centroid": [round(float(v), 2) for v in o.centroid],
        "bbox": [round(float(v), 2) for v in o.bbox],
    }


def understand_json(lexicon: Any, objects: Any, utterance: str, pointing: Any = None) -> dict:
    """The JSON answer of ``ground understand`` (see the module docstring)."""
    from mirrorsim.language.understanding import LexiconLanguage

    if not objects:
        return {
            "referent": None,
            "candidates": [],
            "query": "",
            "ambiguous": False,
            "error": "the scene has no objects: nothing stands out of the table",
        }
    lang = LexiconLanguage(lexicon, tuple(objects))
    it = lang.interpret(utterance, pointing)
    und = lang.understand(utterance, pointing)
    doc: dict[str, Any] = {
        "referent": _object_json(objects[it.referent]) if it.referent is not None else None,
        "candidates": [
            {
                "index": c.index,
                "probability": round(c.probability, 6),
                "score": round(c.score, 6),
                **_object_json(objects[c.index]),
            }
            for c in it.candidates
        ],
        "query": und.query,
        "ambiguous": it.ambiguous,
    }
    if it.landmark is not None:
        doc["landmark"] = _object_json(objects[it.landmark])
    if und.query:
        doc["kb_answers"] = [int(o[1:]) - 1 for o in lang.kb.referents(und.query)]
    doc["unknown_words"] = list(it.reading.unknown)
    if it.notes:
        doc["notes"] = list(it.notes)
    if it.error:
        doc["error"] = it.error
    return doc


def _emit(doc: dict) -> None:
    typer.echo(json.dumps(doc))
    if "error" in doc:
        raise typer.Exit(1)


@ground.command("understand")
def understand_command(
    utterance: Annotated[str, typer.Argument(help='The description, e.g. "the red circle".')],
    lexicon: Annotated[
        Path, typer.Option("--lexicon", help="A lexicon (mirrorsim ground learn writes one).")
    ],
    image: Annotated[Path, typer.Option("--image", help="A PNG/JPEG image of the scene.")],
    pointing: Annotated[
        str | None,
        typer.Option("--pointing", help="The person's pointing: ox,oy,dx,dy in image pixels."),
    ] = None,
) -> None:
    """Find the object of IMAGE that UTTERANCE describes (thesis 4.3.5); prints JSON."""
    from mirrorsim.language.dialogue import pointing_note

    lex = _load_lexicon(lexicon)
    pt = parse_pointing(pointing)
    objects, size = load_scene(image, with_size=True)
    far = pointing_note(pt, size)
    if far is not None:
        raise InputError(far, field="--pointing")
    _emit(understand_json(lex, objects, utterance, pt))


def _object_at(objects: Any, x: float, y: float, tolerance: float = 3.0) -> int | None:
    """The object whose bounding box holds (x, y), the nearest centroid if several."""
    import numpy as np

    inside = [
        i
        for i, o in enumerate(objects)
        if o.bbox[0] - tolerance <= x <= o.bbox[2] + tolerance
        and o.bbox[1] - tolerance <= y <= o.bbox[3] + tolerance
    ]
    if not inside:
        return None
    return min(inside, key=lambda i: float(np.hypot(*(objects[i].centroid - [x, y]))))


@ground.command("describe")
def describe_command(
    lexicon: Annotated[
        Path, typer.Option("--lexicon", help="A lexicon (mirrorsim ground learn writes one).")
    ],
    image: Annotated[Path, typer.Option("--image", help="A PNG/JPEG image of the scene.")],
    target: Annotated[str, typer.Option("--target", help="A pixel X,Y on the object to describe.")],
) -> None:
    """Describe the object at pixel TARGET so that it stands out in IMAGE; prints JSON."""
    from mirrorsim.language.describe import describe

    lex = _load_lexicon(lexicon)
    x, y = parse_xy(target)
    objects = load_scene(image)
    if not objects:
        _emit({"description": None, "error": "the scene has no objects"})
    idx = _object_at(objects, x, y)
    if idx is None:
        _emit(
            {
                "description": None,
                "error": f"no object at pixel ({x:g}, {y:g}): "
                f"the {len(objects)} objects seen are at "
                + ", ".join(f"({o.centroid[0]:.0f}, {o.centroid[1]:.0f})" for o in objects),
            }
        )
    d = describe(lex, objects, idx)
    doc: dict[str, Any] = {
        "description": d.text,
        "target": _object_json(objects[idx]),
        "resolved": d.resolved,
    }
    if d.landmark is not None:
        doc["landmark"] = _object_json(objects[d.landmark])
    _emit(doc)


def dialogue_command(
    lexicon: Annotated[
        Path, typer.Option("--lexicon", help="A lexicon (mirrorsim ground learn writes one).")
    ],
    image: Annotated[Path, typer.Option("--image", help="A PNG/JPEG image of the scene.")],
    jsonl: Annotated[
        bool, typer.Option("--jsonl", help="Speak JSON Lines on stdin/stdout (for programs).")
    ] = False,
    speak: Annotated[
        bool, typer.Option("--speak", help="Say the robot's words with espeak-ng if installed.")
    ] = False,
    speech: Annotated[
        bool,
        typer.Option(
            "--speech",
            help="A voice: each input line a 16 kHz WAV heard by PocketSphinx (or text); the "
            "robot's words said by espeak-ng; JSON Lines out (mirrorsim.faces.speech).",
        ),
    ] = False,
    sure: Annotated[
        float,
        typer.Option(
            "--sure",
            help="Acts at once above this probability; a question costs 1 - sure wrong actions.",
        ),
    ] = 0.75,
    save: Annotated[
        bool,
        typer.Option(
            "--save/--no-save",
            help="Save words taught in the dialogue as a new version of the lexicon file "
            "(the previous one kept as NAME.vK.json).",
        ),
    ] = True,
) -> None:
    """Talk with the robot about IMAGE: "point at the green object", "grasp the one left of
    the yellow circle"; it asks yes/no questions until it is sure (thesis 4.5.2)."""
    from mirrorsim.language.dialogue import (
        DialogueState,
        Speaker,
        pointing_note,
        respond,
        run_jsonl,
    )
    from mirrorsim.language.understanding import LexiconLanguage

    if not 0.0 < sure <= 1.0:
        raise InputError(f"--sure: expected a probability in (0, 1], found {sure}", field="--sure")
    lex = _load_lexicon(lexicon)
    objects, size = load_scene(image, with_size=True)
    speaker = Speaker(enabled=speak)
    # an empty scene is no reason to end the session: every command is answered
    # ("The scene has no objects.") and the person may go on, e.g. to end it
    lang = LexiconLanguage(lex, tuple(objects))

    def on_learn(state: Any) -> dict:
        """Save the lexicon with the word just taught as a new version of its file."""
        if not save:
            return {"saved": None}
        from mirrorsim.language.lexicon_update import save_version

        saved, kept = save_version(state.language.lexicon, lexicon)
        return {"saved": str(saved), "previous": None if kept is None else str(kept)}

    if hasattr(sys.stdin, "reconfigure"):  # bytes that are not UTF-8: a line of U+FFFD,
        sys.stdin.reconfigure(errors="replace")  # answered, not a UnicodeDecodeError
    if speech:
        from mirrorsim.faces.speech import print_json_line, speech_dialogue

        speech_dialogue(
            lang,
            sys.stdin,
            print_json_line,
            sure=sure,
            on_learn=on_learn,
            image_size=size,
            say=Speaker(enabled=True),
        )
        return
    if jsonl:

        def emit(reply: dict) -> None:
            sys.stdout.write(json.dumps(reply) + "\n")
            sys.stdout.flush()

        run_jsonl(
            lang,
            sys.stdin,
            emit,
            sure=sure,
            on_reply=speaker if speak else None,
            on_learn=on_learn,
            image_size=size,
        )
        return

    if not objects:
        typer.echo("robot: I see no objects on the table.")
    typer.echo(
        f"robot: I see {len(objects)} objects. Tell me to point at or grasp one "
        "(end with Ctrl-D). Add '@ ox,oy,dx,dy' to point as you speak."
    )
    state = DialogueState(lang, None, sure)
    for raw in sys.stdin:
        text = raw.strip()
        if not text:
            continue
        if state.pending is not None:
            message: dict[str, Any] = {"answer": text.strip(" !.").split()[0].lower()}
        else:
            message = {"say": text}
            if "@" in text:
                say, _, pt = text.rpartition("@")
                try:
                    p = parse_pointing(pt.strip())
                except InputError as exc:
                    typer.echo(f"robot: {exc}")
                    continue
                message = {
                    "pointing": {"origin": p.origin.tolist(), "direction": p.direction.tolist()}
                }
                if say.strip():  # "@ ..." alone shows the object of a word being taught
                    message["say"] = say.strip()
        far = pointing_note(p if "pointing" in message else None, size)
        if far is not None:
            typer.echo(f"robot: {far[0].upper()}{far[1:]}.")
            continue
        state, replies = respond(state, message)
        for r in replies:
            if "learned" in r:
                try:
                    r["learned"].update(on_learn(state))
                except (InputError, OSError) as exc:
                    r["say"] += f" (I could not save it: {exc})"
            if speak:
                speaker(r)
            if "ask" in r:
                pts = r["points_at"]
                pts = pts if pts and isinstance(pts[0], list) else [pts]
                where = "; ".join(f"{x:.0f}, {y:.0f}" for x, y in pts)
                typer.echo(f"robot (pointing at {where}): {r['ask']}")
            elif "act" in r:
                x, y = r["target"]
                typer.echo(f"robot: I {r['act']} the object at ({x:.0f}, {y:.0f}).")
            else:
                typer.echo(f"robot: {r.get('say') or r.get('error')}")


def register(app: typer.Typer) -> None:
    """Add ``dialogue`` to the main app (``understand`` and ``describe`` are in ``ground``)."""
    if not any(getattr(c, "name", None) == "dialogue" for c in app.registered_commands):
        app.command("dialogue")(dialogue_command)
