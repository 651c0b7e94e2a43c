"""Learning a word on the spot: a one-shot update of a lexicon, saved as a new version.

A person explains a word the robot did not know: pointing at an object while saying
"this is crimson", or "crimson is a colour" about the object just discussed. The thesis
learns word models from many samples (4.3); one explained example is a different kind of
evidence, but it fixes the two things a word model needs:

- **the channel**, named by the person ("a colour", "a shape", "a size") or, when not
  named, inferred (:func:`infer_channel`): the channel in which the object is least
  explained by the words already known there (the nearest known word's Mahalanobis
  distance, as a share of the 95 % gate of the channel's dimension). A person gives a new
  name to what the known names do not fit.
- **the prototype** (the mean), the object's perceived features in that channel; the
  **covariance** is borrowed from the channel's other words (their mean covariance): one
  example says where the category lies, not how wide it is, and the words of one channel
  are about as wide as each other. The background model is the mean of the channel's
  other backgrounds, so the distance and the error bound are computed as for learned
  words.

The update is a new :class:`~mirrorsim.language.lexicon.Lexicon` (the old one is not
touched); ``meta["taught"]`` records each word taught, and ``meta["revision"]`` counts
versions. :func:`save_version` writes it over the lexicon file atomically and keeps the
previous file beside it as ``NAME.vK.json`` (K = the previous revision), so that nothing
learned before is ever lost.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.gaussian import Moment, bhattacharyya_distance, bhattacharyya_error_bound
from mirrorsim.io import atomic_write_json, read_json
from mirrorsim.language.features import ObjectFeatures

__all__ = [
    "Taught",
    "CHANNEL_NAMES",
    "channel_named",
    "infer_channel",
    "teach_word",
    "revision",
    "save_version",
    "version_path",
]

#: How people name the channels ("crimson is a colour").
CHANNEL_NAMES: Mapping[str, str] = {
    "colour": "colour",
    "color": "colour",
    "colours": "colour",
    "colors": "colour",
    "shape": "shape",
    "shapes": "shape",
    "form": "shape",
    "size": "size",
    "sizes": "size",
}

_WORD = re.compile(r"^[a-z0-9][a-z0-9_'-]*$")


class Taught(NamedTuple):
    """The result of :func:`teach_word`.

    Attributes
    ----------
    lexicon : Lexicon
        The updated lexicon (a new value).
    word : str
    channel : str
    inferred : bool
        Whether the channel was inferred rather than named.
    synonym_of : str or None
        A known word of the channel whose category the new word falls in (Bhattacharyya
        distance below 1: "crimson" taught on a red object is a kind of red), or None.
    """

    lexicon: Any
    word: str
    channel: str
    inferred: bool
    synonym_of: str | None = None


def channel_named(lexicon: Any, name: str) -> str | None:
    """The lexicon's channel that ``name`` ("colour", "color", "shape" ...) refers to."""
    key = name.strip().lower()
    ch = CHANNEL_NAMES.get(key, key)
    return ch if ch in _grounded_channels(lexicon) else None


def _grounded_channels(lexicon: Any) -> list[str]:
    return [c for c in lexicon.channels if any(it.channel == c for it in lexicon.items.values())]


def infer_channel(lexicon: Any, features: ObjectFeatures) -> str:
    """The channel a new word for this object most likely names (see the module docstring).

    Parameters
    ----------
    lexicon : Lexicon
    features : ObjectFeatures
        The object the person showed.

    Returns
    -------
    str
        The grounded channel whose nearest known word is farthest from the object, in units
        of the channel's 95 % gate ``sqrt(chi2.ppf(0.95, d))``.

    Raises
    ------
    ValueError
        If the lexicon grounds no channel the object has features in.
    """
    from scipy.stats import chi2

    from mirrorsim.language.understanding import distances

    best, best_z = None, -np.inf
    for ch in _grounded_channels(lexicon):
        if ch not in features.channels:
            continue
        f = np.asarray(features.channels[ch], dtype=float)
        d = min(
            float(distances(lexicon, w, f)[0])
            for w, it in lexicon.items.items()
            if it.channel == ch
        )
        z = d / float(np.sqrt(chi2.ppf(0.95, f.size)))
        if z > best_z:
            best, best_z = ch, z
    if best is None:
        raise ValueError("the lexicon grounds no channel that the object has features in")
    return best


