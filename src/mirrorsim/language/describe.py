"""Describing an object with a learned lexicon (thesis 4.3.5), sensitive to the scene.

The thesis generates a description as "the most likely path of words (in the main FSA)
that produces a given observation", by "a modified Viterbi-like algorithm" that "seeks the
sequence of words that minimizes the fitting function for that object, and follows the
syntactic rules implicitly encoded in the FSA", stopping by "acquired ending probability".
:func:`describe` does that, and makes the description single the target out:

1. **Words**: for each grounded channel, the category (synonyms merged, see
   :func:`~mirrorsim.language.understanding.categories`) whose Gaussian is nearest to the
   target's features (least Mahalanobis distance ``d_c``: the fitting function's term).
2. **Path** (:func:`phrase_path`): for a set ``S`` of channels, the most probable class
   sequence of the automaton that visits each class of ``S`` once and no other grounded
   class, with ungrounded classes as fillers: a Viterbi recursion over states
   ``(class, channels used)`` with log start, log transition and, at the end, the log
   ending probability, so the length of the phrase is the automaton's. Ungrounded slots
   are said with the ungrounded state's most emitted word ("the") first and, after a
   grounded word, a pronoun ("one" or "object", where the lexicon knows one).
3. **Scene**: the sets ``S`` are tried most likely first, by the joint log probability of
   the path and of the target's features: ``log P(classes) + sum_c [log N(f_c | word_c) -
   log N(f_c | background_c)]``, a channel left unsaid being explained by the background
   (``order="short"``: fewest words first, then path probability minus the fitting
   function); the first whose phrase the understanding
   (:func:`~mirrorsim.language.understanding.understand`) resolves to the target,
   unambiguously, is the description. An automaton learned from people's phrases makes
   "the red circle" more likely than "the circle", so the descriptions are as specific
   as the people's were, but never less than the scene needs.
4. **Spatial clause**: when no set of attributes singles the target out, a landmark is
   added: for each other object (most distinctive first) its own shortest unique phrase,
   the spatial category that best fits ``v(target, landmark)`` and the shortest target
   phrase that makes the whole clause resolve to the target.

If nothing resolves, the most complete description is returned with ``resolved=False``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.gaussian import logpdf
from mirrorsim.language.features import ObjectFeatures, spatial_features
from mirrorsim.language.understanding import (
    UnderstandParams,
    _channel_order,
    _fast,
    distances,
    understand,
)

__all__ = [
    "Description",
    "best_words",
    "phrase_path",
    "describe",
    "relation_surface",
    "nearest_relation",
]

_UNGROUNDED = "ungrounded"


class Description(NamedTuple):
    """A generated description.

    Attributes
    ----------
    text : str
    words : tuple of str
    channels : tuple of str
        The target's channels it names ("colour", "shape", ...).
    landmark : int or None
        The landmark of a spatial clause.
    relation : str or None
        The spatial category used.
    resolved : bool
        Whether the understanding resolves it to the target unambiguously.
    landmark_channels : tuple of str
        The landmark's channels the clause names.
    """

    text: str
    words: tuple[str, ...]
    channels: tuple[str, ...]
    landmark: int | None = None
    relation: str | None = None
    resolved: bool = False
    landmark_channels: tuple[str, ...] = ()


def best_words(lexicon: Any, obj: ObjectFeatures, synonym_distance: float = 1.0):
    """Per grounded channel, the nearest category word and its Mahalanobis distance.

    Returns
    -------
    dict channel -> (word, distance)
    """
    cat = _fast(lexicon, synonym_distance).cats
    out: dict[str, tuple[str, float]] = {}
    for w, it in lexicon.items.items():
        if cat.get(w, w) != w or it.channel not in obj.channels:
            continue  # only a category's representative word is said
        d = float(distances(lexicon, w, obj.channels[it.channel])[0])
        if it.channel not in out or d < out[it.channel][1]:
            out[it.channel] = (w, d)
    return out


def _log(p: float) -> float:
    return math.log(p) if p > 0 else -math.inf


def phrase_path(
    lexicon: Any, channels: Sequence[str], max_fillers: int = 2
) -> tuple[tuple[str, ...], float]:
    """The most probable automaton path through exactly these grounded classes (Viterbi).

    Parameters
    ----------
    lexicon : Lexicon
    channels : the grounded classes to visit, each once (any order the automaton allows)
    max_fillers : most ungrounded slots

    Returns
    -------
    (classes, log probability)
        ``((), -inf)`` when the automaton has no such path.
    """
    aut = lexicon.automaton
    need = frozenset(channels)
    grounded = set(aut.grounded)
    # state: (class, used grounded, fillers used) -> (log prob, path)
    frontier: dict[tuple[str, frozenset[str], int], tuple[float, tuple[str, ...]]] = {}
    for c, p in aut.start.items():
        if c in grounded and c not in need:
            continue
        key = (c, frozenset([c]) & need, int(c not in grounded))
        if key[2] <= max_fillers:
            frontier[key] = (_log(p), (c,))
    best: tuple[float, tuple[str, ...]] = (-math.inf, ())
    for _ in range(len(need) + max_fillers):
        nxt: dict[tuple[str, frozenset[str], int], tuple[float, tuple[str, ...]]] = {}
        for (c, used, fill), (lp, path) in frontier.items():
            if used == need and c in aut.end:
                total = lp + _log(aut.end[c])
                if total > best[0]:
                    best = (total, path)
            for b, p in aut.transitions.get(c, {}).items():
                if b in grounded and (b not in need or b in used):
                    continue
                key = (b, used | ({b} & need), fill + int(b not in grounded))
                if key[2] > max_fillers:
                    continue
                cand = lp + _log(p)
                if key not in nxt or cand > nxt[key][0]:
                    nxt[key] = (cand, (*path, b))
        frontier = nxt
    for (c, used, _), (lp, path) in frontier.items():
        if used == need and c in aut.end and lp + _log(aut.end[c]) > best[0]:
            best = (lp + _log(aut.end[c]), path)
    return best[1], best[0]


def _filler_words(lexicon: Any) -> tuple[str, str | None]:
    """(determiner, pronoun): the ungrounded state's most emitted word, and "one"/"object"."""
    hmm = getattr(lexicon, "hmm", {}) or {}
    ung = set(lexicon.ungrounded)
    det = "the" if "the" in ung else (sorted(ung)[0] if ung else "the")
    try:
        k = list(hmm["classes"]).index(_UNGROUNDED)
        emit = np.asarray(hmm["emit"], dtype=float)[k]
        vocab = list(hmm["vocabulary"])
        ranked = [vocab[i] for i in np.argsort(-emit) if vocab[i] in ung]
        if ranked:
            det = ranked[0]
    except (KeyError, ValueError, IndexError, TypeError):
        pass
    pron = next((w for w in ("one", "object") if w in ung), None)
    return det, pron


