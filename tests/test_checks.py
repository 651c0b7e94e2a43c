"""The shared argument checks (mirrorsim/_checks.py)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from mirrorsim._checks import check_square, check_vector


def test_check_vector_shapes_and_messages():
    assert_array_equal(check_vector(2.5, 1, "x"), [2.5])
    assert_array_equal(check_vector([1, 2], 2, "x"), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"x must have shape \(3,\), found \(2,\)"):
        check_vector([1, 2], 3, "x")
    with pytest.raises(ValueError, match="u must be finite"):
        check_vector([1.0, np.nan], 2, "u")


def test_check_square_scalar_none_and_messages():
    assert_array_equal(check_square(0.5, 2, "C"), 0.5 * np.eye(2))
    assert_array_equal(check_square(None, 3, "K"), np.zeros((3, 3)))
    assert_array_equal(check_square(None, 2, "K", default=2.0), 2.0 * np.eye(2))
    m = np.array([[1.0, 0.2], [0.2, 3.0]])
    assert_array_equal(check_square(m, 2, "Q"), m)
    with pytest.raises(
        ValueError, match=r"Q must have shape \(3, 3\) or be a scalar, found \(2, 2\)"
    ):
        check_square(m, 3, "Q")
