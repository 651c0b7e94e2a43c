"""Benchmark: the word learner on several teachers (issue 8, part 1).

    python benchmarks/teacher_words.py [--styles project,formal_edge,casual_hand] [--seeds 0,1,2]
                                       [--size 270] [--discard-spread]

For each teacher style and seed: write the style's corpus (``write_corpus``; ``project`` is
mirrorsim's own teacher, ``language/teacher.py``, features written exactly; ``arm`` the test
helper ``tests/language/arm_teacher.py`` written from issue 8's report), read it with
its ``truth.json``, learn the lexicon with ``learn_lexicon(corpus, return_report=True)``
and compare with the truth: samples kept / set aside (by reason, the reader's and the
learner's), positive instances isolated (the MIL EM's most responsible instance is the true
target), content words in their true channel (words seen at least ``min_count`` times; the
wrong ones listed), function words grounded, simple / complex decided right, learning time
(CPU and wall). ``heldout`` is a development style since session 4 (pass it with
``--styles``); the held-out style ``heldout_2`` (``teachers.HELD_OUT``) is never run here (it
is measured only at the end, by the lead).

Goals (issue 8): >= 95 % of positive instances isolated; every content word in its true
channel and no function word grounded; a thesis-sized corpus (270) learns in < 5 s.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: threads only cost time

import numpy as np  # noqa: E402


def write_style(style: str, folder: Path, n: int, seed: int) -> dict[str, Path]:
    """Write a style's corpus under ``folder``; returns its ``corpus`` and ``truth`` paths."""
    if style == "project":
        from mirrorsim.language.teacher import TeacherParams, write_lesson

        return write_lesson(
            folder, np.random.default_rng(seed), TeacherParams(n_samples=n), images=False
        )
    if style == "arm":  # the test helper written from issue 8's report (a development corpus)
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "language"))
        from arm_teacher import write_arm_corpus

        return write_arm_corpus(folder, n=n, seed=seed)
    from mirrorsim.language.teachers import load

    return load(style).write_corpus(folder, n=n, seed=seed)


def evaluate(corpus, truth: dict, lex, report, params) -> dict:
    """The per-corpus figures of the table (see the module docstring)."""
    from mirrorsim.language.evaluation import isolation_rate

    iso, n_bags = isolation_rate(corpus, report)
    meanings = truth["meanings"]
    counts: dict[str, int] = {}
    for s in corpus.samples:
        for w in set(s.words):
            counts[w] = counts.get(w, 0) + 1
    seen = [w for w, c in counts.items() if c >= params.min_count]
    content = sorted(w for w in seen if (meanings.get(w) or {}).get("channel"))
    # words the truth does not list (our tokenizer keeps "half-moon" whole) are left out
    function = sorted(w for w in seen if w in meanings and not meanings[w].get("channel"))
    wrong = {w: lex.word_class(w) for w in content if lex.word_class(w) != meanings[w]["channel"]}
    grounded_fn = {
        w: lex.word_class(w) for w in function if lex.word_class(w) not in ("ungrounded", "unknown")
    }
    lines = truth.get("lines", {})
    kinds = [(lines.get(str(s.line)) or {}).get("kind") == "simple" for s in corpus.samples]
    simple_acc = float(np.mean(np.asarray(report.simple) == np.asarray(kinds)))
    return {
        "isolated": iso,
        "bags": n_bags,
        "content_right": len(content) - len(wrong),
        "content": len(content),
        "wrong": wrong,
        "function_grounded": grounded_fn,
        "simple_acc": simple_acc,
        "spatial": sorted(lex.spatial),
    }


def run(style: str, seed: int, size: int, discard_spread: bool, cache_dir=None) -> dict:
    from mirrorsim.io import read_json
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.lexicon import LearnParams, learn_lexicon

    if cache_dir is None:
        folder = Path(tempfile.mkdtemp(prefix=f"mirrorsim-{style}-{seed}-"))
    else:
        folder = Path(cache_dir) / f"{style}-{size}-{seed}"
    if (folder / "truth.json").is_file() and (folder / "corpus.jsonl").is_file():
        paths = {"corpus": folder / "corpus.jsonl", "truth": folder / "truth.json"}
    else:
        paths = write_style(style, folder, size, seed)
    corpus = read_corpus(
        paths["corpus"], truth=paths["truth"], discard_spread=discard_spread, cache=True
    )
    truth = read_json(paths["truth"])
    params = LearnParams()
    t0, c0 = time.perf_counter(), time.process_time()
    lex, report = learn_lexicon(corpus, params, return_report=True)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    out = evaluate(corpus, truth, lex, report, params)
    reasons = dict(corpus.skip_reasons())
    for k, v in getattr(report, "set_aside", {}).items():
        reasons[f"learner: {k}"] = v
    out.update(
        style=style,
        seed=seed,
        lines=len(corpus) + len(corpus.skipped),
        kept=len(corpus),
        reasons=reasons,
        cpu=cpu,
        wall=wall,
        n_simple=lex.meta["n_simple"],
        n_complex=lex.meta["n_complex"],
    )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--styles", default="project,formal_edge,casual_hand")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--size", type=int, default=270)
    ap.add_argument("--discard-spread", action="store_true", help="the thesis's discard")
    ap.add_argument("--cache-dir", help="keep the written corpora (and their perception) here")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s]
    rows = []
    for style in [s for s in args.styles.split(",") if s]:
        for seed in seeds:
            try:
                r = run(style, seed, args.size, args.discard_spread, args.cache_dir)
            except ModuleNotFoundError as exc:
                print(f"{style}: not available ({exc})")
                break
            rows.append(r)
            reasons = ", ".join(f"{k} {v}" for k, v in sorted(r["reasons"].items())) or "none"
            wrong = ", ".join(f"{w}->{c}" for w, c in r["wrong"].items()) or "none"
            fng = ", ".join(f"{w}->{c}" for w, c in r["function_grounded"].items()) or "none"
            print(
                f"{style:<12} seed {seed}: kept {r['kept']}/{r['lines']} (set aside: {reasons}); "
                f"{r['n_simple']} simple / {r['n_complex']} complex, decided right "
                f"{100 * r['simple_acc']:.1f} %; isolated {100 * r['isolated']:.1f} % of "
                f"{r['bags']} bags; content {r['content_right']}/{r['content']} (wrong: {wrong}); "
                f"function words grounded: {fng}; spatial: {' '.join(r['spatial']) or '-'}; "
                f"{r['cpu']:.2f} s CPU ({r['wall']:.2f} s wall)",
                flush=True,
            )
    if not rows:
        return 1
    print("\ngoals (per style, over the seeds run)")
    for style in dict.fromkeys(r["style"] for r in rows):
        rs = [r for r in rows if r["style"] == style]
        iso = sum(r["isolated"] * r["bags"] for r in rs) / max(sum(r["bags"] for r in rs), 1)
        right = sum(r["content_right"] for r in rs)
        tot = sum(r["content"] for r in rs)
        fng = sum(len(r["function_grounded"]) for r in rs)
        worst = max(r["cpu"] for r in rs)
        print(
            f"  {style:<12} isolated {100 * iso:.1f} % (>= 95: {'met' if iso >= 0.95 else 'NOT met'}); "
            f"content {right}/{tot} ({'met' if right == tot else 'NOT met'}); "
            f"function words grounded {fng} ({'met' if fng == 0 else 'NOT met'}); "
            f"slowest {worst:.2f} s CPU (< 5: {'met' if worst < 5 else 'NOT met'})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
