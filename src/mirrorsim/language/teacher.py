"""A simulated teacher: scenes, pointing and descriptions like the training corpus of 4.5.1.

The thesis's corpus had 266 utterances from two people, 171 simple (one object) and 95
complex (a spatial relation between two objects); the teacher first points at the object,
then describes it. This teacher does the same on random scenes of coloured shapes:

- **Simple** utterances name the target with a noun phrase of at least one content word
  (colour, size, shape), in varied frames: "the red circle", "this is a small one",
  "look at the big blue object", "that is a triangle", "here is the green oval".
- **Complex** utterances name the target, a spatial term and a landmark (the four
  relations a quarter each):
  "the red circle left of the blue square", "a triangle that is above the green one",
  "look at the small object to the right of the yellow ellipse". A landmark is chosen only
  if the relation is clear (the direction within ``max_relation_deg`` of the axis).
- Function words ("the", "a", "this", "that", "is", "one", "object", "look", "at", "here",
  "to", "of") and synonyms ("big" = "large", "little" = "small", "oval" = "ellipse",
  "oblong" = "rectangle", "over" = "above", "under" = "below") vary the phrasing.
- **Pointing** is imperfect: Gaussian angular noise, and with probability
  ``neighbour_prob`` the hand aims at the object nearest the target instead.

The ground truth (target and landmark positions, the relation, and what every word means:
which channel and which category) is written to a sidecar JSON, never into the corpus.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.language.attention import simulate_pointing
from mirrorsim.language.scene import Scene, SceneSpec, random_scene

__all__ = [
    "COLOUR_WORDS",
    "SHAPE_WORDS",
    "SIZE_WORDS",
    "RELATION_WORDS",
    "FUNCTION_WORDS",
    "TeacherParams",
    "Lesson",
    "word_meanings",
    "relation_between",
    "teach",
    "write_lesson",
]

#: word -> colour category
COLOUR_WORDS: Mapping[str, str] = MappingProxyType(
    {
        "red": "red",
        "green": "green",
        "blue": "blue",
        "yellow": "yellow",
        "orange": "orange",
        "purple": "purple",
    }
)
#: word -> shape kind
SHAPE_WORDS: Mapping[str, str] = MappingProxyType(
    {
        "circle": "circle",
        "square": "square",
        "rectangle": "rectangle",
        "oblong": "rectangle",
        "triangle": "triangle",
        "ellipse": "ellipse",
        "oval": "ellipse",
    }
)
#: word -> size category
SIZE_WORDS: Mapping[str, str] = MappingProxyType(
    {"small": "small", "little": "small", "large": "large", "big": "large"}
)
#: relation -> the phrasings used, the usual one first (used 70 % of the time)
RELATION_WORDS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "left": ("left of", "to the left of"),
        "right": ("right of", "to the right of"),
        "above": ("above", "over"),
        "below": ("below", "under"),
    }
)
#: The ungrounded words the teacher uses.
FUNCTION_WORDS: tuple[str, ...] = (
    "the",
    "a",
    "this",
    "that",
    "is",
    "one",
    "object",
    "look",
    "at",
    "here",
    "to",
    "of",
)

_SPATIAL_WORD = {
    "left": "left",
    "right": "right",
    "above": "above",
    "over": "above",
    "below": "below",
    "under": "below",
}
#: unit direction from landmark to referent for each relation (image y down)
RELATION_DIRECTIONS: Mapping[str, tuple[float, float]] = MappingProxyType(
    {"left": (-1.0, 0.0), "right": (1.0, 0.0), "above": (0.0, -1.0), "below": (0.0, 1.0)}
)


class TeacherParams(NamedTuple):
    """How the teacher behaves.

    Attributes
    ----------
    n_samples : int
        Utterances (the thesis: 266).
    complex_fraction : float
        Share of complex utterances (the thesis: 95 / 266).
    noise_deg : float
        Standard deviation of the pointing direction error, degrees.
    neighbour_prob : float
        Probability of pointing at the target's nearest neighbour instead.
    p_colour, p_size, p_shape : float
        Probability that a noun phrase mentions the colour, the size, the shape.
    max_relation_deg : float
        A relation is used only if the landmark-to-target direction is within this angle
        of the relation's axis.
    spec : SceneSpec
        The scenes.
    """

    n_samples: int = 266
    complex_fraction: float = 95 / 266
    noise_deg: float = 4.0
    neighbour_prob: float = 0.08
    p_colour: float = 0.8
    p_size: float = 0.4
    p_shape: float = 0.75
    max_relation_deg: float = 30.0
    spec: SceneSpec = SceneSpec(n_objects=(3, 5))


class Lesson(NamedTuple):
    """What :func:`teach` produced: one entry per utterance, in order."""

    scenes: tuple[Scene, ...]
    records: tuple[dict[str, Any], ...]  # corpus lines without the image / objects
    truth: dict[str, Any]  # the sidecar: "meanings", "lines", "params"


def word_meanings() -> dict[str, dict[str, str | None]]:
    """True meaning of every word the teacher uses: ``{"channel": ..., "category": ...}``;
    ``channel`` is ``"colour"``, ``"shape"``, ``"size"``, ``"spatial"`` or None (ungrounded)."""
    out: dict[str, dict[str, str | None]] = {}
    for w, c in COLOUR_WORDS.items():
        out[w] = {"channel": "colour", "category": c}
    for w, c in SHAPE_WORDS.items():
        out[w] = {"channel": "shape", "category": c}
    for w, c in SIZE_WORDS.items():
        out[w] = {"channel": "size", "category": c}
    for w, c in _SPATIAL_WORD.items():
        out[w] = {"channel": "spatial", "category": c}
    for w in FUNCTION_WORDS:
        out.setdefault(w, {"channel": None, "category": None})
    return out


def relation_between(
    referent_xy: np.ndarray, landmark_xy: np.ndarray, max_deg: float = 30.0
) -> str | None:
    """The relation "referent REL landmark" if the direction is within ``max_deg`` of an axis."""
    d = np.asarray(referent_xy, float) - np.asarray(landmark_xy, float)
    n = float(np.hypot(*d))
    if n < 1e-9:
        return None
    for rel, u in RELATION_DIRECTIONS.items():
        if np.degrees(np.arccos(np.clip(d @ np.asarray(u) / n, -1, 1))) <= max_deg:
            return rel
    return None


def _noun_phrase(
    rng: np.random.Generator, obj, p: TeacherParams, plain_det: bool = False
) -> tuple[str, list[str]]:
    """A noun phrase for ``obj`` and the attribute names it uses."""
    while True:
        use_c = rng.random() < p.p_colour
        use_z = rng.random() < p.p_size
        use_s = rng.random() < p.p_shape
        if use_c or use_z or use_s:
            break
    words, attrs = [], []
    if use_z:
        words.append(str(rng.choice([w for w, c in SIZE_WORDS.items() if c == obj.size])))
        attrs.append("size")
    if use_c:
        words.append(str(rng.choice([w for w, c in COLOUR_WORDS.items() if c == obj.colour])))
        attrs.append("colour")
    if use_s:
        syn = [w for w, c in SHAPE_WORDS.items() if c == obj.kind]
        # the canonical name most of the time, a synonym sometimes
        words.append(syn[0] if len(syn) == 1 or rng.random() < 0.7 else str(rng.choice(syn[1:])))
        attrs.append("shape")
    else:
        words.append(str(rng.choice(["one", "object"])))
    det = str(rng.choice(["the", "a"] if plain_det else ["the", "a", "this", "that", "the"]))
    return " ".join([det, *words]), attrs


_SIMPLE_FRAMES = (
    "{np}",
    "this is {np}",
    "that is {np}",
    "look at {np}",
    "here is {np}",
    "{np}",
    "{np} here",
)
_COMPLEX_FRAMES = (
    "{t} {rel} {l}",
    "{t} that is {rel} {l}",
    "look at {t} {rel} {l}",
    "this is {t} {rel} {l}",
)


def _nearest_other(scene: Scene, i: int) -> int | None:
    c = np.array([o.center for o in scene.objects])
    d = np.hypot(*(c - c[i]).T)
    d[i] = np.inf
    return int(np.argmin(d)) if len(d) > 1 else None


def teach(rng: np.random.Generator, params: TeacherParams | None = None) -> Lesson:
    """Generate scenes, pointing gestures and utterances.

    Parameters
    ----------
    rng : numpy.random.Generator
    params : TeacherParams, optional

    Returns
    -------
    Lesson
        ``records[k]`` has ``utterance`` and ``pointing`` (image pixels); ``truth["lines"]``
        is keyed by the 1-based corpus line ``str(k + 1)``.
    """
    p = TeacherParams() if params is None else params
    n = int(p.n_samples)
    if n < 1:
        raise ValueError(f"n_samples: expected at least 1, found {n}")
    n_complex = int(round(n * p.complex_fraction))
    kinds = np.array([True] * n_complex + [False] * (n - n_complex))
    rng.shuffle(kinds)
    scenes, records, lines = [], [], {}
    size = (p.spec.width, p.spec.height)
    # the relations are balanced: a quarter each (a wide image would favour left/right)
    wanted = [tuple(RELATION_DIRECTIONS)[i % 4] for i in range(n_complex)]
    rng.shuffle(wanted)
    for k, is_complex in enumerate(kinds):
        want = wanted.pop() if is_complex else None
        while True:
            scene = random_scene(rng, p.spec)
            t = int(rng.integers(len(scene.objects)))
            if not is_complex:
                break
            cand = [
                j
                for j in range(len(scene.objects))
                if j != t
                and relation_between(
                    scene.objects[t].center, scene.objects[j].center, p.max_relation_deg
                )
                == want
            ]
            if cand:
                lm, rel = cand[int(rng.integers(len(cand)))], want
                break
        target = scene.objects[t]
        frame = str(rng.choice(_COMPLEX_FRAMES if is_complex else _SIMPLE_FRAMES))
        np_t, attrs_t = _noun_phrase(
            rng, target, p, plain_det=frame.split()[0] in ("this", "that", "here")
        )
        entry: dict[str, Any] = {
            "kind": "complex" if is_complex else "simple",
            "target_xy": target.center.tolist(),
            "target": {"kind": target.kind, "colour": target.colour, "size": target.size},
            "target_attributes": attrs_t,
        }
        if is_complex:
            land = scene.objects[lm]
            np_l, attrs_l = _noun_phrase(rng, land, p, plain_det=True)
            phrases = RELATION_WORDS[rel]  # the first is the usual one, a synonym sometimes
            phr = phrases[0] if rng.random() < 0.7 else str(rng.choice(phrases[1:]))
            utt = frame.format(t=np_t, rel=phr, l=np_l)
            entry.update(
                relation=rel,
                landmark_xy=land.center.tolist(),
                landmark={"kind": land.kind, "colour": land.colour, "size": land.size},
                landmark_attributes=attrs_l,
            )
        else:
            utt = frame.format(np=np_t)
        aim = t
        if rng.random() < p.neighbour_prob:
            nb = _nearest_other(scene, t)
            aim = t if nb is None else nb
        others = np.array([o.center for j, o in enumerate(scene.objects) if j != aim]).reshape(
            -1, 2
        )
        pt = simulate_pointing(rng, scene.objects[aim].center, size, p.noise_deg, others=others)
        entry["pointed_at_target"] = aim == t
        records.append(
            {
                "utterance": utt,
                "pointing": {"origin": pt.origin.tolist(), "direction": pt.direction.tolist()},
            }
        )
        lines[str(k + 1)] = entry
        scenes.append(scene)
    truth = {
        "meanings": word_meanings(),
        "lines": lines,
        "params": {
            "n_samples": n,
            "n_complex": n_complex,
            "n_simple": n - n_complex,
            "noise_deg": p.noise_deg,
            "neighbour_prob": p.neighbour_prob,
        },
    }
    return Lesson(tuple(scenes), tuple(records), truth)


def write_lesson(
    out: str | Path,
    rng: np.random.Generator,
    params: TeacherParams | None = None,
    *,
    images: bool = True,
    progress: bool = False,
    perceive: bool = True,
    jobs: int = 1,
) -> dict[str, Path]:
    """Write a teacher's corpus: ``corpus.jsonl``, ``truth.json`` and ``img/NNNN.png``.

    Parameters
    ----------
    out : folder (created)
    rng : numpy.random.Generator
        Drives the scenes, utterances, pointing and the rendering.
    params : TeacherParams, optional
    images : bool
        True: render each scene and write image lines. False: write ``objects`` lines with
        the scenes' exact features (no rendering, no perception noise).
    progress : bool
    perceive : bool
        With images: perceive them once now and store the perception cache
        (``corpus.jsonl.perceived.json``), so that reading the corpus later is fast.
    jobs : int
        Worker processes for that perception.

    Returns
    -------
    dict with the paths ``corpus``, ``truth``, ``images`` (folder) and ``cache`` (None if
    not written).
    """
    from mirrorsim.io import atomic_write_json
    from mirrorsim.language.corpus import write_corpus
    from mirrorsim.language.scene import render_scene, true_features
    from mirrorsim.sim.shapes_render import write_png

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lesson = teach(rng, params)
    recs = []
    img_dir = out / "img"
    items = list(enumerate(zip(lesson.scenes, lesson.records, strict=True)))
    if progress:
        from mirrorsim.progress import track

        items = track(
            items, description="teacher: rendering scenes" if images else "teacher: writing"
        )
    for k, (scene, rec) in items:
        rec = dict(rec)
        if images:
            name = f"img/{k + 1:04d}.png"
            write_png(out / name, render_scene(scene, rng))
            recs.append({"image": name, **rec})
        else:
            recs.append(
                {
                    **rec,
                    "objects": [o.to_json() for o in true_features(scene)],
                    "image_size": [scene.width, scene.height],
                }
            )
    write_corpus(out / "corpus.jsonl", recs)
    atomic_write_json(out / "truth.json", lesson.truth)
    cache = None
    if images and perceive:
        from mirrorsim.language.corpus import cache_path, perceive_images

        perceive_images(
            out / "corpus.jsonl",
            [r["image"] for r in recs],
            cache=True,
            jobs=jobs,
            progress=progress,
        )
        cache = cache_path(out / "corpus.jsonl")
    return {
        "corpus": out / "corpus.jsonl",
        "truth": out / "truth.json",
        "images": img_dir,
        "cache": cache,
    }