def _say(lexicon: Any, classes: Sequence[str], words: dict[str, str]) -> tuple[str, ...]:
    det, pron = _filler_words(lexicon)
    out: list[str] = []
    for i, c in enumerate(classes):
        if c in words:
            out.append(words[c])
        elif i == 0 or all(classes[j] not in words for j in range(i)):
            if not out or out[-1] != det:
                out.append(det)
        elif pron is not None and out[-1] != pron:
            out.append(pron)
    return tuple(out)


def _plain_phrase(lexicon: Any, words: dict[str, str]) -> tuple[tuple[str, ...], float]:
    """The phrase of these channel words along the best path (word order of the channels
    if the automaton has no path)."""
    classes, lp = phrase_path(lexicon, list(words))
    if classes and words:
        return _say(lexicon, classes, words), lp
    det, pron = _filler_words(lexicon)
    order = [c for c in _channel_order(lexicon) if c in words]
    body = tuple(words[c] for c in order)
    return (det, *body) if body else (det, pron or "object"), -1e6


def relation_surface(lexicon: Any, word: str) -> tuple[str, ...]:
    """How to say a spatial word: "left of" for a horizontal direction when the lexicon knows
    "of" from its relation phrases, otherwise the word alone ("above")."""
    term = lexicon.spatial[word]
    horizontal = abs(float(term.mean[0])) > abs(float(term.mean[1]))
    knows_of = "of" in (getattr(lexicon, "spatial_distances", {}) or {})
    return (word, "of") if horizontal and knows_of else (word,)


def _gain(lexicon: Any, word: str, obj: ObjectFeatures) -> float:
    """``log N(f | word) - log N(f | word's background)``: how much better the word explains
    the object's feature in its channel than the background does (the word's emission)."""
    it = lexicon.items[word]
    f = np.asarray(obj.channels[it.channel], dtype=float)
    return float(logpdf(f, it.mean, it.cov) - logpdf(f, it.background_mean, it.background_cov))


def _fitting(lexicon: Any, obj: ObjectFeatures, best: dict[str, tuple[str, float]]):
    """The channels whose nearest word explains the object better than its background does
    (:func:`_gain` > 0): a word is not said of an object it does not fit ("huge" of a tiny
    object, when the lexicon grounds no other size word)."""
    return {c: wd for c, wd in best.items() if _gain(lexicon, wd[0], obj) > 0}


