"""Calibration of the label posterior: ECE, the tempered posterior, the fitted temperature."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.understand import calibration as C

#: The fitted temperature against the true one (grid of 33 points over 0.5-128, ratio 1.19).
TAU_RTOL = 0.3


def _calibrated(rng, n, M=4, spread=2.0):
    """Logits ``l`` and labels drawn from ``softmax(l)``: ``softmax(l)`` is calibrated."""
    logits = spread * rng.standard_normal((n, M))
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    y = np.array([rng.choice(M, p=row) for row in p])
    return logits, p, y


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("true_tau", [1.0, 5.0])
@pytest.mark.parametrize("score", ["brier", "log"])
def test_fit_temperature_recovers_an_over_confident_posterior(seed, true_tau, score):
    rng = np.random.default_rng(seed)
    logits, _, y = _calibrated(rng, 3000)
    evs = [true_tau * row[None, :] for row in logits]  # one-frame recordings, too sure by tau
    tau, scores = C.fit_temperature(evs, y, score=score)
    assert_allclose(tau, true_tau, rtol=TAU_RTOL)
    assert scores[tau] == min(scores.values())


def test_tempered_posterior_is_the_power_likelihood():
    rng = np.random.default_rng(3)
    ev = rng.normal(0, 20, (7, 3))
    ev[2, 1] = -np.inf  # a model that lost every particle
    prior = np.array([0.5, 0.3, 0.2])
    p = C.tempered_posterior(ev, 2.5, np.log(prior))
    want = prior * np.exp((ev - ev.max(axis=1, keepdims=True)) / 2.5)
    assert_allclose(p, want / want.sum(axis=1, keepdims=True), rtol=1e-12)
    assert p[2, 1] == 0.0
    assert_allclose(C.tempered_posterior(ev, 1.0).sum(axis=1), 1.0)


def test_ece_of_a_calibrated_predictor_is_small_and_of_an_over_confident_one_large():
    rng = np.random.default_rng(4)
    logits, p, y = _calibrated(rng, 20000)
    assert C.expected_calibration_error(p, y) < 0.02
    hot = C.tempered_posterior(5.0 * logits, 1.0)
    assert C.expected_calibration_error(hot, y) > 0.1
    assert C.expected_calibration_error(C.tempered_posterior(5.0 * logits, 5.0), y) < 0.02


def test_fit_temperature_refuses_mismatched_input():
    with pytest.raises(ValueError, match="one true index per recording"):
        C.fit_temperature([np.zeros((3, 2))], np.array([0, 1]))
    with pytest.raises(ValueError, match="score"):
        C.fit_temperature([np.zeros((3, 2))], np.array([0]), score="ece")
