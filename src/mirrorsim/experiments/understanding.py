"""Understanding descriptions: finding the referent (thesis 4.5.3, Table 4.3).

A lexicon is learned from a simulated teacher's corpus (4.5.1: 266 utterances, about a
third of them complex), then used to find the referent of each utterance, on the training
scenes and on new scenes with new utterances: for simple and complex (spatial) utterances,
with and without the teacher's pointing. The teacher's descriptions do not always single
the target out (it picks attributes at random, like a person who points as well), so the
accuracy is also given on the descriptions that do (checked against the scene's true
categories with the teacher's true meanings): that is the setting of Table 4.3, whose
participants described the target so that a listener could select it.

The objects are observed through the perception model of :mod:`mirrorsim.language.lessons`
(exact features with Gaussian perceptual noise), so the experiment runs in seconds;
``mirrorsim ground understand`` runs the same understanding on perceived images.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.language.lessons import lesson_samples, train_lexicon
from mirrorsim.plotting import new_figure, save_figure

NAME = "understanding"
TITLE = "Finding the referent of a description"
THESIS = "4.5.3, Table 4.3"
CHAPTER = 4


def _outcomes(lex, samples, pointing: bool, params) -> tuple[np.ndarray, np.ndarray]:
    """(referent found, ambiguous) per sample, shape (n,) each."""
    from mirrorsim.language.understanding import understand

    hit, amb = [], []
    for s in samples:
        it = understand(lex, s.objects, s.words, s.pointing if pointing else None, params)
        hit.append(it.referent == s.target)
        amb.append(it.ambiguous)
    return np.array(hit, dtype=bool), np.array(amb, dtype=bool)


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.language.listener import singles_out
    from mirrorsim.language.understanding import UnderstandParams, calibrate_temperature

    rng = np.random.default_rng(seed)
    n_train, n_test = (266, 100) if quick else (266, 400)
    lex, train = train_lexicon(rng, n_train)
    grid = np.geomspace(0.1, 10.0, 9 if quick else 31)
    temperature = calibrate_temperature(lex, train.samples, grid)
    params = UnderstandParams(temperature=temperature)
    test = lesson_samples(rng, n_test)
    rows = {}
    for split, les in (("training", train), ("new", test)):
        kinds = np.array([t["kind"] for t in les.truth])
        unique = np.array(
            [singles_out(s.utterance, sc) for s, sc in zip(les.samples, les.scenes, strict=True)]
        )
        for pointing in (False, True):
            hit, amb = _outcomes(lex, les.samples, pointing, params)
            for subset, mask in (
                ("all", np.ones(len(kinds), bool)),
                ("simple", kinds == "simple"),
                ("complex", kinds == "complex"),
                ("singling out", unique),
            ):
                n = int(mask.sum())
                rows[(split, subset, pointing)] = {
                    "accuracy": float(hit[mask].mean()) if n else float("nan"),
                    "ambiguous": float(amb[mask].mean()) if n else float("nan"),
                    "n": n,
                }
    key = ("new", "singling out", False)
    goal_acc = rows[key]["accuracy"]
    plots = []
    fig, ax = new_figure(width=7.5, height=4)
    subsets = ("all", "simple", "complex", "singling out")
    xs = np.arange(len(subsets))
    for j, (split, pointing) in enumerate(
        (("training", False), ("training", True), ("new", False), ("new", True))
    ):
        vals = [100 * rows[(split, s, pointing)]["accuracy"] for s in subsets]
        ax.bar(
            xs + 0.2 * (j - 1.5),
            vals,
            0.2,
            label=f"{split} scenes, {'pointing' if pointing else 'words only'}",
        )
    ax.axhline(84.2, color="k", ls="--", lw=1, label="thesis: training 84.2 %")
    ax.axhline(79.2, color="grey", ls=":", lw=1, label="thesis: testing 79.2 %")
    ax.set_xticks(xs, subsets)
    ax.set_ylabel("referent found (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("Understanding (Table 4.3)")
    plots.append(save_figure(fig, Path(out) / "understanding_accuracy.png"))
    figures = {
        "temperature": temperature,
        "n_train": len(train.samples),
        "n_test": len(test.samples),
        "lexicon": {c: ws for c, ws in lex.categories().items()},
        "rows": [{"split": k[0], "subset": k[1], "pointing": k[2], **v} for k, v in rows.items()],
    }

    def pct(k):
        return round(100 * rows[k]["accuracy"], 1)

    comparisons = [
        Comparison(
            "referent found, training scenes (words only, descriptions that single the target out)",
            pct(("training", "singling out", False)),
            84.2,
            "%",
            note=f"{rows[('training', 'singling out', False)]['n']} utterances",
        ),
        Comparison(
            "referent found, new scenes (words only, descriptions that single the target out)",
            pct(key),
            79.2,
            "%",
            goal="> 90",
            met=bool(100 * goal_acc > 90),
            note=f"{rows[key]['n']} utterances; issue #5 goal",
        ),
        Comparison(
            "referent found, new scenes, all utterances, words only",
            pct(("new", "all", False)),
            None,
            "%",
        ),
        Comparison(
            "referent found, new scenes, all utterances, with pointing",
            pct(("new", "all", True)),
            None,
            "%",
        ),
        Comparison(
            "referent found, new scenes, simple / complex, words only",
            f"{pct(('new', 'simple', False))} / {pct(('new', 'complex', False))}",
            None,
            "%",
        ),
        Comparison(
            "referent found, new scenes, simple / complex, with pointing",
            f"{pct(('new', 'simple', True))} / {pct(('new', 'complex', True))}",
            None,
            "%",
        ),
    ]
    summary = (
        f"Lexicon learned from {len(train.samples)} teacher utterances (softmax temperature "
        f"{temperature:.2f} fitted on them). On {len(test.samples)} new utterances in new scenes the "
        f"referent is found in {pct(('new', 'all', False))} % from the words alone and "
        f"{pct(('new', 'all', True))} % with the pointing; on the descriptions that single the target "
        f"out, {pct(key)} % (thesis, Table 4.3: 84.2 % training, 79.2 % testing)."
    )
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
