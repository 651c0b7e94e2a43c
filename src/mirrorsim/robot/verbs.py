"""Verbs grounded in the robot's internal models (issue 12 item 4, thesis 4.6's future work).

The partner shows an action on the table and says what it does ("push the red cup",
"point at the blue box", "stop", "come back"); the robot watches with its own learned
models (:func:`mirrorsim.robot.own_models.own_repertoire`: for each object ``reach``, ``push``
and the ``point`` family, which stops at one of :data:`POINT_FRACTIONS` of the way, a latent
the filter infers like the goal; and ``stop`` and ``down``) and the particle filter of
chapter 3. The
**verb channel** of a demonstration (:func:`verb_channel`) is the filter's posterior over
the internal models, summed over the objects (one mass per kind: :data:`KINDS`) and
averaged over each of :data:`PARTS` parts of the frames **from the filter's first
decision** (3.4.1: one model above :data:`DECISION_THRESHOLD` for :data:`DECISION_HOLD`
frames, a family as one model) after the hand has left its start (:data:`LEAVE`), early to
late, as separate dimensions: it carries the order of the models ("take"
is a reach, then a return: :data:`ORDER`), and not the frames before the decision, in which
every model that fits a still or slowly starting hand shares the mass (:func:`mass_channel`
over all the frames was the channel until session 5: "come back", which starts held at the
object, got its reach, and "take"'s early reach was spread over the push and the point of
the same object). The words are learned from these channels with the
multiple-instance learner of chapter 4 (:func:`mirrorsim.language.mil.fit_background` on
the demonstrations without the word, :func:`mirrorsim.language.mil.fit_positive` on those
with it; one instance a bag, as the robot watches one hand; words only ever said together
are one unit, :func:`word_units`): a word means, in each part, the kind whose mean mass
under the word's positive Gaussian exceeds the background's most, by at least :data:`LIFT`
(a family of models where parts differ: "take" is a reach and a return, in that order:
:func:`verb_right`), and
by more than chance: Welch's z of the two means above the one-sided Bonferroni bound at
:data:`ALPHA` over all (word, kind) tests (colour and object words said with a few
demonstrations otherwise pick up a kind by chance).

The partner's actions (:func:`act_path`) are minimum-jerk movements
(:func:`mirrorsim.sim.demonstrator.minimum_jerk_quintic`, the project's demonstrator's
profile) with their own timing and end scatter, replayed on the mocap hand; the robot sees the
hand in the overhead camera image (:mod:`mirrorsim.robot.see`), or, with
``seeing="simulator"``, reads the simulator's mocap position. "Grounded right" compares a verb's
learned family with the kinds the verb names (:data:`VERBS`); this was written by the
engineer who wrote the models, so it shows the channel works, not that it holds for a
partner who shows these verbs in another way.

Why this module is above 600 lines (issue 11): it is one learner, the channel, the word
units, the grounding and the scoring that ``learn_verbs`` and the benchmark's regrade use
together on the same traces; more than a third of it is the docstrings that say what each
rule does and why (what it got wrong before), which a split would not shorten.
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.robot.body import BodyModel

__all__ = [
    "KINDS",
    "VERBS",
    "LIFT",
    "ALPHA",
    "PARTS",
    "DECISION_THRESHOLD",
    "DECISION_HOLD",
    "LEAVE",
    "CHANNELS",
    "channel_of",
    "ORDER",
    "POINT_FRACTIONS",
    "act_path",
    "verb_channel",
    "mass_channel",
    "ground_verbs",
    "verb_right",
    "score_verbs",
    "own_words",
    "learn_verbs",
]

Array = NDArray[np.float64]

#: The kinds of internal model: the verb channel's dimensions.
KINDS = ("reach", "push", "point", "stop", "down")
#: Each verb, how the partner says it (``{}`` the object's words), and the kinds it names.
VERBS: Mapping[str, tuple[str, frozenset[str]]] = {
    "reach": ("reach for the {}", frozenset({"reach"})),
    "take": ("take the {}", frozenset({"reach", "down"})),
    "push": ("push the {}", frozenset({"push"})),
    "point": ("point at the {}", frozenset({"point"})),
    "stop": ("stop", frozenset({"stop"})),
    "come": ("come back", frozenset({"down"})),
}
#: Parts of a demonstration (early, late) whose masses are separate channel dimensions.
PARTS = 2
#: The decision rule (3.4.1) from whose first decision the verb channel averages the frames.
DECISION_THRESHOLD = 0.7
DECISION_HOLD = 5
#: The hand has left its start this many observation noises from where it was first seen.
LEAVE = 3.0
#: Families of models in their order (the kinds named early to late).
ORDER: Mapping[str, tuple[str, ...]] = {"take": ("reach", "down")}
#: The robot's point model is a family (session 6): it stops at one of these fractions of the
#: way from the start to the object, a latent the filter infers with the model as it infers
#: the goal (:func:`mirrorsim.robot.own_models.own_repertoire`); 0.4 alone until session 6.
POINT_FRACTIONS = (0.2, 0.4, 0.6)
#: The lift of a kind's mean mass over the background that puts it in a word's meaning.
LIFT = 0.2
#: Family-wise level of the test that a word's lift is more than chance.
ALPHA = 0.05

_DT = 0.04


def _segment(x0: Array, x1: Array, duration: float, dt: float = _DT) -> Array:
    from mirrorsim.sim.demonstrator import minimum_jerk_quintic

    t = np.arange(int(np.ceil(duration / dt)) + 1) * dt
    return minimum_jerk_quintic(x0, x1, duration, t)


def _hold(x: Array, seconds: float, rng: np.random.Generator, tremor: float = 0.001) -> Array:
    n = max(1, int(round(seconds / _DT)))
    return x + tremor * rng.standard_normal((n, x.size))


def act_path(
    verb: str,
    start: ArrayLike,
    goal: ArrayLike,
    rng: np.random.Generator,
    *,
    push_beyond: float = 0.12,
    point_fraction: float = 0.4,
) -> Array:
    """The partner's hand path (partner frame, m, 25 fps) for one verb of :data:`VERBS`.

    ``reach``: start -> the object (1 cm scatter), hold; ``push``: start -> ``push_beyond``
    past it; ``point``: start -> ``point_fraction`` of the way, hold; ``take``: a reach,
    0.3 s at the object, back to the start; ``stop``: the hand held still for 1.2-1.6 s
    where it is, somewhere between the start and the object (30-70 % of the way, 8 cm to
    one side); ``come`` (back): from the object to the start. Movement times 0.9-1.4 s.

    Returns
    -------
    ndarray, shape (T, 2)
    """
    s = np.asarray(start, dtype=float)
    g = np.asarray(goal, dtype=float) + 0.01 * rng.standard_normal(2)
    dur = float(rng.uniform(0.9, 1.4))
    if verb == "reach":
        return np.vstack([_segment(s, g, dur), _hold(g, 0.3, rng)])
    if verb == "push":
        e = g + push_beyond * (g - s) / np.linalg.norm(g - s)
        return np.vstack([_segment(s, e, dur * 1.2), _hold(e, 0.2, rng)])
    if verb == "point":
        e = s + point_fraction * (g - s)
        return np.vstack([_segment(s, e, dur * 0.7), _hold(e, 0.5, rng)])
    if verb == "take":
        return np.vstack([_segment(s, g, dur), _hold(g, 0.3, rng), _segment(g, s, dur)])
    if verb == "stop":
        d = g - s
        side = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        here = s + rng.uniform(0.3, 0.7) * d + rng.choice([-1.0, 1.0]) * 0.08 * side
        return _hold(here, float(rng.uniform(1.2, 1.6)), rng)
    if verb == "come":
        return np.vstack([_hold(g, 0.2, rng), _segment(g, s, dur)])
    raise ValueError(f"unknown verb {verb!r}; expected one of {tuple(VERBS)}")


def verb_channel(
    rep,
    posterior: Array,
    parts: int = PARTS,
    *,
    z: ArrayLike | None = None,
    threshold: float = DECISION_THRESHOLD,
    hold: int = DECISION_HOLD,
    leave: float = LEAVE,
) -> Array:
    """The posterior summed per kind, averaged over each part of the frames from the decision.

    The frames before the filter's first decision (3.4.1, :func:`mirrorsim.understand.
    decision.decide`: the first frame at which one model has been above ``threshold`` for
    ``hold`` frames) are left out: until then every model that fits a still or slowly
    starting hand shares the mass, so those frames say where the hand started, not what it
    did ("come back" starts held at the object, and its reach mass there was lifted over the
    other verbs'; "take"'s early reach was spread over the push and the point of the same
    object). With the observations ``z``, the decision is the first one made after the
    hand has left where it was first seen (``leave`` times the repertoire's observation
    noise away): every move starts there, and there ``down``, whose goal it is, and ``stop``
    explain the still hand alike, so a decision on ``down`` before the hand moves is a
    decision on the start every move shares, not on the move (a hand that never leaves its
    start is taken from its first decision). The models of a family (:data:`POINT_FRACTIONS`'
    points of one object, ``"<id>/point@<fraction>"``) decide together, as one model whose
    latent the filter infers. The frames from the decision on are cut into ``parts`` equal
    parts (early to late), and the channel is each part's mean mass of each kind of
    :data:`KINDS`, part after part: it carries the order of the models ("take" is a reach,
    then a return). All the frames (from the hand's leaving) are used when the filter never
    decides.

    Parameters
    ----------
    rep : Repertoire
        Its ``action`` names each model's kind, its ``labels`` (optional) the families, its
        ``sigma_o`` (optional, 0.01 m otherwise) the observation noise.
    posterior : ndarray, shape (T, M)
        The filter's posterior over the models, one row a frame (T >= ``parts``).
    parts : int
    z : array_like, shape (T, 2), optional
        The observed hand (partner frame, m; NaN rows where it was lost).
    threshold, hold : float, int
        The decision rule (0.7 and 5 frames in the thesis).
    leave : float
        How far from where it was first seen the hand has left its start, in observation
        noises.

    Returns
    -------
    ndarray, shape (parts * len(KINDS),)
        ``[part 0: reach, push, point, stop, down, part 1: reach, ...]``.
    """
    from mirrorsim.understand.decision import decide

    post = np.asarray(posterior, dtype=float)
    if post.ndim != 2 or post.shape[0] < parts or post.shape[1] != len(rep.action):
        raise ValueError(
            f"verb_channel needs a posterior of shape (T >= {parts}, M = {len(rep.action)}), "
            f"found {post.shape}"
        )
    groups = _families(rep)
    fam = np.stack([post[:, g].sum(axis=1) for g in groups.values()], axis=1)
    t = np.arange(post.shape[0]) * _DT
    moved = 0
    if z is not None:
        zz = np.asarray(z, dtype=float)
        if zz.shape != (post.shape[0], 2):
            raise ValueError(
                f"verb_channel: z must be of shape ({post.shape[0]}, 2) like the posterior's "
                f"frames, found {zz.shape}"
            )
        seen = np.flatnonzero(np.isfinite(zz).all(axis=1))
        if seen.size:
            away = np.linalg.norm(zz[seen] - zz[seen[0]], axis=1)
            out = seen[away > leave * float(getattr(rep, "sigma_o", 0.01))]
            moved = int(out[0]) if out.size else 0
    d = decide(fam[moved:], t[moved:], list(groups), threshold=threshold, hold=hold)
    first = moved if d is None else moved + d.frame
    return mass_channel(rep, post[min(first, post.shape[0] - parts) :], parts)


def _families(rep) -> dict[str, list[int]]:
    """The models of each family (``"cup/point@0.40"`` is of ``"cup/point"``), in order.

    A repertoire without ``labels`` (a trace of session 5) has one model a family.
    """
    labels = getattr(rep, "labels", None) or [f"{i}:{a}" for i, a in enumerate(rep.action)]
    out: dict[str, list[int]] = {}
    for i, lab in enumerate(labels):
        out.setdefault(lab.split("@")[0], []).append(i)
    return out


def mass_channel(rep, posterior: Array, parts: int = 2) -> Array:
    """The posterior over internal models summed per kind, averaged over each part in order.

    The channel of :func:`learn_verbs` until session 5 (``channel="mass"``: all frames),
    and :func:`verb_channel`'s on the frames from the filter's decision: the frames are cut
    into ``parts`` equal parts (early to late) and each part's mean mass of each kind of
    :data:`KINDS` is a dimension, part after part.

    Parameters
    ----------
    rep : Repertoire
        Its ``action`` names each model's kind.
    posterior : ndarray, shape (T, M)
        One row a frame (T >= ``parts``).
    parts : int

    Returns
    -------
    ndarray, shape (parts * len(KINDS),)
        ``[part 0: reach, push, point, stop, down, part 1: reach, ...]``.
    """
    post = np.asarray(posterior, dtype=float)
    if post.ndim != 2 or post.shape[0] < parts:
        raise ValueError(
            f"mass_channel needs a posterior of shape (T >= {parts}, M), found {post.shape}"
        )
    per_kind = np.stack(
        [post[:, [k for k, a in enumerate(rep.action) if a == kind]].sum(axis=1) for kind in KINDS],
        axis=1,
    )
    out: Array = np.concatenate([p.mean(axis=0) for p in np.array_split(per_kind, parts)])
    return out


#: The verb channels of :func:`learn_verbs`: the function and what it is.
CHANNELS = {
    "decided": (
        verb_channel,
        "the filter's posterior over the robot's own models, summed per kind and averaged "
        f"over each of {PARTS} parts of the frames from its first decision "
        f"({DECISION_THRESHOLD} for {DECISION_HOLD} frames; a point family deciding as one) "
        f"after the hand has left its start ({LEAVE:g} observation noises), early to late",
    ),
    "mass": (
        mass_channel,
        "the filter's posterior over the robot's own models, summed per kind and averaged "
        "over each of 2 parts of all the frames, early to late",
    ),
}


def channel_of(channel: str, rep, posterior: Array, z: ArrayLike | None = None) -> Array:
    """The verb channel ``channel`` of :data:`CHANNELS` of one demonstration.

    Parameters
    ----------
    channel : {"decided", "mass"}
    rep : Repertoire
        Or anything with its ``action`` (and ``labels``, ``sigma_o``).
    posterior : ndarray, shape (T, M)
    z : array_like, shape (T, 2), optional
        The observed hand: the decided channel starts after the hand has left its start.

    Returns
    -------
    ndarray, shape (PARTS * len(KINDS),)
    """
    if channel not in CHANNELS:
        raise ValueError(f"channel must be one of {tuple(CHANNELS)}, found {channel!r}")
    if channel == "decided":
        return verb_channel(rep, posterior, z=z)
    return CHANNELS[channel][0](rep, posterior)


def word_units(utterances: Sequence[str]) -> list[list[str]]:
    """Each utterance's words, the words that are only ever said together joined as one unit.

    Two words are one unit ("pick up", "hold still") where the evidence says so: every time
    the first is said the second follows, the second is never said without the first before
    it, and the pair is said at least twice. The most frequent such pair is joined first, and
    so on until none is left (a unit can grow: "i'm going").

    Parameters
    ----------
    utterances : sequence of str
        Words separated by spaces.

    Returns
    -------
    list of list of str
        One list of units an utterance (``["now", "i", "pick up", "the", "cup"]``).
    """
    words = [u.split() for u in utterances]
    while True:
        said = Counter(w for ws in words for w in ws)
        pairs = Counter(p for ws in words for p in zip(ws, ws[1:], strict=False))
        joint = [
            (n, p)
            for p, n in pairs.items()
            if p[0] != p[1] and n >= 2 and said[p[0]] == n == said[p[1]]
        ]
        if not joint:
            return words
        a, b = max(joint)[1]
        for k, ws in enumerate(words):
            out: list[str] = []
            for w in ws:
                if out and out[-1] == a and w == b:
                    out[-1] = f"{a} {b}"
                else:
                    out.append(w)
            words[k] = out


def ground_verbs(
    utterances: Sequence[str],
    channels: ArrayLike,
    *,
    lift: float = LIFT,
    alpha: float = ALPHA,
    units: bool = True,
    one_per_part: bool = True,
) -> dict[str, dict[str, Any]]:
    """What each word means on the verb channel (multiple-instance learner, one instance a bag).

    Parameters
    ----------
    utterances : sequence of str, length n
    channels : array_like, shape (n, parts * 5)
        :func:`verb_channel` of each demonstration (``parts`` parts of :data:`KINDS`, early
        to late).
    lift : float
        The positive mean must exceed the background mean by this much for a kind to be in
        the word's meaning.
    alpha : float
        Family-wise level of the one-sided Welch z test of that lift (Bonferroni).
    units : bool
        Learn the words said only together as one unit (:func:`word_units`: "pick up"), not
        each of them (until session 6).
    one_per_part : bool
        In each part, only the kind most lifted (of those that pass both tests) is in the
        meaning: the filter follows one model at a time, and two kinds lifted in one part are
        models that share its frames (Ines's push starts with a reach to the near side, which
        the own reach explains as well as the push), not a family (a family's kinds come in
        different parts: "take" is a reach, then a return). Until session 6 every kind lifted.

    Returns
    -------
    dict
        For each word (or unit) said at least twice and not in every utterance: ``kinds`` (its
        meaning, the kinds of every part, possibly empty: no verb), ``sequence`` (the kinds
        of each part, early to late), ``lifted`` (every kind that passed both tests, part by
        part), ``positive`` and ``background`` (the means per channel
        dimension), ``z`` (the tests' statistics) and ``z_bound``.
    """
    from scipy.stats import norm

    from mirrorsim.language.mil import fit_background, fit_positive, pad_bags

    X = np.asarray(channels, dtype=float)
    if X.ndim != 2 or X.shape[1] % len(KINDS) or X.shape[0] != len(utterances):
        raise ValueError(
            f"channels must be (n utterances = {len(utterances)}, parts * {len(KINDS)}), "
            f"found {X.shape}"
        )
    parts = X.shape[1] // len(KINDS)
    words = word_units(utterances) if units else [u.split() for u in utterances]
    vocab = sorted({w for ws in words for w in ws})
    tested = [w for w in vocab if 2 <= sum(w in ws for ws in words) < len(words)]
    bound = float(norm.isf(alpha / max(1, len(tested) * X.shape[1])))
    out: dict[str, dict[str, Any]] = {}
    for w in tested:
        pos = [X[i][None] for i, ws in enumerate(words) if w in ws]
        neg = [X[i][None] for i, ws in enumerate(words) if w not in ws]
        background = fit_background(neg, covariance_type="diag", reg_covar=1e-4)
        fit = fit_positive(pad_bags(pos), background, covariance_type="diag", reg_covar=1e-4)
        mp, mn = np.asarray(fit.positive.mean), np.asarray(background.mean)
        vp, vn = np.diag(fit.positive.cov), np.diag(background.cov)
        z = (mp - mn) / np.sqrt(vp / len(pos) + vn / len(neg))
        keep = np.flatnonzero((mp - mn >= lift) & (z >= bound))
        lifted = [
            sorted(KINDS[k % len(KINDS)] for k in keep if k // len(KINDS) == p)
            for p in range(parts)
        ]
        seq = lifted
        if one_per_part:  # the kind most lifted in each part: one model at a time
            gain = mp - mn
            seq = []
            for p in range(parts):
                ks = [int(k) for k in keep if k // len(KINDS) == p]
                seq.append([KINDS[max(ks, key=lambda k: gain[k]) % len(KINDS)]] if ks else [])
        out[w] = {
            "kinds": sorted({k for part in seq for k in part}),
            "sequence": seq,
            "lifted": lifted,
            "positive": [round(float(v), 3) for v in mp],
            "background": [round(float(v), 3) for v in mn],
            "z": [round(float(v), 2) for v in z],
            "z_bound": round(bound, 2),
        }
    return out


def verb_right(verb: str, meaning: Mapping[str, Any] | None) -> bool:
    """Whether a learned meaning (:func:`ground_verbs`) is the one ``verb`` names.

    Its kinds are the ones :data:`VERBS` names; for a family in :data:`ORDER` each kind is
    also first lifted in a later part than the one before it ("take": the reach before the
    return).
    """
    if not meaning:
        return False
    if set(meaning["kinds"]) != set(VERBS[verb][1]):
        return False
    order = ORDER.get(verb)
    if order is None:
        return True
    seq = meaning["sequence"]
    first = [min(p for p, part in enumerate(seq) if k in part) for k in order]
    return all(a < b for a, b in zip(first, first[1:], strict=False))


def score_verbs(
    meanings: Mapping[str, Mapping[str, Any]], verb_words: Mapping[str, Sequence[str]] | None = None
) -> dict[str, dict[str, Any]]:
    """Each verb of :data:`VERBS` against the meanings learned (:func:`ground_verbs`).

    Parameters
    ----------
    meanings : mapping
        Word -> learned meaning.
    verb_words : mapping of str to sequence of str, optional
        A partner's ``VERB_WORDS``: each verb is then scored through its own words
        (:func:`own_words`): right when at least one of them is learned right
        (:func:`verb_right`) and none is learned as another meaning. Without it, the verb's
        own word (the key of :data:`VERBS`) is scored. A unit of words (:func:`word_units`:
        "pick up", "point at") is one of a verb's words when one of its words is and none is
        another verb's.

    Returns
    -------
    dict
        For each verb: ``names``, ``order``, ``learned``, ``right`` (and ``words`` with
        ``verb_words``; ``word`` and ``sequence`` without).
    """
    own = own_words(verb_words) if verb_words is not None else None
    verbs: dict[str, dict[str, Any]] = {}
    for verb, (_phrase, names) in VERBS.items():
        base = {"names": sorted(names), "order": list(ORDER.get(verb, ()))}
        if own is None:
            key = (
                verb if verb in meanings else next((w for w in meanings if verb in w.split()), verb)
            )
            m = meanings.get(key)
            verbs[verb] = base | {
                "word": key,
                "learned": m["kinds"] if m else [],
                "sequence": m["sequence"] if m else [],
                "right": verb_right(verb, m),
            }
            continue
        others = {w for u in VERBS if u != verb for w in own[u]}
        said = {
            w: meanings[w]
            for w in sorted(meanings)
            if set(w.split()) & set(own[verb]) and not set(w.split()) & others
        }
        right = [w for w, mw in said.items() if verb_right(verb, mw)]
        wrong = [w for w, mw in said.items() if mw["kinds"] and w not in right]
        verbs[verb] = base | {
            "words": {
                w: {"kinds": mw["kinds"], "sequence": mw["sequence"]} for w, mw in said.items()
            },
            "learned": sorted({k for w in right for k in said[w]["kinds"]}),
            "right": bool(right) and not wrong,
        }
    return verbs


def _tokens(utterance: str) -> list[str]:
    """Lower-case words of an utterance, punctuation dropped ("Okay, grab it." -> okay grab it)."""
    return re.findall(r"[a-z']+", utterance.lower())


def own_words(verb_words: Mapping[str, Sequence[str]]) -> dict[str, list[str]]:
    """For each verb, the words its phrases use and no other verb's phrases do.

    Parameters
    ----------
    verb_words : mapping of str to sequence of str
        A partner's ``VERB_WORDS`` (each verb of :data:`VERBS` to its phrases).

    Returns
    -------
    dict of str to list of str
        ``{"take": ["fetch", "grab", "pick", "take", "up"], ...}``; a word two verbs share
        ("go" in "go to" and "go back") belongs to neither.
    """
    missing = [v for v in VERBS if v not in verb_words]
    if missing:
        raise ValueError(f"VERB_WORDS has no phrases for {missing}")
    toks = {v: {w for p in verb_words[v] for w in _tokens(p)} for v in VERBS}
    return {
        v: sorted(ws - set().union(*(toks[u] for u in VERBS if u != v))) for v, ws in toks.items()
    }


def learn_verbs(
    body: BodyModel,
    rng: np.random.Generator,
    *,
    per_verb: int = 4,
    n_particles: int = 500,
    seeing: str = "camera",
    partner: ModuleType | None = None,
    channel: str = "decided",
    point_fractions: float | Sequence[float] = POINT_FRACTIONS,
) -> dict[str, Any]:
    """The partner shows every verb ``per_verb`` times on fresh tables; the robot grounds them.

    Parameters
    ----------
    body : BodyModel
        The robot's learned body.
    rng : numpy.random.Generator
        Tables, the partner's paths, noise and the filter's draws.
    per_verb, n_particles : int
    seeing : {"camera", "simulator"}
        How the robot observes the partner's hand
        (:func:`mirrorsim.robot.partner_motion.observe_partner`): seen in the overhead image (a lost
        frame is a prediction-only step; the filter starts where the hand is first seen; a
        demonstration in which it is never seen is left out), or read from the simulator
        with 4 mm noise.
    partner : module, optional
        A verbs partner of :mod:`mirrorsim.robot.partners` (``demonstrate``, ``VERB_WORDS``)
        instead of the project's own (:func:`act_path` and the phrases of :data:`VERBS`): its
        paths and its words. A verb is then scored through the partner's ``VERB_WORDS``
        (:func:`own_words`): grounded right when at least one of the words it alone uses for
        that verb is learned right and none of them is learned as another meaning.
    channel : {"decided", "mass"}
        The verb channel: the masses from the filter's first decision on
        (:func:`verb_channel`), or those of all the frames (:func:`mass_channel`, the
        channel until session 5).
    point_fractions : float or sequence of float
        Where the robot's point model stops (fractions of the way to the object): a family by
        default (:data:`POINT_FRACTIONS`); 0.4 is the one point model of session 5.

    Returns
    -------
    dict
        ``verbs`` (for each verb: the kinds it names, the learned kinds, right or not; with
        a ``partner`` also ``words``, its own words' meanings),
        ``grounded_right`` (how many of the six), ``words`` (every word's learned meaning),
        ``demonstrations``, ``seeing`` (frames, lost, mean error in cm, demonstrations left
        out), ``seconds``.
    """
    from mirrorsim.robot.own_models import own_repertoire
    from mirrorsim.robot.partner_motion import _scene, observe_partner, partner_table
    from mirrorsim.sim.table_world import TableWorld, WorldSpec
    from mirrorsim.understand.filter import FilterConfig, recognize

    if per_verb < 2:
        raise ValueError(f"learn_verbs needs per_verb >= 2, found {per_verb}")
    if channel not in CHANNELS:
        raise ValueError(
            f"learn_verbs: channel must be one of {tuple(CHANNELS)}, found {channel!r}"
        )
    spec = WorldSpec()
    utterances, channels, traces = [], [], []
    n_frames = n_lost = 0
    errors: list[Array] = []
    left_out: list[str] = []
    c0 = time.process_time()
    order = [v for _ in range(per_verb) for v in VERBS]
    for verb in order:
        objs, start = partner_table(spec, rng, 3)
        world = TableWorld(objs, spec)
        scene = _scene(objs, world, start)
        k = int(rng.integers(len(objs)))
        tgt = scene.targets[k]
        if partner is None:
            path = act_path(verb, start, tgt.position, rng)
            words = VERBS[verb][0].format(f"{objs[k].colour} {objs[k].shape}")
        else:
            table = [
                {"position": [float(v) for v in t.position], "colour": o.colour}
                | {"shape": o.shape, "size": o.size}
                for o, t in zip(objs, scene.targets, strict=True)
            ]
            path, said = partner.demonstrate(verb, start, table, k, rng)
            words = " ".join(_tokens(said))
        z, err, lost = observe_partner(world, path, rng, 0.004, seeing)
        world.close()
        n_frames += len(z)
        n_lost += len(lost)
        errors.append(err[np.isfinite(err)])
        seen = np.flatnonzero(np.isfinite(z).all(axis=1))
        if seen.size == 0:
            left_out.append(f"{verb}: the hand never seen ({lost[0] if lost else ''})")
            continue
        goals = [(t.id, t.position) for t in scene.targets]
        rep = own_repertoire(
            body,
            goals,
            start,
            spec.chain,
            kinds=("reach", "push", "point"),
            x0=z[seen[0]],
            point_fraction=point_fractions,
        )
        t = np.arange(len(z)) * _DT
        res = recognize(rep, z, t, FilterConfig(n_particles=n_particles), rng=rng)
        utterances.append(words)
        channels.append(channel_of(channel, rep, res.posterior, z))
        traces.append(
            {
                "verb": verb,
                "words": words,
                "action": list(rep.action),
                "labels": list(rep.labels),
                "posterior": np.round(res.posterior, 3).tolist(),
                "z": np.round(z, 4).tolist(),
            }
        )
    meanings = ground_verbs(utterances, channels)
    verbs = score_verbs(meanings, partner.VERB_WORDS if partner is not None else None)
    return {
        "verbs": verbs,
        "grounded_right": sum(v["right"] for v in verbs.values()),
        "of": len(VERBS),
        "words": meanings,
        "demonstrations": len(utterances),
        "traces": traces,
        "partner": "the project's (act_path)" if partner is None else partner.NAME,
        "seeing": {
            "mode": seeing,
            "frames": n_frames,
            "lost": n_lost,
            "error_cm": round(100 * float(np.concatenate(errors).mean()), 3)
            if sum(e.size for e in errors)
            else None,
            "left_out": left_out,
        },
        "channel": CHANNELS[channel][1],
        "seconds": {"cpu": round(time.process_time() - c0, 2)},
    }
