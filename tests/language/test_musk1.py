"""MILGaussian on the real MUSK1 bags: bag-level cross-validation (folds split bags)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.model_selection import StratifiedKFold

from mirrorsim.language.mil import MILGaussian, read_musk1


def _cv(bags, y, folds, repeats, **kw):
    accs = []
    for rep in range(repeats):
        for tr, te in StratifiedKFold(folds, shuffle=True, random_state=rep).split(
            np.zeros(len(y)), y
        ):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = MILGaussian(random_state=rep, **kw).fit([bags[i] for i in tr], y[tr])
            accs.append(np.mean(m.predict([bags[i] for i in te]) == y[te]))
    return float(np.mean(accs))


def test_read_musk1(shared_data):
    bags, y, names = read_musk1(shared_data / "musk1" / "musk1.data")
    assert len(bags) == 92 and int(y.sum()) == 47 and sum(len(b) for b in bags) == 476
    assert all(b.shape[1] == 166 for b in bags)


def test_short_cv_beats_chance(shared_data):
    bags, y, _ = read_musk1(shared_data / "musk1" / "musk1.data")
    acc = _cv(bags, y, folds=5, repeats=1, n_init=3, max_iter=30, reg_covar=0.1)
    assert acc > 0.6


def test_short_cv_em_dd(shared_data):
    """EM-DD (diagonal Gaussian concept fitted against the negatives) on 5 folds."""
    bags, y, _ = read_musk1(shared_data / "musk1" / "musk1.data")
    acc = _cv(bags, y, folds=5, repeats=1, m_step="dd", n_init=2, reg_covar=0.1)
    assert acc > 0.75


@pytest.mark.slow
def test_full_cv_em_dd(shared_data):
    """The benchmark's setting: bag-level 10-fold CV x 5 (measured 88.3 %, see docs)."""
    bags, y, _ = read_musk1(shared_data / "musk1" / "musk1.data")
    acc = _cv(bags, y, folds=10, repeats=5, m_step="dd", n_init=40, reg_covar=0.1)
    assert acc > 0.87


@pytest.mark.slow
def test_full_cv(shared_data):
    bags, y, _ = read_musk1(shared_data / "musk1" / "musk1.data")
    acc = _cv(bags, y, folds=10, repeats=5, reg_covar=0.1)
    assert acc > 0.7