def teach_word(
    lexicon: Any,
    word: str,
    features: ObjectFeatures,
    channel: str | None = None,
) -> Taught:
    """A one-shot word model from one shown object (see the module docstring).

    Parameters
    ----------
    lexicon : Lexicon
    word : str
        The new word (lower case; a word the lexicon grounds already is refused).
    features : ObjectFeatures
        The object it names.
    channel : str, optional
        The channel named by the person ("colour", "color", "shape", "size" or a channel of
        the lexicon); inferred by :func:`infer_channel` when None.

    Returns
    -------
    Taught
        The new lexicon has the word as a :class:`~mirrorsim.language.lexicon.LexicalItem`
        with ``mean`` = the object's features in the channel (d,), ``cov`` = the mean
        covariance of the channel's other words (d, d), ``count`` = 1; the word leaves the
        ungrounded words if it was one.

    Raises
    ------
    ValueError
        For an empty or malformed word, a word grounded already, a channel the lexicon does
        not ground, or an object without features in it.
    """
    from mirrorsim.language.lexicon import LexicalItem

    w = str(word).strip().lower()
    if not _WORD.match(w):
        raise ValueError(f"word: expected one word of letters or digits, found {word!r}")
    if w in lexicon.items or w in lexicon.spatial:
        raise ValueError(f"I know the word '{w}' already")
    inferred = channel is None
    if channel is None:
        ch = infer_channel(lexicon, features)
    else:
        named = channel_named(lexicon, channel)
        if named is None:
            known = ", ".join(_grounded_channels(lexicon)) or "none"
            raise ValueError(f"channel: expected one of {known}, found {channel!r}")
        ch = named
    if ch not in features.channels:
        raise ValueError(f"the object has no {ch} features to learn '{w}' from")
    others = [it for it in lexicon.items.values() if it.channel == ch]
    mean = np.asarray(features.channels[ch], dtype=float).copy()
    cov = np.mean([np.asarray(it.cov, dtype=float) for it in others], axis=0)
    bg_mean = np.mean([np.asarray(it.background_mean, dtype=float) for it in others], axis=0)
    bg_cov = np.mean([np.asarray(it.background_cov, dtype=float) for it in others], axis=0)
    g, bg = Moment(mean, cov), Moment(bg_mean, bg_cov)
    item = LexicalItem(
        w,
        ch,
        mean,
        cov,
        bg_mean,
        bg_cov,
        float(bhattacharyya_distance(g, bg)),
        float(bhattacharyya_error_bound(g, bg)),
        1,
    )
    near = min(others, key=lambda it: bhattacharyya_distance(g, it.gaussian))
    synonym = near.word if bhattacharyya_distance(g, near.gaussian) < 1.0 else None
    meta = dict(lexicon.meta)
    meta["taught"] = [
        *meta.get("taught", []),
        {"word": w, "channel": ch, "inferred": inferred, "mean": mean.tolist()},
    ]
    new = replace(
        lexicon,
        items={**lexicon.items, w: item},
        ungrounded=tuple(u for u in lexicon.ungrounded if u != w),
        meta=meta,
    )
    return Taught(new, w, ch, inferred, synonym)


def revision(lexicon: Any) -> int:
    """The lexicon's version counter (1 for a lexicon as ``ground learn`` wrote it)."""
    try:
        return max(1, int(dict(lexicon.meta).get("revision", 1)))
    except (TypeError, ValueError):
        return 1


def version_path(path: str | Path, k: int) -> Path:
    """Where revision ``k`` of the lexicon file ``path`` is kept: ``NAME.vK.json``."""
    p = Path(path)
    return p.with_name(f"{p.stem}.v{int(k)}{p.suffix or '.json'}")


def save_version(lexicon: Any, path: str | Path) -> tuple[Path, Path | None]:
    """Write ``lexicon`` to ``path`` as a new version, keeping the previous file.

    The file now at ``path`` (revision K, from its ``meta.revision``, 1 when absent) is
    copied to :func:`version_path` ``(path, K)`` first (atomically; a copy there already is
    not overwritten), then the lexicon is written over ``path`` atomically with revision
    ``K + 1``. A crash between the two steps leaves the old file in place.

    Returns
    -------
    (Path, Path or None)
        The lexicon's path and where the previous version is kept (None when ``path`` did
        not exist).
    """
    p = Path(path)
    kept: Path | None = None
    previous = 0
    if p.exists():
        old = read_json(p)
        meta = old.get("meta", {}) if isinstance(old, dict) else {}
        try:
            previous = max(1, int(meta.get("revision", 1)))
        except (TypeError, ValueError):
            previous = 1
        kept = version_path(p, previous)
        if not kept.exists():
            atomic_write_json(kept, old)
    meta = dict(lexicon.meta)
    meta["revision"] = previous + 1 if previous else revision(lexicon)
    replace(lexicon, meta=meta).save(p)
    return p, kept
