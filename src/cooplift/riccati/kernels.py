"""Numba kernels for warm-started Newton–Kleinman on small dense CARE blocks.

Every kernel is ``@njit(cache=True)`` and calls **no LAPACK** (numba's
``np.linalg`` embeds run-time addresses, which defeats ``cache=True``); the
dense linear algebra (LU with partial pivoting, Cholesky, the Lyapunov solve)
is written out here.  All kernels work in caller-supplied work arrays, so they
can be called from other ``@njit`` code without allocating.

Kernel for jitted callers
-------------------------
``newton_kleinman_block(A, B, Q, Rinv, P, K, tol, max_iter, fwork, iwork)``
    -> ``(iterations: int, residual: float, status: int)``

    ``A`` (n×n), ``B`` (n×m), ``Q`` (n×n, symmetric), ``Rinv`` (m×m, the
    inverse of the SPD input weight), all float64 C-contiguous; ``m = 0`` is
    allowed.  ``P`` (n×n) holds the warm start on entry and the last iterate
    on exit; ``K`` (m×n) receives ``Rinv B' P``.  ``tol`` bounds the relative
    Newton correction ``||P+ - P||_F / ||P+||_F`` of the last step (the error
    of P to first order: a residual mapped through the inverse Lyapunov
    operator, so it is scaled by ||P|| and the conditioning and reachable in
    floating point, unlike a bare residual bound), ``max_iter`` the number of
    Lyapunov solves.  ``fwork`` (float64, 1-D) and
    ``iwork`` (int64, 1-D) must hold at least ``nk_work_size(n, m)`` entries
    (a ``(nf, ni)`` pair, also callable from jitted code).

    ``status``: 0 converged to the stabilising solution (last correction at
    most ``tol``, relative residual (normalisation as
    :func:`cooplift.riccati.care_residual`) at most ``RESIDUAL_RTOL`` and the
    final closed loop ``A - B K`` proved Hurwitz by a
    Lyapunov certificate: X > 0 with ``Acl_f'X + X Acl_f < 0``, X obtained
    from the last factorised operator); 1 not converged in
    ``max_iter``; 2 Lyapunov operator singular (warm start not stabilising);
    3 converged to a non-stabilising solution; 4 non-finite numbers appeared.

Each Newton–Kleinman step (Kleinman 1968) is ``Acl = A - G P`` with
``G = B Rinv B'`` and the Lyapunov solve ``Acl'P+ + P+ Acl = -(Q + P G P)``
(``P G P = K'RK``), done on the n(n+1)/2 unknowns of the symmetric P+ (the
symmetric Kronecker form; 21 unknowns for n = 6) by LU with partial pivoting.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cooplift import _kernelcache
from cooplift._linalg import cholesky_inplace, gauss_solve, lu_factor, lu_solve, spd_inverse
from cooplift.riccati._lapack import schur_stable_first, schur_work_size

__all__ = [
    "check_offblock",
    "cholesky_inplace",
    "chord_block",
    "chord_work_size",
    "cold_solve",
    "lu_factor",
    "lu_solve",
    "lyap_build",
    "newton_kleinman_block",
    "nk_work_size",
    "spd_inverse",
    "state_layout",
    "warm_solve_blocks",
]

# status codes of newton_kleinman_block
NK_OK = 0
NK_NOT_CONVERGED = 1
NK_SINGULAR = 2
NK_NOT_STABILISING = 3
NK_NON_FINITE = 4
# extra status codes of warm_solve_blocks (per block)
WB_BAD_R = 5
#: Largest relative residual a warm result may have (``care.RESIDUAL_RTOL``, the
#: cold solver's acceptance bound; a test checks that the two agree).
RESIDUAL_RTOL = 1e-8


@njit(cache=True)
def nk_work_size(n, m):  # pragma: no cover - compiled
    """Float and int work sizes ``(nf, ni)`` for :func:`newton_kleinman_block`."""
    N = n * (n + 1) // 2
    return 7 * n * n + 3 * n * m + m * m + N * N + N, N


@njit(cache=True)
def _sym_index(i, j, n):  # pragma: no cover - compiled
    if i > j:
        i, j = j, i
    return i * (2 * n - i + 1) // 2 + (j - i)


@njit(cache=True)
def lyap_build(Acl, n, M):  # pragma: no cover - compiled
    """Matrix of ``X -> Acl'X + X Acl`` on the packed upper triangle of symmetric X."""
    N = n * (n + 1) // 2
    for r in range(N):
        for c in range(N):
            M[r, c] = 0.0
    r = 0
    for i in range(n):
        for j in range(i, n):
            for k in range(n):
                M[r, _sym_index(k, j, n)] += Acl[k, i]
                M[r, _sym_index(i, k, n)] += Acl[k, j]
            r += 1


@njit(cache=True)
def _residual(A, F, Q, P, T1, T2, Res, W, n):  # pragma: no cover - compiled
    """Relative CARE residual (normalisation of ``care_residual``), ``G = F F'``.

    On exit ``Res`` holds the residual matrix ``A'P + PA - PGP + Q``,
    ``T1 = A'P``, ``W = F'P`` (m×n) and ``T2 = G P = F W``.  ``P G P`` is
    formed as the Gram product ``W'W``: its rounding error is bounded by
    ``||PGP||`` itself, where ``P (G P)`` can lose digits to cancellation
    (entries of ``|P| |G| |P|`` many orders above ``PGP`` when ``||G||`` is
    large), which would put a floor under any Newton correction.

    The products are formed row by row (``row_i += a_ik row_k``, as
    :func:`_matmul_rows`): no loop-carried sum, so they run at the machine's
    throughput instead of the latency of a chain of additions (1.8x faster
    at n = 12), each entry still summed in one fixed order.
    """
    m = F.shape[1]
    _matmul_tn_rows(A, P, T1, n, n, n)  # A'P
    _matmul_tn_rows(F, P, W, n, m, n)  # F'P
    nq = 0.0
    na = 0.0
    npgp = 0.0
    nres = 0.0
    for i in range(n):
        T2i = T2[i]
        Ri = Res[i]
        for j in range(n):
            T2i[j] = 0.0
            Ri[j] = 0.0
        for c in range(m):
            f = F[i, c]
            w = W[c, i]
            Wc = W[c]
            for j in range(n):
                T2i[j] += f * Wc[j]
            for j in range(n):
                Ri[j] += w * Wc[j]  # row i of P G P = W'W
        T1i = T1[i]
        Qi = Q[i]
        for j in range(n):
            pgp = Ri[j]
            r = T1i[j] + T1[j, i] - pgp + Qi[j]
            Ri[j] = r
            nres += r * r
            nq += Qi[j] * Qi[j]
            npgp += pgp * pgp
            na += T1i[j] * T1i[j]
    den = np.sqrt(nq) + 2.0 * np.sqrt(na) + np.sqrt(npgp)
    if den < 1.0:
        den = 1.0
    val = np.sqrt(nres) / den
    if not val < np.inf:
        return np.inf
    return val


@njit(cache=True, inline="always")  # inlined: as fast as the loops written out
def _matmul_tn_rows(X, Y, Z, r, p, q):  # pragma: no cover - compiled
    """``Z = X' Y`` (X r×p, Y r×q), row by row: ``Z[i] += X[k, i] Y[k]``, k increasing."""
    for i in range(p):
        Zi = Z[i]
        for j in range(q):
            Zi[j] = 0.0
        for k in range(r):
            x = X[k, i]
            Yk = Y[k]
            for j in range(q):
                Zi[j] += x * Yk[j]


@njit(cache=True)
def _matmul_rows(X, Y, Z, n):  # pragma: no cover - compiled
    """``Z = X Y`` (n×n), row by row: ``Z[i] += X[i, k] Y[k]`` (no loop-carried sum)."""
    for i in range(n):
        Zi = Z[i]
        for j in range(n):
            Zi[j] = 0.0
        for k in range(n):
            x = X[i, k]
            Yk = Y[k]
            for j in range(n):
                Zi[j] += x * Yk[j]


@njit(cache=True, inline="always")  # inlined: as fast as the loops written out
def _matmul_tn_skip(X, Y, Z, r, p, q):  # pragma: no cover - compiled
    """``Z = X' Y`` as :func:`_matmul_tn_rows`, skipping the terms of the zero entries of X.

    Bit for bit the same ``Z`` when Y is finite: every entry starts at +0.0, a sum of
    finite terms started at +0.0 is never -0.0, and adding a ``0.0 * y`` term (+-0.0) to
    it changes nothing; so only the non-zero terms are summed, in the same order.
    Indexed, not through row views: a view taken inside a branch keeps numba's reference
    counting (several times slower than the products it would save).
    """
    for i in range(p):
        for j in range(q):
            Z[i, j] = 0.0
        for k in range(r):
            x = X[k, i]
            if x != 0.0:
                for j in range(q):
                    Z[i, j] += x * Y[k, j]


