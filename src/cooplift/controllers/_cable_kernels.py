"""Compiled kernels of the cable controllers (:mod:`cooplift.controllers.cable`).

- :func:`attitude_wrench`: the geometric SO(3) attitude law of one vehicle (Lee, Leok &
  McClamroch, CDC 2010): thrust and body moment that turn ``R e3`` towards a force;
- :func:`tilt_limited`: a force with its angle from the vertical limited;
- :func:`vehicle_commands`: the vehicle stage of every cable controller: each vehicle's
  cable-end target, its force, thrust and moment and its rotor speeds, from the
  allocated cable forces.

The Python controllers call these kernels, so each formula exists once.
``@njit(cache=True)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift import _kernelcache
from cooplift.plants.quad_kernels import rotation
from cooplift.riccati import kernels as RK

BODY = 13


@njit(cache=True)
def tilt_limited(f, max_tilt, out):
    """``f`` with its angle from the vertical at most ``max_tilt`` (its vertical part kept,
    at least 1e-3) into ``out`` (3,)."""
    fz = max(f[2], 1e-3)
    hx, hy = f[0], f[1]
    hn = math.sqrt(hx * hx + hy * hy)
    lim = fz * math.tan(max_tilt)
    if hn > lim:
        hx = hx * (lim / hn)
        hy = hy * (lim / hn)
    out[0] = hx
    out[1] = hy
    out[2] = fz


@njit(cache=True)
def attitude_error(Rd, R, eR):
    """The SO(3) attitude error ``e_R = 1/2 (Rd^T R - R^T Rd)^v`` into ``eR`` (3,)
    (Lee, Leok & McClamroch 2010): the one definition, for the vehicles and the payload."""
    E = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for p in range(3):
                s += Rd[p, i] * R[p, j] - R[p, i] * Rd[p, j]
            E[i, j] = s
    eR[0] = 0.5 * E[2, 1]
    eR[1] = 0.5 * E[0, 2]
    eR[2] = 0.5 * E[1, 0]


@njit(cache=True)
def yaw_error(yaw, R, eR):
    """:func:`attitude_error` of ``R`` from the level attitude of heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    Rd = np.zeros((3, 3))
    Rd[0, 0], Rd[0, 1], Rd[1, 0], Rd[1, 1], Rd[2, 2] = c, -s, s, c, 1.0
    attitude_error(Rd, R, eR)


@njit(cache=True)
def attitude_wrench(f, yaw, R, w, inertia, kR, kW, M):
    """Thrust (returned) and body moment (into ``M``) that turn ``R e3`` towards the
    world force ``f`` with heading ``yaw``: ``M = -kR e_R - kW w + w x J w``,
    ``e_R = 1/2 (Rd^T R - R^T Rd)^v``; thrust ``f . R e3``."""
    nf = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    b3 = np.empty(3)
    for j in range(3):
        b3[j] = f[j] / nf
    c1, s1 = math.cos(yaw), math.sin(yaw)
    # b2 = b3 x (cos yaw, sin yaw, 0), normalised
    b2 = np.array([-b3[2] * s1, b3[2] * c1, b3[0] * s1 - b3[1] * c1])
    n2 = math.sqrt(b2[0] * b2[0] + b2[1] * b2[1] + b2[2] * b2[2])
    for j in range(3):
        b2[j] /= n2
    Rd = np.empty((3, 3))
    Rd[0, 0] = b2[1] * b3[2] - b2[2] * b3[1]
    Rd[1, 0] = b2[2] * b3[0] - b2[0] * b3[2]
    Rd[2, 0] = b2[0] * b3[1] - b2[1] * b3[0]
    for j in range(3):
        Rd[j, 1] = b2[j]
        Rd[j, 2] = b3[j]
    eR = np.empty(3)
    attitude_error(Rd, R, eR)
    eR0, eR1, eR2 = eR[0], eR[1], eR[2]
    Jw0, Jw1, Jw2 = inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]
    M[0] = -kR[0] * eR0 - kW[0] * w[0] + (w[1] * Jw2 - w[2] * Jw1)
    M[1] = -kR[1] * eR1 - kW[1] * w[1] + (w[2] * Jw0 - w[0] * Jw2)
    M[2] = -kR[2] * eR2 - kW[2] * w[2] + (w[0] * Jw1 - w[1] * Jw0)
    return f[0] * R[0, 2] + f[1] * R[1, 2] + f[2] * R[2, 2]


