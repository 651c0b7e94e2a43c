"""Every command fed mutated input files: never a traceback, exit 2 naming the file (and the
line or field), nothing half-written (issue 10, part 4).

Each (command, reader) pair gets a property test: a valid file made by the tool itself is
mutated (bytes: truncated, cut, spliced, flipped, a huge cell, binary; or structure: a value
replaced by one of another type, a key dropped or added, a list shortened or lengthened, the
format or version changed) and the command is run on it in-process. Whatever the input, the
command must either succeed, writing a complete output file that carries the version, or
fail with a message (exit 2, or 1 where the command documents it: a question the robot
cannot answer), leaving no output file and no temporary file behind.

The examples are derandomised, so a CI failure is reproducible with the same command:
``.venv/bin/python -m pytest tests/fuzz -q``.
"""

from __future__ import annotations

import copy
import json
import struct
import tempfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mirrorsim import __version__

FUZZ = settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# ------------------------------------------------------------------------- mutations

#: Byte strings that readers find hard: empty, non-numbers, NUL, bad UTF-8, a BOM, quotes,
#: separators, numbers too long for int(), JSON nested too deep.
SPECIAL = (
    b"",
    b"nan",
    b"inf",
    b"-inf",
    b"1e999",
    b"\x00",
    b"\xff\xfe\xfd",
    b"\xef\xbb\xbf",
    b'"',
    b",",
    b"\n",
    b"\r\n",
    b",,,,,,,,",
    b"9" * 5000,
    b"[" * 5000,
    b"{" * 3000,
    "é\u2028".encode(),
    b"null",
    b"-0",
    b"1e-320",
    b"true",
    b'{"a": [1, 2]}',
)


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes) -> bytes:
    """One to three byte-level mutations of ``data``."""
    for _ in range(draw(st.integers(1, 3))):
        n = len(data)
        i = draw(st.integers(0, n))
        j = draw(st.integers(i, min(n, i + 64)))
        kind = draw(
            st.sampled_from(
                ("truncate", "insert", "delete", "replace", "flip", "huge", "binary", "lines")
            )
        )
        if kind == "truncate":
            data = data[:i]
        elif kind == "insert":
            data = data[:i] + draw(st.sampled_from(SPECIAL) | st.binary(max_size=8)) + data[i:]
        elif kind == "delete":
            data = data[:i] + data[j:]
        elif kind == "replace":
            data = data[:i] + draw(st.sampled_from(SPECIAL)) + data[j:]
        elif kind == "flip" and n:
            k = min(i, n - 1)
            data = data[:k] + bytes([data[k] ^ draw(st.integers(1, 255))]) + data[k + 1 :]
        elif kind == "huge":  # one cell or line far over any sensible size (and csv's limit)
            data = data[:i] + b"7" * 200_000 + data[i:]
        elif kind == "binary":
            data = draw(st.binary(min_size=0, max_size=64))
        elif kind == "lines":  # lines dropped, doubled or swapped
            lines = data.split(b"\n")
            a = draw(st.integers(0, len(lines) - 1))
            b = draw(st.integers(0, len(lines) - 1))
            op = draw(st.sampled_from(("drop", "double", "swap")))
            if op == "drop":
                del lines[a]
            elif op == "double":
                lines.insert(a, lines[b])
            else:
                lines[a], lines[b] = lines[b], lines[a]
            data = b"\n".join(lines)
    return data


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**6)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


def _slots(doc: Any, depth: int = 0) -> list[tuple[Any, Any]]:
    """Every (container, key or index) in a JSON document."""
    out: list[tuple[Any, Any]] = []
    items = (
        doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    )
    for k, v in items:
        out.append((doc, k))
        if depth < 6:
            out.extend(_slots(v, depth + 1))
    return out


