"""Compiled helpers of the dual-arm closed loop.

:func:`uncertainty_bounds` gives, bit for bit, the ``H`` and ``M`` of
:func:`cooplift.controllers.robust_sdre._bounds_kernel` (the same kernels, the
same floating-point operations in the same order) with the work that does not
depend on the vertex done once: per vertex it needs only the velocity block of
``A(x, v)``, so it calls the arm kernels ``mass_matrix``, ``inv3`` and
``coriolis_matrix`` instead of the whole ``sdc`` (which also fills ``A``'s
position block and ``B``), and forms ``Rhat (D0 dA)`` once instead of once per
output entry.  ``tests/test_compiled_dual_arm.py`` checks the equality.

All functions are ``@njit(cache=True)`` and call no LAPACK.
"""

from __future__ import annotations

from numba import njit

from cooplift.plants import _arm_kernels as K


@njit(cache=True)
def uncertainty_bounds(p0, pv, x, Rhat, alpha, dominant, eps, H, M, A0, B0, D, Dinv, C, dD, E,
                       W):  # fmt: skip  # pragma: no cover - compiled
    """``H``, ``M`` (6x6) at arm state ``x``; ``A0``, ``B0`` get the nominal SDC.

    Arguments as :func:`~cooplift.controllers.robust_sdre._bounds_kernel`;
    ``W`` is unused (kept for the call signature).
    """
    K.sdc(p0, x, A0, B0, D, Dinv, C, dD)
    # loop invariants (D0 = D(q) of the nominal arm, Rhat, nominal velocity block)
    d00 = D[0, 0]
    r00 = Rhat[0, 0]
    a00 = A0[3, 3]
    eh00 = 0.0
    em00 = 0.0
    d01 = D[0, 1]
    r01 = Rhat[0, 1]
    a01 = A0[3, 4]
    eh01 = 0.0
    em01 = 0.0
    d02 = D[0, 2]
    r02 = Rhat[0, 2]
    a02 = A0[3, 5]
    eh02 = 0.0
    em02 = 0.0
    d10 = D[1, 0]
    r10 = Rhat[1, 0]
    a10 = A0[4, 3]
    eh10 = 0.0
    em10 = 0.0
    d11 = D[1, 1]
    r11 = Rhat[1, 1]
    a11 = A0[4, 4]
    eh11 = 0.0
    em11 = 0.0
    d12 = D[1, 2]
    r12 = Rhat[1, 2]
    a12 = A0[4, 5]
    eh12 = 0.0
    em12 = 0.0
    d20 = D[2, 0]
    r20 = Rhat[2, 0]
    a20 = A0[5, 3]
    eh20 = 0.0
    em20 = 0.0
    d21 = D[2, 1]
    r21 = Rhat[2, 1]
    a21 = A0[5, 4]
    eh21 = 0.0
    em21 = 0.0
    d22 = D[2, 2]
    r22 = Rhat[2, 2]
    a22 = A0[5, 5]
    eh22 = 0.0
    em22 = 0.0
    ia2 = 1.0 / (alpha * alpha)
    q = x[:3]
    qd = x[3:]
    for v in range(pv.shape[0]):
        p = pv[v]
        # velocity block of A(x, v) as K.sdc forms it, -(D^-1 (C + diag(bv))), minus A0's:
        # dA; then G = D0 dA, Rhat G, and the entries of G' Rhat G and dA' dA, in
        # the reference's order of operations (sums start from 0.0)
        K.mass_matrix(p, q, D)
        K.inv3(D, Dinv)
        K.coriolis_matrix(p, q, qd, dD, C)
        c00 = C[0, 0] + p[15]
        c01 = C[0, 1]
        c02 = C[0, 2]
        c10 = C[1, 0]
        c11 = C[1, 1] + p[16]
        c12 = C[1, 2]
        c20 = C[2, 0]
        c21 = C[2, 1]
        c22 = C[2, 2] + p[17]
        v00 = -(((0.0 + Dinv[0, 0] * c00) + Dinv[0, 1] * c10) + Dinv[0, 2] * c20) - a00
        v01 = -(((0.0 + Dinv[0, 0] * c01) + Dinv[0, 1] * c11) + Dinv[0, 2] * c21) - a01
        v02 = -(((0.0 + Dinv[0, 0] * c02) + Dinv[0, 1] * c12) + Dinv[0, 2] * c22) - a02
        v10 = -(((0.0 + Dinv[1, 0] * c00) + Dinv[1, 1] * c10) + Dinv[1, 2] * c20) - a10
        v11 = -(((0.0 + Dinv[1, 0] * c01) + Dinv[1, 1] * c11) + Dinv[1, 2] * c21) - a11
        v12 = -(((0.0 + Dinv[1, 0] * c02) + Dinv[1, 1] * c12) + Dinv[1, 2] * c22) - a12
        v20 = -(((0.0 + Dinv[2, 0] * c00) + Dinv[2, 1] * c10) + Dinv[2, 2] * c20) - a20
        v21 = -(((0.0 + Dinv[2, 0] * c01) + Dinv[2, 1] * c11) + Dinv[2, 2] * c21) - a21
        v22 = -(((0.0 + Dinv[2, 0] * c02) + Dinv[2, 1] * c12) + Dinv[2, 2] * c22) - a22
        g00 = ((0.0 + d00 * v00) + d01 * v10) + d02 * v20
        g01 = ((0.0 + d00 * v01) + d01 * v11) + d02 * v21
        g02 = ((0.0 + d00 * v02) + d01 * v12) + d02 * v22
        g10 = ((0.0 + d10 * v00) + d11 * v10) + d12 * v20
        g11 = ((0.0 + d10 * v01) + d11 * v11) + d12 * v21
        g12 = ((0.0 + d10 * v02) + d11 * v12) + d12 * v22
        g20 = ((0.0 + d20 * v00) + d21 * v10) + d22 * v20
        g21 = ((0.0 + d20 * v01) + d21 * v11) + d22 * v21
        g22 = ((0.0 + d20 * v02) + d21 * v12) + d22 * v22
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
