"""The GRE3D3 referring-expression corpus (Viethen and Dale, 2008) as a grounded corpus.

``../shared/data/gre3d3`` holds 630 descriptions, by 63 people, of a target object in one
of 20 scenes of three objects (cubes and balls; blue, green, red, yellow; large or small),
many with a spatial relation to a landmark. This module

- parses ``descriptions.xml`` (trial id, participant, scene, schema, original and cleaned
  strings, attribute patterns) and ``scenes.csv`` (objects and their relations);
- lays each scene out as a picture and renders it: cubes become squares, balls circles,
  with the scene's colours and sizes. The original scenes are 3-D renderings seen from the
  front, so the layout is a schematic front view: ``left-hand`` / ``right-hand`` and
  ``left-of`` / ``right-of`` set the columns, ``on-top-of`` stacks an object directly above
  its support, ``in-front-of`` puts it below the other in the picture (nearer the camera,
  lower on the table) and ``behind`` above. Objects keep a small gap so that each is seen
  as one region;
- gives each perceived object a ``size`` relative to its *comparison class*, the other
  objects of its type in the scene (:func:`comparison_sizes`): every GRE3D3 target is a
  small object, so the area alone would be the same for every target and no size word
  could be told from "the";
- turns the descriptions into :class:`~mirrorsim.language.features.Sample` s whose objects
  are perceived from the rendered pictures, with the salience concentrated on the target
  (the target was marked for the people), the landmark (the object the target stands
  on or in front of) where the description uses a relation, and the participant as
  ``speaker`` for cross-validation by participant.

Source: ThiagoCF05/EACH-GRE (folder GRE3D3); cite Viethen, J. and Dale, R. (2008), "The use of
spatial relations in referring expression generation", INLG 2008.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from mirrorsim.io import InputError
from mirrorsim.language.features import Corpus, ObjectFeatures, Sample, tokenize
from mirrorsim.language.scene import COLOURS, Scene, SceneObject

__all__ = [
    "TARGETS",
    "RELATIONS",
    "Gre3d3Object",
    "Gre3d3Scene",
    "Gre3d3Trial",
    "Gre3d3",
    "Gre3d3Corpus",
    "load_gre3d3",
    "layout_scene",
    "render_scenes",
    "gre3d3_corpus",
    "comparison_sizes",
    "participant_folds",
]

#: Scene number -> target object id (from the data README).
TARGETS: Mapping[int, str] = MappingProxyType(
    {
        1: "b1", 2: "b1", 3: "b1", 4: "c2", 5: "c1", 6: "b1", 7: "b1", 8: "b1", 9: "c1", 10: "c2",
        11: "b1", 12: "b1", 13: "b1", 14: "c2", 15: "c1", 16: "b1", 17: "b1", 18: "b1", 19: "c1", 20: "c1",
    }
)  # fmt: skip

#: The relation columns of scenes.csv.
RELATIONS: tuple[str, ...] = (
    "in-front-of",
    "on-top-of",
    "next-to",
    "right-of",
    "left-of",
    "under",
    "behind",
)

_HEADER = ("map", "id", "type", "col", "size", "loc", *RELATIONS)


class Gre3d3Object(NamedTuple):
    """One object of a scene: ``id`` (c1, b1, ...), ``type`` (cube, ball), ``colour``,
    ``size`` (large, small), ``loc`` (left-hand, right-hand), ``relations`` (column ->
    ids of the objects it stands in that relation to)."""

    id: str
    type: str
    colour: str
    size: str
    loc: str
    relations: Mapping[str, tuple[str, ...]]


class Gre3d3Scene(NamedTuple):
    """A scene: its number, objects, target id and landmark id (what the target stands on
    top of or in front of; None if it stands in neither relation)."""

    number: int
    objects: tuple[Gre3d3Object, ...]
    target: str
    landmark: str | None

    def index(self, obj_id: str) -> int:  # type: ignore[override]  # an object's place, by id
        return [o.id for o in self.objects].index(obj_id)


class Gre3d3Trial(NamedTuple):
    """One description: ``id`` (p{participant}s{scene}), participant, scene, schema,
    ``original`` (as typed) and ``cleaned`` strings, and the attribute patterns."""

    id: str
    participant: int
    scene: int
    schema: str
    original: str
    cleaned: str
    pattern: tuple[str, ...]
    reordered_pattern: tuple[str, ...]

    @property
    def uses_relation(self) -> bool:
        return "rel" in self.pattern


class Gre3d3(NamedTuple):
    """The parsed corpus: scenes by number and the trials in file order."""

    scenes: Mapping[int, Gre3d3Scene]
    trials: tuple[Gre3d3Trial, ...]

    @property
    def participants(self) -> tuple[int, ...]:
        return tuple(sorted({t.participant for t in self.trials}))


def _read_scenes(path: Path) -> dict[int, Gre3d3Scene]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("GRE3D3 scenes file not found", path=path) from None
    lines = text.splitlines()
    header = tuple(h.strip() for h in lines[0].split(";")) if lines else ()
    if header != _HEADER:
        raise InputError(
            f"expected the header {';'.join(_HEADER)}, found {';'.join(header)}", path=path, line=1
        )
    by_scene: dict[int, list[Gre3d3Object]] = {}
    for lineno, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        cells = [c.strip() for c in raw.split(";")]
        if len(cells) != len(_HEADER):
            raise InputError(
                f"expected {len(_HEADER)} ';'-separated fields, found {len(cells)}",
                path=path,
                line=lineno,
            )
        try:
            number = int(cells[0])
        except ValueError:
            raise InputError(
                f"expected a scene number, found {cells[0]!r}", path=path, line=lineno, field="map"
            ) from None
        rel = {
            name: tuple(v for v in cells[6 + k].split(",") if v) for k, name in enumerate(RELATIONS)
        }
        obj = Gre3d3Object(cells[1], cells[2], cells[3], cells[4], cells[5], MappingProxyType(rel))
        if obj.type not in ("cube", "ball"):
            raise InputError(
                f"expected type cube or ball, found {obj.type!r}",
                path=path,
                line=lineno,
                field="type",
            )
        by_scene.setdefault(number, []).append(obj)
    scenes = {}
    for number, objs in sorted(by_scene.items()):
        target = TARGETS.get(number)
        if target is None or target not in [o.id for o in objs]:
            raise InputError(
                f"scene {number}: its target {target!r} is not among its objects", path=path
            )
        t = next(o for o in objs if o.id == target)
        support = t.relations["on-top-of"] or t.relations["in-front-of"]
        scenes[number] = Gre3d3Scene(number, tuple(objs), target, support[0] if support else None)
    return scenes


def _read_trials(path: Path) -> tuple[Gre3d3Trial, ...]:
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputError("GRE3D3 descriptions file not found", path=path) from None
    except ET.ParseError as exc:
        raise InputError(f"invalid XML: {exc}", path=path, line=exc.position[0]) from None
    out = []
    for k, trial in enumerate(root.iter("TRIAL")):
        tid = trial.get("id", "")
        try:
            p, s = int(trial.get("p", "")), int(trial.get("s", ""))
        except ValueError:
            raise InputError(
                f"trial {k + 1} ({tid!r}): expected numeric p and s attributes", path=path
            ) from None

        def text(tag: str, _t: ET.Element = trial) -> str:
            el = _t.find(f".//{tag}")
            return " ".join((el.text or "").split()) if el is not None else ""

        out.append(
            Gre3d3Trial(
                tid,
                p,
                s,
                trial.get("schema", ""),
                text("ORIGINAL"),
                text("CLEANED"),
                tuple(text("ORIG_PATTERN").split()),
                tuple(text("REORDERED_PATTERN").split()),
            )
        )
    return tuple(out)


def load_gre3d3(root: str | Path) -> Gre3d3:
    """Parse ``root/descriptions.xml`` and ``root/scenes.csv``.

    Raises
    ------
    InputError
        Missing files, a wrong header, a trial naming a scene that does not exist.
    """
    root = Path(root)
    scenes = _read_scenes(root / "scenes.csv")
    trials = _read_trials(root / "descriptions.xml")
    for t in trials:
        if t.scene not in scenes:
            raise InputError(
                f"trial {t.id}: scene {t.scene} is not in scenes.csv",
                path=root / "descriptions.xml",
            )
    return Gre3d3(MappingProxyType(scenes), trials)


# --------------------------------------------------------------------------------- layout

#: Picture geometry: half sizes (pixels) of large and small objects, ground line, columns.
HALF = MappingProxyType({"large": 58.0, "small": 30.0})
GROUND_Y = 400.0
GAP = 10.0


def layout_scene(scene: Gre3d3Scene, width: int = 640, height: int = 480) -> Scene:
    """A schematic front view of a GRE3D3 scene (see the module docstring).

    Returns
    -------
    Scene
        Objects in the order of ``scene.objects``; cubes as squares (``kind="square"``),
        balls as circles, each with its colour and size names.
    """
    objs = {o.id: o for o in scene.objects}
    # columns: an object stacked on / standing in front of / behind another shares its column
    base: dict[str, str] = {}
    for o in scene.objects:
        for rel in ("on-top-of", "in-front-of"):
            if o.relations[rel]:
                base[o.id] = o.relations[rel][0]
    columns: dict[str, list[str]] = {}
    for o in scene.objects:
        root = o.id
        while root in base:
            root = base[root]
        columns.setdefault(root, []).append(o.id)

    # order columns left to right: loc first, then left-of / right-of between column roots
    def key(root: str) -> tuple[int, int]:
        o = objs[root]
        lefts = sum(
            root in objs[m].relations["right-of"] for r in columns for m in columns[r] if r != root
        )
        return (0 if o.loc == "left-hand" else 1, -lefts)

    order = sorted(columns, key=key)
    xs = (
        np.linspace(width * 0.3, width * 0.7, len(order))
        if len(order) > 1
        else np.array([width / 2])
    )
    placed: dict[str, tuple[float, float, float]] = {}  # id -> (cx, cy, half)
    for cx, root in zip(xs, order, strict=True):
        r = objs[root]
        hr = HALF[r.size]
        placed[root] = (cx, GROUND_Y - hr, hr)
        for mid in columns[root]:
            if mid == root:
                continue
            m = objs[mid]
            hm = HALF[m.size]
            bx, by, bh = placed[root]
            if root in m.relations["on-top-of"]:
                placed[mid] = (bx, by - bh - GAP - hm, hm)
            else:  # in front of the root: lower in the picture, the root moves up (behind)
                placed[mid] = (bx, GROUND_Y + 40.0 - hm, hm)
                placed[root] = (bx, GROUND_Y + 40.0 - 2 * hm - GAP - bh, bh)
    out = []
    for o in scene.objects:
        cx, cy, hh = placed[o.id]
        kind = "square" if o.type == "cube" else "circle"
        radius = hh / 0.85 if kind == "square" else hh  # SceneObject: square half side = 0.85 r
        out.append(
            SceneObject(
                kind,
                o.colour,
                o.size,
                np.array([cx, cy]),
                radius,
                0.0,
                COLOURS.get(o.colour, (0.5, 0.5, 0.5)),
            )
        )
    return Scene(width, height, tuple(out))


def render_scenes(
    data: Gre3d3, rng: np.random.Generator, out: str | Path | None = None, variation: float = 0.5
) -> dict[int, tuple[Scene, np.ndarray, str | None]]:
    """Lay out and render every scene; with ``out``, also write ``out/img/scene_NN.png``.

    Returns
    -------
    dict scene number -> (Scene, RGB image, relative image path or None)
    """
    from mirrorsim.language.scene import render_scene
    from mirrorsim.sim.shapes_render import write_png

    res = {}
    for number, sc in data.scenes.items():
        layout = layout_scene(sc)
        img = render_scene(layout, rng, variation=variation)
        rel = None
        if out is not None:
            rel = f"img/scene_{number:02d}.png"
            write_png(Path(out) / rel, img)
        res[number] = (layout, img, rel)
    return res


class Gre3d3Corpus(NamedTuple):
    """The corpus (one sample per usable description, in file order) and, aligned with
    ``corpus.samples``, the trials they came from (participant, patterns, ...)."""

    corpus: Corpus
    trials: tuple[Gre3d3Trial, ...]
    data: Gre3d3


_SPACES = re.compile(r"\s+")


def gre3d3_corpus(
    root: str | Path,
    rng: np.random.Generator,
    *,
    text: str = "original",
    target_salience: float = 0.9,
    size: str = "comparison",
    out: str | Path | None = None,
) -> Gre3d3Corpus:
    """GRE3D3 as a grounded corpus, objects perceived from the rendered scenes.

    Parameters
    ----------
    root : the ``gre3d3`` folder
    rng : numpy.random.Generator
        For the rendering (lighting, noise).
    text : {"original", "cleaned"}
        Which string to use: as typed (typos and all) or the corpus's cleaned version.
    target_salience : float
        Salience of the target; the other two share the rest.
    size : {"comparison", "area"}
        The ``size`` channel: the object's size relative to its comparison class
        (:func:`comparison_sizes`, the default) or the perceived area as such.
    out : folder, optional
        Also write the images and ``corpus.jsonl`` (image lines with ``salience`` and
        ``speaker``) there, readable by :func:`~mirrorsim.language.corpus.read_corpus`
        (which perceives the pictures anew: its ``size`` is the area).

    Returns
    -------
    Gre3d3Corpus
        Descriptions whose scene shows fewer objects than expected, or that are empty, are
        skipped with their trial number as ``line``.
    """
    from mirrorsim.language.attention import concentrated_salience
    from mirrorsim.language.corpus import nearest_object, write_corpus
    from mirrorsim.language.perception import perceive

    if text not in ("original", "cleaned"):
        raise ValueError(f"text: expected 'original' or 'cleaned', found {text!r}")
    if size not in ("comparison", "area"):
        raise ValueError(f"size: expected 'comparison' or 'area', found {size!r}")
    data = load_gre3d3(root)
    rendered = render_scenes(data, rng, out)
    perceived: dict[int, tuple[ObjectFeatures, ...]] = {}
    index_map: dict[int, list[int | None]] = {}
    for number, (layout, img, _) in rendered.items():
        objs = perceive(img)
        perceived[number] = objs
        index_map[number] = [nearest_object(objs, o.center, max_dist=30.0) for o in layout.objects]
    if size == "comparison":
        perceived = dict(zip(perceived, comparison_sizes(list(perceived.values())), strict=True))
    source = str(Path(root) / "descriptions.xml")
    samples, trials, skipped, records = [], [], [], []
    for k, tr in enumerate(data.trials, start=1):
        utt = _SPACES.sub(" ", tr.original if text == "original" else tr.cleaned).strip()
        if not tokenize(utt):
            skipped.append((k, f"missing utterance: trial {tr.id} is empty"))
            continue
        sc = data.scenes[tr.scene]
        objs = perceived[tr.scene]
        imap = index_map[tr.scene]
        tgt = imap[sc.index(sc.target)]
        if len(objs) != len(sc.objects) or tgt is None or None in imap:
            skipped.append(
                (
                    k,
                    f"no objects found: scene {tr.scene} shows {len(objs)} of {len(sc.objects)} objects",
                )
            )
            continue
        lm = imap[sc.index(sc.landmark)] if (sc.landmark is not None and tr.uses_relation) else None
        sal = concentrated_salience(len(objs), tgt, target_salience)
        s = Sample(
            utt,
            tokenize(utt),
            objs,
            salience=sal,
            source=source,
            line=k,
            target=tgt,
            landmark=lm,
            speaker=str(tr.participant),
            image=rendered[tr.scene][2],
        )
        samples.append(s)
        trials.append(tr)
        if out is not None:
            records.append(
                {
                    "image": rendered[tr.scene][2],
                    "utterance": utt,
                    "salience": sal.tolist(),
                    "speaker": s.speaker,
                    "trial": tr.id,
                }
            )
    if out is not None:
        write_corpus(Path(out) / "corpus.jsonl", records)
    return Gre3d3Corpus(Corpus(tuple(samples), tuple(skipped), source), tuple(trials), data)


def comparison_sizes(
    scenes: list[tuple[ObjectFeatures, ...]],
) -> list[tuple[ObjectFeatures, ...]]:
    """The scenes' objects with a ``size`` channel relative to each object's comparison class.

    A size word is said of an object against the objects of its kind: "the small ball" is
    small for a ball in this scene. The comparison class of an object is the other objects
    of its scene with the same shape (their ``shape`` features nearer than the channel's
    spread over all the scenes' objects, as
    :func:`~mirrorsim.language.content_selection.feature_scales` measures it), and its size
    is the log ratio of its area to that of the member of the class whose area differs most
    from its own (negative: smaller than it; the same for a small ball and a small cube,
    about -1.3 in GRE3D3's pictures); 0 (neither small nor large for its kind) when no
    other object has its shape. Every GRE3D3 target is a small object, so the area alone
    is the same in every description and cannot tell a size word from "the"; against the
    comparison class, the targets that people call small (a large object of the same type
    is in the scene: 90 % say the size there, 10 % elsewhere) are the ones that are small.
    """
    from mirrorsim.language.content_selection import feature_scales

    scale = feature_scales(scenes)["shape"]
    out = []
    for objs in scenes:
        shape = np.array([o["shape"] for o in objs])
        area = np.array([float(o["size"][0]) for o in objs])
        new = []
        for i, o in enumerate(objs):
            near = np.linalg.norm(shape - shape[i], axis=1) < scale
            near[i] = False
            ratios = np.log(area[i] / area[near])
            rel = float(ratios[np.argmax(np.abs(ratios))]) if near.any() else 0.0
            new.append(
                ObjectFeatures(
                    o.centroid,
                    o.bbox,
                    {**o.channels, "size": np.array([rel])},
                    superellipse=o.superellipse,
                )
            )
        out.append(tuple(new))
    return out


def participant_folds(
    samples: tuple[Sample, ...], n_folds: int, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cross-validation folds that split by speaker (no participant on both sides).

    Returns
    -------
    list of (train indices, test indices) into ``samples``.
    """
    speakers = np.array([s.speaker if s.speaker is not None else "" for s in samples])
    uniq = np.unique(speakers)
    if n_folds < 2 or n_folds > len(uniq):
        raise ValueError(
            f"n_folds: expected 2..{len(uniq)} (the number of speakers), found {n_folds}"
        )
    perm = rng.permutation(uniq)
    groups = np.array_split(perm, n_folds)
    folds = []
    for g in groups:
        test = np.flatnonzero(np.isin(speakers, g))
        train = np.flatnonzero(~np.isin(speakers, g))
        folds.append((train, test))
    return folds
