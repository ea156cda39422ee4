"""Compiled kernels of the quadrotors (models.md §1, §2): rotations, the rigid team's
dynamics, one quadrotor's Euler model and its SDC form, the vehicles' measurement model
and the standard plant slots.

:mod:`cooplift.plants.quad_team` (``team_derivative``, ``rotation_matrix``,
``measure_quadrotor``, ``structure_from_measurement``, ``team_euler_state``, the
:class:`~cooplift.plants.quad_team.QuadTeam` methods), :mod:`cooplift.plants.quadrotor`
(``euler_derivative``) and the controllers (the SDC, the sensing) call these, and the
composed compiled loop calls the ``plant_*`` slots, so the formulas exist once.
``@njit(cache=True)``, no LAPACK.
"""

from __future__ import annotations

import cmath
import math

from numba import njit, types
from numba.extending import overload

from cooplift import _kernelcache

#: [1/s] Gain of the term that drives the quaternion norm back to 1 (no effect on the rotation).
QUAT_GAIN = 1.0


# ---------------------------------------------- real or complex: the complex-step Jacobians
# The dynamics kernels below call these instead of math.sqrt, math.sin, math.cos and abs,
# so that they compile for complex128 states too (cooplift.plants.quad_team.QuadTeam and
# cooplift.plants.quadrotor.Quadrotor differentiate them by a complex step).  On real
# arguments each is the math function itself (the same machine code); on complex ones
# sqrt, sin and cos are the analytic continuations and ``rabs`` is ``z`` or ``-z`` by the
# sign of the real part: |x| for real x, and the derivative of |x| (its sign) carried by the
# imaginary part, as the complex step needs (Martins, Sturdza and Alonso, "The
# complex-step derivative approximation", ACM TOMS 29(3), 2003, section 3.3).
def rsqrt(x):
    """``math.sqrt`` of a real, ``cmath.sqrt`` of a complex number."""
    return cmath.sqrt(x) if isinstance(x, complex) else math.sqrt(x)


def rsin(x):
    """``math.sin`` of a real, ``cmath.sin`` of a complex number."""
    return cmath.sin(x) if isinstance(x, complex) else math.sin(x)


def rcos(x):
    """``math.cos`` of a real, ``cmath.cos`` of a complex number."""
    return cmath.cos(x) if isinstance(x, complex) else math.cos(x)


def rabs(x):
    """``abs`` of a real number; ``z`` or ``-z`` by the sign of the real part of a complex."""
    if isinstance(x, complex):
        return x if x.real >= 0.0 else -x
    return abs(x)


@overload(rsqrt)
def _rsqrt(x):
    if isinstance(x, types.Complex):
        return lambda x: cmath.sqrt(x)
    return lambda x: math.sqrt(x)


@overload(rsin)
def _rsin(x):
    if isinstance(x, types.Complex):
        return lambda x: cmath.sin(x)
    return lambda x: math.sin(x)


@overload(rcos)
def _rcos(x):
    if isinstance(x, types.Complex):
        return lambda x: cmath.cos(x)
    return lambda x: math.cos(x)


@overload(rabs)
def _rabs(x):
    if isinstance(x, types.Complex):
        return lambda x: x if x.real >= 0.0 else -x
    return lambda x: abs(x)


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def mv3(M, v, out):
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]


