"""Compiled kernels of the cable team (:mod:`cooplift.plants.cable_team`).

The dynamics in the mode the state's flags hold (cable geometry, the forces without
the tensions, the taut tensions, the accelerations), the event functions, the
projection onto the taut constraints and the RK4 step that uses them (:func:`rk4_step`).
:class:`~cooplift.plants.cable_team.CableTeam` calls them for every step and every event,
so the formulas exist once.
``@njit(cache=True)``, no LAPACK (a small Cholesky solve).

Parameter record (``*params``, in this order; ``n`` vehicles)::

    m (n), I (n, 3), gamma (n, 4, 4), jr (n), kfa (n, 3), kft (n, 3), mL, point,
    JL (3), kftL (3), r (n, 3), L (n), elastic (n), kel (n), cel (n), grav, rest,
    alpha, beta, hi (4 n)

``point`` is 1.0 for a point-mass payload, ``rest`` the payload's resting height
(NaN: no ground), ``elastic`` 1.0 for an elastic cable.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift import _kernelcache
from cooplift._linalg import cholesky_inplace
from cooplift.plants._quad_kernels import rotation

BODY = 13


# ------------------------------------------------------------------ workspace
#: Names of the work records (:func:`new_records`, :func:`carve`), the plant's kernel state.
WORK_RECORDS = (
    "w33", "wn3", "wn", "w3", "w4", "wnn", "wK", "wX", "wx", "wg", "wW", "iwork", "wrate",
)  # fmt: skip


@njit(cache=True)
def new_records(n, N):
    """New work records of ``n`` cables and ``N`` states (:data:`WORK_RECORDS`, in order;
    :func:`carve` views them)."""
    return (
        np.zeros((2, 3, 3)),
        np.zeros((6, n, 3)),
        np.zeros((9, n)),
        np.zeros((7, 3)),
        np.zeros(4),
        np.zeros((2, n, n)),
        np.zeros((4, N)),
        np.zeros((4, N)),
        np.zeros((3, N)),
        np.zeros((3, n + 1)),
        np.zeros((4, 3)),
        np.zeros(n, dtype=np.int64),
        np.zeros(2 * N + 4 * n + 4),
    )


@njit(cache=True)
def carve(w33, wn3, wn, w3, w4, wnn, wK, wX, wx, wg, wW, iwork, wrate):
    """The work arrays of the kernels as views of the work records (:func:`new_records`;
    the plant keeps them as its kernel state): carved once per :func:`advance` call and
    reused by every stage, projection and event check, so no step allocates::

        R, a, nv, b, phi, dphi, c, dist,   (geometry)
        Fq, dwq, FL, tauL, Rk, Uw,         (forces without the tensions)
        idx, A, Lc, rhs, y, z, lam,        (taut tensions)
        aq, aL, dwL, fl, th, ph, K,        (accelerations, projection, RK4 stages (4, N))
        X, xn, xt, xc, gn, gt, g0, W, we,  (the step: stage states, trials, events, winds)
        wrate                              (the rate at a step's end, :func:`_rate_cached`)
    """
    n = iwork.shape[0]
    N = wK.shape[1]
    if (
        wn3.shape[1] != n
        or wnn.shape[1] != n
        or wg.shape[1] != n + 1
        or wx.shape[1] != N
        or wrate.shape[0] != 2 * N + 4 * n + 4
    ):
        raise ValueError("cable kernels: the work records do not match the plant")
    return (
        w33[0], wn3[0], wn3[1], wn3[2], wn[0], wn[1], wn[2], wn[3],
        wn3[3], wn3[4], w3[0], w3[1], w33[1], w4,
        iwork, wnn[0], wnn[1], wn[4], wn[5], wn[6], wn[7],
        wn3[5], w3[2], w3[3], w3[4], w3[5], wn[8], wK,
        wX, wx[0], wx[1], wx[2], wg[0], wg[1], wg[2], wW, w3[6],
        wrate,
    )  # fmt: skip


@njit(cache=True)
def new_work(n, N):
    """A :func:`carve` of new work records (the kernels called one at a time)."""
    (w33, wn3, wn, w3, w4, wnn, wK, wX, wx, wg, wW, iwork, wrate) = new_records(n, N)
    return carve(w33, wn3, wn, w3, w4, wnn, wK, wX, wx, wg, wW, iwork, wrate)


# ------------------------------------------------------------------ dynamics
@njit(cache=True, inline="always")
def spd_solve_into(A, rhs, k, Lc, y, z):
    """``z[:k] = A[:k, :k]^-1 rhs[:k]`` for a small symmetric positive definite ``A``
    (the Cholesky factor of :func:`cooplift._linalg.cholesky_inplace` in ``Lc``, ``y``
    scratch; NaN if ``A`` is not positive definite)."""
    for i in range(k):
        for j in range(k):
            Lc[i, j] = A[i, j]
    if not cholesky_inplace(Lc, k):
        for i in range(k):
            z[i] = np.nan
        return
    for i in range(k):
        s = rhs[i]
        for p in range(i):
            s -= Lc[i, p] * y[p]
        y[i] = s / Lc[i, i]
    for i in range(k - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, k):
            s -= Lc[p, i] * z[p]
        z[i] = s / Lc[i, i]


@njit(cache=True)
def spd_solve(A, b):
    """``A^-1 b`` for a small symmetric positive definite ``A`` (:func:`spd_solve_into`)."""
    k = b.shape[0]
    z = np.empty(k)
    spd_solve_into(A, b, k, np.empty((k, k)), np.empty(k), z)
    return z


@njit(cache=True, inline="always")
def geometry_into(x, r, L, R, a, nv, b, phi, dphi, c, dist):
    """Payload rotation ``R``, attachment points ``a`` (n, 3), cable directions ``nv``
    (unit, attachment to vehicle), Jacobian rotation columns ``b = r x R^T nv``, ``phi``,
    ``dphi`` and the velocity-product term ``c`` of ``d^2 phi / dt^2``, into the arrays."""
    n = L.shape[0]
    o = BODY * n
    rotation(x[o + 6 : o + 10], R)
    wl0, wl1, wl2 = x[o + 10], x[o + 11], x[o + 12]
    for i in range(n):  # scalars, not small arrays: no allocation per cable
        r0, r1, r2 = r[i, 0], r[i, 1], r[i, 2]
        wr0 = wl1 * r2 - wl2 * r1
        wr1 = wl2 * r0 - wl0 * r2
        wr2 = wl0 * r1 - wl1 * r0
        wwr0 = wl1 * wr2 - wl2 * wr1
        wwr1 = wl2 * wr0 - wl0 * wr2
        wwr2 = wl0 * wr1 - wl1 * wr0
        a0 = x[o] + R[0, 0] * r0 + R[0, 1] * r1 + R[0, 2] * r2
        a1 = x[o + 1] + R[1, 0] * r0 + R[1, 1] * r1 + R[1, 2] * r2
        a2 = x[o + 2] + R[2, 0] * r0 + R[2, 1] * r1 + R[2, 2] * r2
        a[i, 0], a[i, 1], a[i, 2] = a0, a1, a2
        s = BODY * i
        d0, d1, d2 = x[s] - a0, x[s + 1] - a1, x[s + 2] - a2
        dd0 = x[s + 3] - x[o + 3] - (R[0, 0] * wr0 + R[0, 1] * wr1 + R[0, 2] * wr2)
        dd1 = x[s + 4] - x[o + 4] - (R[1, 0] * wr0 + R[1, 1] * wr1 + R[1, 2] * wr2)
        dd2 = x[s + 5] - x[o + 5] - (R[2, 0] * wr0 + R[2, 1] * wr1 + R[2, 2] * wr2)
        ww0 = R[0, 0] * wwr0 + R[0, 1] * wwr1 + R[0, 2] * wwr2
        ww1 = R[1, 0] * wwr0 + R[1, 1] * wwr1 + R[1, 2] * wwr2
        ww2 = R[2, 0] * wwr0 + R[2, 1] * wwr1 + R[2, 2] * wwr2
        dl = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        dist[i] = dl
        n0, n1, n2 = d0 / dl, d1 / dl, d2 / dl
        nv[i, 0], nv[i, 1], nv[i, 2] = n0, n1, n2
        # R^T n
        rn0 = R[0, 0] * n0 + R[1, 0] * n1 + R[2, 0] * n2
        rn1 = R[0, 1] * n0 + R[1, 1] * n1 + R[2, 1] * n2
        rn2 = R[0, 2] * n0 + R[1, 2] * n1 + R[2, 2] * n2
        b[i, 0] = r1 * rn2 - r2 * rn1
        b[i, 1] = r2 * rn0 - r0 * rn2
        b[i, 2] = r0 * rn1 - r1 * rn0
        phi[i] = dl - L[i]
        dp = n0 * dd0 + n1 * dd1 + n2 * dd2
        dphi[i] = dp
        c[i] = ((dd0 * dd0 + dd1 * dd1 + dd2 * dd2) - dp * dp) / dl - (
            n0 * ww0 + n1 * ww1 + n2 * ww2
        )


@njit(cache=True)
def geometry(x, r, L):
    """:func:`geometry_into` into new arrays: ``R, a, nv, b, phi, dphi, c, dist``."""
    n = L.shape[0]
    R = np.empty((3, 3))
    a = np.empty((n, 3))
    nv = np.empty((n, 3))
    b = np.empty((n, 3))
    phi = np.empty(n)
    dphi = np.empty(n)
    c = np.empty(n)
    dist = np.empty(n)
    geometry_into(x, r, L, R, a, nv, b, phi, dphi, c, dist)
    return R, a, nv, b, phi, dphi, c, dist


@njit(cache=True, inline="always")
def free_forces_into(
    x, u, wind, nv, b, phi, dphi,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, elastic, kel, cel, grav,
    Fq, dwq, FL, tauL, Rk, U,
):  # fmt: skip
    """Forces without the constraint tensions, into the arrays: on the vehicles ``Fq``
    (n, 3), their angular accelerations ``dwq`` (n, 3), the payload force ``FL`` and body
    torque ``tauL`` (with ``-w x J w`` and the elastic cables flagged taut: the
    spring-damper ``k phi + c dphi``, which the located events keep >= 0 while taut);
    ``Rk`` (3, 3) (its third column: a vehicle's thrust axis) and ``U`` (4,) are scratch."""
    n = m.shape[0]
    o = BODY * n
    for k in range(n):
        s = BODY * k
        # the thrust axis R e3 alone (the third column of :func:`rotation`, its bits)
        qn = math.sqrt(
            x[s + 6] * x[s + 6] + x[s + 7] * x[s + 7] + x[s + 8] * x[s + 8] + x[s + 9] * x[s + 9]
        )
        qw, qx, qy, qz = x[s + 6] / qn, x[s + 7] / qn, x[s + 8] / qn, x[s + 9] / qn
        Rk[0, 2] = 2 * (qx * qz + qw * qy)
        Rk[1, 2] = 2 * (qy * qz - qw * qx)
        Rk[2, 2] = 1 - 2 * (qx * qx + qy * qy)
        for i in range(4):
            v = 0.0
            for j in range(4):
                v += gamma[k, i, j] * u[4 * k + j] * u[4 * k + j]
            U[i] = v
        obar = u[4 * k] - u[4 * k + 1] + u[4 * k + 2] - u[4 * k + 3]
        w0, w1, w2 = x[s + 10], x[s + 11], x[s + 12]
        t0 = U[1] + jr[k] * obar * w1 - kfa[k, 0] * w0 * abs(w0)
        t1 = U[2] - jr[k] * obar * w0 - kfa[k, 1] * w1 * abs(w1)
        t2 = U[3] - kfa[k, 2] * w2 * abs(w2)
        i0, i1, i2 = I[k, 0] * w0, I[k, 1] * w1, I[k, 2] * w2
        dwq[k, 0] = (t0 - (w1 * i2 - w2 * i1)) / I[k, 0]
        dwq[k, 1] = (t1 - (w2 * i0 - w0 * i2)) / I[k, 1]
        dwq[k, 2] = (t2 - (w0 * i1 - w1 * i0)) / I[k, 2]
        for j in range(3):
            Fq[k, j] = U[0] * Rk[j, 2] + kft[k, j] * (wind[j] - x[s + 3 + j])
        Fq[k, 2] -= m[k] * grav
    for j in range(3):
        FL[j] = kftL[j] * (wind[j] - x[o + 3 + j])
        tauL[j] = 0.0
    FL[2] -= mL * grav
    if point < 0.5:
        w0, w1, w2 = x[o + 10], x[o + 11], x[o + 12]
        i0, i1, i2 = JL[0] * w0, JL[1] * w1, JL[2] * w2
        tauL[0] = -(w1 * i2 - w2 * i1)
        tauL[1] = -(w2 * i0 - w0 * i2)
        tauL[2] = -(w0 * i1 - w1 * i0)
    for i in range(n):
        if elastic[i] > 0.5 and x[o + BODY + i] > 0.5:  # an elastic cable flagged taut
            ten = max(0.0, kel[i] * phi[i] + cel[i] * dphi[i])
            for j in range(3):
                Fq[i, j] -= ten * nv[i, j]
                FL[j] += ten * nv[i, j]
                if point < 0.5:
                    tauL[j] += ten * b[i, j]


@njit(cache=True)
def free_forces(
    x, u, wind, nv, b, phi, dphi,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, elastic, kel, cel, grav,
):  # fmt: skip
    """:func:`free_forces_into` into new arrays: ``Fq, dwq, FL, tauL``."""
    n = m.shape[0]
    Fq = np.empty((n, 3))
    dwq = np.empty((n, 3))
    FL = np.empty(3)
    tauL = np.empty(3)
    free_forces_into(
        x, u, wind, nv, b, phi, dphi,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, elastic, kel, cel, grav,
        Fq, dwq, FL, tauL, np.empty((3, 3)), np.empty(4),
    )  # fmt: skip
    return Fq, dwq, FL, tauL


@njit(cache=True, inline="always")
def mode_matrix_into(idx, k, rest, nv, b, m, mL, point, JL, A):
    """``A[:k, :k] = J_S M^-1 J_S^T`` of the cables ``idx[:k]`` (payload fixed if
    ``rest``)."""
    for p in range(k):  # the upper triangle, mirrored (the products commute: same bits)
        i = idx[p]
        for q in range(p, k):
            j = idx[q]
            v = 1.0 / m[i] if q == p else 0.0
            if not rest:
                v += (nv[i, 0] * nv[j, 0] + nv[i, 1] * nv[j, 1] + nv[i, 2] * nv[j, 2]) / mL
                if point < 0.5:
                    v += (
                        b[i, 0] * b[j, 0] / JL[0]
                        + b[i, 1] * b[j, 1] / JL[1]
                        + b[i, 2] * b[j, 2] / JL[2]
                    )
            A[p, q] = v
            A[q, p] = v


@njit(cache=True)
def mode_matrix(S, rest, nv, b, m, mL, point, JL):
    """``J_S M^-1 J_S^T`` of the cables in mask ``S`` (payload fixed if ``rest``)."""
    idx = np.flatnonzero(S)
    k = idx.shape[0]
    A = np.empty((k, k))
    mode_matrix_into(idx, k, rest, nv, b, m, mL, point, JL, A)
    return A


@njit(cache=True, inline="always")
def solve_tensions_into(
    idx, k, rest, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta,
    stabilise, lam, A, Lc, rhs, y, z,
):  # fmt: skip
    """Tensions ``lam`` (n,) of the cables ``idx[:k]`` holding their constraints
    (``J M^-1 J^T lambda = J M^-1 F + c [+ 2 alpha dphi + beta^2 phi]``); ``A, Lc``
    (n, n) and ``rhs, y, z`` (n,) are scratch."""
    n = m.shape[0]
    for i in range(n):
        lam[i] = 0.0
    if k == 0:
        return
    mode_matrix_into(idx, k, rest, nv, b, m, mL, point, JL, A)
    for p in range(k):
        i = idx[p]
        v = (nv[i, 0] * Fq[i, 0] + nv[i, 1] * Fq[i, 1] + nv[i, 2] * Fq[i, 2]) / m[i] + c[i]
        if not rest:
            v -= (nv[i, 0] * FL[0] + nv[i, 1] * FL[1] + nv[i, 2] * FL[2]) / mL
            if point < 0.5:
                v -= (
                    b[i, 0] * tauL[0] / JL[0]
                    + b[i, 1] * tauL[1] / JL[1]
                    + b[i, 2] * tauL[2] / JL[2]
                )
        if stabilise:
            v += 2.0 * alpha * dphi[i] + beta * beta * phi[i]
        rhs[p] = v
    spd_solve_into(A, rhs, k, Lc, y, z)
    for p in range(k):
        lam[idx[p]] = z[p]


@njit(cache=True)
def solve_tensions(
    S, rest, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta, stabilise
):
    """Tensions (n,) of the cables in ``S`` holding their constraints
    (:func:`solve_tensions_into`)."""
    n = m.shape[0]
    idx = np.flatnonzero(S)
    lam = np.empty(n)
    solve_tensions_into(
        idx, idx.shape[0], rest, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL,
        alpha, beta, stabilise, lam, np.empty((n, n)), np.empty((n, n)), np.empty(n),
        np.empty(n), np.empty(n),
    )  # fmt: skip
    return lam


@njit(cache=True, inline="always")
def accelerations_into(lam, rest, nv, b, Fq, FL, tauL, m, mL, point, JL, aq, aL, dwL):
    """Vehicle accelerations ``aq`` (n, 3), payload acceleration ``aL`` and angular
    acceleration ``dwL``, into the arrays."""
    n = m.shape[0]
    for j in range(3):
        aL[j] = 0.0
        dwL[j] = 0.0
    for i in range(n):
        for j in range(3):
            aq[i, j] = (Fq[i, j] - lam[i] * nv[i, j]) / m[i]
    if not rest:
        for j in range(3):
            s = FL[j]
            t = tauL[j]
            for i in range(n):
                s += lam[i] * nv[i, j]
                t += lam[i] * b[i, j]
            aL[j] = s / mL
            if point < 0.5:
                dwL[j] = t / JL[j]


@njit(cache=True)
def accelerations(lam, rest, nv, b, Fq, FL, tauL, m, mL, point, JL):
    """Vehicle accelerations (n, 3), payload acceleration and angular acceleration
    (:func:`accelerations_into`)."""
    n = m.shape[0]
    aq = np.empty((n, 3))
    aL = np.empty(3)
    dwL = np.empty(3)
    accelerations_into(lam, rest, nv, b, Fq, FL, tauL, m, mL, point, JL, aq, aL, dwL)
    return aq, aL, dwL


@njit(cache=True)
def elastic_switch(phi, dphi, k, c):
    """``min(k phi, k phi + c dphi)`` [N]: positive exactly where an elastic cable pulls
    (stretched, and its spring-damper force positive), so its sign change is the
    slack/taut event of the cable."""
    return min(k * phi, k * phi + c * dphi)


@njit(cache=True, inline="always")
def _quat_rate(x, s, xd):
    qw, qx, qy, qz = x[s + 6], x[s + 7], x[s + 8], x[s + 9]
    w0, w1, w2 = x[s + 10], x[s + 11], x[s + 12]
    xd[s + 6] = 0.5 * (-qx * w0 - qy * w1 - qz * w2)
    xd[s + 7] = 0.5 * (qw * w0 + qy * w2 - qz * w1)
    xd[s + 8] = 0.5 * (qw * w1 + qz * w0 - qx * w2)
    xd[s + 9] = 0.5 * (qw * w2 + qx * w1 - qy * w0)


@njit(cache=True)
def taut_mask(x, elastic):
    n = elastic.shape[0]
    S = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        S[i] = x[BODY * (n + 1) + i] > 0.5 and elastic[i] < 0.5
    return S


@njit(cache=True, inline="always")
def taut_index(x, elastic, idx):
    """The inextensible cables flagged taut into ``idx`` (increasing); returns their count."""
    n = elastic.shape[0]
    k = 0
    for i in range(n):
        if x[BODY * (n + 1) + i] > 0.5 and elastic[i] < 0.5:
            idx[k] = i
            k += 1
    return k


@njit(cache=True)
def derivative_ws(
    t, x, u, wind, xd,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi, ws,
):  # fmt: skip
    """:func:`derivative` on the work arrays ``ws`` (:func:`carve`)."""
    (
        R, a, nv, b, phi, dphi, c, dist,
        Fq, dwq, FL, tauL, Rk, Uw,
        idx, A, Lc, rhs, y, z, lam,
        aq, aL, dwL, _fl, _th, _ph, _K,
        _X, _xn, _xt, _xc, _gn, _gt, _g0, _W, _we, _wrate,
    ) = ws  # fmt: skip
    geometry_into(x, r, L, R, a, nv, b, phi, dphi, c, dist)
    free_forces_into(
        x, u, wind, nv, b, phi, dphi,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, elastic, kel, cel, grav,
        Fq, dwq, FL, tauL, Rk, Uw,
    )  # fmt: skip
    resting = x[x.shape[0] - 1] > 0.5
    k = taut_index(x, elastic, idx)
    solve_tensions_into(
        idx, k, resting, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta,
        True, lam, A, Lc, rhs, y, z,
    )  # fmt: skip
    _rates(x, xd, resting, lam, nv, b, Fq, dwq, FL, tauL, m, mL, point, JL, aq, aL, dwL)


@njit(cache=True, inline="always")
def _rates(x, xd, resting, lam, nv, b, Fq, dwq, FL, tauL, m, mL, point, JL, aq, aL, dwL):
    """The state's rate ``xd`` from the tensions and the forces (:func:`accelerations_into`
    into ``aq, aL, dwL``)."""
    n = m.shape[0]
    o = BODY * n
    accelerations_into(lam, resting, nv, b, Fq, FL, tauL, m, mL, point, JL, aq, aL, dwL)
    for i in range(xd.shape[0]):
        xd[i] = 0.0
    for k in range(n):
        s = BODY * k
        for j in range(3):
            xd[s + j] = x[s + 3 + j]
            xd[s + 3 + j] = aq[k, j]
            xd[s + 10 + j] = dwq[k, j]
        _quat_rate(x, s, xd)
    if not resting:
        for j in range(3):
            xd[o + j] = x[o + 3 + j]
            xd[o + 3 + j] = aL[j]
            xd[o + 10 + j] = dwL[j]
        _quat_rate(x, o, xd)


@njit(cache=True)
def _rate_key(x, u, wind, wrate):
    """Whether ``wrate`` holds the rate at exactly ``(x, u, wind)`` (bit for bit)."""
    N = x.shape[0]
    if wrate[0] != 1.0:
        return False
    for i in range(N):
        if wrate[1 + i] != x[i]:
            return False
    o = 1 + N
    for i in range(u.shape[0]):
        if wrate[o + i] != u[i]:
            return False
    o += u.shape[0]
    for j in range(3):
        if wrate[o + j] != wind[j]:
            return False
    return True


@njit(cache=True)
def _rate_cached(x, u, wind, xd, wrate):
    """``xd`` from ``wrate`` if it holds the rate at exactly ``(x, u, wind)``: the rate
    :func:`_events_and_rate` left at the previous step's end, which is the next step's
    first RK4 stage when the input and the wind are the same (a pure function of its
    arguments, so the bits are those :func:`derivative_ws` would give)."""
    if not _rate_key(x, u, wind, wrate):
        return False
    o = 1 + x.shape[0] + u.shape[0] + 3
    for i in range(x.shape[0]):
        xd[i] = wrate[o + i]
    return True


@njit(cache=True)
def derivative(
    t, x, u, wind, xd,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi,
):  # fmt: skip
    """Time derivative in the mode of the flags of ``x`` (the standard plant slot;
    :func:`derivative_ws` on new work arrays)."""
    derivative_ws(
        t, x, u, wind, xd,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, new_work(m.shape[0], x.shape[0]),
    )  # fmt: skip


@njit(cache=True)
def event_values_ws(
    t, x, u, wind, out,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi, ws,
):  # fmt: skip
    """:func:`event_values` on the work arrays ``ws`` (:func:`carve`)."""
    (
        R, a, nv, b, phi, dphi, c, dist,
        Fq, dwq, FL, tauL, Rk, Uw,
        idx, A, Lc, rhs, y, z, lam,
        _aq, _aL, _dwL, _fl, _th, _ph, _K,
        _X, _xn, _xt, _xc, _gn, _gt, _g0, _W, _we, _wrate,
    ) = ws  # fmt: skip
    n = m.shape[0]
    o = BODY * n
    geometry_into(x, r, L, R, a, nv, b, phi, dphi, c, dist)
    free_forces_into(
        x, u, wind, nv, b, phi, dphi,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, elastic, kel, cel, grav,
        Fq, dwq, FL, tauL, Rk, Uw,
    )  # fmt: skip
    resting = x[x.shape[0] - 1] > 0.5
    k = taut_index(x, elastic, idx)
    solve_tensions_into(
        idx, k, resting, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta,
        True, lam, A, Lc, rhs, y, z,
    )  # fmt: skip
    for i in range(n):
        if elastic[i] > 0.5:
            sw = elastic_switch(phi[i], dphi[i], kel[i], cel[i])
            out[i] = sw if x[o + BODY + i] > 0.5 else -sw
        elif x[o + BODY + i] > 0.5:
            out[i] = lam[i]
        else:
            out[i] = -phi[i]
    if math.isnan(rest):
        out[n] = np.inf
    elif resting:
        s = FL[2]
        for i in range(n):
            s += lam[i] * nv[i, 2]
        out[n] = -s
    else:
        out[n] = x[o + 2] - rest


@njit(cache=True)
def event_values(
    t, x, u, wind, out,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi,
):  # fmt: skip
    """Event functions into ``out`` (n + 1): a taut cable's tension, minus a slack
    cable's stretch ``phi``, an elastic cable's :func:`elastic_switch` (taut) or minus it
    (slack), the resting payload's normal force or the airborne payload's height above
    its resting height; an event when one turns negative (``inf``: no ground).
    :func:`event_values_ws` on new work arrays."""
    event_values_ws(
        t, x, u, wind, out,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, new_work(m.shape[0], x.shape[0]),
    )  # fmt: skip


@njit(cache=True)
def project_ws(
    x,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi, ws,
):  # fmt: skip
    """:func:`project` on the work arrays ``ws`` (:func:`carve`)."""
    (
        R, a, nv, b, phi, dphi, c, dist,
        _Fq, _dwq, _FL, _tauL, _Rk, _Uw,
        idx, A, Lc, rhs, y, z, _lam,
        _aq, _aL, _dwL, fl, th, ph, _K,
        _X, _xn, _xt, _xc, _gn, _gt, _g0, _W, _we, _wrate,
    ) = ws  # fmt: skip
    n = m.shape[0]
    for k in range(n + 1):
        s = BODY * k
        nq = math.sqrt(x[s + 6] ** 2 + x[s + 7] ** 2 + x[s + 8] ** 2 + x[s + 9] ** 2)
        for j in range(4):
            x[s + 6 + j] /= nq
    k = taut_index(x, elastic, idx)
    if k == 0:
        return
    resting = x[x.shape[0] - 1] > 0.5
    fresh = False  # the geometry is that of the positions now
    for _ in range(8):
        geometry_into(x, r, L, R, a, nv, b, phi, dphi, c, dist)
        worst = 0.0
        for p in range(k):
            ph[p] = phi[idx[p]]
            worst = max(worst, abs(ph[p]))
        if worst < 1e-13:
            fresh = True
            break
        mode_matrix_into(idx, k, resting, nv, b, m, mL, point, JL, A)
        spd_solve_into(A, ph, k, Lc, y, z)
        _correct(x, idx, k, z, nv, b, m, mL, point, JL, resting, 0, fl, th)
    if not fresh:
        geometry_into(x, r, L, R, a, nv, b, phi, dphi, c, dist)
    mode_matrix_into(idx, k, resting, nv, b, m, mL, point, JL, A)
    for p in range(k):
        rhs[p] = dphi[idx[p]]
    spd_solve_into(A, rhs, k, Lc, y, z)
    _correct(x, idx, k, z, nv, b, m, mL, point, JL, resting, 3, fl, th)


@njit(cache=True)
def project(
    x,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi,
):  # fmt: skip
    """In place: unit quaternions; positions and velocities projected onto the taut
    constraints by the minimal ``M``-weighted corrections (Gauss-Newton, to 1e-13 m).
    :func:`project_ws` on new work arrays."""
    project_ws(
        x,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, new_work(m.shape[0], x.shape[0]),
    )  # fmt: skip


@njit(cache=True)
def _correct(x, idx, k, mu, nv, b, m, mL, point, JL, resting, off, fl, th):
    """``x -= M^-1 J^T mu`` of the cables ``idx[:k]`` on the positions (``off = 0``; the
    payload attitude by the exponential map) or the velocities (``off = 3``); ``fl, th``
    (3,) are scratch."""
    n = m.shape[0]
    o = BODY * n
    for j in range(3):
        fl[j] = 0.0
        th[j] = 0.0
    for p in range(k):
        i = idx[p]
        for j in range(3):
            x[BODY * i + off + j] -= mu[p] / m[i] * nv[i, j]
            fl[j] += mu[p] * nv[i, j]
            th[j] += mu[p] * b[i, j]
    if resting:
        return
    for j in range(3):
        x[o + off + j] += fl[j] / mL
    if point > 0.5:
        return
    for j in range(3):
        th[j] /= JL[j]
    if off == 3:
        for j in range(3):
            x[o + 10 + j] += th[j]
        return
    ang = math.sqrt(th[0] ** 2 + th[1] ** 2 + th[2] ** 2)
    if ang < 1e-300:
        return
    sa = math.sin(0.5 * ang) / ang
    e0, e1, e2, e3 = math.cos(0.5 * ang), sa * th[0], sa * th[1], sa * th[2]
    qw, qx, qy, qz = x[o + 6], x[o + 7], x[o + 8], x[o + 9]
    x[o + 6] = qw * e0 - qx * e1 - qy * e2 - qz * e3
    x[o + 7] = qw * e1 + qx * e0 + qy * e3 - qz * e2
    x[o + 8] = qw * e2 - qx * e3 + qy * e0 + qz * e1
    x[o + 9] = qw * e3 + qx * e2 - qy * e1 + qz * e0
    nq = math.sqrt(x[o + 6] ** 2 + x[o + 7] ** 2 + x[o + 8] ** 2 + x[o + 9] ** 2)
    for j in range(4):
        x[o + 6 + j] /= nq


@njit(cache=True)
def actuate(
    x, u_cmd, u_app, lo, hi_out,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi,
):  # fmt: skip
    """Clip each rotor speed to ``[0, omega_max]`` (the standard plant slot)."""
    for i in range(u_cmd.shape[0]):
        lo[i] = 0.0
        hi_out[i] = hi[i]
        u_app[i] = min(max(u_cmd[i], 0.0), hi[i])


@njit(cache=True)
def rk4_step(
    t, x, u, W, h, X, xn, gn,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi, ws,
):  # fmt: skip
    """One classical RK4 step of ``h`` in the mode of the flags of ``x``, projected
    (:func:`project`), and the event functions at its end (:func:`event_values`), on
    the work arrays ``ws`` (:func:`carve`; its stage derivatives ``K``).

    ``W`` (4, 3) holds the wind at the four stages (``t``, ``t + h/2`` twice,
    ``t + h``); the stage states are written to ``X`` (4, len(x)) (``X[0] = x``), the
    result to ``xn`` and the event values at ``(t + h, xn)`` with the wind ``W[3]`` to
    ``gn`` (n + 1).  The caller checks the winds against the stage states (a wind may
    depend on the state)."""
    K = ws[27]
    N = x.shape[0]
    hh = 0.5 * h
    for i in range(N):
        X[0, i] = x[i]
    if not _rate_cached(x, u, W[0], K[0], ws[37]):
        derivative_ws(
            t, x, u, W[0], K[0],
            m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav,
            rest, alpha, beta, hi, ws,
        )  # fmt: skip
    for i in range(N):
        X[1, i] = x[i] + hh * K[0, i]
    derivative_ws(
        t + hh, X[1], u, W[1], K[1],
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, ws,
    )  # fmt: skip
    for i in range(N):
        X[2, i] = x[i] + hh * K[1, i]
    derivative_ws(
        t + hh, X[2], u, W[2], K[2],
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, ws,
    )  # fmt: skip
    for i in range(N):
        X[3, i] = x[i] + h * K[2, i]
    derivative_ws(
        t + h, X[3], u, W[3], K[3],
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, ws,
    )  # fmt: skip
    h6 = h / 6.0
    for i in range(N):
        xn[i] = x[i] + h6 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])
    project_ws(
        xn,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, ws,
    )  # fmt: skip
    _events_and_rate(
        t + h, xn, u, W[3], gn,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, ws,
    )  # fmt: skip


