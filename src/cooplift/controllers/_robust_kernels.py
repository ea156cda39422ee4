"""Compiled kernel of the robust SDRE's uncertainty bounds (SPEC §5 eqs. 9-10).

:func:`uncertainty_bounds` is the one implementation of the bounds: the Python
:class:`cooplift.controllers.robust_sdre.RobustSDRE` and the compiled dual-arm
loop both call it.  It returns, bit for bit, the ``H``, ``M`` (and the nominal
SDC ``A0``, ``B0``) of the plain composition of the arm kernels (``sdc`` at
every vertex, kept as the oracle in ``tests/test_compiled_dual_arm.py``),
about ten times faster.  The arm laws come from the scalar term kernels of
:mod:`cooplift.plants._arm_kernels` (``mass_matrix_terms``, ``inv3_terms``,
``mass_matrix_partial_terms``, ``coriolis_terms``), the same ones the array
kernels ``mass_matrix``, ``inv3``, ``mass_matrix_partials`` and
``coriolis_matrix`` fill their outputs from, so the same floating-point
operations run in the same order (sums start from ``0.0``, no reassociation,
no fast-math).  What does not depend on the vertex is done once per call: the
joint trigonometry, the nominal ``sdc``, ``D0`` and ``Rhat``; per vertex the
kernel forms the velocity block of ``A(x, v)`` (``-(D^-1 (C + diag(bv)))``)
and ``Rhat (D0 dA)`` once instead of once per output entry.

All functions are ``@njit(cache=True)`` and call no LAPACK.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.controllers._compensation_kernels import dual_compensation
from cooplift.plants import _arm_kernels as K
from cooplift.riccati import kernels as RK

BV1 = K.BV1


@njit(cache=True)
def uncertainty_bounds(p0, pv, x, Rhat, alpha, dominant, eps, H, M, A0, B0, D, Dinv, C, dD, E,
                       W):  # fmt: skip  # pragma: no cover - compiled
    """``H``, ``M`` (6x6) at arm state ``x``; ``A0``, ``B0`` get the nominal SDC.

    ``p0`` nominal packed arm parameters, ``pv`` the vertex parameter vectors
    (:func:`~cooplift.controllers.robust_sdre.vertex_parameters`), ``Rhat``
    (3x3), ``alpha``, ``dominant`` (row-sum bound) and ``eps`` as in
    :func:`~cooplift.controllers.robust_sdre.uncertainty_bounds`; ``D``,
    ``Dinv``, ``C``, ``dD``, ``E`` (2x3x3) are workspaces, ``W`` is unused.
    ``D`` holds ``D(q)`` of the nominal arm on return.
    """
    K.sdc(p0, x, A0, B0, D, Dinv, C, dD)
    # loop invariants (D0 = D(q) of the nominal arm, Rhat, nominal velocity block)
    z00 = D[0, 0]
    r00 = Rhat[0, 0]
    a00 = A0[3, 3]
    eh00 = 0.0
    em00 = 0.0
    z01 = D[0, 1]
    r01 = Rhat[0, 1]
    a01 = A0[3, 4]
    eh01 = 0.0
    em01 = 0.0
    z02 = D[0, 2]
    r02 = Rhat[0, 2]
    a02 = A0[3, 5]
    eh02 = 0.0
    em02 = 0.0
    z10 = D[1, 0]
    r10 = Rhat[1, 0]
    a10 = A0[4, 3]
    eh10 = 0.0
    em10 = 0.0
    z11 = D[1, 1]
    r11 = Rhat[1, 1]
    a11 = A0[4, 4]
    eh11 = 0.0
    em11 = 0.0
    z12 = D[1, 2]
    r12 = Rhat[1, 2]
    a12 = A0[4, 5]
    eh12 = 0.0
    em12 = 0.0
    z20 = D[2, 0]
    r20 = Rhat[2, 0]
    a20 = A0[5, 3]
    eh20 = 0.0
    em20 = 0.0
    z21 = D[2, 1]
    r21 = Rhat[2, 1]
    a21 = A0[5, 4]
    eh21 = 0.0
    em21 = 0.0
    z22 = D[2, 2]
    r22 = Rhat[2, 2]
    a22 = A0[5, 5]
    eh22 = 0.0
    em22 = 0.0
    ia2 = 1.0 / (alpha * alpha)
    c2 = math.cos(x[1])
    c3 = math.cos(x[2])
    c23 = math.cos(x[1] + x[2])
    s2 = math.sin(x[1])
    s3 = math.sin(x[2])
    s23 = math.sin(x[1] + x[2])
    w0 = x[3]
    w1 = x[4]
    w2 = x[5]
    for v in range(pv.shape[0]):
        p = pv[v]
        # velocity block of A(x, v) as K.sdc forms it, -(D^-1 (C + diag(bv))), minus A0's:
        # dA; then G = D0 dA, Rhat G, and the entries of G' Rhat G and dA' dA, in
        # the reference's order of operations (sums start from 0.0)
        # K.mass_matrix, K.inv3, K.mass_matrix_partials, K.coriolis_matrix with the
        # joint trigonometry of this step, then + diag(bv) as K.sdc does
        d11, d12, d13, d22, d23, d33 = K.mass_matrix_terms(p, c2, c3, c23)
        det, i00, i01, i02, i10, i11, i12, i20, i21, i22 = K.inv3_terms(
            d11, d12, d13, d12, d22, d23, d13, d23, d33
        )
        if det == 0.0:
            raise ZeroDivisionError("uncertainty_bounds: singular mass matrix at a vertex")
        h100, h101, h102, h200, h201, h202, h211, h212 = K.mass_matrix_partial_terms(p, s2, s3, s23)
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = K.coriolis_terms(
            h100, h101, h102, h200, h201, h202, h211, h212, w0, w1, w2
        )
        c00 = c00 + p[BV1]
        c11 = c11 + p[BV1 + 1]
        c22 = c22 + p[BV1 + 2]
        v00 = -(((0.0 + i00 * c00) + i01 * c10) + i02 * c20) - a00
        v01 = -(((0.0 + i00 * c01) + i01 * c11) + i02 * c21) - a01
        v02 = -(((0.0 + i00 * c02) + i01 * c12) + i02 * c22) - a02
        v10 = -(((0.0 + i10 * c00) + i11 * c10) + i12 * c20) - a10
        v11 = -(((0.0 + i10 * c01) + i11 * c11) + i12 * c21) - a11
        v12 = -(((0.0 + i10 * c02) + i11 * c12) + i12 * c22) - a12
        v20 = -(((0.0 + i20 * c00) + i21 * c10) + i22 * c20) - a20
        v21 = -(((0.0 + i20 * c01) + i21 * c11) + i22 * c21) - a21
        v22 = -(((0.0 + i20 * c02) + i21 * c12) + i22 * c22) - a22
        g00 = ((0.0 + z00 * v00) + z01 * v10) + z02 * v20
        g01 = ((0.0 + z00 * v01) + z01 * v11) + z02 * v21
        g02 = ((0.0 + z00 * v02) + z01 * v12) + z02 * v22
        g10 = ((0.0 + z10 * v00) + z11 * v10) + z12 * v20
        g11 = ((0.0 + z10 * v01) + z11 * v11) + z12 * v21
        g12 = ((0.0 + z10 * v02) + z11 * v12) + z12 * v22
        g20 = ((0.0 + z20 * v00) + z21 * v10) + z22 * v20
        g21 = ((0.0 + z20 * v01) + z21 * v11) + z22 * v21
        g22 = ((0.0 + z20 * v02) + z21 * v12) + z22 * v22
        h00 = ((0.0 + r00 * g00) + r01 * g10) + r02 * g20
        h01 = ((0.0 + r00 * g01) + r01 * g11) + r02 * g21
        h02 = ((0.0 + r00 * g02) + r01 * g12) + r02 * g22
        h10 = ((0.0 + r10 * g00) + r11 * g10) + r12 * g20
        h11 = ((0.0 + r10 * g01) + r11 * g11) + r12 * g21
        h12 = ((0.0 + r10 * g02) + r11 * g12) + r12 * g22
        h20 = ((0.0 + r20 * g00) + r21 * g10) + r22 * g20
        h21 = ((0.0 + r20 * g01) + r21 * g11) + r22 * g21
        h22 = ((0.0 + r20 * g02) + r21 * g12) + r22 * g22
        nh = abs(((0.0 + g00 * h00) + g10 * h10) + g20 * h20)
        nm = abs(((0.0 + v00 * v00) + v10 * v10) + v20 * v20) * ia2
        if nh > eh00:
            eh00 = nh
        if nm > em00:
            em00 = nm
        nh = abs(((0.0 + g00 * h01) + g10 * h11) + g20 * h21)
        nm = abs(((0.0 + v00 * v01) + v10 * v11) + v20 * v21) * ia2
        if nh > eh01:
            eh01 = nh
        if nm > em01:
            em01 = nm
        nh = abs(((0.0 + g00 * h02) + g10 * h12) + g20 * h22)
        nm = abs(((0.0 + v00 * v02) + v10 * v12) + v20 * v22) * ia2
        if nh > eh02:
            eh02 = nh
        if nm > em02:
            em02 = nm
        nh = abs(((0.0 + g01 * h00) + g11 * h10) + g21 * h20)
        nm = abs(((0.0 + v01 * v00) + v11 * v10) + v21 * v20) * ia2
        if nh > eh10:
            eh10 = nh
        if nm > em10:
            em10 = nm
        nh = abs(((0.0 + g01 * h01) + g11 * h11) + g21 * h21)
        nm = abs(((0.0 + v01 * v01) + v11 * v11) + v21 * v21) * ia2
        if nh > eh11:
            eh11 = nh
        if nm > em11:
            em11 = nm
        nh = abs(((0.0 + g01 * h02) + g11 * h12) + g21 * h22)
        nm = abs(((0.0 + v01 * v02) + v11 * v12) + v21 * v22) * ia2
        if nh > eh12:
            eh12 = nh
        if nm > em12:
            em12 = nm
        nh = abs(((0.0 + g02 * h00) + g12 * h10) + g22 * h20)
        nm = abs(((0.0 + v02 * v00) + v12 * v10) + v22 * v20) * ia2
        if nh > eh20:
            eh20 = nh
        if nm > em20:
            em20 = nm
        nh = abs(((0.0 + g02 * h01) + g12 * h11) + g22 * h21)
        nm = abs(((0.0 + v02 * v01) + v12 * v11) + v22 * v21) * ia2
        if nh > eh21:
            eh21 = nh
        if nm > em21:
            em21 = nm
        nh = abs(((0.0 + g02 * h02) + g12 * h12) + g22 * h22)
        nm = abs(((0.0 + v02 * v02) + v12 * v12) + v22 * v22) * ia2
        if nh > eh22:
            eh22 = nh
        if nm > em22:
            em22 = nm
    EH = E[0]
    EM = E[1]
    EH[0, 0] = eh00
    EM[0, 0] = em00
    EH[0, 1] = eh01
    EM[0, 1] = em01
    EH[0, 2] = eh02
    EM[0, 2] = em02
    EH[1, 0] = eh10
    EM[1, 0] = em10
    EH[1, 1] = eh11
    EM[1, 1] = em11
    EH[1, 2] = eh12
    EM[1, 2] = em12
    EH[2, 0] = eh20
    EM[2, 0] = em20
    EH[2, 1] = eh21
    EM[2, 1] = em21
    EH[2, 2] = eh22
    EM[2, 2] = em22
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


@njit(cache=True)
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


@njit(cache=True)
def arms_riccati(Ak, Bk, Qk, Rk, cols, SA, SB, SQ, SR, fs, ist, Ps, given, Plast, mode, held,
                 istat, fstat):  # fmt: skip  # pragma: no cover - compiled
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


@njit(cache=True)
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


@njit(cache=True)
def robust_design(x, am, pn, pv, Rhat, cQ, cfg, Ak, Bk, Wq, Hk, Mk, xa, A0, B0, D, Dinv, C, dD,
                  E, W):  # fmt: skip  # pragma: no cover - compiled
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
        uncertainty_bounds(pn[k], pv[k], xa[6 * k : 6 * k + 6], Rhat[k], alpha, dominant, eps,
                           Hk[k], Mk[k], A0, B0, D, Dinv, C, dD, E, W)  # fmt: skip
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
def robust_update(t, x, q_r, qd_r, qdd_r, u, diag, am, pn, pv, Rhat, Rinv, cQ, Rbar, cols, cfg,
                  comp, fs, ist, Ps, SA, SB, SQ, SR, given, Plast, mode, held, istat, fstat,
                  margin, Ak, Bk, Wq, Hk, Mk, xa, A0, B0, D, Dinv, C, dD, E, W, e, Ke, t3, G, TT,
                  cu):  # fmt: skip  # pragma: no cover - compiled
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
    robust_design(x, am, pn, pv, Rhat, cQ, cfg, Ak, Bk, Wq, Hk, Mk, xa, A0, B0, D, Dinv, C, dD,
                  E, W)  # fmt: skip
    req = arms_riccati(Ak, Bk, Wq, Rbar, cols, SA, SB, SQ, SR, fs, ist, Ps, given, Plast, mode,
                       held, istat, fstat)  # fmt: skip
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
