"""Understanding and describing on the real GRE3D3 corpus, cross-validated by participant.

GRE3D3 (Viethen and Dale, 2008; ``../shared/data/gre3d3``): 630 descriptions by 63 people of
a target in 20 scenes of three objects. The scenes are rendered and perceived
(:func:`mirrorsim.language.gre3d3.gre3d3_corpus`), and in each fold of a cross-validation
by participant a lexicon is learned from the other participants' descriptions
(:func:`mirrorsim.language.lexicon.learn_lexicon`). On the held-out participants we measure

- **understanding**: the share of their descriptions whose referent, found from the words
  alone (no salience, no pointing), is the target;
- **describing**: the Dice overlap between the attribute set of our description of the
  scene's target (``tg_col``, ``tg_type``, ``tg_size``, ``rel``, ``lm_*``, from the channels
  our description names; the describer wants the clear margin of the ``describing``
  experiment) and each held-out person's attribute set (the corpus's
  ``PATTERN``), and the share of exact matches. The relational Incremental Algorithm of the
  corpus's repository reaches a mean Dice of about 0.69 (24 % exact).

Two learners are compared: the lexicon learner's default two rounds (simple / complex
decided by the learner, spatial terms from the complex samples) and one round on all
samples (GRE3D3's salience is concentrated on the target, as the target was marked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.datasets import shared_data
from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.experiments.plotting import new_figure, save_figure

NAME = "gre3d3"
TITLE = "Understanding and describing people's referring expressions (GRE3D3)"
THESIS = "4.5.3 (Tables 4.2, 4.3) on a real corpus"
CHAPTER = 4

_TG = {"colour": "tg_col", "shape": "tg_type", "size": "tg_size"}
_LM = {"colour": "lm_col", "shape": "lm_type", "size": "lm_size"}


def attribute_set(description) -> frozenset[str]:
    """GRE3D3 attribute labels of one of our descriptions."""
    out = {_TG[c] for c in description.channels if c in _TG}
    if description.landmark is not None:
        out.add("rel")
        out |= {_LM[c] for c in description.landmark_channels if c in _LM}
    return frozenset(out)


def dice(a: frozenset[str], b: frozenset[str]) -> float:
    """Dice coefficient ``2 |a & b| / (|a| + |b|)`` (1 for two empty sets)."""
    if not a and not b:
        return 1.0
    return 2.0 * len(a & b) / (len(a) + len(b))


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.experiments.describing import AMBIGUITY
    from mirrorsim.language.describe import describe
    from mirrorsim.language.gre3d3 import gre3d3_corpus, participant_folds
    from mirrorsim.language.lexicon import LearnParams, learn_lexicon
    from mirrorsim.language.understanding import UnderstandParams, calibrate_temperature, understand

    root = shared_data("gre3d3", "descriptions.xml")
    rng = np.random.default_rng(seed)
    g = gre3d3_corpus(root, rng)
    samples = g.corpus.samples
    trials = g.trials
    n_folds = 2 if quick else 5
    folds = participant_folds(samples, n_folds, rng)
    if quick:
        folds = folds[:1]
    learners = {"one round": LearnParams(two_rounds=False)}
    if not quick:
        learners = {"two rounds (default)": LearnParams(), **learners}
    grid = np.geomspace(0.1, 10.0, 9 if quick else 21)
    results: dict[str, dict] = {}
    for name, lp in learners.items():
        hits, rel_hits, rel_n, dices, exact, lex_words = [], [], 0, [], [], []
        for train, test in folds:
            blind = [
                s.__class__(
                    s.utterance, s.words, s.objects, s.salience, s.pointing, speaker=s.speaker
                )
                for s in (samples[i] for i in train)
            ]
            lex = learn_lexicon(blind, lp)
            labelled = [samples[i] for i in train]
            params = UnderstandParams(temperature=calibrate_temperature(lex, labelled, grid))
            # the describer wants the margin of the describing experiment
            strict = params._replace(ambiguity_ratio=AMBIGUITY)
            lex_words.append({c: w for c, w in lex.categories().items()})
            ours: dict[int, frozenset[str]] = {}
            for i in test:
                s, tr = samples[i], trials[i]
                it = understand(lex, s.objects, s.words, None, params)
                ok = it.referent == s.target
                hits.append(ok)
                if tr.uses_relation:
                    rel_hits.append(ok)
                    rel_n += 1
                if tr.scene not in ours:
                    ours[tr.scene] = attribute_set(describe(lex, s.objects, s.target, strict))
                person = frozenset(tr.pattern)
                dices.append(dice(ours[tr.scene], person))
                exact.append(ours[tr.scene] == person)
        results[name] = {
            "understanding": 100 * float(np.mean(hits)),
            "understanding_relational": 100 * float(np.mean(rel_hits))
            if rel_hits
            else float("nan"),
            "n_relational": rel_n,
            "dice": float(np.mean(dices)),
            "exact": 100 * float(np.mean(exact)),
            "n": len(hits),
            "lexicons": lex_words,
        }
    best = max(results, key=lambda k: results[k]["dice"])
    plots = []
    fig, ax = new_figure(width=6.5, height=3.6)
    names = list(results)
    xs = np.arange(len(names))
    ax.bar(
        xs - 0.2,
        [results[k]["understanding"] / 100 for k in names],
        0.4,
        label="understanding (share)",
    )
    ax.bar(xs + 0.2, [results[k]["dice"] for k in names], 0.4, label="Dice with people")
    ax.axhline(0.69, color="k", ls="--", lw=1, label="Incremental Algorithm Dice 0.69")
    ax.set_xticks(xs, names)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(f"GRE3D3, {len(folds)} fold(s) by participant")
    plots.append(save_figure(fig, Path(out) / "gre3d3.png"))
    comparisons = []
    for k, r in results.items():
        comparisons += [
            Comparison(
                f"understanding people's descriptions ({k})",
                round(r["understanding"], 1),
                None,
                "%",
                note=f"{r['n']} held-out descriptions; relational ones {r['understanding_relational']:.1f} % of {r['n_relational']}",
            ),
            Comparison(
                f"Dice of our attribute sets with people's ({k})",
                round(r["dice"], 3),
                None,
                goal="> 0.75",
                met=bool(r["dice"] > 0.75),
                note=f"reference: Incremental Algorithm 0.69; exact matches {r['exact']:.1f} % (IA 24 %)",
            ),
        ]
    summary = (
        f"GRE3D3 cross-validated by participant ({len(folds)} of {n_folds} folds): with the "
        f"{best} learner, the referent of {results[best]['understanding']:.1f} % of held-out people's "
        f"descriptions is found from their words, and our descriptions' attribute sets have a mean Dice "
        f"of {results[best]['dice']:.3f} with theirs ({results[best]['exact']:.1f} % exact; the "
        "Incremental Algorithm: about 0.69, 24 %)."
    )
    figures = {"results": results, "n_folds": n_folds, "folds_run": len(folds)}
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
