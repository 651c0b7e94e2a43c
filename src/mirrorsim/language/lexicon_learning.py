"""The learner that builds a :class:`~mirrorsim.language.lexicon.Lexicon` (thesis 4.3), as stages.

:func:`learn_lexicon` runs the whole of 4.3 on a :class:`~mirrorsim.language.features.Corpus`,
one named function a stage:

1. **Gather samples** (:func:`_gather_samples`): the samples with at least one word and one
   object; the others are counted by reason. Features are standardised per channel
   (:func:`_banks`; every Bhattacharyya distance and Mahalanobis distance is invariant to
   it) and the Gaussians are stored in the corpus's units.
2. **Round 1** (all samples): multiple-instance learning per word and channel
   (:mod:`~mirrorsim.language.mil`, :func:`fit_word_models`) and the Bhattacharyya
   bootstrap association (:mod:`~mirrorsim.language.association`, :func:`_first_classes`).
3. **Decide simple or complex** (:func:`_decide_complex`): a sample is *complex* (it names
   two objects) when a grounded class (a word's round-1 channel, relative to the channels'
   scales: ``first_scale``) occurs twice in it, or when no single object fits all its
   grounded words (some word's likelihood ratio is negative on the best-fitting,
   salience-weighted object). The thesis learns the first phase from simple utterances
   only; its teacher labelled them, ours does not tell the learner, so the learner decides.
4. **Round 2** (simple samples, :func:`_round_two`): MIL and bootstrap again, the referent
   of each sample by the fitting function, then the HMM of Fig. 4.5 trained by the modified
   Baum-Welch, which gives each word its final class (Fig. 4.6 b). Then once more with
   *contrast* backgrounds: the negative bags of a category word in a channel are the samples
   that name another category of that channel (4.3.1's "carefully selected" negative bags,
   found with the classes just learned).
5. **Refine** (:func:`_refine`): the simple / complex decision again with the round-2
   classes (step 3, adding complex samples only) and round 2 relearned.
6. **Lexical items and syntax** (:func:`_lexical_items`): a Gaussian per grounded word in
   its channel, the function words, and the automaton over classes from the trained HMM
   (:mod:`~mirrorsim.language.syntax`).
7. **Spatial terms** (:func:`_spatial_terms`): complex samples are cut into object phrases
   and a relation phrase; the focal objects are found by the fitting function and the
   relation words learned over ``(v_x, v_y)`` in phrase order
   (:mod:`~mirrorsim.language.spatial`).
8. **Assemble** (:func:`_assemble`, :func:`_report`): the :class:`Lexicon` and, on request,
   the :class:`LearnReport` diagnostics.

Why one module above 600 lines: the stages share the padded banks (:class:`_Bank`), the
per-word models (:class:`WordModels`) and the cached scores (:class:`_Scores`); split further,
every stage would import the private helpers of another.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.gaussian import Moment, bhattacharyya_distance, bhattacharyya_error_bound, logdet
from mirrorsim.language.association import (
    UNGROUNDED,
    baum_welch,
    bhattacharyya_matrix,
    bootstrap_classes,
    initial_hmm,
    word_class_posteriors,
)
from mirrorsim.language.lexicon import OOV, LexicalItem, Lexicon
from mirrorsim.language.mil import (
    MILFit,
    PaddedBags,
    concentrated,
    fit_positive,
    gaussian_logpdf_padded,
    held_out_lift,
    weighted_gaussian,
)
from mirrorsim.language.spatial import (
    SpatialTerm,
    ground_from_costs,
    learn_spatial_terms,
    split_relation,
)
from mirrorsim.language.syntax import automaton_from_hmm

__all__ = [
    "LearnParams",
    "LearnReport",
    "learn_lexicon",
    "WordModels",
    "fit_word_models",
    "evidence_threshold",
]

#: Below this distance a word's channel is not tested for evidence (it counts as 0 anyway).
_EVIDENCE_FLOOR = 0.05


class LearnParams(NamedTuple):
    """Hyperparameters of :func:`learn_lexicon`.

    Attributes
    ----------
    min_count : int
        Words seen fewer times are out of vocabulary.
    threshold : float
        Bhattacharyya distance below which a word is ungrounded (4.3.2).
    spatial_threshold : float
        The same for spatial words.
    top_k, mass : int, float
        A negative bag is used for the background when its ``top_k`` most salient objects
        hold ``mass`` of the salience (4.3.1).
    background_prior : float
        ``pi^-`` of the well-defined Eq. 4.2.
    reg_covar : float
        Added to covariance diagonals, in standardised units. Not too small: with exact
        (noise-free) features every shape kind is one point, and a near-singular Gaussian
        lets the EM lock onto any kind that happens to be in every bag, against the
        salience (a word like "look" grounded in shape); 0.05 prevents that.
    max_iter, tol : int, float
        EM (multiple-instance) iterations and tolerance.
    hmm_iter : int
        Baum-Welch iterations.
    min_prob : float
        Least probability of an automaton edge.
    marker_share : float
        A word whose occurrences are at least this share in complex samples marks the
        samples it occurs in as complex (a relation marker such as "left" or "of").
    candidate_ratio : float
        In the HMM a channel state may emit a word only if the word's distance in that
        channel is at least ``candidate_ratio`` times the channel's scale
        (``candidate_scale``; a word with no semantic category in a channel cannot be
        explained by it; relative, because a 1-D channel such as size separates less than
        colour); the ungrounded state may emit any word.
    candidate_floor : float
        And at least this distance in absolute terms.
    two_rounds : bool
        Decide simple / complex and relearn on the simple samples (False: one round on all).
    object_word_count : int
        A word grounded in an object channel in round 1 and seen at least this often is
        never a relation marker.
    refine : int
        Times the simple / complex decision is repeated with the round-2 classes (and
        round 2 relearned) while it changes. It only adds complex samples (a size said
        twice shows once the size words are grounded): the words grounded in round 1 keep
        their round-1 class, the others count with their round-2 class where their
        distance in it reaches ``threshold``. A sample is never made simple again, since
        the first decision also sets aside samples where the pointing missed the referent.
    contrast_passes : int
        Round-2 passes with *contrast* backgrounds (:func:`_contrast_rows`): a category
        word's background in a channel from the samples naming another category of that
        channel, with the classes of the pass before (0: every background from all the
        samples without the word, the first pass).
    min_contrast : int
        Fewest contrast samples for a contrast background (else all negatives are used).
    synonym_share : float
        A word names a category of a channel when at least this share of its referents is
        most likely under its Gaussian or a synonym's (:func:`_contrast_rows`).
    candidate_scale : {"median", "max"}
        The channel distance that ``candidate_ratio`` multiplies: the median over the
        words the bootstrap grounds in the channel, or the channel's largest distance.
    first_scale : {"median", "max"} or None
        The round-1 class of a grounded word (which decides simple / complex) is the channel
        where its distance is largest relative to this scale of the channel, among those
        where it reaches ``threshold`` (None: the largest distance, as the bootstrap). A
        1-D channel such as size separates less than 4-D shape, and a word said in some
        scenes only has colour and shape distances from those scenes' targets: GRE3D3's
        "small", said in eight of the twenty scenes, has 0.45 in shape and 0.39 in size,
        and as round-1 shape made every "small ball" name two shapes (complex).
    min_evidence : float or None
        Least held-out evidence (:func:`~mirrorsim.language.mil.held_out_lift`, a z score)
        that the samples saying a word attend to an object of its concept more often than
        the samples without it; below it the word's distance in that channel counts as 0
        (the bootstrap, the HMM's emission candidates and the simple / complex decision do
        not see it). The MIL EM finds a tight concept for any word whose bags all hold some
        object of a category, which with bags of 3-6 objects and spread pointing is almost
        every word ("the", "which", "and" measured 0.4-0.7 in colour and shape); the
        held-out lift of such a word is about 0. 3.0 is a one-sided test at about 0.1 %.
        None: the thesis's distances alone.
    evidence : {"within", "between"}
        The test of ``min_evidence``: the attended object against the other objects of the
        same scenes (``"within"``, needs no negative bags, so an attribute said only
        sometimes is not weakened by its unnamed objects elsewhere), or the samples with
        the word against those without (``"between"``; in the contrast pass against the
        contrast samples).
    evidence_alpha : float or None
        Family-wise error rate of the evidence tests: the threshold is at least the
        Bonferroni one-sided z for ``evidence_alpha / (words x channels)`` (3.3 for 40
        words and 3 channels), so that one pass's many tests ground no function word by
        chance (the passes are not counted: with them the threshold, 3.7, lost the
        project teacher's "large", z 3.5, and with it "big"); None: ``min_evidence`` alone.
    spatial_rayleigh : float
        Least Rayleigh statistic ``n R^2`` of a spatial term's directions
        (:func:`~mirrorsim.language.spatial.learn_spatial_terms`; 4: chance about 2 %).
    marker_alpha : float or None
        A word is also a relation marker when it is said in complex samples more often than
        chance (:func:`_over_represented`: one-sided binomial tests, allowing for the
        utterances' lengths, at this family-wise level, Bonferroni over the words). None:
        ``marker_share`` alone.
    spatial_passes : int
        Passes of the spatial terms (:func:`_spatial_terms`): the first cuts the complex
        samples with the relation markers, each later one with the terms of the pass before
        too. 1: one pass.
    spatial_robust : bool
        Spatial terms' Gaussians robust to wrongly grounded pairs
        (:func:`~mirrorsim.language.spatial.learn_spatial_terms`, ``robust``). Off by
        default: on, it learned heldout_2's "right" (distance 0.08 -> 1.5) and GRE3D3's "on"
        and "sitting", and GRE3D3's describer Dice fell 0.777 -> 0.702 (session 5).
    spatial_leading : bool
        Cut complex samples with the relation markers and terms as flags, a relation before
        the landmark's phrase at the start included (:func:`_spatial_terms`); False (the
        default): the longest stretch without a grounded word, as before session 5. On, it
        changed GRE3D3's spatial terms ("top" for "sitting") and, without
        ``spatial_robust``, lost heldout_2's "right" (complex understanding 47.5 -> 30.0 %).
    synonym_posterior : float or None
        Least posterior probability with which a word too rare for evidence of its own
        takes the category of a grounded word (:func:`_rare_synonyms`). None: no such rule.
    neighbour_share : float or None
        Mutual exclusion between neighbours (:func:`_exclusive_neighbours`): a word whose
        class is also the class of the word next to it, with more evidence there, in at
        least this share of its uses is not grounded in that class ("one" of "the yellow
        one" against "yellow"). None: no such test.
    exclusive_utterance : bool
        In round 2 (the simple samples, each about one object, which has one category per
        channel), the mutual exclusion counts every other word of the utterance, not only
        the neighbours: heldout_3's "see" ("see that medium hexagon? that one") was grounded
        in shape (distance 1.68) from the hexagons of a third of its uses, never next to it.
        False: the neighbours only, as before session 6.
    """

    min_count: int = 3
    threshold: float = 0.3
    spatial_threshold: float = 0.2
    top_k: int = 2
    mass: float = 0.8
    background_prior: float = 0.5
    reg_covar: float = 0.05
    max_iter: int = 50
    tol: float = 1e-6
    hmm_iter: int = 30
    min_prob: float = 0.005
    marker_share: float = 0.8
    candidate_ratio: float = 0.1
    candidate_floor: float = 0.0
    two_rounds: bool = True
    refine: int = 1
    object_word_count: int = 30
    contrast_passes: int = 1
    min_contrast: int = 10
    synonym_share: float = 0.8
    candidate_scale: str = "median"
    first_scale: str | None = "median"
    min_evidence: float | None = 3.0
    evidence: str = "between"
    evidence_alpha: float | None = 0.05
    spatial_rayleigh: float = 4.0
    neighbour_share: float | None = 0.5
    exclusive_utterance: bool = True
    marker_alpha: float | None = 0.05
    spatial_passes: int = 2
    synonym_posterior: float | None = 0.95
    spatial_robust: bool = False
    spatial_leading: bool = False


class LearnReport(NamedTuple):
    """Diagnostics of :func:`learn_lexicon` that are not part of the model (for experiments).

    Attributes
    ----------
    simple : ndarray of bool, shape (n_samples,)
        The learner's decision per sample.
    referents : ndarray of int, shape (n_samples,)
        Referent chosen for each simple sample (-1 for complex ones).
    isolation : Mapping[str, ndarray]
        word -> argmax responsibility per positive bag, in its grounded channel (round 2),
        with ``isolation_rows[word]`` the sample indices of those bags.
    isolation_rows : Mapping[str, ndarray]
    pairs : Mapping[int, tuple[int, int, int]]
        sample index -> (first, second, target_phrase) of the grounded complex samples.
    word_models : WordModels
        The round-2 models.
    kept : ndarray of int, shape (n_samples,)
        Index into the given corpus of each sample used (every per-sample array above is
        over these samples; all of them for a corpus from ``read_corpus``).
    lines : ndarray of int, shape (n_samples,)
        Corpus line of each sample used.
    n_salient : ndarray, shape (n_samples,)
        Effective number of objects the gesture covers (``exp`` of the salience's entropy;
        the object count without pointing): above about 2 the sample was a spread bag.
    set_aside : Mapping[str, int]
        Samples the learner did not use, or used only in part, by reason: ``no objects``,
        ``no words`` (not used), ``no word seen N times (round 2)`` (none of its words in
        the vocabulary), ``complex, no relation phrase grounded`` (left out of the spatial
        terms).
    """

    simple: np.ndarray
    referents: np.ndarray
    isolation: Mapping[str, np.ndarray]
    isolation_rows: Mapping[str, np.ndarray]
    pairs: Mapping[int, tuple[int, int, int]]
    word_models: WordModels
    kept: np.ndarray | None = None
    lines: np.ndarray | None = None
    n_salient: np.ndarray | None = None
    set_aside: Mapping[str, int] = MappingProxyType({})


class WordModels(NamedTuple):
    """Per word and channel, the multiple-instance models (standardised units).

    Attributes
    ----------
    words : tuple of str
    channels : tuple of str
    positive, background : dict word -> channel -> Moment
    fits : dict word -> channel -> MILFit
    rows : dict word -> ndarray of sample indices of its positive bags
    distances : ndarray, shape (W, M)
        Bhattacharyya distances, 0 where the held-out evidence is below
        ``LearnParams.min_evidence``.
    counts : dict word -> int
    raw_distances : ndarray, shape (W, M), or None
        The distances before that test.
    evidence : ndarray, shape (W, M), or None
        The held-out lift's z score (:func:`~mirrorsim.language.mil.held_out_lift`).
    """

    words: tuple[str, ...]
    channels: tuple[str, ...]
    positive: dict[str, dict[str, Moment]]
    background: dict[str, dict[str, Moment]]
    fits: dict[str, dict[str, MILFit]]
    rows: dict[str, np.ndarray]
    distances: np.ndarray
    counts: dict[str, int]
    raw_distances: np.ndarray | None = None
    evidence: np.ndarray | None = None


class _Bank(NamedTuple):
    """All samples' bags of one channel, padded once (standardised features)."""

    x: np.ndarray  # (N, I, d)
    mask: np.ndarray  # (N, I)
    log_prior: np.ndarray  # (N, I)
    prior: np.ndarray  # (N, I)


def _banks(
    samples: Sequence[Any], channels: Sequence[str]
) -> tuple[dict[str, _Bank], dict[str, tuple[np.ndarray, np.ndarray]]]:
    n = len(samples)
    size = max(s.n_objects for s in samples)
    prior = np.zeros((n, size))
    mask = np.zeros((n, size), dtype=bool)
    for i, s in enumerate(samples):
        k = s.n_objects
        mask[i, :k] = True
        sal = np.full(k, 1.0 / k) if s.salience is None else np.asarray(s.salience, dtype=float)
        tot = sal.sum()
        prior[i, :k] = sal / tot if tot > 0 else 1.0 / k
    with np.errstate(divide="ignore"):
        log_prior = np.where(mask, np.log(prior), -np.inf)
    banks, scalers = {}, {}
    for c in channels:
        d = len(np.atleast_1d(samples[0].objects[0][c]))
        x = np.zeros((n, size, d))
        for i, s in enumerate(samples):
            x[i, : s.n_objects] = np.stack(
                [np.atleast_1d(np.asarray(o[c], dtype=float)) for o in s.objects]
            )
        flat = x[mask]
        mu = flat.mean(axis=0)
        sd = flat.std(axis=0)
        sd = np.where(sd > 1e-9, sd, 1.0)
        x = np.where(mask[..., None], (x - mu) / sd, 0.0)
        banks[c] = _Bank(x, mask, log_prior, prior)
        scalers[c] = (mu, sd)
    return banks, scalers


def _contrast_rows(
    word_sets: Sequence[set[str]],
    previous: WordModels,
    classes: np.ndarray,
    banks: Mapping[str, _Bank],
    params: LearnParams,
) -> dict[str, dict[str, np.ndarray]]:
    """Per word and channel, the samples that name *another category* of the channel (4.3.1).

    The thesis: "to estimate the negative model of the word red, we can use examples that
    describe green objects". Among the words grounded in channel ``c`` (``classes`` of
    ``previous``), ``w``'s *synonyms* are those whose Gaussians are within
    ``params.threshold`` (Bhattacharyya) of ``w``'s and of each other; ``w`` names a
    category of ``c`` when it has such a set and at least ``params.synonym_share`` of its
    referents (responsibility-weighted instances of its positive bags) are most likely
    under its own Gaussian or a synonym's. A function word's Gaussian is near several
    categories that are far from each other, and its referents spread over all of them, so
    it names none. The category words are found by elimination (a word that names no
    category is no category of the others). For a category word, a sample contrasts when it
    holds another category word of ``c`` that is not a synonym, and no synonym. Returns
    ``out[w][c]``, a boolean mask over ``word_sets``, for the category words ``w``.
    """
    out: dict[str, dict[str, np.ndarray]] = {w: {} for w in previous.words}
    for j, c in enumerate(previous.channels):
        cat = _Categories(previous, c, banks[c], params)
        grounded = [v for i, v in enumerate(previous.words) if classes[i] == j]
        namers = grounded
        for _ in range(len(grounded)):
            kept = [v for v in grounded if cat.synonyms(v, namers) is not None]
            if kept == namers:
                break
            namers = kept
        holds = {v: np.array([v in ws for ws in word_sets]) for v in namers}
        for w in previous.words:
            same = cat.synonyms(w, namers)
            if same is None:
                continue
            other = np.zeros(len(word_sets), dtype=bool)
            for v in namers:
                if v != w and v not in same:
                    other |= holds[v]
            for v in same:
                other &= ~holds[v]
            out[w][c] = other
    return out


class _Categories:
    """The words' Gaussians of one channel and the synonym test of :func:`_contrast_rows`."""

    def __init__(self, models: WordModels, channel: str, bank: _Bank, params: LearnParams):
        self.models, self.c, self.bank, self.params = models, channel, bank, params
        self.pos = {w: models.positive[w][channel] for w in models.words}
        self._d: dict[tuple[str, str], float] = {}

    def distance(self, a: str, b: str) -> float:
        from mirrorsim.gaussian import bhattacharyya_distance

        key = (a, b) if a < b else (b, a)
        if key not in self._d:
            self._d[key] = bhattacharyya_distance(self.pos[a], self.pos[b])
        return self._d[key]

    def synonyms(self, w: str, cats: Sequence[str]) -> list[str] | None:
        """``w``'s synonyms among ``cats`` if it names a category, else None.

        ``w``'s own Gaussian competes for its referents only if ``w`` is in ``cats``.
        """
        thr = self.params.threshold
        others = [v for v in cats if v != w]
        same = [v for v in others if self.distance(w, v) < thr]
        if any(self.distance(a, b) >= thr for a in same for b in same if a < b):
            return None
        own = [w] if w in cats else []
        if not own and not same:
            return None
        gamma = self.models.fits[w][self.c].responsibilities
        xs = self.bank.x[self.models.rows[w], : gamma.shape[1]]
        order = [*own, *same, *(v for v in others if v not in same)]
        lp = np.stack([gaussian_logpdf_padded(xs, self.pos[v]) for v in order])
        near = np.argmax(lp, axis=0) < len(own) + len(same)  # w or a synonym
        share = np.sum(gamma * near) / max(float(np.sum(gamma)), 1e-300)
        return same if share >= self.params.synonym_share else None


def _background(bank: _Bank, neg_rows: np.ndarray, reg_covar: float) -> Moment:
    """The background Gaussian of the negative bags ``neg_rows``, instances weighted by salience."""
    nx = bank.x[neg_rows][bank.mask[neg_rows]]
    nw = bank.prior[neg_rows][bank.mask[neg_rows]]
    return weighted_gaussian(nx, nw, reg_covar=reg_covar)


def fit_word_models(
    samples: Sequence[Any],
    rows: np.ndarray,
    banks: Mapping[str, _Bank],
    params: LearnParams,
    *,
    progress: str | None = None,
    contrast: tuple[WordModels, np.ndarray] | None = None,
) -> WordModels:
    """Multiple-instance models of every word and channel over the samples ``rows`` (4.3.1).

    Positive bags: the samples of ``rows`` whose utterance holds the word; negative bags: the
    others of ``rows`` with concentrated salience (:func:`~mirrorsim.language.mil.concentrated`),
    instances weighted by salience.

    With ``contrast = (previous models, their classes)`` the background of a category word
    in a channel (the one the distances are measured against and that is returned) is
    fitted to those negative bags only that name another category of that channel
    (:func:`_contrast_rows`), when at least ``params.min_contrast`` such bags exist: a word
    said only sometimes (the teacher names the size of 40 % of the objects) otherwise has
    many objects of its own category in its background. The EM for the positive Gaussian
    keeps the background of all negatives (a narrow background makes any extreme instance
    look positive, against the pointing) and starts from the previous models.
    """
    channels = tuple(banks)
    counts = Counter(w for r in rows for w in set(samples[r].words))
    words = tuple(sorted(w for w, c in counts.items() if c >= params.min_count and c < len(rows)))
    conc = np.array(
        [
            concentrated(
                banks[channels[0]].prior[r][banks[channels[0]].mask[r]], params.top_k, params.mass
            )
            for r in rows
        ]
    )
    word_sets = [set(samples[r].words) for r in rows]
    cmask = (
        _contrast_rows(word_sets, contrast[0], contrast[1], banks, params)
        if contrast is not None
        else {}
    )
    warm = contrast is not None
    it: Sequence[str] | Any = words
    if progress:
        from mirrorsim.progress import track

        it = track(words, description=progress)
    positive: dict[str, dict[str, Moment]] = {}
    background: dict[str, dict[str, Moment]] = {}
    fits: dict[str, dict[str, MILFit]] = {}
    wrows: dict[str, np.ndarray] = {}
    evidence: dict[tuple[str, str], float] = {}
    for w in it:
        has = np.array([w in ws for ws in word_sets])
        pos_rows = rows[has]
        neg_sel = ~has & conc
        if neg_sel.sum() < 2:
            neg_sel = ~has
        wrows[w] = pos_rows
        positive[w], background[w], fits[w] = {}, {}, {}
        for c, bank in banks.items():
            bg = fit_bg = _background(bank, rows[neg_sel], params.reg_covar)
            padded = PaddedBags(bank.x[pos_rows], bank.mask[pos_rows], bank.log_prior[pos_rows])
            fit = fit_positive(
                padded,
                bg,
                # the pass before as the start: on the same samples its fit is the fixed point
                init=contrast[0].positive[w][c] if warm and w in contrast[0].positive else None,
                background_prior=params.background_prior,
                max_iter=params.max_iter,
                tol=params.tol,
                reg_covar=params.reg_covar,
            )
            neg_rows = rows[~has]
            if c in cmask.get(w, {}) and (neg_sel & cmask[w][c]).sum() >= params.min_contrast:
                # The association's background; the EM keeps all negatives (a narrow
                # background makes any extreme instance look positive, against pointing).
                bg = _background(bank, rows[neg_sel & cmask[w][c]], params.reg_covar)
                # the evidence against the same selected samples (those naming another
                # category of the channel): a word said only sometimes ("big" for 40 % of
                # the objects) has many objects of its category unnamed among the others
                neg_rows = rows[~has & cmask[w][c]]
            if params.min_evidence is not None and (
                bhattacharyya_distance(fit.positive, bg) >= _EVIDENCE_FLOOR
            ):
                within = params.evidence == "within"
                evidence[(w, c)] = held_out_lift(
                    padded,
                    None
                    if within
                    else PaddedBags(
                        bank.x[neg_rows], bank.mask[neg_rows], bank.log_prior[neg_rows]
                    ),
                    fit_bg,
                    fit.positive,
                    within=within,
                    background_prior=params.background_prior,
                    n_folds=2,
                    max_iter=min(params.max_iter, 15),  # from the full fit: a few steps
                    tol=params.tol,
                    reg_covar=params.reg_covar,
                )[1]
            positive[w][c] = fit.positive
            background[w][c] = bg
            fits[w][c] = fit
    raw = (
        bhattacharyya_matrix(positive, background, words, channels)
        if words
        else np.zeros((0, len(channels)))
    )
    z = None
    dist = raw
    if params.min_evidence is not None:
        z = np.array([[evidence.get((w, c), 0.0) for c in channels] for w in words]).reshape(
            raw.shape
        )
        dist = np.where(z >= evidence_threshold(params, raw.size), raw, 0.0)
    return WordModels(
        words,
        channels,
        positive,
        background,
        fits,
        wrows,
        dist,
        {w: counts[w] for w in words},
        raw,
        z,
    )


def evidence_threshold(params: LearnParams, n_tests: int) -> float:
    """The least held-out evidence z of a grounded (word, channel): ``params.min_evidence``,
    raised to the Bonferroni one-sided bound for ``n_tests`` tests at ``params.evidence_alpha``."""
    thr = float(params.min_evidence if params.min_evidence is not None else -np.inf)
    if params.evidence_alpha is not None and n_tests > 0:
        from scipy.stats import norm

        thr = max(thr, float(norm.isf(params.evidence_alpha / n_tests)))
    return thr


def _log_ratio(x: np.ndarray, pos: Moment, bg: Moment) -> np.ndarray:
    return gaussian_logpdf_padded(x, pos) - gaussian_logpdf_padded(x, bg)


class _Scores:
    """Per (word, channel), the log-likelihood ratio and the Mahalanobis distance of every
    instance of every sample, computed once over the padded banks, shape (N, I) each."""

    def __init__(self, banks: Mapping[str, _Bank], models: WordModels) -> None:
        self.banks, self.models = banks, models
        self._ratio: dict[tuple[str, str], np.ndarray] = {}
        self._maha: dict[tuple[str, str], np.ndarray] = {}

    def ratio(self, w: str, c: str) -> np.ndarray:
        if (w, c) not in self._ratio:
            m = self.models
            self._ratio[(w, c)] = _log_ratio(self.banks[c].x, m.positive[w][c], m.background[w][c])
        return self._ratio[(w, c)]

    def maha(self, w: str, c: str) -> np.ndarray:
        if (w, c) not in self._maha:
            g = self.models.positive[w][c]
            d = g.mean.shape[0]
            lognorm = -0.5 * (d * np.log(2.0 * np.pi) + logdet(g.cov))
            lp = gaussian_logpdf_padded(self.banks[c].x, g)
            self._maha[(w, c)] = np.sqrt(np.maximum(-2.0 * (lp - lognorm), 0.0))
        return self._maha[(w, c)]


def _classify_complex(
    samples, banks, models: WordModels, classes: np.ndarray, scores: _Scores | None = None
) -> np.ndarray:
    """True where a sample names two objects (see the module docstring, step 2)."""
    scores = _Scores(banks, models) if scores is None else scores
    chan = models.channels
    widx = {w: i for i, w in enumerate(models.words)}
    out = np.zeros(len(samples), dtype=bool)
    for n, s in enumerate(samples):
        grounded = [
            (w, chan[classes[widx[w]]])
            for w in s.words
            if w in widx and classes[widx[w]] < len(chan)
        ]
        cls = [c for _, c in grounded]
        if len(set(cls)) < len(cls):
            out[n] = True
            continue
        if not grounded:
            continue
        k = s.n_objects
        ratios = np.stack([scores.ratio(w, c)[n, :k] for w, c in grounded])
        score = ratios.sum(axis=0) + banks[chan[0]].log_prior[n, :k]
        best = int(np.argmax(score))
        out[n] = bool(np.any(ratios[:, best] < 0))
    return out


def _spread_complex(
    samples,
    complex_: np.ndarray,
    p: LearnParams,
    rounds: int = 3,
    object_words: frozenset[str] = frozenset(),
) -> tuple[np.ndarray, set[str]]:
    """Relation markers: words said mostly in complex samples make their samples complex.

    A word seen at least ``min_count`` times of which a share of at least
    ``p.marker_share`` is in samples already judged complex (two objects) marks every
    sample it occurs in as complex; repeated until nothing changes (at most ``rounds``).
    ``object_words`` (frequent words clearly grounded in an object channel in round 1,
    such as GRE3D3's "cube", which is mostly the landmark) are never markers.
    """
    sets = [set(s.words) for s in samples]
    markers: set[str] = set()
    for _ in range(rounds):
        tot = Counter(w for ws in sets for w in ws)
        cpx = Counter(w for ws, c in zip(sets, complex_, strict=True) if c for w in ws)
        tested = [w for w, n in tot.items() if n >= p.min_count and w not in object_words]
        markers = {w for w in tested if cpx[w] >= p.marker_share * tot[w]}
        if p.marker_alpha is not None and tested:
            lengths = np.array([len(s.words) for s in samples], dtype=float)
            markers |= _over_represented(tested, tot, cpx, lengths, complex_, p.marker_alpha)
        new = complex_ | np.array([bool(ws & markers) for ws in sets])
        if np.array_equal(new, complex_):
            break
        complex_ = new
    return complex_, markers


def _over_represented(
    words: Sequence[str],
    total: Mapping[str, int],
    in_complex: Mapping[str, int],
    lengths: np.ndarray,
    complex_: np.ndarray,
    alpha: float,
) -> set[str]:
    """The words said in complex samples more often than chance: one-sided binomial tests
    at the Bonferroni level ``alpha / len(words)``.

    The first decision finds only some of the complex samples (those naming two categories
    of a channel, or fitting no single object), so a relation word ("right", 27 uses, 10 of
    them judged complex) rarely reaches ``marker_share``; it is still said there far more
    often than chance. Chance accounts for length: complex utterances are longer, so any
    word is more likely in them. A word said at a rate ``q`` per word (its samples over all
    words said) is in a sample of ``L`` words with probability ``1 - (1 - q)^L``; given its
    ``N`` samples, each lies in a complex one with probability
    ``b = sum_complex P_n / sum_all P_n``, and the count in complex samples is tested
    against Binomial(N, b).
    """
    from scipy.stats import binom

    if not complex_.any() or complex_.all():
        return set()
    level = alpha / len(words)
    n_said = float(lengths.sum())
    out = set()
    for w in words:
        q = min(total[w] / n_said, 1.0 - 1e-12)
        pres = -np.expm1(lengths * np.log1p(-q))
        b = float(pres[complex_].sum() / pres.sum())
        if binom.sf(in_complex[w] - 1, total[w], b) <= level:
            out.add(w)
    return out


def _to_units(g: Moment, scaler: tuple[np.ndarray, np.ndarray]) -> Moment:
    mu, sd = scaler
    return Moment(g.mean * sd + mu, g.cov * np.outer(sd, sd))


def learn_lexicon(
    corpus: Any,
    params: LearnParams | None = None,
    *,
    progress: bool = False,
    return_report: bool = False,
) -> Lexicon | tuple[Lexicon, LearnReport]:
    """Learn a lexicon from a corpus (thesis 4.3; steps in the module docstring).

    Parameters
    ----------
    corpus : Corpus or sequence of Sample
        Samples with ``words``, ``objects`` (feature mappings with every channel of the
        first object), ``salience`` (or None) and, for spatial terms, centroids.
    params : LearnParams, optional
    progress : bool
        Show progress bars.
    return_report : bool
        Also return the :class:`LearnReport` diagnostics.

    Returns
    -------
    Lexicon, or (Lexicon, LearnReport)

    Raises
    ------
    ValueError
        With no samples, or no word seen ``min_count`` times.

    Notes
    -----
    The matrices are tiny (3 x 3, 4 x 4), so BLAS threads only cost time: on a loaded
    2-core machine a multi-threaded OpenBLAS made the same run 10 times slower. The work
    runs with BLAS limited to one thread (threadpoolctl, a scikit-learn dependency).
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        return _learn_lexicon(corpus, params, progress=progress, return_report=return_report)
    with threadpool_limits(limits=1, user_api="blas"):
        return _learn_lexicon(corpus, params, progress=progress, return_report=return_report)


def _channel_scale(distances: np.ndarray, classes: np.ndarray, how: str) -> np.ndarray:
    """Per channel, the distance scale of the emission candidates: the largest distance of
    any word (``"max"``) or the median over the words grounded in the channel by the
    bootstrap (``"median"``; the largest if none is), which one very sharp category (the
    noise-free triangle) does not inflate."""
    top = distances.max(axis=0)
    if how == "max":
        return top
    out = top.copy()
    for j in range(distances.shape[1]):
        mine = distances[classes == j, j]
        if len(mine):
            out[j] = float(np.median(mine))
    return out


def _first_classes(distances: np.ndarray, p: LearnParams) -> np.ndarray:
    """Round-1 classes: the bootstrap's (:func:`bootstrap_classes`), a word grounded when
    its largest distance reaches ``p.threshold``; with ``p.first_scale``, its channel is
    the one where its distance is largest relative to the channel's scale
    (:func:`_channel_scale`), among those where it reaches the threshold."""
    _, classes = bootstrap_classes(distances, p.threshold)
    if p.first_scale is None or not len(classes):
        return classes
    scale = np.maximum(_channel_scale(distances, classes, p.first_scale), 1e-12)
    rel = np.where(distances >= p.threshold, distances / scale, -np.inf)
    return np.where(classes < distances.shape[1], np.argmax(rel, axis=1), classes)


def _round_two(samples, simple_rows, markers, banks, p: LearnParams, progress: bool, contrast=None):
    """Round 2: MIL and bootstrap on the simple samples, referents, then the HMM."""
    models = fit_word_models(
        samples,
        simple_rows,
        banks,
        p,
        progress="lexicon: words (round 2)" if progress else None,
        contrast=contrast,
    )
    words, chan = models.words, models.channels
    k = len(chan) + 1
    widx = {w: i for i, w in enumerate(words)}
    scores, classes = bootstrap_classes(models.distances, p.threshold)

    # Relation markers (words said mostly in complex samples) are unknown to the HMM and
    # the parser of object phrases: they will be learned as spatial terms.
    known = {w for w in words if w not in markers}
    cache = _Scores(banks, models)
    # Referent of each simple sample: the fitting function with the bootstrap items.
    referents = np.full(len(samples), -1)
    seqs, feats = [], []
    oov = len(words)
    for r in simple_rows:
        s = samples[r]
        nobj = s.n_objects
        # fitting_costs (4.3.2) from the cached Mahalanobis distances
        total = np.zeros(nobj)
        for w in s.words:
            if w in widx and classes[widx[w]] < len(chan):
                total += cache.maha(w, chan[classes[widx[w]]])[r, :nobj]
        cost = (total + 1e-9) / np.maximum(banks[chan[0]].prior[r, :nobj], 1e-6)
        ref = int(np.argmin(cost))
        referents[r] = ref
        seq = np.array([widx[w] if w in known else oov for w in s.words], dtype=int)
        lf = np.zeros((len(seq), k))
        for t, w in enumerate(s.words):
            if w in known:
                for j, c in enumerate(chan):
                    lf[t, j] = float(cache.ratio(w, c)[r, ref])
        seqs.append(seq)
        feats.append(lf)
    sc = np.vstack(
        [scores, np.concatenate([np.zeros(len(chan)), [p.threshold]])[None]]
    )  # OOV: ungrounded
    hmm0 = initial_hmm(sc)
    cand = np.ones((k, len(words) + 1), dtype=bool)
    dmax = np.maximum(_channel_scale(models.distances, classes, p.candidate_scale), 1e-12)
    cand[: len(chan), : len(words)] = (
        (models.distances >= np.maximum(p.candidate_ratio * dmax, p.candidate_floor))
        & (models.distances > 0)  # 0: no evidence (min_evidence)
    ).T
    cand[: len(chan), len(words)] = False
    # A channel where no word passed the evidence test gets a uniform emission row after
    # masking: the features alone then decide which words it explains (how the size words
    # of the project's teacher are found before the contrast pass); the words whose final
    # class has no evidence in the last pass are made ungrounded below.
    bw = baum_welch(hmm0, seqs, feats, max_iter=p.hmm_iter, fixed_emission_mask=cand)
    after = word_class_posteriors(bw.posteriors, seqs, len(words) + 1)
    final = np.argmax(after[: len(words)], axis=1)
    final = np.where([w in known for w in words], final, len(chan))
    if p.min_evidence is not None:
        # an object class needs the evidence of this pass (a gated distance of 0 has none)
        held = models.distances[np.arange(len(words)), np.minimum(final, len(chan) - 1)] > 0
        final = np.where((final < len(chan)) & ~held, len(chan), final)
    final = _exclusive_neighbours(
        samples, simple_rows, models, final, p, whole=p.exclusive_utterance
    )
    return models, scores, known, referents, bw, after, final, cache


class _Gathered(NamedTuple):
    """Stage 1: the samples used and what was set aside."""

    samples: list[Any]
    kept: np.ndarray  # (n,) index into the given corpus
    set_aside: Counter[str]


class _Decision(NamedTuple):
    """Stage 3: the simple / complex decision and what it rests on."""

    complex_: np.ndarray  # (n,) bool
    markers: set[str]  # relation markers (unknown to the HMM and the parser)
    frequent: frozenset[str]  # frequent round-1 object words (never markers)
    first_class: dict[str, int]  # round-1 class per word


class _RoundTwo(NamedTuple):
    """Stage 4: the models and classes of a round 2 (see :func:`_round_two`)."""

    models: WordModels
    scores: np.ndarray
    known: set[str]
    referents: np.ndarray
    bw: Any
    after: np.ndarray
    final: np.ndarray
    cache: _Scores


def _gather_samples(corpus: Any) -> _Gathered:
    """Stage 1: the samples with at least one object and one word; the others by reason."""
    given = list(getattr(corpus, "samples", corpus))
    kept = np.array(
        [i for i, s in enumerate(given) if s.n_objects >= 1 and len(s.words) >= 1], dtype=int
    )
    set_aside: Counter[str] = Counter()
    for s in given:
        if s.n_objects < 1:
            set_aside["no objects"] += 1
        elif len(s.words) < 1:
            set_aside["no words"] += 1
    samples = [given[i] for i in kept]
    if not samples:
        raise ValueError("no usable samples: every sample needs at least one word and one object")
    return _Gathered(samples, kept, set_aside)


def _channels_of(samples: Sequence[Any]) -> tuple[str, ...]:
    """The object channels of the first object: the known ones in order, then any other."""
    from mirrorsim.language.features import CHANNELS

    first = samples[0].objects[0]
    return tuple(c for c in CHANNELS if c in first.channels) + tuple(
        c for c in first.channels if c not in CHANNELS
    )


def _exclusive_neighbours(
    samples: Sequence[Any],
    rows: np.ndarray,
    models: WordModels,
    classes: np.ndarray,
    p: LearnParams,
    whole: bool = False,
) -> np.ndarray:
    """Mutual exclusion between neighbouring words: ``classes`` with the words that yield made
    ungrounded (``len(models.channels)``).

    Two words side by side in one object phrase name two channels ("big green", "red
    circle"); a word whose class is the class of its neighbour is, in that phrase, no second
    category of the channel but a word the neighbour's category happens to come with: "one"
    of "the yellow one", said after whatever colour is named, gathers a colour concept from
    its neighbours. For every grounded word, over its uses in the samples ``rows``, the share
    in which the word before or after it has the same class and more evidence in it (the
    held-out z, else the distance); a word at ``p.neighbour_share`` or more yields. This
    holds whatever the words are; it needs no list of them. With ``whole`` every other word
    of the utterance counts, not only the neighbours (for samples about one object, whose
    description names each channel once: "see" of "see that medium hexagon? that one").

    Parameters
    ----------
    samples : sequence of Sample
    rows : ndarray of int
        The samples counted.
    models : WordModels
    classes : ndarray of int, shape (W,)
        Class per word of ``models.words`` (``len(models.channels)``: ungrounded).
    whole : bool
        Compare with every other word of the utterance (True) or the neighbours (False).

    Returns
    -------
    ndarray of int, shape (W,)
    """
    if p.neighbour_share is None or not len(classes):
        return classes
    nch = len(models.channels)
    widx = {w: i for i, w in enumerate(models.words)}
    strength = models.evidence if models.evidence is not None else models.distances
    uses = np.zeros(len(classes))
    clash = np.zeros(len(classes))
    for r in rows:
        ws = samples[r].words
        idx = [widx.get(w, -1) for w in ws]
        for t, i in enumerate(idx):
            if i < 0 or classes[i] >= nch:
                continue
            c = classes[i]
            uses[i] += 1
            for u in range(len(idx)) if whole else (t - 1, t + 1):
                if 0 <= u < len(idx) and idx[u] >= 0 and idx[u] != i and classes[idx[u]] == c:
                    if strength[idx[u], c] > strength[i, c]:
                        clash[i] += 1
                        break
    yields = (uses > 0) & (clash >= p.neighbour_share * np.maximum(uses, 1))
    return np.where(yields, nch, classes)


def _decide_complex(samples, banks, models: WordModels, p: LearnParams) -> _Decision:
    """Stage 3: which samples name two objects, from the round-1 classes (module docstring)."""
    classes = _first_classes(models.distances, p)
    classes = _exclusive_neighbours(samples, np.arange(len(samples)), models, classes, p)
    first_class = dict(zip(models.words, classes, strict=True))
    n = len(samples)
    if not p.two_rounds:
        return _Decision(np.zeros(n, dtype=bool), set(), frozenset(), first_class)
    complex_ = _classify_complex(samples, banks, models, classes)
    frequent = frozenset(
        w
        for i, w in enumerate(models.words)
        if classes[i] < len(models.channels) and models.counts[w] >= p.object_word_count
    )
    complex_, markers = _spread_complex(samples, complex_, p, object_words=frequent)
    if (~complex_).sum() < max(2 * p.min_count, 4):
        return _Decision(np.zeros(n, dtype=bool), set(), frequent, first_class)
    return _Decision(complex_, markers, frequent, first_class)


def _refine(
    samples, banks, decision: _Decision, two: _RoundTwo, p: LearnParams, progress: bool
) -> tuple[_Decision, _RoundTwo]:
    """Stage 5: decide simple / complex again with the round-2 classes (size words, say, are
    often grounded only now) and relearn round 2 while the decision changes (``p.refine``)."""
    all_rows = np.arange(len(samples))
    for _ in range(p.refine if p.two_rounds else 0):
        models, final = two.models, two.final
        # Only the words whose category separates from its background at the threshold:
        # a word the HMM put in a channel with a weak Gaussian fits objects by chance.
        nch = len(models.channels)
        sure = np.array(
            [f < nch and models.distances[i, f] >= p.threshold for i, f in enumerate(final)],
            dtype=bool,
        )
        # A word grounded in round 1 keeps that class here: a word that round 2 moved to
        # another channel (GRE3D3's "yellow" to shape) would make its own samples complex
        # ("yellow ball": shape twice) and itself a relation marker.
        prev = np.array([decision.first_class.get(w, nch) for w in models.words])
        use = np.where(prev < nch, prev, np.where(sure, final, nch))
        judged = _classify_complex(samples, banks, models, use)
        again, markers = _spread_complex(
            samples, decision.complex_ | judged, p, object_words=decision.frequent
        )
        if np.array_equal(again, decision.complex_) or (~again).sum() < max(2 * p.min_count, 4):
            break
        decision = decision._replace(complex_=again, markers=markers)
        two = _RoundTwo(
            *_round_two(
                samples,
                all_rows[~again],
                markers,
                banks,
                p,
                progress,
                (models, final) if p.contrast_passes else None,
            )
        )
    return decision, two


def _rare_synonyms(
    samples,
    simple_rows: np.ndarray,
    banks: Mapping[str, _Bank],
    models: WordModels,
    final: np.ndarray,
    p: LearnParams,
    exclude: set[str] | frozenset[str] = frozenset(),
) -> dict[str, str]:
    """Words too rare for their own evidence that name a category already learned.

    A word said a few times ("lemon", "wee") has too little held-out evidence for a
    concept of its own, but its referents may all be objects of one category a grounded
    word names ("yellow", "small"). Per ungrounded word ``w`` (not in ``exclude``) and per
    grounded word ``v`` of a channel ``c`` (its distance at least ``p.threshold``), the Bayes
    factor of "``w``'s referent is of ``v``'s category" against "``w`` says nothing in
    ``c``" over ``w``'s simple samples: ``prod_n sum_i phi_ni P(v | x_ni) / pi_v``, the
    referent unknown and weighted by the salience ``phi``, ``P(v | x)`` the object's
    probability of being in ``v``'s category among the channel's category words and
    ``pi_v`` its base rate (:func:`_category_posteriors`). Each use can then count for at
    most ``1 / pi_v``: four big objects are no evidence a two-size channel does not give
    by chance (the density ratios ``N(x | v) / N(x | background)`` grounded a filler said
    four times in size). The prior gives each category
    word the share of grounded words among all words (the learner's own rate) divided by the
    number of category words, the rest to "ungrounded"; ``w`` takes ``v``'s category when
    the posterior reaches ``p.synonym_posterior``. Mutual exclusion first: ``w`` is no
    category of ``c`` if one of its simple samples names a category of ``c`` with another
    word (a filler said with "red" explains nothing that "red" does not); and the mean of
    ``w``'s own multiple-instance Gaussian in ``c`` must lie inside ``v``'s 95 % ellipse
    (referents near "orange" but a concept of their own, "yellow" where no yellow is
    grounded, name no category learned).

    Returns
    -------
    dict word -> the grounded word whose category it names
    """
    if p.synonym_posterior is None:
        return {}
    nch = len(models.channels)
    cats = [
        (v, models.channels[int(final[i])])
        for i, v in enumerate(models.words)
        if final[i] < nch and models.distances[i, final[i]] >= p.threshold
    ]
    if not cats:
        return {}
    grounded_share = float(np.mean(final < nch))
    prior_cat = np.log(max(grounded_share, 1e-12) / len(cats))
    prior_none = np.log(max(1.0 - grounded_share, 1e-12))
    simple = set(int(r) for r in simple_rows)
    channel_of = {v: c for v, c in cats}
    classes_of = _category_posteriors(banks, models, cats)
    out: dict[str, str] = {}
    for i, w in enumerate(models.words):
        if final[i] < nch or w in exclude:
            continue
        rows = [int(r) for r in models.rows[w] if int(r) in simple]
        if not rows:
            continue
        named = set()
        for r in rows:
            named |= {channel_of[u] for u in samples[r].words if u != w and u in channel_of}
        logs = []
        for v, c in cats:
            if c in named or not _inside(models.positive[w][c].mean, models.positive[v][c]):
                logs.append(-np.inf)
                continue
            post_v, base_v = classes_of[c][v]
            bank = banks[c]
            lr = np.sum(np.where(bank.mask[rows], bank.prior[rows] * post_v[rows], 0.0), axis=1)
            logs.append(float(np.sum(np.log(np.maximum(lr / base_v, 1e-300)))))
        post = np.array([prior_cat + b for b in logs] + [prior_none])
        post = np.exp(post - post.max())
        post /= post.sum()
        k = int(np.argmax(post[:-1]))
        if post[k] >= p.synonym_posterior:
            out[w] = cats[k][0]
    return out


def _inside(x: np.ndarray, g: Moment, level: float = 0.95) -> bool:
    """Whether the point ``x`` lies inside ``g``'s ``level`` ellipse (chi-squared)."""
    from scipy.stats import chi2

    d = np.asarray(x, dtype=float) - g.mean
    return float(d @ np.linalg.solve(g.cov, d)) <= float(chi2.ppf(level, len(d)))


def _category_posteriors(
    banks: Mapping[str, _Bank], models: WordModels, cats: Sequence[tuple[str, str]]
) -> dict[str, dict[str, tuple[np.ndarray, float]]]:
    """Per channel and category word ``v``: every object's probability of being in ``v``'s
    category among the channel's category words, shape (N, I), and ``v``'s base rate (the
    mean of that probability over all objects; two rounds of the mixture's weights)."""
    out: dict[str, dict[str, tuple[np.ndarray, float]]] = {}
    for c in {c for _, c in cats}:
        words = [v for v, cc in cats if cc == c]
        bank = banks[c]
        lp = np.stack([gaussian_logpdf_padded(bank.x, models.positive[v][c]) for v in words])
        weights = np.full(len(words), 1.0 / len(words))
        for _ in range(2):
            a = lp + np.log(weights)[:, None, None]
            a = a - a.max(axis=0, keepdims=True)
            post = np.exp(a)
            post /= post.sum(axis=0, keepdims=True)
            weights = np.maximum(post[:, bank.mask].mean(axis=1), 1e-6)
            weights /= weights.sum()
        out[c] = {
            v: (np.where(bank.mask, post[k], 0.0), float(weights[k])) for k, v in enumerate(words)
        }
    return out


def _lexical_items(
    models: WordModels,
    final: np.ndarray,
    scalers: Mapping[str, tuple[np.ndarray, np.ndarray]],
    synonyms: Mapping[str, str] | None = None,
) -> tuple[dict[str, LexicalItem], list[str]]:
    """Stage 6: a lexical item (in the corpus's units) per grounded word; the function words.

    A rare synonym (``synonyms``, :func:`_rare_synonyms`) gets the Gaussians of the word
    whose category it names."""
    chan = models.channels
    synonyms = {} if synonyms is None else dict(synonyms)
    widx = {w: i for i, w in enumerate(models.words)}
    items: dict[str, LexicalItem] = {}
    ungrounded: list[str] = []
    for i, w in enumerate(models.words):
        j = int(final[i])
        proto = w
        if j == len(chan) and w in synonyms:
            proto = synonyms[w]
            j = int(final[widx[proto]])
        if j == len(chan):
            ungrounded.append(w)
            continue
        c = chan[j]
        pos = _to_units(models.positive[proto][c], scalers[c])
        bg = _to_units(models.background[proto][c], scalers[c])
        items[w] = LexicalItem(
            w,
            c,
            pos.mean,
            pos.cov,
            bg.mean,
            bg.cov,
            float(models.distances[widx[proto], j]),
            bhattacharyya_error_bound(models.positive[proto][c], models.background[proto][c]),
            models.counts[w],
        )
    return items, ungrounded


class _Spatial(NamedTuple):
    """Stage 7: the spatial terms and the complex samples they were learned from."""

    terms: dict[str, SpatialTerm]
    distances: dict[str, float]
    pairs: dict[int, tuple[int, int, int]]  # sample -> (first, second, target phrase)
    n_examples: int


def _spatial_terms(
    samples,
    complex_rows: np.ndarray,
    items: Mapping[str, LexicalItem],
    banks: Mapping[str, _Bank],
    cache: _Scores,
    chan: Sequence[str],
    p: LearnParams,
    markers: frozenset[str] | set[str] = frozenset(),
) -> _Spatial:
    """Stage 7: spatial terms from the complex samples (module docstring).

    ``p.spatial_passes`` passes: the first cuts each sample with the relation markers as
    the words of a relation phrase (a relation may stand before the landmark's phrase at the
    start of the utterance, "on the left of the red bit there is the small bit"), every later
    pass with the spatial terms of the pass before as well; each pass learns the terms anew
    from its cuts.
    """
    out = _spatial_pass(samples, complex_rows, items, banks, cache, chan, p, set(markers))
    for _ in range(max(p.spatial_passes, 1) - 1):
        again = _spatial_pass(
            samples, complex_rows, items, banks, cache, chan, p, set(markers) | set(out.terms)
        )
        if again.pairs == out.pairs and set(again.terms) == set(out.terms):
            return again
        out = again
    return out


def _spatial_pass(samples, complex_rows, items, banks, cache, chan, p: LearnParams, flagged):
    """One pass of :func:`_spatial_terms`: cut, ground the pairs, learn the terms."""
    from mirrorsim.language.features import spatial_features

    relations: list[tuple[str, ...]] = []
    vfeat: list[np.ndarray] = []
    all_pairs: list[np.ndarray] = []
    pairs: dict[int, tuple[int, int, int]] = {}
    for r in complex_rows:
        s = samples[r]
        if s.n_objects < 2:
            continue
        cut = split_relation(
            [items[w].channel if w in items else None for w in s.words],
            spatial=[w in flagged for w in s.words] if p.spatial_leading else None,
            leading=bool(flagged) and p.spatial_leading,
        )
        if cut is None:
            continue
        nobj = s.n_objects
        plain = [
            sum(
                (cache.maha(s.words[t], items[s.words[t]].channel)[r, :nobj] for t in group),
                np.zeros(nobj),
            )
            + (1e-9 if group else 1.0)  # no grounded word: any object fits alike
            for group in (cut.first, cut.second)
        ]
        g = ground_from_costs(plain[0], plain[1], banks[chan[0]].prior[r, :nobj])
        if g is None:
            continue
        pairs[int(r)] = (g.first, g.second, g.target_phrase)
        all_pairs += [
            np.asarray(spatial_features(a, b), dtype=float)
            for ia, a in enumerate(s.objects)
            for ib, b in enumerate(s.objects)
            if ia != ib
        ]
        relations.append(tuple(s.words[t] for t in cut.relation))
        vfeat.append(
            np.asarray(spatial_features(s.objects[g.first], s.objects[g.second]), dtype=float)
        )
    spatial: dict[str, SpatialTerm] = {}
    sdist: dict[str, float] = {}
    if relations:
        spatial, sdist = learn_spatial_terms(
            relations,
            np.array(vfeat),
            threshold=p.spatial_threshold,
            min_count=p.min_count,
            background_features=np.array(all_pairs),
            min_rayleigh=p.spatial_rayleigh,
            robust=p.spatial_robust,
        )
    return _Spatial(spatial, sdist, pairs, len(relations))


def _assemble(
    two: _RoundTwo,
    items: dict[str, LexicalItem],
    ungrounded: list[str],
    spatial: _Spatial,
    decision: _Decision,
    scalers: Mapping[str, tuple[np.ndarray, np.ndarray]],
    n_samples: int,
    seconds: float,
    p: LearnParams,
) -> Lexicon:
    """Stage 8: the :class:`Lexicon`, with the HMM, the association and the meta data."""
    models, bw = two.models, two.bw
    words, chan = models.words, models.channels
    class_names = (*chan, UNGROUNDED)
    automaton = automaton_from_hmm(class_names, bw.params.start, bw.params.trans, p.min_prob)
    # a word grounded as a spatial term is no function word (the parser must not take it
    # into an object phrase)
    ungrounded = [w for w in ungrounded if w not in spatial.terms]
    scores = two.scores
    norm_before = scores / np.maximum(scores.sum(axis=1, keepdims=True), 1e-12)
    return Lexicon(
        channels=chan,
        items=items,
        spatial=spatial.terms,
        ungrounded=tuple(sorted(ungrounded)),
        automaton=automaton,
        hmm={
            "classes": list(class_names),
            "vocabulary": [*words, OOV],
            "start": bw.params.start.tolist(),
            "trans": bw.params.trans.tolist(),
            "emit": bw.params.emit.tolist(),
            "log_likelihood": bw.log_likelihood.tolist(),
            "n_iter": bw.n_iter,
            "converged": bw.converged,
        },
        association={
            "words": list(words),
            "classes": list(class_names),
            "before": norm_before.tolist(),
            "after": two.after[: len(words)].tolist(),
            "distances": models.distances.tolist(),
            "error_bounds": (0.5 * np.exp(-models.distances)).tolist(),
        },
        spatial_distances=spatial.distances,
        meta={
            "n_samples": n_samples,
            "n_simple": int((~decision.complex_).sum()),
            "n_complex": int(decision.complex_.sum()),
            "n_spatial_examples": spatial.n_examples,
            "seconds": seconds,
            "params": p._asdict(),
            "scalers": {
                c: {"mean": scalers[c][0].tolist(), "std": scalers[c][1].tolist()} for c in chan
            },
        },
    )


def _report(
    gathered: _Gathered,
    two: _RoundTwo,
    items: Mapping[str, LexicalItem],
    spatial: _Spatial,
    decision: _Decision,
    p: LearnParams,
) -> LearnReport:
    """Stage 8: the :class:`LearnReport` diagnostics."""
    from mirrorsim.language.attention import effective_number

    models, samples, complex_ = two.models, gathered.samples, decision.complex_
    iso = {
        w: np.argmax(models.fits[w][it.channel].responsibilities, axis=1) for w, it in items.items()
    }
    iso_rows = {w: models.rows[w] for w in items}
    set_aside = Counter(gathered.set_aside)
    vocab = set(models.words)
    for r, smp in enumerate(samples):
        if not vocab.intersection(smp.words):
            set_aside[f"no word seen {p.min_count} times (round 2)"] += 1
        elif complex_[r] and r not in spatial.pairs:
            set_aside["complex, no relation phrase grounded"] += 1
    return LearnReport(
        ~complex_,
        two.referents,
        iso,
        iso_rows,
        spatial.pairs,
        models,
        gathered.kept,
        np.array([smp.line for smp in samples], dtype=int),
        np.array(
            [
                float(smp.n_objects) if smp.salience is None else effective_number(smp.salience)
                for smp in samples
            ]
        ),
        dict(set_aside),
    )


def _learn_lexicon(
    corpus: Any,
    params: LearnParams | None = None,
    *,
    progress: bool = False,
    return_report: bool = False,
) -> Lexicon | tuple[Lexicon, LearnReport]:
    """The work of :func:`learn_lexicon` (same arguments): the stages in order."""
    p = LearnParams() if params is None else params
    gathered = _gather_samples(corpus)
    samples = gathered.samples
    t0 = time.perf_counter()
    banks, scalers = _banks(samples, _channels_of(samples))
    all_rows = np.arange(len(samples))
    first = fit_word_models(
        samples, all_rows, banks, p, progress="lexicon: words (round 1)" if progress else None
    )
    if not first.words:
        raise ValueError(
            f"no word occurs in at least min_count={p.min_count} samples (and not in all of them)"
        )
    decision = _decide_complex(samples, banks, first, p)
    simple_rows = all_rows[~decision.complex_]
    two = _RoundTwo(*_round_two(samples, simple_rows, decision.markers, banks, p, progress))
    for _ in range(p.contrast_passes):
        two = _RoundTwo(
            *_round_two(
                samples, simple_rows, decision.markers, banks, p, progress, (two.models, two.final)
            )
        )
    decision, two = _refine(samples, banks, decision, two, p, progress)
    synonyms = _rare_synonyms(
        samples, all_rows[~decision.complex_], banks, two.models, two.final, p, decision.markers
    )
    items, ungrounded = _lexical_items(two.models, two.final, scalers, synonyms)
    spatial = _spatial_terms(
        samples,
        all_rows[decision.complex_],
        items,
        banks,
        two.cache,
        two.models.channels,
        p,
        decision.markers,
    )
    lex = _assemble(
        two,
        items,
        ungrounded,
        spatial,
        decision,
        scalers,
        len(samples),
        time.perf_counter() - t0,
        p,
    )
    if not return_report:
        return lex
    return lex, _report(gathered, two, items, spatial, decision, p)
