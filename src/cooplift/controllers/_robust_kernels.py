"""Compiled kernel of the robust SDRE's uncertainty bounds (models.md §5 eqs. 9-10).

:func:`uncertainty_bounds` is the one implementation of the bounds: the Python
:class:`cooplift.controllers.robust_sdre.RobustSDRE` and the compiled dual-arm
loop both call it.  It returns, bit for bit, the ``H``, ``M`` (and the nominal
SDC ``A0``, ``B0``) of the plain composition of the arm kernels (``sdc`` at
every vertex, kept as the oracle in ``tests/sim/compiled/test_compose_dual_arm.py``).  The
arm laws come from the scalar term kernels of :mod:`cooplift.plants._arm_kernels`
(``mass_matrix_terms``, ``inv3_terms``, ``mass_matrix_partial_terms``,
``coriolis_terms``), the same ones the array kernels ``mass_matrix``, ``inv3``,
``mass_matrix_partials`` and ``coriolis_matrix`` fill their outputs from, so the
same floating-point operations run in the same order (no reassociation, no
fast-math, no contraction into fused multiply-adds).

What a call computes, in this order:

1. ``ARM.sdc`` of the nominal arm: ``A0``, ``B0``, ``D0 = D(q)`` (in ``D``).
2. The joint trigonometry ``cos q2, cos q3, cos(q2 + q3)`` and the sines, once.
3. :func:`vertex_maxima`, for every vertex ``v`` of the vertex record: ``D(q, v)``,
   its determinant and inverse, the partials ``dD/dq``, ``C(q, qd, v)``; the
   velocity block of ``A(x, v)`` minus ``A0``'s, ``dA = -(D^-1 (C + diag(bv))) -
   A0_vv`` (``ARM.sdc`` forms ``-(D^-1 (C + diag(bv)))`` the same way); ``G = D0 dA``;
   ``N_H = G' (Rhat G)`` and ``N_M = dA' dA``.  Each of the 16 lanes keeps the
   running maxima ``m = y if y > m else m`` from ``0.0`` of ``y = |N_H|`` and
   ``y = |N_M| / alpha^2`` entry by entry over the vertices that fall in it (a
   NaN entry is passed over, as in a scalar loop), and whether one of them had a
   singular mass matrix.
4. ``ZeroDivisionError`` if some vertex's determinant is exactly zero; then
   ``E_H``, ``E_M`` are the largest of the 16 lane maxima.  Every lane maximum is
   ``>= 0.0`` and never NaN, so the order in which vertices and lanes are combined
   changes no bit: ``E`` is the element-wise maximum over the vertices.  The
   record's padding (copies of the last vertex) changes nothing either.
5. ``H = eps I`` plus, in the velocity block, ``diag`` of ``E_H``'s row sums
   (``dominant``) or ``E_H`` itself; likewise ``M`` from ``E_M``.

The 3x3 products of step 3 (``_dot3``) sum ``a0 b0 + a1 b1 + a2 b2`` without the
leading ``0.0`` of the loops in ``ARM.sdc``: ``0.0 + y == y`` for every ``y`` but
``-0.0``, so this can change only the sign of an intermediate zero, which no
later ``+``, ``-`` or ``*`` turns into a different magnitude and the ``abs`` of
the bounds removes; ``H`` and ``M`` keep every bit.

Vectorised across vertices.  :func:`~cooplift.controllers.robust_sdre.vertex_record`
lays the vertex parameters out (after a header holding their number) in blocks of
:data:`V_LANES` vertices, one row per parameter, so one parameter of consecutive
vertices sits at consecutive addresses; a last block of at most
:data:`V_SHORT_TAIL` vertices is evaluated vertex by vertex by the same code.
The loop over a block's lanes has a constant trip count of 16 (LLVM does not
vectorise a shorter loop that needs a run-time aliasing check), no branch and
no exception: the singular check is a flag read after the loop, and
``error_model="numpy"`` drops numba's zero check of ``1.0 / det``, which
``inv3_terms`` only evaluates for ``det != 0``.  LLVM then evaluates several
vertices per instruction (packed ``vmulpd``/``vaddpd``/``vdivpd`` on x86-64 with
AVX); a packed IEEE operation rounds every lane as the scalar one does.

All functions are ``@njit(cache=True)`` and call no LAPACK.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.controllers._compensation_kernels import dual_compensation
from cooplift.plants import arm_kernels as ARM
from cooplift.riccati import kernels as RK

BV1 = ARM.BV1


# 3x3 matrices as row-major 9-tuples: inlined, they stay in registers
@njit(cache=True, inline="always")
def _dot3(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """``a . b`` summed in index order (see the module docstring for the missing ``0.0 +``)."""
    return (a0 * b0 + a1 * b1) + a2 * b2


@njit(cache=True, inline="always")
def _row_times(a0, a1, a2, b):  # pragma: no cover - compiled
    """The row ``(a0, a1, a2) @ b``."""
    return (
        _dot3(a0, a1, a2, b[0], b[3], b[6]),
        _dot3(a0, a1, a2, b[1], b[4], b[7]),
        _dot3(a0, a1, a2, b[2], b[5], b[8]),
    )


@njit(cache=True, inline="always")
def _mat3(a, b):  # pragma: no cover - compiled
    """``a @ b``."""
    return (
        _row_times(a[0], a[1], a[2], b)
        + _row_times(a[3], a[4], a[5], b)
        + _row_times(a[6], a[7], a[8], b)
    )


@njit(cache=True, inline="always")
def _tmat3(a, b):  # pragma: no cover - compiled
    """``a' @ b``."""
    return _mat3((a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]), b)


