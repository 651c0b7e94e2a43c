"""Joint attention: salience from the pointing angle and the spread test (thesis 4.3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from mirrorsim.language.attention import (
    AttentionParams,
    attend,
    concentrated_salience,
    effective_number,
    pointing_angles,
    salience,
    simulate_pointing,
)
from mirrorsim.language.features import Pointing

ATOL = 1e-12


def test_angles_closed_form():
    p = Pointing.make([0, 0], [1, 0])
    cents = np.array([[10, 0], [10, 10], [0, 5], [-3, 0], [0, -7]])
    assert_allclose(
        pointing_angles(p, cents), [0, np.pi / 4, np.pi / 2, np.pi, np.pi / 2], atol=ATOL
    )


def test_salience_is_a_gaussian_in_the_angle():
    p = Pointing.make([0, 0], [0, -1])  # pointing up the image
    cents = np.array([[0, -100], [100 * np.tan(np.deg2rad(10)), -100], [0, 50]])
    params = AttentionParams(sigma_deg=10.0)
    s = salience(p, cents, params)
    w = np.exp(-0.5 * np.array([0.0, 1.0, 18.0]) ** 2)
    assert_allclose(s, w / w.sum(), atol=1e-12)
    assert_allclose(s.sum(), 1.0)


def test_salience_decreases_with_angle(rng):
    p = Pointing.make([320, 470], [0, -1])
    ang = np.sort(rng.uniform(0, np.pi, 6))
    cents = np.array([320, 470]) + 150 * np.c_[np.sin(ang), -np.cos(ang)]
    s = salience(p, cents)
    assert np.all(np.diff(s) <= 1e-15)


@settings(max_examples=40, deadline=None)
@given(
    rot=st.floats(-np.pi, np.pi),
    shift=st.tuples(st.floats(-200, 200), st.floats(-200, 200)),
    seed=st.integers(0, 10_000),
)
def test_salience_is_invariant_to_rigid_motions(rot, shift, seed):
    rng = np.random.default_rng(seed)
    cents = rng.uniform(0, 400, (4, 2))
    o, d = rng.uniform(0, 400, 2), rng.normal(size=2)
    if np.linalg.norm(d) < 1e-3:
        d = np.array([1.0, 0.0])
    R = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]])
    s0 = salience(Pointing.make(o, d), cents)
    s1 = salience(Pointing.make(R @ o + shift, R @ d), cents @ R.T + np.asarray(shift))
    assert_allclose(s1, s0, atol=1e-9)


def test_spread_test_discards_ambiguous_pointing():
    p = Pointing.make([0, 0], [1, 0])
    clear = np.array([[100, 0], [100, 60], [0, 100]])
    a = attend(p, clear)
    assert a.focused and a.salience.argmax() == 0
    # three objects close to the ray: the salience is split, the sample is discarded
    split = np.array([[100, 8], [100, 0], [100, -8], [0, 100]])
    b = attend(p, split)
    assert not b.focused and "too spread" in b.reason
    assert effective_number(b.salience) > 2.5
    # two objects symmetric about the ray: peak 0.5, two effective objects; a stricter
    # setting discards it
    pair = attend(p, np.array([[100, 5], [100, -5], [0, 100]]), AttentionParams(min_peak=0.6))
    assert not pair.focused and "peak 0.50" in pair.reason
    assert effective_number(pair.salience) == pytest.approx(2.0, abs=1e-3)
    # the ray misses everything
    c = attend(p, np.array([[0, 100], [-50, 10]]))
    assert not c.focused and "no object" in c.reason


def test_effective_number_and_concentrated_salience():
    assert effective_number(np.array([1.0, 0, 0])) == pytest.approx(1.0)
    assert effective_number(np.full(4, 0.25)) == pytest.approx(4.0)
    s = concentrated_salience(3, 1, 0.8)
    assert_allclose(s, [0.1, 0.8, 0.1])
    with pytest.raises(ValueError):
        concentrated_salience(3, 3)


@pytest.mark.parametrize("seed", range(5))
def test_simulated_pointing_is_inside_the_image_and_aims_at_the_target(seed):
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(200):
        target = rng.uniform([50, 50], [590, 430])
        others = rng.uniform([0, 0], [640, 480], (3, 2))
        p = simulate_pointing(rng, target, (640, 480), noise_deg=5.0, others=others)
        assert 0 <= p.origin[0] <= 640 and 0 <= p.origin[1] <= 480
        assert_allclose(np.linalg.norm(p.direction), 1.0)
        errors.append(np.rad2deg(pointing_angles(p, target[None])[0]))
    # the angular error is the injected noise: |N(0, 5 deg)| has mean 5 sqrt(2 / pi) = 3.99
    assert np.mean(errors) == pytest.approx(5 * np.sqrt(2 / np.pi), rel=0.15)


def test_cooperative_hand_separates_the_target(rng):
    """Choosing the hand position by the angular gap makes the spread test pass more often."""
    params = AttentionParams()
    passed = {True: 0, False: 0}
    for _ in range(300):
        cents = rng.uniform([40, 40], [600, 300], (4, 2))
        for coop in (True, False):
            p = simulate_pointing(
                rng, cents[0], (640, 480), 0.0, others=cents[1:] if coop else None
            )
            passed[coop] += attend(p, cents, params).focused
    assert passed[True] > passed[False]


def test_pointing_validation():
    with pytest.raises(ValueError, match="non-zero"):
        Pointing.make([0, 0], [0, 0])
    with pytest.raises(ValueError):
        Pointing.make([0, np.nan], [1, 0])
    assert_allclose(Pointing.make([1, 2], [3, 4]).direction, [0.6, 0.8])


def test_pointing_sigma_estimate_follows_the_pointers_precision():
    from mirrorsim.language.attention import estimate_pointing_sigma
    from mirrorsim.language.features import Pointing

    rng = np.random.default_rng(0)
    est = {}
    for noise in (3.0, 8.0):
        gestures = []
        for _ in range(200):
            cents = rng.uniform(50, 590, (4, 2))
            origin = np.array([rng.uniform(0, 640), 479.0])
            d = cents[0] - origin
            a = np.arctan2(d[1], d[0]) + np.deg2rad(noise) * rng.standard_normal()
            gestures.append((Pointing.make(origin, [np.cos(a), np.sin(a)]), cents))
        est[noise] = estimate_pointing_sigma(gestures)
    assert 2.0 <= est[3.0] < est[8.0] <= 10.0
    assert abs(est[3.0] - 3.0) < 1.5 and abs(est[8.0] - 8.0) < 2.5
    assert estimate_pointing_sigma(gestures[:5]) is None  # too few gestures
