"""Compiled building blocks of the quadrotor-team closed loop.

Each function mirrors one piece of the reference Python path (same formulas,
same order of operations where it matters), so that
:mod:`cooplift.sim.compiled.quad_team` reproduces :func:`cooplift.sim.simulate`
to rounding:

- (``rotation`` and ``team_derivative`` are the plant's own kernels,
  :mod:`cooplift.plants._quad_kernels`, imported here);
- :func:`measured_structure` <- ``measure_quadrotor``, the optional sensor
  noise of ``DecentralisedTeamController`` (draws supplied by the caller) and
  ``structure_from_measurement`` (SPEC §2 A2);
- :func:`euler_state` <- :func:`cooplift.plants.quad_team.team_euler_state`
  (the centralised baseline);
- ``trajectory_eval`` is the trajectories' own kernel
  (:func:`cooplift.trajectories._spatial_kernels.pose_eval`);
- :func:`wind_eval` <- :class:`~cooplift.disturbances.ConstantWind`,
  :class:`~cooplift.disturbances.DiscreteGust` (its own gust kernel), and
  :class:`~cooplift.disturbances.DrydenTurbulence` read from its pre-drawn
  sample table (alone or summed with the others);

All are ``@njit(cache=True)`` and call no LAPACK.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift.disturbances import _kernels as DK
from cooplift.plants._quad_kernels import cross3 as _cross
from cooplift.plants._quad_kernels import mv3 as _mv3
from cooplift.plants._quad_kernels import rotation, team_derivative  # noqa: F401

# the pose trajectories' records and their kernel (the trajectories' own)
from cooplift.trajectories._spatial_kernels import (  # noqa: F401
    TRAJ_HOLD,
    TRAJ_QUINTIC,
    TRAJ_SIZE,
    TRAJ_SPIRAL,
)
from cooplift.trajectories._spatial_kernels import pose_eval as trajectory_eval  # noqa: F401

# wind vector layout: [base type, v0, v1, v2, t0, T_g, t1, turbulence, dryden dt]
WIND_NONE = 0.0
WIND_CONSTANT = 1.0
WIND_GUST = 2.0
WIND_SIZE = 9


@njit(cache=True)
def _rates(phi, theta, w, out):
    """``E(phi, theta) @ w`` (ZYX Euler-angle rates of body rates ``w``) into ``out``."""
    sp = math.sin(phi)
    cp = math.cos(phi)
    tt = math.tan(theta)
    ct = math.cos(theta)
    out[0] = 1.0 * w[0] + sp * tt * w[1] + cp * tt * w[2]
    out[1] = 0.0 * w[0] + cp * w[1] + -sp * w[2]
    out[2] = 0.0 * w[0] + sp / ct * w[1] + cp / ct * w[2]


@njit(cache=True)
def euler_state(x, R, rates, z):
    """SPEC §1 Euler state of the team state ``x`` into ``z`` (12,) (centralised)."""
    nrm = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    w = x[6] / nrm
    qx = x[7] / nrm
    qy = x[8] / nrm
    qz = x[9] / nrm
    phi = math.atan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * qy - qz * qx))))
    psi = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    _rates(phi, theta, x[10:13], rates)
    z[0] = phi
    z[1] = rates[0]
    z[2] = theta
    z[3] = rates[1]
    z[4] = psi
    z[5] = rates[2]
    z[6] = x[2]
    z[7] = x[5]
    z[8] = x[0]
    z[9] = x[3]
    z[10] = x[1]
    z[11] = x[4]


@njit(cache=True)
def _small_rotation(v, M):
    """``I + sin(a) K + (1 - cos a) K^2`` of the rotation vector ``v`` into ``M`` (3, 3)
    (:func:`cooplift.controllers.quad_sdre._small_rotation`)."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    for i in range(3):
        for j in range(3):
            M[i, j] = 1.0 if i == j else 0.0
    if a == 0.0:
        return
    k0 = v[0] / a
    k1 = v[1] / a
    k2 = v[2] / a
    sa = math.sin(a)
    ca = 1 - math.cos(a)
    # K = [[0, -k2, k1], [k2, 0, -k0], [-k1, k0, 0]]
    K00 = 0.0
    K01 = -k2
    K02 = k1
    K10 = k2
    K11 = 0.0
    K12 = -k0
    K20 = -k1
    K21 = k0
    K22 = 0.0
    KK00 = K00 * K00 + K01 * K10 + K02 * K20
    KK01 = K00 * K01 + K01 * K11 + K02 * K21
    KK02 = K00 * K02 + K01 * K12 + K02 * K22
    KK10 = K10 * K00 + K11 * K10 + K12 * K20
    KK11 = K10 * K01 + K11 * K11 + K12 * K21
    KK12 = K10 * K02 + K11 * K12 + K12 * K22
    KK20 = K20 * K00 + K21 * K10 + K22 * K20
    KK21 = K20 * K01 + K21 * K11 + K22 * K21
    KK22 = K20 * K02 + K21 * K12 + K22 * K22
    M[0, 0] = (M[0, 0] + sa * K00) + ca * KK00
    M[0, 1] = (M[0, 1] + sa * K01) + ca * KK01
    M[0, 2] = (M[0, 2] + sa * K02) + ca * KK02
    M[1, 0] = (M[1, 0] + sa * K10) + ca * KK10
    M[1, 1] = (M[1, 1] + sa * K11) + ca * KK11
    M[1, 2] = (M[1, 2] + sa * K12) + ca * KK12
    M[2, 0] = (M[2, 0] + sa * K20) + ca * KK20
    M[2, 1] = (M[2, 1] + sa * K21) + ca * KK21
    M[2, 2] = (M[2, 2] + sa * K22) + ca * KK22


