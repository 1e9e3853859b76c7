"""Small dense linear algebra for the compiled kernels (n ≈ 20): Cholesky, LU with partial
pivoting, their substitutions, and an inner product; and the Gauss–Legendre rule on [0, 1] the
laws' rim integrals use (:func:`gauss_legendre_01`, plain NumPy, at law construction).

The factorisations LAPACK's ``potrf`` / ``getrf`` compute, written as loops so that Numba compiles
them into the callers (a LAPACK call from a kernel costs more than the arithmetic at this size).
Used by the integrator's step (:mod:`rover_sim._kernels`) and by the ``coulomb`` law; NumPy
only, like the rest of this package.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._jit import njit

# A block of right-hand sides is B (n, m), one per column.  Substitutions run row by row and
# update whole rows B[i, :] (contiguous, long: the compiler vectorises them), skipping the zeros
# of the factor (M̃ of a kinematic tree is sparse) — the loop order of BLAS ``trsm`` for
# row-major data, with the same arithmetic per entry.


@lru_cache(maxsize=64)
def gauss_legendre_01(nq: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights mapped to [0, 1] (read-only, cached)."""
    x, w = np.polynomial.legendre.leggauss(nq)
    u, w = 0.5 * (x + 1.0), 0.5 * w
    u.flags.writeable = False
    w.flags.writeable = False
    return u, w


@njit
def copy1(dst, src):
    """dst[i] = src[i] (equal lengths), as a loop: NumPy's slice assignment from an array, in a
    kernel, compiles Numba's formatted shape-mismatch error (unicode and f-string machinery,
    ≈ 8 s of a first run's compile for nothing a step needs)."""
    if dst.shape[0] != src.shape[0]:
        raise ValueError("copy1: lengths differ")
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit
def copy2(dst, src):
    """dst[i, j] = src[i, j] (equal shapes), as a loop (see :func:`copy1`)."""
    if dst.shape[0] != src.shape[0] or dst.shape[1] != src.shape[1]:
        raise ValueError("copy2: shapes differ")
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@njit
def copy3(dst, src):
    """dst[i, j, k] = src[i, j, k] (equal shapes), as a loop (see :func:`copy1`)."""
    if dst.shape[0] != src.shape[0] or dst.shape[1] != src.shape[1] or \
            dst.shape[2] != src.shape[2]:
        raise ValueError("copy3: shapes differ")
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            for k in range(dst.shape[2]):
                dst[i, j, k] = src[i, j, k]


@njit
def chol(A):
    """In place: the lower triangle of A ← L with A = L Lᵀ.  False if A is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@njit(inline=True)
def _axpy_row(B, i, k, a):
    """B[i, :] −= a B[k, :]."""
    for c in range(B.shape[1]):
        B[i, c] -= a * B[k, c]


@njit(inline=True)
def _scale_row(B, i, d):
    for c in range(B.shape[1]):
        B[i, c] /= d


@njit
def chol_forward(L, B):
    """In place B ← L⁻¹ B."""
    n = L.shape[0]
    for i in range(n):
        for k in range(i):
            if L[i, k] != 0.0:
                _axpy_row(B, i, k, L[i, k])
        _scale_row(B, i, L[i, i])


@njit
def chol_backward(L, B):
    """In place B ← L⁻ᵀ B."""
    n = L.shape[0]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            if L[k, i] != 0.0:
                _axpy_row(B, i, k, L[k, i])
        _scale_row(B, i, L[i, i])


@njit
def lu(A, piv):
    """In place LU with partial pivoting (P A = L U, unit L below the diagonal); False if singular."""
    n = A.shape[0]
    for j in range(n):
        p = j
        amax = abs(A[j, j])
        for i in range(j + 1, n):
            if abs(A[i, j]) > amax:
                amax, p = abs(A[i, j]), i
        piv[j] = p
        if amax == 0.0:
            return False
        if p != j:
            for k in range(n):
                A[j, k], A[p, k] = A[p, k], A[j, k]
        inv = 1.0 / A[j, j]
        for i in range(j + 1, n):
            A[i, j] *= inv
            lij = A[i, j]
            if lij != 0.0:
                for k in range(j + 1, n):
                    A[i, k] -= lij * A[j, k]
    return True


@njit
def lu_solve(A, piv, B):
    """In place B ← A⁻¹ B from :func:`lu`'s factors."""
    n = A.shape[0]
    for j in range(n):
        p = piv[j]
        if p != j:
            for c in range(B.shape[1]):
                B[j, c], B[p, c] = B[p, c], B[j, c]
    for i in range(n):
        for k in range(i):
            if A[i, k] != 0.0:
                _axpy_row(B, i, k, A[i, k])
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            if A[i, k] != 0.0:
                _axpy_row(B, i, k, A[i, k])
        _scale_row(B, i, A[i, i])


@njit
def factor(A, symmetric, piv):
    """Cholesky if ``symmetric`` and PD (returns 1), else LU (2); 0 if singular.  In place."""
    if symmetric:
        W = A.copy()
        if chol(W):
            copy2(A, W)
            return 1
    return 2 if lu(A, piv) else 0


@njit
def fsolve(A, kind, piv, B):
    """In place B ← A⁻¹ B with A factored by :func:`factor` (kind 1 or 2), or kind 3: A is the
    Cholesky factor of the reversed matrix (Π M̃ Πᵀ = L Lᵀ, Π reverses the order: :func:`dyn_build`)."""
    if kind == 1:
        chol_forward(A, B)
        chol_backward(A, B)
    elif kind == 3:
        Br = B[::-1].copy()
        chol_forward(A, Br)
        chol_backward(A, Br)
        copy2(B, Br[::-1])
    else:
        lu_solve(A, piv, B)


@njit(reduce=True)
def dot(a, b):
    """a·b, vectorised (the compiler may reassociate this sum: contact_laws._jit)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s
