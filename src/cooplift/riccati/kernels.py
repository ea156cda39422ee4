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
    residual (normalisation as :func:`cooplift.riccati.care_residual`),
    ``max_iter`` the number of Lyapunov solves.  ``fwork`` (float64, 1-D) and
    ``iwork`` (int64, 1-D) must hold at least ``nk_work_size(n, m)`` entries
    (a ``(nf, ni)`` pair, also callable from jitted code).

    ``status``: 0 converged to the stabilising solution (residual at most
    ``tol`` and the final closed loop ``A - B K`` proved Hurwitz by a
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

__all__ = [
    "check_offblock",
    "cholesky_inplace",
    "lu_factor",
    "lu_solve",
    "lyap_build",
    "newton_kleinman_block",
    "nk_work_size",
    "spd_inverse",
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


@njit(cache=True)
def nk_work_size(n, m):  # pragma: no cover - compiled
    """Float and int work sizes ``(nf, ni)`` for :func:`newton_kleinman_block`."""
    N = n * (n + 1) // 2
    return 7 * n * n + n * m + N * N + N, N


@njit(cache=True)
def _sym_index(i, j, n):  # pragma: no cover - compiled
    if i > j:
        i, j = j, i
    return i * (2 * n - i + 1) // 2 + (j - i)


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
def _residual(A, G, Q, P, T1, T2, n):  # pragma: no cover - compiled
    """Relative CARE residual (same normalisation as ``care_residual``); T1, T2 scratch."""
    # T1 = A'P, T2 = G P
    for i in range(n):
        for j in range(n):
            s = 0.0
            t = 0.0
            for k in range(n):
                s += A[k, i] * P[k, j]
                t += G[i, k] * P[k, j]
            T1[i, j] = s
            T2[i, j] = t
    nq = 0.0
    na = 0.0
    npgp = 0.0
    nres = 0.0
    for i in range(n):
        for j in range(n):
            pgp = 0.0
            for k in range(n):
                pgp += P[i, k] * T2[k, j]
            r = T1[i, j] + T1[j, i] - pgp + Q[i, j]
            nres += r * r
            nq += Q[i, j] * Q[i, j]
            na += T1[i, j] * T1[i, j]
            npgp += pgp * pgp
    den = np.sqrt(nq) + 2.0 * np.sqrt(na) + np.sqrt(npgp)
    if den < 1.0:
        den = 1.0
    val = np.sqrt(nres) / den
    if not val < np.inf:
        return np.inf
    return val


@njit(cache=True)
def newton_kleinman_block(A, B, Q, Rinv, P, K, tol, max_iter, fwork, iwork):  # pragma: no cover
    """Warm-started Newton–Kleinman on one dense block; see the module docstring."""
    n = A.shape[0]
    m = B.shape[1]
    N = n * (n + 1) // 2
    nn = n * n
    G = fwork[0:nn].reshape((n, n))
    Acl = fwork[nn : 2 * nn].reshape((n, n))
    C = fwork[2 * nn : 3 * nn].reshape((n, n))
    T1 = fwork[3 * nn : 4 * nn].reshape((n, n))
    T2 = fwork[4 * nn : 5 * nn].reshape((n, n))
    Pold = fwork[5 * nn : 6 * nn].reshape((n, n))
    X = fwork[6 * nn : 7 * nn].reshape((n, n))
    o = 7 * nn
    BR = fwork[o : o + n * m].reshape((n, m))
    o += n * m
    M = fwork[o : o + N * N].reshape((N, N))
    o += N * N
    rhs = fwork[o : o + N]
    piv = iwork

    # BR = B Rinv (n×m), G = BR B' (symmetric)
    for i in range(n):
        for c in range(m):
            s = 0.0
            for k in range(m):
                s += B[i, k] * Rinv[k, c]
            BR[i, c] = s
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for c in range(m):
                s += BR[i, c] * B[j, c]
            G[i, j] = s
            G[j, i] = s

    status = NK_NOT_CONVERGED
    its = 0
    res = np.inf
    while its < max_iter:
        # T2 = G P ; Acl = A - G P ; C = Q + P G P
        for i in range(n):
            for j in range(n):
                s = 0.0
                for k in range(n):
                    s += G[i, k] * P[k, j]
                T2[i, j] = s
        for i in range(n):
            for j in range(n):
                Acl[i, j] = A[i, j] - T2[i, j]
        for i in range(n):
            for j in range(i, n):
                s = 0.0
                for k in range(n):
                    s += P[i, k] * T2[k, j]
                v = Q[i, j] + s
                C[i, j] = v
                C[j, i] = v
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
                v = rhs[r]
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
        res = _residual(A, G, Q, P, T1, T2, n)
        if res <= tol:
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
            if not cholesky_inplace(X, n):
                status = NK_NOT_STABILISING
                break
            if cholesky_inplace(C, n):
                status = NK_OK
                break
            # otherwise take another step from the new iterate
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


@njit(cache=True)
def _finite(X):  # pragma: no cover - compiled
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            if not abs(X[i, j]) < np.inf:
                return False
    return True


@njit(cache=True)
def warm_solve_blocks(
    A, B, Q, R, P, K, Pprev, meta, active, tol, max_iter, sym_rtol, fwork, iwork, bstat, bits, bres
):  # pragma: no cover - compiled
    """Warm Newton–Kleinman over all blocks of a block-diagonal CARE.

    Parameters
    ----------
    A, B, Q, R
        Full CARE data (C-contiguous float64).
    P, K
        Full solution (n×n) and gain (m×n): the last solution on entry (only
        the diagonal blocks are read), the new one on exit (diagonal blocks
        of the blocks solved here are written; off-block entries untouched).
    Pprev
        The solution before the last one (diagonal blocks; updated here).
    meta
        int64 layout ``[nb, sptr[nb+1], sidx[n], iptr[nb+1], iidx[...],
        sblk[n], iblk[m]]``.
    active
        int64 per block: 0 no warm start (skipped, left to the caller), 1 the
        last solution is in P, 2 the last two are in P and Pprev.  With 2, the
        iteration starts from the linear extrapolation ``2 P - Pprev`` (error
        O(step²) instead of O(step) along a smooth trajectory) and retries
        from ``P`` if that fails.  Incremented (up to 2) on success.
    tol, max_iter
        Passed to :func:`newton_kleinman_block`.
    sym_rtol
        Relative asymmetry of Q and R that is symmetrised (larger: code 11).
    fwork, iwork
        Work arrays large enough for the largest block.
    bstat, bits, bres
        Outputs per block: status, iterations, residual.

    Returns
    -------
    code : int
        0 when the input checks passed (then see ``bstat``), 10 non-finite
        input, 11 asymmetric Q or R, 12 non-zero off-block entry.
    all_ok : bool
        Every block was active and converged.
    iterations : int
        Newton–Kleinman iterations summed over blocks.
    residual : float
        Largest block residual.
    """
    n = A.shape[0]
    m = B.shape[1]
    nb = meta[0]
    if not (_finite(A) and _finite(B)):
        return 10, False, 0, np.inf
    cq = _finite_sym(Q, sym_rtol)
    cr = _finite_sym(R, sym_rtol)
    if cq == 1 or cr == 1:
        return 10, False, 0, np.inf
    if cq == 2 or cr == 2:
        return 11, False, 0, np.inf
    o_sptr = 1
    o_sidx = o_sptr + nb + 1
    o_iptr = o_sidx + n
    o_iidx = o_iptr + nb + 1
    o_sblk = o_iidx + meta[o_iptr + nb]
    o_iblk = o_sblk + n
    if not check_offblock(A, B, Q, R, meta[o_sblk : o_sblk + n], meta[o_iblk : o_iblk + m]):
        return 12, False, 0, np.inf
    all_ok = True
    its_total = 0
    res_max = 0.0
    for b in range(nb):
        if active[b] == 0:
            all_ok = False
            continue
        s0 = meta[o_sptr + b]
        ns = meta[o_sptr + b + 1] - s0
        i0 = meta[o_iptr + b]
        ni = meta[o_iptr + b + 1] - i0
        sidx = meta[o_sidx + s0 : o_sidx + s0 + ns]
        iidx = meta[o_iidx + i0 : o_iidx + i0 + ni]
        off = 0
        Ab = fwork[off : off + ns * ns].reshape((ns, ns))
        off += ns * ns
        Qb = fwork[off : off + ns * ns].reshape((ns, ns))
        off += ns * ns
        Pb = fwork[off : off + ns * ns].reshape((ns, ns))
        off += ns * ns
        Bb = fwork[off : off + ns * ni].reshape((ns, ni))
        off += ns * ni
        Kb = fwork[off : off + ni * ns].reshape((ni, ns))
        off += ni * ns
        Rb = fwork[off : off + ni * ni].reshape((ni, ni))
        off += ni * ni
        Rib = fwork[off : off + ni * ni].reshape((ni, ni))
        off += ni * ni
        Lb = fwork[off : off + ni * ni].reshape((ni, ni))
        off += ni * ni
        extrapolate = active[b] >= 2
        for a in range(ns):
            ia = sidx[a]
            for c in range(ns):
                ic = sidx[c]
                Ab[a, c] = A[ia, ic]
                Qb[a, c] = 0.5 * (Q[ia, ic] + Q[ic, ia])
                if extrapolate:
                    Pb[a, c] = 2.0 * P[ia, ic] - Pprev[ia, ic]
                else:
                    Pb[a, c] = P[ia, ic]
            for c in range(ni):
                Bb[a, c] = B[ia, iidx[c]]
        for a in range(ni):
            for c in range(ni):
                Rb[a, c] = 0.5 * (R[iidx[a], iidx[c]] + R[iidx[c], iidx[a]])
        if not spd_inverse(Rb, Rib, Lb, ni):
            bstat[b] = WB_BAD_R
            bits[b] = 0
            bres[b] = np.inf
            all_ok = False
            continue
        its, res, st = newton_kleinman_block(
            Ab, Bb, Qb, Rib, Pb, Kb, tol, max_iter, fwork[off:], iwork
        )
        if st != NK_OK and extrapolate:
            # the extrapolated start failed: retry from the last solution
            for a in range(ns):
                for c in range(ns):
                    Pb[a, c] = P[sidx[a], sidx[c]]
            its2, res, st = newton_kleinman_block(
                Ab, Bb, Qb, Rib, Pb, Kb, tol, max_iter, fwork[off:], iwork
            )
            its += its2
        bstat[b] = st
        bits[b] = its
        bres[b] = res
        its_total += its
        if res > res_max:
            res_max = res
        if st == NK_OK:
            for a in range(ns):
                ia = sidx[a]
                for c in range(ns):
                    ic = sidx[c]
                    Pprev[ia, ic] = P[ia, ic]
                    P[ia, ic] = Pb[a, c]
                for c in range(ni):
                    K[iidx[c], ia] = Kb[c, a]
            if active[b] < 2:
                active[b] += 1
        else:
            all_ok = False
    return 0, all_ok, its_total, res_max


def work_sizes(block_dims: list[tuple[int, int]]) -> tuple[int, int]:
    """Float and int work sizes for :func:`warm_solve_blocks` over blocks of ``(ns, ni)``."""
    nf = 1
    ni_ = 1
    for ns, mi in block_dims:
        N = ns * (ns + 1) // 2
        nf = max(nf, 3 * ns * ns + 2 * ns * mi + 3 * mi * mi + 7 * ns * ns + ns * mi + N * N + N)
        ni_ = max(ni_, N)
    return nf, ni_
