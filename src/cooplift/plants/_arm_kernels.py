"""Compiled kernels of the 3-link planar arm (models.md §6).

Every function takes the packed parameter vector ``p`` (see :data:`P_LAYOUT`)
and works on plain float64 arrays, so it can be called from Python and from
other ``numba.njit`` code (whole compiled closed loops).  None of them calls
LAPACK: ``cache=True`` then stores the machine code in ``__pycache__`` and a
new process loads it in milliseconds instead of compiling again.

Conventions: links move in a vertical plane, gravity along -Y, joint angles
relative, the first measured from +X.  ``q``, ``qd`` are joint angles [rad]
and rates [rad/s].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift._linalg import inv3, inv3_terms, store3x3

#: Index of each physical parameter in the packed vector ``p``.
P_LAYOUT = {
    "l1": 0,
    "l2": 1,
    "l3": 2,
    "m1": 3,
    "m2": 4,
    "m3": 5,
    "r1": 6,
    "r2": 7,
    "r3": 8,
    "I1": 9,
    "I2": 10,
    "I3": 11,
    "g": 12,
    "xb": 13,
    "yb": 14,
    "bv1": 15,
    "bv2": 16,
    "bv3": 17,
    "bd1": 18,
    "bd2": 19,
    "bd3": 20,
    "bs1": 21,
    "bs2": 22,
    "bs3": 23,
    "eps": 24,
    "eps_s": 25,
    "us1": 26,
    "us2": 27,
    "us3": 28,
    "wnl1": 29,
    "wnl2": 30,
    "wnl3": 31,
}
N_PARAMS = 32
# named offsets into ``p`` (the literals of the kernels below follow the same layout)
L1, G, XB, YB, BV1, US1, WNL1 = (P_LAYOUT[k] for k in ("l1", "g", "xb", "yb", "bv1", "us1", "wnl1"))


# ------------------------------------------------------------------ scalar terms
# The laws in scalars, written once: the array kernels below fill their output
# arrays from them, and loops that evaluate the laws many times at one joint
# configuration (the robust SDRE's uncertainty-box vertices) call them with the
# trigonometry computed once.  ``inline="always"`` lets numba fold them into the
# caller, where the tuple results become registers.
@njit(cache=True, inline="always")
def mass_matrix_terms(p, c2, c3, c23):
    """Distinct entries ``(d11, d12, d13, d22, d23, d33)`` of D(q) [kg m^2].

    ``c2 = cos q2``, ``c3 = cos q3``, ``c23 = cos(q2 + q3)``.
    """
    l1, l2 = p[0], p[1]
    m1, m2, m3 = p[3], p[4], p[5]
    r1, r2, r3 = p[6], p[7], p[8]
    I1, I2, I3 = p[9], p[10], p[11]
    d11 = (
        I1
        + I2
        + I3
        + m1 * r1 * r1
        + m2 * (l1 * l1 + r2 * r2 + 2.0 * l1 * r2 * c2)
        + m3
        * (
            l1 * l1
            + l2 * l2
            + r3 * r3
            + 2.0 * l1 * l2 * c2
            + 2.0 * l1 * r3 * c23
            + 2.0 * l2 * r3 * c3
        )
    )
    d12 = (
        I2
        + I3
        + m2 * (r2 * r2 + l1 * r2 * c2)
        + m3 * (l2 * l2 + r3 * r3 + l1 * l2 * c2 + l1 * r3 * c23 + 2.0 * l2 * r3 * c3)
    )
    d13 = I3 + m3 * (r3 * r3 + l1 * r3 * c23 + l2 * r3 * c3)
    d22 = I2 + I3 + m2 * r2 * r2 + m3 * (l2 * l2 + r3 * r3 + 2.0 * l2 * r3 * c3)
    d23 = I3 + m3 * (r3 * r3 + l2 * r3 * c3)
    d33 = I3 + m3 * r3 * r3
    return d11, d12, d13, d22, d23, d33


@njit(cache=True, inline="always")
def mass_matrix_partial_terms(p, s2, s3, s23):
    """Distinct non-zero entries of dD/dq_i: ``(h100, h101, h102, h200, h201, h202, h211, h212)``.

    ``hikj = dD_kj/dq_i`` (``i`` the joint, 0-based); D does not depend on
    ``q1``, and the remaining entries follow by symmetry (``hijk = hikj``) or
    are zero.  ``s2 = sin q2``, ``s3 = sin q3``, ``s23 = sin(q2 + q3)``.
    """
    l1, l2 = p[0], p[1]
    m2, m3 = p[4], p[5]
    r2, r3 = p[7], p[8]
    ha = -(m2 * l1 * r2 + m3 * l1 * l2) * s2 - m3 * l1 * r3 * s23
    h100 = 2.0 * ha
    h102 = -m3 * l1 * r3 * s23
    h200 = -2.0 * m3 * r3 * (l1 * s23 + l2 * s3)
    h201 = -m3 * l1 * r3 * s23 - 2.0 * m3 * l2 * r3 * s3
    h202 = -m3 * r3 * (l1 * s23 + l2 * s3)
    h211 = -2.0 * m3 * l2 * r3 * s3
    h212 = -m3 * l2 * r3 * s3
    return h100, ha, h102, h200, h201, h202, h211, h212


@njit(cache=True, inline="always")
def coriolis_terms(h100, h101, h102, h200, h201, h202, h211, h212, w0, w1, w2):
    """Entries ``(c00, c01, c02, c10, c11, c12, c20, c21, c22)`` of C(q, qd).

    Christoffel form ``C[k, j] = sum_i 0.5 (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) qd_i``
    with the partials of :func:`mass_matrix_partial_terms` and ``qd = (w0, w1, w2)``;
    each sum runs over ``i = 0, 1, 2`` from ``0.0``, the zero partials written
    as ``0.0`` so that every operation of the full sum is kept.
    """
    h110, h120, h210, h220, h221 = h101, h102, h201, h202, h212
    c00 = ((0.0 + 0.5 * (0.0 + 0.0 - 0.0) * w0) + 0.5 * (h100 + 0.0 - 0.0) * w1) + 0.5 * (
        h200 + 0.0 - 0.0
    ) * w2
    c01 = ((0.0 + 0.5 * (0.0 + h100 - 0.0) * w0) + 0.5 * (h101 + h101 - 0.0) * w1) + 0.5 * (
        h201 + h102 - 0.0
    ) * w2
    c02 = ((0.0 + 0.5 * (0.0 + h200 - 0.0) * w0) + 0.5 * (h102 + h201 - 0.0) * w1) + 0.5 * (
        h202 + h202 - 0.0
    ) * w2
    c10 = ((0.0 + 0.5 * (0.0 + 0.0 - h100) * w0) + 0.5 * (h110 + 0.0 - h110) * w1) + 0.5 * (
        h210 + 0.0 - h120
    ) * w2
    c11 = ((0.0 + 0.5 * (0.0 + h110 - h101) * w0) + 0.5 * (0.0 + 0.0 - 0.0) * w1) + 0.5 * (
        h211 + 0.0 - 0.0
    ) * w2
    c12 = ((0.0 + 0.5 * (0.0 + h210 - h102) * w0) + 0.5 * (0.0 + h211 - 0.0) * w1) + 0.5 * (
        h212 + h212 - 0.0
    ) * w2
    c20 = ((0.0 + 0.5 * (0.0 + 0.0 - h200) * w0) + 0.5 * (h120 + 0.0 - h210) * w1) + 0.5 * (
        h220 + 0.0 - h220
    ) * w2
    c21 = ((0.0 + 0.5 * (0.0 + h120 - h201) * w0) + 0.5 * (0.0 + 0.0 - h211) * w1) + 0.5 * (
        h221 + 0.0 - h221
    ) * w2
    c22 = ((0.0 + 0.5 * (0.0 + h220 - h202) * w0) + 0.5 * (0.0 + h221 - h212) * w1) + 0.5 * (
        0.0 + 0.0 - 0.0
    ) * w2
    return c00, c01, c02, c10, c11, c12, c20, c21, c22


@njit(cache=True, inline="always")
def friction_nonviscous_terms(p, w0, w1, w2):
    """Smoothed Stribeck friction (the non-viscous part) of the joints at rates ``w`` [N m]."""
    eps = p[24]
    eps_s = p[25]
    f0 = (p[18] + (p[21] - p[18]) * math.exp(-abs(w0) / eps)) * math.tanh(w0 / eps_s)
    f1 = (p[19] + (p[22] - p[19]) * math.exp(-abs(w1) / eps)) * math.tanh(w1 / eps_s)
    f2 = (p[20] + (p[23] - p[20]) * math.exp(-abs(w2) / eps)) * math.tanh(w2 / eps_s)
    return f0, f1, f2


@njit(cache=True, inline="always")
def gravity_terms(p, c1, c12, c123):
    """Gravity torque ``(G1, G2, G3)`` [N m]; ``c1 = cos q1``, ``c12 = cos(q1 + q2)``, ``c123``."""
    l1, l2 = p[0], p[1]
    m1, m2, m3 = p[3], p[4], p[5]
    r1, r2, r3 = p[6], p[7], p[8]
    g = p[12]
    g3 = g * m3 * r3 * c123
    g2 = g * (m2 * r2 + m3 * l2) * c12 + g3
    g1 = g * (m1 * r1 + m2 * l1 + m3 * l1) * c1 + g2
    return g1, g2, g3


@njit(cache=True, inline="always")
def jacobian_terms(p, s1, s12, s123, c1, c12, c123):
    """Planar Jacobian (rows x, y, phi) as a row-major 9-tuple.

    ``s1 = sin q1``, ``s12 = sin(q1 + q2)``, ``s123 = sin(q1 + q2 + q3)``, likewise ``c``.
    """
    l1, l2, l3 = p[0], p[1], p[2]
    j02 = -l3 * s123
    j01 = -l2 * s12 + j02
    j00 = -l1 * s1 + j01
    j12 = l3 * c123
    j11 = l2 * c12 + j12
    j10 = l1 * c1 + j11
    return j00, j01, j02, j10, j11, j12, 1.0, 1.0, 1.0


@njit(cache=True, inline="always")
def jacobian_dot_qd_terms(p, s1, s12, s123, c1, c12, c123, w0, w1, w2):
    """``Jdot(q, qd) @ qd`` as a 3-tuple (trigonometry as in :func:`jacobian_terms`)."""
    l1, l2, l3 = p[0], p[1], p[2]
    w12 = w0 + w1
    w123 = w12 + w2
    a0 = -(l1 * c1 * w0 * w0 + l2 * c12 * w12 * w12 + l3 * c123 * w123 * w123)
    a1 = -(l1 * s1 * w0 * w0 + l2 * s12 * w12 * w12 + l3 * s123 * w123 * w123)
    return a0, a1, 0.0


# ------------------------------------------------------------------ array kernels
@njit(cache=True)
def mass_matrix(p, q, out):
    """Joint-space inertia matrix D(q) into ``out`` (3x3) [kg m^2]."""
    d11, d12, d13, d22, d23, d33 = mass_matrix_terms(
        p, math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2])
    )
    store3x3(out, (d11, d12, d13, d12, d22, d23, d13, d23, d33))


@njit(cache=True)
def mass_matrix_partials(p, q, dD):
    """Partial derivatives dD/dq_i into ``dD`` (3x3x3, first index i)."""
    h100, h101, h102, h200, h201, h202, h211, h212 = mass_matrix_partial_terms(
        p, math.sin(q[1]), math.sin(q[2]), math.sin(q[1] + q[2])
    )
    store3x3(dD[0], (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    store3x3(dD[1], (h100, h101, h102, h101, 0.0, 0.0, h102, 0.0, 0.0))
    store3x3(dD[2], (h200, h201, h202, h201, h211, h212, h202, h212, 0.0))


@njit(cache=True)
def coriolis_matrix(p, q, qd, dD, out):
    """Christoffel-form Coriolis matrix C(q, qd) into ``out`` (:func:`coriolis_terms`).

    ``C @ qd`` is the Coriolis/centrifugal torque and ``Ddot - 2C`` is skew.
    ``dD`` (3x3x3) is kept in the signature for the callers' workspace layout
    and is not touched.
    """
    h = mass_matrix_partial_terms(p, math.sin(q[1]), math.sin(q[2]), math.sin(q[1] + q[2]))
    c = coriolis_terms(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], qd[0], qd[1], qd[2])
    store3x3(out, c)


@njit(cache=True)
def gravity(p, q, out):
    """Gravity torque G(q) into ``out`` (3,) [N m]."""
    a12 = q[0] + q[1]
    g = gravity_terms(p, math.cos(q[0]), math.cos(a12), math.cos(a12 + q[2]))
    out[0] = g[0]
    out[1] = g[1]
    out[2] = g[2]


@njit(cache=True)
def friction(p, qd, out):
    """Joint friction b(qd) into ``out`` [N m]: viscous plus smoothed Stribeck term."""
    f = friction_nonviscous_terms(p, qd[0], qd[1], qd[2])
    for i in range(3):
        out[i] = p[BV1 + i] * qd[i] + f[i]


@njit(cache=True)
def friction_nonviscous(p, qd, out):
    """The non-viscous part of the friction (the part not in the SDC matrix A) [N m]."""
    f = friction_nonviscous_terms(p, qd[0], qd[1], qd[2])
    for i in range(3):
        out[i] = f[i]


@njit(cache=True)
def forward_kinematics(p, q, out):
    """End-effector pose ``(x, y, phi)`` into ``out`` [m, m, rad]."""
    l1, l2, l3 = p[0], p[1], p[2]
    a1 = q[0]
    a12 = q[0] + q[1]
    a123 = a12 + q[2]
    out[0] = p[13] + l1 * math.cos(a1) + l2 * math.cos(a12) + l3 * math.cos(a123)
    out[1] = p[14] + l1 * math.sin(a1) + l2 * math.sin(a12) + l3 * math.sin(a123)
    out[2] = a123


@njit(cache=True)
def jacobian(p, q, out):
    """Planar Jacobian (rows x, y, phi) into ``out`` (3x3)."""
    a12 = q[0] + q[1]
    a123 = a12 + q[2]
    j = jacobian_terms(
        p,
        math.sin(q[0]),
        math.sin(a12),
        math.sin(a123),
        math.cos(q[0]),
        math.cos(a12),
        math.cos(a123),
    )
    store3x3(out, j)


@njit(cache=True)
def jacobian_dot_qd(p, q, qd, out):
    """The velocity-product acceleration ``Jdot(q, qd) @ qd`` into ``out`` (3,)."""
    a12 = q[0] + q[1]
    a123 = a12 + q[2]
    a = jacobian_dot_qd_terms(
        p,
        math.sin(q[0]),
        math.sin(a12),
        math.sin(a123),
        math.cos(q[0]),
        math.cos(a12),
        math.cos(a123),
        qd[0],
        qd[1],
        qd[2],
    )
    out[0] = a[0]
    out[1] = a[1]
    out[2] = a[2]


@njit(cache=True, inline="always")
def arm_terms(p, q, qd, D, Dinv, C, J, Jinv, h, jdqd):
    """All joint-space terms of one arm at ``(q, qd)``, each joint sine and cosine once.

    Into ``D`` = D(q), ``Dinv`` = D^-1, ``C`` = C(q, qd), ``J``, ``Jinv`` = J^-1,
    ``h`` = C qd + G + b(qd) and ``jdqd`` = Jdot qd, the values of
    :func:`mass_matrix`, :func:`inv3`, :func:`coriolis_matrix`, :func:`gravity`,
    :func:`friction`, :func:`jacobian` and :func:`jacobian_dot_qd`.  Returns
    ``det J`` (0.0 at a singular configuration, ``Jinv`` then NaN, as :func:`inv3`).
    """
    a12 = q[0] + q[1]
    a123 = a12 + q[2]
    s1, s12, s123 = math.sin(q[0]), math.sin(a12), math.sin(a123)
    c1, c12, c123 = math.cos(q[0]), math.cos(a12), math.cos(a123)
    q23 = q[1] + q[2]
    d11, d12, d13, d22, d23, d33 = mass_matrix_terms(
        p, math.cos(q[1]), math.cos(q[2]), math.cos(q23)
    )
    store3x3(D, (d11, d12, d13, d12, d22, d23, d13, d23, d33))
    r = inv3_terms(d11, d12, d13, d12, d22, d23, d13, d23, d33)
    store3x3(Dinv, r[1:])  # NaN when singular, as inv3
    w0, w1, w2 = qd[0], qd[1], qd[2]
    hh = mass_matrix_partial_terms(p, math.sin(q[1]), math.sin(q[2]), math.sin(q23))
    c = coriolis_terms(hh[0], hh[1], hh[2], hh[3], hh[4], hh[5], hh[6], hh[7], w0, w1, w2)
    store3x3(C, c)
    g = gravity_terms(p, c1, c12, c123)
    f = friction_nonviscous_terms(p, w0, w1, w2)
    for i in range(3):
        acc = g[i] + (p[BV1 + i] * qd[i] + f[i])
        for j in range(3):
            acc += C[i, j] * qd[j]
        h[i] = acc
    j = jacobian_terms(p, s1, s12, s123, c1, c12, c123)
    store3x3(J, j)
    rj = inv3_terms(j[0], j[1], j[2], j[3], j[4], j[5], j[6], j[7], j[8])
    store3x3(Jinv, rj[1:])  # NaN when singular, as inv3
    a = jacobian_dot_qd_terms(p, s1, s12, s123, c1, c12, c123, w0, w1, w2)
    jdqd[0] = a[0]
    jdqd[1] = a[1]
    jdqd[2] = a[2]
    return rj[0]


@njit(cache=True)
def sdc(p, x, A, B, D, Dinv, C, dD):
    """State-dependent coefficients of Paper B eq. (30) into ``A`` (6x6), ``B`` (6x3).

    ``A = [[0, I], [0, -D^-1 (C + diag(bv))]]``, ``B = [[0], [D^-1]]``.
    ``D``, ``Dinv``, ``C`` (3x3) and ``dD`` (3x3x3) are workspace; on return
    they hold D(q), D(q)^-1 and C(q, qd).
    """
    q = x[:3]
    qd = x[3:]
    mass_matrix(p, q, D)
    inv3(D, Dinv)
    coriolis_matrix(p, q, qd, dD, C)
    A[:, :] = 0.0
    B[:, :] = 0.0
    for i in range(3):
        A[i, 3 + i] = 1.0
        C[i, i] += p[15 + i]
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += Dinv[i, k] * C[k, j]
            A[3 + i, 3 + j] = -acc
            B[3 + i, j] = Dinv[i, j]
    for i in range(3):
        C[i, i] -= p[15 + i]


@njit(cache=True)
def forward_dynamics(p, x, u, f_ext, xdot, D, Dinv, C, dD, work):
    """``xdot`` of ``D qdd + C qd + G + b(qd) = u + f_ext`` (joint-space ``f_ext``).

    ``work`` is a (3, 3) workspace array.
    """
    q = x[:3]
    qd = x[3:]
    mass_matrix(p, q, D)
    inv3(D, Dinv)
    coriolis_matrix(p, q, qd, dD, C)
    g0 = 0.0
    # rhs = u + f_ext - C qd - G - b(qd); use work rows as temporaries
    gravity(p, q, work[0])
    friction(p, qd, work[1])
    for i in range(3):
        acc = u[i] + f_ext[i] - work[0, i] - work[1, i]
        for j in range(3):
            acc -= C[i, j] * qd[j]
        work[2, i] = acc
    for i in range(3):
        g0 = 0.0
        for j in range(3):
            g0 += Dinv[i, j] * work[2, j]
        xdot[3 + i] = g0
        xdot[i] = qd[i]


@njit(cache=True)
def torque_limits(p, qd, lo, hi):
    """Motor torque-speed envelope (Paper B eqs. 39-40) into ``lo``, ``hi`` [N m]."""
    for i in range(3):
        us = p[26 + i]
        slope = us / p[29 + i]
        hi[i] = us - slope * qd[i]
        lo[i] = -us - slope * qd[i]


@njit(cache=True)
def inverse_kinematics(p, x, y, phi, elbow_up, q):
    """Closed-form IK into ``q``; returns False when the pose is unreachable.

    Wrist point ``(x, y) - l3 (cos phi, sin phi)``, two-link IK for the first
    two joints, ``q3 = phi - q1 - q2``.  ``elbow_up`` picks the solution whose
    elbow is higher, ties broken towards ``q2 < 0`` (up) / ``q2 > 0`` (down);
    ``q1`` is wrapped to ``(-pi, pi]``.
    """
    l1 = p[0]
    l2 = p[1]
    l3 = p[2]
    wx = x - p[XB] - l3 * math.cos(phi)
    wy = y - p[YB] - l3 * math.sin(phi)
    r2 = wx * wx + wy * wy
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    tol = 1e-12
    if c2 > 1.0 + tol or c2 < -1.0 - tol:
        return False
    c2 = min(1.0, max(-1.0, c2))
    best_y = 0.0
    best_s = 0.0
    best_q1 = 0.0
    best_q2 = 0.0
    for k in range(2):
        sign = 1.0 if k == 0 else -1.0
        q2 = sign * math.acos(c2)
        q1 = math.atan2(wy, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        ey = p[YB] + l1 * math.sin(q1)
        if k == 0:
            take = True
        elif elbow_up:
            take = ey > best_y or (ey == best_y and -sign > best_s)
        else:
            take = ey < best_y or (ey == best_y and -sign < best_s)
        if take:
            best_y = ey
            best_s = -sign
            best_q1 = q1
            best_q2 = q2
    q1 = math.atan2(math.sin(best_q1), math.cos(best_q1))
    q[0] = q1
    q[1] = best_q2
    q[2] = phi - q1 - best_q2
    return True


# ------------------------------------------------------------------
# The arm as a plant of the compiled engine (standard signatures, see
# cooplift.protocols.KERNEL_SIGNATURES): params = (p_dynamics, p_kinematics,
# saturation flag), state = (D, Dinv, C, dD, work) of :func:`workspace`.
@njit(cache=True, inline="always")
def plant_derivative(t, x, u, d, xdot, p, p_kin, saturate, D, Dinv, C, dD, work):
    """``xdot`` of the arm under applied torques ``u`` and joint torques ``d``."""
    forward_dynamics(p, x, u, d, xdot, D, Dinv, C, dD, work)


@njit(cache=True, inline="always")
def plant_actuate(x, u_cmd, u_app, lo, hi, p, p_kin, saturate, D, Dinv, C, dD, work):
    """Clip ``u_cmd`` to the torque-speed envelope at the joint rates (if saturating)."""
    if saturate != 0.0:
        torque_limits(p, x[3:], lo, hi)
        for j in range(3):
            u_app[j] = min(max(u_cmd[j], lo[j]), hi[j])
    else:
        for j in range(3):
            lo[j] = -math.inf
            hi[j] = math.inf
            u_app[j] = u_cmd[j]


@njit(cache=True, inline="always")
def plant_task(x, y, p, p_kin, saturate, D, Dinv, C, dD, work):
    """End-effector position ``(x, y)`` with the kinematic parameters."""
    out = work[0]
    forward_kinematics(p_kin, x[:3], out)
    y[0] = out[0]
    y[1] = out[1]


def workspace() -> dict[str, np.ndarray]:
    """Fresh workspace arrays for the kernels above."""
    return {
        "D": np.zeros((3, 3)),
        "Dinv": np.zeros((3, 3)),
        "C": np.zeros((3, 3)),
        "dD": np.zeros((3, 3, 3)),
        "work": np.zeros((3, 3)),
    }


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
