"""The lexicon learned from people's GRE3D3 descriptions, cross-validated by participant.

GRE3D3 (Viethen and Dale, 2008): 630 descriptions by 63 people of a target in 20 scenes of
three cubes and balls (:mod:`mirrorsim.language.gre3d3` renders and perceives the scenes;
the salience is concentrated on the marked target). For each fold of a cross-validation
that splits by participant, :func:`~mirrorsim.language.lexicon.learn_lexicon` learns from the
training participants; we report which words it grounds and in which channel (against a
small reference table of the corpus's words, written here for evaluation only), and, on
the held-out participants' one-object descriptions, how often the fitting function of 4.3.2
finds the target with *uniform* salience (the words alone; chance is 1/3).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult

NAME = "gre3d3-lexicon"
TITLE = "A lexicon learned from people's GRE3D3 descriptions, cross-validated by participant"
THESIS = "4.3, 4.5.3 (real descriptions instead of the thesis's two participants)"
CHAPTER = 4

#: Reference meanings of the GRE3D3 words (evaluation only; never shown to the learner).
REFERENCE: dict[str, str] = {
    **dict.fromkeys(["red", "green", "blue", "yellow", "orange"], "colour"),
    **dict.fromkeys(
        [
            "ball",
            "balls",
            "cube",
            "cubes",
            "box",
            "boxes",
            "sphere",
            "spheres",
            "square",
            "block",
            "circle",
        ],
        "shape",
    ),
    **dict.fromkeys(
        ["small", "smaller", "smallest", "large", "larger", "big", "bigger", "little"], "size"
    ),
    **dict.fromkeys(
        [
            "top",
            "front",
            "left",
            "right",
            "ontop",
            "infront",
            "atop",
            "next",
            "behind",
            "beside",
            "under",
            "below",
            "above",
            "leftmost",
            "rightmost",
            "right-hand",
            "left-hand",
            "righthand",
        ],
        "spatial",
    ),
}
#: Words scored neither way ("on top of", "in front of": spatial or function word).
AMBIGUOUS = {"on", "in", "of", "to"}


def _simple_referent_accuracy(lexicon, samples) -> tuple[float, int]:
    """Held-out: target found by the fitting function with uniform salience (one-phrase samples)."""
    from mirrorsim.language.association import fitting_costs

    hits = n = 0
    for s in samples:
        if s.target is None or s.landmark is not None:
            continue
        items = [
            (lexicon.items[w].channel, lexicon.items[w].gaussian)
            for w in s.words
            if w in lexicon.items
        ]
        if not items:
            continue
        cost = fitting_costs(items, s.objects, np.full(s.n_objects, 1.0 / s.n_objects))
        hits += int(np.argmin(cost) == s.target)
        n += 1
    return (hits / n if n else float("nan")), n


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.datasets import shared_data
    from mirrorsim.language.features import Corpus
    from mirrorsim.language.gre3d3 import gre3d3_corpus, participant_folds
    from mirrorsim.language.lexicon import learn_lexicon
    from mirrorsim.plotting import new_figure, save_figure
    from mirrorsim.progress import track

    root = shared_data("gre3d3", "descriptions.xml")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    g = gre3d3_corpus(root, rng)
    samples = g.corpus.samples
    n_folds = 2 if quick else 10
    folds = participant_folds(samples, n_folds, rng)
    if quick:
        folds = folds[:1]  # quick: one of the two folds (half the participants held out)
    grounded_in: Counter[tuple[str, str]] = Counter()
    per_fold = []
    ref_acc, ref_n = [], 0
    seconds = []
    for tr, te in track(folds, description="gre3d3: folds"):
        t0 = time.perf_counter()
        lex = learn_lexicon(Corpus(tuple(samples[i] for i in tr)))
        seconds.append(time.perf_counter() - t0)
        words = {w: lex.word_class(w) for w in set(lex.items) | set(lex.spatial)}
        for w, c in words.items():
            grounded_in[(w, c)] += 1
        scored = [w for w in words if w not in AMBIGUOUS]
        right = [w for w in scored if REFERENCE.get(w) == words[w]]
        ref_words = {w for s in (samples[i] for i in tr) for w in s.words if w in REFERENCE}
        seen = Counter(w for i in tr for w in set(samples[i].words))
        eligible = [w for w in ref_words if seen[w] >= lex.meta["params"]["min_count"]]
        found = [w for w in eligible if lex.word_class(w) == REFERENCE[w]]
        acc, n = _simple_referent_accuracy(lex, [samples[i] for i in te])
        ref_acc.append(acc * n)
        ref_n += n
        per_fold.append(
            {
                "train": len(tr),
                "test": len(te),
                "grounded": words,
                "precision": len(right) / len(scored) if scored else float("nan"),
                "recall": len(found) / len(eligible) if eligible else float("nan"),
                "held_out_referent_accuracy": acc,
                "held_out_n": n,
            }
        )
    stable = sorted((w, c) for (w, c), k in grounded_in.items() if k > len(folds) / 2)
    precision = float(np.nanmean([f["precision"] for f in per_fold]))
    recall = float(np.nanmean([f["recall"] for f in per_fold]))
    held = float(np.sum(ref_acc) / ref_n) if ref_n else float("nan")

    by_class: dict[str, list[str]] = {}
    for w, c in stable:
        by_class.setdefault(c, []).append(w)
    fig, ax = new_figure(width=7.0, height=3.5)
    names = [f"{w} ({c})" for w, c in stable]
    counts = [grounded_in[(w, c)] / len(folds) for w, c in stable]
    colours = [
        "tab:green" if REFERENCE.get(w) == c else ("tab:gray" if w in AMBIGUOUS else "tab:red")
        for w, c in stable
    ]
    ax.bar(range(len(names)), counts, color=colours)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("share of folds grounded")
    ax.set_title(
        "GRE3D3: words grounded in more than half of the folds (green: right channel)", fontsize=9
    )
    plot = save_figure(fig, out / "gre3d3-lexicon.png")
    comps = [
        Comparison(
            "grounded words in the right channel (precision)",
            round(100 * precision, 1),
            None,
            "%",
            "",
            None,
            f"{len(folds)} fold(s) of a {n_folds}-fold CV by participant; 'on', 'in', 'of', 'to' not scored",
        ),
        Comparison(
            "reference words grounded in the right channel (recall)",
            round(100 * recall, 1),
            None,
            "%",
            "",
            None,
            "reference words seen at least min_count times in the training folds",
        ),
        Comparison(
            "held-out target found from the words alone",
            round(100 * held, 1),
            None,
            "%",
            "",
            None,
            f"{ref_n} one-object descriptions of held-out participants, uniform salience (chance 33 %)",
        ),
        Comparison(
            "learning time per fold",
            round(float(np.mean(seconds)), 2),
            None,
            "s",
            "",
            None,
            f"{len(folds[0][0])} samples",
        ),
    ]
    summary = (
        f"{len(samples)} GRE3D3 descriptions by {len(g.data.participants)} people, {n_folds}-fold cross-validation by "
        f"participant. Words grounded in most folds: "
        + "; ".join(f"{c}: {' '.join(ws)}" for c, ws in sorted(by_class.items()))
        + f". Precision {100 * precision:.1f} %, recall {100 * recall:.1f} %; held-out targets found from the "
        f"words alone {100 * held:.1f} % (chance 33 %)."
    )
    return ExperimentResult(
        NAME,
        TITLE,
        THESIS,
        summary,
        figures={
            "stable": stable,
            "folds": per_fold,
            "precision": precision,
            "recall": recall,
            "held_out": held,
        },
        comparisons=comps,
        plots=[plot],
        seed=seed,
        quick=quick,
    )