@njit(cache=True, inline="always")
def _block3(a, r, c):  # pragma: no cover - compiled
    """The 3x3 block of array ``a`` at row ``r``, column ``c`` as a tuple."""
    return (
        a[r, c],
        a[r, c + 1],
        a[r, c + 2],
        a[r + 1, c],
        a[r + 1, c + 1],
        a[r + 1, c + 2],
        a[r + 2, c],
        a[r + 2, c + 1],
        a[r + 2, c + 2],
    )


#: Vertices per block of the vertex record (see the module docstring); :func:`_lane_max`
#: combines exactly 16 lanes.
V_LANES = 16
#: Parameters per vertex in the record: ``p[0:V_ROWS]`` of the packed vector, all that
#: ``D(q)``, ``C(q, qd)`` and ``diag(bv)`` read.
V_ROWS = BV1 + 3
#: A last block with at most this many vertices is evaluated vertex by vertex.
V_SHORT_TAIL = 4
#: Size of the workspace ``W``: per lane the running maxima of the 9 entries of ``N_H``
#: and of ``N_M`` and a singular-vertex flag.
N_LANE_WORK = 19 * V_LANES


@njit(cache=True, inline="always")
def _vertex(P, o):  # pragma: no cover - compiled
    """Parameters ``p[0:V_ROWS]`` of the vertex whose first entry is ``P[o]`` (a tuple)."""
    L = V_LANES
    return (
        P[o],
        P[o + L],
        P[o + 2 * L],
        P[o + 3 * L],
        P[o + 4 * L],
        P[o + 5 * L],
        P[o + 6 * L],
        P[o + 7 * L],
        P[o + 8 * L],
        P[o + 9 * L],
        P[o + 10 * L],
        P[o + 11 * L],
        P[o + 12 * L],
        P[o + 13 * L],
        P[o + 14 * L],
        P[o + 15 * L],
        P[o + 16 * L],
        P[o + 17 * L],
    )


@njit(cache=True, inline="always")
def _larger(m, y):  # pragma: no cover - compiled
    """``y if y > m else m``: the running maximum's step (a NaN ``y`` is passed over)."""
    return y if y > m else m


