"""The learned lexicon as one saved model (thesis 4.3): the container and its file.

:class:`Lexicon` holds what :func:`~mirrorsim.language.lexicon_learning.learn_lexicon`
learns from a corpus: the lexical items (a Gaussian per grounded word in its channel), the
function words, the syntax of object phrases and the spatial terms. The learning itself, as
named stages, is in :mod:`mirrorsim.language.lexicon_learning`; its public names
(``learn_lexicon``, ``LearnParams``, ``LearnReport``, ``WordModels``, ``fit_word_models``,
``evidence_threshold``) are re-exported here, so ``from mirrorsim.language.lexicon import
learn_lexicon`` keeps working.

The saved file is JSON ``{"format": "mirrorsim-lexicon", "version": 1, ...}`` written
atomically; :meth:`Lexicon.load` reads it back and checks the format, version and the shape
of every field.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mirrorsim.gaussian import Moment
from mirrorsim.io import InputError, atomic_write_json, read_json
from mirrorsim.language.association import UNGROUNDED
from mirrorsim.language.spatial import SPATIAL, SpatialTerm
from mirrorsim.language.syntax import UNKNOWN, Automaton, parse

if TYPE_CHECKING:
    from mirrorsim.language.lexicon_learning import (
        LearnParams,
        LearnReport,
        WordModels,
        evidence_threshold,
        fit_word_models,
        learn_lexicon,
    )

__all__ = [
    "FORMAT",
    "VERSION",
    "LearnParams",
    "LexicalItem",
    "Lexicon",
    "LearnReport",
    "learn_lexicon",
    "WordModels",
    "fit_word_models",
    "evidence_threshold",
]

FORMAT = "mirrorsim-lexicon"
VERSION = 1
#: The vocabulary entry of the saved HMM for words out of vocabulary.
OOV = "<unk>"

#: Names of :mod:`~mirrorsim.language.lexicon_learning` that this module re-exports (read
#: lazily: the learning imports the container, so importing it here at the top would be a cycle).
_LEARNING = (
    "LearnParams",
    "LearnReport",
    "WordModels",
    "evidence_threshold",
    "fit_word_models",
    "learn_lexicon",
)


def __getattr__(name: str) -> Any:
    if name in _LEARNING:
        from mirrorsim.language import lexicon_learning

        return getattr(lexicon_learning, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class LexicalItem:
    """A word and its semantic category (4.3): a Gaussian in one channel.

    Attributes
    ----------
    word : str
    channel : str
        ``"colour"``, ``"shape"``, ``"size"`` (or another sensor's channel) or ``"spatial"``.
    mean : ndarray, shape (d,)
    cov : ndarray, shape (d, d)
    background_mean, background_cov : ndarray
        The word's background model in that channel.
    distance : float
        Bhattacharyya distance between the two.
    error_bound : float
    count : int
        Occurrences in the training samples used.
    """

    word: str
    channel: str
    mean: np.ndarray
    cov: np.ndarray
    background_mean: np.ndarray
    background_cov: np.ndarray
    distance: float
    error_bound: float
    count: int

    @property
    def gaussian(self) -> Moment:
        return Moment(np.asarray(self.mean, dtype=float), np.asarray(self.cov, dtype=float))

    @property
    def background(self) -> Moment:
        return Moment(
            np.asarray(self.background_mean, dtype=float),
            np.asarray(self.background_cov, dtype=float),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "word": self.word,
            "channel": self.channel,
            "mean": np.asarray(self.mean).tolist(),
            "cov": np.asarray(self.cov).tolist(),
            "background_mean": np.asarray(self.background_mean).tolist(),
            "background_cov": np.asarray(self.background_cov).tolist(),
            "distance": float(self.distance),
            "error_bound": float(self.error_bound),
            "count": int(self.count),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> LexicalItem:
        return cls(
            str(obj["word"]),
            str(obj["channel"]),
            np.asarray(obj["mean"], dtype=float),
            np.asarray(obj["cov"], dtype=float),
            np.asarray(obj["background_mean"], dtype=float),
            np.asarray(obj["background_cov"], dtype=float),
            float(obj["distance"]),
            float(obj["error_bound"]),
            int(obj["count"]),
        )


def _check_lexicon_json(obj: Mapping[str, Any], path: str | Path | None) -> None:
    """Check the shapes and types of a lexicon file before it is used (InputError naming
    the field, e.g. ``items.red.cov``): a file that loads never fails later in a command."""
    from mirrorsim.language.features import CHANNELS, SPATIAL_DIM

    def bad(field: str, expected: str, found: Any) -> InputError:
        text = repr(found)
        text = text if len(text) <= 80 else text[:77] + "..."
        return InputError(f"expected {expected}, found {text}", path=path, field=field)

    def words(field: str, value: Any) -> list[str]:
        if not isinstance(value, list) or not all(isinstance(w, str) and w for w in value):
            raise bad(field, "a list of non-empty strings", value)
        return value

    def table(field: str, value: Any) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise bad(field, "an object", value)
        return value

    def numbers(field: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise bad(field, "numbers", value) from None
        if (shape is not None and arr.shape != shape) or not np.all(np.isfinite(arr)):
            want = "finite numbers" if shape is None else f"finite numbers of shape {shape}"
            raise bad(field, want, value)
        return arr

    def gaussians(field: str, item: Any, dim: int | None) -> int:
        item = table(field, item)
        for key in ("mean", "cov", "background_mean", "background_cov"):
            if key not in item:
                raise InputError("missing key", path=path, field=f"{field}.{key}")
        mean = numbers(f"{field}.mean", item["mean"])
        d = mean.shape[0] if mean.ndim == 1 and mean.size else -1
        if d < 1 or (dim is not None and d != dim):
            raise bad(f"{field}.mean", f"{dim or 'd'} numbers", item["mean"])
        numbers(f"{field}.background_mean", item["background_mean"], (d,))
        for key in ("cov", "background_cov"):
            cov = numbers(f"{field}.{key}", item[key], (d, d))
            if not np.allclose(cov, cov.T) or np.any(np.linalg.eigvalsh(cov) <= 0):
                raise bad(f"{field}.{key}", "a symmetric positive definite matrix", item[key])
        for key in ("distance", "error_bound", "count"):
            if key in item:
                numbers(f"{field}.{key}", item[key], ())
        return d

    channels = words("channels", obj.get("channels"))
    for w, item in table("items", obj.get("items")).items():
        chan = table(f"items.{w}", item).get("channel")
        if chan not in channels:
            raise bad(f"items.{w}.channel", f"one of the channels {channels}", chan)
        gaussians(f"items.{w}", item, CHANNELS.get(chan))
    for w, item in table("spatial", obj.get("spatial")).items():
        gaussians(f"spatial.{w}", item, SPATIAL_DIM)
    words("ungrounded", obj.get("ungrounded"))
    auto = table("automaton", obj.get("automaton"))
    words("automaton.classes", auto.get("classes"))
    words("automaton.grounded", auto.get("grounded", []))
    for key in ("start", "end"):
        for c, p in table(f"automaton.{key}", auto.get(key)).items():
            numbers(f"automaton.{key}.{c}", p, ())
    for a, row in table("automaton.transitions", auto.get("transitions")).items():
        for b, p in table(f"automaton.transitions.{a}", row).items():
            numbers(f"automaton.transitions.{a}.{b}", p, ())
    hmm = table("hmm", obj.get("hmm", {}))
    if hmm:
        k = len(words("hmm.classes", hmm.get("classes")))
        v = len(words("hmm.vocabulary", hmm.get("vocabulary")))
        numbers("hmm.emit", hmm.get("emit"), (k, v))
    for w, dist in table("spatial_distances", obj.get("spatial_distances", {})).items():
        numbers(f"spatial_distances.{w}", dist, ())
    table("association", obj.get("association", {}))
    table("meta", obj.get("meta", {}))


@dataclass(frozen=True)
class Lexicon:
    """Everything learned from a corpus: lexical items, classes, syntax and spatial terms.

    Attributes
    ----------
    channels : tuple of str
        The object channels (semantic classes), in order.
    items : Mapping[str, LexicalItem]
        Grounded object words (colour, shape, size ...).
    spatial : Mapping[str, SpatialTerm]
        Grounded spatial words; their features are ``spatial_features(first, second)`` of
        the objects of the first and second object phrase.
    ungrounded : tuple of str
        Words of the ungrounded class (function words).
    automaton : Automaton
        The syntax of object phrases over classes (4.3.3).
    hmm : Mapping
        ``classes``, ``vocabulary``, ``start``, ``trans`` (K, K + 1), ``emit`` (K, W).
    association : Mapping
        ``words``, ``classes``, ``before`` (W, K) normalised bootstrap scores, ``after``
        (W, K) HMM class posteriors, ``distances`` (W, M), ``error_bounds`` (W, M).
    spatial_distances : Mapping[str, float]
        Distance of every relation word (grounded or not).
    meta : Mapping
        Corpus size, simple / complex counts, timings, parameters.
    """

    channels: tuple[str, ...]
    items: Mapping[str, LexicalItem]
    spatial: Mapping[str, SpatialTerm]
    ungrounded: tuple[str, ...]
    automaton: Automaton
    hmm: Mapping[str, Any] = field(default_factory=dict)
    association: Mapping[str, Any] = field(default_factory=dict)
    spatial_distances: Mapping[str, float] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)

    # -- queries ----------------------------------------------------------------------------
    def word_class(self, word: str) -> str:
        """``channel`` of a grounded word, ``"spatial"``, ``"ungrounded"`` or ``"unknown"``."""
        if word in self.items:
            return self.items[word].channel
        if word in self.spatial:
            return SPATIAL
        if word in self.ungrounded:
            return UNGROUNDED
        return UNKNOWN

    def object_classes(self) -> dict[str, str]:
        """word -> class for the words of object phrases (the parser's lexicon)."""
        out = {w: it.channel for w, it in self.items.items()}
        out.update({w: UNGROUNDED for w in self.ungrounded})
        return out

    def categories(self) -> dict[str, list[str]]:
        """channel -> the words grounded in it (semantic classes of 4.3), spatial included."""
        out: dict[str, list[str]] = {c: [] for c in self.channels}
        for w, it in sorted(self.items.items()):
            out.setdefault(it.channel, []).append(w)
        if self.spatial:
            out[SPATIAL] = sorted(self.spatial)
        return out

    def parse(self, words: Sequence[str]):  # noqa: ANN201 - returns syntax.Parse
        """Parse an utterance (tokens) into object phrases and a relation phrase."""
        cls = self.object_classes()
        return parse(words, [cls.get(w, UNKNOWN) for w in words], self.automaton)

    # -- files ------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "channels": list(self.channels),
            "items": {w: it.to_json() for w, it in sorted(self.items.items())},
            "spatial": {w: t.to_json() for w, t in sorted(self.spatial.items())},
            "ungrounded": list(self.ungrounded),
            "automaton": self.automaton.to_json(),
            "hmm": dict(self.hmm),
            "association": dict(self.association),
            "spatial_distances": dict(self.spatial_distances),
            "meta": dict(self.meta),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], path: str | Path | None = None) -> Lexicon:
        if not isinstance(obj, Mapping) or obj.get("format") != FORMAT:
            found = obj.get("format") if isinstance(obj, Mapping) else type(obj).__name__
            raise InputError(
                f"not a lexicon: expected format {FORMAT!r}, found {found!r}",
                path=path,
                field="format",
            )
        if obj.get("version") != VERSION:
            raise InputError(
                f"expected lexicon version {VERSION}, found {obj.get('version')!r}",
                path=path,
                field="version",
            )
        _check_lexicon_json(obj, path)
        try:
            return cls(
                tuple(obj["channels"]),
                {w: LexicalItem.from_json(v) for w, v in obj["items"].items()},
                {w: SpatialTerm.from_json(v) for w, v in obj["spatial"].items()},
                tuple(obj["ungrounded"]),
                Automaton.from_json(obj["automaton"]),
                obj.get("hmm", {}),
                obj.get("association", {}),
                {k: float(v) for k, v in obj.get("spatial_distances", {}).items()},
                obj.get("meta", {}),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"malformed lexicon: {exc!r}", path=path) from None

    def save(self, path: str | Path) -> Path:
        """Write the lexicon atomically as JSON; returns the path."""
        atomic_write_json(path, self.to_json())
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> Lexicon:
        """Read a lexicon written by :meth:`save` (InputError if it is not one)."""
        return cls.from_json(read_json(path), path=path)
