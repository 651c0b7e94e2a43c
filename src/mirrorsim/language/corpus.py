"""The JSON Lines corpus format: reading (line by line, skipping what cannot be used) and writing.

One sample per line, a JSON object::

    {"image": "img/0001.png", "utterance": "the red circle left of the blue square",
     "pointing": {"origin": [x, y], "direction": [dx, dy]}}

- ``image``: a PNG/JPEG path relative to the corpus file; the objects are perceived from it
  (:func:`mirrorsim.language.perception.perceive`), once per distinct image, optionally in
  several processes, and remembered in ``<corpus>.perceived.json`` (valid while the image's
  size and modification time and the perception settings are unchanged).
- ``objects`` (instead of ``image``, or beside it, then it wins): already measured objects,
  each ``{"centroid": [x, y], "bbox": [x0, y0, x1, y1], "colour": [r, g, b],
  "shape": [aspect, squareness, taper, bend], "size": [area fraction]}`` (``bbox`` optional);
  ``image_size: [w, h]`` optional, to check the pointing against.
- ``pointing`` (optional): hand position and direction on the table plane, image pixels,
  x right, y down; the direction is normalised when read. Gives the salience by joint
  attention (:mod:`mirrorsim.language.attention`).
- ``salience`` (optional, instead of pointing): one non-negative number per object.
- ``speaker`` (optional): who said it. ``target`` / ``landmark`` (optional, object indices,
  only beside ``objects``): ground truth for evaluation.

Lines that cannot be used are skipped with their 1-based line number and a reason whose
kind comes before the first colon: ``bad JSON``, ``bad record``, ``missing utterance``,
``no scene``, ``missing image``, ``unreadable image``, ``no objects found``, ``bad objects``,
``bad pointing``, ``pointing outside the image``, ``bad salience``, ``points at no object``
and, only with ``discard_spread=True`` (the thesis's discard), ``salience too spread``. Blank
lines are ignored. By default a gesture whose salience spreads over several objects is kept:
the sample is a multiple-instance bag over the scene's objects weighted by that salience
(the learner's EM decides which object is meant), and its line is listed in
:attr:`~mirrorsim.language.features.Corpus.spread`.

Ground truth kept apart (the teacher's sidecar, ``truth.json``) can be merged by line with
``truth=``: its ``lines`` map ``"<line>"`` to ``{"target_xy": [x, y], "landmark_xy": ...}``,
matched to the nearest perceived object.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mirrorsim.io import InputError, atomic_write_json, atomic_write_text, read_json, to_jsonable
from mirrorsim.language.attention import AttentionParams, attend, estimate_pointing_sigma
from mirrorsim.language.features import Corpus, ObjectFeatures, Pointing, Sample, tokenize

if TYPE_CHECKING:
    from mirrorsim.language.perception import PerceptionParams

__all__ = [
    "read_corpus",
    "write_corpus",
    "sample_record",
    "require_samples",
    "nearest_object",
    "drop_pointing_hand",
    "perceive_images",
    "cache_path",
]


class _Skip(Exception):
    pass


def nearest_object(
    objects: tuple[ObjectFeatures, ...], xy: Any, max_dist: float = 25.0
) -> int | None:
    """Index of the object whose centroid is nearest ``xy`` (None if farther than ``max_dist`` px)."""
    if xy is None or not objects:
        return None
    c = np.array([o.centroid for o in objects])
    d = np.hypot(*(c - np.asarray(xy, float)).T)
    i = int(np.argmin(d))
    return i if d[i] <= max_dist else None


def drop_pointing_hand(
    objects: tuple[ObjectFeatures, ...], pointing: Pointing, margin: float = 6.0
) -> tuple[ObjectFeatures, ...]:
    """The perceived objects without the pointing hand (or arm) itself.

    A hand inside the picture is segmented like any object. The gesture's origin is the
    hand's position, so a region whose bounding box (grown by ``margin`` px) holds the
    origin and whose centroid lies behind it along the pointing direction is the hand and
    the arm it comes from, never what is pointed at; it is left out. An object the hand
    only reaches over has its centroid ahead of the finger and is kept.

    Parameters
    ----------
    objects : tuple of ObjectFeatures
    pointing : Pointing
    margin : float

    Returns
    -------
    tuple of ObjectFeatures
    """
    o, d = np.asarray(pointing.origin, float), np.asarray(pointing.direction, float)
    keep = []
    for ob in objects:
        x0, y0, x1, y1 = np.asarray(ob.bbox, float)
        holds = x0 - margin <= o[0] <= x1 + margin and y0 - margin <= o[1] <= y1 + margin
        behind = float((np.asarray(ob.centroid, float) - o) @ d) < 0.0
        if not (holds and behind):
            keep.append(ob)
    return objects if len(keep) == len(objects) else tuple(keep)  # shared when unchanged


def _parse_pointing(rec: Mapping[str, Any]) -> Pointing | None:
    p = rec.get("pointing")
    if p is None:
        return None
    if not isinstance(p, Mapping) or "origin" not in p or "direction" not in p:
        raise _Skip("bad pointing: expected {'origin': [x, y], 'direction': [dx, dy]}")
    try:
        return Pointing.make(p["origin"], p["direction"])
    except (ValueError, TypeError) as exc:
        raise _Skip(f"bad pointing: {exc}") from None


def _parse_objects(items: Any) -> tuple[ObjectFeatures, ...]:
    if not isinstance(items, list) or not items:
        raise _Skip("bad objects: expected a non-empty list of objects")
    out = []
    for k, item in enumerate(items):
        if not isinstance(item, Mapping):
            raise _Skip(
                f"bad objects: object {k}: expected a JSON object, found {type(item).__name__}"
            )
        try:
            out.append(ObjectFeatures.from_json(item))
        except KeyError as exc:
            raise _Skip(f"bad objects: object {k}: missing field {exc.args[0]!r}") from None
        except (ValueError, TypeError) as exc:
            raise _Skip(f"bad objects: object {k}: {exc}") from None
    return tuple(out)


def _index(rec: Mapping[str, Any], key: str, n: int) -> int | None:
    v = rec.get(key)
    if v is None:
        return None
    if not isinstance(v, int) or not 0 <= v < n:
        raise _Skip(f"bad record: '{key}' must be an object index in [0, {n}), found {v!r}")
    return v


CACHE_VERSION = 3  # 2: perceived colours soft-clipped (perception.soft_clip); 3: patterned tables


def cache_path(corpus: str | Path) -> Path:
    """Where the perception cache of a corpus lives: ``<corpus>.perceived.json`` beside it."""
    corpus = Path(corpus)
    return corpus.with_name(corpus.name + ".perceived.json")


def _perceive_file(
    args: tuple[str, Any],
) -> tuple[str, list[dict[str, Any]] | None, tuple[int, int] | None]:
    """Worker: perceive one image file (None, None if missing; [], None if undecodable)."""
    from mirrorsim.language.perception import perceive
    from mirrorsim.sim.shapes_render import read_png

    path, params = args
    if not Path(path).is_file():
        return path, None, None
    img = read_png(path)
    if img is None:
        return path, [], None
    try:
        objects = perceive(img, params)
    except ValueError:  # an image perception refuses (under 8 x 8 pixels): unreadable
        return path, [], None
    return (
        path,
        [o.to_json() for o in objects],
        (int(img.shape[1]), int(img.shape[0])),
    )


def _stamp(p: Path) -> list[int]:
    st = p.stat()
    return [int(st.st_size), int(st.st_mtime_ns)]


def perceive_images(
    corpus: Path,
    images: list[str],
    perception: PerceptionParams | None = None,
    *,
    cache: bool | None = None,
    jobs: int = 1,
    progress: bool = False,
) -> dict[Path, tuple[tuple[ObjectFeatures, ...] | None, tuple[int, int] | None]]:
    """Perceive the distinct images of a corpus once each.

    Parameters
    ----------
    corpus : the corpus file (image paths are relative to its folder)
    images : relative image paths (duplicates allowed)
    perception : PerceptionParams, optional
    cache : bool or None
        None: use ``cache_path(corpus)`` where it is valid, never write it; True: use it and
        write it back with what was perceived; False: ignore it. An entry is valid if the
        image's size and modification time and the perception settings are unchanged.
    jobs : int
        Worker processes for the images not in the cache (1: in this process).
    progress : bool

    Returns
    -------
    dict resolved image path -> (objects or None if missing, (width, height) or None if
    undecodable)
    """
    from mirrorsim.language.perception import PerceptionParams

    params = PerceptionParams() if perception is None else perception
    folder = corpus.parent
    wanted: dict[Path, str] = {}
    for rel in images:
        wanted.setdefault((folder / rel).resolve(), rel)
    cfile = cache_path(corpus)
    stored: dict[str, Any] = {}
    if cache is not False and cfile.is_file():
        try:
            doc = read_json(cfile)
            if doc.get("version") == CACHE_VERSION and doc.get("params") == list(params):
                stored = doc.get("images", {})
        except (InputError, AttributeError):
            stored = {}
    out: dict[Path, tuple[tuple[ObjectFeatures, ...] | None, tuple[int, int] | None]] = {}
    todo = []
    for full, rel in wanted.items():
        entry = stored.get(rel)
        if entry is not None and full.is_file() and entry.get("stamp") == _stamp(full):
            out[full] = (
                tuple(ObjectFeatures.from_json(o) for o in entry["objects"]),
                tuple(entry["image_size"]),
            )
        else:
            todo.append(full)
    results = []
    if todo:
        args = [(str(f), params) for f in todo]
        if jobs > 1 and len(todo) > 8:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=jobs) as pool:
                it = pool.map(_perceive_file, args, chunksize=8)
                if progress:
                    from mirrorsim.progress import track

                    it = track(it, description=f"perceiving {len(todo)} images")
                results = list(it)
        else:
            serial: Iterable[tuple[str, PerceptionParams]] = args
            if progress:
                from mirrorsim.progress import track

                serial = track(args, description=f"perceiving {len(todo)} images")
            results = [_perceive_file(a) for a in serial]
    for fpath, objs, size in results:
        full = Path(fpath)
        out[full] = (
            None if objs is None else tuple(ObjectFeatures.from_json(o) for o in objs),
            size,
        )
        if objs is not None and size is not None:
            stored[wanted[full]] = {
                "stamp": _stamp(full),
                "image_size": list(size),
                "objects": objs,
            }
    if cache is True and results:
        atomic_write_json(
            cfile, {"version": CACHE_VERSION, "params": list(params), "images": stored}, indent=None
        )
    return out


def read_corpus(
    path: str | Path,
    *,
    attention: AttentionParams | None = None,
    discard_spread: bool = False,
    perception: PerceptionParams | None = None,
    truth: str | Path | Mapping[str, Any] | None = None,
    progress: bool = False,
    cache: bool | None = None,
    jobs: int = 1,
    pointing_sigma: float | str | None = None,
) -> Corpus:
    """Read a JSON Lines corpus, skipping (and recording) the lines that cannot be used.

    Parameters
    ----------
    path : path of the ``.jsonl`` file
    attention : AttentionParams, optional
        Joint attention settings for lines with ``pointing``.
    discard_spread : bool
        Skip samples whose salience fails the spread test (the thesis's discard, 4.3); by
        default (False) they are kept with their spread salience, as multiple-instance bags
        over the salient objects, and their lines listed in ``Corpus.spread``. A gesture
        that points at no object is skipped either way.
    perception : PerceptionParams, optional
    truth : path or mapping, optional
        A teacher's sidecar whose ``lines`` give ``target_xy`` / ``landmark_xy`` per line.
    progress : bool
        Show a progress bar.
    cache : bool or None
        The perception cache ``<corpus>.perceived.json``: None (default) uses it where
        valid without writing it, True also writes it, False ignores it
        (see :func:`perceive_images`).
    jobs : int
        Worker processes for perceiving images that are not cached.
    pointing_sigma : float, "auto" or None
        The width (degrees) of the salience of the gestures, replacing ``attention``'s.
        None (default): ``attention``'s (10 degrees by default). ``"auto"``: estimated from
        the corpus's own gestures, how closely they aim at some object
        (:func:`~mirrorsim.language.attention.estimate_pointing_sigma`, between 2 and 10
        degrees); stored in ``Corpus.pointing_sigma_deg``. Measured in
        ``docs/lexicon-learning.md``: sharper salience helped one teacher and hurt two, so
        it is not the default.

    Returns
    -------
    Corpus

    Raises
    ------
    InputError
        Only if the corpus file itself cannot be read (the per-line problems are skipped).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("corpus file not found", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the corpus: {exc}", path=path) from None
    truth_lines: Mapping[str, Any] = {}
    if truth is not None:
        t = read_json(truth) if not isinstance(truth, Mapping) else truth
        truth_lines = t.get("lines", {}) if isinstance(t, Mapping) else {}
    att = AttentionParams() if attention is None else attention
    lines = text.splitlines()
    images = []
    for raw in lines:
        if '"image"' in raw:
            try:
                rec = json.loads(raw)
            except (ValueError, RecursionError):  # bad JSON, a huge number, deep nesting
                continue
            if (
                isinstance(rec, dict)
                and isinstance(rec.get("image"), str)
                and rec["image"]
                and "objects" not in rec
            ):
                images.append(rec["image"])
    seen = perceive_images(path, images, perception, cache=cache, jobs=jobs, progress=progress)
    sigma = None
    if pointing_sigma == "auto":
        # the pointer's precision from the corpus's own gestures (attention.estimate_pointing_sigma)
        gestures = []
        for lineno, raw in enumerate(lines, start=1):
            if not raw.strip() or '"pointing"' not in raw:
                continue
            try:
                sample, _ = _read_line(raw, lineno, path, att, False, {}, seen)
            except _Skip:
                continue
            if sample.pointing is not None:
                gestures.append((sample.pointing, np.array([o.centroid for o in sample.objects])))
        sigma = estimate_pointing_sigma(gestures)
        if sigma is not None:
            att = att._replace(sigma_deg=sigma)
    elif pointing_sigma is not None:
        sigma = float(pointing_sigma)
        att = att._replace(sigma_deg=sigma)
    samples: list[Sample] = []
    skipped: list[tuple[int, str]] = []
    spread: list[int] = []
    for lineno, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            sample, focused = _read_line(raw, lineno, path, att, discard_spread, truth_lines, seen)
        except _Skip as exc:
            skipped.append((lineno, str(exc)))
            continue
        samples.append(sample)
        if not focused:
            spread.append(lineno)
    return Corpus(tuple(samples), tuple(skipped), str(path), tuple(spread), sigma)


def _read_line(
    raw: str,
    lineno: int,
    path: Path,
    att: AttentionParams,
    discard_spread: bool,
    truth_lines: Mapping[str, Any],
    seen: Mapping[Path, tuple[tuple[ObjectFeatures, ...] | None, tuple[int, int] | None]],
) -> tuple[Sample, bool]:
    """One line's sample, and False when it was kept with a spread salience (a bag)."""
    try:
        rec = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise _Skip(f"bad JSON: {exc.msg} (column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:  # a number too long for int(), deep nesting
        raise _Skip(f"bad JSON: {str(exc)[:120] or type(exc).__name__}") from None
    if not isinstance(rec, dict):
        raise _Skip(f"bad record: expected a JSON object, found {type(rec).__name__}")
    utt = rec.get("utterance")
    if not isinstance(utt, str) or not tokenize(utt):
        raise _Skip("missing utterance: expected a non-empty string in 'utterance'")
    pointing = _parse_pointing(rec)
    image_rel = rec.get("image")
    size = None
    if "objects" in rec:
        objects = _parse_objects(rec["objects"])
        s = rec.get("image_size")
        if s is not None:
            if not (
                isinstance(s, list) and len(s) == 2 and all(isinstance(v, (int, float)) for v in s)
            ):
                raise _Skip(f"bad record: 'image_size' must be [width, height], found {s!r}")
            size = (float(s[0]), float(s[1]))
    elif isinstance(image_rel, str) and image_rel:
        img_path = (path.parent / image_rel).resolve()
        found, size = seen.get(img_path, (None, None))
        if found is None:
            raise _Skip(f"missing image: {image_rel}")
        if size is None:
            raise _Skip(f"unreadable image: {image_rel} is not a PNG/JPEG image")
        if not found:
            raise _Skip(f"no objects found: {image_rel}")
        objects = found if pointing is None else drop_pointing_hand(found, pointing)
        if not objects:
            raise _Skip(f"no objects found: {image_rel} shows only the pointing hand")
    else:
        raise _Skip("no scene: expected 'image' (a path) or 'objects' (measured features)")
    if pointing is not None and size is not None:
        x, y = pointing.origin
        if not (0 <= x <= size[0] and 0 <= y <= size[1]):
            raise _Skip(
                f"pointing outside the image: origin ({x:g}, {y:g}) not in [0, {size[0]:g}] x [0, {size[1]:g}]"
            )
    n = len(objects)
    sal = None
    if "salience" in rec and rec["salience"] is not None:
        try:
            sal = np.asarray(rec["salience"], float)
        except (TypeError, ValueError):
            raise _Skip("bad salience: expected a list of numbers") from None
        if sal.shape != (n,) or not np.all(np.isfinite(sal)) or np.any(sal < 0) or sal.sum() <= 0:
            raise _Skip(
                f"bad salience: expected {n} non-negative numbers (one per object), found {rec['salience']!r}"
            )
        sal = sal / sal.sum()
    focused = True
    if sal is None and pointing is not None:
        a = attend(pointing, objects, att)
        if not a.focused and (discard_spread or a.reason.startswith("points at no object")):
            raise _Skip(a.reason)
        sal, focused = a.salience, a.focused
    target = _index(rec, "target", n) if "objects" in rec else None
    landmark = _index(rec, "landmark", n) if "objects" in rec else None
    tl = truth_lines.get(str(lineno))
    if isinstance(tl, Mapping):
        if target is None:
            target = nearest_object(objects, tl.get("target_xy"))
        if landmark is None:
            landmark = nearest_object(objects, tl.get("landmark_xy"))
    speaker = rec.get("speaker")
    sample = Sample(
        utt,
        tokenize(utt),
        objects,
        salience=sal,
        pointing=pointing,
        source=str(path),
        line=lineno,
        target=target,
        landmark=landmark,
        speaker=None if speaker is None else str(speaker),
        image=image_rel if isinstance(image_rel, str) else None,
    )
    return sample, focused


def sample_record(
    sample: Sample, *, image: str | None = None, with_truth: bool = False
) -> dict[str, Any]:
    """The JSON record of a sample (``image`` given: an image line, else an ``objects`` line)."""
    rec: dict[str, Any] = {}
    if image is not None:
        rec["image"] = image
    rec["utterance"] = sample.utterance
    if sample.pointing is not None:
        rec["pointing"] = {
            "origin": sample.pointing.origin.tolist(),
            "direction": sample.pointing.direction.tolist(),
        }
    elif sample.salience is not None:
        rec["salience"] = sample.salience.tolist()
    if image is None:
        rec["objects"] = [o.to_json() for o in sample.objects]
        if with_truth:
            if sample.target is not None:
                rec["target"] = sample.target
            if sample.landmark is not None:
                rec["landmark"] = sample.landmark
    if sample.speaker is not None:
        rec["speaker"] = sample.speaker
    return rec


def write_corpus(path: str | Path, records: Iterable[Mapping[str, Any] | Sample]) -> int:
    """Write records (dicts or Samples) as JSON Lines, atomically; returns the count."""
    out = []
    for r in records:
        rec = sample_record(r) if isinstance(r, Sample) else r
        out.append(json.dumps(to_jsonable(rec), separators=(",", ":")))
    atomic_write_text(path, "\n".join(out) + ("\n" if out else ""))
    return len(out)


def require_samples(corpus: Corpus) -> Corpus:
    """Raise :class:`InputError` (exit code 2 on the CLI) if no sample could be read."""
    if len(corpus) == 0:
        reasons = (
            ", ".join(f"{k}: {v}" for k, v in corpus.skip_reasons().items())
            or "the file has no lines"
        )
        raise InputError(
            f"no usable samples ({len(corpus.skipped)} lines skipped; {reasons})",
            path=corpus.source,
        )
    return corpus
