"""Content selection learned from people's descriptions: which attributes to say.

A minimal describer says as little as singles the target out; people say more, and in
regular ways (Viethen and Dale, 2008, on GRE3D3): the type always, the colour almost
always, the size and a spatial relation to a landmark by the scene. This module learns
those regularities from the attribute sets of people's descriptions (the corpus's
``PATTERN``, labels below) and chooses what our description says:

1. **Scene features** (:func:`scene_features`), from perception only: for each channel
   (colour, shape, size), how many other objects share the target's value, whether the
   landmark (the object nearest the target) shares it and how many objects share the
   landmark's, whether the target is above the landmark (on top of it) and how many
   channels a shortest distinguishing set needs. Two objects share a channel's value when
   their features are nearer than the channel's spread over the training scenes' objects
   (:func:`feature_scales`).
2. **Inclusion model** (:class:`ContentSelector`): one logistic regression per attribute,
   ``P(a in S | features)``, the target's on the target's own distinctiveness, the
   relation's and the landmark's on all features; the landmark's attributes conditional
   on the relation being used (trained on the descriptions that use one). The distribution of a person's set
   is the product ``P(S) = prod_t P(t) * [P(rel) prod_l P(l | rel) or (1 - P(rel))]``,
   enumerated exactly (:meth:`ContentSelector.distribution`).
3. **Bayes-optimal choice** (:meth:`ContentSelector.rank`): the candidate sets ranked by
   expected Dice ``E_P[2 |C & S| / (|C| + |S|)]`` under that distribution, which is the
   metric's Bayes-optimal choice (not the most probable set).
4. **Realisation** (:func:`select_description`): the best-ranked set that the lexicon can
   say (each channel has a word, a spatial term for the relation) and whose phrase the
   understanding resolves to the target, said along the automaton's most probable path
   (:func:`~mirrorsim.language.describe.phrase_path`); if none resolves, the scene-sensitive
   describer's description (:func:`~mirrorsim.language.describe.describe`).

Attribute labels (GRE3D3's): ``tg_col``, ``tg_type``, ``tg_size`` for the target's colour,
shape and size channels; ``rel`` for a spatial relation; ``lm_col``, ``lm_type``,
``lm_size`` for the landmark's. Labels our descriptions cannot say (``lm_loc``,
``tg_loc``) are still modelled when frequent, as they change the Dice of every choice.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.language.features import ObjectFeatures, channel_matrix

__all__ = [
    "TARGET_ATTRIBUTES",
    "LANDMARK_ATTRIBUTES",
    "RELATION",
    "FEATURE_NAMES",
    "attribute_set",
    "dice",
    "feature_scales",
    "nearest_landmark",
    "scene_features",
    "ContentSelector",
    "Selection",
    "likely_words",
    "realise",
    "select_description",
]

#: Channel -> label of the target's attribute.
TARGET_ATTRIBUTES: Mapping[str, str] = MappingProxyType(
    {"colour": "tg_col", "shape": "tg_type", "size": "tg_size"}
)
#: Channel -> label of the landmark's attribute.
LANDMARK_ATTRIBUTES: Mapping[str, str] = MappingProxyType(
    {"colour": "lm_col", "shape": "lm_type", "size": "lm_size"}
)
#: Label of a spatial relation to a landmark.
RELATION = "rel"

_CHANNELS = tuple(TARGET_ATTRIBUTES)
_TG_CHANNEL = {a: c for c, a in TARGET_ATTRIBUTES.items()}
_LM_CHANNEL = {a: c for c, a in LANDMARK_ATTRIBUTES.items()}

#: Names of the entries of :func:`scene_features`.
FEATURE_NAMES: tuple[str, ...] = (
    *(f"target_shared_{c}" for c in _CHANNELS),
    *(f"landmark_same_{c}" for c in _CHANNELS),
    *(f"landmark_shared_{c}" for c in _CHANNELS),
    "target_above_landmark",
    "min_distinguishing",
)


def attribute_set(description: Any) -> frozenset[str]:
    """The attribute labels of a :class:`~mirrorsim.language.describe.Description`: its
    target channels, and ``rel`` with the landmark's channels for a spatial clause."""
    out = {TARGET_ATTRIBUTES[c] for c in description.channels if c in TARGET_ATTRIBUTES}
    if description.landmark is not None:
        out.add(RELATION)
        out |= {LANDMARK_ATTRIBUTES[c] for c in description.landmark_channels if c in _CHANNELS}
    return frozenset(out)