@njit(cache=True)
def vehicle_commands(
    x, R, mu, s, ar, m, I, kR, kW, gamma_inv, r, L, kp, kd, grav, slack_margin, max_tilt, u, ten
):
    """Rotor speeds ``u`` (4 n) and tension feed-forwards ``ten`` (n) of the vehicle stage.

    Vehicle ``k`` tracks the point ``a_k + (L_k - (1 - s) slack_margin) n_kd`` of its
    cable (``a_k`` the actual attachment, ``n_kd = mu_k / |mu_k|``, ``e3`` for a zero
    force) with velocity ``v_a,k`` (the attachment's): the force
    ``m_k (g e3 + a_ref) + s |mu_k| n_kd - kp_k (p_k - target) - kd_k (v_k - v_a,k)``,
    tilt-limited, is made by the attitude law of :func:`attitude_wrench` (heading 0),
    and the rotor speeds invert ``Gamma`` (``sqrt(max(0, Gamma^-1 [T; M]))``).

    ``x`` is the team's state, ``R`` the payload's rotation, ``mu`` (n, 3) the cable
    forces (world), ``s`` the load share, ``ar`` (3,) the reference acceleration.
    """
    n = L.shape[0]
    o = BODY * n
    wl = x[o + 10 : o + 13]
    f = np.empty(3)
    fl = np.empty(3)
    Rk = np.empty((3, 3))
    Mk = np.empty(3)
    for k in range(n):
        rk = r[k]
        lam = math.sqrt(mu[k, 0] * mu[k, 0] + mu[k, 1] * mu[k, 1] + mu[k, 2] * mu[k, 2])
        nd = np.empty(3)
        if lam > 1e-9:
            for j in range(3):
                nd[j] = mu[k, j] / lam
        else:
            nd[0], nd[1], nd[2] = 0.0, 0.0, 1.0
        ten[k] = s * lam
        wr = np.array(
            [
                wl[1] * rk[2] - wl[2] * rk[1],
                wl[2] * rk[0] - wl[0] * rk[2],
                wl[0] * rk[1] - wl[1] * rk[0],
            ]
        )
        reach = L[k] - (1.0 - s) * slack_margin
        for j in range(3):
            a = x[o + j] + (R[j, 0] * rk[0] + R[j, 1] * rk[1] + R[j, 2] * rk[2])
            va = x[o + 3 + j] + (R[j, 0] * wr[0] + R[j, 1] * wr[1] + R[j, 2] * wr[2])
            target = a + reach * nd[j]
            g = grav if j == 2 else 0.0
            f[j] = (
                m[k] * (g + ar[j])
                + s * lam * nd[j]
                - kp[k] * (x[BODY * k + j] - target)
                - kd[k] * (x[BODY * k + 3 + j] - va)
            )
        tilt_limited(f, max_tilt, fl)
        rotation(x[BODY * k + 6 : BODY * k + 10], Rk)
        T = attitude_wrench(fl, 0.0, Rk, x[BODY * k + 10 : BODY * k + 13], I[k], kR[k], kW[k], Mk)
        G = gamma_inv[k]
        for i in range(4):
            w2 = G[i, 0] * T + G[i, 1] * Mk[0] + G[i, 2] * Mk[1] + G[i, 3] * Mk[2]
            u[4 * k + i] = math.sqrt(w2) if w2 > 0.0 else 0.0


# ------------------------------------------------------------------ payload stages
#: ``law`` of :func:`cable_update`: the geometric baseline or the SDRE controller.
LAW_GEOMETRIC, LAW_SDRE = 0, 1
#: The Riccati request of :func:`cable_update` (its ``on_request`` solves in Python).
REQUEST_SOLVE = 1
#: ``mode[0]`` of the SDRE state: solve warm this step / the gain was given by Python.
MODE_WARM, MODE_GIVEN = 0, 1