@njit(cache=True, inline="always")
def cross3(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def team_derivative(
    t, x, om, wind, xd, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wmax, poff, wk
):
    """Rigid-team dynamics into ``xd`` (rotor speeds ``om``, world wind velocity ``wind``):
    :func:`cooplift.plants.quad_team.team_derivative`, and the standard ``derivative``
    slot of :class:`~cooplift.plants.quad_team.QuadTeam`.

    Written on scalars (no workspace views: each costs two reference-count updates,
    and this runs four times per RK4 step); ``wmax``, ``poff``, ``wk`` are the other
    slots' parameters.
    """
    nb = rb.shape[0]
    nq = ang.shape[0]
    nin = om.shape[0]
    qw = x[6]
    qx = x[7]
    qy = x[8]
    qz = x[9]
    w0 = x[10]
    w1 = x[11]
    w2 = x[12]
    qq = qw * qw + qx * qx + qy * qy + qz * qz
    # rotation matrix of the (normalised) quaternion, as :func:`rotation`
    nrm = rsqrt(qq)
    a = qw / nrm
    b = qx / nrm
    c = qy / nrm
    d = qz / nrm
    r00 = 1 - 2 * (c * c + d * d)
    r01 = 2 * (b * c - a * d)
    r02 = 2 * (b * d + a * c)
    r10 = 2 * (b * c + a * d)
    r11 = 1 - 2 * (b * b + d * d)
    r12 = 2 * (c * d - a * b)
    r20 = 2 * (b * d - a * c)
    r21 = 2 * (c * d + a * b)
    r22 = 1 - 2 * (b * b + c * c)
    # wrench of the squared rotor speeds and the rotors' gyroscopic torque
    U0 = 0.0
    U1 = 0.0
    U2 = 0.0
    U3 = 0.0
    gsum = 0.0
    for j in range(nin):
        o2 = om[j] * om[j]
        U0 += Wm[0, j] * o2
        U1 += Wm[1, j] * o2
        U2 += Wm[2, j] * o2
        U3 += Wm[3, j] * o2
    for j in range(nin):
        gsum += gyro[j] * om[j]
    tau0 = U1 + gsum * w1
    tau1 = U2 + gsum * -w0
    tau2 = U3 + gsum * 0.0
    # translational drag on each body's relative airspeed, and its moment
    s00 = r00 * 0.0 + r01 * w2 + r02 * -w1
    s01 = r00 * -w2 + r01 * 0.0 + r02 * w0
    s02 = r00 * w1 + r01 * -w0 + r02 * 0.0
    s10 = r10 * 0.0 + r11 * w2 + r12 * -w1
    s11 = r10 * -w2 + r11 * 0.0 + r12 * w0
    s12 = r10 * w1 + r11 * -w0 + r12 * 0.0
    s20 = r20 * 0.0 + r21 * w2 + r22 * -w1
    s21 = r20 * -w2 + r21 * 0.0 + r22 * w0
    s22 = r20 * w1 + r21 * -w0 + r22 * 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    sf0 = 0.0
    sf1 = 0.0
    sf2 = 0.0
    for k in range(nb):
        b0 = rb[k, 0]
        b1 = rb[k, 1]
        b2 = rb[k, 2]
        fb0 = kft[k, 0] * (wind[0] - (x[3] + (b0 * s00 + b1 * s01 + b2 * s02)))
        fb1 = kft[k, 1] * (wind[1] - (x[4] + (b0 * s10 + b1 * s11 + b2 * s12)))
        fb2 = kft[k, 2] * (wind[2] - (x[5] + (b0 * s20 + b1 * s21 + b2 * s22)))
        f0 = fb0 * r00 + fb1 * r10 + fb2 * r20
        f1 = fb0 * r01 + fb1 * r11 + fb2 * r21
        f2 = fb0 * r02 + fb1 * r12 + fb2 * r22
        tx += b1 * f2 - b2 * f1
        ty += b2 * f0 - b0 * f2
        tz += b0 * f1 - b1 * f0
        sf0 += fb0
        sf1 += fb1
        sf2 += fb2
    tau0 += tx
    tau1 += ty
    tau2 += tz
    # rotational drag of each quadrotor in its own frame
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    for k in range(nq):
        for j in range(3):
            wqj = yrot_t[k, j, 0] * w0 + yrot_t[k, j, 1] * w1 + yrot_t[k, j, 2] * w2
            dj = ang[k, j] * wqj * rabs(wqj)
            m0 += yrot[k, 0, j] * dj
            m1 += yrot[k, 1, j] * dj
            m2 += yrot[k, 2, j] * dj
    tau0 -= m0
    tau1 -= m1
    tau2 -= m2
    # I dw/dt = tau - w x I w
    i0 = Ic[0, 0] * w0 + Ic[0, 1] * w1 + Ic[0, 2] * w2
    i1 = Ic[1, 0] * w0 + Ic[1, 1] * w1 + Ic[1, 2] * w2
    i2 = Ic[2, 0] * w0 + Ic[2, 1] * w1 + Ic[2, 2] * w2
    e0 = tau0 - (w1 * i2 - w2 * i1)
    e1 = tau1 - (w2 * i0 - w0 * i2)
    e2 = tau2 - (w0 * i1 - w1 * i0)
    for i in range(3):
        xd[10 + i] = Iinv[i, 0] * e0 + Iinv[i, 1] * e1 + Iinv[i, 2] * e2
    xd[3] = (r02 * U0 + sf0) / mass
    xd[4] = (r12 * U0 + sf1) / mass
    xd[5] = (r22 * U0 + sf2) / mass
    xd[5] -= grav
    gq = QUAT_GAIN * (1.0 - qq)
    xd[6] = 0.5 * (-qx * w0 - qy * w1 - qz * w2) + gq * qw
    xd[7] = 0.5 * (qw * w0 + qy * w2 - qz * w1) + gq * qx
    xd[8] = 0.5 * (qw * w1 + qz * w0 - qx * w2) + gq * qy
    xd[9] = 0.5 * (qw * w2 + qx * w1 - qy * w0) + gq * qz
    xd[0] = x[3]
    xd[1] = x[4]
    xd[2] = x[5]


@njit(cache=True, inline="always")
def euler_rates(phi, theta, w, out):
    """``E(phi, theta) @ w`` (ZYX Euler-angle rates of the body rates ``w``) into ``out``."""
    sp = math.sin(phi)
    cp = math.cos(phi)
    tt = math.tan(theta)
    ct = math.cos(theta)
    out[0] = w[0] + sp * tt * w[1] + cp * tt * w[2]
    out[1] = cp * w[1] - sp * w[2]
    out[2] = sp / ct * w[1] + cp / ct * w[2]


# ------------------------------------------------ one quadrotor: the models.md §1 Euler model
@njit(cache=True, inline="always")
def omega_bar(w):
    """The gyroscopic speed ``w1 - w2 + w3 - w4`` of one vehicle's rotor speeds ``w`` (4,)
    [rad/s] (rotors 1 and 3 spin about ``-z_b``, :mod:`cooplift.plants.quadrotor`)."""
    return w[0] - w[1] + w[2] - w[3]


@njit(cache=True, inline="always")
def euler_sdc(xr, Ix, Iy, Iz, ka_x, ka_y, ka_z, jr, omega_bar, A, B):
    """models.md §1 rotational dynamics in SDC form, ``d/dt xr = A_r(xr) xr + B_r tau``, of
    ``xr = [phi, dphi, theta, dtheta, psi, dpsi]`` into ``A`` (6, 6), ``B`` (6, 3).

    ``Ix, Iy, Iz`` [kg m^2], ``ka_*`` the rotational drag K_fa [N m s], ``jr`` one rotor's
    inertia [kg m^2] and ``omega_bar`` the gyroscopic speed ``w1 - w2 + w3 - w4`` [rad/s]
    (for a team: ``sum_q J_r Omega_bar_q / J_r``).  Drag enters as ``-K_fa |rate| / I``,
    the gyroscopic sign as derived in :mod:`cooplift.plants.quadrotor`.  The plant
    (:func:`euler_derivative`) evaluates it with its true parameters and rotor speeds, a
    controller (:func:`cooplift.controllers._quad_kernels.law_sdc`) with its nominal model
    and estimated ``omega_bar``.
    """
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
    A[1, 1] = -ka_x / Ix * rabs(dph)
    A[1, 3] = (Iy - Iz) / Ix * dps + jr / Ix * omega_bar
    A[3, 1] = (Iz - Ix) / Iy * dps - jr / Iy * omega_bar
    A[3, 3] = -ka_y / Iy * rabs(dth)
    A[5, 1] = (Ix - Iy) / Iz * dth
    A[5, 5] = -ka_z / Iz * rabs(dps)
    B[1, 0] = 1.0 / Ix
    B[3, 1] = 1.0 / Iy
    B[5, 2] = 1.0 / Iz


@njit(cache=True)
def euler_derivative(x, om, wind, xd, mass, grav, inertia, ka, kt, jr, gamma, A, B):
    """models.md §1 model of one quadrotor: ``d/dt x`` of the 12-vector ``x`` into ``xd``.

    ``om`` the applied rotor speeds (4,) [rad/s], ``wind`` the world wind velocity (3,)
    [m/s]; ``inertia``, ``ka`` (K_fa), ``kt`` (K_ft) (3,) each, ``gamma`` the rotor
    mapping (4, 4).  The rotational rows are :func:`euler_sdc` times the state plus
    ``B_r tau``; translation: thrust along the body ``z`` axis, drag on the relative
    airspeed, gravity.  ``A`` (6, 6), ``B`` (6, 3) are workspaces.
    """
    U0 = 0.0
    U1 = 0.0
    U2 = 0.0
    U3 = 0.0
    for j in range(4):
        o2 = om[j] * om[j]
        U0 += gamma[0, j] * o2
        U1 += gamma[1, j] * o2
        U2 += gamma[2, j] * o2
        U3 += gamma[3, j] * o2
    ob = omega_bar(om)
    euler_sdc(x[0:6], inertia[0], inertia[1], inertia[2], ka[0], ka[1], ka[2], jr, ob, A, B)
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += A[i, j] * x[j]
        xd[i] = acc + (B[i, 0] * U1 + B[i, 1] * U2 + B[i, 2] * U3)
    cph = rcos(x[0])
    sph = rsin(x[0])
    cth = rcos(x[2])
    sth = rsin(x[2])
    cps = rcos(x[4])
    sps = rsin(x[4])
    ux = cph * sth * cps + sph * sps
    uy = cph * sth * sps - sph * cps
    xd[6] = x[7]
    xd[7] = kt[2] / mass * (wind[2] - x[7]) - grav + cph * cth / mass * U0
    xd[8] = x[9]
    xd[9] = kt[0] / mass * (wind[0] - x[9]) + ux / mass * U0
    xd[10] = x[11]
    xd[11] = kt[1] / mass * (wind[1] - x[11]) + uy / mass * U0


@njit(cache=True, inline="always")
def _pack_euler(phi, theta, psi, rates, p, v, z):
    """The models.md §1 order ``[phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy]``
    into ``z``."""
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


@njit(cache=True, inline="always")
def euler_angles(q):
    """ZYX Euler angles ``(phi, theta, psi)`` [rad] of the (not necessarily unit)
    quaternion ``q = (w, x, y, z)``, ``R = R_z(psi) R_y(theta) R_x(phi)``."""
    nrm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w = q[0] / nrm
    qx = q[1] / nrm
    qy = q[2] / nrm
    qz = q[3] / nrm
    phi = math.atan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * qy - qz * qx))))
    psi = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return phi, theta, psi


