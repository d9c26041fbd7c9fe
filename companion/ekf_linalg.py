"""Small dense linear algebra for the cable estimator's EKF (``companion.cable_estimator``):
explicit loops over tiny numpy arrays, compiled by numba (no BLAS/LAPACK, the same arithmetic
compiled and interpreted)."""

from __future__ import annotations

import math

import numpy as np

from longline.base.jit import njit


@njit
def matmul(a, b):
    n, m, k = a.shape[0], b.shape[1], a.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for r in range(k):
                s += a[i, r] * b[r, j]
            out[i, j] = s
    return out


@njit
def matmul_t(a, b):
    """``a bᵀ``."""
    n, m, k = a.shape[0], b.shape[0], a.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for r in range(k):
                s += a[i, r] * b[j, r]
            out[i, j] = s
    return out


@njit
def cholesky(a):
    """Lower Cholesky factor of a symmetric matrix; ``ok`` False if not positive definite."""
    n = a.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return L, False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    return L, True


@njit
def chol_solve(L, b):
    """Solve ``L Lᵀ x = b`` for the columns of ``b``."""
    n, m = b.shape[0], b.shape[1]
    x = b.copy()
    for c in range(m):
        for i in range(n):
            s = x[i, c]
            for k in range(i):
                s -= L[i, k] * x[k, c]
            x[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = x[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * x[k, c]
            x[i, c] = s / L[i, i]
    return x


@njit
def skew_into(m, r, c, a, k):
    """``m[r:r+3, c:c+3] = k S(a)``."""
    m[r, c + 1] = -k * a[2]
    m[r, c + 2] = k * a[1]
    m[r + 1, c] = k * a[2]
    m[r + 1, c + 2] = -k * a[0]
    m[r + 2, c] = -k * a[1]
    m[r + 2, c + 1] = k * a[0]
