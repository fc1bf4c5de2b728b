"""The compiled small-matrix helpers against numpy's LAPACK/BLAS results."""

import numpy as np
import pytest

from gsp_drake.small_matrices import dot3, invert_into, matrix_vector_into


def test_inverse_matches_numpy_and_needs_pivoting():
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = rng.normal(size=(6, 6))
        out = np.empty((6, 6))
        assert invert_into(A, out)
        np.testing.assert_allclose(out, np.linalg.inv(A), rtol=1e-9, atol=1e-12)
    A = np.eye(6)[::-1].copy()  # a zero on every diagonal place: no inverse without pivoting
    assert invert_into(A, out)
    np.testing.assert_array_equal(out, A.T)


def test_a_singular_matrix_is_refused():
    assert not invert_into(np.ones((6, 6)), np.empty((6, 6)))
    nearly = np.eye(6)
    nearly[5, 5] = 1e-16  # a pivot below 1e-14 of the norm
    assert not invert_into(nearly, np.empty((6, 6)))


def test_products():
    rng = np.random.default_rng(4)
    A, x = rng.normal(size=(3, 6)), rng.normal(size=6)
    out = np.empty(3)
    matrix_vector_into(A, x, out)
    np.testing.assert_allclose(out, A @ x, rtol=1e-12)
    assert dot3(x[:3], x[3:]) == pytest.approx(x[:3] @ x[3:], rel=1e-12)