@njit(cache=True, inline="always")  # inlined: specialised with chord_block's sizes
def _residual_lean(A, F, Q, P, T1, Res, W, PGP, n):  # pragma: no cover - compiled
    """:func:`_residual` without ``G P``, with the same value and ``Res`` bit for bit.

    ``T1 = A'P`` and ``W = F'P`` skip the zero entries of A and F (:func:`_matmul_tn_skip`;
    B of a mechanical system has rows of zeros, A a block of zeros and an identity), and
    the Gram product ``PGP = W'W`` is formed on its upper triangle and mirrored: entry
    ``(j, i)`` is the sum of the same products ``W[c, i] W[c, j]`` in the same order as
    ``(i, j)``, so it is the same number.  ``PGP`` (n×n) is kept for the certificate;
    ``G P = F W`` is left to :func:`_gp_rows`, for the callers that need it.
    """
    m = F.shape[1]
    _matmul_tn_skip(A, P, T1, n, n, n)  # A'P
    _matmul_tn_skip(F, P, W, n, m, n)  # F'P
    for i in range(n):
        for j in range(i, n):
            PGP[i, j] = 0.0
        for c in range(m):
            w = W[c, i]
            if w != 0.0:
                for j in range(i, n):
                    PGP[i, j] += w * W[c, j]
        for j in range(i):
            PGP[i, j] = PGP[j, i]
    nq = 0.0
    na = 0.0
    npgp = 0.0
    nres = 0.0
    for i in range(n):
        for j in range(n):
            pgp = PGP[i, j]
            t = T1[i, j]
            q = Q[i, j]
            r = t + T1[j, i] - pgp + q
            Res[i, j] = r
            nres += r * r
            nq += q * q
            npgp += pgp * pgp
            na += t * t
    den = np.sqrt(nq) + 2.0 * np.sqrt(na) + np.sqrt(npgp)
    if den < 1.0:
        den = 1.0
    val = np.sqrt(nres) / den
    if not val < np.inf:
        return np.inf
    return val


@njit(cache=True)
def _gp_rows(F, W, T2, n):  # pragma: no cover - compiled
    """``T2 = G P = F W`` (``W = F'P``), as :func:`_residual` forms it (zero terms skipped)."""
    m = F.shape[1]
    for i in range(n):
        for j in range(n):
            T2[i, j] = 0.0
        for c in range(m):
            f = F[i, c]
            if f != 0.0:
                for j in range(n):
                    T2[i, j] += f * W[c, j]


@njit(cache=True, inline="always")  # inlined: specialised with chord_block's sizes
def _gain_rows(BR, P, K, n, m):  # pragma: no cover - compiled
    """``K = (B Rinv)' P`` (m×n): each entry the sum over i, in increasing order, of the
    non-zero terms ``BR[i, c] P[i, j]``, row by row (the same numbers as the sum written
    entry by entry, without its loop-carried latency)."""
    for c in range(m):
        for j in range(n):
            K[c, j] = 0.0
        for i in range(n):
            x = BR[i, c]
            if x != 0.0:
                for j in range(n):
                    K[c, j] += x * P[i, j]


@njit(cache=True)
def lu_inverse_t(M, piv, N, XT, X):  # pragma: no cover - compiled
    """``XT = (M^-1)'`` from the factors of :func:`lu_factor` (``X``: N×N scratch).

    Solves ``M X = I`` with the identity as a matrix right-hand side, so every
    substitution step updates a whole row of X (no loop-carried sum).
    """
    for i in range(N):
        for j in range(N):
            X[i, j] = 0.0
    # the identity with the row interchanges of the factorisation applied
    for i in range(N):
        X[i, i] = 1.0
    for k in range(N):
        p = piv[k]
        if p != k:
            Xk = X[k]
            Xp = X[p]
            for c in range(N):
                t = Xk[c]
                Xk[c] = Xp[c]
                Xp[c] = t
    for i in range(N):  # L (unit lower triangular)
        Xi = X[i]
        for j in range(i):
            f = M[i, j]
            if f != 0.0:
                Xj = X[j]
                for c in range(N):
                    Xi[c] -= f * Xj[c]
    for i in range(N - 1, -1, -1):  # U
        Xi = X[i]
        for j in range(i + 1, N):
            f = M[i, j]
            if f != 0.0:
                Xj = X[j]
                for c in range(N):
                    Xi[c] -= f * Xj[c]
        d = 1.0 / M[i, i]
        for c in range(N):
            Xi[c] *= d
    for i in range(N):
        for j in range(N):
            XT[j, i] = X[i, j]


@njit(cache=True, inline="always")  # inlined: specialised with chord_block's sizes
def inverse_apply_t(XT, N, b, y):  # pragma: no cover - compiled
    """``y = X b`` from ``XT = X'``: ``y += b_j XT[j]``, contiguous rows, no loop-carried sum."""
    for i in range(N):
        y[i] = 0.0
    for j in range(N):
        bj = b[j]
        if bj != 0.0:  # XT[j, i], not a row view: a view costs reference counting
            for i in range(N):
                y[i] += XT[j, i] * bj


@njit(cache=True, inline="always")  # inlined: specialised with chord_block's sizes
def _factor_gram(B, Rinv, L, F):  # pragma: no cover - compiled
    """``F = B L`` with ``Rinv = L L'`` (Cholesky): ``B Rinv B' = F F'``; ``False``: not SPD."""
    m = B.shape[1]
    for i in range(m):
        for j in range(m):
            L[i, j] = Rinv[i, j]
    if not cholesky_inplace(L, m):
        return False
    for i in range(B.shape[0]):
        for c in range(m):
            s = 0.0
            for k in range(c, m):
                s += B[i, k] * L[k, c]
            F[i, c] = s
    return True


@njit(cache=True)
def newton_kleinman_block(A, B, Q, Rinv, P, K, tol, max_iter, fwork, iwork):  # pragma: no cover
    """Warm-started Newton–Kleinman on one dense block; see the module docstring."""
    n = A.shape[0]
    m = B.shape[1]
    N = n * (n + 1) // 2
    nn = n * n
    sq = fwork[0 : 7 * nn].reshape((7, n, n))
    G, Acl, C, T1, T2, Pold, X = sq[0], sq[1], sq[2], sq[3], sq[4], sq[5], sq[6]
    BR, o = _carve(fwork, 7 * nn, n, m)
    M, o = _carve(fwork, o, N, N)
    rhs = fwork[o : o + N]
    F, o = _carve(fwork, o + N, n, m)
    W, o = _carve(fwork, o, m, n)
    Lr, o = _carve(fwork, o, m, m)
    piv = iwork

    _gram(B, Rinv, BR, G)  # BR = B Rinv (n×m), G = BR B' (symmetric)

    status = NK_NOT_CONVERGED
    its = 0
    if not _factor_gram(B, Rinv, Lr, F):
        return 0, np.inf, NK_SINGULAR
    # Newton–Kleinman in correction form: P+ = P + D with Acl'D + D Acl = -Res(P),
    # the same iterate as Acl'P+ + P+ Acl = -(Q + PGP), but the rounding error of
    # the Lyapunov solve scales with ||D|| instead of ||P|| (built-in refinement)
    res = _residual(A, F, Q, P, T1, T2, C, W, n)  # C = Res(P), T2 = G P
    while its < max_iter:
        if not res < np.inf:
            status = NK_NON_FINITE
            break
        for i in range(n):
            for j in range(n):
                Acl[i, j] = A[i, j] - T2[i, j]
        lyap_build(Acl, n, M)
        rmin = lu_factor(M, piv, N)
        if not rmin > 1e-13:
            status = NK_SINGULAR
            break
        r = 0
        for i in range(n):
            for j in range(i, n):
                rhs[r] = -C[i, j]
                r += 1
        lu_solve(M, piv, N, rhs)
        finite = True
        r = 0
        for i in range(n):
            for j in range(i, n):
                v = P[i, j] + rhs[r]
                if not abs(v) < np.inf:
                    finite = False
                Pold[i, j] = P[i, j]
                Pold[j, i] = P[i, j]
                P[i, j] = v
                P[j, i] = v
                r += 1
        its += 1
        if not finite:
            status = NK_NON_FINITE
            break
        res = _residual(A, F, Q, P, T1, T2, C, W, n)
        # relative Newton correction ||P+ - P||_F / ||P+||_F (the error of P, to first
        # order; that of P+ is smaller still, Newton converging quadratically)
        dn = 0.0
        pn = 0.0
        for i in range(n):
            for j in range(n):
                d = P[i, j] - Pold[i, j]
                dn += d * d
                pn += P[i, j] * P[i, j]
        if dn <= tol * tol * pn and res <= RESIDUAL_RTOL:
            # Lyapunov certificate (Lyapunov's theorem): with the operator of
            # Acl just factorised, solve Acl'X + X Acl = -I.  The final closed
            # loop is Acl_f = A - G P = Acl - G dP (dP = P - Pold), and
            # Acl_f'X + X Acl_f = -(I + F + F'), F = X G dP.  X > 0 and
            # I + F + F' > 0 prove Acl_f Hurwitz.
            r = 0
            for i in range(n):
                for j in range(i, n):
                    rhs[r] = -1.0 if i == j else 0.0
                    r += 1
            lu_solve(M, piv, N, rhs)
            r = 0
            for i in range(n):
                for j in range(i, n):
                    X[i, j] = rhs[r]
                    X[j, i] = rhs[r]
                    r += 1
            # T2 = G dP, T1 = X T2, C = I + T1 + T1'
            for i in range(n):
                for j in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += G[i, k] * (P[k, j] - Pold[k, j])
                    T2[i, j] = acc
            for i in range(n):
                for j in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += X[i, k] * T2[k, j]
                    T1[i, j] = acc
            for i in range(n):
                for j in range(n):
                    C[i, j] = T1[i, j] + T1[j, i] + (1.0 if i == j else 0.0)
            for i in range(n):
                for j in range(n):
                    T1[i, j] = X[i, j]  # keep X (callers may reuse it)
            if not cholesky_inplace(T1, n):
                status = NK_NOT_STABILISING
                break
            if cholesky_inplace(C, n):
                status = NK_OK
                break
            # otherwise take another step from the new iterate (C, T2 were reused)
            res = _residual(A, F, Q, P, T1, T2, C, W, n)
    # gain K = Rinv B' P = (B Rinv)' P  (Rinv symmetric)
    for c in range(m):
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += BR[i, c] * P[i, j]
            K[c, j] = s
    return its, res, status


