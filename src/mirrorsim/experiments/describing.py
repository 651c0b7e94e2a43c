"""Describing objects so that a listener finds them (thesis 4.5.3, Table 4.2).

A lexicon is learned from a simulated teacher's corpus; then, on new scenes, the system
describes a target object from its own noisy perception of the scene
(:func:`mirrorsim.language.describe.describe`), and an independent listener resolves the
description. The share resolved to the right object is Table 4.2's measure (thesis: 80.5 %
for the system's descriptions, 87.1 % for people's). The teacher's own descriptions of the
same targets are the "people" column.

The listener shares no code with the describer: it is rule-based, reads each word by the
teacher's true meanings (:func:`mirrorsim.language.teacher.word_meanings`), sees the true
categories of the objects (kind, colour, size), each misperceived with probability
``miss``, and their centres with pixel noise, checks a relation by the direction from the
landmark (within 45 degrees of the relation's axis), and guesses among the objects that fit
when several do.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.experiments.plotting import new_figure, save_figure

NAME = "describing"
TITLE = "Describing an object so that a listener finds it"
THESIS = "4.5.3, Table 4.2"
CHAPTER = 4

#: The describer's margin: a description is clear when no other object is at least this
#: share as probable as the target under the (calibrated) understanding.
AMBIGUITY = 0.1

_CHANNEL_ATTR = {"colour": "colour", "shape": "kind", "size": "size"}


def _read(utterance: str):
    """(target categories, relation, landmark categories) by the teacher's true meanings."""
    from mirrorsim.language.evaluation import read_by_meanings
    from mirrorsim.language.features import tokenize

    return read_by_meanings(tokenize(utterance))


def _fits(obj_cats: dict, wanted: dict) -> bool:
    return all(obj_cats.get(ch) == cat for ch, cat in wanted.items())


def _candidates(utterance: str, cats: list[dict], xy: np.ndarray) -> list[int]:
    from mirrorsim.language.teacher import relation_between

    target, rel, landmark = _read(utterance)
    n = len(cats)
    cand = [a for a in range(n) if _fits(cats[a], target)]
    if rel is None:
        return cand
    return [
        a
        for a in cand
        if any(
            b != a and _fits(cats[b], landmark) and relation_between(xy[a], xy[b], 45.0) == rel
            for b in range(n)
        )
    ]


def _true_cats(scene) -> list[dict]:
    return [{ch: getattr(o, attr) for ch, attr in _CHANNEL_ATTR.items()} for o in scene.objects]


def singles_out(utterance: str, scene) -> bool:
    """Whether the description fits exactly one object of the scene, by the true meanings."""
    xy = np.array([o.center for o in scene.objects])
    return len(_candidates(utterance, _true_cats(scene), xy)) == 1