@njit(cache=True, inline="always")
def euler_state(x, rates, z):
    """The team state ``x`` in the models.md §1 Euler order into ``z`` (12,)
    (``rates``: workspace)."""
    phi, theta, psi = euler_angles(x[6:10])
    euler_rates(phi, theta, x[10:13], rates)
    _pack_euler(phi, theta, psi, rates, x[0:3], x[3:6], z)


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def structure_state(pq, vq, Rq, wq, r, Rz, z, R, w, t1, t2, t3):
    """Invert :func:`measure`: the structure's Euler state (models.md §1 order) into ``z`` as the
    quadrotor reconstructs it (models.md §2 A2); ``R`` (3, 3), ``w``, ``t1..t3`` (3,) workspaces."""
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


#: Float workspace entries of :func:`measured_structure` (and its (3, 3, 3) matrices).
SENSE_WORK = 27


@njit(cache=True, inline="always")
def measured_structure(x, r, Rz, sig, nz, noisy, z, wk, w33):
    """The structure's Euler state as the quadrotor at ``r`` (yaw rotation ``Rz``)
    reconstructs it from its own, optionally noisy (``sig``, ``nz``: :func:`add_noise`),
    measurement, into ``z`` (12,); ``wk`` holds :data:`SENSE_WORK` floats, ``w33``
    three (3, 3) matrices."""
    R = w33[0]
    Rq = w33[1]
    Rs = w33[2]
    pq = wk[0:3]
    vq = wk[3:6]
    wq = wk[6:9]
    t1 = wk[9:12]
    t2 = wk[12:15]
    t3 = wk[15:18]
    w = wk[18:21]
    measure(x, r, Rz, pq, vq, Rq, wq, R, t1, t2)
    if noisy:
        add_noise(pq, vq, Rq, wq, sig, nz, Rs, R, t1)
    structure_state(pq, vq, Rq, wq, r, Rz, z, R, w, t1, t2, t3)