@njit(cache=True)
def check_offblock(A, B, Q, R, sblk, iblk):  # pragma: no cover - compiled
    """``True`` when every entry coupling two different blocks is exactly zero.

    ``sblk[i]`` is the block of state i, ``iblk[j]`` the block of input j
    (``-1``: the input belongs to no block, so its B column and R couplings
    must vanish).
    """
    n = A.shape[0]
    m = B.shape[1]
    for i in range(n):
        bi = sblk[i]
        for j in range(n):
            if sblk[j] != bi and (A[i, j] != 0.0 or Q[i, j] != 0.0):
                return False
        for j in range(m):
            if iblk[j] != bi and B[i, j] != 0.0:
                return False
    for i in range(m):
        for j in range(m):
            if i != j and (iblk[i] != iblk[j] or iblk[i] < 0) and R[i, j] != 0.0:
                return False
    return True


@njit(cache=True)
def _finite_sym(X, rtol):  # pragma: no cover - compiled
    """0 finite and symmetric within ``rtol`` (Frobenius, relative); 1 non-finite; 2 asymmetric."""
    n = X.shape[0]
    nx = 0.0
    na = 0.0
    for i in range(n):
        for j in range(n):
            v = X[i, j]
            if not abs(v) < np.inf:
                return 1
            nx += v * v
            d = v - X[j, i]
            na += d * d
    if na > rtol * rtol * nx:
        return 2
    return 0


@njit(cache=True, inline="always")  # inlined: specialised with chord_block's sizes
def _finite(X):  # pragma: no cover - compiled
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            if not abs(X[i, j]) < np.inf:
                return False
    return True


@njit(cache=True, inline="always")  # inlined: as fast as the loops written out
def _carve(w, o, r, c):  # pragma: no cover - compiled
    """``w[o : o + r c]`` as an r×c matrix (a view), and the offset after it."""
    return w[o : o + r * c].reshape((r, c)), o + r * c


@njit(cache=True, inline="always")  # inlined: as fast as the loops written out
def _product(X, Y, Z):  # pragma: no cover - compiled
    """``Z = X Y`` for small matrices, entry by entry (each a sum in increasing index order)."""
    for i in range(X.shape[0]):
        for c in range(Y.shape[1]):
            s = 0.0
            for k in range(X.shape[1]):
                s += X[i, k] * Y[k, c]
            Z[i, c] = s


@njit(cache=True)
def _gram(B, Rinv, BR, G):  # pragma: no cover - compiled
    """``BR = B Rinv`` and ``G = BR B'`` (symmetric)."""
    n = B.shape[0]
    m = B.shape[1]
    _product(B, Rinv, BR)
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for c in range(m):
                s += BR[i, c] * B[j, c]
            G[i, j] = s
            G[j, i] = s


@njit(cache=True)
def chord_work_size(n, m):  # pragma: no cover - compiled
    """Float work size for :func:`chord_block`."""
    N = n * (n + 1) // 2
    return 6 * n * n + 3 * n * m + m * m + 2 * N


@njit(cache=True)
def chord_block(A, B, Q, Rinv, P, K, Minv_t, Aref, Xref, tol, max_iter, fwork):  # pragma: no cover
    """Simplified (chord) Newton–Kleinman with a frozen Lyapunov operator (:func:`_chord`).

    The quadrotor's rotational block (6 states, 3 inputs: every quadrotor law's, the
    grasp's four a step) runs :func:`_chord` compiled with those sizes as constants, its
    small loops unrolled (the same operations in the same order: the same numbers, bit
    for bit); any other size, the same function with the sizes at run time.
    """
    n = A.shape[0]
    m = B.shape[1]
    if n == 6 and m == 3:
        return _chord(A, B, Q, Rinv, P, K, Minv_t, Aref, Xref, tol, max_iter, fwork, 6, 3)
    return _chord(A, B, Q, Rinv, P, K, Minv_t, Aref, Xref, tol, max_iter, fwork, n, m)


@njit(cache=True, inline="always")  # inlined: chord_block's two size specialisations
def _chord(A, B, Q, Rinv, P, K, Minv_t, Aref, Xref, tol, max_iter, fwork, n, m):  # pragma: no cover
    """Chord steps of :func:`chord_block` on an ``n``-state, ``m``-input block.

    Each step solves ``Acl_ref'D + D Acl_ref = -Res(P)`` with the inverse
    ``Minv_t`` (stored transposed, :func:`lu_inverse_t`) of the operator of an
    earlier closed loop ``Aref`` (from :func:`newton_kleinman_block`, possibly
    at an earlier control step) and sets ``P += D``: one matrix-vector product
    (:func:`inverse_apply_t`) per step instead of a factorisation.
    Converges linearly, at a rate proportional to ``||A - G P - Aref||``, so
    it is used only for warm starts.

    Acceptance needs the error left after the last correction D to be at
    most ``tol ||P||_F``: either ``||D||_F`` itself is (steps contracting by
    less than 4x stop the chord, so the error left is below ``||D||/3``), or
    ``2 rho / (1 - rho) ||D||_F`` is, with the contraction rate ``rho`` taken
    as the larger of the residual's ratio over the step and (after the first
    step) the corrections' ratio; then the relative residual at most
    ``RESIDUAL_RTOL`` and a Lyapunov
    certificate that the final closed loop ``Acl = A - G P`` is Hurwitz:
    either ``P > 0`` and ``Q + P G P - Res > 0`` (then
    ``Acl'P + P Acl = Res - Q - PGP < 0``), or, with ``Xref > 0`` solving
    ``Aref'X + X Aref = -I`` and ``E = Acl - Aref``, ``I - X E - E'X > 0``
    (then ``Acl'X + X Acl < 0``).

    Returns
    -------
    (iterations, residual, status)
        ``status`` 0 accepted; 1 slow contraction or ``max_iter`` reached;
        3 certificate failed; 4 non-finite.
    """
    N = n * (n + 1) // 2
    nn = n * n
    PGP = fwork[0:nn].reshape((n, n))
    sq = fwork[nn : 6 * nn].reshape((5, n, n))
    Res, T1, T2, W, E = sq[0], sq[1], sq[2], sq[3], sq[4]
    BR, o = _carve(fwork, 6 * nn, n, m)
    rhs = fwork[o : o + N]
    F, o = _carve(fwork, o + N, n, m)
    Wf, o = _carve(fwork, o, m, n)
    Lr, o = _carve(fwork, o, m, m)
    ysol = fwork[o : o + N]
    _product(B, Rinv, BR)  # for K; G = B Rinv B' itself is not needed here (G P = F W)
    if not _factor_gram(B, Rinv, Lr, F):
        return 0, np.inf, NK_NOT_CONVERGED
    if not _finite(P):
        return 0, np.inf, NK_NON_FINITE
    # the lean residual (the same numbers as _residual's; G P only where a certificate
    # needs it, P G P kept)
    res = _residual_lean(A, F, Q, P, T1, Res, Wf, PGP, n)
    its = 0
    status = NK_NOT_CONVERGED
    small = False  # the error left after the last correction is at most tol relative
    dn_prev = 0.0
    while True:
        if not res < np.inf:
            status = NK_NON_FINITE
            break
        if small and res <= RESIDUAL_RTOL:
            # certificate 1 (X = P): Acl'P + P Acl = Res - Q - P G P, so P > 0
            # and Q + P G P - Res > 0 prove Acl Hurwitz (P G P and Res from the
            # last residual evaluation).  Needs Q + PGP > 0 (true when the
            # inputs reach every state Q does not weight, e.g. velocities).
            for i in range(n):
                for j in range(n):
                    W[i, j] = PGP[i, j] + (Q[i, j] - Res[i, j])
                    E[i, j] = P[i, j]
            if cholesky_inplace(W, n) and cholesky_inplace(E, n):
                status = NK_OK
                break
            # certificate 2 (X = Xref from the frozen operator); T2 = G P
            _gp_rows(F, Wf, T2, n)
            for i in range(n):
                for j in range(n):
                    E[i, j] = A[i, j] - T2[i, j] - Aref[i, j]
            _matmul_rows(Xref, E, T1, n)
            for i in range(n):
                for j in range(n):
                    W[i, j] = (1.0 if i == j else 0.0) - T1[i, j] - T1[j, i]
            status = NK_OK if cholesky_inplace(W, n) else NK_NOT_STABILISING
            break
        if its >= max_iter:
            break
        r = 0
        for i in range(n):
            for j in range(i, n):
                ysol[r] = -Res[i, j]
                r += 1
        inverse_apply_t(Minv_t, N, ysol, rhs)
        r = 0
        dn = 0.0
        pn = 0.0
        finite = True
        for i in range(n):
            for j in range(i, n):
                d = rhs[r]
                v = P[i, j] + d
                if not abs(v) < np.inf:
                    finite = False
                P[i, j] = v
                P[j, i] = v
                w2 = 1.0 if i == j else 2.0
                dn += w2 * d * d
                pn += w2 * v * v
                r += 1
        its += 1
        if not finite:
            status = NK_NON_FINITE
            break
        new = _residual_lean(A, F, Q, P, T1, Res, Wf, PGP, n)
        # error left after this step: about rho / (1 - rho) times the correction for a
        # linear contraction rate rho, estimated by the residual's and (after the
        # first step) the corrections' ratios; a correction below tol needs no estimate
        rho = new / res if res > 0.0 else 1.0
        if dn_prev > 0.0:
            rho = max(rho, np.sqrt(dn / dn_prev))
        small = dn <= tol * tol * pn
        if not small and rho < 0.25:
            f = 2.0 * rho / (1.0 - rho)  # twice the linear-rate estimate, for safety
            small = f * f * dn <= tol * tol * pn
        dn_prev = dn
        if not small and not new <= 0.25 * res:
            res = new
            break  # contraction too slow: the frozen operator is stale
        res = new
    _gain_rows(BR, P, K, n, m)
    return its, res, status


