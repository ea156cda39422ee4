"""Compiled building blocks of the quadrotor-team closed loop.

Each function mirrors one piece of the reference Python path (same formulas,
same order of operations where it matters), so that
:mod:`cooplift.sim.compiled.quad_team` reproduces :func:`cooplift.sim.simulate`
to rounding:

- :func:`rotation` <- :func:`cooplift.plants.quad_team.rotation_matrix`;
- :func:`team_derivative` <- :func:`cooplift.plants.quad_team.team_derivative`;
- :func:`measured_structure` <- ``measure_quadrotor``, the optional sensor
  noise of ``DecentralisedTeamController`` (draws supplied by the caller) and
  ``structure_from_measurement`` (SPEC §2 A2);
- :func:`euler_state` <- :func:`cooplift.plants.quad_team.team_euler_state`
  (the centralised baseline);
- :func:`trajectory_eval` <- :class:`~cooplift.trajectories.spatial.Spiral`,
  :class:`~cooplift.trajectories.spatial.QuinticPose`,
  :class:`~cooplift.trajectories.spatial.HoldPose`;
- :func:`wind_eval` <- :class:`~cooplift.disturbances.ConstantWind`,
  :class:`~cooplift.disturbances.DiscreteGust`, and
  :class:`~cooplift.disturbances.DrydenTurbulence` read from its pre-drawn
  sample table (alone or summed with the others);
- :func:`rotational_sdc` <- :func:`cooplift.controllers.quad_sdre.rotational_sdc`.

All are ``@njit(cache=True)`` and call no LAPACK.
"""

from __future__ import annotations

import math

from numba import njit

# trajectory codes (first entry of the ``traj`` vector)
TRAJ_SPIRAL = 0.0
TRAJ_QUINTIC = 1.0
TRAJ_HOLD = 2.0
TRAJ_SIZE = 12

# wind vector layout: [base type, v0, v1, v2, t0, T_g, t1, turbulence, dryden dt]
WIND_NONE = 0.0
WIND_CONSTANT = 1.0
WIND_GUST = 2.0
WIND_SIZE = 9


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
def _mv3(M, v, out):
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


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
def trajectory_eval(traj, t, pos, vel, acc):
    """Pose reference ``(x, y, z, psi)``, its rate and acceleration at ``t``.

    ``traj``: ``[TRAJ_SPIRAL, r, w, z0, climb, cx, cy, yaw]``,
    ``[TRAJ_QUINTIC, T, t0, start(4), goal(4)]`` or ``[TRAJ_HOLD, pose(4)]``.
    """
    kind = traj[0]
    if kind == TRAJ_SPIRAL:
        r = traj[1]
        w = traj[2]
        c = math.cos(w * t)
        s = math.sin(w * t)
        pos[0] = traj[5] + r * c
        pos[1] = traj[6] + r * s
        pos[2] = traj[3] + traj[4] * t
        pos[3] = traj[7]
        vel[0] = -r * w * s
        vel[1] = r * w * c
        vel[2] = traj[4]
        vel[3] = 0.0
        acc[0] = -r * w * w * c
        acc[1] = -r * w * w * s
        acc[2] = 0.0
        acc[3] = 0.0
    elif kind == TRAJ_QUINTIC:
        T = traj[1]
        tau = (t - traj[2]) / T
        if tau <= 0.0:
            s = 0.0
            ds = 0.0
            dds = 0.0
        elif tau >= 1.0:
            s = 1.0
            ds = 0.0
            dds = 0.0
        else:
            t2 = tau * tau
            t3 = math.pow(tau, 3.0)
            s = 10 * t3 - 15 * t3 * tau + 6 * t3 * t2
            ds = 30 * t2 - 60 * t3 + 30 * t2 * t2
            dds = 60 * tau - 180 * t2 + 120 * t3
        T2 = math.pow(T, 2.0)
        for j in range(4):
            d = traj[7 + j] - traj[3 + j]
            pos[j] = traj[3 + j] + s * d
            vel[j] = ds / T * d
            acc[j] = dds / T2 * d
    else:
        for j in range(4):
            pos[j] = traj[1 + j]
            vel[j] = 0.0
            acc[j] = 0.0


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
        t0 = wind[4]
        tg = wind[5]
        t1 = wind[6]
        if t <= t0 or t >= t1 + tg:
            prof = 0.0
        elif t < t0 + tg:
            prof = 0.5 * (1.0 - math.cos(math.pi * (t - t0) / tg))
        elif t <= t1:
            prof = 1.0
        else:
            prof = 0.5 * (1.0 + math.cos(math.pi * (t - t1) / tg))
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


@njit(cache=True)
def rotational_sdc(xr, lp, omega_bar, A, B):
    """SPEC §3 ``(A_r, B_r)`` into ``A`` (6, 6), ``B`` (6, 3).

    ``lp[4:11]`` = ``(I_x, I_y, I_z, K_fa x, y, z, J_r)`` of the nominal model.
    """
    Ix = lp[4]
    Iy = lp[5]
    Iz = lp[6]
    jr = lp[10]
    dph = xr[1]
    dth = xr[3]
    dps = xr[5]
    for i in range(6):
        for j in range(6):
            A[i, j] = 0.0
        for j in range(3):
            B[i, j] = 0.0
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[4, 5] = 1.0
    A[1, 1] = -lp[7] / Ix * abs(dph)
    A[1, 3] = (Iy - Iz) / Ix * dps + jr / Ix * omega_bar
    A[3, 1] = (Iz - Ix) / Iy * dps - jr / Iy * omega_bar
    A[3, 3] = -lp[8] / Iy * abs(dth)
    A[5, 1] = (Ix - Iy) / Iz * dth
    A[5, 5] = -lp[9] / Iz * abs(dps)
    B[1, 0] = 1.0 / Ix
    B[3, 1] = 1.0 / Iy
    B[5, 2] = 1.0 / Iz


@njit(cache=True)
def team_derivative(
    x, om, wind, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wk, xd
):
    """Rigid-team dynamics (see :func:`cooplift.plants.quad_team.team_derivative`) into ``xd``.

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
    _mv3(Ic, w, Iw)
    _cross(w, Iw, cr)
    for i in range(3):
        tmp[i] = tau[i] - cr[i]
    _mv3(Iinv, tmp, xd[10:13])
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
    gq = 1.0 * (1.0 - qq)
    xd[6] = 0.5 * (-qx * w0 - qy * w1 - qz * w2) + gq * qw
    xd[7] = 0.5 * (qw * w0 + qy * w2 - qz * w1) + gq * qx
    xd[8] = 0.5 * (qw * w1 + qz * w0 - qx * w2) + gq * qy
    xd[9] = 0.5 * (qw * w2 + qx * w1 - qy * w0) + gq * qz
    xd[0] = x[3]
    xd[1] = x[4]
    xd[2] = x[5]


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
