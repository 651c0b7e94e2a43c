"""Word learning and language use across teachers (thesis 4.3-4.5; issue 8, part 4).

A lexicon is learned on each teacher style (the project's own teacher,
:data:`mirrorsim.language.evaluation.PROJECT`, and the independently written styles of
:mod:`mirrorsim.language.teachers`) and used on the new scenes of every style. The result is a
learn-style x test-style matrix of

- understanding: the referent found (the perceived object nearest the item's ``target_xy``)
  for the test style's simple and complex items, from the words alone;
- describing: our describer (:func:`mirrorsim.language.describe.describe`) describes each
  simple / complex test target with the learned lexicon, and the test style's own
  ``listen()`` resolves the description (a word of the learn style that the test style does
  not use is a word its listener cannot read: that is what the off-diagonal shows);
- dialogue: for the test style's command items, the dialogue manager
  (:func:`mirrorsim.language.dialogue.respond`) with an oracle that answers each yes/no
  question from the truth (yes iff the target is in the set the question designates);
  success is acting on the target, and the number of questions is set beside
  ``ceil(log2 n)``, ``n`` the objects the command's words fit (``matching``);

and, per learn style (they depend on the corpus only): the positive instances the
multiple-instance EM isolates, the content words grounded in their true channel and the
function words grounded at all, against the learn style's ``truth.json``. A learning curve per
style (25 to 2,000 utterances; quick: 25, 100, 270) gives the content words right and the
understanding on the same style's new scenes.

The held-out style (``teachers.HELD_OUT``) runs only when the environment variable
``MIRRORSIM_HELDOUT=1`` is set; by default the project's teacher and the development styles
(``teachers.DEVELOPMENT``) run, and every comparison says whether its style is one the
learner was developed on.

Why this module is long (issue 11): it is one experiment (one thesis table, one ``main``), and
its helpers are the steps of the learn x test matrix (write, read, learn, evaluate, dialogue
trials, plots) that no other module uses; what other experiments share lives in
:mod:`mirrorsim.language.evaluation`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.language.evaluation import (
    DESCRIBE_AMBIGUITY,
    PROJECT,
    Style,
    TestItem,
    content_words,
    function_words_grounded,
    isolation_rate,
    nearest_index,
    read_tests,
)
from mirrorsim.plotting import new_figure, save_figure

NAME = "teacher-transfer"
TITLE = "Word learning and language use across teachers"
THESIS = "4.3-4.5 (issue 8)"
CHAPTER = 4
#: Wall seconds the quick version should take on 2 free cores (its 3 styles measured 112 s
#: CPU in all, in one process, on 2026-12-17); the demo starts the longest experiments first.
QUICK_SECONDS = 60.0

#: The environment variable that adds the held-out style.
HELDOUT_ENV = "MIRRORSIM_HELDOUT"
#: Utterances of the lexicon of the matrix (the thesis-sized corpus of issue 8).
N_MATRIX = 270
CURVE = (25, 50, 100, 200, 500, 1000, 2000)
QUICK_CURVE = (25, 100, 270)
N_TEST, N_TEST_QUICK = 200, 30

__all__ = [
    "CURVE",
    "HELDOUT_ENV",
    "QUICK_CURVE",
    "StyleData",
    "dialogue_trial",
    "evaluate",
    "main",
    "read_style",
    "styles_to_run",
    "write_style",
]


def _heldout_requested() -> bool:
    return os.environ.get(HELDOUT_ENV, "0").strip().lower() not in ("", "0", "false", "no")


def styles_to_run(include_heldout: bool | None = None) -> tuple[list[Style], list[str]]:
    """The styles of a run: the project's teacher, the development styles, the held-out one.

    Parameters
    ----------
    include_heldout : bool, optional
        Add ``teachers.HELD_OUT`` (default: when ``MIRRORSIM_HELDOUT=1``).

    Returns
    -------
    (styles, missing)
        The styles, and the names of development styles whose module is not there (yet).

    Raises
    ------
    ModuleNotFoundError
        If the held-out style is asked for and its module is missing.
    """
    from mirrorsim.language import teachers

    if include_heldout is None:
        include_heldout = _heldout_requested()
    styles, missing = [PROJECT], []
    for name in teachers.DEVELOPMENT:
        try:
            styles.append(Style.from_module(teachers.load(name), development=True))
        except ModuleNotFoundError as exc:
            if exc.name != f"{teachers.__name__}.{name}":
                raise
            missing.append(name)
    if include_heldout:
        styles.append(Style.from_module(teachers.load(teachers.HELD_OUT), development=False))
    return styles, missing


def _as_style(s: Style | ModuleType | str) -> Style:
    if isinstance(s, Style):
        return s
    if isinstance(s, ModuleType):
        return Style.from_module(s)
    if s == PROJECT.name:
        return PROJECT
    from mirrorsim.language import teachers

    return Style.from_module(teachers.load(s), development=s != teachers.HELD_OUT)


class StyleData(NamedTuple):
    """One style's training corpus and test items, perceived.

    Attributes
    ----------
    style : Style
    corpus : Corpus
        Samples with ``target`` / ``landmark`` from the truth (for evaluation only).
    meanings : dict
        ``truth.json``'s word meanings.
    tests : tuple of TestItem
    perceived : tuple
        Per test item, the perceived objects of its image (empty where none were found).
    """

    style: Style
    corpus: Any
    meanings: dict
    tests: tuple[TestItem, ...]
    perceived: tuple[tuple[Any, ...], ...]


def write_style(style: Style, folder: Path, n_train: int, n_test: int, seed: int) -> dict:
    """Write a style's corpus (seed ``2 seed``) and test items (seed ``2 seed + 1``).

    Returns
    -------
    dict with the paths ``corpus``, ``truth`` and ``tests``
    """
    folder = Path(folder)
    paths = style.write_corpus(folder / "train", n=n_train, seed=2 * seed)
    tests = style.write_tests(folder / "test", n=n_test, seed=2 * seed + 1)
    return {"corpus": Path(paths["corpus"]), "truth": Path(paths["truth"]), "tests": Path(tests)}


def read_style(style: Style, paths: dict, *, cache: bool | None = None) -> StyleData:
    """Read (perceiving the images) what :func:`write_style` wrote.

    Parameters
    ----------
    style : Style
    paths : dict from :func:`write_style`
    cache : bool or None
        The perception caches beside the corpus and the tests (True: write them; None: use
        them where valid), as :func:`mirrorsim.language.corpus.perceive_images`.

    Raises
    ------
    InputError
        If the style's ``truth.json`` has no ``meanings`` or a file is malformed.
    """
    from mirrorsim.io import InputError, read_json
    from mirrorsim.language.corpus import perceive_images, read_corpus

    truth = read_json(paths["truth"])
    if not isinstance(truth, dict) or not isinstance(truth.get("meanings"), dict):
        raise InputError(
            "expected an object with 'meanings'", path=paths["truth"], field="meanings"
        )
    corpus = read_corpus(paths["corpus"], truth=truth, cache=cache)
    tests_path = paths["tests"]
    items = read_tests(tests_path)
    seen = perceive_images(tests_path, [it.image for it in items], cache=cache)
    perceived = []
    for it in items:
        objs, size = seen.get((tests_path.parent / it.image).resolve(), (None, None))
        perceived.append(tuple(objs) if objs and size is not None else ())
    return StyleData(style, corpus, truth["meanings"], items, tuple(perceived))


class Learned(NamedTuple):
    """A lexicon learned on a prefix of a style's corpus, with its measures."""

    lexicon: Any
    report: Any
    samples: tuple  # with targets, for calibration and isolation
    seconds: float  # CPU