# header of the ``meta`` array read by warm_solve_blocks (see blocks.block_layout)
H_NB, H_N, H_M = 0, 1, 2
H_P, H_K, H_PPREV, H_BRES, H_FWORK, H_BSTORE = 3, 4, 5, 6, 7, 8
H_ACTIVE, H_BSTAT, H_BITS, H_REFOK, H_IWORK, H_IEND = 9, 10, 11, 12, 13, 14
H_CHORD, H_MAXIT, H_PPREV2 = 15, 16, 17
HEADER = 18
# bits of ref_ok: frozen operator valid, block data stored, linear extrapolation
# predicted the last solution better than quadratic (so use it next)
REF_OPERATOR, REF_DATA, REF_LINEAR = 1, 2, 4
F_TOL, F_SYM = 0, 1  # fs[0] = correction tolerance, fs[1] = symmetry tolerance
FHEADER = 2


@njit(cache=True)
def _warm_start(P, Pprev, Pprev2, sidx, order, Pb):  # pragma: no cover - compiled
    """Start of a block's warm solve: the last solution extrapolated along the sequence.

    ``order`` 0: ``P``; 1: ``2 P - Pprev`` (linear); 2: ``3 P - 3 Pprev + Pprev2``
    (quadratic), the three last solutions read at the block's states ``sidx``.
    Along a smooth sequence sampled every h the error of the start is O(h),
    O(h^2) and O(h^3): on the 1 kHz arm sequences about 1e-4, 1e-7 and 1e-10
    relative, so the quadratic start is already within the tolerance and one
    chord step accepts it.
    """
    ns = Pb.shape[0]
    for a in range(ns):
        ia = sidx[a]
        for c in range(ns):
            ic = sidx[c]
            p = P[ia, ic]
            if order == 0:
                Pb[a, c] = p
            elif order == 1:
                Pb[a, c] = p + (p - Pprev[ia, ic])
            else:
                q = Pprev[ia, ic]
                Pb[a, c] = p + 3.0 * (p - q) - (p - Pprev2[ia, ic])


