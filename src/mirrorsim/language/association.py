"""Word-to-meaning association (thesis 4.3.2, Fig. 4.5, Eq. 4.3-4.4).

Two steps, as in the thesis:

1. **Bootstrap** (:func:`bhattacharyya_matrix`, :func:`bootstrap_classes`): for every word
   ``s`` and channel ``j`` the Bhattacharyya distance ``d_js`` between the word's positive
   Gaussian and its background (both from :mod:`mirrorsim.language.mil`) and the error bound
   ``sqrt(P1 P2) exp(-d_js)``. ERRATA, 4.3.2 "maximize the classification error" (refuted as
   printed, confirmed as a typo): a word is associated with the channel where the two models
   are *most separable*, the largest distance (smallest error bound); words whose largest
   distance is below a threshold go to the ungrounded class.
2. **HMM** (:class:`HMMParams`, :func:`forward_backward`, :func:`baum_welch`): hidden states
   are the semantic classes (the channels plus the ungrounded class), transitions are the
   pseudo-syntax ``A``, and each state emits the word with probability ``B[j, s]`` and the
   referent's features with the word's Gaussian of that channel.

The feature emission is used as a likelihood *ratio*: ``log N(f^j | mu+_js, S+_js) - log
N(f^j | mu-_js, S-_js)`` for a channel state, 0 for the ungrounded state. This is the
thesis's ``p(F_k | C_t = j, w_t = s)`` when the channels that the word does not describe
follow their backgrounds: ``N(f^j|+) prod_{m != j} N(f^m|-) = [N(f^j|+) / N(f^j|-)] prod_m
N(f^m|-)``, and the last product does not depend on the state, so it drops out of every
posterior. It also makes channels of different dimension comparable.

ERRATA, Eq. 4.3-4.4 (confirmed): the pair posterior uses the *next* word and beta at t+1,
``eps_t(i, j) ∝ alpha_t(i) a_ij b_{j,w_{t+1}} N(f^j | mu_{j,w_{t+1}}, S_{j,w_{t+1}})
beta_{t+1}(j)``; the printed ``b_{js}`` with ``s = w_t`` and ``beta_t(j)`` is not the
posterior of ``(C_t, C_{t+1})``. The oracle test enumerates every path of short sequences.

Everything runs in log space over a padded batch of sequences, one loop over time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from mirrorsim.gaussian import (
    Moment,
    bhattacharyya_distance,
    bhattacharyya_error_bound,
    mahalanobis,
)

__all__ = [
    "UNGROUNDED",
    "HMMParams",
    "Posteriors",
    "BaumWelchResult",
    "bhattacharyya_matrix",
    "error_bound_matrix",
    "bootstrap_classes",
    "initial_hmm",
    "forward_backward",
    "brute_force_posteriors",
    "baum_welch",
    "word_class_posteriors",
    "fitting_costs",
]

Array = NDArray[np.float64]

#: Name of the class of words that are not grounded in any sensory channel.
UNGROUNDED = "ungrounded"


def bhattacharyya_matrix(
    positive: Mapping[str, Mapping[str, Moment]],
    background: Mapping[str, Mapping[str, Moment]],
    words: Sequence[str],
    channels: Sequence[str],
) -> Array:
    """Bhattacharyya distance ``d[s, j]`` between each word's positive and background model.

    Parameters
    ----------
    positive, background : mapping word -> channel -> Moment
    words : sequence of str, length W
    channels : sequence of str, length M

    Returns
    -------
    ndarray, shape (W, M)
    """
    d = np.zeros((len(words), len(channels)))
    for a, w in enumerate(words):
        for b, c in enumerate(channels):
            d[a, b] = bhattacharyya_distance(positive[w][c], background[w][c])
    return d


def error_bound_matrix(distances: Array, prior: float = 0.5) -> Array:
    """Bhattacharyya error bound ``sqrt(P1 P2) exp(-d)`` elementwise (thesis 4.3.2).

    Same as :func:`mirrorsim.gaussian.bhattacharyya_error_bound` applied to each pair.
    """
    if not 0.0 <= prior <= 1.0:
        raise ValueError(f"prior: expected a value in [0, 1], found {prior}")
    return np.sqrt(prior * (1.0 - prior)) * np.exp(-np.asarray(distances, dtype=float))


def pair_error_bound(p: Moment, q: Moment, prior: float = 0.5) -> float:
    """The error bound of one pair of Gaussians (thin alias of mirrorsim.gaussian)."""
    return bhattacharyya_error_bound(p, q, prior)


def bootstrap_classes(distances: Array, threshold: float) -> tuple[Array, NDArray[np.int_]]:
    """Association scores with the ungrounded class, and each word's bootstrap class.

    Parameters
    ----------
    distances : ndarray, shape (W, M)
    threshold : float
        A word whose largest distance is below it is ungrounded.

    Returns
    -------
    scores : ndarray, shape (W, M + 1)
        ``[d_s1, ..., d_sM, threshold]``: the ungrounded class scores the threshold, so the
        argmax is the channel of largest distance when it exceeds the threshold.
    classes : ndarray of int, shape (W,)
        Index into ``channels + [UNGROUNDED]``.
    """
    d = np.asarray(distances, dtype=float)
    scores = np.concatenate([d, np.full((d.shape[0], 1), float(threshold))], axis=1)
    return scores, np.argmax(scores, axis=1)


class HMMParams(NamedTuple):
    """The word-to-meaning HMM of Fig. 4.5.

    Attributes
    ----------
    start : ndarray, shape (K,)
        ``p(C_1)``.
    trans : ndarray, shape (K, K + 1)
        ``a_ij`` and, in the last column, the probability of ending after class i; each row
        sums to 1.
    emit : ndarray, shape (K, W)
        ``b_js = p(w = s | C = j)``; each row sums to 1.
    """

    start: Array
    trans: Array
    emit: Array


class Posteriors(NamedTuple):
    """Output of :func:`forward_backward` for a batch of N sequences padded to length T.

    Attributes
    ----------
    log_likelihood : ndarray, shape (N,)
    state : ndarray, shape (N, T, K)
        ``lambda_t(i) = p(C_t = i | words, features)``; zero on padding.
    pair : ndarray, shape (N, T - 1, K, K)
        ``eps_t(i, j) = p(C_t = i, C_{t+1} = j | ...)``; zero on padding.
    """

    log_likelihood: Array
    state: Array
    pair: Array


class BaumWelchResult(NamedTuple):
    """Output of :func:`baum_welch`."""

    params: HMMParams
    log_likelihood: Array
    n_iter: int
    converged: bool
    posteriors: Posteriors


def initial_hmm(scores: Array, smoothing: float = 1e-3) -> HMMParams:
    """Initial HMM of 4.3.2: ``a^0_ij = 1/K`` and ``b^0_js = d_js / sum_s d_js``.

    Parameters
    ----------
    scores : ndarray, shape (W, K)
        Association scores (from :func:`bootstrap_classes`), non-negative.
    smoothing : float
        Added to every score so no emission starts at zero.
    """
    s = np.clip(np.asarray(scores, dtype=float), 0.0, None).T + smoothing  # (K, W)
    k = s.shape[0]
    emit = s / s.sum(axis=1, keepdims=True)
    trans = np.full((k, k + 1), 1.0 / (k + 1))
    return HMMParams(np.full(k, 1.0 / k), trans, emit)


def _pad(
    seqs: Sequence[NDArray[np.int_]], feats: Sequence[Array], k: int
) -> tuple[NDArray, Array, NDArray]:
    n = len(seqs)
    lengths = np.array([len(s) for s in seqs], dtype=int)
    if np.any(lengths < 1):
        raise ValueError("every sequence must have at least one word")
    t = int(lengths.max())
    words = np.zeros((n, t), dtype=int)
    ef = np.zeros((n, t, k))
    for i, (s, f) in enumerate(zip(seqs, feats, strict=True)):
        f = np.asarray(f, dtype=float)
        if f.shape != (len(s), k):
            raise ValueError(
                f"sequence {i}: expected feature log-likelihoods of shape ({len(s)}, {k}), found {f.shape}"
            )
        words[i, : len(s)] = s
        ef[i, : len(s)] = f
    return words, ef, lengths


def forward_backward(
    params: HMMParams, words: Sequence[NDArray[np.int_]], log_feat: Sequence[Array]
) -> Posteriors:
    """Forward-backward in log space over a batch (thesis Eq. 4.3-4.4, ERRATA fixed).

    Parameters
    ----------
    params : HMMParams
    words : sequence of int arrays, each (T_n,)
        Word indices into the emission columns.
    log_feat : sequence of arrays, each (T_n, K)
        ``log p(F | C_t = j, w_t)`` up to a state-independent constant (the likelihood
        ratio described in the module docstring).

    Returns
    -------
    Posteriors
    """
    with np.errstate(divide="ignore"):
        ls, lt, le = np.log(params.start), np.log(params.trans), np.log(params.emit)
    k = ls.shape[0]
    w, ef, lengths = _pad(words, log_feat, k)
    n, t = w.shape
    obs = le.T[w] + ef  # (N, T, K): log b_{j, w_t} + log N(f^j | ...)
    la = np.zeros((n, t, k))
    la[:, 0] = ls + obs[:, 0]
    trans = lt[:, :k]
    stop = lt[:, k]
    for s in range(1, t):
        la[:, s] = logsumexp(la[:, s - 1, :, None] + trans[None], axis=1) + obs[:, s]
    last = la[np.arange(n), lengths - 1]
    loglik = logsumexp(last + stop, axis=1)
    lb = np.zeros((n, t, k))
    for s in range(t - 1, -1, -1):
        is_last = (lengths - 1) == s
        if s < t - 1:
            rec = logsumexp(trans[None] + (obs[:, s + 1] + lb[:, s + 1])[:, None, :], axis=2)
        else:
            rec = np.zeros((n, k))
        lb[:, s] = np.where(
            is_last[:, None], stop[None], np.where((s < lengths - 1)[:, None], rec, 0.0)
        )
    valid = np.arange(t)[None, :] < lengths[:, None]
    state = np.where(valid[..., None], np.exp(la + lb - loglik[:, None, None]), 0.0)
    if t > 1:
        # ERRATA Eq. 4.3: next word w_{t+1} and beta_{t+1}.
        lp = la[:, :-1, :, None] + trans[None, None] + (obs[:, 1:] + lb[:, 1:])[:, :, None, :]
        pvalid = np.arange(t - 1)[None, :] < (lengths - 1)[:, None]
        pair = np.where(pvalid[..., None, None], np.exp(lp - loglik[:, None, None, None]), 0.0)
    else:
        pair = np.zeros((n, 0, k, k))
    return Posteriors(loglik, state, pair)


def brute_force_posteriors(
    params: HMMParams, words: NDArray[np.int_], log_feat: Array
) -> Posteriors:
    """Exact posteriors of one short sequence by enumerating all K^T paths (test oracle)."""
    import itertools

    k = len(params.start)
    t = len(words)
    paths = list(itertools.product(range(k), repeat=t))
    logp = np.empty(len(paths))
    for a, path in enumerate(paths):
        v = np.log(params.start[path[0]])
        for s, c in enumerate(path):
            if s > 0:
                v += np.log(params.trans[path[s - 1], c])
            v += np.log(params.emit[c, words[s]]) + log_feat[s, c]
        logp[a] = v + np.log(params.trans[path[-1], k])
    ll = logsumexp(logp)
    p = np.exp(logp - ll)
    state = np.zeros((1, t, k))
    pair = np.zeros((1, max(t - 1, 0), k, k))
    for a, path in enumerate(paths):
        for s, c in enumerate(path):
            state[0, s, c] += p[a]
            if s < t - 1:
                pair[0, s, c, path[s + 1]] += p[a]
    return Posteriors(np.array([ll]), state, pair)


def baum_welch(
    params: HMMParams,
    words: Sequence[NDArray[np.int_]],
    log_feat: Sequence[Array],
    *,
    max_iter: int = 50,
    tol: float = 1e-6,
    pseudo_count: float = 1e-3,
    fixed_emission_mask: Array | None = None,
) -> BaumWelchResult:
    """Modified Baum-Welch of 4.3.2: ``a_ij = sum_t eps_t(i,j) / sum_t lambda_t(i)``,
    ``b_js = sum_{t: w_t = s} lambda_t(j) / sum_t lambda_t(j)``.

    The feature Gaussians stay fixed (they come from the multiple-instance step); the end
    column of ``trans`` is re-estimated from ``lambda_{T}``. A small Dirichlet pseudo-count
    keeps every probability positive.

    Parameters
    ----------
    params : HMMParams
        Initial values (:func:`initial_hmm`).
    words, log_feat : as in :func:`forward_backward`
    max_iter, tol : int, float
        Stop when the total log-likelihood rises by less than ``tol`` (relative).
    fixed_emission_mask : ndarray of bool, shape (K, W), optional
        Emissions forced to (near) zero where False (e.g. words without a Gaussian in a
        channel).
    """
    k, nw = params.emit.shape
    hist: list[float] = []
    converged = False
    post = forward_backward(params, words, log_feat)
    w, _, lengths = _pad(words, log_feat, k)
    n = len(lengths)
    for _ in range(max_iter):
        hist.append(float(post.log_likelihood.sum()))
        if len(hist) > 1 and hist[-1] - hist[-2] <= tol * max(1.0, abs(hist[-1])):
            converged = True
            break
        start = post.state[:, 0].sum(axis=0) + pseudo_count
        start /= start.sum()
        trans = np.zeros((k, k + 1))
        trans[:, :k] = post.pair.sum(axis=(0, 1))
        trans[:, k] = post.state[np.arange(n), lengths - 1].sum(axis=0)
        trans += pseudo_count
        trans /= trans.sum(axis=1, keepdims=True)
        emit = np.zeros((k, nw))
        flat_w = w.reshape(-1)
        flat_s = post.state.reshape(-1, k)
        np.add.at(emit.T, flat_w, flat_s)
        emit += pseudo_count
        if fixed_emission_mask is not None:
            emit = np.where(fixed_emission_mask, emit, 1e-12)
        emit /= emit.sum(axis=1, keepdims=True)
        params = HMMParams(start, trans, emit)
        post = forward_backward(params, words, log_feat)
    return BaumWelchResult(params, np.asarray(hist), len(hist), converged, post)


def word_class_posteriors(
    post: Posteriors, words: Sequence[NDArray[np.int_]], n_words: int
) -> Array:
    """Average ``p(C_t = j | ...)`` over the occurrences of each word (Fig. 4.6 b).

    Returns
    -------
    ndarray, shape (W, K)
        Rows of words that never occur are zero.
    """
    k = post.state.shape[2]
    out = np.zeros((n_words, k))
    counts = np.zeros(n_words)
    for i, s in enumerate(words):
        np.add.at(out, s, post.state[i, : len(s)])
        np.add.at(counts, s, 1.0)
    return out / np.maximum(counts, 1.0)[:, None]


def fitting_costs(
    items: Sequence[tuple[str, Moment]],
    objects: Sequence[Mapping[str, Array]],
    salience: Array | None = None,
    *,
    floor: float = 1e-6,
) -> Array:
    """The fitting function of 4.3.2 / 4.3.5 for every object of a scene.

    ``cost(o) = sum_i sqrt((f_o - mu_i)^T S_i^-1 (f_o - mu_i)) / phi_o`` over the grounded
    words ``i`` of the phrase, each a (channel, Gaussian); the object of least cost is the
    referent.

    Parameters
    ----------
    items : sequence of (channel, Moment)
    objects : sequence of mappings channel -> feature vector (``ObjectFeatures`` works)
    salience : ndarray, shape (n_objects,), optional
        Uniform when omitted; floored at ``floor`` so unattended objects keep a finite cost.

    Returns
    -------
    ndarray, shape (n_objects,)
    """
    n = len(objects)
    total = np.zeros(n)
    for channel, g in items:
        f = np.stack([np.asarray(o[channel], dtype=float) for o in objects])
        total += np.asarray(mahalanobis(f, g)).reshape(n)
    phi = np.full(n, 1.0 / n) if salience is None else np.asarray(salience, dtype=float)
    return (total + 1e-9) / np.maximum(phi, floor)