def learn(data: StyleData, n: int) -> Learned | None:
    """Learn on the samples of the first ``n`` corpus lines (None if the learner refuses)."""
    from mirrorsim.language.lexicon import learn_lexicon

    samples = tuple(s for s in data.corpus.samples if s.line <= n)
    blind = [replace(s, target=None, landmark=None) for s in samples]  # the learner never sees them
    c0 = time.process_time()
    try:
        lex, rep = learn_lexicon(blind, return_report=True)
    except ValueError:
        return None
    return Learned(lex, rep, samples, time.process_time() - c0)


def _style_work(
    style: Style, folder: Path, learn_sizes: tuple[int, ...], n_test: int, seed: int
) -> tuple[dict, dict[int, tuple | None], dict[str, float]]:
    """One style's part that needs no other style: write, perceive, learn every size.

    Runs in a worker process (one per style) when there are several cores, so it returns
    what pickles: the paths (the perception is cached beside the files), and per size the
    lexicon, the learner's report and its CPU seconds (None where the learner refused).
    """
    c0 = time.process_time()
    paths = write_style(style, folder, max(learn_sizes), n_test, seed)
    data = read_style(style, paths, cache=True)
    c1 = time.process_time()
    out = {}
    for n in learn_sizes:
        lr = learn(data, n)
        out[n] = None if lr is None else (lr.lexicon, lr.report, lr.seconds)
    c2 = time.process_time()
    return paths, out, {"write and perceive": c1 - c0, "learn": c2 - c1}