def _subsets(
    chans: Sequence[str],
    best: dict[str, tuple[str, float]],
    lexicon: Any,
    order: str,
    obj: ObjectFeatures,
):
    """Channel sets with their phrase, in the order they are tried.

    ``"likely"``: by the joint log probability of the path and the observation, ``log
    P(classes) + sum_c [log N(f_c | word_c) - log N(f_c | background_c)]`` (a channel left
    unsaid is explained by the background), most likely first. ``"short"``: fewest words
    first, then by ``log P(classes) - sum_c d_c`` (the fitting function).
    """
    gain = {c: _gain(lexicon, best[c][0], obj) for c in chans} if order == "likely" else {}
    rows = []
    for k in range(0, len(chans) + 1):
        for sub in itertools.combinations(chans, k):
            words = {c: best[c][0] for c in sub}
            phrase, lp = _plain_phrase(lexicon, words)
            if order == "likely":
                rows.append((0, -(lp + sum(gain[c] for c in sub)), sub, phrase))
            else:
                rows.append((k, -(lp - sum(best[c][1] for c in sub)), sub, phrase))
    rows.sort(key=lambda r: (r[0], r[1]))
    return [(sub, phrase) for _, _, sub, phrase in rows]


def nearest_relation(
    lexicon: Any,
    objects: Sequence[ObjectFeatures],
    target: int,
    landmark: int,
    synonym_distance: float = 1.0,
) -> tuple[str, float]:
    """The spatial category that best fits ``v(target, landmark)`` and its Mahalanobis
    distance (a category is said by its representative word)."""
    cat = _fast(lexicon, synonym_distance).cats
    v = spatial_features(objects[target], objects[landmark])
    dists = {
        r: float(distances(lexicon, r, v)[0]) for r in {cat.get(w, w) for w in lexicon.spatial}
    }
    rel = min(sorted(dists), key=dists.get)
    return rel, dists[rel]


def _resolves(lexicon, objects, words, target, params) -> bool:
    it = understand(lexicon, objects, words, None, params)
    return it.referent == target and not it.ambiguous and not it.error


def describe(
    lexicon: Any,
    objects: Sequence[ObjectFeatures],
    target: int,
    params: UnderstandParams | None = None,
    *,
    spatial: bool = True,
    order: str = "likely",
) -> Description:
    """Describe object ``target`` so that it is singled out among ``objects`` (4.3.5).

    Parameters
    ----------
    lexicon : Lexicon
    objects : sequence of ObjectFeatures
    target : int
        Index of the object to describe.
    params : UnderstandParams, optional
        The understanding used to check that the description resolves.
    spatial : bool
        Allow a spatial clause with a landmark when no attribute set suffices.
    order : {"likely", "short"}
        Try the phrases most probable first (the automaton's path probability times the
        likelihood ratio of each word for the target's features: the thesis's "most likely
        path of words that produces a given observation", which names what fits well, as
        people do) or fewest words first (the briefest description).

    Returns
    -------
    Description

    Raises
    ------
    ValueError
        If ``target`` is not an index into ``objects``.
    """
    n = len(objects)
    if not 0 <= int(target) < n:
        raise ValueError(f"target: expected an object index in [0, {n}), found {target}")
    if order not in ("likely", "short"):
        raise ValueError(f"order: expected 'likely' or 'short', found {order!r}")
    p = UnderstandParams() if params is None else params
    best = _fitting(
        lexicon, objects[target], best_words(lexicon, objects[target], p.synonym_distance)
    )
    chans = [c for c in _channel_order(lexicon) if c in best]
    subsets = _subsets(chans, best, lexicon, order, objects[target])
    for sub, phrase in subsets:
        if sub and _resolves(lexicon, objects, phrase, target, p):
            return Description(" ".join(phrase), phrase, tuple(sub), None, None, True)
    full_sub, full = next((s, ph) for s, ph in subsets if len(s) == len(chans))
    if not spatial or n < 2 or not lexicon.spatial:
        return Description(" ".join(full), full, tuple(full_sub), None, None, False)
    tries = []
    for b in range(n):
        if b == target:
            continue
        rel, dist = nearest_relation(lexicon, objects, target, b, p.synonym_distance)
        bbest = _fitting(lexicon, objects[b], best_words(lexicon, objects[b], p.synonym_distance))
        bchans = [c for c in _channel_order(lexicon) if c in bbest]
        lm_phrase = None
        for sub, phrase in _subsets(bchans, bbest, lexicon, order, objects[b]):
            if sub and _resolves(lexicon, objects, phrase, b, p):
                lm_phrase = (phrase, sub)
                break
        tries.append((lm_phrase is None, dist, b, rel, lm_phrase))
    tries.sort(key=lambda t: (t[0], t[1]))
    for _, _, b, rel, lm in tries:
        if lm is None:
            bbest = _fitting(
                lexicon, objects[b], best_words(lexicon, objects[b], p.synonym_distance)
            )
            lm = (_plain_phrase(lexicon, {c: w for c, (w, _) in bbest.items()})[0], tuple(bbest))
        lm_phrase, lm_sub = lm
        for sub, phrase in subsets:
            words = (*phrase, *relation_surface(lexicon, rel), *lm_phrase)
            if _resolves(lexicon, objects, words, target, p):
                return Description(" ".join(words), words, tuple(sub), b, rel, True, tuple(lm_sub))
    return Description(" ".join(full), full, tuple(full_sub), None, None, False)
