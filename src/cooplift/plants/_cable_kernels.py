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
from cooplift.plants._quad_kernels import rotation

BODY = 13


@njit(cache=True)
def spd_solve(A, b):
    """``A^-1 b`` for a small symmetric positive definite ``A`` (Cholesky)."""
    k = b.shape[0]
    Lc = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = A[i, j]
            for p in range(j):
                s -= Lc[i, p] * Lc[j, p]
            if i == j:
                if s <= 0.0:
                    return np.full(k, np.nan)
                Lc[i, i] = math.sqrt(s)
            else:
                Lc[i, j] = s / Lc[j, j]
    y = np.empty(k)
    for i in range(k):
        s = b[i]
        for p in range(i):
            s -= Lc[i, p] * y[p]
        y[i] = s / Lc[i, i]
    z = np.empty(k)
    for i in range(k - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, k):
            s -= Lc[p, i] * z[p]
        z[i] = s / Lc[i, i]
    return z


@njit(cache=True)
def geometry(x, r, L):
    """Payload rotation, attachment points ``a`` (n, 3), cable directions ``nv`` (unit,
    attachment to vehicle), Jacobian rotation columns ``b = r x R^T nv``, ``phi``,
    ``dphi`` and the velocity-product term ``c`` of ``d^2 phi / dt^2``."""
    n = L.shape[0]
    o = BODY * n
    R = np.empty((3, 3))
    rotation(x[o + 6 : o + 10], R)
    wl = x[o + 10 : o + 13]
    a = np.empty((n, 3))
    nv = np.empty((n, 3))
    b = np.empty((n, 3))
    phi = np.empty(n)
    dphi = np.empty(n)
    c = np.empty(n)
    dist = np.empty(n)
    for i in range(n):
        ri = r[i]
        wr = np.array(
            [
                wl[1] * ri[2] - wl[2] * ri[1],
                wl[2] * ri[0] - wl[0] * ri[2],
                wl[0] * ri[1] - wl[1] * ri[0],
            ]
        )
        wwr = np.array(
            [
                wl[1] * wr[2] - wl[2] * wr[1],
                wl[2] * wr[0] - wl[0] * wr[2],
                wl[0] * wr[1] - wl[1] * wr[0],
            ]
        )
        d = np.empty(3)
        dd = np.empty(3)
        ww = np.empty(3)
        for j in range(3):
            a[i, j] = x[o + j] + R[j, 0] * ri[0] + R[j, 1] * ri[1] + R[j, 2] * ri[2]
            d[j] = x[BODY * i + j] - a[i, j]
            dd[j] = (
                x[BODY * i + 3 + j]
                - x[o + 3 + j]
                - (R[j, 0] * wr[0] + R[j, 1] * wr[1] + R[j, 2] * wr[2])
            )
            ww[j] = R[j, 0] * wwr[0] + R[j, 1] * wwr[1] + R[j, 2] * wwr[2]
        dl = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        dist[i] = dl
        for j in range(3):
            nv[i, j] = d[j] / dl
        # R^T n
        rn = np.empty(3)
        for j in range(3):
            rn[j] = R[0, j] * nv[i, 0] + R[1, j] * nv[i, 1] + R[2, j] * nv[i, 2]
        b[i, 0] = ri[1] * rn[2] - ri[2] * rn[1]
        b[i, 1] = ri[2] * rn[0] - ri[0] * rn[2]
        b[i, 2] = ri[0] * rn[1] - ri[1] * rn[0]
        phi[i] = dl - L[i]
        dp = nv[i, 0] * dd[0] + nv[i, 1] * dd[1] + nv[i, 2] * dd[2]
        dphi[i] = dp
        c[i] = ((dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]) - dp * dp) / dl - (
            nv[i, 0] * ww[0] + nv[i, 1] * ww[1] + nv[i, 2] * ww[2]
        )
    return R, a, nv, b, phi, dphi, c, dist