@st.composite
def mutated_json(draw: st.DrawFn, doc: Any) -> Any:
    """One to three structural mutations of a JSON document (a deep copy)."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        slots = _slots(doc)
        if not slots:
            return draw(JSON_VALUES)
        parent, key = draw(st.sampled_from(slots))
        kind = draw(st.sampled_from(("replace", "delete", "add", "shorten", "lengthen", "version")))
        value = parent[key]
        if kind == "replace":
            parent[key] = draw(JSON_VALUES)
        elif kind == "delete":
            del parent[key]
        elif kind == "add" and isinstance(value, dict):
            value[draw(st.text(max_size=6))] = draw(JSON_VALUES)
        elif kind == "shorten" and isinstance(value, list) and value:
            del value[draw(st.integers(0, len(value) - 1))]
        elif kind == "lengthen" and isinstance(value, list):
            value.append(copy.deepcopy(value[0]) if value else draw(JSON_VALUES))
        elif kind == "version" and isinstance(doc, dict):  # a file of another version / kind
            field = draw(st.sampled_from(("version", "format", "mirrorsim_version")))
            doc[field] = draw(st.sampled_from((0, 2, 99, "1", None, "mirrorsim-other", "9.9.9")))
    return doc


# ------------------------------------------------------------------------- the rule


def check(
    res,
    fuzzed: Path,
    out: Path | None,
    *,
    may_refuse: tuple[int, ...] = (),
    where: tuple[str, ...] = (),
) -> None:
    """The rule of issue 10: no traceback; exit 0, or 2 with a message naming ``fuzzed``
    (and the words of ``where``, e.g. ``"line "``), or another code of ``may_refuse`` where
    the command documents one (1: a question the robot cannot answer; 3: learn object's
    refusal of a non-physical estimate); nothing half-written."""
    assert res.crash is None, f"a traceback escaped: {res.crash.splitlines()[-1]}\n{res.crash}"
    assert "Traceback" not in res.err and "Traceback" not in res.out, res.err
    allowed = {0, 2, *may_refuse}
    assert res.code in allowed, res
    if res.code == 2:
        msg = res.err.strip()
        assert msg.startswith("error: "), f"no 'error: ...' message on stderr: {msg!r}"
        assert str(fuzzed) in msg, f"the message does not name {fuzzed}: {msg!r}"
        assert all(w in msg for w in where), f"the message names no {where}: {msg!r}"
    if out is not None:
        made = list(out.parent.iterdir()) if out.parent.is_dir() else []
        leftovers = [p.name for p in made if p.name.endswith(".tmp")]
        assert not leftovers, f"temporary files left behind: {leftovers}"
        if res.code != 0:
            assert not out.exists(), f"{out} written by a command that failed"
        elif out.suffix == ".json":
            doc = json.loads(out.read_text())  # complete, and stamped
            assert doc["mirrorsim_version"] == __version__


def _fresh(tmp_root: Path, name: str) -> Path:
    return Path(tempfile.mkdtemp(dir=tmp_root)) / name


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz-runs")


# (name, input kind, argv builder(fuzzed file, valid files, out), out name, other exit codes
# the command documents, stdin)
Argv = Callable[[str, dict[str, Path], str], list[str]]
TARGETS: dict[str, tuple[str, Argv, str | None, tuple[int, ...], bytes]] = {
    "learn object <- TRIALS.csv": (
        "trials",
        lambda f, v, o: ["learn", "object", "--data", f, "--dt", "0.01", "--out", o],
        "model.json",
        (3,),
        b"",
    ),
    "recognize <- OBS.csv": (
        "obs",
        lambda f, v, o: (
            ["recognize", "--scene", str(v["scene"]), "--observations", f]
            + ["--particles", "30", "--out", o]
        ),
        "result.json",
        (),
        b"",
    ),
    "repertoire learn <- DEMOS.csv": (
        "demos",
        lambda f, v, o: ["repertoire", "learn", "--demos", f, "--out", o, "--no-refine"],
        "repertoire.json",
        (),
        b"",
    ),
    "recognize <- SCENE.json": (
        "scene",
        lambda f, v, o: (
            ["recognize", "--scene", f, "--observations", str(v["obs"])]
            + ["--particles", "30", "--out", o]
        ),
        "result.json",
        (),
        b"",
    ),
    "recognize <- REPERTOIRE.json": (
        "repertoire",
        lambda f, v, o: (
            ["recognize", "--repertoire", f, "--observations", str(v["obs"])]
            + ["--particles", "30", "--out", o]
        ),
        "result.json",
        (),
        b"",
    ),
    "repertoire demos <- SCENE.json": (
        "scene",
        lambda f, v, o: ["repertoire", "demos", "--scene", f, "--out", o, "--trials", "1"],
        "demos.csv",
        (),
        b"",
    ),
    "ground understand <- LEXICON.json": (
        "lexicon",
        lambda f, v, o: (
            ["ground", "understand", "the red circle left of the blue square"]
            + ["--lexicon", f, "--image", str(v["image"])]
        ),
        None,
        (1,),
        b"",
    ),
    "ground describe <- LEXICON.json": (
        "lexicon",
        lambda f, v, o: (
            ["ground", "describe", "--lexicon", f, "--image", str(v["image"])]
            + ["--target", "160,160"]
        ),
        None,
        (1,),
        b"",
    ),
    "dialogue <- LEXICON.json": (
        "lexicon",
        lambda f, v, o: ["dialogue", "--lexicon", f, "--image", str(v["image"]), "--jsonl"],
        None,
        (1,),
        b'{"say": "point at the red one"}\n{"answer": "yes"}\n{"say": "grasp the square"}\n',
    ),
    "ground learn <- CORPUS.jsonl": (
        "corpus",
        lambda f, v, o: ["ground", "learn", f, "--out", o, "--min-count", "2"],
        "lexicon.json",
        (),
        b"",
    ),
    "ground perceive <- IMAGE": (
        "image",
        lambda f, v, o: ["ground", "perceive", f],
        None,
        (),
        b"",
    ),
    "ground understand <- IMAGE": (
        "image",
        lambda f, v, o: (
            ["ground", "understand", "the red circle", "--lexicon", str(v["lexicon"])]
            + ["--image", f]
        ),
        None,
        (1,),
        b"",
    ),
    "ground describe <- IMAGE": (
        "image",
        lambda f, v, o: (
            ["ground", "describe", "--lexicon", str(v["lexicon"]), "--image", f]
            + ["--target", "160,160"]
        ),
        None,
        (1,),
        b"",
    ),
    "dialogue <- IMAGE": (
        "image",
        lambda f, v, o: ["dialogue", "--lexicon", str(v["lexicon"]), "--image", f, "--jsonl"],
        None,
        (1,),
        b'{"say": "point at the red one"}\n',
    ),
}

JSON_KINDS = {"scene", "repertoire", "lexicon"}


def _run(name: str, data: bytes, valid: dict[str, Path], scratch: Path, cli) -> None:
    kind, argv, out_name, may_refuse, stdin = TARGETS[name]
    folder = Path(tempfile.mkdtemp(dir=scratch))
    fuzzed = folder / valid[kind].name
    if kind == "corpus":  # keep the corpus's images and sidecar beside it
        fuzzed = valid[kind].parent / f"fuzzed-{folder.name}.jsonl"
    fuzzed.write_bytes(data)
    out = None if out_name is None else folder / "out" / out_name
    res = cli(argv(str(fuzzed), valid, "" if out is None else str(out)), stdin)
    where = ("line ",) if fuzzed.suffix == ".csv" else ()
    check(res, fuzzed, out, may_refuse=may_refuse, where=where)


#: ``ground learn`` learns for seconds on every corpus it can read: fewer examples.
SLOW_TARGETS = {"ground learn <- CORPUS.jsonl"}


@pytest.mark.parametrize("name", sorted(set(TARGETS) - SLOW_TARGETS))
@FUZZ
@given(data=st.data())
def test_mutated_bytes_never_crash_a_command(name, data, valid, scratch, cli):
    kind = TARGETS[name][0]
    original = valid[kind].read_bytes()
    _run(name, data.draw(mutated_bytes(original), label="file"), valid, scratch, cli)


@pytest.mark.parametrize("name", sorted(SLOW_TARGETS))
@settings(FUZZ, max_examples=3)
@given(data=st.data())
def test_mutated_bytes_never_crash_a_slow_command(name, data, valid, scratch, cli):
    kind = TARGETS[name][0]
    original = valid[kind].read_bytes()
    _run(name, data.draw(mutated_bytes(original), label="file"), valid, scratch, cli)


@pytest.mark.parametrize("name", sorted(n for n, t in TARGETS.items() if t[0] in JSON_KINDS))
@FUZZ
@given(data=st.data())
def test_mutated_json_structure_never_crashes_a_command(name, data, valid, scratch, cli):
    kind = TARGETS[name][0]
    doc = json.loads(valid[kind].read_text())
    mutated = data.draw(mutated_json(doc), label="document")
    _run(name, json.dumps(mutated).encode(), valid, scratch, cli)


@FUZZ
@given(data=st.data())
def test_mutated_corpus_records_are_read_or_skipped_with_a_reason(data, valid, scratch):
    """The corpus reader itself (``ground learn`` spends seconds learning after it): a
    mutated record is read or skipped with its line and a reason, never an exception."""
    from mirrorsim.io import InputError
    from mirrorsim.language.corpus import read_corpus

    lines = valid["corpus"].read_text().splitlines()
    k = data.draw(st.integers(0, len(lines) - 1), label="line")
    rec = data.draw(mutated_json(json.loads(lines[k])), label="record")
    lines[k] = json.dumps(rec)
    path = valid["corpus"].parent / f"records-{k}.jsonl"
    path.write_text("\n".join(lines) + "\n")
    try:
        corpus = read_corpus(path)
    except InputError as exc:  # only the file as a whole may be refused
        assert exc.path == str(path), exc
        return
    assert len(corpus) + len(corpus.skipped) == len(lines)
    assert all(line == k + 1 and reason for line, reason in corpus.skipped), corpus.skipped


# ------------------------------------------------------------------------- named cases


def _png(
    width: int, height: int, *, color_type: int = 2, depth: int = 8, rows: bytes | None = None
):
    """A PNG whose header claims ``width`` x ``height`` (its data may be short or absent)."""

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body))

    ihdr = struct.pack(">IIBBBBB", width, height, depth, color_type, 0, 0, 0)
    body = zlib.compress(rows if rows is not None else b"\x00" * 16)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", body) + chunk(b"IEND", b"")


def _images(valid: dict[str, Path]) -> dict[str, bytes]:
    png = valid["image"].read_bytes()
    return {
        "zero-size": b"",
        "not an image": b"this is a text file, not a picture\n",
        "truncated": png[: len(png) // 3],
        "header only": png[:33],
        "huge (claims 60000 x 60000)": _png(60000, 60000),
        "one pixel": _png(1, 1, rows=b"\x00\xff\x00\x00"),
        "grey, 16 bit": _png(4, 4, color_type=0, depth=16, rows=(b"\x00" + b"\x80" * 8) * 4),
        "RGBA": _png(2, 2, color_type=6, rows=(b"\x00" + b"\xff" * 8) * 2),
        "a line 1 px high": _png(5000, 1, rows=b"\x00" + b"\x10" * 15000),
        "JPEG magic, then junk": b"\xff\xd8\xff\xe0" + b"\x00" * 64,
    }


IMAGE_CASES = (
    "zero-size",
    "not an image",
    "truncated",
    "header only",
    "huge (claims 60000 x 60000)",
    "one pixel",
    "grey, 16 bit",
    "RGBA",
    "a line 1 px high",
    "JPEG magic, then junk",
)


@pytest.mark.parametrize("case", IMAGE_CASES)
@pytest.mark.parametrize("name", sorted(n for n, t in TARGETS.items() if t[0] == "image"))
def test_bad_images_are_refused_or_read(name, case, valid, scratch, cli):
    _run(name, _images(valid)[case], valid, scratch, cli)


def _other_versions(valid: dict[str, Path]) -> list[tuple[str, str, Any]]:
    """(target, case, document): files of another version, kind or shape."""
    scene = json.loads(valid["scene"].read_text())
    rep = json.loads(valid["repertoire"].read_text())
    lex = json.loads(valid["lexicon"].read_text())
    cases: list[tuple[str, str, Any]] = []
    for target in ("recognize <- SCENE.json", "repertoire demos <- SCENE.json"):
        cases += [
            (target, "a newer writer", {**scene, "mirrorsim_version": "99.0"}),
            (target, "no version", {k: v for k, v in scene.items() if k != "mirrorsim_version"}),
            (target, "3-D start, 2-D targets", {**scene, "start": [0.0, 0.0, 0.0]}),
            (target, "a repertoire instead", rep),
            (target, "a list", [scene]),
        ]
    for v in (0, 2, "1", None):
        cases.append(("recognize <- REPERTOIRE.json", f"version {v!r}", {**rep, "version": v}))
    cases += [
        ("recognize <- REPERTOIRE.json", "a scene instead", scene),
        ("recognize <- REPERTOIRE.json", "3-D", {**rep, "dim": 3}),
        (
            "recognize <- REPERTOIRE.json",
            "no version",
            {k: v for k, v in rep.items() if k != "mirrorsim_version"},
        ),
    ]
    for v in (0, 2, "1", None):
        cases.append(("ground understand <- LEXICON.json", f"version {v!r}", {**lex, "version": v}))
    cases += [
        ("ground understand <- LEXICON.json", "a scene instead", scene),
        (
            "ground understand <- LEXICON.json",
            "no version",
            {k: v for k, v in lex.items() if k != "mirrorsim_version"},
        ),
        (
            "ground understand <- LEXICON.json",
            "a newer writer",
            {**lex, "mirrorsim_version": "99.0"},
        ),
        (
            "ground understand <- LEXICON.json",
            "items a list",
            {**lex, "items": list(lex["items"].values())},
        ),
        (
            "ground describe <- LEXICON.json",
            "channels of another sensor",
            {**lex, "channels": ["depth"]},
        ),
    ]
    return cases


def test_files_of_other_versions_and_shapes(valid, scratch, cli):
    for target, case, doc in _other_versions(valid):
        try:
            _run(target, json.dumps(doc).encode(), valid, scratch, cli)
        except AssertionError as exc:
            raise AssertionError(f"{target}, {case}: {exc}") from None