# --------------------------------------------------------- standard plant slots
@njit(cache=True, inline="always")
def plant_actuate(
    x,
    u_cmd,
    u_app,
    lo,
    hi,
    mass,
    grav,
    Ic,
    Iinv,
    Wm,
    gyro,
    rb,
    kft,
    ang,
    yrot,
    yrot_t,
    wmax,
    poff,
    wk,
):
    """Standard ``actuate`` slot: every rotor speed clipped to ``[0, omega_max]``."""
    for j in range(u_cmd.shape[0]):
        u_app[j] = min(max(u_cmd[j], 0.0), wmax[j])
        lo[j] = 0.0
        hi[j] = wmax[j]


@njit(cache=True, inline="always")
def plant_task(x, y, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wmax, poff, wk):
    """Standard ``task`` slot: the payload centre ``p + R poff`` in the world frame
    (``wk``: the (3, 3) workspace of the plant slots)."""
    rotation(x[6:10], wk)
    for j in range(3):
        y[j] = x[j] + (wk[j, 0] * poff[0] + wk[j, 1] * poff[1] + wk[j, 2] * poff[2])


# ------------------------------------------------ separate quadrotors (QuadSwarm slots)
@njit(cache=True, inline="always")
def swarm_derivative(t, x, u, d, xd, mass, grav, inertia, ka, kt, jr, gamma, wmax, A, B):
    """Standard ``derivative`` slot of ``n`` separate quadrotors
    (:class:`~cooplift.plants.quadrotor.QuadSwarm`): vehicle ``k``'s :func:`euler_derivative`
    on ``x[12 k : 12 k + 12]`` with its rotor speeds ``u[4 k : 4 k + 4]``, all in the one
    wind ``d``; per-vehicle parameters stacked (``mass`` (n,), ``inertia`` (n, 3), ...)."""
    for k in range(mass.shape[0]):
        euler_derivative(
            x[12 * k : 12 * k + 12],
            u[4 * k : 4 * k + 4],
            d,
            xd[12 * k : 12 * k + 12],
            mass[k],
            grav[k],
            inertia[k],
            ka[k],
            kt[k],
            jr[k],
            gamma[k],
            A,
            B,
        )