def dice(a: Iterable[str], b: Iterable[str]) -> float:
    """Dice coefficient ``2 |a & b| / (|a| + |b|)`` (1 for two empty sets)."""
    a, b = frozenset(a), frozenset(b)
    if not a and not b:
        return 1.0
    return 2.0 * len(a & b) / (len(a) + len(b))


def feature_scales(scenes: Iterable[Sequence[ObjectFeatures]]) -> dict[str, float]:
    """Per channel, the spread of its features over all objects of the scenes: the root of
    the total variance (the trace of the covariance; floored at 1e-9), the unit in which two
    objects' values are compared. One number per channel, so a feature that hardly varies
    (the taper of squares and circles) does not make perception noise a difference."""
    objs = [o for sc in scenes for o in sc]
    if not objs:
        raise ValueError("scenes: expected at least one object")
    return {
        c: max(float(np.sqrt(channel_matrix(objs, c).var(axis=0).sum())), 1e-9) for c in _CHANNELS
    }


def nearest_landmark(objects: Sequence[ObjectFeatures], target: int) -> int | None:
    """The object whose centroid is nearest the target's (None for a scene of one)."""
    c = np.asarray(objects[target].centroid, float)
    d = [
        (float(np.hypot(*(np.asarray(o.centroid, float) - c))), k)
        for k, o in enumerate(objects)
        if k != target
    ]
    return min(d)[1] if d else None


def _same(a: ObjectFeatures, b: ObjectFeatures, channel: str, scales: Mapping[str, float]):
    return bool(np.linalg.norm(a[channel] - b[channel]) < scales[channel])


def scene_features(
    objects: Sequence[ObjectFeatures],
    target: int,
    scales: Mapping[str, float],
    landmark: int | None = None,
) -> np.ndarray:
    """Features of a scene for content selection, shape ``(len(FEATURE_NAMES),)``.

    Parameters
    ----------
    objects : the perceived objects
    target : index of the object to describe
    scales : channel -> feature scale (:func:`feature_scales`)
    landmark : index of the landmark; default the object nearest the target

    Returns
    -------
    ndarray
        ``target_shared_c`` (how many others share the target's value of channel ``c``),
        ``landmark_same_c`` (0/1), ``landmark_shared_c`` (how many others share the
        landmark's value), ``target_above_landmark`` (0/1), ``min_distinguishing`` (the
        fewest channels that single the target out; 4 if none do).
    """
    n = len(objects)
    if not 0 <= int(target) < n:
        raise ValueError(f"target: expected an object index in [0, {n}), found {target}")
    lm = nearest_landmark(objects, target) if landmark is None else int(landmark)
    t = objects[target]
    others = [o for k, o in enumerate(objects) if k != target]
    shared = [sum(_same(t, o, c, scales) for o in others) for c in _CHANNELS]
    if lm is None:
        lm_same, lm_shared, above = [0.0] * 3, [0.0] * 3, 0.0
    else:
        L = objects[lm]
        lm_same = [float(_same(t, L, c, scales)) for c in _CHANNELS]
        lm_shared = [
            sum(_same(L, o, c, scales) for k, o in enumerate(objects) if k != lm) for c in _CHANNELS
        ]
        above = float(t.centroid[1] < L.centroid[1])
    minimal = next(
        (
            k
            for k in range(1, len(_CHANNELS) + 1)
            for sub in itertools.combinations(_CHANNELS, k)
            if not any(all(_same(t, o, c, scales) for c in sub) for o in others)
        ),
        len(_CHANNELS) + 1,
    )
    return np.array([*shared, *lm_same, *lm_shared, above, minimal], dtype=float)


def _is_landmark(label: str) -> bool:
    return label.startswith("lm_")


#: The features a target attribute is modelled on: how distinctive the target itself is.
_TARGET_COLUMNS = tuple(
    k
    for k, n in enumerate(FEATURE_NAMES)
    if n.startswith("target_shared") or n == "min_distinguishing"
)


