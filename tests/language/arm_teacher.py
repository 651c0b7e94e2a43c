"""A small teacher like the one of issue 8's report, for the learner's tests (not a style).

Written from the issue's description only, not from ``language/teacher.py``'s frames: scenes of
3-6 objects, the pointing ray starts at the image's bottom edge (where the arm enters the
view), so it passes over other objects on its way to the target (2-8 degrees of noise, a wrong
object now and then); the phrasing uses relative clauses ("an object that is yellow here"),
conjunctions ("the one that is big and green"), bare nouns ("there is rectangle") and
multi-word relations ("on the left of", "to the right of", "on top of", "in front of").
Objects are written as measured features (no rendering). The learner was developed on it, so
figures from it are development figures, not transfer figures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLOURS = {"red": "red", "green": "green", "blue": "blue", "yellow": "yellow"}
SHAPES = {"circle": "circle", "rectangle": "rectangle", "triangle": "triangle", "square": "square"}
SIZES = {"big": "large", "large": "large", "little": "small", "small": "small"}
RELATIONS = {
    "left": ("to the left of", "on the left of", "left of"),
    "right": ("to the right of", "on the right of", "right of"),
    "above": ("on top of", "behind", "above"),
    "below": ("in front of", "below"),
}
SPATIAL = {"left": "left", "right": "right", "top": "above", "behind": "above",
           "above": "above", "front": "below", "below": "below"}  # fmt: skip
FUNCTION = ("there", "is", "an", "a", "object", "that", "here", "the", "one", "which", "this",
            "and", "see", "to", "of", "on", "in", "it", "you", "can", "i", "thing")  # fmt: skip
AXES = {"left": (-1, 0), "right": (1, 0), "above": (0, -1), "below": (0, 1)}


def _relation(t, lm):
    d = np.asarray(t, float) - np.asarray(lm, float)
    n = np.hypot(*d)
    for rel, u in AXES.items():
        if n > 0 and d @ np.asarray(u) / n >= np.cos(np.deg2rad(30)):
            return rel
    return None


def _attrs(rng, obj, full=False):
    """Words of an object's attributes: (size?, colour?, shape?)."""
    while True:
        z, c, s = (rng.random() < p for p in (0.35, 0.75, 0.6))
        if z or c or s:
            break
    size = [w for w, v in SIZES.items() if v == obj.size]
    return (
        str(rng.choice(size)) if z else None,
        obj.colour if c else None,
        obj.kind if s else None,
    )


def _phrase(rng, obj):
    z, c, s = _attrs(rng, obj)
    form = int(rng.integers(4))
    det = str(rng.choice(["the", "a", "an" if (c or s or "o")[0] in "aeiou" else "a"]))
    noun = s or str(rng.choice(["one", "object", "thing"]))
    adj = [a for a in (z, c) if a]
    if form == 0 or not adj or s is None and form == 3:
        return " ".join([det, *adj, noun])
    if form == 1:
        return f"{det} {noun} that is {' and '.join(adj)}"
    if form == 2:
        return f"{det} {noun} which is {' and '.join(adj)}"
    return " ".join([*adj, noun]) if s else " ".join([det, *adj, noun])


SIMPLE = ("there is {np}", "{np} here", "this one is {np}", "i see {np}", "{np}",
          "can you see {np}", "it is {np}")  # fmt: skip
COMPLEX = ("{t} {rel} {l}", "{t} that is {rel} {l}", "this one is {t} which is {rel} {l}",
           "the one that is {rel} {l}", "there is {t} {rel} {l}")  # fmt: skip


def write_arm_corpus(out, n: int = 270, seed: int = 0, complex_share: float = 0.35):
    """Write ``corpus.jsonl`` (objects lines) and ``truth.json`` under ``out``; returns paths."""
    from mirrorsim.io import atomic_write_json
    from mirrorsim.language.corpus import write_corpus
    from mirrorsim.language.scene import SceneSpec, random_scene, true_features

    rng = np.random.default_rng(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    spec = SceneSpec(
        n_objects=(3, 6), kinds=("circle", "rectangle", "triangle", "square"),
        colours=tuple(COLOURS),
    )  # fmt: skip
    recs, lines = [], {}
    for k in range(n):
        is_complex = rng.random() < complex_share
        while True:
            scene = random_scene(rng, spec)
            objs = scene.objects
            t = int(rng.integers(len(objs)))
            if not is_complex:
                break
            cand = [
                (j, _relation(objs[t].center, objs[j].center))
                for j in range(len(objs))
                if j != t and _relation(objs[t].center, objs[j].center)
            ]
            if cand:
                lm, rel = cand[int(rng.integers(len(cand)))]
                break
        if is_complex:
            phr = str(rng.choice(RELATIONS[rel]))
            frame = str(rng.choice(COMPLEX))
            utt = frame.format(t=_phrase(rng, objs[t]), rel=phr, l=_phrase(rng, objs[lm]))
        else:
            utt = str(rng.choice(SIMPLE)).format(np=_phrase(rng, objs[t]))
        aim = t
        if rng.random() < 0.05:
            aim = int(rng.integers(len(objs)))
        # the arm enters at the bottom edge, below the aimed point or off to a side
        tx, ty = objs[aim].center
        origin = np.array([np.clip(tx + rng.normal(0, 120), 5, scene.width - 5), scene.height - 1])
        d = objs[aim].center - origin
        ang = np.arctan2(d[1], d[0]) + np.deg2rad(rng.uniform(2, 8) * rng.choice([-1, 1]))
        recs.append({
            "utterance": utt,
            "pointing": {"origin": origin.tolist(), "direction": [np.cos(ang), np.sin(ang)]},
            "objects": [o.to_json() for o in true_features(scene)],
            "image_size": [scene.width, scene.height],
        })  # fmt: skip
        lines[str(k + 1)] = {
            "kind": "complex" if is_complex else "simple",
            "target_xy": objs[t].center.tolist(),
            "landmark_xy": objs[lm].center.tolist() if is_complex else None,
            "relation": rel if is_complex else None,
            "pointed_at_target": aim == t,
        }
    meanings = {w: {"channel": "colour", "category": c} for w, c in COLOURS.items()}
    meanings.update({w: {"channel": "shape", "category": c} for w, c in SHAPES.items()})
    meanings.update({w: {"channel": "size", "category": c} for w, c in SIZES.items()})
    meanings.update({w: {"channel": "spatial", "category": c} for w, c in SPATIAL.items()})
    meanings.update({w: {"channel": None, "category": None} for w in FUNCTION})
    write_corpus(out / "corpus.jsonl", recs)
    atomic_write_json(out / "truth.json", {"style": "arm", "meanings": meanings, "lines": lines})
    return {"corpus": out / "corpus.jsonl", "truth": out / "truth.json"}