@njit(cache=True)
def payload_errors(x, pr, vr, rest_height, blend_height, R, ep, ev):
    """The payload's rotation ``R``, position and velocity errors ``ep, ev`` (3,) from
    the reference ``pr`` (x, y, z, yaw), ``vr``; returns the load share
    ``s = clip((z_ref - z_rest) / blend_height, 0, 1)`` of the ground schedule."""
    n = x.shape[0] // (BODY + 1) - 1  # x: n + 1 bodies, n cable flags, one resting flag
    o = BODY * n
    rotation(x[o + 6 : o + 10], R)
    for j in range(3):
        ep[j] = x[o + j] - pr[j]
        ev[j] = x[o + 3 + j] - vr[j]
    return min(1.0, max(0.0, (pr[2] - rest_height) / blend_height))


@njit(cache=True)
def payload_force(ep, ev, acc, mL, grav, kx, kv, F):
    """The payload's world force ``mL (a_ref + g e3) - kx ep - kv ev`` into ``F``."""
    for j in range(3):
        g = grav if j == 2 else 0.0
        F[j] = mL * (acc[j] + g) - kx * ep[j] - kv * ev[j]


@njit(cache=True)
def geometric_moment(eR, w, JL, kRL, kWL, M):
    """The payload's body moment of the geometric law ``-kR e_R - kW w + w x J w``."""
    Jw0, Jw1, Jw2 = JL[0] * w[0], JL[1] * w[1], JL[2] * w[2]
    M[0] = -kRL[0] * eR[0] - kWL[0] * w[0] + (w[1] * Jw2 - w[2] * Jw1)
    M[1] = -kRL[1] * eR[1] - kWL[1] * w[1] + (w[2] * Jw0 - w[0] * Jw2)
    M[2] = -kRL[2] * eR[2] - kWL[2] * w[2] + (w[0] * Jw1 - w[1] * Jw0)


@njit(cache=True)
def gain_moment(K, eR, w, M):
    """The payload's body moment of the SDRE law ``-K [e_R; w]`` (``K`` 3 x 6)."""
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += K[i, j] * eR[j]
        for j in range(3):
            s += K[i, 3 + j] * w[j]
        M[i] = -s


@njit(cache=True)
def attitude_sdc(w, JL, A):
    """The rotation's SDC block ``J^-1 [J w]x`` into ``A[3:, 3:]`` (the states ``[e_R, w]``)."""
    Jw0, Jw1, Jw2 = JL[0] * w[0], JL[1] * w[1], JL[2] * w[2]
    A[3, 3], A[3, 4], A[3, 5] = 0.0 / JL[0], -Jw2 / JL[0], Jw1 / JL[0]
    A[4, 3], A[4, 4], A[4, 5] = Jw2 / JL[1], 0.0 / JL[1], -Jw0 / JL[1]
    A[5, 3], A[5, 4], A[5, 5] = -Jw1 / JL[2], Jw0 / JL[2], 0.0 / JL[2]


@njit(cache=True)
def allocate(G, P, w, z, use_z, mu):
    """Cable forces ``mu = G w [+ z - G (P z)]`` (the weighted pseudo-inverse and the
    null-space projection of ``z``; ``G`` (3n x k), ``P`` (k x 3n))."""
    n3, k = G.shape
    Pz = np.zeros(k)
    if use_z:
        for a in range(k):
            s = 0.0
            for b in range(n3):
                s += P[a, b] * z[b]
            Pz[a] = s
    for i in range(n3):
        s = 0.0
        for a in range(k):
            s += G[i, a] * w[a]
        if use_z:
            t = 0.0
            for a in range(k):
                t += G[i, a] * Pz[a]
            s = s + z[i] - t
        mu[i] = s


