"""Questions per ambiguous command: the thesis's rule, information gain, the optimal tree.

Thesis 4.4 (Fig. 4.7-4.8): random table-top scenes of coloured shapes are turned into a
knowledge base (colour, shape and size facts; left_of / right_of / above / below between
objects); an ambiguous query (one attribute that several objects share) is resolved by a
disambiguation tree. We compare the mean number of yes/no questions of the thesis's greedy
entropy measure, of the standard expected-information-gain rule and of the optimal tree
(exhaustive search), with the lower bound log2(N). A variant runs the same comparison on
scenes of shapes observed with perceptual noise and turned into facts through a lexicon
learned from the teacher's corpus (:func:`perceived_variant`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.language.disambiguation import (
    build_tree,
    draw_tree,
    entropy_bound,
    expected_questions,
    leaves,
    questions_from_kb,
    tree_to_json,
)
from mirrorsim.language.kb import KnowledgeBase
from mirrorsim.language.lessons import observe, train_lexicon
from mirrorsim.plotting import new_figure, save_figure

NAME = "disambiguation"
TITLE = "Resolving ambiguous commands with yes/no questions"
THESIS = "4.4, Fig. 4.7-4.8"
CHAPTER = 4

COLOURS = ("red", "green", "blue", "yellow")
SHAPES = ("circle", "square", "rectangle", "triangle")
SIZES = ("small", "large")
RULES = ("thesis", "information", "optimal")


def spatial_relations(names, xy, margin: float = 0.05):
    """left_of / right_of / above / below by the dominant axis of the offset (image y down)."""
    rels = []
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i == j:
                continue
            dx, dy = xy[i] - xy[j]
            if abs(dx) >= abs(dy) and abs(dx) > margin:
                rels.append(("left_of" if dx < 0 else "right_of", a, b))
            elif abs(dy) > margin:
                rels.append(("above" if dy < 0 else "below", a, b))
    return rels


def random_scene(rng: np.random.Generator, n_objects: int) -> KnowledgeBase:
    """A symbolic scene: attributes drawn at random, positions on the unit table."""
    names = [f"o{i + 1}" for i in range(n_objects)]
    attrs = {
        o: [
            SIZES[rng.integers(len(SIZES))],
            COLOURS[rng.integers(len(COLOURS))],
            SHAPES[rng.integers(len(SHAPES))],
        ]
        for o in names
    }
    xy = rng.uniform(0, 1, size=(n_objects, 2))
    return KnowledgeBase.from_facts(names, attrs, spatial_relations(names, xy))


def ambiguous_query(kb: KnowledgeBase, rng: np.random.Generator, min_candidates: int = 3):
    """An attribute query with at least ``min_candidates`` answers, or None.

    One query in four is ``object(X)`` ("point at the object"), whose candidates are the
    whole scene.
    """
    if rng.random() < 0.25:
        return "object(X)", list(kb.objects)
    preds = [p for p, a in kb.predicates().items() if a == 1]
    rng.shuffle(preds)
    for p in preds:
        cands = kb.referents(f"{p}(X)")
        if len(cands) >= min_candidates:
            return f"{p}(X)", cands
    return None


def perceived_variant(rng: np.random.Generator, n_scenes: int) -> dict:
    """The same comparison on scenes seen through a learned lexicon.

    A lexicon is learned from a teacher's corpus (the perception model of
    :mod:`mirrorsim.language.lessons`); random scenes of 6-10 shapes are observed with perceptual noise and
    turned into a knowledge base through the lexicon
    (:func:`mirrorsim.language.understanding.scene_facts`: nearest category per channel,
    spatial terms per pair). An ambiguous query is an attribute with at least three answers
    (or ``object(X)`` one time in four).

    Returns
    -------
    dict with the mean questions per rule, the mean bound and the number of scenes.
    """
    from mirrorsim.language.scene import SceneSpec
    from mirrorsim.language.scene import random_scene as random_shapes
    from mirrorsim.language.understanding import scene_facts

    lex, _ = train_lexicon(rng, 266)
    spec = SceneSpec(n_objects=(6, 10))
    per_rule: dict[str, list[float]] = {r: [] for r in RULES}
    bounds = []
    tries = 0
    while len(bounds) < n_scenes and tries < 20 * n_scenes:
        tries += 1
        kb = scene_facts(lex, observe(random_shapes(rng, spec), rng))
        found = ambiguous_query(kb, rng)
        if found is None:
            continue
        _, cands = found
        qs = questions_from_kb(kb)
        for r in RULES:
            per_rule[r].append(expected_questions(build_tree(cands, qs, r)))
        bounds.append(entropy_bound(len(cands)))
    return {
        "mean_questions": {r: float(np.mean(v)) for r, v in per_rule.items()},
        "mean_bound_log2N": float(np.mean(bounds)),
        "n_scenes": len(bounds),
    }


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    rng = np.random.default_rng(seed)
    n_scenes = 60 if quick else 400
    per_rule: dict[str, list[float]] = {r: [] for r in RULES}
    attrs_only: dict[str, list[float]] = {r: [] for r in RULES}
    bounds, sizes, unresolved = [], [], 0
    example = None
    while len(bounds) < n_scenes:
        kb = random_scene(rng, int(rng.integers(6, 13)))
        found = ambiguous_query(kb, rng)
        if found is None:
            continue
        query, cands = found
        trees = {r: build_tree(cands, questions_from_kb(kb), r) for r in RULES}
        for r, t in trees.items():
            per_rule[r].append(expected_questions(t))
        plain = questions_from_kb(kb, relations=False)
        for r in RULES:
            attrs_only[r].append(expected_questions(build_tree(cands, plain, r)))
        bounds.append(entropy_bound(len(cands)))
        sizes.append(len(cands))
        unresolved += any(len(leaf.objects) > 1 for leaf in leaves(trees["optimal"]))
        if example is None and 5 <= len(cands) <= 7:
            example = (kb, query, cands, trees)
    means = {r: float(np.mean(v)) for r, v in per_rule.items()}
    means_plain = {r: float(np.mean(v)) for r, v in attrs_only.items()}
    ratio_plain = means_plain["thesis"] / means_plain["optimal"]
    bound = float(np.mean(bounds))
    ratio = means["thesis"] / means["optimal"]
    plots = []
    fig, ax = new_figure(width=6.5, height=4)
    by_n = sorted(set(sizes))
    sizes_a = np.array(sizes)
    for r, marker in zip(RULES, "osd", strict=True):
        vals = np.array(per_rule[r])
        ax.plot(by_n, [vals[sizes_a == n].mean() for n in by_n], marker=marker, label=r)
    ax.plot(by_n, [np.log2(n) for n in by_n], "k--", label="log2 N bound")
    ax.set_xlabel("candidates N")
    ax.set_ylabel("mean questions to the referent")
    ax.legend()
    ax.set_title("Questions per ambiguous command")
    plots.append(save_figure(fig, Path(out) / "questions_vs_candidates.png"))
    figures = {
        "mean_questions": means,
        "mean_bound_log2N": bound,
        "candidates": sizes,
        "questions": per_rule,
        "mean_questions_attributes_only": means_plain,
        "unresolvable_scenes": unresolved,
    }
    if example is not None:
        kb, query, cands, trees = example
        labels = {o: f"{o}: " + " ".join(kb.attributes_of(o)) for o in kb.objects}
        for r in RULES:
            fig, ax = new_figure(width=max(7.0, 1.9 * len(cands)), height=4.5)
            draw_tree(trees[r], ax, labels, title=f"{r} rule, query {query}")
            plots.append(save_figure(fig, Path(out) / f"tree_{r}.png"))
        figures["example"] = {
            "query": query,
            "candidates": cands,
            "trees": {r: tree_to_json(t) for r, t in trees.items()},
        }
    comparisons = [
        Comparison(
            "mean questions, thesis rule",
            means["thesis"],
            note=f"{len(bounds)} scenes of 6-12 objects",
        ),
        Comparison("mean questions, information gain", means["information"]),
        Comparison("mean questions, optimal tree", means["optimal"]),
        Comparison("lower bound log2 N (mean)", bound),
        Comparison(
            "thesis rule / optimal",
            ratio,
            goal="<= 1.10",
            met=bool(ratio <= 1.10),
            note="issue #5 goal: within 10 % of the optimal tree",
        ),
        Comparison(
            "mean questions, attributes only: thesis / information / optimal",
            f"{means_plain['thesis']:.3f} / {means_plain['information']:.3f} / {means_plain['optimal']:.3f}",
            note="no relational questions: fewer balanced splits",
        ),
        Comparison(
            "thesis rule / optimal, attributes only",
            ratio_plain,
            goal="<= 1.10",
            met=bool(ratio_plain <= 1.10),
        ),
    ]
    perceived = perceived_variant(rng, 12 if quick else 80)
    figures["perceived"] = perceived
    pm = perceived["mean_questions"]
    comparisons.append(
        Comparison(
            "thesis rule / optimal, scenes perceived through a learned lexicon",
            pm["thesis"] / pm["optimal"],
            goal="<= 1.10",
            met=bool(pm["thesis"] / pm["optimal"] <= 1.10),
            note=(
                f"{perceived['n_scenes']} scenes of 6-10 shapes; mean questions thesis / information / "
                f"optimal {pm['thesis']:.3f} / {pm['information']:.3f} / {pm['optimal']:.3f}, "
                f"bound {perceived['mean_bound_log2N']:.3f}"
            ),
        )
    )
    summary = (
        f"Over {len(bounds)} random scenes with an ambiguous attribute query ({np.mean(sizes):.1f} candidates "
        f"on average), the thesis's greedy measure needs {means['thesis']:.2f} questions, expected information "
        f"gain {means['information']:.2f}, the optimal tree {means['optimal']:.2f}; the bound log2 N averages "
        f"{bound:.2f}."
    )
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