@njit(cache=True, inline="always")
def swarm_actuate(x, u_cmd, u_app, lo, hi, mass, grav, inertia, ka, kt, jr, gamma, wmax, A, B):
    """Standard ``actuate`` slot: every rotor speed clipped to ``[0, omega_max]``."""
    for j in range(u_cmd.shape[0]):
        u_app[j] = min(max(u_cmd[j], 0.0), wmax[j])
        lo[j] = 0.0
        hi[j] = wmax[j]


@njit(cache=True, inline="always")
def swarm_task(x, y, mass, grav, inertia, ka, kt, jr, gamma, wmax, A, B):
    """Standard ``task`` slot: the stacked vehicle positions ``(x, y, z)``."""
    for k in range(mass.shape[0]):
        y[3 * k] = x[12 * k + 8]
        y[3 * k + 1] = x[12 * k + 10]
        y[3 * k + 2] = x[12 * k + 6]


# --------------------------------------------------- ground contact (Paper A's mission)
#: Record of the ground: stiffness k, damping c, friction mu, tangential damping c_t and
#: height per support point (:class:`~cooplift.plants.quad_mission.GroundContact`).
G_K, G_C, G_MU, G_CT, G_H = 0, 1, 2, 3, 4
GROUND_SIZE = 5


@njit(cache=True, inline="always")
def contact_wrench(x, pts, gnd, f, tau, R, wk):
    """The ground's wrench on a rigid body with state ``x`` (13: p, v, q, w) and support
    points ``pts`` (k, 3, body frame from its reference point): world force into ``f``,
    torque about the reference point in the body frame into ``tau``; returns the total
    normal force [N].  Each point below the ground (penetration ``d > 0``) pushes with
    ``max(0, k d - c dz)`` and a regularised Coulomb friction ``-min(c_t |v_t|, mu f_n)
    v_t / |v_t|`` (:mod:`cooplift.plants.quad_mission`); ``R`` (3, 3), ``wk`` (3, 3) are
    workspaces (rows: the point's lever arm, its velocity, the world torque)."""
    rotation(x[6:10], R)
    for j in range(3):
        f[j] = 0.0
        wk[2, j] = 0.0
    normal = 0.0
    w0 = x[10]
    w1 = x[11]
    w2 = x[12]
    for i in range(pts.shape[0]):
        p0 = pts[i, 0]
        p1 = pts[i, 1]
        p2 = pts[i, 2]
        for j in range(3):
            wk[0, j] = R[j, 0] * p0 + R[j, 1] * p1 + R[j, 2] * p2
        pen = gnd[G_H] - (x[2] + wk[0, 2])
        if pen <= 0.0:
            continue
        c0 = w1 * p2 - w2 * p1
        c1 = w2 * p0 - w0 * p2
        c2 = w0 * p1 - w1 * p0
        for j in range(3):
            wk[1, j] = x[3 + j] + (R[j, 0] * c0 + R[j, 1] * c1 + R[j, 2] * c2)
        fn = max(0.0, gnd[G_K] * pen - gnd[G_C] * wk[1, 2])
        speed = math.hypot(wk[1, 0], wk[1, 1])
        fx = 0.0
        fy = 0.0
        if speed > 0.0:
            mag = min(gnd[G_CT] * speed, gnd[G_MU] * fn)
            fx = -mag * wk[1, 0] / speed
            fy = -mag * wk[1, 1] / speed
        f[0] += fx
        f[1] += fy
        f[2] += fn
        wk[2, 0] += wk[0, 1] * fn - wk[0, 2] * fy
        wk[2, 1] += wk[0, 2] * fx - wk[0, 0] * fn
        wk[2, 2] += wk[0, 0] * fy - wk[0, 1] * fx
        normal += fn
    for j in range(3):
        tau[j] = R[0, j] * wk[2, 0] + R[1, j] * wk[2, 1] + R[2, j] * wk[2, 2]
    return normal


