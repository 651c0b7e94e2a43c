"""Measuring a learned lexicon against a teacher's ground truth (thesis 4.5, issue 8).

The metric helpers the word-learning experiments share:

- :func:`isolation_rate`: the share of positive bags whose most responsible instance is the
  true target (the multiple-instance EM's isolation, 4.3.2);
- :func:`class_scores`, :func:`content_words`, :func:`function_words_grounded`: the learned
  word classes against the teacher's true meanings;
- :func:`read_tests` reads a teacher style's ``tests.jsonl`` (``docs/teacher-styles.md``) and
  says which file, line and field is wrong;
- :func:`nearest_index`: the object nearest a point (how a target given by position is
  matched to perceived objects);
- :class:`Style` wraps a teacher style (a module of :mod:`mirrorsim.language.teachers`, or
  the project's own teacher, :data:`PROJECT`) behind one interface.

The project's teacher (:mod:`mirrorsim.language.teacher`) writes corpora but no test items
and has no listener of its own; :data:`PROJECT` adds both in the interface of
``docs/teacher-styles.md``: test items on new scenes from :func:`~mirrorsim.language.teacher.teach`
(its simple and complex utterances, plus commands "grasp the red one" that fit every object
of the named colour or shape), and the rule-based listener of :mod:`mirrorsim.language.listener`
(the words read by :func:`~mirrorsim.language.teacher.word_meanings`, a relation checked
within :data:`~mirrorsim.language.listener.LISTENER_DEG`), which answers only when the words
fit one object. ``read_by_meanings`` and ``LISTENER_DEG`` are re-exported from there.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from mirrorsim.io import InputError, read_text
from mirrorsim.language.listener import LISTENER_DEG, matching, read_by_meanings

__all__ = [
    "CLASSES",
    "DESCRIBE_AMBIGUITY",
    "GROUNDED",
    "LISTENER_DEG",
    "PROJECT",
    "Style",
    "TestItem",
    "class_scores",
    "content_words",
    "function_words_grounded",
    "isolation_rate",
    "nearest_index",
    "read_by_meanings",
    "read_tests",
]

CLASSES = ("colour", "shape", "size", "spatial", "ungrounded")
#: The classes of grounded words (a function word in one of them is grounded wrongly).
GROUNDED = ("colour", "shape", "size", "spatial")


def isolation_rate(corpus: Any, report: Any) -> tuple[float, int]:
    """Share of positive bags whose most responsible instance is the true target.

    Over every grounded word, in its grounded channel (round-2 multiple-instance fits).

    Parameters
    ----------
    corpus : Corpus or object with ``samples``
        The samples the lexicon was learned from, in the same order, with ``target`` set
        (from the teacher's truth; the learner itself never reads it).
    report : LearnReport
        ``isolation[word]`` (the argmax responsibility per positive bag) and
        ``isolation_rows[word]`` (the sample index of each bag).

    Returns
    -------
    (float, int)
        The share (NaN without bags) and the number of positive bags.
    """
    hits = total = 0
    for w, arg in report.isolation.items():
        rows = report.isolation_rows[w]
        tg = np.array(
            [-1 if corpus.samples[r].target is None else corpus.samples[r].target for r in rows]
        )
        hits += int(np.sum(np.asarray(arg) == tg))
        total += len(rows)
    return (hits / total if total else float("nan")), total


def class_scores(
    lexicon: Any, meanings: Mapping[str, Any], words: Iterable[str]
) -> dict[str, dict[str, float]]:
    """Precision and recall of the learned word class against the teacher's meanings.

    Parameters
    ----------
    lexicon : Lexicon
    meanings : mapping word -> {"channel": str or None, ...}
    words : iterable of str

    Returns
    -------
    dict class -> {"precision", "recall", "n_true", "n_predicted"}
    """
    out = {}
    pairs = [
        (lexicon.word_class(w), (meanings.get(w) or {}).get("channel") or "ungrounded")
        for w in words
    ]
    for c in CLASSES:
        tp = sum(1 for a, b in pairs if a == c and b == c)
        npred = sum(1 for a, _ in pairs if a == c)
        ntrue = sum(1 for _, b in pairs if b == c)
        out[c] = {
            "precision": tp / npred if npred else float("nan"),
            "recall": tp / ntrue if ntrue else float("nan"),
            "n_true": ntrue,
            "n_predicted": npred,
        }
    return out


def content_words(
    lexicon: Any, meanings: Mapping[str, Any], vocabulary: Iterable[str]
) -> tuple[tuple[str, ...], tuple[str, ...], dict[str, str]]:
    """The content words of a vocabulary and which of them are in their true channel.

    Parameters
    ----------
    lexicon : Lexicon
    meanings : mapping word -> {"channel": ...}
        The teacher's true meanings (``truth.json``).
    vocabulary : iterable of str
        The words to judge (e.g. ``corpus.vocabulary()``).

    Returns
    -------
    (content, right, wrong)
        The content words (true channel not null), those whose learned class is that
        channel, and ``{word: learned class}`` for the others.
    """
    content = tuple(w for w in vocabulary if (meanings.get(w) or {}).get("channel"))
    right = tuple(w for w in content if lexicon.word_class(w) == meanings[w]["channel"])
    wrong = {w: lexicon.word_class(w) for w in content if w not in right}
    return content, right, wrong


def function_words_grounded(
    lexicon: Any, meanings: Mapping[str, Any], vocabulary: Iterable[str]
) -> dict[str, str]:
    """The words without a true channel (function words, fillers, typos) that were grounded.

    Words missing from ``meanings`` count as function words.

    Returns
    -------
    dict word -> the grounded class it was given
    """
    return {
        w: lexicon.word_class(w)
        for w in vocabulary
        if not (meanings.get(w) or {}).get("channel") and lexicon.word_class(w) in GROUNDED
    }


def nearest_index(xy: Sequence[Sequence[float]] | np.ndarray, point: Sequence[float]) -> int:
    """Index of the row of ``xy`` (shape (n, 2)) nearest ``point`` (shape (2,))."""
    c = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(c) == 0:
        raise ValueError("nearest_index: no objects")
    return int(np.argmin(np.hypot(*(c - np.asarray(point, dtype=float)).T)))


# -- test items ---------------------------------------------------------------------------


@dataclass(frozen=True)
class TestItem:
    """One line of a style's ``tests.jsonl`` (``docs/teacher-styles.md``).

    Attributes
    ----------
    line : int
        1-based line in the file.
    image : str
        The image, relative to the tests file.
    kind : str
        ``"simple"``, ``"complex"`` or ``"command"``.
    utterance : str
    target_xy : tuple of float, shape (2,)
    landmark_xy : tuple of float or None
    objects : tuple of dict
        The scene's true objects (``xy``, ``bbox``, ``colour``, ``shape``, ``size``).
    matching : tuple of int
        Indices into ``objects`` that the words fit, by the style's meanings.
    """

    __test__ = False  # not a pytest class

    line: int
    image: str
    kind: str
    utterance: str
    target_xy: tuple[float, float]
    landmark_xy: tuple[float, float] | None
    objects: tuple[Mapping[str, Any], ...]
    matching: tuple[int, ...]

    @property
    def target(self) -> int:
        """Index into ``objects`` of the target (the object nearest ``target_xy``)."""
        return nearest_index([o["xy"] for o in self.objects], self.target_xy)


_KINDS = ("simple", "complex", "command")


def _point(value: Any, path: Path, line: int, field: str) -> tuple[float, float]:
    ok = (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, (int, float)) and np.isfinite(v) for v in value)
    )
    if not ok:
        raise InputError(
            f"expected [x, y] (two finite numbers), found {value!r}",
            path=path,
            line=line,
            field=field,
        )
    return float(value[0]), float(value[1])


def read_tests(path: str | Path) -> tuple[TestItem, ...]:
    """Read and check a style's ``tests.jsonl``.

    Parameters
    ----------
    path : path of the file

    Returns
    -------
    tuple of TestItem

    Raises
    ------
    InputError
        Naming the file, the line and the field, and what was expected.
    """
    path = Path(path)
    text = read_text(path)  # missing, unreadable or not UTF-8: an InputError naming the file
    items = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise InputError(
                f"not JSON: {exc.msg} (column {exc.colno})", path=path, line=lineno
            ) from None
        if not isinstance(rec, dict):
            raise InputError(
                f"expected a JSON object, found {type(rec).__name__}", path=path, line=lineno
            )
        for key in ("image", "utterance"):
            if not isinstance(rec.get(key), str) or not rec[key].strip():
                raise InputError("expected a non-empty string", path=path, line=lineno, field=key)
        kind = rec.get("kind")
        if kind not in _KINDS:
            raise InputError(
                f"expected one of {', '.join(_KINDS)}, found {kind!r}",
                path=path,
                line=lineno,
                field="kind",
            )
        objs = rec.get("objects")
        if not isinstance(objs, list) or not objs:
            raise InputError(
                "expected a non-empty list of objects", path=path, line=lineno, field="objects"
            )
        for k, o in enumerate(objs):
            if not isinstance(o, dict):
                raise InputError(
                    f"object {k}: expected a JSON object", path=path, line=lineno, field="objects"
                )
            _point(o.get("xy"), path, lineno, f"objects[{k}].xy")
        target = _point(rec.get("target_xy"), path, lineno, "target_xy")
        lm = rec.get("landmark_xy")
        landmark = None if lm is None else _point(lm, path, lineno, "landmark_xy")
        match = rec.get("matching", [])
        if not isinstance(match, list) or not all(
            isinstance(i, int) and 0 <= i < len(objs) for i in match
        ):
            raise InputError(
                f"expected a list of object indices in [0, {len(objs)}), found {match!r}",
                path=path,
                line=lineno,
                field="matching",
            )
        items.append(
            TestItem(
                lineno,
                rec["image"],
                kind,
                rec["utterance"],
                target,
                landmark,
                tuple(objs),
                tuple(match),
            )
        )
    if not items:
        raise InputError("no test items (the file is empty)", path=path)
    return tuple(items)


# -- styles -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Style:
    """A teacher style behind the interface of ``docs/teacher-styles.md``.

    Attributes
    ----------
    name : str
    description : str
    write_corpus : callable (out, n, seed) -> {"corpus", "truth", "images"}
    write_tests : callable (out, n, seed) -> Path of tests.jsonl
    listen : callable (objects, utterance) -> int or None
    development : bool
        Whether the learner was developed on this style (its figures then prove less).
    """

    name: str
    description: str
    write_corpus: Callable[..., Mapping[str, Path]]
    write_tests: Callable[..., Path]
    listen: Callable[[list[dict[str, Any]], str], int | None]
    development: bool = False

    @classmethod
    def from_module(cls, module: ModuleType, development: bool = False) -> Style:
        """Wrap a style module (``NAME``, ``DESCRIPTION``, ``write_corpus``, ``write_tests``,
        ``listen``).

        Raises
        ------
        ValueError
            Naming what the module lacks.
        """
        missing = [
            a
            for a in ("NAME", "DESCRIPTION", "write_corpus", "write_tests", "listen")
            if not hasattr(module, a)
        ]
        if missing:
            raise ValueError(
                f"teacher style module {module.__name__!r} lacks {', '.join(missing)} "
                "(see docs/teacher-styles.md)"
            )
        return cls(
            str(module.NAME),
            str(module.DESCRIPTION),
            _StampingTruth(module.write_corpus),
            module.write_tests,
            module.listen,
            development,
        )


class _StampingTruth:
    """``write_corpus`` of a style, then its ``truth.json`` stamped with the version
    (:func:`mirrorsim.io.stamp_json_file`: the styles import nothing from mirrorsim).

    A class rather than a closure so that a :class:`Style` still pickles (the
    teacher-transfer experiment sends styles to worker processes): the wrapped function
    pickles by its module and name.
    """

    def __init__(self, write_corpus: Callable[..., Mapping[str, Path]]) -> None:
        self.write_corpus = write_corpus
        functools.update_wrapper(self, write_corpus)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_StampingTruth, (self.write_corpus,))

    def __call__(self, *args: Any, **kwargs: Any) -> Mapping[str, Path]:
        from mirrorsim.io import stamp_json_file

        paths = self.write_corpus(*args, **kwargs)
        if "truth" in paths:
            stamp_json_file(paths["truth"])
        return paths


#: The describer's margin in the experiments that measure descriptions (describing, gre3d3,
#: teacher-transfer): a description is clear when no other object is at least this share as
#: probable as the target under the (calibrated) understanding.
DESCRIBE_AMBIGUITY = 0.1


def _project_listen(objects: list[dict[str, Any]], utterance: str) -> int | None:
    """The project listener: the one object the words fit (teacher's meanings), or None."""
    cand = matching(objects, utterance)
    return cand[0] if len(cand) == 1 else None


def _scene_objects(scene: Any) -> list[dict[str, Any]]:
    from mirrorsim.language.scene import outline

    out = []
    for o in scene.objects:
        poly = outline(o)
        out.append(
            {
                "xy": [float(v) for v in o.center],
                "bbox": [float(v) for v in (*poly.min(axis=0), *poly.max(axis=0))],
                "colour": o.colour,
                "shape": o.kind,
                "size": o.size,
            }
        )
    return out


def _project_corpus(out: str | Path, n: int = 270, seed: int = 0) -> dict[str, Path]:
    from mirrorsim.language.teacher import TeacherParams, write_lesson

    return write_lesson(out, np.random.default_rng(seed), TeacherParams(n_samples=int(n)))


_VERBS = ("grasp", "point at", "pick up", "show me")


def _project_tests(out: str | Path, n: int = 200, seed: int = 1) -> Path:
    """Test items of the project's teacher on new scenes: 4/5 described, 1/5 commands."""
    from mirrorsim.io import atomic_write_text
    from mirrorsim.language.scene import SHAPE_KINDS, random_scene, render_scene
    from mirrorsim.language.teacher import SHAPE_WORDS, TeacherParams, teach
    from mirrorsim.sim.shapes_render import write_png

    out = Path(out)
    (out / "img").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    n = int(n)
    n_cmd = n // 5
    params = TeacherParams(n_samples=max(1, n - n_cmd))
    lesson = teach(rng, params)
    lines = []
    for k, (scene, rec) in enumerate(zip(lesson.scenes, lesson.records, strict=True)):
        tr = lesson.truth["lines"][str(k + 1)]
        name = f"img/t{k + 1:04d}.png"
        write_png(out / name, render_scene(scene, rng))
        objs = _scene_objects(scene)
        lines.append(
            {
                "image": name,
                "kind": tr["kind"],
                "utterance": rec["utterance"],
                "target_xy": tr["target_xy"],
                "landmark_xy": tr.get("landmark_xy"),
                "objects": objs,
                "matching": matching(objs, rec["utterance"]),
            }
        )
    shape_word = {
        kind: next(w for w, c in SHAPE_WORDS.items() if c == kind) for kind in SHAPE_KINDS
    }
    for k in range(n_cmd):
        scene = random_scene(rng, params.spec)
        t = int(rng.integers(len(scene.objects)))
        tgt = scene.objects[t]
        # the attribute the target shares with the most others: commands that need questions
        share = {
            "colour": sum(o.colour == tgt.colour for o in scene.objects),
            "shape": sum(o.kind == tgt.kind for o in scene.objects),
        }
        attr = max(share, key=lambda a: (share[a], rng.random()))
        verb = _VERBS[int(rng.integers(len(_VERBS)))]
        np_ = f"the {tgt.colour} one" if attr == "colour" else f"the {shape_word[tgt.kind]}"
        utt = f"please {verb} {np_}" if rng.random() < 0.5 else f"{verb} {np_}"
        name = f"img/c{k + 1:04d}.png"
        write_png(out / name, render_scene(scene, rng))
        objs = _scene_objects(scene)
        lines.append(
            {
                "image": name,
                "kind": "command",
                "utterance": utt,
                "target_xy": [float(v) for v in tgt.center],
                "landmark_xy": None,
                "objects": objs,
                "matching": matching(objs, np_),
            }
        )
    path = out / "tests.jsonl"
    atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in lines))
    return path


#: The project's own teacher (:mod:`mirrorsim.language.teacher`) as a style; the learner was
#: developed on it.
PROJECT = Style(
    "project",
    "mirrorsim's own simulated teacher (language/teacher.py), written together with the learner: "
    "640 x 480 renders of 3-5 shapes, pointing from the image border with 4 degrees of noise "
    "(8 % at the neighbour), 'the red circle left of the blue square' and a few frames.",
    _project_corpus,
    _project_tests,
    _project_listen,
    development=True,
)