def _columns(label: str) -> tuple[int, ...]:
    if label == RELATION or _is_landmark(label):
        return tuple(range(len(FEATURE_NAMES)))
    return _TARGET_COLUMNS


class ContentSelector:
    """Which attributes people say, learned per attribute by logistic regression.

    A target attribute is modelled on how distinctive the target is (the
    ``target_shared_*`` features and ``min_distinguishing``), the relation and the
    landmark's attributes on all of :data:`FEATURE_NAMES`: fewer inputs for the target's
    attributes carry over better to kinds of scene the training lacks.

    Parameters
    ----------
    C : float
        Inverse L2 strength of each logistic regression (scikit-learn's ``C``).
    min_count : int
        Attributes used fewer times in the training sets are not modelled (never in a
        person's set under the model).

    Attributes
    ----------
    scales_ : dict channel -> float
        Feature scales of the training scenes (:func:`feature_scales`).
    attributes_ : tuple of str
        The modelled attributes: the target's first, then ``rel``, then the landmark's.
    models_ : dict attribute -> LogisticRegression or float
        A fitted model, or the constant probability where the training labels are all one
        value (``tg_type``: people always name the type).
    n_train_ : int
    """

    def __init__(self, C: float = 1.0, min_count: int = 5):
        self.C = C
        self.min_count = min_count

    def fit(
        self,
        scenes: Sequence[tuple[Sequence[ObjectFeatures], int]],
        sets: Sequence[Iterable[str]],
    ) -> ContentSelector:
        """Fit on ``(objects, target)`` scenes and the attribute sets people used for them.

        A scene appears once per description of it (the model learns the share of people
        who say each attribute there)."""
        from sklearn.linear_model import LogisticRegression

        if self.C <= 0:
            raise ValueError(f"C: expected > 0, found {self.C}")
        if len(scenes) != len(sets) or not scenes:
            raise ValueError(
                f"scenes and sets: expected the same, non-zero length, found {len(scenes)} and {len(sets)}"
            )
        sets = [frozenset(s) for s in sets]
        self.scales_ = feature_scales(objs for objs, _ in scenes)
        X = np.stack([scene_features(objs, t, self.scales_) for objs, t in scenes])
        counts = Counter(a for s in sets for a in s)
        kept = [a for a, k in counts.items() if k >= self.min_count]
        tg = sorted(a for a in kept if a != RELATION and not _is_landmark(a))
        lm = sorted(a for a in kept if _is_landmark(a)) if RELATION in kept else []
        self.attributes_ = (*tg, *([RELATION] if RELATION in kept else []), *lm)
        with_rel = np.array([RELATION in s for s in sets])
        self.models_: dict[str, Any] = {}
        for a in self.attributes_:
            rows = with_rel if _is_landmark(a) else np.ones(len(sets), bool)
            y = np.array([a in s for s, r in zip(sets, rows, strict=True) if r])
            if y.all() or not y.any():
                self.models_[a] = float(y.mean())
            else:
                cols = list(_columns(a))
                self.models_[a] = LogisticRegression(C=self.C, max_iter=1000).fit(
                    X[np.ix_(rows, cols)], y
                )
        self.n_train_ = len(sets)
        return self

    def predict_proba(
        self, objects: Sequence[ObjectFeatures], target: int, landmark: int | None = None
    ) -> dict[str, float]:
        """``P(a in S)`` for each modelled attribute (the landmark's given ``rel``)."""
        x = scene_features(objects, target, self.scales_, landmark)[None, :]
        return {
            a: m if isinstance(m, float) else float(m.predict_proba(x[:, list(_columns(a))])[0, 1])
            for a, m in self.models_.items()
        }

    def distribution(
        self, objects: Sequence[ObjectFeatures], target: int, landmark: int | None = None
    ) -> tuple[list[frozenset[str]], np.ndarray]:
        """Every set a person may use under the model, with its probability (sums to 1)."""
        p = self.predict_proba(objects, target, landmark)
        tg = [a for a in self.attributes_ if a != RELATION and not _is_landmark(a)]
        lm = [a for a in self.attributes_ if _is_landmark(a)]
        p_rel = p.get(RELATION, 0.0)

        def product(attrs: list[str]):
            for bits in itertools.product((False, True), repeat=len(attrs)):
                w = float(
                    np.prod([p[a] if b else 1 - p[a] for a, b in zip(attrs, bits, strict=True)])
                )
                yield frozenset(a for a, b in zip(attrs, bits, strict=True) if b), w

        sets, weights = [], []
        for base, w in product(tg):
            sets.append(base)
            weights.append(w * (1 - p_rel))
            if RELATION in self.attributes_:
                for extra, wl in product(lm):
                    sets.append(base | extra | {RELATION})
                    weights.append(w * p_rel * wl)
        return sets, np.asarray(weights)

    def rank(
        self,
        objects: Sequence[ObjectFeatures],
        target: int,
        candidates: Sequence[Iterable[str]] | None = None,
        landmark: int | None = None,
    ) -> list[tuple[frozenset[str], float]]:
        """Candidate sets by expected Dice against the model's distribution, best first.

        ``candidates`` default: every non-empty set of the target's attributes, with or
        without ``rel`` and any of the landmark's (all the labels our descriptions say).
        """
        if candidates is None:
            candidates = _all_candidates()
        cands = [frozenset(c) for c in candidates]
        sets, w = self.distribution(objects, target, landmark)
        labels = sorted(set().union(*cands, *sets))
        col = {a: i for i, a in enumerate(labels)}

        def onehot(ss):
            m = np.zeros((len(ss), len(labels)))
            for i, s in enumerate(ss):
                m[i, [col[a] for a in s]] = 1.0
            return m

        C, S = onehot(cands), onehot(sets)
        inter = C @ S.T
        size = C.sum(1)[:, None] + S.sum(1)[None, :]
        d = np.where(size > 0, 2 * inter / np.maximum(size, 1), 1.0)
        expected = d @ w
        order = sorted(range(len(cands)), key=lambda i: (-expected[i], sorted(cands[i])))
        return [(cands[i], float(expected[i])) for i in order]


