"""The simulated teacher's lessons seen through a noisy perception model (thesis 4.5).

The chapter-4 experiments (understanding, describing, disambiguation) learn a lexicon from
the project teacher's corpus (:func:`mirrorsim.language.teacher.teach`) and use it on new
scenes. So that they run in seconds, the objects are not rendered and perceived but observed
through a perception model (:func:`observe`): the exact features of each shape (colour
constancy as :func:`~mirrorsim.language.scene.true_features`, the superellipse of the shape
fitted once per kind) with Gaussian perceptual noise (:class:`Noise`) on every channel and on
the centroid. ``mirrorsim ground understand`` runs the same understanding on perceived images.
"""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import numpy as np

__all__ = ["Lesson", "Noise", "lesson_samples", "observe", "train_lexicon"]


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

    Parameters
    ----------
    scene : mirrorsim.language.scene.Scene
    rng : numpy.random.Generator
    noise : Noise
        Standard deviations of the colour (shape (3,)), shape (4,), relative size and
        centroid (pixels, shape (2,)) noise.

    Returns
    -------
    tuple of ObjectFeatures
        One per object: the noisy centroid (shape (2,)), the exact bounding box and the
        channels ``colour`` (3,), ``shape`` (4,) and ``size`` (1,).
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


class Lesson(NamedTuple):
    """Teacher scenes with their samples and ground truth (one entry per kept utterance)."""

    scenes: tuple
    samples: tuple
    truth: tuple  # per sample: the teacher's truth line


def lesson_samples(
    rng: np.random.Generator, n: int, noise: Noise = _NOISE, *, focused_only: bool = False
) -> Lesson:
    """A teacher's lesson as samples (target and landmark set for evaluation only).

    Parameters
    ----------
    rng : numpy.random.Generator
    n : number of utterances
    noise : perceptual noise
    focused_only : drop samples whose pointing salience is too spread (as the corpus
        reader does for learning)

    Returns
    -------
    Lesson
        Each sample's ``target`` (and ``landmark`` for a relational description) is the
        object nearest the teacher's true position.
    """
    from mirrorsim.language.attention import attend
    from mirrorsim.language.evaluation import nearest_index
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
        centres = [o.center for o in scene.objects]
        lm = nearest_index(centres, tr["landmark_xy"]) if "landmark_xy" in tr else None
        samples.append(
            Sample(
                rec["utterance"],
                tokenize(rec["utterance"]),
                objs,
                att.salience,
                pt,
                target=nearest_index(centres, tr["target_xy"]),
                landmark=lm,
            )
        )
        scenes.append(scene)
        truth.append(tr)
    return Lesson(tuple(scenes), tuple(samples), tuple(truth))


def train_lexicon(rng: np.random.Generator, n: int, noise: Noise = _NOISE):
    """Learn a lexicon from a teacher's lesson of ``n`` utterances.

    The samples whose pointing is spread are dropped, and the learner is handed the samples
    without their targets.

    Returns
    -------
    (Lexicon, Lesson)
    """
    from mirrorsim.language.lexicon import learn_lexicon

    les = lesson_samples(rng, n, noise, focused_only=True)
    # the learner must not read the targets: strip them
    blind = [
        s.__class__(s.utterance, s.words, s.objects, s.salience, s.pointing) for s in les.samples
    ]
    return learn_lexicon(blind), les