@njit(cache=True, inline="always")
def add_contact(x, xd, mass, Iinv, pts, gnd, cw):
    """Add the ground's wrench (:func:`contact_wrench`) to the rigid-body derivative ``xd``
    of ``x`` (body of ``mass``, inverse inertia ``Iinv``); returns the normal force.
    ``cw`` (4, 3, 3) is the workspace (force and torque in its first two rows)."""
    f = cw[0, 0]
    tau = cw[0, 1]
    normal = contact_wrench(x, pts, gnd, f, tau, cw[1], cw[2])
    if normal > 0.0:
        for j in range(3):
            xd[3 + j] = xd[3 + j] + f[j] / mass
        for j in range(3):
            xd[10 + j] = xd[10 + j] + (
                Iinv[j, 0] * tau[0] + Iinv[j, 1] * tau[1] + Iinv[j, 2] * tau[2]
            )
    return normal


@njit(cache=True, inline="always")
def grounded_derivative(
    t,
    x,
    om,
    wind,
    xd,
    mass,
    grav,
    Ic,
    Iinv,
    Wm,
    gyro,
    rb,
    kft,
    ang,
    yrot,
    yrot_t,
    wmax,
    poff,
    pts,
    gnd,
    wk,
    cw,
):
    """Standard ``derivative`` slot of the grasped team on the ground
    (:class:`~cooplift.plants.quad_mission.GroundedTeam`): :func:`team_derivative` plus the
    ground's wrench at the support points ``pts`` (from the composite centre of mass)."""
    team_derivative(
        t,
        x,
        om,
        wind,
        xd,
        mass,
        grav,
        Ic,
        Iinv,
        Wm,
        gyro,
        rb,
        kft,
        ang,
        yrot,
        yrot_t,
        wmax,
        poff,
        wk,
    )
    add_contact(x, xd, mass, Iinv, pts, gnd, cw)