@njit(cache=True)
def free_forces(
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
):
    """Forces without the constraint tensions: on the vehicles ``Fq`` (n, 3), their
    angular accelerations ``dwq`` (n, 3), the payload force ``FL`` and body torque
    ``tauL`` (with ``-w x J w`` and the elastic cables flagged taut: the spring-damper
    ``k phi + c dphi``, which the located events keep >= 0 while taut)."""
    n = m.shape[0]
    o = BODY * n
    Fq = np.empty((n, 3))
    dwq = np.empty((n, 3))
    Rk = np.empty((3, 3))
    for k in range(n):
        s = BODY * k
        rotation(x[s + 6 : s + 10], Rk)
        U = np.zeros(4)
        for i in range(4):
            for j in range(4):
                U[i] += gamma[k, i, j] * u[4 * k + j] * u[4 * k + j]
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
    FL = np.empty(3)
    for j in range(3):
        FL[j] = kftL[j] * (wind[j] - x[o + 3 + j])
    FL[2] -= mL * grav
    tauL = np.zeros(3)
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
    return Fq, dwq, FL, tauL


@njit(cache=True)
def mode_matrix(S, rest, nv, b, m, mL, point, JL):
    """``J_S M^-1 J_S^T`` of the cables in mask ``S`` (payload fixed if ``rest``)."""
    idx = np.flatnonzero(S)
    k = idx.shape[0]
    A = np.zeros((k, k))
    for p in range(k):
        i = idx[p]
        A[p, p] += 1.0 / m[i]
        if not rest:
            for q in range(k):
                j = idx[q]
                A[p, q] += (nv[i, 0] * nv[j, 0] + nv[i, 1] * nv[j, 1] + nv[i, 2] * nv[j, 2]) / mL
                if point < 0.5:
                    A[p, q] += (
                        b[i, 0] * b[j, 0] / JL[0]
                        + b[i, 1] * b[j, 1] / JL[1]
                        + b[i, 2] * b[j, 2] / JL[2]
                    )
    return A


@njit(cache=True)
def solve_tensions(
    S, rest, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta, stabilise
):
    """Tensions (n,) of the cables in ``S`` holding their constraints
    (``J M^-1 J^T lambda = J M^-1 F + c [+ 2 alpha dphi + beta^2 phi]``)."""
    n = m.shape[0]
    lam = np.zeros(n)
    idx = np.flatnonzero(S)
    k = idx.shape[0]
    if k == 0:
        return lam
    A = mode_matrix(S, rest, nv, b, m, mL, point, JL)
    rhs = np.empty(k)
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
    sol = spd_solve(A, rhs)
    for p in range(k):
        lam[idx[p]] = sol[p]
    return lam


@njit(cache=True)
def accelerations(lam, rest, nv, b, Fq, FL, tauL, m, mL, point, JL):
    """Vehicle accelerations (n, 3), payload acceleration and angular acceleration."""
    n = m.shape[0]
    aq = np.empty((n, 3))
    aL = np.zeros(3)
    dwL = np.zeros(3)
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


