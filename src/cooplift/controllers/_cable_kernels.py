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
    E = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for p in range(3):
                s += Rd[p, i] * R[p, j] - R[p, i] * Rd[p, j]
            E[i, j] = s
    eR0 = 0.5 * E[2, 1]
    eR1 = 0.5 * E[0, 2]
    eR2 = 0.5 * E[1, 0]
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


_kernelcache.refresh(globals())