@njit(cache=True)
def cable_forces(F, M, R, share, G, P, out, tan_spread, use_spread, point, mu):
    """World cable forces ``mu`` (n, 3) of the payload wrench: the body wrench
    ``[R^T F; M]`` (``R^T F`` for a point mass) allocated (:func:`allocate`) with the
    outward spread ``tan(spread) share out_k`` as null-space preference (if
    ``use_spread``), then rotated to the world."""
    n = out.shape[0]
    k = 3 if point > 0.5 else 6
    wb = np.empty(k)
    for j in range(3):
        wb[j] = R[0, j] * F[0] + R[1, j] * F[1] + R[2, j] * F[2]
    if k == 6:
        for j in range(3):
            wb[3 + j] = M[j]
    c = tan_spread * share
    z = np.empty(3 * n)
    for i in range(n):
        for j in range(3):
            z[3 * i + j] = c * out[i, j]
    mub = np.empty(3 * n)
    allocate(G, P, wb, z, use_spread > 0.5, mub)
    for i in range(n):
        for j in range(3):
            mu[i, j] = R[j, 0] * mub[3 * i] + R[j, 1] * mub[3 * i + 1] + R[j, 2] * mub[3 * i + 2]


@njit(cache=True)
def cable_update(
    t, x, q_r, qd_r, qdd_r, u, diag,
    law, m, I, kR, kW, gamma_inv, r, L, kp, kd, grav, slack_margin, max_tilt,
    rest_height, blend_height, mL, JL, point, G, P, out, tan_spread, use_spread,
    kx, kv, kRL, kWL, Qr, Rw, fs, ist, A, B, Kg, mode,
):  # fmt: skip
    """The controller slot of both cable controllers (:mod:`cooplift.controllers.cable`):
    payload wrench (:func:`payload_force`; the moment by the geometric law or the SDRE
    gain of the warm Riccati step on the solver's kernel state ``fs, ist``), allocation
    (:func:`cable_forces`), vehicle stage (:func:`vehicle_commands`).  ``diag``: the
    tension feed-forwards (n) and the load share.  Returns :data:`REQUEST_SOLVE` when the
    warm Riccati step is not accepted (Python solves into ``Kg``; then the step is run
    again with ``mode[0] = MODE_GIVEN``).  ``mode[1:4]``: solves, Newton iterations and
    factorisations the kernel made (for the solver's statistics)."""
    n = L.shape[0]
    o = BODY * n
    R = np.empty((3, 3))
    ep = np.empty(3)
    ev = np.empty(3)
    s = payload_errors(x, q_r, qd_r, rest_height, blend_height, R, ep, ev)
    wL = x[o + 10 : o + 13]
    F = np.empty(3)
    M = np.zeros(3)
    payload_force(ep, ev, qdd_r, mL, grav, kx, kv, F)
    if point < 0.5:
        eR = np.empty(3)
        yaw_error(q_r[3], R, eR)
        if law == LAW_GEOMETRIC:
            geometric_moment(eR, wL, JL, kRL, kWL, M)
        else:
            hk = ist[RK.H_K]
            K = Kg
            if mode[0] == MODE_WARM:
                K = fs[hk : hk + 18].reshape((3, 6))
                attitude_sdc(wL, JL, A)
                _, ok, its, nfact, _ = RK.warm_solve_blocks(A, B, Qr, Rw, fs, ist)
                if not ok:
                    return REQUEST_SOLVE
                mode[1] += 1
                mode[2] += its
                mode[3] += nfact
            mode[0] = MODE_WARM
            gain_moment(K, eR, wL, M)
    F[2] = max(F[2], 0.0)  # cables only pull
    mu = np.empty((n, 3))
    cable_forces(F, M, R, F[2] / n, G, P, out, tan_spread, use_spread, point, mu)
    ten = np.empty(n)
    vehicle_commands(
        x, R, mu, s, qdd_r, m, I, kR, kW, gamma_inv, r, L, kp, kd, grav, slack_margin,
        max_tilt, u, ten,
    )  # fmt: skip
    for i in range(n):
        diag[i] = ten[i]
    diag[n] = s
    return 0


_kernelcache.refresh(globals())