def _all_candidates() -> list[frozenset[str]]:
    tg = list(TARGET_ATTRIBUTES.values())
    lm = list(LANDMARK_ATTRIBUTES.values())
    out = []
    for k in range(1, len(tg) + 1):
        for sub in itertools.combinations(tg, k):
            out.append(frozenset(sub))
            for j in range(len(lm) + 1):
                for lsub in itertools.combinations(lm, j):
                    out.append(frozenset((*sub, RELATION, *lsub)))
    return out


class Selection(NamedTuple):
    """What :func:`select_description` chose.

    Attributes
    ----------
    description : Description
    attributes : frozenset of str
        Its attribute labels (:func:`attribute_set`).
    expected_dice : float
        Under the model, for ``attributes`` (nan where the describer's fallback was used).
    rank : int
        Position of the chosen set in the model's ranking (-1 for the fallback).
    """

    description: Any
    attributes: frozenset[str]
    expected_dice: float
    rank: int


def likely_words(lexicon: Any, obj: ObjectFeatures) -> dict[str, str]:
    """Per grounded channel, the word most likely to be said for the object: the largest
    ``log P(word | channel) + log N(f_c | word)`` (the automaton's emission, where the
    lexicon has one, times the word's Gaussian), the thesis's most likely word for an
    observation. Unlike the nearest (Mahalanobis) word, a broad Gaussian of a function
    word does not win, and synonyms are not merged into one representative."""
    from mirrorsim.gaussian import logpdf

    hmm = getattr(lexicon, "hmm", None) or {}
    emit: dict[str, dict[str, float]] = {}
    try:
        vocab = list(hmm["vocabulary"])
        table = np.asarray(hmm["emit"], dtype=float)
        for k, c in enumerate(hmm["classes"]):
            emit[c] = dict(zip(vocab, table[k], strict=True))
    except (KeyError, TypeError, ValueError, IndexError):
        emit = {}
    best: dict[str, tuple[str, float]] = {}
    for w, it in lexicon.items.items():
        if it.channel not in obj.channels:
            continue
        # a word the automaton never emits in its channel is not said there
        prior = emit[it.channel].get(w, 0.0) if it.channel in emit else 1.0
        if prior <= 0:
            continue
        f = np.asarray(obj.channels[it.channel], dtype=float)
        score = float(np.log(prior) + logpdf(f, it.mean, it.cov))
        if it.channel not in best or score > best[it.channel][1]:
            best[it.channel] = (w, score)
    return {c: w for c, (w, _) in best.items()}


