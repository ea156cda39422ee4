"""Small dense linear algebra written out for numba kernels (no LAPACK).

The kernels of :mod:`cooplift.riccati`, the plants and the controllers solve their small
systems here, so each factorisation exists once.  Every function is
``@njit(cache=True)`` (LAPACK through numba embeds run-time addresses, which defeats
``cache=True``), works in place on float64 arrays the caller supplies and allocates nothing.

Two forms of Gaussian elimination with partial pivoting (the first row of largest
``|a_ik|`` is the pivot) are kept because they round differently and the built-in results
depend on both to the last bit:

- :func:`lu_factor` / :func:`lu_solve` keep the factors (multipliers formed with the
  reciprocal of the pivot) for several right-hand sides, with a pivot-growth test;
- :func:`gauss_solve` eliminates one right-hand side (multipliers formed by division);
  :func:`solve3` is its 3x3 form on copies.

:func:`cholesky_inplace` and :func:`spd_inverse` factor and invert symmetric positive
definite matrices; :func:`inv3_terms` / :func:`inv3` invert a 3x3 matrix by cofactors.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift import _kernelcache

__all__ = [
    "cholesky_inplace",
    "gauss_solve",
    "inv3",
    "inv3_terms",
    "lu_factor",
    "lu_solve",
    "solve3",
    "spd_inverse",
    "store3x3",
]


@njit(cache=True)
def lu_factor(M, piv, N):  # pragma: no cover - compiled
    """In-place LU with partial pivoting of ``M[:N, :N]``; returns the pivot growth test.

    Returns the smallest ``|u_kk| / max|M|`` (0.0 when exactly singular or non-finite).
    """
    scale = 0.0
    for i in range(N):
        for j in range(N):
            v = abs(M[i, j])
            if v > scale:
                scale = v
    if not (scale > 0.0 and scale < np.inf):
        return 0.0
    rmin = np.inf
    for k in range(N):
        p = k
        amax = abs(M[k, k])
        for i in range(k + 1, N):
            v = abs(M[i, k])
            if v > amax:
                amax = v
                p = i
        piv[k] = p
        if not amax > 0.0:
            return 0.0
        r = amax / scale
        if r < rmin:
            rmin = r
        if p != k:
            for j in range(N):
                t = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = t
        inv = 1.0 / M[k, k]
        Mk = M[k]
        for i in range(k + 1, N):
            Mi = M[i]
            f = Mi[k] * inv
            Mi[k] = f
            if f != 0.0:
                for j in range(k + 1, N):
                    Mi[j] -= f * Mk[j]
    return rmin


@njit(cache=True)
def lu_solve(M, piv, N, b):  # pragma: no cover - compiled
    """Solve ``M x = b`` in place with the factors from :func:`lu_factor`."""
    for k in range(N):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(N):
        s = b[i]
        for j in range(i):
            s -= M[i, j] * b[j]
        b[i] = s
    for i in range(N - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, N):
            s -= M[i, j] * b[j]
        b[i] = s / M[i, i]


@njit(cache=True)
def cholesky_inplace(L, n):  # pragma: no cover - compiled
    """Lower Cholesky factor of ``L[:n, :n]`` in place; ``False`` if not positive definite."""
    for j in range(n):
        d = L[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0 or not d < np.inf:
            return False
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = L[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def spd_inverse(R, Rinv, L, m):  # pragma: no cover - compiled
    """``Rinv = R^-1`` for symmetric positive definite ``R`` via Cholesky (``L`` is scratch).

    Returns ``False`` when R is not numerically positive definite (condition
    estimate from the Cholesky diagonal above 1e14).
    """
    for i in range(m):
        for j in range(m):
            L[i, j] = R[i, j]
    if not cholesky_inplace(L, m):
        return False
    dmin = np.inf
    dmax = 0.0
    for i in range(m):
        if L[i, i] < dmin:
            dmin = L[i, i]
        if L[i, i] > dmax:
            dmax = L[i, i]
    if m > 0 and dmin * dmin <= 1e-14 * dmax * dmax:
        return False
    # columns of R^-1: solve L L' x = e_c
    for c in range(m):
        for i in range(m):
            s = 1.0 if i == c else 0.0
            for k in range(i):
                s -= L[i, k] * Rinv[k, c]
            Rinv[i, c] = s / L[i, i]
        for i in range(m - 1, -1, -1):
            s = Rinv[i, c]
            for k in range(i + 1, m):
                s -= L[k, i] * Rinv[k, c]
            Rinv[i, c] = s / L[i, i]
    for i in range(m):
        for j in range(i + 1, m):
            v = 0.5 * (Rinv[i, j] + Rinv[j, i])
            Rinv[i, j] = v
            Rinv[j, i] = v
    return True


@njit(cache=True)
def gauss_solve(A, b, n, tol):  # pragma: no cover - compiled
    """Solve ``A[:n, :n] x = b[:n]`` in place by Gaussian elimination with partial pivoting.

    ``A`` is overwritten (its upper triangle by ``U``; below the diagonal it holds no
    meaning) and ``b`` by the solution ``x``.  Returns ``False``, with ``A`` and ``b`` half
    eliminated, when a pivot ``|u_kk|`` is not above ``tol``; with ``tol < 0`` no pivot is
    tested (an exactly zero pivot then raises ``ZeroDivisionError``).  ``b`` may be a
    column of ``A``'s array (the augmented form ``[A | b]``): only the columns ``0 .. n - 1``
    of ``A`` are read or written.
    """
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(A[i, c]) > abs(A[p, c]):
                p = i
        if tol >= 0.0 and not abs(A[p, c]) > tol:
            return False
        if p != c:
            for j in range(c, n):
                t = A[c, j]
                A[c, j] = A[p, j]
                A[p, j] = t
            t = b[c]
            b[c] = b[p]
            b[p] = t
        for i in range(c + 1, n):
            f = A[i, c] / A[c, c]
            for j in range(c + 1, n):
                A[i, j] -= f * A[c, j]
            b[i] -= f * b[c]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]
    return True


@njit(cache=True)
def solve3(M, b, out, LU):  # pragma: no cover - compiled
    """``out = M^-1 b`` for a 3x3 ``M`` (:func:`gauss_solve` on copies; ``LU`` (3, 3) workspace)."""
    for i in range(3):
        out[i] = b[i]
        for j in range(3):
            LU[i, j] = M[i, j]
    gauss_solve(LU, out, 3, -1.0)


@njit(cache=True, inline="always")
def inv3_terms(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    """Determinant and entries of the inverse of a 3x3 matrix by cofactors.

    Returns ``(det, i00, i01, i02, i10, i11, i12, i20, i21, i22)``; when
    ``det == 0`` the nine entries are NaN.
    """
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / det if det != 0.0 else math.nan
    return (
        det,
        c00 * inv,
        (a02 * a21 - a01 * a22) * inv,
        (a01 * a12 - a02 * a11) * inv,
        c01 * inv,
        (a00 * a22 - a02 * a20) * inv,
        (a02 * a10 - a00 * a12) * inv,
        c02 * inv,
        (a01 * a20 - a00 * a21) * inv,
        (a00 * a11 - a01 * a10) * inv,
    )


@njit(cache=True, inline="always")
def store3x3(out, t):
    """Entries of the row-major 9-tuple ``t`` into the 3x3 array ``out``."""
    for i in range(3):
        for j in range(3):
            out[i, j] = t[3 * i + j]


@njit(cache=True)
def inv3(a, out):
    """Inverse of a 3x3 matrix by cofactors into ``out``; returns the determinant.

    The entries are those of :func:`inv3_terms`.  A singular matrix
    (determinant 0) fills ``out`` with NaN and returns 0.0: a caller that does
    not test the determinant carries the NaN into its result, where the loop's
    non-finite check records it, instead of reusing a stale inverse.
    """
    r = inv3_terms(a[0, 0], a[0, 1], a[0, 2], a[1, 0], a[1, 1], a[1, 2], a[2, 0], a[2, 1], a[2, 2])
    store3x3(out, r[1:])  # NaN entries when singular (inv3_terms)
    return r[0]


_kernelcache.refresh(globals())