def _params(learned: Learned, quick: bool):
    from mirrorsim.language.understanding import UnderstandParams, calibrate_temperature

    grid = np.geomspace(0.1, 10.0, 9 if quick else 21)
    t = calibrate_temperature(learned.lexicon, learned.samples, grid)
    return UnderstandParams(temperature=t)


def _designated(reply: dict, objects) -> set[int]:
    """The perceived objects a question designates (``points_at``: one point or a list)."""
    pts = reply.get("points_at")
    if pts is None:
        return set()
    arr = np.asarray(pts, dtype=float).reshape(-1, 2)
    xy = [o.centroid for o in objects]
    return {nearest_index(xy, p) for p in arr}


def dialogue_trial(lexicon, objects, utterance: str, target: int, params, max_questions: int):
    """Run one command through the dialogue with an oracle answering from the truth.

    :func:`mirrorsim.language.dialogue.converse` gives the command and the oracle answers each
    yes/no question: yes iff ``target`` is among the objects the question designates
    (``points_at``, one point or a list).

    Parameters
    ----------
    lexicon : Lexicon
    objects : sequence of ObjectFeatures, length n
    utterance : str
        The command ("please grasp the object which is blue").
    target : int
        Index into ``objects`` of the true referent.
    params : UnderstandParams
    max_questions : int
        Give up after this many questions.

    Returns
    -------
    (bool, int, str)
        Whether the robot acted on the target, the questions asked, and its last reply.
    """
    from mirrorsim.language.dialogue import DialogueState, converse
    from mirrorsim.language.understanding import LexiconLanguage

    state = DialogueState(LexiconLanguage(lexicon, tuple(objects), params))
    conv = converse(
        state,
        utterance,
        lambda q: target in _designated(q, objects),
        max_questions=max_questions,
    )
    last = conv.replies[-1] if conv.replies else {}
    said = last.get("ask") or last.get("act") or last.get("say") or last.get("error") or ""
    return conv.target == target, conv.questions, str(said)


