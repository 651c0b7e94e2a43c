"""Perceptual features of table-top objects and the samples built from them (thesis Table 4.1).

These frozen containers are the contract between perception (pixels to objects), the corpora
(readers, the simulated teacher, GRE3D3) and the learners of chapter 4. They hold plain
numpy arrays, copied and made read-only, so a sample can be shared without being changed.

Channels (semantic classes of 4.3) and their dimensions are listed in :data:`CHANNELS`:

``colour`` (3)
    Mean R, G, B of the object's interior pixels, each in [0, 1].
``shape`` (4)
    The scale- and rotation-free part of the fitted deformable superellipse (Table 4.1
    ``a, s, b_x, b_y, t``, see :class:`Superellipse`): ``aspect`` = minor / major semi-axis
    in (0, 1], ``squareness`` = the superellipse exponent epsilon (about 1 for an ellipse or
    circle, near 0.1 for a rectangle), ``taper`` = |t| in [0, 1] (about 1 for a triangle),
    ``bend`` = |b| (0 for straight shapes).
``size`` (1)
    Area of the object as a fraction of the image area (Table 4.1 "area %", as a fraction).

Spatial features (Table 4.1 ``v_x, v_y``) belong to an ordered pair of objects and are
computed by :func:`spatial_features`; image coordinates have x to the right and y DOWN, so
"above" in the image has ``v_y < 0``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "CHANNELS",
    "SHAPE_FEATURES",
    "SPATIAL_DIM",
    "Superellipse",
    "ObjectFeatures",
    "Pointing",
    "Sample",
    "Corpus",
    "spatial_features",
    "channel_matrix",
    "tokenize",
]

#: Channel name -> dimension of its feature vector, in a fixed order.
CHANNELS: Mapping[str, int] = MappingProxyType({"colour": 3, "shape": 4, "size": 1})

#: Names of the entries of the ``shape`` channel, in order.
SHAPE_FEATURES: tuple[str, ...] = ("aspect", "squareness", "taper", "bend")

#: Dimension of the spatial features of an ordered pair of objects.
SPATIAL_DIM = 2


def _frozen(x: Any, shape: tuple[int, ...] | None, name: str) -> np.ndarray:
    arr = np.array(x, dtype=float, copy=True)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, found {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, found {arr.tolist()}")
    arr.setflags(write=False)
    return arr


class Superellipse(NamedTuple):
    """A fitted deformable superellipse in image pixels (thesis Table 4.1).

    The canonical curve is ``|x/ax|^(2/eps) + |y/ay|^(2/eps) = 1`` in the object frame;
    it is tapered along y (``x -> x (1 + t y / ay)``), then bent (``y -> y + b x^2 / ax``),
    then rotated by ``angle`` and moved to ``center``.

    Attributes
    ----------
    center : ndarray, shape (2,)
        (x, y) in pixels.
    angle : float
        Rotation of the object frame, radians, from the image x axis toward image y (down).
    ax, ay : float
        Semi-axes in pixels along the object-frame x and y.
    eps : float
        Squareness exponent epsilon (1 ellipse, -> 0 rectangle, 2 diamond).
    t : float
        Tapering in [-1, 1] along the object y axis (+-1: a triangle's apex).
    b : float
        Bending, in units of 1 / ax.
    rms : float
        Root mean square radial residual of the fit, as a fraction of sqrt(ax ay).
    """

    center: np.ndarray
    angle: float
    ax: float
    ay: float
    eps: float
    t: float
    b: float
    rms: float = 0.0

    def shape_vector(self) -> np.ndarray:
        """The ``shape`` channel, shape (4,): (aspect, squareness, |t|, |b|)."""
        lo, hi = sorted((abs(self.ax), abs(self.ay)))
        return np.array([lo / hi if hi > 0 else 1.0, self.eps, abs(self.t), abs(self.b)])


@dataclass(frozen=True, eq=False)
class ObjectFeatures:
    """One object seen on the table.

    Parameters
    ----------
    centroid : array_like, shape (2,)
        (x, y) in image pixels, y down.
    bbox : array_like, shape (4,)
        (x0, y0, x1, y1) in pixels, inclusive-exclusive.
    channels : Mapping[str, array_like]
        At least the channels of :data:`CHANNELS` with their dimensions; extra channels
        (other sensors) are kept.
    superellipse : Superellipse, optional
        The full fit, where perception made one.
    """

    centroid: np.ndarray
    bbox: np.ndarray
    channels: Mapping[str, np.ndarray]
    superellipse: Superellipse | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "centroid", _frozen(self.centroid, (2,), "centroid"))
        object.__setattr__(self, "bbox", _frozen(self.bbox, (4,), "bbox"))
        chans = {}
        for name, value in self.channels.items():
            dim = CHANNELS.get(name)
            arr = np.atleast_1d(np.array(value, dtype=float))
            chans[name] = _frozen(arr, (dim,) if dim is not None else None, f"channel {name!r}")
        missing = [c for c in CHANNELS if c not in chans]
        if missing:
            raise ValueError(f"missing channel(s) {missing}; expected {list(CHANNELS)}")
        object.__setattr__(self, "channels", MappingProxyType(chans))

    def __getitem__(self, channel: str) -> np.ndarray:
        return self.channels[channel]

    def same_as(self, other: ObjectFeatures, atol: float = 0.0) -> bool:
        """Equal centroid, bbox and channels (``==`` is identity: the fields are arrays)."""
        if set(self.channels) != set(other.channels):
            return False
        pairs = [(self.centroid, other.centroid), (self.bbox, other.bbox)]
        pairs += [(v, other.channels[k]) for k, v in self.channels.items()]
        return all(a.shape == b.shape and np.allclose(a, b, rtol=0, atol=atol) for a, b in pairs)

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON form, the ``objects`` entries of a corpus line."""
        out: dict[str, Any] = {"centroid": self.centroid.tolist(), "bbox": self.bbox.tolist()}
        for name, value in self.channels.items():
            out[name] = value.tolist()
        if self.superellipse is not None:
            s = self.superellipse
            out["superellipse"] = {
                "center": np.asarray(s.center).tolist(),
                "angle": float(s.angle),
                "ax": float(s.ax),
                "ay": float(s.ay),
                "eps": float(s.eps),
                "t": float(s.t),
                "b": float(s.b),
                "rms": float(s.rms),
            }
        return out

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> ObjectFeatures:
        """Inverse of :meth:`to_json`; raises ``ValueError``/``KeyError`` naming the field."""
        if "centroid" not in obj:
            raise KeyError("centroid")
        centroid = obj["centroid"]
        bbox = obj.get("bbox")
        if bbox is None:
            c = np.asarray(centroid, dtype=float)
            bbox = [c[0], c[1], c[0], c[1]] if c.shape == (2,) else bbox
        chans = {k: v for k, v in obj.items() if k not in ("centroid", "bbox", "superellipse")}
        sup = None
        if isinstance(obj.get("superellipse"), Mapping):
            s = obj["superellipse"]
            sup = Superellipse(
                np.asarray(s["center"], dtype=float),
                float(s["angle"]),
                float(s["ax"]),
                float(s["ay"]),
                float(s["eps"]),
                float(s["t"]),
                float(s["b"]),
                float(s.get("rms", 0.0)),
            )
        return cls(centroid, bbox, chans, sup)


class Pointing(NamedTuple):
    """A pointing gesture projected on the table plane, in image pixels.

    Attributes
    ----------
    origin : ndarray, shape (2,)
        Hand position (x, y), y down.
    direction : ndarray, shape (2,)
        Unit pointing direction.
    """

    origin: np.ndarray
    direction: np.ndarray

    @classmethod
    def make(cls, origin: Sequence[float], direction: Sequence[float]) -> Pointing:
        """Validated constructor: finite (2,) arrays, direction normalised to unit length."""
        o = _frozen(origin, (2,), "pointing origin")
        d = np.array(direction, dtype=float)
        if d.shape != (2,) or not np.all(np.isfinite(d)):
            raise ValueError(f"pointing direction: expected 2 finite numbers, found {d.tolist()}")
        n = float(np.hypot(d[0], d[1]))
        if n < 1e-12:
            raise ValueError("pointing direction: expected a non-zero vector, found (0, 0)")
        return cls(o, _frozen(d / n, (2,), "pointing direction"))


@dataclass(frozen=True, eq=False)
class Sample:
    """One training example: an utterance with the scene it was said in.

    Parameters
    ----------
    utterance : str
        As said or written.
    words : tuple of str
        ``tokenize(utterance)`` unless given.
    objects : tuple of ObjectFeatures
        The bag of instances (every object seen in the scene).
    salience : ndarray, shape (n_objects,), or None
        Prior probability that each object is the referent (sums to 1), from joint
        attention; None where there was no pointing.
    pointing : Pointing or None
    source : str
        The corpus file (or a name) the sample came from.
    line : int
        1-based line in ``source``.
    target : int or None
        Index into ``objects`` of the true referent, if known (for evaluation ONLY: learners
        must not read it).
    landmark : int or None
        Index of the true landmark of a spatial relation, if known (evaluation only).
    speaker : str or None
        Who said it (GRE3D3 participant id), for cross-validation by speaker.
    image : str or None
        The image file the objects were measured in, if any.
    """

    utterance: str
    words: tuple[str, ...]
    objects: tuple[ObjectFeatures, ...]
    salience: np.ndarray | None = None
    pointing: Pointing | None = None
    source: str = ""
    line: int = 0
    target: int | None = None
    landmark: int | None = None
    speaker: str | None = None
    image: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "words", tuple(self.words))
        object.__setattr__(self, "objects", tuple(self.objects))
        n = len(self.objects)
        if self.salience is not None:
            sal = _frozen(self.salience, (n,), "salience")
            if np.any(sal < 0):
                raise ValueError(f"salience: expected non-negative values, found {sal.tolist()}")
            object.__setattr__(self, "salience", sal)
        for name in ("target", "landmark"):
            v = getattr(self, name)
            if v is not None and not (0 <= int(v) < n):
                raise ValueError(f"{name}: expected an object index in [0, {n}), found {v}")

    @property
    def n_objects(self) -> int:
        return len(self.objects)

    def features(self, channel: str) -> np.ndarray:
        """The bag of one channel, shape (n_objects, CHANNELS[channel])."""
        return channel_matrix(self.objects, channel)


