"""A teacher at the MuJoCo table: the words of the robot's commands, learned on its own view.

Like :mod:`mirrorsim.language.teacher` (thesis 4.5.1: point at an object, then describe it),
but on rendered table-world scenes and with the 3-D nouns of the commands: the teacher
points at an object (:func:`mirrorsim.language.attention.simulate_pointing`, Gaussian
angular noise) and says a noun phrase of its size, colour and shape words ("the small red
box", "a cylinder", "this is a big blue one"). The robot sees the scene through the overhead
camera (:func:`mirrorsim.robot.commands.look`: the perceived features, not the truth), and
:func:`mirrorsim.language.lexicon.learn_lexicon` learns, without the ground truth, which
words are colours, sizes and shapes and what each looks like from above. Only simple
utterances (no spatial relations).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from mirrorsim.sim.table_world import TableWorld, WorldSpec, random_objects

__all__ = ["SHAPE_NOUNS", "SIZE_WORDS", "table_corpus", "learn_table_words"]

#: body shape -> the nouns the teacher uses for it
SHAPE_NOUNS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "box": ("box", "cube"),
        "block": ("block",),
        "cylinder": ("cylinder",),
        "sphere": ("sphere", "ball"),
        "cup": ("cup", "mug"),
    }
)
#: size -> words
SIZE_WORDS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"small": ("small", "little"), "large": ("large", "big")}
)
_FRAMES = ("{np}", "this is {np}", "that is {np}", "look at {np}", "here is {np}")


def _phrase(rng: np.random.Generator, o) -> str:
    while True:
        use = rng.random(3) < (0.5, 0.8, 0.8)  # size, colour, shape
        if use.any():
            break
    words = []
    if use[0]:
        syn = SIZE_WORDS[o.size]  # the first word most of the time, as for the nouns
        words.append(syn[0] if rng.random() < 0.75 else str(rng.choice(syn[1:])))
    if use[1]:
        words.append(o.colour)
    nouns = SHAPE_NOUNS[o.shape]
    if use[2]:
        words.append(
            nouns[0] if len(nouns) == 1 or rng.random() < 0.75 else str(rng.choice(nouns[1:]))
        )
    else:
        words.append(str(rng.choice(["one", "object"])))
    frame = str(rng.choice(_FRAMES))
    det = "a" if frame.split()[0] in ("this", "that", "here") else str(rng.choice(["the", "a"]))
    return frame.format(np=" ".join([det, *words]))


def table_corpus(
    rng: np.random.Generator,
    n_scenes: int,
    per_scene: int = 3,
    spec: WorldSpec | None = None,
    *,
    width: int = 480,
    height: int = 480,
) -> list[dict]:
    """Corpus records (``objects`` lines of perceived features) from rendered table scenes.

    Each scene has 3 to 6 objects; ``per_scene`` objects of it are pointed at and described.
    Objects perception missed are not described (the teacher talks about what is there to
    see); a record whose perceived scene lacks the target is still written (the learner
    copes with pointing at the wrong thing).
    """
    from mirrorsim.language.attention import simulate_pointing
    from mirrorsim.robot.commands import look

    recs = []
    for _ in range(int(n_scenes)):
        objs = random_objects(rng, int(rng.integers(3, 7)), spec)
        world = TableWorld(objs, spec)
        try:
            seen = look(world, width=width, height=height)
        finally:
            world.close()
        if not seen.objects:
            continue
        px = world.table_to_pixel(np.array([[*o.xy, o.height] for o in objs]), width, height)
        for t in rng.permutation(len(objs))[:per_scene]:
            others = np.delete(px, t, axis=0)
            pt = simulate_pointing(rng, px[t], (width, height), 4.0, others=others)
            recs.append(
                {
                    "utterance": _phrase(rng, objs[t]),
                    "pointing": {"origin": pt.origin.tolist(), "direction": pt.direction.tolist()},
                    "objects": [o.to_json() for o in seen.objects],
                    "image_size": [width, height],
                }
            )
    return recs


def learn_table_words(rng: np.random.Generator, n_scenes: int = 60, per_scene: int = 3):
    """Learn a lexicon from :func:`table_corpus` (returns ``(lexicon, n_utterances)``)."""
    from mirrorsim.language.corpus import read_corpus, write_corpus
    from mirrorsim.language.lexicon import learn_lexicon

    recs = table_corpus(rng, n_scenes, per_scene)
    with tempfile.TemporaryDirectory(prefix="mirrorsim-robot-") as d:
        path = f"{d}/corpus.jsonl"
        write_corpus(path, recs)
        corpus = read_corpus(path)
    return learn_lexicon(corpus), len(recs)
