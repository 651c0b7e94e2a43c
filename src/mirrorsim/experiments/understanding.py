"""Understanding descriptions: finding the referent (thesis 4.5.3, Table 4.3).

A lexicon is learned from a simulated teacher's corpus (4.5.1: 266 utterances, about a
third of them complex), then used to find the referent of each utterance, on the training
scenes and on new scenes with new utterances: for simple and complex (spatial) utterances,
with and without the teacher's pointing. The teacher's descriptions do not always single
the target out (it picks attributes at random, like a person who points as well), so the
accuracy is also given on the descriptions that do (checked against the scene's true
categories with the teacher's true meanings): that is the setting of Table 4.3, whose
participants described the target so that a listener could select it.

The objects are observed through a perception model: the exact features of each shape
(colour constancy as :func:`~mirrorsim.language.scene.true_features`, the superellipse of
the shape fitted once per kind) with Gaussian perceptual noise on every channel and the
centroid, so the experiment runs in seconds; ``mirrorsim ground understand`` runs the same
understanding on perceived images.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mirrorsim.experiments.base import Comparison, ExperimentResult
from mirrorsim.experiments.plotting import new_figure, save_figure

NAME = "understanding"
TITLE = "Finding the referent of a description"
THESIS = "4.5.3, Table 4.3"
CHAPTER = 4


class Noise(NamedTuple):
    """Perceptual noise of the observation model (standard deviations)."""

    colour: float = 0.03
    shape: float = 0.04
    size: float = 0.06  # relative
    centroid: float = 1.5  # pixels


_NOISE = Noise()


@cache
def _shape_vector(kind: str) -> tuple[float, ...]:
    """The superellipse shape vector of a kind (scale- and rotation-free), fitted once."""
    from mirrorsim.language.perception import fit_superellipse
    from mirrorsim.language.scene import SceneObject, outline, resample_outline

    o = SceneObject(kind, "red", "large", np.array([0.0, 0.0]), 40.0, 0.0, (1.0, 0.0, 0.0))
    pts = resample_outline(outline(o))
    return tuple(float(v) for v in fit_superellipse(pts).shape_vector())


def observe(scene, rng: np.random.Generator, noise: Noise = _NOISE):
    """The scene's objects as a noisy perception sees them, in scene order.

    Returns
    -------
    tuple of ObjectFeatures
    """
    from mirrorsim.language.features import ObjectFeatures
    from mirrorsim.language.perception import TABLE_WHITE
    from mirrorsim.language.scene import outline
    from mirrorsim.sim.shapes_render import RenderParams

    white = TABLE_WHITE / max(RenderParams().table_rgb)
    out = []
    for o in scene.objects:
        poly = outline(o)
        x, y = poly[:, 0], poly[:, 1]
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        area = 0.5 * cross.sum()
        c = np.array(
            [((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]
        ) / (6 * area)
        c = c + noise.centroid * rng.normal(size=2)
        colour = np.clip(np.asarray(o.rgb) * white + noise.colour * rng.normal(size=3), 0, 1)
        shape = np.asarray(_shape_vector(o.kind)) + noise.shape * rng.normal(size=4)
        size = abs(area) / (scene.width * scene.height) * np.exp(noise.size * rng.normal())
        out.append(
            ObjectFeatures(
                c,
                [x.min(), y.min(), x.max(), y.max()],
                {"colour": colour, "shape": shape, "size": [size]},
            )
        )
    return tuple(out)


def _nearest(scene, xy) -> int:
    return int(np.argmin([np.hypot(*(o.center - np.asarray(xy))) for o in scene.objects]))


class Lesson(NamedTuple):
    """Teacher scenes with their samples and ground truth."""

    scenes: tuple
    samples: tuple
    truth: tuple  # per sample: the teacher's truth line


def lesson_samples(
    rng: np.random.Generator, n: int, noise: Noise = _NOISE, *, focused_only: bool = False
):
    """A teacher's lesson as samples (target and landmark set for evaluation only).

    Parameters
    ----------
    rng : numpy.random.Generator
    n : number of utterances
    noise : perceptual noise
    focused_only : drop samples whose pointing salience is too spread (as the corpus
        reader does for learning)
    """
    from mirrorsim.language.attention import attend
    from mirrorsim.language.features import Pointing, Sample, tokenize
    from mirrorsim.language.teacher import TeacherParams, teach

    les = teach(rng, TeacherParams(n_samples=n))
    scenes, samples, truth = [], [], []
    for k, (scene, rec) in enumerate(zip(les.scenes, les.records, strict=True)):
        tr = les.truth["lines"][str(k + 1)]
        objs = observe(scene, rng, noise)
        pt = Pointing.make(rec["pointing"]["origin"], rec["pointing"]["direction"])
        att = attend(pt, objs)
        if focused_only and not att.focused:
            continue
        lm = _nearest(scene, tr["landmark_xy"]) if "landmark_xy" in tr else None
        samples.append(
            Sample(
                rec["utterance"],
                tokenize(rec["utterance"]),
                objs,
                att.salience,
                pt,
                target=_nearest(scene, tr["target_xy"]),
                landmark=lm,
            )
        )
        scenes.append(scene)
        truth.append(tr)
    return Lesson(tuple(scenes), tuple(samples), tuple(truth))


def train_lexicon(rng: np.random.Generator, n: int, noise: Noise = _NOISE):
    """Learn a lexicon from a teacher's lesson of ``n`` utterances; returns (lexicon, lesson)."""
    from mirrorsim.language.lexicon import learn_lexicon

    les = lesson_samples(rng, n, noise, focused_only=True)
    # the learner must not read the targets: strip them
    blind = [
        s.__class__(s.utterance, s.words, s.objects, s.salience, s.pointing) for s in les.samples
    ]
    return learn_lexicon(blind), les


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
    from mirrorsim.experiments.describing import singles_out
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
