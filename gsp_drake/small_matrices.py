"""Compiled linear algebra on the few small dense matrices (6 x 6, 3-vectors) of every control
step. numba's ``np.linalg`` and ``@`` call LAPACK and BLAS, whose per-call overhead and
workspace allocation cost more than the arithmetic at these sizes (measured in
``leg_space_kernel``: 6.1 µs a call with them, 3.9 µs without); these loops do the same
arithmetic with no calls out. ``invert_into`` is the one inverse of the leg Jacobian: the
leg-space model's and the FK estimator's condition number (``lm_kernels``) both use it."""

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def invert_into(A: NDArray[np.float64], out: NDArray[np.float64]) -> bool:
    """out = A⁻¹ for A (n, n): Gaussian elimination with partial pivoting on [A | I], then
    back substitution. False (out left undefined) where A is singular to working precision:
    a pivot at most 1e-14 of A's Frobenius norm."""
    n = A.shape[0]
    width = 2 * n
    M = np.zeros((n, width))  # [A | I], reduced to [U | L⁻¹ P]
    norm = 0.0
    for i in range(n):
        for j in range(n):
            M[i, j] = A[i, j]
            norm += A[i, j] * A[i, j]
        M[i, n + i] = 1.0
    scale = np.sqrt(norm)
    for col in range(n):
        pivot = col
        for i in range(col + 1, n):
            if abs(M[i, col]) > abs(M[pivot, col]):
                pivot = i
        if not abs(M[pivot, col]) > 1e-14 * scale:
            return False
        if pivot != col:
            for j in range(col, width):
                M[col, j], M[pivot, j] = M[pivot, j], M[col, j]
        d = M[col, col]
        for i in range(col + 1, n):
            factor = M[i, col] / d
            if factor != 0.0:
                for j in range(col, width):
                    M[i, j] -= factor * M[col, j]
    for i in range(n - 1, -1, -1):  # back substitution on the n right-hand sides
        for c in range(n):
            acc = M[i, n + c]
            for j in range(i + 1, n):
                acc -= M[i, j] * out[j, c]
            out[i, c] = acc / M[i, i]
    return True


@njit(cache=True)
def matrix_vector_into(A: NDArray[np.float64], x: NDArray[np.float64],
                       out: NDArray[np.float64]) -> None:
    """out = A x for A (m, n)."""
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * x[j]
        out[i] = acc


@njit(cache=True)
def dot3(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """a · b of 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