@njit(cache=True)
def _events_and_rate(
    t, x, u, wind, out,
    m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
    alpha, beta, hi, ws,
):  # fmt: skip
    """:func:`event_values_ws` at a step's end, and from its tensions the rate there
    (:func:`derivative_ws`'s bits) into ``wrate`` with its arguments as the key, for the
    next step's first stage (:func:`_rate_cached`)."""
    (
        _R, _a, nv, b, _phi, _dphi, _c, _dist,
        Fq, dwq, FL, tauL, _Rk, _Uw,
        _idx, _A, _Lc, _rhs, _y, _z, lam,
        aq, aL, dwL, _fl, _th, _ph, _K,
        _X, _xn, _xt, _xc, _gn, _gt, _g0, _W, _we, wrate,
    ) = ws  # fmt: skip
    event_values_ws(
        t, x, u, wind, out,
        m, I, gamma, jr, kfa, kft, mL, point, JL, kftL, r, L, elastic, kel, cel, grav, rest,
        alpha, beta, hi, ws,
    )  # fmt: skip
    N = x.shape[0]
    wrate[0] = 0.0
    for i in range(N):
        wrate[1 + i] = x[i]
    o = 1 + N
    for i in range(u.shape[0]):
        wrate[o + i] = u[i]
    o += u.shape[0]
    for j in range(3):
        wrate[o + j] = wind[j]
    o += 3
    resting = x[N - 1] > 0.5
    _rates(
        x, wrate[o : o + N], resting, lam, nv, b, Fq, dwq, FL, tauL, m, mL, point, JL, aq, aL, dwL
    )
    wrate[0] = 1.0


