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


@njit(cache=True)
def euler_rates(phi, theta, w, out):
    """``E(phi, theta) @ w`` (ZYX Euler-angle rates of the body rates ``w``) into ``out``."""
    sp = math.sin(phi)
    cp = math.cos(phi)
    tt = math.tan(theta)
    ct = math.cos(theta)
    out[0] = w[0] + sp * tt * w[1] + cp * tt * w[2]
    out[1] = cp * w[1] - sp * w[2]
    out[2] = sp / ct * w[1] + cp / ct * w[2]


@njit(cache=True)
def _pack_euler(phi, theta, psi, rates, p, v, z):
    """SPEC §1 order ``[phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy]`` into ``z``."""
    z[0] = phi
    z[1] = rates[0]
    z[2] = theta
    z[3] = rates[1]
    z[4] = psi
    z[5] = rates[2]
    z[6] = p[2]
    z[7] = v[2]
    z[8] = p[0]
    z[9] = v[0]
    z[10] = p[1]
    z[11] = v[1]


@njit(cache=True)
def euler_state(x, rates, z):
    """The team state ``x`` in the SPEC §1 Euler order into ``z`` (12,) (``rates``: workspace)."""
    nrm = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    w = x[6] / nrm
    qx = x[7] / nrm
    qy = x[8] / nrm
    qz = x[9] / nrm
    phi = math.atan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * qy - qz * qx))))
    psi = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    euler_rates(phi, theta, x[10:13], rates)
    _pack_euler(phi, theta, psi, rates, x[0:3], x[3:6], z)


@njit(cache=True)
def measure(x, r, Rz, pq, vq, Rq, wq, R, t1, t2):
    """What the quadrotor at ``r`` (frame B, from the COM) with yaw rotation ``Rz`` measures:
    its world position ``pq``, velocity ``vq``, rotation ``Rq = R Rz`` and body rates
    ``wq = Rz' w``.  ``R`` (3, 3), ``t1``, ``t2`` (3,) are workspaces."""
    rotation(x[6:10], R)
    w = x[10:13]
    mv3(R, r, t1)
    cross3(w, r, t2)
    for i in range(3):
        pq[i] = x[i] + t1[i]
    mv3(R, t2, t1)
    for i in range(3):
        vq[i] = x[3 + i] + t1[i]
        for j in range(3):
            Rq[i, j] = R[i, 0] * Rz[0, j] + R[i, 1] * Rz[1, j] + R[i, 2] * Rz[2, j]
    for i in range(3):
        wq[i] = Rz[0, i] * w[0] + Rz[1, i] * w[1] + Rz[2, i] * w[2]


@njit(cache=True)
def small_rotation(v, M):
    """``I + sin(a) K + (1 - cos a) K^2`` of the rotation vector ``v`` (``a = |v|``) into ``M``."""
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
    K = ((0.0, -k2, k1), (k2, 0.0, -k0), (-k1, k0, 0.0))
    for i in range(3):
        for j in range(3):
            kk = K[i][0] * K[0][j] + K[i][1] * K[1][j] + K[i][2] * K[2][j]
            M[i, j] = (M[i, j] + sa * K[i][j]) + ca * kk


@njit(cache=True)
def add_noise(pq, vq, Rq, wq, sig, nz, Rs, R, t1):
    """Perturb a measurement: ``sig`` = standard deviations (position, velocity,
    attitude, rate), ``nz`` (4, 3) standard normals; the attitude error is the
    small rotation ``Rq <- Rq exp(sig_att nz[2])``."""
    for j in range(3):
        pq[j] = pq[j] + sig[0] * nz[0, j]
        vq[j] = vq[j] + sig[1] * nz[1, j]
        t1[j] = sig[2] * nz[2, j]
    small_rotation(t1, Rs)
    for i in range(3):
        for j in range(3):
            R[i, j] = Rq[i, 0] * Rs[0, j] + Rq[i, 1] * Rs[1, j] + Rq[i, 2] * Rs[2, j]
    for i in range(3):
        for j in range(3):
            Rq[i, j] = R[i, j]
    for j in range(3):
        wq[j] = wq[j] + sig[3] * nz[3, j]