@dataclass(frozen=True)
class Corpus:
    """Samples read from one corpus, with the lines that could not be used.

    Attributes
    ----------
    samples : tuple of Sample
    skipped : tuple of (int, str)
        (1-based line, reason) for each line that was skipped.
    source : str
    spread : tuple of int
        1-based lines of the samples kept although their pointing's salience spreads over
        several objects (they are multiple-instance bags over the salient objects).
    pointing_sigma_deg : float or None
        The salience width the gestures were read with, where the reader chose it.
    """

    samples: tuple[Sample, ...]
    skipped: tuple[tuple[int, str], ...] = ()
    source: str = ""
    spread: tuple[int, ...] = ()
    pointing_sigma_deg: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "samples", tuple(self.samples))
        object.__setattr__(self, "skipped", tuple((int(a), str(b)) for a, b in self.skipped))
        object.__setattr__(self, "spread", tuple(int(a) for a in self.spread))

    def __len__(self) -> int:
        return len(self.samples)

    def __iter__(self):
        return iter(self.samples)

    def vocabulary(self) -> tuple[str, ...]:
        """Sorted distinct words."""
        return tuple(sorted({w for s in self.samples for w in s.words}))

    def skip_reasons(self) -> dict[str, int]:
        """Count of skipped lines per reason kind (the text before the first ':')."""
        out: dict[str, int] = {}
        for _, reason in self.skipped:
            key = reason.split(":", 1)[0]
            out[key] = out.get(key, 0) + 1
        return out


