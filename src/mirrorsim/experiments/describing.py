"""Describing objects so that a listener finds them (thesis 4.5.3, Table 4.2).

A lexicon is learned from a simulated teacher's corpus; then, on new scenes, the system
describes a target object from its own noisy perception of the scene
(:func:`mirrorsim.language.describe.describe`), and an independent listener resolves the
description. The share resolved to the right object is Table 4.2's measure (thesis: 80.5 %
for the system's descriptions, 87.1 % for people's). The teacher's own descriptions of the
same targets are the "people" column.

The listener (:func:`mirrorsim.language.listener.listener`) shares no code with the
describer: it is rule-based, reads each word by the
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
from mirrorsim.language.evaluation import DESCRIBE_AMBIGUITY
from mirrorsim.language.lessons import lesson_samples, train_lexicon
from mirrorsim.language.listener import listener
from mirrorsim.plotting import new_figure, save_figure

NAME = "describing"
TITLE = "Describing an object so that a listener finds it"
THESIS = "4.5.3, Table 4.2"
CHAPTER = 4


def main(seed: int = 0, out: Path = Path("out"), quick: bool = False) -> ExperimentResult:
    from mirrorsim.language.describe import describe
    from mirrorsim.language.understanding import UnderstandParams, calibrate_temperature

    rng = np.random.default_rng(seed)
    n_train, n_test = (266, 60) if quick else (266, 400)
    lex, train = train_lexicon(rng, n_train)
    # the describer checks its descriptions with the understanding, calibrated on the
    # training utterances, and wants a clear margin (ambiguity_ratio)
    grid = np.geomspace(0.1, 10.0, 13 if quick else 31)
    params = UnderstandParams(
        temperature=calibrate_temperature(lex, train.samples, grid),
        ambiguity_ratio=DESCRIBE_AMBIGUITY,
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