def listener(
    utterance: str,
    scene,
    rng: np.random.Generator,
    *,
    miss: float = 0.03,
    jitter: float = 4.0,
) -> int:
    """The object an independent, rule-based listener picks for ``utterance`` in ``scene``.

    Parameters
    ----------
    utterance : str
    scene : Scene (ground truth: kinds, colours, sizes, centres)
    rng : numpy.random.Generator
    miss : probability of misperceiving each category of each object
    jitter : standard deviation of the perceived centres, pixels

    Returns
    -------
    int
        The chosen object (a guess among the best-fitting ones).
    """
    from mirrorsim.language.scene import COLOURS, SHAPE_KINDS, SIZES

    options = {"colour": tuple(COLOURS), "shape": SHAPE_KINDS, "size": tuple(SIZES)}
    cats = []
    for c in _true_cats(scene):
        seen = dict(c)
        for ch, val in c.items():
            if rng.random() < miss:
                seen[ch] = str(rng.choice([v for v in options[ch] if v != val]))
        cats.append(seen)
    xy = np.array([o.center for o in scene.objects]) + jitter * rng.normal(size=(len(cats), 2))
    cand = _candidates(utterance, cats, xy)
    if not cand:  # nothing fits all: the objects that fit the most of the target's words
        target, _, _ = _read(utterance)
        score = np.array([sum(c.get(ch) == v for ch, v in target.items()) for c in cats])
        cand = list(np.flatnonzero(score == score.max()))
    return int(rng.choice(cand))


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.experiments.understanding import lesson_samples, train_lexicon
    from mirrorsim.language.describe import describe
    from mirrorsim.language.understanding import UnderstandParams, calibrate_temperature

    rng = np.random.default_rng(seed)
    n_train, n_test = (266, 60) if quick else (266, 400)
    lex, train = train_lexicon(rng, n_train)
    # the describer checks its descriptions with the understanding, calibrated on the
    # training utterances, and wants a clear margin (ambiguity_ratio)
    grid = np.geomspace(0.1, 10.0, 13 if quick else 31)
    params = UnderstandParams(
        temperature=calibrate_temperature(lex, train.samples, grid), ambiguity_ratio=AMBIGUITY
    )
    test = lesson_samples(rng, n_test)
    ours, short, people, self_resolved, spatial, lengths = [], [], [], [], [], []
    examples = []
    for s, scene in zip(test.samples, test.scenes, strict=True):
        d = describe(lex, s.objects, s.target, params)
        ours.append(listener(d.text, scene, rng) == s.target)
        brief = describe(lex, s.objects, s.target, params, order="short")
        short.append(listener(brief.text, scene, rng) == s.target)
        people.append(listener(s.utterance, scene, rng) == s.target)
        self_resolved.append(d.resolved)
        spatial.append(d.landmark is not None)
        lengths.append(len(d.words))
        if len(examples) < 12:
            examples.append(
                {
                    "teacher": s.utterance,
                    "ours": d.text,
                    "ours_short": brief.text,
                    "listener_ok": bool(ours[-1]),
                }
            )
    ours_pct = 100 * float(np.mean(ours))
    people_pct = 100 * float(np.mean(people))
    plots = []
    fig, ax = new_figure(width=5.5, height=3.6)
    ax.bar([0, 1], [ours_pct, people_pct], 0.5, color=["tab:blue", "tab:orange"])
    ax.plot([-0.25, 0.25], [80.5, 80.5], "k--", lw=1, label="thesis system 80.5 %")
    ax.plot([0.75, 1.25], [87.1, 87.1], "k:", lw=1, label="thesis people 87.1 %")
    ax.set_xticks([0, 1], ["our descriptions", "teacher's descriptions"])
    ax.set_ylabel("resolved by the listener (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("Describing (Table 4.2)")
    plots.append(save_figure(fig, Path(out) / "describing_resolved.png"))
    figures = {
        "n": len(ours),
        "ours_resolved": ours_pct,
        "ours_short_resolved": 100 * float(np.mean(short)),
        "teacher_resolved": people_pct,
        "self_check_resolved": 100 * float(np.mean(self_resolved)),
        "spatial_share": 100 * float(np.mean(spatial)),
        "mean_words": float(np.mean(lengths)),
        "examples": examples,
        "temperature": params.temperature,
        "ambiguity_ratio": params.ambiguity_ratio,
    }
    comparisons = [
        Comparison(
            "descriptions resolved by an independent listener (system)",
            round(ours_pct, 1),
            80.5,
            "%",
            goal="> 90",
            met=bool(ours_pct > 90),
            note=f"{len(ours)} targets in new scenes; listener with 3 % category errors, 4 px jitter",
        ),
        Comparison(
            "descriptions resolved, briefest variant (order='short')",
            round(100 * float(np.mean(short)), 1),
            80.5,
            "%",
        ),
        Comparison(
            "descriptions resolved (teacher's own descriptions: 'people')",
            round(people_pct, 1),
            87.1,
            "%",
        ),
        Comparison(
            "our descriptions with a spatial clause",
            round(100 * float(np.mean(spatial)), 1),
            None,
            "%",
        ),
        Comparison("mean words per description", round(float(np.mean(lengths)), 2)),
    ]
    summary = (
        f"On {len(ours)} targets in new scenes, an independent rule-based listener finds the object from "
        f"{ours_pct:.1f} % of our descriptions and {people_pct:.1f} % of the teacher's (thesis, Table 4.2: "
        f"80.5 % system, 87.1 % people); {figures['spatial_share']:.0f} % of ours use a spatial clause."
    )
    return ExperimentResult(NAME, TITLE, THESIS, summary, figures, comparisons, plots)