@njit(cache=True, inline="always")
def _vertex_step(
    P, o, l, w0, w1, w2, c2, c3, c23, s2, s3, s23, Z, R, A, ia2, W
):  # pragma: no cover
    """Lane ``l`` of ``W`` takes the vertex whose first parameter is ``P[o]`` (see below)."""
    L = V_LANES
    p = _vertex(P, o)
    # velocity block of A(x, v) as ARM.sdc forms it, -(D^-1 (C + diag(bv))), minus
    # A0's: dA; then G = D0 dA, Rhat G, and the entries of G' Rhat G and dA' dA
    d11, d12, d13, d22, d23, d33 = ARM.mass_matrix_terms(p, c2, c3, c23)
    r = ARM.inv3_terms(d11, d12, d13, d12, d22, d23, d13, d23, d33)
    h = ARM.mass_matrix_partial_terms(p, s2, s3, s23)
    c = ARM.coriolis_terms(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], w0, w1, w2)
    Cb = (c[0] + p[BV1], c[1], c[2], c[3], c[4] + p[BV1 + 1], c[5], c[6], c[7], c[8] + p[BV1 + 2])
    Q = _mat3(r[1:], Cb)
    V = (
        -Q[0] - A[0],
        -Q[1] - A[1],
        -Q[2] - A[2],
        -Q[3] - A[3],
        -Q[4] - A[4],
        -Q[5] - A[5],
        -Q[6] - A[6],
        -Q[7] - A[7],
        -Q[8] - A[8],
    )
    G = _mat3(Z, V)
    NH = _tmat3(G, _mat3(R, G))
    NM = _tmat3(V, V)
    for e in range(9):
        W[e * L + l] = _larger(W[e * L + l], abs(NH[e]))
        W[(9 + e) * L + l] = _larger(W[(9 + e) * L + l], abs(NM[e]) * ia2)
    W[18 * L + l] = 1.0 if r[0] == 0.0 else W[18 * L + l]


@njit(cache=True, error_model="numpy")
def vertex_maxima(P, w0, w1, w2, c2, c3, c23, s2, s3, s23, Z, R, A, ia2, W):  # pragma: no cover
    """Per lane of the vertex record ``P``: running maxima of ``|N_H(v)|``, ``|N_M(v)|``.

    ``W[e * V_LANES + l]`` (``e < 9``) gets the largest ``|(G' Rhat G)_e|`` over the
    vertices in lane ``l`` of every block, ``W[(9 + e) * V_LANES + l]`` that of
    ``|(dA' dA)_e| ia2``, ``W[18 * V_LANES + l]`` 1.0 if one of them has a singular
    mass matrix (else 0.0).  ``w`` are the joint rates, ``c``/``s`` the joint
    cosines and sines, ``Z = D0``, ``R = Rhat`` and ``A`` the nominal velocity block
    as row-major 9-tuples.  A NaN entry is passed over (``y if y > c else c``).

    The loop over a block's lanes has no branch and no exception, so the compiler
    evaluates several vertices in one vector instruction; ``error_model="numpy"``
    removes the division's zero check, which :func:`ARM.inv3_terms
    <cooplift.plants._arm_kernels.inv3_terms>` has already guarded.  A last,
    partial block of at most :data:`V_SHORT_TAIL` vertices is evaluated vertex by
    vertex (cheaper than 16 lanes for so few); a longer one as a whole block (its
    padding repeats the last vertex).
    """
    L = V_LANES
    for i in range(N_LANE_WORK):
        W[i] = 0.0
    nv = int(P[0])
    full = nv // L
    tail = nv - full * L
    blocks = full + 1 if tail > V_SHORT_TAIL else full
    for b in range(blocks):
        for l in range(L):
            _vertex_step(
                P, L + b * V_ROWS * L + l, l, w0, w1, w2, c2, c3, c23, s2, s3, s23, Z, R, A, ia2, W
            )
    if blocks == full:
        for l in range(tail):
            _vertex_step(
                P,
                L + full * V_ROWS * L + l,
                l,
                w0,
                w1,
                w2,
                c2,
                c3,
                c23,
                s2,
                s3,
                s23,
                Z,
                R,
                A,
                ia2,
                W,
            )


@njit(cache=True, inline="always")
def _lane_max(W, o):  # pragma: no cover - compiled
    """The largest of ``W[o:o + 16]``, pairwise (the lanes' maxima are never NaN)."""
    a = (W[o], W[o + 1], W[o + 2], W[o + 3], W[o + 4], W[o + 5], W[o + 6], W[o + 7])
    b = (W[o + 8], W[o + 9], W[o + 10], W[o + 11], W[o + 12], W[o + 13], W[o + 14], W[o + 15])
    c = (
        _larger(a[0], b[0]),
        _larger(a[1], b[1]),
        _larger(a[2], b[2]),
        _larger(a[3], b[3]),
        _larger(a[4], b[4]),
        _larger(a[5], b[5]),
        _larger(a[6], b[6]),
        _larger(a[7], b[7]),
    )
    d = (_larger(c[0], c[4]), _larger(c[1], c[5]), _larger(c[2], c[6]), _larger(c[3], c[7]))
    return _larger(_larger(d[0], d[2]), _larger(d[1], d[3]))