@njit(cache=True)
def structure_state(pq, vq, Rq, wq, r, Rz, z, R, w, t1, t2, t3):
    """Invert :func:`measure`: the structure's Euler state (SPEC §1 order) into ``z`` as the
    quadrotor reconstructs it (SPEC §2 A2); ``R`` (3, 3), ``w``, ``t1..t3`` (3,) workspaces."""
    for i in range(3):
        for j in range(3):
            R[i, j] = Rq[i, 0] * Rz[j, 0] + Rq[i, 1] * Rz[j, 1] + Rq[i, 2] * Rz[j, 2]
    mv3(Rz, wq, w)
    mv3(R, r, t1)
    cross3(w, r, t2)
    for i in range(3):
        t3[i] = pq[i] - t1[i]  # structure position
    mv3(R, t2, t1)
    for i in range(3):
        t2[i] = vq[i] - t1[i]  # structure velocity
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    euler_rates(phi, theta, w, t1)
    _pack_euler(phi, theta, psi, t1, t3, t2, z)


#: Float workspace entries of :func:`measured_structure`.
SENSE_WORK = 54


@njit(cache=True)
def measured_structure(x, r, Rz, sig, nz, noisy, z, wk):
    """The structure's Euler state as the quadrotor at ``r`` (yaw rotation ``Rz``)
    reconstructs it from its own, optionally noisy (``sig``, ``nz``: :func:`add_noise`),
    measurement, into ``z`` (12,); ``wk`` holds :data:`SENSE_WORK` floats."""
    R = wk[0:9].reshape((3, 3))
    Rq = wk[9:18].reshape((3, 3))
    Rs = wk[18:27].reshape((3, 3))
    pq = wk[27:30]
    vq = wk[30:33]
    wq = wk[33:36]
    t1 = wk[36:39]
    t2 = wk[39:42]
    t3 = wk[42:45]
    w = wk[45:48]
    measure(x, r, Rz, pq, vq, Rq, wq, R, t1, t2)
    if noisy:
        add_noise(pq, vq, Rq, wq, sig, nz, Rs, R, t1)
    structure_state(pq, vq, Rq, wq, r, Rz, z, R, w, t1, t2, t3)


# --------------------------------------------------------- standard plant slots
#: Float workspace entries of the plant slots for ``nb`` bodies (quadrotors + payload).
def plant_work(nb: int) -> int:
    return 48 + 7 * nb


@njit(cache=True)
def plant_derivative(t, x, u, d, xdot, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot,
                     yrot_t, wmax, poff, wk):  # fmt: skip
    """Standard ``derivative`` slot of :class:`~cooplift.plants.quad_team.QuadTeam`
    (``d`` = the world-frame wind velocity)."""
    team_derivative(x, u, d, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wk,
                    xdot)  # fmt: skip


@njit(cache=True)
def plant_actuate(x, u_cmd, u_app, lo, hi, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot,
                  yrot_t, wmax, poff, wk):  # fmt: skip
    """Standard ``actuate`` slot: every rotor speed clipped to ``[0, omega_max]``."""
    for j in range(u_cmd.shape[0]):
        u_app[j] = min(max(u_cmd[j], 0.0), wmax[j])
        lo[j] = 0.0
        hi[j] = wmax[j]


@njit(cache=True)
def plant_task(x, y, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wmax, poff,
               wk):  # fmt: skip
    """Standard ``task`` slot: the payload centre ``p + R poff`` in the world frame."""
    R = wk[0:9].reshape((3, 3))
    rotation(x[6:10], R)
    for j in range(3):
        y[j] = x[j] + (R[j, 0] * poff[0] + R[j, 1] * poff[1] + R[j, 2] * poff[2])


_kernelcache.refresh(globals())