# ------------------------------------------------------------------ events (advance)
#: Kinds of a logged event (column 1 of the ``events`` record).
K_TAUT, K_SLACK, K_LIFTOFF, K_TOUCHDOWN = 0, 1, 2, 3
#: Failure codes :func:`advance` returns (0: the step is done); the failure time is in
#: ``info[0]`` (:meth:`cooplift.plants.cable_team.CableTeam.failure` names them).
F_ZENO, F_TIPPED, F_NO_MODE, F_IMPULSE, F_LOG_FULL = 1, 2, 3, 4, 5
#: Trial step [s] that tells an elastic cable's event function growing from zero
#: (just switched) from one falling through it.
ELASTIC_PROBE = 1e-7
#: Mode switches one step may take before it is a Zeno sequence.
MAX_SWITCHES = 64


@njit(cache=True)
def step_wind(d0, d1, d2, tau, out):
    """The wind at the fraction ``tau`` of the physics step: the quadratic through the
    winds ``d0, d1, d2`` at its start, middle and end (their bits at those three points;
    between them the Newton form, exact for a constant wind)."""
    if tau == 0.0 or tau == 0.5 or tau == 1.0:
        src = d0 if tau == 0.0 else (d1 if tau == 0.5 else d2)
        for j in range(out.shape[0]):
            out[j] = src[j]
        return
    for j in range(out.shape[0]):
        a = 2.0 * (d1[j] - d0[j])
        c = 2.0 * (d2[j] - 2.0 * d1[j] + d0[j])
        out[j] = d0[j] + tau * (a + (tau - 0.5) * c)


