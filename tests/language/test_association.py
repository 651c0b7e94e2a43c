"""Bhattacharyya association and the word-to-meaning HMM (thesis 4.3.2, Eq. 4.3-4.4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.gaussian import Moment, bhattacharyya_distance
from mirrorsim.language.association import (
    HMMParams,
    baum_welch,
    bhattacharyya_matrix,
    bootstrap_classes,
    brute_force_posteriors,
    error_bound_matrix,
    fitting_costs,
    forward_backward,
    initial_hmm,
    word_class_posteriors,
)

RTOL = 1e-9
ATOL = 1e-12


def _random_hmm(rng, k, w):
    return HMMParams(
        rng.dirichlet(np.ones(k)),
        rng.dirichlet(np.ones(k + 1), size=k),
        rng.dirichlet(np.ones(w), size=k),
    )


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 3), t=st.integers(1, 5))
def test_forward_backward_equals_brute_force(seed, k, t):
    rng = np.random.default_rng(seed)
    params = _random_hmm(rng, k, 4)
    words = rng.integers(0, 4, size=t)
    feats = rng.normal(size=(t, k)) * 3
    post = forward_backward(params, [words], [feats])
    ref = brute_force_posteriors(params, words, feats)
    assert_allclose(post.log_likelihood, ref.log_likelihood, rtol=RTOL)
    assert_allclose(post.state, ref.state, rtol=RTOL, atol=ATOL)
    assert_allclose(post.pair, ref.pair, rtol=RTOL, atol=ATOL)


def test_batch_padding_does_not_change_posteriors(rng):
    params = _random_hmm(rng, 3, 5)
    seqs = [rng.integers(0, 5, size=n) for n in (1, 4, 2, 6)]
    feats = [rng.normal(size=(len(s), 3)) for s in seqs]
    batch = forward_backward(params, seqs, feats)
    for i, (s, f) in enumerate(zip(seqs, feats, strict=True)):
        one = forward_backward(params, [s], [f])
        assert_allclose(batch.log_likelihood[i], one.log_likelihood[0], rtol=RTOL)
        assert_allclose(batch.state[i, : len(s)], one.state[0], rtol=RTOL, atol=ATOL)
        assert np.all(batch.state[i, len(s) :] == 0)


def test_baum_welch_increases_likelihood_and_normalises(rng):
    params = _random_hmm(rng, 3, 6)
    seqs = [rng.integers(0, 6, size=int(rng.integers(1, 7))) for _ in range(40)]
    feats = [rng.normal(size=(len(s), 3)) for s in seqs]
    res = baum_welch(params, seqs, feats, max_iter=30, pseudo_count=0.0)
    assert np.all(np.diff(res.log_likelihood) >= -1e-8)
    assert_allclose(res.params.trans.sum(axis=1), 1.0)
    assert_allclose(res.params.emit.sum(axis=1), 1.0)
    assert_allclose(res.params.start.sum(), 1.0)


def test_syntax_corrects_an_ambiguous_word():
    """A word with no feature evidence is put in the class its position implies (Fig. 4.6).

    Classes: 0 colour, 1 shape, 2 ungrounded. Utterances "the COLOUR SHAPE"; the word
    "circle" (index 4) has flat feature evidence but always follows a colour word.
    """
    rng = np.random.default_rng(0)
    vocab = ["the", "red", "blue", "square", "circle"]
    seqs, feats = [], []
    for _ in range(60):
        c = int(rng.integers(1, 3))
        s = int(rng.choice([3, 4]))
        seqs.append(np.array([0, c, s]))
        f = np.zeros((3, 3))
        f[1, 0] = 5.0  # colour words fit colour
        f[2, 1] = 5.0 if s == 3 else 0.0  # "square" fits shape, "circle" has no evidence
        feats.append(f)
    # bootstrap scores (W, K): "circle" looks ungrounded / colour-ish at first
    scores = np.array(
        [[0.0, 0.0, 1.0], [3.0, 0.1, 1.0], [3.0, 0.1, 1.0], [0.1, 3.0, 1.0], [0.6, 0.5, 1.0]]
    )
    _, boot = bootstrap_classes(scores[:, :2], 1.0)
    assert boot[4] == 2  # ungrounded before the HMM
    res = baum_welch(initial_hmm(scores), seqs, feats, max_iter=50)
    after = word_class_posteriors(res.posteriors, seqs, len(vocab))
    assert np.argmax(after[4]) == 1
    assert np.argmax(after[0]) == 2


def test_bhattacharyya_matrix_and_bound():
    pos = {
        "red": {"colour": Moment(np.ones(2), np.eye(2)), "shape": Moment(np.zeros(2), np.eye(2))}
    }
    bg = {
        "red": {"colour": Moment(np.zeros(2), np.eye(2)), "shape": Moment(np.zeros(2), np.eye(2))}
    }
    d = bhattacharyya_matrix(pos, bg, ["red"], ["colour", "shape"])
    assert_allclose(
        d, [[bhattacharyya_distance(pos["red"]["colour"], bg["red"]["colour"]), 0.0]], atol=ATOL
    )
    assert_allclose(d[0, 0], 2 / 8)
    assert_allclose(error_bound_matrix(d), 0.5 * np.exp(-d))
    scores, cls = bootstrap_classes(d, 0.1)
    assert cls[0] == 0 and scores.shape == (1, 3)
    with pytest.raises(ValueError):
        error_bound_matrix(d, prior=2.0)


def test_fitting_costs_pick_the_matching_salient_object():
    g = Moment(np.array([1.0, 0.0, 0.0]), 0.01 * np.eye(3))
    objs = [{"colour": np.array([1.0, 0.0, 0.0])}, {"colour": np.array([0.0, 0.0, 1.0])}]
    assert np.argmin(fitting_costs([("colour", g)], objs, np.array([0.5, 0.5]))) == 0
    assert np.argmin(fitting_costs([], objs, np.array([0.2, 0.8]))) == 1