@njit(cache=True)
def measured_structure(x, r, Rz, sig, nz, noisy, R, Rq, Rs, v3a, v3b, wq, rates, z):
    """Structure Euler state as the quadrotor at ``r`` with yaw rotation ``Rz``
    reconstructs it from its own measurement, into ``z`` (12,).

    With ``noisy``, the measurement is perturbed as
    ``DecentralisedTeamController._measured_structure`` does: ``sig`` = the
    standard deviations (position, velocity, attitude, rate), ``nz`` (4, 3) the
    standard normal draws in the reference's order.  ``R``, ``Rq``, ``Rs`` are
    (3, 3) and ``v3a``, ``v3b``, ``wq``, ``rates`` (3,) workspaces.
    """
    rotation(x[6:10], R)
    w = x[10:13]
    # measure_quadrotor: p_q = p + R r, v_q = v + R (w x r), R_q = R Rz, w_q = Rz' w
    _mv3(R, r, v3a)
    pq0 = x[0] + v3a[0]
    pq1 = x[1] + v3a[1]
    pq2 = x[2] + v3a[2]
    _cross(w, r, v3b)
    _mv3(R, v3b, v3a)
    vq0 = x[3] + v3a[0]
    vq1 = x[4] + v3a[1]
    vq2 = x[5] + v3a[2]
    for i in range(3):
        for j in range(3):
            Rq[i, j] = R[i, 0] * Rz[0, j] + R[i, 1] * Rz[1, j] + R[i, 2] * Rz[2, j]
    for i in range(3):
        wq[i] = Rz[0, i] * w[0] + Rz[1, i] * w[1] + Rz[2, i] * w[2]
    if noisy:
        pq0 = pq0 + sig[0] * nz[0, 0]
        pq1 = pq1 + sig[0] * nz[0, 1]
        pq2 = pq2 + sig[0] * nz[0, 2]
        vq0 = vq0 + sig[1] * nz[1, 0]
        vq1 = vq1 + sig[1] * nz[1, 1]
        vq2 = vq2 + sig[1] * nz[1, 2]
        for j in range(3):
            v3a[j] = sig[2] * nz[2, j]
        _small_rotation(v3a, Rs)
        for i in range(3):
            for j in range(3):
                R[i, j] = Rq[i, 0] * Rs[0, j] + Rq[i, 1] * Rs[1, j] + Rq[i, 2] * Rs[2, j]
        for i in range(3):
            for j in range(3):
                Rq[i, j] = R[i, j]
        for j in range(3):
            wq[j] = wq[j] + sig[3] * nz[3, j]
    # structure_from_measurement: R = R_q Rz', w = Rz w_q, p = p_q - R r, v = v_q - R (w x r)
    for i in range(3):
        for j in range(3):
            Rs[i, j] = Rq[i, 0] * Rz[j, 0] + Rq[i, 1] * Rz[j, 1] + Rq[i, 2] * Rz[j, 2]
    _mv3(Rz, wq, rates)  # rates holds the reconstructed body rates w here
    ws0 = rates[0]
    ws1 = rates[1]
    ws2 = rates[2]
    _mv3(Rs, r, v3a)
    p0 = pq0 - v3a[0]
    p1 = pq1 - v3a[1]
    p2 = pq2 - v3a[2]
    _cross(rates, r, v3b)
    _mv3(Rs, v3b, v3a)
    vv0 = vq0 - v3a[0]
    vv1 = vq1 - v3a[1]
    vv2 = vq2 - v3a[2]
    phi = math.atan2(Rs[2, 1], Rs[2, 2])
    theta = math.asin(max(-1.0, min(1.0, -Rs[2, 0])))
    psi = math.atan2(Rs[1, 0], Rs[0, 0])
    v3b[0] = ws0
    v3b[1] = ws1
    v3b[2] = ws2
    _rates(phi, theta, v3b, rates)
    z[0] = phi
    z[1] = rates[0]
    z[2] = theta
    z[3] = rates[1]
    z[4] = psi
    z[5] = rates[2]
    z[6] = p2
    z[7] = vv2
    z[8] = p0
    z[9] = vv0
    z[10] = p1
    z[11] = vv1


@njit(cache=True)
def wind_eval(wind, table, t, out):
    """World-frame wind velocity at ``t`` into ``out`` (3,).

    ``wind``: see ``WIND_*``; ``table`` (K, 3): the Dryden samples on the grid
    ``k * wind[8]`` (used when ``wind[7] != 0``).
    """
    kind = wind[0]
    if kind == WIND_CONSTANT:
        for j in range(3):
            out[j] = wind[1 + j]
    elif kind == WIND_GUST:
        prof = DK.gust_profile(t, wind[4], wind[5], wind[6])
        for j in range(3):
            out[j] = prof * wind[1 + j]
    else:
        for j in range(3):
            out[j] = 0.0
    if wind[7] != 0.0:
        s = max(t, 0.0) / wind[8]
        k = math.floor(s)
        a = s - k
        for j in range(3):
            out[j] = out[j] + ((1.0 - a) * table[k, j] + a * table[k + 1, j])


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