def realise(
    lexicon: Any,
    objects: Sequence[ObjectFeatures],
    target: int,
    attributes: Iterable[str],
    params: Any = None,
    landmark: int | None = None,
) -> Any | None:
    """Say exactly these attributes in the lexicon's words, if they single the target out.

    The target's channels are said along the automaton's most probable path; with ``rel``
    the spatial term that best fits ``v(target, landmark)`` follows, then the landmark's
    phrase of its channels (``landmark`` default: the object nearest the target). Each
    object's words are the most likely ones (:func:`likely_words`), else the nearest
    category representatives (:func:`~mirrorsim.language.describe.best_words`), the first
    combination that resolves being said.

    Returns
    -------
    Description, or None when the lexicon has no word for one of the channels or no spatial
    term, or the understanding does not resolve the phrase to the target unambiguously.
    """
    from mirrorsim.language.describe import (
        Description,
        _plain_phrase,
        _resolves,
        best_words,
        nearest_relation,
        relation_surface,
    )
    from mirrorsim.language.understanding import UnderstandParams

    p = UnderstandParams() if params is None else params
    attrs = frozenset(attributes)
    tg = [c for c in _CHANNELS if TARGET_ATTRIBUTES[c] in attrs]
    lm = None
    lch: list[str] = []
    if RELATION in attrs:
        lm = nearest_landmark(objects, target) if landmark is None else int(landmark)
        if lm is None or not lexicon.spatial:
            return None
        lch = [c for c in _CHANNELS if LANDMARK_ATTRIBUTES[c] in attrs]
    elif not tg:
        return None

    def choices(obj: ObjectFeatures) -> list[dict[str, str]]:
        nearest = {c: w for c, (w, _) in best_words(lexicon, obj, p.synonym_distance).items()}
        likely = likely_words(lexicon, obj)
        return [likely] if likely == nearest else [likely, nearest]

    tail: list[tuple[tuple[str, ...], str | None]] = [((), None)]
    if lm is not None:
        rel, _ = nearest_relation(lexicon, objects, target, lm, p.synonym_distance)
        tail = [
            (
                (
                    *relation_surface(lexicon, rel),
                    *_plain_phrase(lexicon, {c: w[c] for c in lch})[0],
                ),
                rel,
            )
            for w in choices(objects[lm])
            if all(c in w for c in lch)
        ]
    for w in choices(objects[target]):
        if any(c not in w for c in tg):
            continue
        phrase = _plain_phrase(lexicon, {c: w[c] for c in tg})[0]
        for rest, rel in tail:
            words = (*phrase, *rest)
            if _resolves(lexicon, objects, words, target, p):
                return Description(
                    " ".join(words),
                    words,
                    tuple(tg),
                    lm,
                    rel,
                    True,
                    tuple(lch) if lm is not None else (),
                )
    return None


def select_description(
    lexicon: Any,
    selector: ContentSelector,
    objects: Sequence[ObjectFeatures],
    target: int,
    params: Any = None,
    *,
    fallback_params: Any = None,
) -> Selection:
    """The description whose attribute set has the highest expected Dice with people's
    among those the lexicon can say and that resolve to the target (module docstring).

    Parameters
    ----------
    lexicon : Lexicon
    selector : a fitted ContentSelector
    objects, target : the scene and the object to describe
    params : UnderstandParams, optional
        The understanding the phrases must resolve under.
    fallback_params : UnderstandParams, optional
        For :func:`~mirrorsim.language.describe.describe` where no ranked set resolves
        (default ``params``).
    """
    from mirrorsim.language.describe import describe

    for k, (attrs, e) in enumerate(selector.rank(objects, target)):
        d = realise(lexicon, objects, target, attrs, params)
        if d is not None:
            return Selection(d, attribute_set(d), e, k)
    d = describe(lexicon, objects, target, fallback_params if fallback_params else params)
    return Selection(d, attribute_set(d), float("nan"), -1)