@njit(cache=True, inline="always")
def grounded_actuate(
    x,
    u_cmd,
    u_app,
    lo,
    hi,
    mass,
    grav,
    Ic,
    Iinv,
    Wm,
    gyro,
    rb,
    kft,
    ang,
    yrot,
    yrot_t,
    wmax,
    poff,
    pts,
    gnd,
    wk,
    cw,
):
    """Standard ``actuate`` slot of the grounded team (the team's, :func:`plant_actuate`)."""
    plant_actuate(
        x,
        u_cmd,
        u_app,
        lo,
        hi,
        mass,
        grav,
        Ic,
        Iinv,
        Wm,
        gyro,
        rb,
        kft,
        ang,
        yrot,
        yrot_t,
        wmax,
        poff,
        wk,
    )


@njit(cache=True, inline="always")
def grounded_task(
    x, y, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wmax, poff, pts, gnd, wk, cw
):
    """Standard ``task`` slot of the grounded team (the team's, :func:`plant_task`)."""
    plant_task(x, y, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, wmax, poff, wk)


@njit(cache=True, inline="always")
def grounded_monitor(
    t,
    x,
    out,
    mass,
    grav,
    Ic,
    Iinv,
    Wm,
    gyro,
    rb,
    kft,
    ang,
    yrot,
    yrot_t,
    wmax,
    poff,
    pts,
    gnd,
    wk,
    cw,
):
    """``monitor`` slot: the ground's normal force on the payload [N] into ``out[0]``."""
    out[0] = contact_wrench(x, pts, gnd, cw[0, 0], cw[0, 1], cw[1], cw[2])


@njit(cache=True)  # not inlined: numba inlines no call of more than 30 arguments
def free_derivative(
    t,
    x,
    u,
    d,
    xd,
    mass,
    grav,
    inertia,
    ka,
    kt,
    jr,
    gamma,
    wmax,
    pm,
    pg,
    pI,
    pIinv,
    pWm,
    pgyro,
    prb,
    pkft,
    pang,
    pyrot,
    pyrot_t,
    poff,
    pts,
    gnd,
    A,
    B,
    om0,
    wk,
    cw,
):
    """Standard ``derivative`` slot of the free vehicles and the payload on the ground
    (:class:`~cooplift.plants.quad_mission.FreeFlight`): :func:`swarm_derivative` on the
    ``12 n`` vehicle states, then the payload's rotor-less :func:`team_derivative` (its
    constants ``pm .. poff``) plus the ground's wrench on its last 13."""
    nq = 12 * mass.shape[0]
    swarm_derivative(t, x, u, d, xd, mass, grav, inertia, ka, kt, jr, gamma, wmax, A, B)
    xp = x[nq:]
    xdp = xd[nq:]
    team_derivative(
        t,
        xp,
        om0,
        d,
        xdp,
        pm,
        pg,
        pI,
        pIinv,
        pWm,
        pgyro,
        prb,
        pkft,
        pang,
        pyrot,
        pyrot_t,
        poff,
        poff,
        wk,
    )
    add_contact(xp, xdp, pm, pIinv, pts, gnd, cw)


