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
  our description names, :func:`~mirrorsim.language.content_selection.attribute_set`) and
  each held-out person's attribute set (the corpus's ``PATTERN``), the share of exact
  matches and, per attribute, the share of descriptions where ours and the person's agree
  on it. The relational Incremental Algorithm of the corpus's repository reaches a mean
  Dice of about 0.69 (24 % exact).

Two describers are compared: the scene-sensitive describer of the ``describing`` experiment
(:func:`~mirrorsim.language.describe.describe`, with that experiment's clear margin), and
the learned content selection (:mod:`mirrorsim.language.content_selection`): per fold, a
per-attribute logistic model of which attributes the *training* participants said, given
perceived features of the scene, and the sayable, resolving set with the highest expected
Dice under it that the understanding (with its calibrated temperature and default margin)
resolves to the target, else the describer's description. ``selected`` is the model's first choice before realisation (what the
lexicon's words and the resolution check cost). ``new scenes`` fits the content model, in
each fold, without the training participants' descriptions of any scene of the same design
(:func:`designs`: the same features apart from the relation's direction; four scenes of the
twenty): how the model does on a kind of scene it has never seen (``selected (new scenes)``:
its first choice there, before realisation). Nothing of the held-out participants'
descriptions is used for either.

The attribute set of a description is the channels it names (as the describer and the
content model see it); ``(read)`` is the set a reader annotates in its words
(:func:`read_attributes`, GRE3D3's words for colours, types, sizes and relations), which
differs where the lexicon says a channel with a word that is not the attribute's (a learned
size channel of function words says "the").

Two learners are compared: the lexicon learner's default two rounds (simple / complex
decided by the learner, spatial terms from the complex samples) and one round on all
samples (GRE3D3's salience is concentrated on the target, as the target was marked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.datasets import shared_data
from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.language.content_selection import (
    LANDMARK_ATTRIBUTES,
    RELATION,
    TARGET_ATTRIBUTES,
    attribute_set,
    dice,
)
from mirrorsim.language.evaluation import DESCRIBE_AMBIGUITY
from mirrorsim.plotting import new_figure, save_figure

__all__ = [
    "attribute_set",
    "designs",
    "dice",
    "fold_result",
    "main",
    "read_attributes",
    "scores",
]

NAME = "gre3d3"
TITLE = "Understanding and describing people's referring expressions (GRE3D3)"
THESIS = "4.5.3 (Tables 4.2, 4.3) on a real corpus"
CHAPTER = 4

#: The attributes whose per-attribute agreement is reported.
ATTRIBUTES = (*TARGET_ATTRIBUTES.values(), RELATION, *LANDMARK_ATTRIBUTES.values(), "lm_loc")
#: Reference: the relational Incremental Algorithm on GRE3D3 (the data README).
IA_DICE, IA_EXACT = 0.69, 24.0


#: How a reader annotates our words by GRE3D3's scheme (the words people used, typos and all).
_READ = {
    "col": frozenset({"red", "green", "blue", "yellow", "orange", "yel"}),
    "type": frozenset(
        {"ball", "balls", "sphere", "spheres", "cube", "cubes", "box", "boxes", "square", "sqaure"}
    ),
    "size": frozenset(
        {"small", "smaller", "smallest", "little", "large", "larger", "big", "bigger"}
    ),
    "loc": frozenset({"left", "right", "leftmost", "rightmost", "righthand"}),
}
_SPATIAL = frozenset(
    {"on", "top", "ontop", "atop", "in", "front", "infront", "next", "beside", "behind", "under"}
    | {"above", "below", "stacked", "sitting", "placed", "lying", "perched"}
)


def read_attributes(words) -> frozenset[str]:
    """The attribute set a reader would annotate in our words (an independent check of the
    channel-level :func:`attribute_set`): colour, type, size and location words of the
    target, then, from the first spatial word on, ``rel`` and the landmark's."""
    out, side = set(), "tg"
    for w in words:
        if w in _SPATIAL:
            out.add(RELATION)
            side = "lm"
            continue
        out |= {f"{side}_{a}" for a, vocab in _READ.items() if w in vocab}
    return frozenset(out)


def designs(samples, trials) -> dict[int, int]:
    """Scene number -> design: scenes whose content-selection features
    (:func:`~mirrorsim.language.content_selection.scene_features`, perceived) are the same
    apart from the relation's direction share one. GRE3D3's twenty scenes have five designs
    (scenes ``s``, ``s + 5``, ``s + 10``, ``s + 15``)."""
    from mirrorsim.language.content_selection import FEATURE_NAMES, feature_scales, scene_features

    first = {}
    for s, tr in zip(samples, trials, strict=True):
        first.setdefault(tr.scene, s)
    scales = feature_scales(s.objects for s in first.values())
    keep = [k for k, n in enumerate(FEATURE_NAMES) if n != "target_above_landmark"]
    keys: dict[tuple, int] = {}
    out = {}
    for scene, s in sorted(first.items()):
        key = tuple(scene_features(s.objects, s.target, scales)[keep])
        out[scene] = keys.setdefault(key, len(keys))
    return out


def scores(ours: list[frozenset[str]], people: list[frozenset[str]]) -> dict:
    """Mean Dice, exact-match share (%) and per-attribute agreement (%) of paired sets."""
    return {
        "dice": float(np.mean([dice(a, b) for a, b in zip(ours, people, strict=True)])),
        "exact": 100 * float(np.mean([a == b for a, b in zip(ours, people, strict=True)])),
        "per_attribute": {
            a: 100
            * float(np.mean([(a in o) == (a in p) for o, p in zip(ours, people, strict=True)]))
            for a in ATTRIBUTES
        },
    }


_DESCRIBERS = ("describer", "content selection")
_SETS = (
    *_DESCRIBERS,
    *(f"{d} (read)" for d in _DESCRIBERS),
    "selected",
    "new scenes",
    "selected (new scenes)",
)


def fold_result(samples, trials, design, train, test, lp, grid) -> dict:
    """One fold of the cross-validation: learn on ``train``, understand and describe ``test``.

    A module-level function of plain inputs, so that the folds can run as tasks on the
    executor of :mod:`mirrorsim.studies` (``--workers`` / ``--scheduler``).

    Returns
    -------
    dict
        ``hits`` and ``rel_hits`` (per held-out description, whether its referent was found),
        ``sets`` (per describer, our attribute set for the description's scene), ``people``
        (the participant's attribute set), ``texts`` (scene -> our descriptions) and
        ``lexicon`` (channel -> words).
    """
    from mirrorsim.language.content_selection import ContentSelector, select_description
    from mirrorsim.language.describe import describe
    from mirrorsim.language.lexicon import learn_lexicon
    from mirrorsim.language.understanding import UnderstandParams, calibrate_temperature, understand

    blind = [
        s.__class__(s.utterance, s.words, s.objects, s.salience, s.pointing, speaker=s.speaker)
        for s in (samples[i] for i in train)
    ]
    lex = learn_lexicon(blind, lp)
    labelled = [samples[i] for i in train]
    params = UnderstandParams(temperature=calibrate_temperature(lex, labelled, grid))
    # the describer wants the margin of the describing experiment
    strict = params._replace(ambiguity_ratio=DESCRIBE_AMBIGUITY)

    def selector_without(dz: int | None) -> ContentSelector:
        rows = [i for i in train if dz is None or design[trials[i].scene] != dz]
        return ContentSelector().fit(
            [(samples[i].objects, samples[i].target) for i in rows],
            [trials[i].pattern for i in rows],
        )

    selector = selector_without(None)
    unseen = {dz: selector_without(dz) for dz in {design[trials[i].scene] for i in test}}
    hits, rel_hits = [], []
    sets: dict[str, list[frozenset[str]]] = {k: [] for k in _SETS}
    people: list[frozenset[str]] = []
    texts: dict[str, dict[int, list[str]]] = {k: {} for k in _DESCRIBERS}
    ours: dict[int, dict[str, frozenset[str]]] = {}
    for i in test:
        s, tr = samples[i], trials[i]
        it = understand(lex, s.objects, s.words, None, params)
        ok = it.referent == s.target
        hits.append(ok)
        if tr.uses_relation:
            rel_hits.append(ok)
        if tr.scene not in ours:
            d0 = describe(lex, s.objects, s.target, strict)
            sel = select_description(
                lex, selector, s.objects, s.target, params, fallback_params=strict
            )
            scene_kind = unseen[design[tr.scene]]
            new = select_description(
                lex, scene_kind, s.objects, s.target, params, fallback_params=strict
            )
            ours[tr.scene] = {
                "describer": attribute_set(d0),
                "content selection": sel.attributes,
                "selected": selector.rank(s.objects, s.target)[0][0],
                "new scenes": new.attributes,
                "selected (new scenes)": scene_kind.rank(s.objects, s.target)[0][0],
                "describer (read)": read_attributes(d0.words),
                "content selection (read)": read_attributes(sel.description.words),
            }
            for k, d in (("describer", d0), ("content selection", sel.description)):
                texts[k].setdefault(tr.scene, []).append(d.text)
        for k in sets:
            sets[k].append(ours[tr.scene][k])
        people.append(frozenset(tr.pattern))
    return {
        "hits": hits,
        "rel_hits": rel_hits,
        "sets": sets,
        "people": people,
        "texts": texts,
        "lexicon": dict(lex.categories().items()),
    }


def main(
    seed: int = 0,
    out: Path = Path("out"),
    quick: bool = False,
    workers: int = 0,
    scheduler: str = "",
) -> ExperimentResult:
    """Run the experiment; ``workers`` > 0 or a ``scheduler`` address runs the folds on Dask
    (:func:`mirrorsim.studies.executor.map_tasks`), with the same results as here."""
    from mirrorsim.language.gre3d3 import gre3d3_corpus, participant_folds
    from mirrorsim.language.lexicon import LearnParams
    from mirrorsim.studies.executor import map_tasks

    root = shared_data("gre3d3", "descriptions.xml")
    rng = np.random.default_rng(seed)
    g = gre3d3_corpus(root, rng)
    samples = g.corpus.samples
    trials = g.trials
    design = designs(samples, trials)
    n_folds = 2 if quick else 5
    folds = participant_folds(samples, n_folds, rng)
    if quick:
        folds = folds[:1]
    learners = {"one round": LearnParams(two_rounds=False)}
    if not quick:
        learners = {"two rounds (default)": LearnParams(), **learners}
    describers = _DESCRIBERS
    grid = np.geomspace(0.1, 10.0, 9 if quick else 21)
    jobs = [(train, test, lp, grid) for lp in learners.values() for train, test in folds]
    done = map_tasks(
        fold_result,
        jobs,
        "gre3d3 folds",
        shared=(samples, trials, design),
        scheduler=scheduler or None,
        workers=workers or None,
    )
    results: dict[str, dict] = {}
    for j, name in enumerate(learners):
        parts = done[j * len(folds) : (j + 1) * len(folds)]
        hits = [h for p in parts for h in p["hits"]]
        rel_hits = [h for p in parts for h in p["rel_hits"]]
        sets = {k: [a for p in parts for a in p["sets"][k]] for k in _SETS}
        people = [a for p in parts for a in p["people"]]
        texts: dict[str, dict[int, list[str]]] = {k: {} for k in describers}
        for p in parts:
            for k in describers:
                for sc, t in p["texts"][k].items():
                    texts[k].setdefault(sc, []).extend(t)
        results[name] = {
            "understanding": 100 * float(np.mean(hits)),
            "understanding_relational": 100 * float(np.mean(rel_hits))
            if rel_hits
            else float("nan"),
            "n_relational": len(rel_hits),
            "n": len(hits),
            **{k: scores(v, people) for k, v in sets.items()},
            "texts": {k: {str(sc): t for sc, t in sorted(v.items())} for k, v in texts.items()},
            "lexicons": [p["lexicon"] for p in parts],
        }
    best = max(results, key=lambda k: results[k]["content selection"]["dice"])
    plots = []
    fig, ax = new_figure(width=6.5, height=3.6)
    names = list(results)
    xs = np.arange(len(names))
    bars = [("understanding (share)", lambda r: r["understanding"] / 100)]
    bars += [(f"Dice, {k}", lambda r, k=k: r[k]["dice"]) for k in describers]
    bars.append(
        ("Dice, content selection as read", lambda r: r["content selection (read)"]["dice"])
    )
    w = 0.8 / len(bars)
    for j, (label, f) in enumerate(bars):
        ax.bar(xs + (j - (len(bars) - 1) / 2) * w, [f(results[k]) for k in names], w, label=label)
    ax.axhline(IA_DICE, color="k", ls="--", lw=1, label=f"Incremental Algorithm Dice {IA_DICE}")
    ax.axhline(0.75, color="r", ls=":", lw=1, label="goal 0.75")
    ax.set_xticks(xs, names)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"GRE3D3, {len(folds)} fold(s) by participant")
    plots.append(save_figure(fig, Path(out) / "gre3d3.png"))
    comparisons = []
    for k, r in results.items():
        comparisons.append(
            Comparison(
                f"understanding people's descriptions ({k})",
                round(r["understanding"], 1),
                None,
                "%",
                note=f"{r['n']} held-out descriptions; relational ones {r['understanding_relational']:.1f} % of {r['n_relational']}",
            )
        )
        rows = {
            "describer": "describer",
            "describer (read)": "describer, as a reader annotates its words",
            "content selection": "learned content selection",
            "content selection (read)": "learned content selection, as a reader annotates its words",
            "new scenes": "learned content selection on kinds of scene it has not seen",
        }
        if k == best:
            rows["selected"] = "the content model's first choice, before the lexicon says it"
            rows["selected (new scenes)"] = "the same, on kinds of scene it has not seen"
        for d, label in rows.items():
            pa = ", ".join(f"{a} {v:.0f}" for a, v in r[d]["per_attribute"].items())
            comparisons.append(
                Comparison(
                    f"Dice of our attribute sets with people's ({label}; {k} lexicon)",
                    round(r[d]["dice"], 3),
                    None,
                    goal="> 0.75",
                    met=bool(r[d]["dice"] > 0.75),
                    note=f"reference: Incremental Algorithm {IA_DICE}; exact matches "
                    f"{r[d]['exact']:.1f} % (IA {IA_EXACT:.0f} %); agreement per attribute (%): {pa}",
                )
            )
    rb = results[best]
    summary = (
        f"GRE3D3 cross-validated by participant ({len(folds)} of {n_folds} folds): with the "
        f"{best} learner, the referent of {rb['understanding']:.1f} % of held-out people's "
        "descriptions is found from their words; the attribute sets of our descriptions have a "
        f"mean Dice with theirs of {rb['content selection']['dice']:.3f} with the learned content "
        f"selection ({rb['content selection']['exact']:.1f} % exact; "
        f"{rb['content selection (read)']['dice']:.3f} as a reader annotates our words; the "
        f"model's first choice {rb['selected']['dice']:.3f}) and "
        f"{rb['describer']['dice']:.3f} with the describer ({rb['describer']['exact']:.1f} % "
        f"exact); the Incremental Algorithm: about {IA_DICE}, {IA_EXACT:.0f} %."
    )
    figures = {"results": results, "n_folds": n_folds, "folds_run": len(folds)}
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