@njit(cache=True)
def _stage_winds(d0, d1, d2, tau0, frac, W):
    """The four RK4 stage winds of a step from the fraction ``tau0`` over ``frac`` of
    the physics step (:func:`step_wind`)."""
    step_wind(d0, d1, d2, tau0, W[0])
    step_wind(d0, d1, d2, tau0 + 0.5 * frac, W[1])
    for j in range(W.shape[1]):
        W[2, j] = W[1, j]
    step_wind(d0, d1, d2, tau0 + frac, W[3])


@njit(cache=True)
def _trial(
    t,
    off,
    s,
    h,
    xc,
    u,
    d0,
    d1,
    d2,
    W,
    X,
    xt,
    gt,
    m,
    I,
    gamma,
    jr,
    kfa,
    kft,
    mL,
    point,
    JL,
    kftL,
    r,
    L,
    elastic,
    kel,
    cel,
    grav,
    rest,
    alpha,
    beta,
    hi,
    ws,
):
    """RK4 from ``(t + off, xc)`` over ``s`` with the step's winds: ``xt`` and its event
    values ``gt``."""
    _stage_winds(d0, d1, d2, off / h, s / h, W)
    rk4_step(
        t + off,
        xc,
        u,
        W,
        s,
        X,
        xt,
        gt,
        m,
        I,
        gamma,
        jr,
        kfa,
        kft,
        mL,
        point,
        JL,
        kftL,
        r,
        L,
        elastic,
        kel,
        cel,
        grav,
        rest,
        alpha,
        beta,
        hi,
        ws,
    )