@njit(cache=True)  # not inlined: numba inlines no call of more than 30 arguments
def free_actuate(
    x,
    u_cmd,
    u_app,
    lo,
    hi,
    mass,
    grav,
    inertia,
    ka,
    kt,
    jr,
    gamma,
    wmax,
    pm,
    pg,
    pI,
    pIinv,
    pWm,
    pgyro,
    prb,
    pkft,
    pang,
    pyrot,
    pyrot_t,
    poff,
    pts,
    gnd,
    A,
    B,
    om0,
    wk,
    cw,
):
    """Standard ``actuate`` slot of the free flight (the vehicles', :func:`swarm_actuate`)."""
    swarm_actuate(x, u_cmd, u_app, lo, hi, mass, grav, inertia, ka, kt, jr, gamma, wmax, A, B)


@njit(cache=True)  # not inlined: numba inlines no call of more than 30 arguments
def free_task(
    x,
    y,
    mass,
    grav,
    inertia,
    ka,
    kt,
    jr,
    gamma,
    wmax,
    pm,
    pg,
    pI,
    pIinv,
    pWm,
    pgyro,
    prb,
    pkft,
    pang,
    pyrot,
    pyrot_t,
    poff,
    pts,
    gnd,
    A,
    B,
    om0,
    wk,
    cw,
):
    """Standard ``task`` slot: the vehicles' positions (3 n), then the payload centre (3)."""
    n = mass.shape[0]
    swarm_task(x, y, mass, grav, inertia, ka, kt, jr, gamma, wmax, A, B)
    for j in range(3):
        y[3 * n + j] = x[12 * n + j]


@njit(cache=True)  # not inlined: numba inlines no call of more than 30 arguments
def free_monitor(
    t,
    x,
    out,
    mass,
    grav,
    inertia,
    ka,
    kt,
    jr,
    gamma,
    wmax,
    pm,
    pg,
    pI,
    pIinv,
    pWm,
    pgyro,
    prb,
    pkft,
    pang,
    pyrot,
    pyrot_t,
    poff,
    pts,
    gnd,
    A,
    B,
    om0,
    wk,
    cw,
):
    """``monitor`` slot: the ground's normal force on the payload [N] into ``out[0]``."""
    out[0] = contact_wrench(x[12 * mass.shape[0] :], pts, gnd, cw[0, 0], cw[0, 1], cw[1], cw[2])


@njit(cache=True)
def release_rows(X, rq, Rzq, pc, eye, out, wk, w33):
    """The release map of every team state ``X[i]`` (13) into the free layout ``out[i]``
    (12 n + 13, :func:`cooplift.plants.quad_mission.release_state`): vehicle ``k`` at
    ``rq[k]`` (from the composite centre of mass) with yaw rotation ``Rzq[k]`` gets the
    models.md §1 state of what it measures (:func:`measure`, :func:`structure_state` with a
    zero offset), the payload centre (``pc``, from the centre of mass) its point's
    position and velocity, the team's normalised quaternion and body rates.  ``eye`` is
    the identity (3, 3); ``wk`` (8, 3), ``w33`` (2, 3, 3) are workspaces."""
    n = rq.shape[0]
    pq, vq, wq, t1, t2, t3, w, zero = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7]
    Rq, R = w33[0], w33[1]
    for j in range(3):
        zero[j] = 0.0
    for i in range(X.shape[0]):
        x = X[i]
        o = out[i]
        for k in range(n):
            measure(x, rq[k], Rzq[k], pq, vq, Rq, wq, R, t1, t2)
            structure_state(pq, vq, Rq, wq, zero, eye, o[12 * k : 12 * k + 12], R, w, t1, t2, t3)
        measure(x, pc, eye, pq, vq, Rq, wq, R, t1, t2)
        b = 12 * n
        q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
        nrm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        for j in range(3):
            o[b + j] = pq[j]
            o[b + 3 + j] = vq[j]
            o[b + 10 + j] = x[10 + j]
        for j in range(4):
            o[b + 6 + j] = x[6 + j] / nrm


_kernelcache.refresh(globals())