# inlined into robust_design (at every control step, once per arm): as a called function
# its many array arguments cost reference counting at each call (about 1 us a step for
# two arms, measured); the floating-point operations are the same
@njit(cache=True, inline="always")
def uncertainty_bounds(
    p0, P, x, Rhat, alpha, dominant, eps, H, M, A0, B0, D, Dinv, C, dD, E, W
):  # pragma: no cover - compiled
    """``H``, ``M`` (6x6) at arm state ``x``; ``A0``, ``B0`` get the nominal SDC.

    ``p0`` nominal packed arm parameters, ``P`` the vertex record
    (:func:`~cooplift.controllers.robust_sdre.vertex_record` of the vertex
    parameters), ``Rhat`` (3x3), ``alpha``, ``dominant`` (row-sum bound) and
    ``eps`` as in :func:`~cooplift.controllers.robust_sdre.uncertainty_bounds`;
    ``D``, ``Dinv``, ``C``, ``dD``, ``E`` (2x3x3) and ``W`` (:data:`N_LANE_WORK`)
    are workspaces.  ``D`` holds ``D(q)`` of the nominal arm on return.  Raises
    ``ZeroDivisionError`` when the mass matrix of a vertex is singular (``H``,
    ``M`` and ``E`` are then not written).
    """
    ARM.sdc(p0, x, A0, B0, D, Dinv, C, dD)
    ia2 = 1.0 / (alpha * alpha)
    vertex_maxima(
        P,
        x[3],
        x[4],
        x[5],
        math.cos(x[1]),
        math.cos(x[2]),
        math.cos(x[1] + x[2]),
        math.sin(x[1]),
        math.sin(x[2]),
        math.sin(x[1] + x[2]),
        _block3(D, 0, 0),
        _block3(Rhat, 0, 0),
        _block3(A0, 3, 3),
        ia2,
        W,
    )
    L = V_LANES
    # every lane's maximum is >= 0.0 (it starts at 0.0) and never NaN, so the order in
    # which the lanes are combined does not change a bit of the largest
    if _lane_max(W, 18 * L) != 0.0:
        raise ZeroDivisionError("uncertainty_bounds: singular mass matrix at a vertex")
    EH = E[0]
    EM = E[1]
    for e in range(9):
        EH[e // 3, e % 3] = _lane_max(W, e * L)
        EM[e // 3, e % 3] = _lane_max(W, (9 + e) * L)
    for i in range(6):
        for j in range(6):
            H[i, j] = 0.0
            M[i, j] = 0.0
        H[i, i] = eps
        M[i, i] = eps
    for i in range(3):
        if dominant:
            sh = 0.0
            sm = 0.0
            for j in range(3):
                sh += EH[i, j]
                sm += EM[i, j]
            H[3 + i, 3 + i] += sh
            M[3 + i, 3 + i] += sm
        else:
            for j in range(3):
                H[3 + i, 3 + j] += EH[i, j]
                M[3 + i, 3 + j] += EM[i, j]


# ----------------------------------------------------------------- ArmRiccati's warm step
#: Request code of the controller slots: a warm Riccati step was not accepted.
REQUEST_SOLVE = 1
#: Named layout of the int ``mode`` record kept across calls:
#: ``M_HOLD`` this step uses ``Plast`` as given (a held or an external solution),
#: ``M_HAVE`` a solution exists, ``M_SOLVER``/``M_CODE`` the solver that asked and its
#: kernel code, ``M_STEP`` control steps done, ``M_E0`` MiSS: ``e(0)`` is stored.
M_HOLD, M_HAVE, M_SOLVER, M_CODE, M_STEP, M_E0 = range(6)
N_MODE = 6
#: Columns of ``istat`` (per solver): warm calls, Newton iterations, factorisations.
S_CALLS, S_ITS, S_FACT, S_LAST = range(4)


@njit(cache=True, inline="always")
def arms_riccati_data(Ak, Bk, Qk, Rk, cols, SA, SB, SQ, SR):  # pragma: no cover - compiled
    """The equations of :func:`arms_riccati`: one stacked (``SA.shape[0] == 1``) or one per arm."""
    n = Ak.shape[0]
    nu = Bk.shape[2]
    ns = SA.shape[0]
    for k in range(n):
        s = 0 if ns == 1 else k
        o = 6 * k if ns == 1 else 0
        for r in range(6):
            for c in range(6):
                SA[s, o + r, o + c] = Ak[k, r, c]
                SQ[s, o + r, o + c] = Qk[k, r, c]
            for c in range(nu):
                SB[s, o + r, cols[k, c]] = Bk[k, r, c]
        for r in range(nu):
            for c in range(nu):
                SR[s, cols[k, r], cols[k, c]] = Rk[k, r, c]


@njit(cache=True, inline="always")
def arms_riccati(
    Ak, Bk, Qk, Rk, cols, SA, SB, SQ, SR, fs, ist, Ps, given, Plast, mode, held, istat, fstat
):  # pragma: no cover - compiled
    """Warm step of :class:`~cooplift.controllers.robust_sdre.ArmRiccati` for per-arm data.

    ``Ak, Bk, Qk, Rk`` (n_arms, ...) per arm.  One solver (``SA.shape[0] == 1``):
    the stacked block-diagonal equation, arm ``k``'s inputs at ``cols[k]``; else
    one per arm.  ``fs, ist, Ps``: tuples of the solvers' ``kernel_state()``.
    Solution blocks go to ``Plast``.  Returns :data:`REQUEST_SOLVE` (``mode``
    names the solver and code) when a warm step is not accepted; solvers whose
    ``given`` flag is set already hold this step's solution.
    """
    if mode[M_HOLD] != 0:
        return 0
    arms_riccati_data(Ak, Bk, Qk, Rk, cols, SA, SB, SQ, SR)
    n = Ak.shape[0]
    ns = SA.shape[0]
    for s in range(ns):
        if given[s] != 0:
            continue
        res = RK.warm_solve_blocks(SA[s], SB[s], SQ[s], SR[s], fs[s], ist[s])
        istat[s, S_CALLS] += 1
        istat[s, S_FACT] += res[3]
        if not res[1]:
            mode[M_SOLVER] = s
            mode[M_CODE] = res[0]
            return REQUEST_SOLVE
        istat[s, S_ITS] += res[2]
        istat[s, S_LAST] = res[2]
        fstat[s] = res[4]
        given[s] = 1
    for k in range(n):
        P = Ps[0] if ns == 1 else Ps[k]
        o = 6 * k if ns == 1 else 0
        for r in range(6):
            for c in range(6):
                Plast[k, r, c] = P[o + r, o + c]
    held[0] = 0.0
    mode[M_HAVE] = 1
    return 0


@njit(cache=True, inline="always")
def step_done(given, mode):  # pragma: no cover - compiled
    """End of a control step: the next one solves its own equations."""
    mode[M_HOLD] = 0
    mode[M_STEP] += 1
    for s in range(given.shape[0]):
        given[s] = 0


# ----------------------------------------------------------------- robust SDRE slot
#: Named layout of the robust controller's ``cfg`` record.
C_ALPHA, C_AB2, C_A2, C_EPS, C_DOMINANT, C_THEOREM, C_EVERY, C_COMP = range(8)
N_CFG = 8


@njit(cache=True, inline="always")
def robust_design(
    x, am, pn, pv, Rhat, cQ, cfg, Ak, Bk, Wq, Hk, Mk, xa, A0, B0, D, Dinv, C, dD, E, W
):  # pragma: no cover - compiled
    """The auxiliary system of every arm at plant-order ``x``: ``A``, ``Bbar``, ``Qbar``.

    ``Qbar = H + a^2 M + c^2 Qhat`` with the vertex bounds ``H, M``
    (:func:`uncertainty_bounds`), ``Bbar = [B, alpha (I - B B#)]``.
    """
    alpha = cfg[C_ALPHA]
    a2 = cfg[C_A2]
    dominant = cfg[C_DOMINANT] != 0.0
    eps = cfg[C_EPS]
    for j in range(am.shape[0]):
        xa[j] = x[am[j]]
    for k in range(pn.shape[0]):
        uncertainty_bounds(
            pn[k],
            pv[k],
            xa[6 * k : 6 * k + 6],
            Rhat[k],
            alpha,
            dominant,
            eps,
            Hk[k],
            Mk[k],
            A0,
            B0,
            D,
            Dinv,
            C,
            dD,
            E,
            W,
        )
        for r in range(6):
            for c in range(6):
                Ak[k, r, c] = A0[r, c]
                Wq[k, r, c] = Hk[k, r, c] + a2 * Mk[k, r, c]
            for c in range(3):
                Bk[k, r, c] = B0[r, c]
                Bk[k, r, 3 + c] = alpha if r == c else 0.0
        for r in range(6):
            for c in range(6):
                Wq[k, r, c] += cQ[k, r, c]


@njit(cache=True)
def robust_update(
    t,
    x,
    q_r,
    qd_r,
    qdd_r,
    u,
    diag,
    am,
    pn,
    pv,
    Rhat,
    Rinv,
    cQ,
    Rbar,
    cols,
    cfg,
    comp,
    fs,
    ist,
    Ps,
    SA,
    SB,
    SQ,
    SR,
    given,
    Plast,
    mode,
    held,
    istat,
    fstat,
    margin,
    Ak,
    Bk,
    Wq,
    Hk,
    Mk,
    xa,
    A0,
    B0,
    D,
    Dinv,
    C,
    dD,
    E,
    W,
    e,
    Ke,
    t3,
    G,
    TT,
    cu,
):  # pragma: no cover - compiled
    """Standard controller slot of :class:`~cooplift.controllers.robust_sdre.RobustSDRE`.

    ``u = -Rhat^-1 B' K e + u_add`` per arm, ``K`` the auxiliary Riccati
    solution; ``diag`` = theorem_margin (n), u_robust (3n), u_feedback (3n),
    H_trace (n), M_trace (n), riccati_held (1).  The theorem's margin (smallest
    eigenvalue of ``c^2 Qhat - 2 (a^2 + b^2) Omega' Omega``) is evaluated every
    ``cfg[C_EVERY]`` steps and held in ``margin`` in between.  ``comp`` holds
    the trailing arguments of
    :func:`~cooplift.controllers._compensation_kernels.dual_compensation`
    (used when ``cfg[C_COMP]``).
    """
    n = pn.shape[0]
    robust_design(
        x, am, pn, pv, Rhat, cQ, cfg, Ak, Bk, Wq, Hk, Mk, xa, A0, B0, D, Dinv, C, dD, E, W
    )
    req = arms_riccati(
        Ak, Bk, Wq, Rbar, cols, SA, SB, SQ, SR, fs, ist, Ps, given, Plast, mode, held, istat, fstat
    )
    if req != 0:
        return req
    alpha = cfg[C_ALPHA]
    ab2 = cfg[C_AB2]
    theorem = cfg[C_THEOREM] != 0.0 and mode[M_STEP] % int(cfg[C_EVERY]) == 0
    for k in range(n):
        P = Plast[k]
        for j in range(3):
            e[j] = xa[6 * k + j] - q_r[3 * k + j]
            e[3 + j] = xa[6 * k + 3 + j] - qd_r[3 * k + j]
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += P[r, c] * e[c]
            Ke[r] = acc
        for r in range(3):  # uk = -(Rhat^-1 (B' (K e)))
            acc = 0.0
            for c in range(6):
                acc += Bk[k, c, r] * Ke[c]
            t3[r] = acc
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += Rinv[k, r, c] * t3[c]
            u[3 * k + r] = -acc
            diag[4 * n + 3 * k + r] = -acc
            diag[n + 3 * k + r] = -(alpha / ab2) * Ke[r]
        if theorem:  # T = cQ - 2 ab2 (Omega' Omega), Omega = -(alpha / ab2) P[0:3, :]
            for r in range(3):
                for c in range(6):
                    G[r, c] = -(alpha / ab2) * P[r, c]
            for r in range(6):
                for c in range(6):
                    acc = 0.0
                    for m in range(3):
                        acc += G[m, r] * G[m, c]
                    TT[r, c] = cQ[k, r, c] - 2.0 * ab2 * acc
            margin[k] = np.linalg.eigvalsh(TT)[0]
        trh = 0.0
        trm = 0.0
        for j in range(6):
            trh += Hk[k, j, j]
            trm += Mk[k, j, j]
        diag[k] = margin[k]
        diag[7 * n + k] = trh
        diag[8 * n + k] = trm
    diag[9 * n] = held[0]
    if cfg[C_COMP] != 0.0:
        dual_compensation(xa, q_r, qd_r, qdd_r, cu, *comp)
        for j in range(3 * n):
            u[j] += cu[j]
    step_done(given, mode)
    return 0


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