@njit(cache=True)
def warm_solve_blocks(A, B, Q, R, fs, ist):  # pragma: no cover - compiled
    """Warm-started solve of every block of a block-diagonal CARE.

    Parameters
    ----------
    A, B, Q, R
        Full CARE data (C-contiguous float64).
    fs
        float64 solver state: ``[tol, sym_rtol]`` (correction tolerance and the
        relative asymmetry of Q, R that is symmetrised), then P (n×n, last
        solution; diagonal blocks read and written, off-block entries left
        alone), K (m×n), Pprev and Pprev2 (the two solutions before),
        per-block residuals, work space, and per block the frozen Lyapunov
        operator (its inverse, transposed; closed loop; certificate X) and
        the data of the last solve (A, Q, B, R and the inverse of R).
    ist
        int64 solver state: a header of ``HEADER`` entries (sizes, limits and
        the offsets of the arrays in ``fs`` and ``ist``, see ``H_*``), the
        block layout ``[sptr[nb+1], sidx[n], iptr[nb+1], iidx[...], sblk[n],
        iblk[m]]``, then per block ``active`` (0 no warm start: skipped and
        left to the caller; 1 last solution in P; 2 last two in P and Pprev,
        so the start is the linear extrapolation ``2 P - Pprev``; 3 last three,
        quadratic ``3 P - 3 Pprev + Pprev2``, see :func:`_warm_start`), status,
        iterations, ``ref_ok`` (bits ``REF_OPERATOR``: frozen operator valid,
        ``REF_DATA``: the block data that P solves are stored, ``REF_LINEAR``:
        linear extrapolation predicted the last solution better; the caller
        clears them after solving a block itself) and work space.  Built by
        :func:`state_layout`.

    Returns
    -------
    code : int
        0 input checks passed (see the per-block statuses), 10 non-finite
        input, 11 asymmetric Q or R, 12 non-zero entry outside the blocks.
    all_ok : bool
        Every block was active and was solved.
    iterations : int
        Lyapunov solves (chord steps and Newton–Kleinman steps).
    factorisations : int
        Newton–Kleinman steps (each factorises a Lyapunov operator).
    residual : float
        Largest block residual.

    Notes
    -----
    Per block: (0) if the block's data equal, bit for bit, the data of its
    last solve, P and K are kept; (1) if a frozen operator is valid, chord steps
    (:func:`chord_block`) from the extrapolated start; (2) otherwise, or if
    that is not accepted, Newton–Kleinman (:func:`newton_kleinman_block`)
    from the extrapolated start and, failing that, from the last solution;
    its last factorised operator becomes the new frozen one.
    """
    meta = ist
    tol = fs[F_TOL]
    sym_rtol = fs[F_SYM]
    max_iter = meta[H_MAXIT]
    nb = meta[H_NB]
    n = meta[H_N]
    m = meta[H_M]
    P = fs[meta[H_P] : meta[H_P] + n * n].reshape((n, n))
    K = fs[meta[H_K] : meta[H_K] + m * n].reshape((m, n))
    Pprev = fs[meta[H_PPREV] : meta[H_PPREV] + n * n].reshape((n, n))
    Pprev2 = fs[meta[H_PPREV2] : meta[H_PPREV2] + n * n].reshape((n, n))
    bres = fs[meta[H_BRES] : meta[H_BRES] + nb]
    fwork = fs[meta[H_FWORK] : meta[H_BSTORE]]
    bstore = fs[meta[H_BSTORE] :]
    active = ist[meta[H_ACTIVE] : meta[H_ACTIVE] + nb]
    bstat = ist[meta[H_BSTAT] : meta[H_BSTAT] + nb]
    bits = ist[meta[H_BITS] : meta[H_BITS] + nb]
    refok = ist[meta[H_REFOK] : meta[H_REFOK] + nb]
    iwork = ist[meta[H_IWORK] : meta[H_IEND]]
    max_chord = meta[H_CHORD]

    if not (_finite(A) and _finite(B)):
        return 10, False, 0, 0, np.inf
    cq = _finite_sym(Q, sym_rtol)
    cr = _finite_sym(R, sym_rtol)
    if cq == 1 or cr == 1:
        return 10, False, 0, 0, np.inf
    if cq == 2 or cr == 2:
        return 11, False, 0, 0, np.inf
    o_sptr = HEADER
    o_sidx = o_sptr + nb + 1
    o_iptr = o_sidx + n
    o_iidx = o_iptr + nb + 1
    o_sblk = o_iidx + meta[o_iptr + nb]
    o_iblk = o_sblk + n
    # one block holding every input: no entry couples two blocks (nothing to check)
    whole = nb == 1 and meta[o_iptr + 1] - meta[o_iptr] == m
    if not whole and not check_offblock(
        A, B, Q, R, meta[o_sblk : o_sblk + n], meta[o_iblk : o_iblk + m]
    ):
        return 12, False, 0, 0, np.inf
    all_ok = True
    its_total = 0
    nfact = 0
    res_max = 0.0
    foff = 0
    for b in range(nb):
        s0 = meta[o_sptr + b]
        ns = meta[o_sptr + b + 1] - s0
        i0 = meta[o_iptr + b]
        ni = meta[o_iptr + b + 1] - i0
        N = ns * (ns + 1) // 2
        Mref = bstore[foff : foff + N * N].reshape((N, N))
        Aref = bstore[foff + N * N : foff + N * N + ns * ns].reshape((ns, ns))
        Xref = bstore[foff + N * N + ns * ns : foff + N * N + 2 * ns * ns].reshape((ns, ns))
        fb = foff  # start of this block's store
        fd = foff + N * N + 2 * ns * ns  # previous block data: A, Q, B, R, then R^-1
        nd = 2 * ns * ns + ns * ni + 2 * ni * ni
        foff += N * N + 2 * ns * ns + nd
        if active[b] == 0:
            all_ok = False
            continue
        sidx = meta[o_sidx + s0 : o_sidx + s0 + ns]
        iidx = meta[o_iidx + i0 : o_iidx + i0 + ni]
        sq = fwork[0 : 3 * ns * ns].reshape((3, ns, ns))
        Ab, Qb, Pb = sq[0], sq[1], sq[2]
        Bb, off = _carve(fwork, 3 * ns * ns, ns, ni)
        Kb, off = _carve(fwork, off, ni, ns)
        sr = fwork[off : off + 3 * ni * ni].reshape((3, ni, ni))
        Rb, Rib, Lb = sr[0], sr[1], sr[2]
        wk = fwork[off + 3 * ni * ni :]
        extrapolate = active[b] >= 2
        # order of the extrapolation: 2 (quadratic, three solutions known and it
        # predicted the last one better than linear), 1 (linear) or 0 (hold)
        order = 0
        if extrapolate:
            order = 2 if active[b] >= 3 and (refok[b] & REF_LINEAR) == 0 else 1
        for a in range(ns):
            ia = sidx[a]
            for c in range(ns):
                ic = sidx[c]
                Ab[a, c] = A[ia, ic]
                Qb[a, c] = 0.5 * (Q[ia, ic] + Q[ic, ia])
            for c in range(ni):
                Bb[a, c] = B[ia, iidx[c]]
        for a in range(ni):
            for c in range(ni):
                Rb[a, c] = 0.5 * (R[iidx[a], iidx[c]] + R[iidx[c], iidx[a]])
        _warm_start(P, Pprev, Pprev2, sidx, order, Pb)
        # the gathered A, Q, P-start, B, ... are contiguous in fwork: A|Q|P0|B|K|R
        if refok[b] & REF_DATA:
            # unchanged data (bit for bit) since the last solve: P, K still hold
            same = True
            for i in range(ns * ns):
                if fwork[i] != bstore[fd + i] or fwork[ns * ns + i] != bstore[fd + ns * ns + i]:
                    same = False
                    break
            if same:
                o1 = 3 * ns * ns
                o2 = fd + 2 * ns * ns
                for i in range(ns * ni):
                    if fwork[o1 + i] != bstore[o2 + i]:
                        same = False
                        break
            if same:
                o1 = 3 * ns * ns + 2 * ns * ni
                o2 = fd + 2 * ns * ns + ns * ni
                for i in range(ni * ni):
                    if fwork[o1 + i] != bstore[o2 + i]:
                        same = False
                        break
            if same:
                # a held step: the history collapses to the one solution
                for a in range(ns):
                    for c in range(ns):
                        Pprev[sidx[a], sidx[c]] = P[sidx[a], sidx[c]]
                        Pprev2[sidx[a], sidx[c]] = P[sidx[a], sidx[c]]
                bstat[b] = NK_OK
                bits[b] = 0
                if bres[b] > res_max:
                    res_max = bres[b]
                if active[b] < 3:
                    active[b] += 1
                continue
        # R^-1 of the last solve when R is the same (R^-1 is a function of R alone: the
        # same numbers); the data are stored with it, so REF_DATA says both are valid
        fr = fd + 2 * ns * ns + ns * ni
        same_r = (refok[b] & REF_DATA) != 0
        if same_r:
            o1 = 3 * ns * ns + 2 * ns * ni
            for i in range(ni * ni):
                if fwork[o1 + i] != bstore[fr + i]:
                    same_r = False
                    break
        if same_r:
            for a in range(ni):
                for c in range(ni):
                    Rib[a, c] = bstore[fr + ni * ni + a * ni + c]
        elif not spd_inverse(Rb, Rib, Lb, ni):
            bstat[b] = WB_BAD_R
            bits[b] = 0
            bres[b] = np.inf
            all_ok = False
            continue
        its = 0
        st = NK_NOT_CONVERGED
        res = np.inf
        if (refok[b] & REF_OPERATOR) and max_chord > 0:
            its, res, st = chord_block(
                Ab, Bb, Qb, Rib, Pb, Kb, Mref, Aref, Xref, tol, max_chord, wk
            )
            if st != NK_OK:  # restart Newton-Kleinman from the original start
                _warm_start(P, Pprev, Pprev2, sidx, order, Pb)
        if st != NK_OK:
            refok[b] = 0
            # from the (extrapolated) start, then, if that was extrapolated and
            # failed, from the last solution (one call site keeps compile time down)
            for attempt in range(2 if extrapolate else 1):
                if attempt == 1:
                    for a in range(ns):
                        for c in range(ns):
                            Pb[a, c] = P[sidx[a], sidx[c]]
                itn, res, st = newton_kleinman_block(
                    Ab, Bb, Qb, Rib, Pb, Kb, tol, max_iter, wk, iwork
                )
                its += itn
                nfact += itn
                if st == NK_OK:
                    break
            if st == NK_OK:
                # freeze the last factorised operator (see newton_kleinman_block's layout)
                nn = ns * ns
                o_acl = nn
                o_x = 6 * nn
                o_m = 7 * nn + ns * ni
                # its inverse, transposed (chord steps multiply by it); the
                # scratch follows newton_kleinman_block's work space
                o_x2 = nk_work_size(ns, ni)[0]
                lu_inverse_t(
                    wk[o_m : o_m + N * N].reshape((N, N)),
                    iwork,
                    N,
                    Mref,
                    wk[o_x2 : o_x2 + N * N].reshape((N, N)),
                )
                for i in range(nn):
                    bstore[fb + N * N + i] = wk[o_acl + i]
                    bstore[fb + N * N + nn + i] = wk[o_x + i]
                refok[b] |= REF_OPERATOR
        bstat[b] = st
        bits[b] = its
        bres[b] = res
        its_total += its
        if res > res_max:
            res_max = res
        if st == NK_OK:
            # which extrapolation would have predicted this solution better
            # (only known with three earlier solutions): use it next time
            if active[b] >= 3:
                el = 0.0
                eq = 0.0
                for a in range(ns):
                    ia = sidx[a]
                    for c in range(ns):
                        ic = sidx[c]
                        d1 = P[ia, ic] - Pprev[ia, ic]
                        lin = Pb[a, c] - (P[ia, ic] + d1)
                        quad = lin - (d1 - (Pprev[ia, ic] - Pprev2[ia, ic]))
                        el += lin * lin
                        eq += quad * quad
                if eq <= el:
                    refok[b] &= ~REF_LINEAR
                else:
                    refok[b] |= REF_LINEAR
            for a in range(ns):
                ia = sidx[a]
                for c in range(ns):
                    ic = sidx[c]
                    Pprev2[ia, ic] = Pprev[ia, ic]
                    Pprev[ia, ic] = P[ia, ic]
                    P[ia, ic] = Pb[a, c]
                for c in range(ni):
                    K[iidx[c], ia] = Kb[c, a]
            # remember the data this P solves (A, Q, then B, R)
            for i in range(2 * ns * ns):
                bstore[fd + i] = fwork[i]
            o1 = 3 * ns * ns
            for i in range(ns * ni):
                bstore[fd + 2 * ns * ns + i] = fwork[o1 + i]
            o1 = 3 * ns * ns + 2 * ns * ni
            for i in range(2 * ni * ni):  # R, then R^-1 (Rb, Rib are adjacent in fwork)
                bstore[fd + 2 * ns * ns + ns * ni + i] = fwork[o1 + i]
            refok[b] |= REF_DATA
            if active[b] < 3:
                active[b] += 1
        else:
            all_ok = False
    return 0, all_ok, its_total, nfact, res_max


