"""What a page shows: a perceived scene, its lexicon, a recording and the observer's models.

A :class:`World` is immutable and shared by every session of ``mirrorsim serve``: each
session starts its own dialogue state and its own particle filter from it, and nothing a
session does changes the world (the dialogue's states and languages are new values).

:func:`load_world` reads the files named on the command line (an image and a lexicon, as
``mirrorsim dialogue`` takes them; a SCENE.json and an OBS.csv, as ``mirrorsim recognize``
takes them); :func:`demo_world` makes all four with the package's own simulators when none
is given: a rendered table top whose words' prototypes are the perceived features of the
objects each word names (as ``tests/language/test_cli_use.py`` builds a hand lexicon), and
a reach simulated with the chapter-3 generative model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "World",
    "load_world",
    "demo_world",
    "scene_json",
    "lexicon_json",
    "DEMO_LAYOUT",
    "DEMO_TABLE",
    "DEMO_ACTION",
]

#: The demo's table top: (kind, colour, centre in pixels) on a 640 x 480 camera image.
DEMO_LAYOUT: tuple[tuple[str, str, tuple[float, float]], ...] = (
    ("circle", "red", (150.0, 140.0)),
    ("square", "blue", (420.0, 130.0)),
    ("square", "red", (170.0, 350.0)),
    ("triangle", "yellow", (470.0, 340.0)),
    ("circle", "green", (320.0, 250.0)),
)
#: The demo's SCENE.json for the partner's reach (chapter 3): two cups before the observer.
DEMO_TABLE: Mapping[str, Any] = {
    "start": [0.0, 0.0],
    "targets": [
        {"id": "cup-A", "position": [-0.2, 0.4], "handle": "none"},
        {"id": "cup-B", "position": [0.2, 0.4], "handle": "none"},
    ],
}
#: The action the demo's partner performs.
DEMO_ACTION = "cup-B/approach-from-right"


class World(NamedTuple):
    """Everything a session starts from (read-only).

    Attributes
    ----------
    image : ndarray, shape (H, W, 3), uint8
    png : bytes
        The image encoded as PNG (served as ``/scene.png``).
    objects : tuple of ObjectFeatures
        What :func:`mirrorsim.language.perception.perceive` sees in the image.
    language : LexiconLanguage
        The lexicon grounded in the scene (the dialogue's first language).
    repertoire : Repertoire
        The observer's internal models (chapter 3).
    t : ndarray, shape (T,)
        The recording's times [s].
    z : ndarray, shape (T, d)
        The recording's observed hand positions [m].
    particles : int
        Particles of each session's filter.
    seed : int
        Each session's filter draws from ``default_rng([seed, session number])``.
    source : str
        Where the world came from (shown on the page).
    """

    image: np.ndarray
    png: bytes
    objects: tuple[Any, ...]
    language: Any
    repertoire: Any
    t: np.ndarray
    z: np.ndarray
    particles: int = 300
    seed: int = 0
    source: str = "demo"

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the image in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - cv2 encodes any uint8 RGB array
        raise ValueError("could not encode the scene as PNG")
    return buf.tobytes()


def _frozen(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


def demo_world(seed: int = 0, *, particles: int = 300) -> World:
    """A demo world made with the package's simulators (see the module docstring).

    Parameters
    ----------
    seed : int
        Seeds the rendering's lighting and noise and the partner's simulated reach.
    particles : int
    """
    from mirrorsim.language.perception import perceive
    from mirrorsim.language.scene import COLOURS, Scene, SceneObject, render_scene
    from mirrorsim.language.understanding import LexiconLanguage, hand_lexicon
    from mirrorsim.understand.repertoire import build_repertoire, simulate

    rng = np.random.default_rng(seed)
    objs = tuple(
        SceneObject(k, c, "large", np.array(xy), 42.0, 0.0, COLOURS[c]) for k, c, xy in DEMO_LAYOUT
    )
    image = render_scene(Scene(640, 480, objs), rng, variation=0.3)
    seen = perceive(image)
    if len(seen) != len(DEMO_LAYOUT):  # pragma: no cover - the layout is well apart
        raise RuntimeError(f"the demo scene shows {len(seen)} objects, not {len(DEMO_LAYOUT)}")
    nearest = [
        int(np.argmin([np.hypot(*(o.centroid - np.array(xy))) for o in seen]))
        for _, _, xy in DEMO_LAYOUT
    ]
    meanings: dict[str, tuple[str, Any, Any]] = {}
    for word, channel, pos in (
        *((c, "colour", 1) for c in sorted({c for _, c, _ in DEMO_LAYOUT})),
        *((k, "shape", 0) for k in sorted({k for k, _, _ in DEMO_LAYOUT})),
    ):
        feats = [
            seen[nearest[i]][channel] for i, spec in enumerate(DEMO_LAYOUT) if spec[pos] == word
        ]
        cov = (0.003 if channel == "colour" else 0.004) * np.eye(len(feats[0]))
        meanings[word] = (channel, np.mean(feats, axis=0), cov)
    lexicon = hand_lexicon(meanings)
    rep = build_repertoire(DEMO_TABLE)
    t, _, z = simulate(rep, rep.index(DEMO_ACTION), 60, rng=rng)
    return World(
        image=image,
        png=_png(image),
        objects=tuple(seen),
        language=LexiconLanguage(lexicon, tuple(seen)),
        repertoire=rep,
        t=_frozen(t),
        z=_frozen(z),
        particles=particles,
        seed=seed,
        source=f"demo (seed {seed}; the partner does {DEMO_ACTION})",
    )


def load_world(
    *,
    lexicon: Path | None = None,
    image: Path | None = None,
    scene: Path | None = None,
    observations: Path | None = None,
    particles: int = 300,
    seed: int = 0,
) -> World:
    """A world from files; whatever is not given comes from :func:`demo_world`.

    ``lexicon`` and ``image`` go together, and so do ``scene`` and ``observations``.

    Raises
    ------
    InputError
        A missing or unreadable file (its name and field), a half-given pair, a scene with no
        objects, a recording whose dimension is not the scene's.
    """
    from mirrorsim.io import InputError

    if (lexicon is None) != (image is None):
        raise InputError("give --lexicon and --image together", field="--lexicon")
    if (scene is None) != (observations is None):
        raise InputError("give --scene and --observations together", field="--scene")
    if particles < 1:
        raise InputError(f"expected an integer >= 1, found {particles}", field="--particles")
    world = demo_world(seed, particles=particles)
    if lexicon is not None and image is not None:
        from mirrorsim.language.cli_use import _load_lexicon, _read_image
        from mirrorsim.language.perception import perceive
        from mirrorsim.language.understanding import LexiconLanguage

        lex = _load_lexicon(lexicon)
        img = _read_image(image)
        seen = tuple(perceive(img))
        if not seen:
            raise InputError("the image shows no objects on the table", path=image, field="--image")
        world = world._replace(
            image=img,
            png=_png(img),
            objects=seen,
            language=LexiconLanguage(lex, seen),
            source=f"{image} with {lexicon}",
        )
    if scene is not None and observations is not None:
        from mirrorsim.understand.io import read_observations, read_scene
        from mirrorsim.understand.repertoire import build_repertoire

        sc = read_scene(scene)
        obs = read_observations(observations)
        if obs.z.shape[1] != sc.dim:
            raise InputError(
                f"the recording has {obs.z.shape[1]} coordinates but the scene has {sc.dim}",
                path=observations,
                line=1,
            )
        world = world._replace(repertoire=build_repertoire(sc), t=_frozen(obs.t), z=_frozen(obs.z))
    return world


def _hex(rgb: Sequence[float]) -> str:
    from mirrorsim.language.perception import TABLE_WHITE

    c = np.clip(np.asarray(rgb, dtype=float) / TABLE_WHITE, 0.0, 1.0)
    return "#" + "".join(f"{int(round(255 * v)):02x}" for v in c)


def _outline(sup: Any, n: int = 48) -> list[list[float]]:
    from mirrorsim.language.perception import superellipse_points

    return np.round(superellipse_points(sup, n), 1).tolist()


def scene_json(world: World, language: Any | None = None) -> dict[str, Any]:
    """The scene as the page draws it: each object's outline, box, centre and name.

    ``language`` (a session's current one) names the objects; the world's by default.
    """
    lang = world.language if language is None else language
    w, h = world.size
    objects = []
    for i, o in enumerate(world.objects):
        entry: dict[str, Any] = {
            "index": i,
            "centroid": np.round(o.centroid, 1).tolist(),
            "bbox": np.round(o.bbox, 1).tolist(),
            "name": lang.name(i),
            "colour": _hex(o["colour"]),
        }
        if o.superellipse is not None:
            entry["outline"] = _outline(o.superellipse)
        objects.append(entry)
    return {"width": w, "height": h, "image": "/scene.png", "objects": objects}


def lexicon_json(lexicon: Any) -> list[dict[str, Any]]:
    """Each grounded word, its channel and its prototype as the page draws it.

    A colour word gets ``swatch`` (``#rrggbb``, the prototype scaled so that the table's white
    is white); a shape word gets ``outline``, the superellipse of its prototype (aspect,
    squareness, taper, bend) on a unit radius; a size word gets ``area`` (the share of the
    image); any other channel its ``mean``. Spatial words list their channel only.
    """
    from mirrorsim.language.features import Superellipse

    out = []
    for word in sorted(lexicon.items):
        item = lexicon.items[word]
        mean = np.asarray(item.mean, dtype=float)
        entry: dict[str, Any] = {"word": word, "channel": item.channel}
        if item.channel == "colour" and mean.shape == (3,):
            entry["swatch"] = _hex(mean)
        elif item.channel == "shape" and mean.shape == (4,):
            aspect, eps, taper, bend = (float(v) for v in mean)
            sup = Superellipse(
                np.zeros(2),
                0.0,
                1.0,
                max(min(aspect, 1.0), 0.05),
                min(max(eps, 0.05), 2.0),
                min(max(taper, -1.0), 1.0),
                bend,
            )
            entry["outline"] = _outline(sup, 40)
        elif item.channel == "size" and mean.shape == (1,):
            entry["area"] = round(float(mean[0]), 5)
        else:
            entry["mean"] = np.round(mean, 4).tolist()
        out.append(entry)
    for word in sorted(getattr(lexicon, "spatial", {}) or {}):
        out.append({"word": word, "channel": "spatial"})
    return out