@njit(cache=True)
def derivative(
    t,
    x,
    u,
    wind,
    xd,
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
    """Time derivative in the mode of the flags of ``x`` (the standard plant slot)."""
    n = m.shape[0]
    o = BODY * n
    _R, _a, nv, b, phi, dphi, c, _dist = geometry(x, r, L)
    Fq, dwq, FL, tauL = free_forces(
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
    resting = x[x.shape[0] - 1] > 0.5
    S = taut_mask(x, elastic)
    lam = solve_tensions(
        S, resting, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta, True
    )
    aq, aL, dwL = accelerations(lam, resting, nv, b, Fq, FL, tauL, m, mL, point, JL)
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
def event_values(
    t,
    x,
    u,
    wind,
    out,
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
    """Event functions into ``out`` (n + 1): a taut cable's tension, minus a slack
    cable's stretch ``phi``, an elastic cable's :func:`elastic_switch` (taut) or minus it
    (slack), the resting payload's normal force or the airborne payload's height above
    its resting height; an event when one turns negative (``inf``: no ground)."""
    n = m.shape[0]
    o = BODY * n
    _R, _a, nv, b, phi, dphi, c, _dist = geometry(x, r, L)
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
    resting = x[x.shape[0] - 1] > 0.5
    S = taut_mask(x, elastic)
    lam = solve_tensions(
        S, resting, nv, b, phi, dphi, c, Fq, FL, tauL, m, mL, point, JL, alpha, beta, True
    )
    for i in range(n):
        if elastic[i] > 0.5:
            sw = elastic_switch(phi[i], dphi[i], kel[i], cel[i])
            out[i] = sw if x[o + BODY + i] > 0.5 else -sw
        elif S[i]:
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
def project(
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
):
    """In place: unit quaternions; positions and velocities projected onto the taut
    constraints by the minimal ``M``-weighted corrections (Gauss-Newton, to 1e-13 m)."""
    n = m.shape[0]
    for k in range(n + 1):
        s = BODY * k
        nq = math.sqrt(x[s + 6] ** 2 + x[s + 7] ** 2 + x[s + 8] ** 2 + x[s + 9] ** 2)
        for j in range(4):
            x[s + 6 + j] /= nq
    S = taut_mask(x, elastic)
    idx = np.flatnonzero(S)
    k = idx.shape[0]
    if k == 0:
        return
    resting = x[x.shape[0] - 1] > 0.5
    for _ in range(8):
        _R, _a, nv, b, phi, _dphi, _c, _dist = geometry(x, r, L)
        worst = 0.0
        ph = np.empty(k)
        for p in range(k):
            ph[p] = phi[idx[p]]
            worst = max(worst, abs(ph[p]))
        if worst < 1e-13:
            break
        A = mode_matrix(S, resting, nv, b, m, mL, point, JL)
        mu = spd_solve(A, ph)
        _correct(x, idx, mu, nv, b, m, mL, point, JL, resting, 0)
    _R, _a, nv, b, _phi, dphi, _c, _dist = geometry(x, r, L)
    A = mode_matrix(S, resting, nv, b, m, mL, point, JL)
    dp = np.empty(k)
    for p in range(k):
        dp[p] = dphi[idx[p]]
    mu = spd_solve(A, dp)
    _correct(x, idx, mu, nv, b, m, mL, point, JL, resting, 3)


@njit(cache=True)
def _correct(x, idx, mu, nv, b, m, mL, point, JL, resting, off):
    """``x -= M^-1 J^T mu`` on the positions (``off = 0``; the payload attitude by the
    exponential map) or the velocities (``off = 3``)."""
    n = m.shape[0]
    o = BODY * n
    fl = np.zeros(3)
    th = np.zeros(3)
    for p in range(idx.shape[0]):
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
    x,
    u_cmd,
    u_app,
    lo,
    hi_out,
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
    """Clip each rotor speed to ``[0, omega_max]`` (the standard plant slot)."""
    for i in range(u_cmd.shape[0]):
        lo[i] = 0.0
        hi_out[i] = hi[i]
        u_app[i] = min(max(u_cmd[i], 0.0), hi[i])


@njit(cache=True)
def rk4_step(
    t,
    x,
    u,
    W,
    h,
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
):
    """One classical RK4 step of ``h`` in the mode of the flags of ``x``, projected
    (:func:`project`), and the event functions at its end (:func:`event_values`).

    ``W`` (4, 3) holds the wind at the four stages (``t``, ``t + h/2`` twice,
    ``t + h``); the stage states are written to ``X`` (4, len(x)) (``X[0] = x``), the
    result to ``xn`` and the event values at ``(t + h, xn)`` with the wind ``W[3]`` to
    ``gn`` (n + 1).  The caller checks the winds against the stage states (a wind may
    depend on the state)."""
    N = x.shape[0]
    k1 = np.empty(N)
    k2 = np.empty(N)
    k3 = np.empty(N)
    k4 = np.empty(N)
    hh = 0.5 * h
    for i in range(N):
        X[0, i] = x[i]
    derivative(
        t,
        x,
        u,
        W[0],
        k1,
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
    for i in range(N):
        X[1, i] = x[i] + hh * k1[i]
    derivative(
        t + hh,
        X[1],
        u,
        W[1],
        k2,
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
    for i in range(N):
        X[2, i] = x[i] + hh * k2[i]
    derivative(
        t + hh,
        X[2],
        u,
        W[2],
        k3,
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
    for i in range(N):
        X[3, i] = x[i] + h * k3[i]
    derivative(
        t + h,
        X[3],
        u,
        W[3],
        k4,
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
    h6 = h / 6.0
    for i in range(N):
        xn[i] = x[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    project(
        xn,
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
    event_values(
        t + h,
        xn,
        u,
        W[3],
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
    )


_kernelcache.refresh(globals())