def spatial_features(referent: ObjectFeatures, landmark: ObjectFeatures) -> np.ndarray:
    """Relative orientation of an ordered pair (Table 4.1 ``v_x, v_y``).

    Parameters
    ----------
    referent, landmark : ObjectFeatures

    Returns
    -------
    ndarray, shape (2,)
        Unit vector from the landmark's centroid to the referent's, image axes (x right,
        y down): "the circle LEFT of the square" has v_x < 0, "ABOVE" has v_y < 0.
        (0, 0) if the centroids coincide.
    """
    d = np.asarray(referent.centroid, float) - np.asarray(landmark.centroid, float)
    n = float(np.hypot(d[0], d[1]))
    return d / n if n > 1e-12 else np.zeros(2)


def channel_matrix(objects: Sequence[ObjectFeatures], channel: str) -> np.ndarray:
    """Stack one channel of several objects, shape (n, dim)."""
    dim = CHANNELS.get(channel)
    if not objects:
        return np.zeros((0, dim or 0))
    return np.stack([o.channels[channel] for o in objects])


_TOKEN = re.compile(r"[a-z0-9]+(?:['-][a-z0-9]+)*")


def tokenize(utterance: str) -> tuple[str, ...]:
    """Lower-case words of an utterance, punctuation dropped ("left-hand" stays one word)."""
    return tuple(_TOKEN.findall(utterance.lower()))