@njit(cache=True)
def _brent(
    j,
    fa,
    fb,
    b,
    xtol,
    t,
    off,
    h,
    xc,
    u,
    d0,
    d1,
    d2,
    W,
    X,
    xt,
    gt,
    m,
    I,
    gamma,
    jr,
    kfa,
    kft,
    mL,
    point,
    JL,
    kftL,
    r,
    L,
    elastic,
    kel,
    cel,
    grav,
    rest,
    alpha,
    beta,
    hi,
    ws,
):
    """The root in ``[0, b]`` of event function ``j`` along the trial steps (``fa > 0``
    at 0, ``fb < 0`` at ``b``): Brent's method (inverse quadratic interpolation,
    secant and bisection), to ``xtol`` plus 4 eps relative."""
    rtol = 4.0 * 2.220446049250313e-16
    xpre, xcur = 0.0, b
    fpre, fcur = fa, fb
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    for _ in range(200):
        if fpre != 0.0 and fcur != 0.0 and (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = 0.5 * (xtol + rtol * abs(xcur))
        sbis = 0.5 * (xblk - xcur)
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:
                spre, scur = sbis, sbis
        else:
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0.0 else -delta
        _trial(
            t,
            off,
            xcur,
            h,
            xc,
            u,
            d0,
            d1,
            d2,
            W,
            X,
            xt,
            gt,
            m,
            I,
            gamma,
            jr,
            kfa,
            kft,
            mL,
            point,
            JL,
            kftL,
            r,
            L,
            elastic,
            kel,
            cel,
            grav,
            rest,
            alpha,
            beta,
            hi,
            ws,
        )
        fcur = gt[j]
    return xcur


@njit(cache=True)
def _next_combination(c, size, k):
    """The next ``size``-subset of ``range(k)`` in lexicographic order, in place in
    ``c`` (the order of :func:`itertools.combinations`); False after the last."""
    i = size - 1
    while i >= 0 and c[i] == k - size + i:
        i -= 1
    if i < 0:
        return False
    c[i] += 1
    for p in range(i + 1, size):
        c[p] = c[p - 1] + 1
    return True


@njit(cache=True)
def impulse(x, cand, resting, nv, b, dphi, m, mL, point, JL, out):
    """Tension impulses (n,) [N s] into ``out`` of the inelastic impact of the cables in
    ``cand``: the LCP ``P >= 0``, ``w = A P - J v- >= 0``, ``P . w = 0``
    (``A = J M^-1 J^T``, every cable's stretching rate after the impact ``-w <= 0``), by
    enumeration of the active sets, largest first (the payload fixed if ``resting``).
    False if no active set solves it (degenerate cables)."""
    n = m.shape[0]
    for i in range(n):
        out[i] = 0.0
    idx = np.flatnonzero(cand)
    k = idx.shape[0]
    if k == 0:
        return True
    A = mode_matrix(cand, resting, nv, b, m, mL, point, JL)
    q = np.empty(k)
    scale = 1e-12
    for p in range(k):
        q[p] = dphi[idx[p]]
        scale = max(scale, abs(q[p]))
    c = np.empty(k, dtype=np.int64)
    P = np.empty(k)
    for size in range(k, -1, -1):
        for p in range(size):
            c[p] = p
        while True:
            for p in range(k):
                P[p] = 0.0
            ok = True
            if size > 0:
                As = np.empty((size, size))
                qs = np.empty(size)
                for p in range(size):
                    qs[p] = q[c[p]]
                    for s in range(size):
                        As[p, s] = A[c[p], c[s]]
                sol = spd_solve(As, qs)
                for p in range(size):
                    if not sol[p] == sol[p]:
                        ok = False
                    P[c[p]] = sol[p]
            for p in range(k):
                if P[p] < -1e-12 * scale:
                    ok = False
            if ok:
                for p in range(k):
                    w = -q[p]
                    for s in range(k):
                        w += A[p, s] * P[s]
                    if w < -1e-10 * scale:
                        ok = False
            if ok:
                for p in range(k):
                    out[idx[p]] = max(P[p], 0.0)
                return True
            if size == 0 or not _next_combination(c, size, k):
                break
    return False


@njit(cache=True)
def apply_impulse(x, P, resting, nv, b, m, mL, point, JL):
    """In place: the velocities after tension impulses ``P`` (n,) [N s],
    ``v+ = v- - M^-1 J^T P`` (a resting payload does not move)."""
    n = m.shape[0]
    o = BODY * n
    for i in range(n):
        for j in range(3):
            x[BODY * i + 3 + j] -= (P[i] / m[i]) * nv[i, j]
    if resting:
        return
    for j in range(3):
        s = 0.0
        t = 0.0
        for i in range(n):
            s += P[i] * nv[i, j]
            t += P[i] * b[i, j]
        x[o + 3 + j] += s / mL
        if point < 0.5:
            x[o + 10 + j] += t / JL[j]


@njit(cache=True)
def settle(
    x,
    u,
    wind,
    cand,
    resting,
    forced_slack,
    no_rest,
    ltol,
    S_out,
    m,
    I,
    gamma,
    jr,
    kfa,
    kft,
    mL,
    point,
    JL,
    kftL,
    r,
    L,
    elastic,
    kel,
    cel,
    grav,
    rest,
    alpha,
    beta,
    hi,
):
    """The acceleration-level mode problem: which cables of ``cand`` are taut (tension
    >= 0, the others not stretching) and whether the payload rests (normal force >= 0,
    else it lifts), by enumeration, largest sets first; ``forced_slack`` cables are left
    out if a mode without them is consistent.  Writes ``S_out``; returns
    ``(code, rest)``: code 0, :data:`F_TIPPED` (no mode while at the ground: the cables
    would tip the resting payload) or :data:`F_NO_MODE`."""
    n = m.shape[0]
    o = BODY * n
    R, _a, nv, b, phi, dphi, c, _dist = geometry(x, r, L)
    Fq, _dwq, FL, tauL = free_forces(
        x,
        u,
        wind,
        nv,
        b,
        phi,
        dphi,
        m,
        I,
        gamma,
        jr,
        kfa,
        kft,
        mL,
        point,
        JL,
        kftL,
        elastic,
        kel,
        cel,
        grav,
    )
    at_ground = (not math.isnan(rest)) and (resting or abs(x[o + 2] - rest) < ltol)
    idx = np.flatnonzero(cand)
    k = idx.shape[0]
    big = 1.0
    for i in range(n):
        for j in range(3):
            big = max(big, abs(Fq[i, j]))
    big = max(big, abs(FL[2]))
    eps = 1e-9 * big
    n_opts = 2 if (at_ground and not no_rest) else 1
    S = np.zeros(n, dtype=np.bool_)
    fb_found = False
    fb_rest = False
    fb_S = np.zeros(n, dtype=np.bool_)
    cc = np.empty(max(k, 1), dtype=np.int64)
    for size in range(k, -1, -1):
        for p in range(size):
            cc[p] = p
        while True:
            for i in range(n):
                S[i] = False
            for p in range(size):
                S[idx[cc[p]]] = True
            for opt in range(n_opts):
                rst = opt == 0 and n_opts == 2
                lam = solve_tensions(
                    S,
                    rst,
                    nv,
                    b,
                    phi,
                    dphi,
                    c,
                    Fq,
                    FL,
                    tauL,
                    m,
                    mL,
                    point,
                    JL,
                    alpha,
                    beta,
                    False,
                )
                ok = True
                for i in range(n):
                    if S[i] and lam[i] < -eps:
                        ok = False
                if not ok:
                    continue
                aq, aL, dwL = accelerations(lam, rst, nv, b, Fq, FL, tauL, m, mL, point, JL)
                for i in range(n):
                    if not (cand[i] and not S[i]):
                        continue
                    cr0 = dwL[1] * r[i, 2] - dwL[2] * r[i, 1]
                    cr1 = dwL[2] * r[i, 0] - dwL[0] * r[i, 2]
                    cr2 = dwL[0] * r[i, 1] - dwL[1] * r[i, 0]
                    pdd = c[i]
                    for j in range(3):
                        dd = aq[i, j] - aL[j] - (R[j, 0] * cr0 + R[j, 1] * cr1 + R[j, 2] * cr2)
                        pdd += nv[i, j] * dd
                    if pdd > eps / m[i]:
                        ok = False
                if not ok:
                    continue
                if rst:
                    s = FL[2]
                    for i in range(n):
                        s += lam[i] * nv[i, 2]
                    if -s < -eps:
                        continue
                if (not rst) and at_ground and aL[2] < -eps / mL:
                    continue
                forced = False
                for i in range(n):
                    if S[i] and forced_slack[i]:
                        forced = True
                if forced:
                    if not fb_found:
                        fb_found, fb_rest = True, rst
                        for i in range(n):
                            fb_S[i] = S[i]
                    continue
                for i in range(n):
                    S_out[i] = S[i]
                return 0, rst
            if size == 0 or not _next_combination(cc, size, k):
                break
    if fb_found:
        for i in range(n):
            S_out[i] = fb_S[i]
        return 0, fb_rest
    if at_ground:
        return F_TIPPED, False
    return F_NO_MODE, False


@njit(cache=True)
def _log_event(events, counts, t, kind, cable, imp):
    """Append one event to the log; False if it is full."""
    e = counts[0]
    if e >= events.shape[0]:
        return False
    events[e, 0] = t
    events[e, 1] = kind
    events[e, 2] = cable
    events[e, 3] = imp
    counts[0] = e + 1
    return True


@njit(cache=True)
def handle(
    t,
    x,
    u,
    wind,
    which,
    ltol,
    events,
    counts,
    m,
    I,
    gamma,
    jr,
    kfa,
    kft,
    mL,
    point,
    JL,
    kftL,
    r,
    L,
    elastic,
    kel,
    cel,
    grav,
    rest,
    alpha,
    beta,
    hi,
    ws,
):
    """In place at an event of function ``which`` at ``t``: the impulses (a cable going
    taut, a touchdown: a plastic impact), the new modes (:func:`settle`), the projection
    and the logged events.  Returns 0 or a failure code."""
    n = m.shape[0]
    o = BODY * n
    fo = BODY * (n + 1)
    N = x.shape[0]
    flags = np.empty(n, dtype=np.bool_)
    old = np.empty(n, dtype=np.bool_)
    for i in range(n):
        flags[i] = x[fo + i] > 0.5
        old[i] = flags[i]
    resting = x[N - 1] > 0.5
    old_rest = resting
    elastic_event = which < n and elastic[which] > 0.5
    if elastic_event:  # the spring-damper starts or stops pulling
        flags[which] = not flags[which]
        x[fo + which] = 1.0 if flags[which] else 0.0
    _R, _a, nv, b, phi, dphi, _c, _dist = geometry(x, r, L)
    cand = np.empty(n, dtype=np.bool_)
    for i in range(n):
        cand[i] = elastic[i] < 0.5 and (flags[i] or phi[i] > -ltol)
    touchdown = which == n and not resting
    if touchdown:  # the payload stops: a plastic impact
        for j in range(3):
            x[o + 3 + j] = 0.0
            x[o + 10 + j] = 0.0
        resting = True
        x[N - 1] = 1.0
    imp = np.zeros(n)
    if touchdown or (which < n and not flags[which] and not elastic_event):
        _R, _a, nv, b, phi, dphi, _c, _dist = geometry(x, r, L)
        if not impulse(x, cand, resting, nv, b, dphi, m, mL, point, JL, imp):
            return F_IMPULSE
        apply_impulse(x, imp, resting, nv, b, m, mL, point, JL)
    _R, _a, nv, b, phi, dphi, _c, _dist = geometry(x, r, L)
    for i in range(n):
        cand[i] = cand[i] and not dphi[i] < -1e-9  # separating after the impulse
    forced = np.zeros(n, dtype=np.bool_)
    if which < n and flags[which] and not elastic_event:
        forced[which] = True
    no_rest = which == n and old_rest
    S = np.zeros(n, dtype=np.bool_)
    code, rst = settle(
        x,
        u,
        wind,
        cand,
        resting,
        forced,
        no_rest,
        ltol,
        S,
        m,
        I,
        gamma,
        jr,
        kfa,
        kft,
        mL,
        point,
        JL,
        kftL,
        r,
        L,
        elastic,
        kel,
        cel,
        grav,
        rest,
        alpha,
        beta,
        hi,
    )
    if code != 0:
        return code
    for i in range(n):
        S[i] = S[i] or (elastic[i] > 0.5 and flags[i])  # elastic cables keep their flags
        x[fo + i] = 1.0 if S[i] else 0.0
    x[N - 1] = 1.0 if rst else 0.0
    project_ws(
        x,
        m,
        I,
        gamma,
        jr,
        kfa,
        kft,
        mL,
        point,
        JL,
        kftL,
        r,
        L,
        elastic,
        kel,
        cel,
        grav,
        rest,
        alpha,
        beta,
        hi,
        ws,
    )
    for i in range(n):
        if S[i] and not old[i]:
            if not _log_event(events, counts, t, K_TAUT, i, imp[i]):
                return F_LOG_FULL
        elif old[i] and not S[i]:
            if not _log_event(events, counts, t, K_SLACK, i, 0.0):
                return F_LOG_FULL
    if old_rest and not rst:
        if not _log_event(events, counts, t, K_LIFTOFF, -1, 0.0):
            return F_LOG_FULL
    elif rst and not old_rest:
        if not _log_event(events, counts, t, K_TOUCHDOWN, -1, 0.0):
            return F_LOG_FULL
    return 0


@njit(cache=True)
def _grazing(
    j,
    t,
    off,
    h,
    rem,
    xc,
    u,
    d0,
    d1,
    d2,
    g0j,
    W,
    X,
    xt,
    gt,
    m,
    I,
    gamma,
    jr,
    kfa,
    kft,
    mL,
    point,
    JL,
    kftL,
    r,
    L,
    elastic,
    kel,
    cel,
    grav,
    rest,
    alpha,
    beta,
    hi,
    ws,
):
    """A slack cable at its length that shortens, an airborne payload at its resting
    height that rises, an elastic cable whose function grows from zero (it has just
    switched): no event (the function is zero, not crossing)."""
    n = m.shape[0]
    N = xc.shape[0]
    if j < n:
        if elastic[j] > 0.5:  # its sign at a short trial step: growing or not
            _trial(
                t,
                off,
                min(rem, ELASTIC_PROBE),
                h,
                xc,
                u,
                d0,
                d1,
                d2,
                W,
                X,
                xt,
                gt,
                m,
                I,
                gamma,
                jr,
                kfa,
                kft,
                mL,
                point,
                JL,
                kftL,
                r,
                L,
                elastic,
                kel,
                cel,
                grav,
                rest,
                alpha,
                beta,
                hi,
                ws,
            )
            return gt[j] > g0j
        R, a, nv, b, phi, dphi, c, dist = ws[:8]
        geometry_into(xc, r, L, R, a, nv, b, phi, dphi, c, dist)
        return (not xc[BODY * (n + 1) + j] > 0.5) and dphi[j] <= 0.0
    return (not xc[N - 1] > 0.5) and xc[BODY * n + 5] >= 0.0


@njit(cache=True)
def advance(
    t,
    x,
    u,
    d0,
    d1,
    d2,
    h,
    m,
    I,
    gamma,
    jr,
    kfa,
    kft,
    mL,
    point,
    JL,
    kftL,
    r,
    L,
    elastic,
    kel,
    cel,
    grav,
    rest,
    alpha,
    beta,
    hi,
    etol,
    ltol,
    events,
    counts,
    info,
    w33,
    wn3,
    wn,
    w3,
    w4,
    wnn,
    wK,
    wX,
    wx,
    wg,
    wW,
    iwork,
    wrate,
):
    """One physics step of ``h`` from ``(t, x)`` in place (the plant's ``advance`` slot):
    RK4 in the current mode, projected onto the taut constraints, every event inside the
    step located (:func:`_brent`, to ``etol``) and handled (:func:`handle`), the modes
    in the flags of ``x``, the events appended to ``events`` (``counts[0]`` of them).

    ``d0, d1, d2``: the wind at the step's start, middle and end, read at its start
    state (:func:`step_wind` between them).  Returns 0, or a failure code (``F_*``)
    with its time in ``info[0]`` (``x`` then left at the step's start)."""
    n = m.shape[0]
    N = x.shape[0]
    ws = carve(w33, wn3, wn, w3, w4, wnn, wK, wX, wx, wg, wW, iwork, wrate)
    X, xn, xt, xc, gn, gt, g0, W, we = ws[28:37]
    for i in range(N):
        xc[i] = x[i]
    off = 0.0
    rem = h
    for _ in range(MAX_SWITCHES):
        _trial(
            t,
            off,
            rem,
            h,
            xc,
            u,
            d0,
            d1,
            d2,
            W,
            X,
            xn,
            gn,
            m,
            I,
            gamma,
            jr,
            kfa,
            kft,
            mL,
            point,
            JL,
            kftL,
            r,
            L,
            elastic,
            kel,
            cel,
            grav,
            rest,
            alpha,
            beta,
            hi,
            ws,
        )
        hit = False
        for j in range(n + 1):
            if gn[j] < 0.0:
                hit = True
        if not hit:
            for i in range(N):
                x[i] = xn[i]
            return 0
        event_values_ws(
            t + off,
            xc,
            u,
            W[0],
            g0,
            m,
            I,
            gamma,
            jr,
            kfa,
            kft,
            mL,
            point,
            JL,
            kftL,
            r,
            L,
            elastic,
            kel,
            cel,
            grav,
            rest,
            alpha,
            beta,
            hi,
            ws,
        )
        best = rem
        which = -1
        for j in range(n + 1):
            if not gn[j] < 0.0:
                continue
            if g0[j] <= 0.0 and _grazing(
                j,
                t,
                off,
                h,
                rem,
                xc,
                u,
                d0,
                d1,
                d2,
                g0[j],
                W,
                X,
                xt,
                gt,
                m,
                I,
                gamma,
                jr,
                kfa,
                kft,
                mL,
                point,
                JL,
                kftL,
                r,
                L,
                elastic,
                kel,
                cel,
                grav,
                rest,
                alpha,
                beta,
                hi,
                ws,
            ):
                continue  # at a length or on the ground, moving away
            th = 0.0
            if g0[j] > 0.0:
                th = _brent(
                    j,
                    g0[j],
                    gn[j],
                    rem,
                    etol,
                    t,
                    off,
                    h,
                    xc,
                    u,
                    d0,
                    d1,
                    d2,
                    W,
                    X,
                    xt,
                    gt,
                    m,
                    I,
                    gamma,
                    jr,
                    kfa,
                    kft,
                    mL,
                    point,
                    JL,
                    kftL,
                    r,
                    L,
                    elastic,
                    kel,
                    cel,
                    grav,
                    rest,
                    alpha,
                    beta,
                    hi,
                    ws,
                )
            if which < 0 or th < best:
                best, which = th, j
        if which < 0:
            for i in range(N):
                x[i] = xn[i]
            return 0
        if best > 0.0:
            _trial(
                t,
                off,
                best,
                h,
                xc,
                u,
                d0,
                d1,
                d2,
                W,
                X,
                xt,
                gt,
                m,
                I,
                gamma,
                jr,
                kfa,
                kft,
                mL,
                point,
                JL,
                kftL,
                r,
                L,
                elastic,
                kel,
                cel,
                grav,
                rest,
                alpha,
                beta,
                hi,
                ws,
            )
            for i in range(N):
                xc[i] = xt[i]
        off += best
        rem -= best
        te = t + off
        step_wind(d0, d1, d2, off / h, we)
        code = handle(
            te,
            xc,
            u,
            we,
            which,
            ltol,
            events,
            counts,
            m,
            I,
            gamma,
            jr,
            kfa,
            kft,
            mL,
            point,
            JL,
            kftL,
            r,
            L,
            elastic,
            kel,
            cel,
            grav,
            rest,
            alpha,
            beta,
            hi,
            ws,
        )
        if code != 0:
            info[0] = te
            return code
        if rem <= 1e-15 * max(1.0, abs(t)):
            for i in range(N):
                x[i] = xc[i]
            return 0
    info[0] = t
    return F_ZENO


@njit(cache=True)
def task(x, y, m):
    """Payload centre of mass in the world frame (the standard plant slot)."""
    o = BODY * m.shape[0]
    for j in range(3):
        y[j] = x[o + j]


_kernelcache.refresh(globals())
