"""Learning word meanings from pointing and descriptions (thesis 4.5.1, Fig. 4.6).

The simulated teacher (:mod:`mirrorsim.language.teacher`) writes a corpus like the thesis's
(266 utterances, about 171 simple and 95 complex, imperfect pointing); the lexicon learner
(:func:`mirrorsim.language.lexicon.learn_lexicon`) runs on it without its ground truth, and
the result is compared with the teacher's sidecar: the share of positive instances the
multiple-instance EM isolates, the association matrices before and after the HMM (the two
panels of Fig. 4.6), and precision and recall per word class.

Quick mode writes the corpus with the scenes' exact features; the full run renders every
scene and perceives the objects from the pixels.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.language.evaluation import CLASSES, class_scores, isolation_rate

NAME = "word-learning"
TITLE = "Learning grounded word meanings from pointing and descriptions"
THESIS = "Fig. 4.6, 4.5.1"
CHAPTER = 4

__all__ = ["CLASSES", "class_scores", "isolation_rate", "main"]


def _heatmap(ax, matrix, words, classes, title):
    im = ax.imshow(np.asarray(matrix), aspect="auto", cmap="viridis", vmin=0.0, vmax=1.0)
    ax.set_yticks(range(len(words)))
    ax.set_yticklabels(words, fontsize=7)
    ax.set_xticks(range(len(classes)))
    ax.set_xticklabels(classes, rotation=30, fontsize=8)
    ax.set_title(title, fontsize=9)
    return im


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.io import read_json
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.lexicon import learn_lexicon
    from mirrorsim.language.teacher import write_lesson
    from mirrorsim.plotting import new_figure, save_figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folder = out / "word-learning-corpus"
    rng = np.random.default_rng(seed)
    paths = write_lesson(folder, rng, images=not quick)
    corpus = read_corpus(paths["corpus"], truth=paths["truth"])
    truth = read_json(paths["truth"])
    t0, c0 = time.perf_counter(), time.process_time()
    lex, report = learn_lexicon(corpus, return_report=True)
    # CPU time: on a loaded machine the wall clock measures the other processes too
    seconds, wall = time.process_time() - c0, time.perf_counter() - t0
    meanings = truth["meanings"]
    iso, n_bags = isolation_rate(corpus, report)
    vocab = [w for w in corpus.vocabulary() if lex.word_class(w) != "unknown"]
    scores = class_scores(lex, meanings, vocab)
    content = [w for w in corpus.vocabulary() if meanings.get(w, {}).get("channel")]
    right = [w for w in content if lex.word_class(w) == meanings[w]["channel"]]
    wrong = {w: lex.word_class(w) for w in content if w not in right}
    kinds = np.array([truth["lines"][str(s.line)]["kind"] == "simple" for s in corpus.samples])
    simple_acc = float(np.mean(report.simple == kinds))

    assoc = lex.association
    words = assoc["words"]
    fig, axes = new_figure(1, 2, width=4.2, height=0.18 * len(words) + 1.5)
    _heatmap(
        axes[0], assoc["before"], words, assoc["classes"], "(a) Bhattacharyya association (MIL)"
    )
    im = _heatmap(axes[1], assoc["after"], words, assoc["classes"], "(b) after the HMM (syntax)")
    fig.colorbar(im, ax=axes[1], shrink=0.6)
    plot = save_figure(fig, out / "word-learning-association.png")

    comps = [
        Comparison(
            "positive instances isolated by the MIL EM",
            round(100 * iso, 1),
            "> 80",
            "%",
            "> 95",
            iso > 0.95,
            f"{n_bags} positive bags of grounded words; pointing noise 4 deg, 8 % at the neighbour",
        ),
        Comparison(
            "content words grounded in their true channel",
            f"{len(right)}/{len(content)}",
            None,
            "words",
            "all",
            len(right) == len(content),
            "wrong: " + (", ".join(f"{w}->{c}" for w, c in wrong.items()) or "none"),
        ),
        Comparison(
            "simple / complex decided right",
            round(100 * simple_acc, 1),
            None,
            "%",
            "",
            None,
            "the thesis's teacher labelled them; ours decides",
        ),
        Comparison(
            "learning time, thesis-sized corpus (CPU)",
            round(seconds, 2),
            None,
            "s",
            "< 5",
            seconds < 5.0,
            f"{len(corpus)} samples, one process; {wall:.2f} s wall",
        ),
    ]
    for c in CLASSES:
        s = scores[c]
        comps.append(
            Comparison(
                f"{c} words: precision / recall",
                f"{s['precision']:.2f} / {s['recall']:.2f}",
                None,
                "",
                "",
                None,
                f"{s['n_true']} true, {s['n_predicted']} learned",
            )
        )
    summary = (
        f"The teacher wrote {len(corpus) + len(corpus.skipped)} utterances ({len(corpus.skipped)} dropped by the "
        f"joint-attention spread test); the learner judged {lex.meta['n_simple']} simple and "
        f"{lex.meta['n_complex']} complex, isolated {100 * iso:.1f} % of the positive instances (thesis: more "
        f"than 80 %) and grounded {len(right)} of {len(content)} content words in their true channel in "
        f"{seconds:.2f} s CPU. Categories: "
        + "; ".join(f"{k}: {' '.join(v)}" for k, v in lex.categories().items())
        + f"; ungrounded: {' '.join(lex.ungrounded)}."
    )
    return ExperimentResult(
        NAME,
        TITLE,
        THESIS,
        summary,
        figures={
            "association": {
                k: assoc[k] for k in ("words", "classes", "before", "after", "distances")
            },
            "class_scores": scores,
            "categories": lex.categories(),
            "ungrounded": list(lex.ungrounded),
            "isolation": iso,
            "simple_accuracy": simple_acc,
            "seconds": seconds,
            "wall_seconds": wall,
            "spatial_distances": dict(lex.spatial_distances),
        },
        comparisons=comps,
        plots=[plot],
        seed=seed,
        quick=quick,
    )
