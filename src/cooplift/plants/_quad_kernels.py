"""Compiled kernels of the rigid quadrotor team (SPEC §1): rotations and the team dynamics.

:func:`cooplift.plants.quad_team.team_derivative` and
:func:`~cooplift.plants.quad_team.rotation_matrix` call these, and the compiled
quadrotor-team loop composes them, so the formulas exist once.
``@njit(cache=True)``, no LAPACK.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache

#: [1/s] Gain of the term that drives the quaternion norm back to 1 (no effect on the rotation).
QUAT_GAIN = 1.0


@njit(cache=True)
def rotation(q, R):
    """Rotation matrix of the (not necessarily unit) quaternion ``q`` into ``R`` (3, 3)."""
    nrm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w = q[0] / nrm
    x = q[1] / nrm
    y = q[2] / nrm
    z = q[3] / nrm
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def mv3(M, v, out):
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]


@njit(cache=True)
def cross3(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def team_derivative(
    x, om, wind, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wk, xd
):
    """Rigid-team dynamics of :func:`cooplift.plants.quad_team.team_derivative` into ``xd``.

    ``wk`` is a float workspace of at least ``48 + 7 * nb`` entries
    (``nb`` = quadrotors + payload).
    """
    nb = rb.shape[0]
    nq = ang.shape[0]
    nin = om.shape[0]
    R = wk[0:9].reshape((3, 3))
    RS = wk[9:18].reshape((3, 3))
    U = wk[18:22]
    tau = wk[22:25]
    Iw = wk[25:28]
    cr = wk[28:31]
    sfb = wk[31:34]
    tmp = wk[34:37]
    vb = wk[48 : 48 + 3 * nb].reshape((nb, 3))
    fb = wk[48 + 3 * nb : 48 + 6 * nb].reshape((nb, 3))
    q = x[6:10]
    w = x[10:13]
    qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    rotation(q, R)
    for r in range(4):
        acc = 0.0
        for j in range(nin):
            acc += Wm[r, j] * (om[j] * om[j])
        U[r] = acc
    gsum = 0.0
    for j in range(nin):
        gsum += gyro[j] * om[j]
    tau[0] = U[1] + gsum * w[1]
    tau[1] = U[2] + gsum * -w[0]
    tau[2] = U[3] + gsum * 0.0
    # translational drag on each body's relative airspeed, and its moment
    w0 = w[0]
    w1 = w[1]
    w2 = w[2]
    for i in range(3):
        RS[i, 0] = R[i, 0] * 0.0 + R[i, 1] * w2 + R[i, 2] * -w1
        RS[i, 1] = R[i, 0] * -w2 + R[i, 1] * 0.0 + R[i, 2] * w0
        RS[i, 2] = R[i, 0] * w1 + R[i, 1] * -w0 + R[i, 2] * 0.0
    for b in range(nb):
        for i in range(3):
            vb[b, i] = x[3 + i] + (rb[b, 0] * RS[i, 0] + rb[b, 1] * RS[i, 1] + rb[b, 2] * RS[i, 2])
            fb[b, i] = kft[b, i] * (wind[i] - vb[b, i])
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for b in range(nb):
        f0 = fb[b, 0] * R[0, 0] + fb[b, 1] * R[1, 0] + fb[b, 2] * R[2, 0]
        f1 = fb[b, 0] * R[0, 1] + fb[b, 1] * R[1, 1] + fb[b, 2] * R[2, 1]
        f2 = fb[b, 0] * R[0, 2] + fb[b, 1] * R[1, 2] + fb[b, 2] * R[2, 2]
        tx += rb[b, 1] * f2 - rb[b, 2] * f1
        ty += rb[b, 2] * f0 - rb[b, 0] * f2
        tz += rb[b, 0] * f1 - rb[b, 1] * f0
    tau[0] += tx
    tau[1] += ty
    tau[2] += tz
    # rotational drag of each quadrotor in its own frame
    for i in range(3):
        tmp[i] = 0.0
    for k in range(nq):
        for j in range(3):
            wqj = yrot_t[k, j, 0] * w0 + yrot_t[k, j, 1] * w1 + yrot_t[k, j, 2] * w2
            dj = ang[k, j] * wqj * abs(wqj)
            for i in range(3):
                tmp[i] += yrot[k, i, j] * dj
    for i in range(3):
        tau[i] -= tmp[i]
    mv3(Ic, w, Iw)
    cross3(w, Iw, cr)
    for i in range(3):
        tmp[i] = tau[i] - cr[i]
    mv3(Iinv, tmp, xd[10:13])
    for i in range(3):
        acc = 0.0
        for b in range(nb):
            acc += fb[b, i]
        sfb[i] = acc
    for i in range(3):
        xd[3 + i] = (R[i, 2] * U[0] + sfb[i]) / mass
    xd[5] -= grav
    qw = q[0]
    qx = q[1]
    qy = q[2]
    qz = q[3]
    gq = QUAT_GAIN * (1.0 - qq)
    xd[6] = 0.5 * (-qx * w0 - qy * w1 - qz * w2) + gq * qw
    xd[7] = 0.5 * (qw * w0 + qy * w2 - qz * w1) + gq * qx
    xd[8] = 0.5 * (qw * w1 + qz * w0 - qx * w2) + gq * qy
    xd[9] = 0.5 * (qw * w2 + qx * w1 - qy * w0) + gq * qz
    xd[0] = x[3]
    xd[1] = x[4]
    xd[2] = x[5]


_kernelcache.refresh(globals())