def _rate(xs) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def evaluate(learned: Learned, test: StyleData, params, *, describe_too: bool = True) -> dict:
    """Understanding, describing and dialogue of one lexicon on one style's test items.

    Returns
    -------
    dict with ``simple``, ``complex`` (referent found), ``resolved``, ``dialogue``,
    ``dialogue_in_bound``, ``questions``, ``bound`` (means) and the counts ``n_*``.
    """
    from mirrorsim.language.describe import describe
    from mirrorsim.language.understanding import understand

    lex = learned.lexicon
    dparams = params._replace(ambiguity_ratio=DESCRIBE_AMBIGUITY)
    found: dict[str, list[bool]] = {"simple": [], "complex": []}
    resolved, listener_errors, examples = [], 0, []
    dia, dia_bound, questions, bounds, last_says = [], [], [], [], {}
    for item, objs in zip(test.tests, test.perceived, strict=True):
        if not objs:  # nothing perceived: every measure fails on it
            if item.kind == "command":
                dia.append(False)
                dia_bound.append(False)
            else:
                found[item.kind].append(False)
                resolved.append(False)
            continue
        target = nearest_index([o.centroid for o in objs], item.target_xy)
        if item.kind == "command":
            n = max(1, len(item.matching))
            bound = math.ceil(math.log2(n)) if n > 1 else 0
            ok, asked, last = dialogue_trial(
                lex, objs, item.utterance, target, params, len(objs) + 1
            )
            dia.append(ok)
            dia_bound.append(ok and asked <= bound)
            questions.append(asked)
            bounds.append(bound)
            if not ok:
                last_says[last] = last_says.get(last, 0) + 1
            continue
        it = understand(lex, objs, item.utterance, None, params)
        found[item.kind].append(it.referent == target)
        if not describe_too:
            continue
        d = describe(lex, objs, target, dparams)
        try:
            picked = test.style.listen([dict(o) for o in item.objects], d.text)
        except Exception:  # a listener that fails on foreign words resolves nothing
            picked, listener_errors = None, listener_errors + 1
        resolved.append(picked is not None and int(picked) == item.target)
        if len(examples) < 6:
            examples.append({"utterance": item.utterance, "ours": d.text, "resolved": resolved[-1]})
    return {
        "simple": _rate(found["simple"]),
        "complex": _rate(found["complex"]),
        "resolved": _rate(resolved),
        "dialogue": _rate(dia),
        "dialogue_in_bound": _rate(dia_bound),
        "questions": _rate(questions),
        "bound": _rate(bounds),
        "n_simple": len(found["simple"]),
        "n_complex": len(found["complex"]),
        "n_described": len(resolved),
        "n_commands": len(dia),
        "n_unperceived": sum(1 for p in test.perceived if not p),
        "listener_errors": listener_errors,
        "dialogue_failures": last_says,
        "examples": examples,
    }


def _words(learned: Learned, data: StyleData) -> dict:
    """The per-learn-style measures: isolation, content words, function words."""
    from mirrorsim.language.features import Corpus

    lex = learned.lexicon
    iso, n_bags = isolation_rate(Corpus(learned.samples, (), data.corpus.source), learned.report)
    from collections import Counter

    from mirrorsim.language.lexicon import LearnParams

    counts = Counter(w for s in learned.samples for w in set(s.words))
    vocab = sorted(counts)
    # the goal is judged on the words seen at least min_count times (the learner does not
    # ground rarer ones, by design); all of them are given beside it
    seen = [w for w in vocab if counts[w] >= LearnParams().min_count]
    content, right, wrong = content_words(lex, data.meanings, seen)
    content_all, right_all, _ = content_words(lex, data.meanings, vocab)
    grounded = function_words_grounded(lex, data.meanings, vocab)
    return {
        "isolated": iso,
        "n_bags": n_bags,
        "content_right": len(right),
        "content_total": len(content),
        "content_wrong": wrong,
        "content_right_all": len(right_all),
        "content_total_all": len(content_all),
        "function_grounded": grounded,
        "learn_seconds": learned.seconds,
        "n_samples": len(learned.samples),
    }


def _label(s: Style) -> str:
    return f"{s.name} (dev)" if s.development else s.name