def state_layout(
    n: int,
    m: int,
    blocks: list[tuple[tuple[int, ...], tuple[int, ...]]],
    layout: np.ndarray,
    *,
    tol: float,
    sym_rtol: float,
    max_iter: int,
    max_chord: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Allocate the ``(fs, ist)`` state arrays of :func:`warm_solve_blocks`.

    Parameters
    ----------
    n, m
        States and inputs of the full problem.
    blocks
        The blocks ``(state_indices, input_indices)``.
    layout
        Their int64 layout from :func:`cooplift.riccati.blocks.block_layout`.
    tol, sym_rtol, max_iter
        Correction tolerance, symmetrisation tolerance, Newton–Kleinman limit.
    max_chord
        Chord steps per block before refactorising (0 disables the chord).

    Returns
    -------
    fs, ist
        Zero-initialised state (no warm start) with the header filled in.
    """
    nb = len(blocks)
    nfw = 1
    niw = 1
    nstore = 0
    for s_idx, i_idx in blocks:
        ns, mi = len(s_idx), len(i_idx)
        N = ns * (ns + 1) // 2
        gathered = 3 * ns * ns + 2 * ns * mi + 3 * mi * mi
        # the Python functions behind the kernels: no compiled code loaded here
        # newton_kleinman_block's work, then N×N scratch to invert its operator
        need = max(nk_work_size.py_func(ns, mi)[0] + N * N, chord_work_size.py_func(ns, mi))
        nfw = max(nfw, gathered + need)
        niw = max(niw, N)
        nstore += N * N + 2 * ns * ns + 2 * ns * ns + ns * mi + 2 * mi * mi
    h = np.zeros(HEADER, dtype=np.int64)
    h[H_NB], h[H_N], h[H_M] = nb, n, m
    h[H_CHORD] = max_chord
    h[H_MAXIT] = max_iter
    o = FHEADER
    for key, size in (
        (H_P, n * n),
        (H_K, m * n),
        (H_PPREV, n * n),
        (H_PPREV2, n * n),
        (H_BRES, nb),
        (H_FWORK, nfw),
    ):
        h[key] = o
        o += size
    h[H_BSTORE] = o
    fs = np.zeros(o + nstore)
    fs[F_TOL] = tol
    fs[F_SYM] = sym_rtol
    o = HEADER + len(layout)
    for key, size in (
        (H_ACTIVE, nb),
        (H_BSTAT, nb),
        (H_BITS, nb),
        (H_REFOK, nb),
        (H_IWORK, niw),
    ):
        h[key] = o
        o += size
    h[H_IEND] = o
    ist = np.zeros(o, dtype=np.int64)
    ist[:HEADER] = h
    ist[HEADER : HEADER + len(layout)] = layout
    return fs, ist


# ------------------------------------------------------------------ cold solve
# Fast path of :func:`cooplift.riccati.solve_care`: the checks, B R^-1 B', the
# Hamiltonian, the solution from the Schur vectors, its residual and a Lyapunov
# certificate in two kernels around one LAPACK ``dgees`` call (made from Python
# through SciPy's wrapper).  The
# kernels only accept clean problems; anything else returns a non-zero code
# and the careful NumPy path of ``care.py`` decides (and raises the typed error).


@njit(cache=True)
def cold_work_size(n, m):  # pragma: no cover - compiled
    """Float work size of :func:`cold_prepare` / :func:`cold_finish`."""
    return 9 * n * n + 3 * m * m + 3 * n * m + 20


@njit(cache=True)
def _small_solve(S, k):  # pragma: no cover - compiled
    """Solve the k×k system ``S[:, :k] x = S[:, k]`` (k <= 4) in place; ``False`` if singular.

    Gaussian elimination with partial pivoting on the augmented rows of ``S``
    (k×(k+1)); the solution is left in ``S[:, k]``.
    """
    scale = 0.0
    for i in range(k):
        for j in range(k):
            v = abs(S[i, j])
            if v > scale:
                scale = v
    if not (scale > 0.0 and scale < np.inf):
        return False
    return gauss_solve(S, S[:, k], k, 1e-14 * scale)


@njit(cache=True)
def quasi_triangular_lyapunov(T, C, Y, S):  # pragma: no cover - compiled
    """Solve ``T'Y + Y T = C`` for Y, T (n×n) quasi-upper-triangular (a real Schur form).

    Bartels–Stewart by diagonal blocks (1×1, or 2×2 where ``T[k+1, k] != 0``):
    block ``(k, l)`` solves ``T_kk' Y_kl + Y_kl T_ll = C_kl - sum_{i<k} T_ik' Y_il
    - sum_{j<l} Y_kj T_jl``, a system of at most 4 unknowns (``S``: 4×5
    scratch).  Returns ``False`` when one of them is singular (an eigenvalue
    pair with ``lambda_k + lambda_l = 0``).
    """
    n = T.shape[0]
    k0 = 0
    while k0 < n:
        sk = 2 if k0 + 1 < n and T[k0 + 1, k0] != 0.0 else 1
        l0 = 0
        while l0 < n:
            sl = 2 if l0 + 1 < n and T[l0 + 1, l0] != 0.0 else 1
            kk = sk * sl
            for p in range(sk):
                for q in range(sl):
                    a = k0 + p
                    b = l0 + q
                    s = C[a, b]
                    for r in range(k0):
                        s -= T[r, a] * Y[r, b]
                    for r in range(l0):
                        s -= Y[a, r] * T[r, b]
                    row = p * sl + q
                    S[row, kk] = s
                    for c in range(kk):
                        S[row, c] = 0.0
                    # sum_p' T[k0+p', a] y[p', q] + sum_q' y[p, q'] T[l0+q', b]
                    for pp in range(sk):
                        S[row, pp * sl + q] += T[k0 + pp, a]
                    for qq in range(sl):
                        S[row, p * sl + qq] += T[l0 + qq, b]
            if not _small_solve(S, kk):
                return False
            for p in range(sk):
                for q in range(sl):
                    Y[k0 + p, l0 + q] = S[p * sl + q, kk]
            l0 += sl
        k0 += sk
    return True


@njit(cache=True)
def cold_prepare(A, B, Q, R, sym_rtol, H, w):  # pragma: no cover - compiled
    """Checks, ``G = B R^-1 B'`` and the scaled Hamiltonian ``H`` (2n×2n, any order).

    ``w`` (float64, ``cold_work_size(n, m)``) receives the symmetrised Q, then G.
    Returns ``(code, c2, scale)``: ``code`` 0 clean (finite, Q and R symmetric
    to ``sym_rtol``, R numerically positive definite), 1 otherwise; ``c2`` the
    state scaling of ``H = [[A, -G/c2], [-c2 Q, -A']]`` and ``scale`` the
    imaginary-axis scale ``||A||_F + sqrt(||G||_F ||Q||_F)``.
    """
    n = A.shape[0]
    m = B.shape[1]
    nn = n * n
    sq = w[0 : 2 * nn].reshape((2, n, n))
    Qs, G = sq[0], sq[1]
    sr = w[2 * nn : 2 * nn + 3 * m * m].reshape((3, m, m))
    Rs, Rinv, L = sr[0], sr[1], sr[2]
    BR, o = _carve(w, 2 * nn + 3 * m * m, n, m)
    F, o = _carve(w, o, n, m)
    if not (_finite(A) and _finite(B)):
        return 1, 1.0, 0.0
    if _finite_sym(Q, sym_rtol) != 0 or _finite_sym(R, sym_rtol) != 0:
        return 1, 1.0, 0.0
    for i in range(n):
        for j in range(n):
            Qs[i, j] = 0.5 * (Q[i, j] + Q[j, i])
    for i in range(m):
        for j in range(m):
            Rs[i, j] = 0.5 * (R[i, j] + R[j, i])
    if not spd_inverse(Rs, Rinv, L, m):
        return 1, 1.0, 0.0
    _gram(B, Rinv, BR, G)
    if not _factor_gram(B, Rinv, L, F):
        return 1, 1.0, 0.0
    na = 0.0
    gn = 0.0
    qn = 0.0
    for i in range(n):
        for j in range(n):
            na += A[i, j] * A[i, j]
            gn += G[i, j] * G[i, j]
            qn += Qs[i, j] * Qs[i, j]
    na = np.sqrt(na)
    gn = np.sqrt(gn)
    qn = np.sqrt(qn)
    if not (na < np.inf and gn < np.inf and qn < np.inf):
        return 1, 1.0, 0.0
    c2 = np.sqrt(gn / qn) if gn > 0.0 and qn > 0.0 else 1.0
    for i in range(n):
        for j in range(n):
            H[i, j] = A[i, j]
            H[i, n + j] = -G[i, j] / c2
            H[n + i, j] = -c2 * Qs[i, j]
            H[n + i, n + j] = -A[j, i]
    return 0, c2, na + np.sqrt(gn * qn)


@njit(cache=True)
def _cold_views(w, n, m):  # pragma: no cover - compiled
    """The cold path's work array (:func:`cold_work_size`) as named matrices.

    Layout after :func:`cold_prepare`: symmetrised Q, G, three m×m (R, its
    inverse, its factor), ``B R^-1``, F and Wb (the Gram factors), then the
    n×n buffers M, T1, T2, Res from offset ``o`` (returned, for the buffers of
    :func:`cold_refine` that follow them).
    """
    nn = n * n
    Q = w[0:nn].reshape((n, n))
    o = 2 * nn + 3 * m * m + n * m
    F = w[o : o + n * m].reshape((n, m))
    Wb = w[o + n * m : o + 2 * n * m].reshape((m, n))
    o = 2 * nn + 3 * m * m + 3 * n * m
    M = w[o : o + nn].reshape((n, n))
    T1 = w[o + nn : o + 2 * nn].reshape((n, n))
    T2 = w[o + 2 * nn : o + 3 * nn].reshape((n, n))
    Res = w[o + 3 * nn : o + 4 * nn].reshape((n, n))
    return Q, F, Wb, M, T1, T2, Res, o


@njit(cache=True)
def cold_finish(
    A, B, Z, T, wr, sdim, c2, axis_tol, polish_rtol, rtol, P, w, piv
):  # pragma: no cover
    """Solution ``P = U21 U11^-1 / c2`` from the ordered Schur form ``T``, ``Z``, checked.

    ``w`` is the work array filled by :func:`cold_prepare` (symmetrised Q and G).
    Returns ``(code, residual)``: 0 accepted (``sdim == n``, no eigenvalue within
    ``axis_tol`` of the imaginary axis, U11 well pivoted, relative residual at
    most ``polish_rtol`` and the Lyapunov certificate ``P > 0``,
    ``Q + PGP - Res > 0`` proving ``A - G P`` Hurwitz); 2 eigenvalues on or
    near the axis; 3 U11 singular; 6 a finite residual above ``polish_rtol``
    or no certificate: :func:`cold_refine` continues from the state left in
    ``w`` (a separate kernel, loaded only by the problems that need it).
    """
    n = A.shape[0]
    m = B.shape[1]
    Q, F, Wb, M, T1, T2, Res, _ = _cold_views(w, n, m)
    if sdim != n:
        return 2, np.inf
    for i in range(2 * n):
        if not abs(wr[i]) > axis_tol:
            return 2, np.inf
    for i in range(n):
        for j in range(n):
            M[i, j] = Z[j, i]  # U11'
    if not lu_factor(M, piv, n) > 1e3 * 2.220446049250313e-16:
        return 3, np.inf
    rhs = T1[0]
    for k in range(n):
        for i in range(n):
            rhs[i] = Z[n + k, i]  # column k of U21'
        lu_solve(M, piv, n, rhs)
        for i in range(n):
            P[i, k] = rhs[i]  # X = U11'^-1 U21' = P~'
    for i in range(n):
        for j in range(i, n):
            v = 0.5 * (P[i, j] + P[j, i]) / c2
            P[i, j] = v
            P[j, i] = v
    res = _residual(A, F, Q, P, T1, T2, Res, Wb, n)
    if not res < np.inf:
        return 4, res
    if not res <= polish_rtol:
        return 6, res
    if _certificate_p(P, Q, T2, Res, T1, M, n):
        return 0, res
    return 6, res


@njit(cache=True)
def _congruence_solve(M, piv, n, Y, W, rhs):  # pragma: no cover - compiled
    """``Y <- (U'^-1 Y U^-1)'`` with ``M``, ``piv`` the LU factors of ``U'``.

    Columns of ``W = U'^-1 Y`` first, then ``U'^-1 W'`` is the transpose of the
    result; ``W`` and ``rhs`` (length ``n``) are overwritten.
    """
    for k in range(n):
        for i in range(n):
            rhs[i] = Y[i, k]
        lu_solve(M, piv, n, rhs)
        for i in range(n):
            W[i, k] = rhs[i]
    for k in range(n):
        for i in range(n):
            rhs[i] = W[k, i]
        lu_solve(M, piv, n, rhs)
        for i in range(n):
            Y[i, k] = rhs[i]


@njit(cache=True)
def _certificate_p(P, Q, T2, Res, T1, M, n):  # pragma: no cover - compiled
    """``P > 0`` and ``Q + P G P - Res > 0`` (``T2 = G P``): ``A - G P`` is Hurwitz.

    ``Acl'P + P Acl = Res - Q - P G P`` (Lyapunov's theorem).  ``T1``, ``M``
    are overwritten.
    """
    _matmul_rows(P, T2, T1, n)
    for i in range(n):
        for j in range(n):
            T1[i, j] += Q[i, j] - Res[i, j]
            M[i, j] = P[i, j]
    return cholesky_inplace(T1, n) and cholesky_inplace(M, n)


@njit(cache=True)
def cold_refine(A, B, Z, T, res, polish_rtol, rtol, P, w, piv):  # pragma: no cover
    """Finish what :func:`cold_finish` left with code 6 (its state is in ``w``, ``piv``).

    When the relative residual ``res`` exceeds ``polish_rtol``, one
    Newton–Kleinman correction ``Acl'D + D Acl = -Res`` from the same Schur
    form (``Acl = A - G P = U11 T11 U11^-1``, so ``Y = U11' D U11`` solves
    ``T11'Y + Y T11 = -U11' Res U11``, :func:`quasi_triangular_lyapunov`),
    kept when it lowers the residual.  Then a residual at most ``rtol`` and a
    certificate that ``A - G P`` is Hurwitz: ``P > 0`` and ``Q + PGP - Res > 0``,
    or else one from the Schur form (for semidefinite ``Q + PGP``).

    Returns ``(code, residual)``: 0 accepted; 4 residual above ``rtol``; 5
    residual accepted but no certificate (the caller may check the closed-loop
    eigenvalues).
    """
    n = A.shape[0]
    m = B.shape[1]
    nn = n * n
    Q, F, Wb, M, T1, T2, Res, o = _cold_views(w, n, m)
    P2 = w[o + 4 * nn : o + 5 * nn].reshape((n, n))
    Y = w[o + 5 * nn : o + 6 * nn].reshape((n, n))
    Ct = w[o + 6 * nn : o + 7 * nn].reshape((n, n))
    S = w[o + 7 * nn : o + 7 * nn + 20].reshape((4, 5))
    rhs = T1[0]
    if not res <= polish_rtol:
        # Ct = -U11' Res U11 (T1 = U11' first, then T1 Res into Y), then Y
        # from the quasi-triangular form
        for i in range(n):
            for j in range(n):
                T1[i, j] = Z[j, i]
        _matmul_rows(T1, Res, Y, n)
        for i in range(n):
            for j in range(n):
                T1[i, j] = Z[i, j]  # U11
        _matmul_rows(Y, T1, Ct, n)
        for i in range(n):
            for j in range(n):
                Ct[i, j] = -Ct[i, j]
        if quasi_triangular_lyapunov(T[:n, :n], Ct, Y, S):
            _congruence_solve(M, piv, n, Y, Ct, rhs)  # Y = D' for D = U11'^-1 Y U11^-1
            finite = True
            for i in range(n):
                for j in range(n):
                    v = P[i, j] + 0.5 * (Y[i, j] + Y[j, i])
                    if not abs(v) < np.inf:
                        finite = False
                    P2[i, j] = v
            if finite:
                # the residual of P2 into the other buffers; keep whichever is smaller
                for i in range(n):
                    for j in range(n):
                        Ct[i, j] = Res[i, j]
                        Y[i, j] = T2[i, j]
                res2 = _residual(A, F, Q, P2, T1, T2, Res, Wb, n)
                if res2 < res:
                    res = res2
                    for i in range(n):
                        for j in range(n):
                            P[i, j] = P2[i, j]
                else:
                    for i in range(n):
                        for j in range(n):
                            Res[i, j] = Ct[i, j]
                            T2[i, j] = Y[i, j]
    if not res <= rtol:
        return 4, res
    if _certificate_p(P, Q, T2, Res, T1, M, n):
        return 0, res
    # certificate 2 (Q + PGP - Res is only semidefinite, e.g. Q weights positions
    # only): X > 0 with Acl0'X + X Acl0 = -I for Acl0 = U11 T11 U11^-1 (the
    # Schur form's closed loop: Y = U11' X U11 solves T11'Y + Y T11 = -U11'U11),
    # and I - X E - E'X > 0 for E = A - G P - Acl0, prove A - G P Hurwitz
    for i in range(n):
        for j in range(n):
            M[i, j] = Z[j, i]  # U11' again (M held P for the Cholesky test)
    if not lu_factor(M, piv, n) > 0.0:
        return 5, res
    for i in range(n):
        for j in range(n):
            T1[i, j] = Z[j, i]  # U11'
            P2[i, j] = Z[i, j]  # U11
    _matmul_rows(T1, P2, Y, n)
    for i in range(n):
        for j in range(n):
            Ct[i, j] = -Y[i, j]
    if not quasi_triangular_lyapunov(T[:n, :n], Ct, Y, S):
        return 5, res
    _congruence_solve(M, piv, n, Y, Ct, rhs)  # Y = X' for X = U11'^-1 Y U11^-1
    # Acl0' = U11'^-1 (U11 T11)': columns k of (U11 T11)' are rows k of U11 T11
    _matmul_rows(P2, T[:n, :n], Ct, n)  # U11 T11
    for k in range(n):
        for i in range(n):
            rhs[i] = Ct[k, i]
        lu_solve(M, piv, n, rhs)
        for i in range(n):
            P2[k, i] = rhs[i]  # Acl0[k, i] = (Acl0')[i, k]
    for i in range(n):
        for j in range(n):
            P2[i, j] = A[i, j] - T2[i, j] - P2[i, j]  # E
    for i in range(n):
        for j in range(n):
            Ct[i, j] = 0.5 * (Y[i, j] + Y[j, i])  # X, symmetrised
    _matmul_rows(Ct, P2, T1, n)  # X E
    for i in range(n):
        for j in range(n):
            M[i, j] = (1.0 if i == j else 0.0) - T1[i, j] - T1[j, i]
    if cholesky_inplace(M, n) and cholesky_inplace(Ct, n):
        return 0, res
    return 5, res


@njit(cache=True)
def cold_components(A, B, Q, R, lab):  # pragma: no cover - compiled
    """Independent blocks of a CARE: connected components of its coupling graph.

    States ``i``, ``j`` are coupled by a non-zero ``A[i, j]``, ``A[j, i]``,
    ``Q[i, j]`` or ``Q[j, i]``; state ``i`` and input ``k`` by ``B[i, k]``;
    inputs ``k``, ``l`` by ``R[k, l]`` or ``R[l, k]`` (a non-finite entry
    couples too).  ``lab`` (int64, n + m) receives the component of each state
    then each input, numbered from 0 in order of first state; inputs coupled
    to no state (a zero column of B, not coupled through R to one that is) get
    ``-1``: they do not enter ``B R^-1 B'``.  Returns the number of components
    that contain a state, or 0 when one of them has no input (not split off:
    its P solves a Lyapunov equation, not a CARE).
    """
    n = A.shape[0]
    m = B.shape[1]
    nv = n + m
    for v in range(nv):
        lab[v] = v
    # union-find with the smaller root as the representative (path halving)
    for i in range(n):
        for j in range(i + 1, n):
            if A[i, j] != 0.0 or A[j, i] != 0.0 or Q[i, j] != 0.0 or Q[j, i] != 0.0:
                _union(lab, i, j)
        for k in range(m):
            if B[i, k] != 0.0:
                _union(lab, i, n + k)
    for k in range(m):
        for j in range(k + 1, m):
            if R[k, j] != 0.0 or R[j, k] != 0.0:
                _union(lab, n + k, n + j)
    for v in range(nv):
        lab[v] = _find(lab, v)
    # renumber: roots in increasing order (a state is the root of any component
    # that has one, the smallest index being the root)
    count = 0
    for v in range(n):
        if lab[v] == v:
            has_input = False
            for k in range(m):
                if lab[n + k] == v:
                    has_input = True
                    break
            if not has_input:
                return 0  # states without an input
            lab[v] = -1 - count  # mark the root with its new number
            count += 1
    for v in range(nv):
        r = lab[v]
        if r >= 0:
            # an input whose root is an input: no state in its component
            lab[v] = -1 - lab[r] if r < n else -(n + 1)
    for v in range(nv):
        if lab[v] == -(n + 1):
            lab[v] = -1
        elif lab[v] < 0:
            lab[v] = -1 - lab[v]
    return count


@njit(cache=True)
def _find(lab, v):  # pragma: no cover - compiled
    while lab[v] != v:
        lab[v] = lab[lab[v]]
        v = lab[v]
    return v


@njit(cache=True)
def _union(lab, a, b):  # pragma: no cover - compiled
    ra = _find(lab, a)
    rb = _find(lab, b)
    if ra < rb:
        lab[rb] = ra
    elif rb < ra:
        lab[ra] = rb


#: ``fpar`` layout of :func:`cold_solve`.
CP_SYM_RTOL, CP_AXIS_RTOL, CP_POLISH_RTOL, CP_RTOL, CP_SPLIT = 0, 1, 2, 3, 4


@njit(cache=True)
def cold_solve(A, B, Q, R, P, fpar, lp):  # pragma: no cover - compiled
    """The whole fast cold solve in one compiled call (LAPACK through ``lp``).

    ``fpar`` = (symmetry tolerance, imaginary-axis tolerance relative to the
    scale ``||A||_F + sqrt(||G||_F ||Q||_F)``, polish threshold, accepted
    residual, smallest block worth splitting off); ``lp`` the addresses of
    :func:`cooplift.riccati._lapack.addresses`.  ``P`` (n×n) receives the
    solution.  A problem whose data are block diagonal after a permutation of
    states and inputs (:func:`cold_components`), every block with at least
    ``fpar[4]`` states, is solved block by block and ``P`` assembled: the
    stabilising solution is unique and the assembly is one.

    Returns ``(code, residual, scale)``: the codes of :func:`cold_refine` (0
    accepted, 4 residual above tolerance, 5 residual accepted but no
    Lyapunov certificate: the caller checks the closed-loop eigenvalues with
    the axis margin ``fpar[1] * scale``) and of :func:`cold_finish` (1 bad
    input, 2 eigenvalues on or near the imaginary axis, 3 U11 singular), 7
    the Schur form failed; over blocks, the first failure, else 5 if any
    block has 5; ``residual`` the largest of the blocks'.
    """
    n = A.shape[0]
    m = B.shape[1]
    lab = np.empty(n + m, np.int64)
    count = cold_components(A, B, Q, R, lab)
    if count > 1:
        smallest = n
        for c in range(count):
            size = 0
            for i in range(n):
                if lab[i] == c:
                    size += 1
            smallest = min(smallest, size)
        if smallest >= fpar[CP_SPLIT]:
            return _cold_blocks(A, B, Q, R, P, fpar, lp, lab, count)
    return _cold_one(A, B, Q, R, P, fpar, lp)


@njit(cache=True)
def _cold_blocks(A, B, Q, R, P, fpar, lp, lab, count):  # pragma: no cover - compiled
    """:func:`cold_solve` block by block (``lab``, ``count`` from :func:`cold_components`)."""
    n = A.shape[0]
    m = B.shape[1]
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.0
    worst = 0
    res_max = 0.0
    scale_max = 0.0
    for c in range(count):
        ns = 0
        mi = 0
        for i in range(n):
            if lab[i] == c:
                ns += 1
        for k in range(m):
            if lab[n + k] == c:
                mi += 1
        Ab = np.empty((ns, ns))
        Qb = np.empty((ns, ns))
        Bb = np.empty((ns, mi))
        Rb = np.empty((mi, mi))
        Pb = np.empty((ns, ns))
        cold_block_copy(0, A, B, Q, R, P, lab, c, Ab, Bb, Qb, Rb, Pb)
        code, res, scale = _cold_one(Ab, Bb, Qb, Rb, Pb, fpar, lp)
        if code != 0 and code != 5:
            return code, res, scale
        if code == 5:
            worst = 5
        res_max = max(res_max, res)
        scale_max = max(scale_max, scale)
        cold_block_copy(1, A, B, Q, R, P, lab, c, Ab, Bb, Qb, Rb, Pb)
    return worst, res_max, scale_max


@njit(cache=True)
def _cold_one(A, B, Q, R, P, fpar, lp):  # pragma: no cover - compiled
    """:func:`cold_solve` of one block: prepare, ordered Schur form, solution, checks."""
    n = A.shape[0]
    m = B.shape[1]
    N = 2 * n
    w = np.empty(cold_work_size(n, m))
    H = np.empty((N, N)).T  # Fortran order for LAPACK
    code, c2, scale = cold_prepare(A, B, Q, R, fpar[CP_SYM_RTOL], H, w)
    if code != 0:
        return 1, np.inf, 0.0
    Z = np.empty((N, N)).T
    wr = np.empty(N)
    wi = np.empty(N)
    nf, ni = schur_work_size(N)
    work = np.empty(nf)
    iwork = np.empty(ni, np.int32)
    info, sdim = schur_stable_first(H, Z, wr, wi, work, iwork, lp)
    if info != 0:
        return 7, np.inf, scale
    piv = np.empty(n, np.int64)
    polish = fpar[CP_POLISH_RTOL]
    rtol = fpar[CP_RTOL]
    axis = fpar[CP_AXIS_RTOL] * scale
    code, res = cold_finish(A, B, Z, H, wr, sdim, c2, axis, polish, rtol, P, w, piv)
    if code == 6:
        code, res = cold_refine(A, B, Z, H, res, polish, rtol, P, w, piv)
    return code, res, scale


@njit(cache=True)
def cold_block_copy(mode, A, B, Q, R, P, lab, c, Ab, Bb, Qb, Rb, Pb):  # pragma: no cover
    """Gather (``mode`` 0) block ``c`` into ``Ab, Bb, Qb, Rb``, or scatter (1) ``Pb`` into P.

    ``lab`` labels the states, then the inputs (:func:`cold_components`); the
    block's states and inputs are taken in increasing order.
    """
    n = A.shape[0]
    m = B.shape[1]
    a = 0
    for i in range(n):
        if lab[i] != c:
            continue
        b = 0
        for j in range(n):
            if lab[j] == c:
                if mode == 0:
                    Ab[a, b] = A[i, j]
                    Qb[a, b] = Q[i, j]
                else:
                    P[i, j] = Pb[a, b]
                b += 1
        if mode == 0:
            b = 0
            for k in range(m):
                if lab[n + k] == c:
                    Bb[a, b] = B[i, k]
                    b += 1
        a += 1
    if mode == 0:
        a = 0
        for k in range(m):
            if lab[n + k] != c:
                continue
            b = 0
            for j in range(m):
                if lab[n + j] == c:
                    Rb[a, b] = R[k, j]
                    b += 1
            a += 1


# the cold solve embeds the Schur kernel of riccati/_lapack.py: a change there drops this cache
_kernelcache.refresh(globals())