def _annotated(ax, m, rows, cols, title, vmax=1.0, fmt="{:.0%}"):
    arr = np.asarray(m, dtype=float)
    im = ax.imshow(arr, cmap="viridis", vmin=0.0, vmax=vmax)
    ax.set_xticks(range(len(cols)), cols, rotation=30, fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_xlabel("test style", fontsize=8)
    ax.set_ylabel("learn style", fontsize=8)
    ax.set_title(title, fontsize=9)
    for i in range(arr.shape[0]):
        for j in range(arr.shape[1]):
            v = arr[i, j]
            txt = "n/a" if not np.isfinite(v) else fmt.format(v)
            ax.text(
                j,
                i,
                txt,
                ha="center",
                va="center",
                fontsize=8,
                color="w" if np.isfinite(v) and v < 0.6 * vmax else "k",
            )
    return im


def _pct(v: float) -> float | str:
    return "n/a" if not np.isfinite(v) else round(100 * v, 1)


def _met(v: float, goal: float) -> bool | None:
    return None if not np.isfinite(v) else bool(100 * v >= goal)


def main(
    seed: int = 0,
    out: Path = Path("out"),
    quick: bool = False,
    *,
    styles: Sequence[Style | ModuleType | str] | None = None,
    sizes: Sequence[int] | None = None,
    n_test: int | None = None,
) -> ExperimentResult:
    """Run the transfer matrix and the learning curves.

    Parameters
    ----------
    seed : int
    out : Path
    quick : bool
        The demo's version: learning curve 25, 100, 270 and 30 test items per style.
    styles : sequence of Style, style module or name, optional
        Default :func:`styles_to_run` (the held-out style only with ``MIRRORSIM_HELDOUT=1``).
    sizes : sequence of int, optional
        The learning curve (corpus sizes); the matrix uses ``min(N_MATRIX, max(sizes))``.
    n_test : int, optional
        Test items per style.
    """
    from mirrorsim.language.lexicon import LearnParams
    from mirrorsim.progress import track

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    missing: list[str] = []
    if styles is None:
        run_styles, missing = styles_to_run()
    else:
        run_styles = [_as_style(s) for s in styles]
    names = [s.name for s in run_styles]
    if len(set(names)) != len(names):
        raise ValueError(f"styles: each style once, found {names}")
    sizes = tuple(sorted(set(int(n) for n in (sizes or (QUICK_CURVE if quick else CURVE)))))
    n_matrix = min(N_MATRIX, sizes[-1])
    n_test = int(n_test or (N_TEST_QUICK if quick else N_TEST))
    # one worker process per style, as many as MIRRORSIM_JOBS (default: 2 where there are 2
    # cores): the styles' writing, perception and learning need no other style
    jobs = int(os.environ.get("MIRRORSIM_JOBS", min(2, os.cpu_count() or 1)))
    k = len(run_styles)
    learn_sizes = tuple(sorted({*sizes, n_matrix}))
    folders = [out / "teacher-transfer-data" / s.name for s in run_styles]
    work: list[Any] = [None] * k
    what = "teacher-transfer: writing, perceiving and learning each style"
    if jobs > 1 and k > 1:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=min(jobs, k)) as pool:
            futs = {
                pool.submit(_style_work, s, f, learn_sizes, n_test, seed): i
                for i, (s, f) in enumerate(zip(run_styles, folders, strict=True))
            }
            for fut in track(as_completed(futs), what, total=k):
                work[futs[fut]] = fut.result()
    else:
        for i in track(range(k), what):
            work[i] = _style_work(run_styles[i], folders[i], learn_sizes, n_test, seed)
    data = [read_style(s, w[0]) for s, w in zip(run_styles, work, strict=True)]
    learned_at = [
        {
            n: None
            if got is None
            else Learned(*got[:2], tuple(x for x in d.corpus.samples if x.line <= n), got[2])
            for n, got in w[1].items()
        }
        for d, w in zip(data, work, strict=True)
    ]
    cpu = {
        f"{key} (all styles)": float(sum(w[2][key] for w in work))
        for key in ("write and perceive", "learn")
    }
    c0 = time.process_time()
    learned = [la[n_matrix] for la in learned_at]
    params = [None if lr is None else _params(lr, quick) for lr in learned]
    words = [None if lr is None else _words(lr, d) for lr, d in zip(learned, data, strict=True)]
    keys = ("simple", "complex", "resolved", "dialogue", "dialogue_in_bound", "questions", "bound")
    mats = {key: np.full((k, k), np.nan) for key in keys}
    cells: dict[str, dict] = {}
    pairs = [(i, j) for i in range(k) for j in range(k)]
    for i, j in track(pairs, "teacher-transfer: learn style x test style"):
        if learned[i] is None:
            continue
        r = evaluate(learned[i], data[j], params[i])
        cells[f"{names[i]}->{names[j]}"] = r
        for key in keys:
            mats[key][i, j] = r[key]
    # learning curves: content words right (of the style's content words in the largest
    # corpus) and understanding on the same style's new scenes
    cpu["calibrate and matrix"] = time.process_time() - c0
    c0 = time.process_time()
    curves: dict[str, dict[str, list]] = {}
    curve_runs = [(i, n) for i in range(k) for n in sizes]
    for i, n in track(curve_runs, "teacher-transfer: learning curves"):
        d = data[i]
        c = curves.setdefault(names[i], {"n": [], "content_right": [], "understanding": []})
        lr = learned_at[i][n]
        if lr is None:
            c["n"].append(n)
            c["content_right"].append(float("nan"))
            c["understanding"].append(float("nan"))
            continue
        if n == n_matrix and f"{names[i]}->{names[i]}" in cells:
            r = cells[f"{names[i]}->{names[i]}"]
        else:
            r = evaluate(lr, d, _params(lr, quick), describe_too=False)
        vocab_all = sorted({w for s in d.corpus.samples for w in s.words})
        content_all, _, _ = content_words(lr.lexicon, d.meanings, vocab_all)
        right = sum(lr.lexicon.word_class(w) == d.meanings[w]["channel"] for w in content_all)
        ns, nc = r["n_simple"], r["n_complex"]
        und = (
            (np.nan_to_num(r["simple"]) * ns + np.nan_to_num(r["complex"]) * nc) / (ns + nc)
            if ns + nc
            else float("nan")
        )
        c["n"].append(n)
        c["content_right"].append(right / len(content_all) if content_all else float("nan"))
        c["understanding"].append(float(und))

    cpu["learning curves (understanding)"] = time.process_time() - c0
    labels = [_label(s) for s in run_styles]
    plots = []
    fig, axes = new_figure(2, 3, width=4.3, height=3.8)
    panels = (
        ("simple", "understanding, simple"),
        ("complex", "understanding, complex"),
        ("resolved", "descriptions resolved (test style's listener)"),
        ("dialogue", "dialogue success"),
        ("dialogue_in_bound", "dialogue success within ceil(log2 n)"),
    )
    for ax, (key, title) in zip(axes.flat, panels, strict=False):
        _annotated(ax, mats[key], labels, labels, title)
    ax = axes.flat[5]
    x = np.arange(k)
    iso = [np.nan if w is None else w["isolated"] for w in words]
    cw = [
        np.nan if w is None or not w["content_total"] else w["content_right"] / w["content_total"]
        for w in words
    ]
    fw = [np.nan if w is None else len(w["function_grounded"]) for w in words]
    ax.bar(x - 0.2, iso, 0.4, label="positive instances isolated")
    ax.bar(x + 0.2, cw, 0.4, label="content words in true channel")
    for xi, f in zip(x, fw, strict=True):
        ax.text(
            xi, 1.02, f"{f:.0f} fn grounded" if np.isfinite(f) else "n/a", ha="center", fontsize=7
        )
    ax.set_xticks(x, labels, rotation=30, fontsize=8)
    ax.set_ylim(0, 1.15)
    ax.axhline(0.95, color="k", ls="--", lw=0.8)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"per learn style ({n_matrix} utterances)", fontsize=9)
    plots.append(save_figure(fig, out / "teacher-transfer-matrix.png"))

    fig, axes = new_figure(1, 2, width=5.0, height=3.8)
    for name, c in curves.items():
        axes[0].plot(c["n"], c["content_right"], "o-", label=name)
        axes[1].plot(c["n"], c["understanding"], "o-", label=name)
    for ax, yl in zip(
        axes,
        ("content words in their true channel", "understanding, same style (new scenes)"),
        strict=True,
    ):
        ax.set_xscale("log")
        ax.minorticks_off()
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.set_xlabel("utterances learned from")
        ax.set_ylabel(yl)
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=8)
    plots.append(save_figure(fig, out / "teacher-transfer-curves.png"))

    comps = []
    for i, s in enumerate(run_styles):
        dev = (
            "development style (the learner was developed on it)"
            if s.development
            else "not a development style"
        )
        w = words[i]
        if w is None:
            comps.append(
                Comparison(
                    f"{s.name}: lexicon learned",
                    "no",
                    note=f"the learner refused {n_matrix} utterances; {dev}",
                )
            )
            continue
        r = cells[f"{s.name}->{s.name}"]
        comps += [
            Comparison(
                f"{s.name}: positive instances isolated",
                _pct(w["isolated"]),
                None,
                "%",
                ">= 95",
                _met(w["isolated"], 95),
                f"{w['n_bags']} positive bags; {dev}",
            ),
            Comparison(
                f"{s.name}: content words in their true channel",
                f"{w['content_right']}/{w['content_total']}",
                None,
                "words",
                "all",
                w["content_right"] == w["content_total"],
                f"words seen >= {LearnParams().min_count} times; wrong: "
                + (", ".join(f"{a}->{b}" for a, b in sorted(w["content_wrong"].items())) or "none")
                + f"; all words of the corpus: {w['content_right_all']}/{w['content_total_all']}; {dev}",
            ),
            Comparison(
                f"{s.name}: function words grounded",
                len(w["function_grounded"]),
                None,
                "words",
                "0",
                not w["function_grounded"],
                (
                    ", ".join(f"{a}->{b}" for a, b in sorted(w["function_grounded"].items()))
                    or "none"
                )
                + f"; {dev}",
            ),
            *(
                Comparison(
                    f"{s.name}: {what}",
                    _pct(r[key]),
                    None,
                    "%",
                    f">= {goal}",
                    _met(r[key], goal),
                    f"{r[count]} {items}; {extra}{dev}",
                )
                for key, what, goal, count, items, extra in (
                    ("simple", "understanding on new scenes, simple", 95, "n_simple", "items", ""),
                    (
                        "complex",
                        "understanding on new scenes, complex",
                        90,
                        "n_complex",
                        "items",
                        "",
                    ),
                    (
                        "resolved",
                        "our descriptions resolved by its own listener",
                        90,
                        "n_described",
                        "targets",
                        "",
                    ),
                    (
                        "dialogue_in_bound",
                        "dialogue success within ceil(log2 n) questions",
                        95,
                        "n_commands",
                        "commands",
                        f"success at any count {_pct(r['dialogue'])} %; mean questions "
                        f"{r['questions']:.2f} vs mean ceil(log2 n) {r['bound']:.2f}; ",
                    ),
                )
            ),
        ]
    if k > 1:
        off = ~np.eye(k, dtype=bool)
        for key, what in (
            ("simple", "understanding, simple"),
            ("resolved", "descriptions resolved"),
        ):
            v = mats[key][off]
            v = v[np.isfinite(v)]
            comps.append(
                Comparison(
                    f"transfer (learn style != test style): {what}, mean",
                    _pct(float(np.mean(v))) if len(v) else "n/a",
                    None,
                    "%",
                    note=f"{len(v)} pairs",
                )
            )
    summary = (
        f"Lexicons learned on {n_matrix} utterances of each of {k} teacher styles ({', '.join(labels)}; "
        f"'dev' = the learner was developed on it) and tested on {n_test} items of new scenes per style. "
        + "Diagonal (same style): "
        + "; ".join(
            f"{names[i]} simple {_pct(mats['simple'][i, i])} %, complex {_pct(mats['complex'][i, i])} %, "
            f"resolved {_pct(mats['resolved'][i, i])} %, dialogue {_pct(mats['dialogue_in_bound'][i, i])} %"
            for i in range(k)
        )
        + "."
        + (f" Development styles not available yet: {', '.join(missing)}." if missing else "")
        + (
            ""
            if any(not s.development for s in run_styles)
            else " Every style of this run is a development style; the held-out one runs with MIRRORSIM_HELDOUT=1."
        )
    )
    figures = {
        "styles": names,
        "development": [s.development for s in run_styles],
        "missing_styles": missing,
        "n_matrix": n_matrix,
        "n_test": n_test,
        "matrices": {key: mats[key].tolist() for key in keys},
        "per_learn_style": dict(zip(names, words, strict=True)),
        "cells": cells,
        "curves": curves,
        "cpu_seconds": cpu,
        "jobs": min(jobs, k),
    }
    return ExperimentResult(
        NAME, TITLE, THESIS, summary, figures, comps, plots, seed=seed, quick=quick
    )
