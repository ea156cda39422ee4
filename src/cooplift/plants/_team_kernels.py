"""Compiled closed-chain dynamics of N arms rigidly grasping one object (``arm_team``).

State (packed here and in :mod:`cooplift.plants.arm_team`, nowhere else)::

    x = [q (n), p_o (3), quat_o (4: w, x, y, z), qd (n), v_o (3), w_o (3)]

``q``, ``qd`` the joints of every arm (arm after arm), ``p_o`` the object's centre
of mass in the world, ``quat_o`` its orientation, ``v_o`` and ``w_o`` its velocity
and angular velocity in world axes.  ``nx = 2 n + 13``.

Each grasp makes arm ``k``'s tip frame equal to the object's frame times the grasp
placement ``(gR_k, gp_k)`` (in the object's frame, from its centre of mass).  In
world axes, with ``r_k = R_o gp_k``, ``nu = (v_o, w_o)`` and
``A_k = [[I, -[r_k]x], [0, I]]``, the tip twist equals ``A_k nu``.  The equations
(the Lagrange multipliers ``lam_k`` are the wrench the object applies to tip ``k``,
force and moment at the tip, world axes)::

    M(q) qdd = tau - h(q, qd) - b(qd) + sum_k J_k^T lam_k
    M_o nudot = w_o(nu) - sum_k A_k^T lam_k,   M_o = diag(m I, R_o I_o R_o^T)
    J_k qdd - A_k nudot = gamma_k

``w_o = (m g, -w_o x I_w w_o)``; ``gamma_k = -Jdot_k qd + (w_o x (w_o x r_k), 0)
- 2 alpha edot_k - alpha^2 e_k`` holds the constraint at the acceleration level with
Baumgarte stabilisation (critically damped, rate ``alpha`` [1/s]) of the pose error
``e_k`` (tip position minus grasp position; half the vee of the skew part of
``R_tip R_grasp^T``) and its rate ``edot_k``.  With ``qdd`` eliminated, the
multipliers and the object's acceleration solve ``[[J M^-1 J^T, -A], [A^T, M_o]]
[lam; nudot] = [gamma - J M^-1 f; w_o]`` (``f`` the joint forces; LU with partial
pivoting), regular while every arm's tip Jacobian has full row rank, also for a
massless object.  The quaternion's norm is held by ``quatdot += kq (1 - |quat|^2) quat``.

Joint friction ``b(qd) = damping qd + coulomb tanh(qd / eps)`` (smoothed Coulomb).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.plants._chain_kernels import (
    cholesky_apply,
    cholesky_factor,
    crba,
    frame_bias_from_pass,
    frame_from_joint,
    jacobian_from_placements,
    joint_placements,
    lu_solve,
    mm,
    mmt,
    mv,
    rnea,
    rnea_pass,
)
from cooplift.plants._quad_kernels import rotation as quat_to_matrix  # one definition

#: Columns of the per-joint friction array: viscous [N m s/rad], Coulomb [N m], eps [rad/s].
FRICTION_COLS = 3


@njit(cache=True)
def joint_friction(fric, qd, out):
    """``b(qd)``: viscous plus smoothed Coulomb friction of every joint, into ``out``."""
    for i in range(qd.shape[0]):
        out[i] = fric[i, 0] * qd[i]
        if fric[i, 1] != 0.0:
            out[i] += fric[i, 1] * math.tanh(qd[i] / fric[i, 2])


@njit(cache=True)
def grasp_errors(topo, body, tips, tipR, tipp, gR, gp, x, Rw, pw, err):
    """Pose error of every grasp into ``err`` (N, 6): tip minus grasp position [m] and the
    rotation error vector [rad] (half the vee of the skew part of ``R_tip R_grasp^T``).

    ``Rw``, ``pw`` (n, 3, 3), (n, 3) receive the joints' world placements."""
    n = topo.shape[0]
    q = x[0:n]
    joint_placements(topo, body, q, Rw, pw)
    Ro = np.empty((3, 3))
    quat_to_matrix(x[n + 3 : n + 7], Ro)
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    Rd = np.empty((3, 3))
    pd = np.empty(3)
    E = np.empty((3, 3))
    for k in range(tips.shape[0]):
        frame_from_joint(Rw[tips[k]], pw[tips[k]], tipR[k], tipp[k], Rt, pt)
        mm(Ro, gR[k], Rd)
        mv(Ro, gp[k], pd)
        for r in range(3):
            err[k, r] = pt[r] - (x[n + r] + pd[r])
        mmt(Rt, Rd, E)
        err[k, 3] = 0.5 * (E[2, 1] - E[1, 2])
        err[k, 4] = 0.5 * (E[0, 2] - E[2, 0])
        err[k, 5] = 0.5 * (E[1, 0] - E[0, 1])


@njit(cache=True)
def team_derivative(topo, body, tips, tipR, tipp, gR, gp, obj, gvec, fric, stab, x, tau, xdot, lam):
    """State derivative of the closed chain into ``xdot`` and the grasp wrenches into ``lam``
    (6 N).  ``obj = (mass [kg], I_o (9) [kg m^2] about the centre of mass, object axes)``,
    ``stab = (alpha [1/s], kq [1/s])``.  Returns ``False`` when the constraint system is
    singular (an arm at a singular configuration) or M is not positive definite."""
    n = topo.shape[0]
    N = tips.shape[0]
    m6 = 6 * N
    q = x[0:n]
    qd = x[n + 7 : 2 * n + 7]
    vo = x[2 * n + 7 : 2 * n + 10]
    wo = x[2 * n + 10 : 2 * n + 13]
    quat = x[n + 3 : n + 7]
    Ro = np.empty((3, 3))
    quat_to_matrix(quat, Ro)
    # joint space: M, h, friction
    M = np.empty((n, n))
    crba(topo, body, q, M)
    f = np.empty(n)
    rnea(topo, body, gvec, q, qd, np.zeros(n), f)
    b = np.empty(n)
    joint_friction(fric, qd, b)
    for i in range(n):
        f[i] = tau[i] - f[i] - b[i]
    # tips: placements, Jacobians, bias accelerations, pose errors
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    vel = np.empty((n, 6))
    acc = np.empty((n, 6))
    tmp = np.empty(n)
    rnea_pass(topo, body, np.zeros(3), q, qd, np.zeros(n), tmp, Rl, pl, vel, acc)
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    err = np.empty((N, 6))
    grasp_errors(topo, body, tips, tipR, tipp, gR, gp, x, Rw, pw, err)
    J = np.zeros((m6, n))
    A = np.zeros((m6, 6))
    gamma = np.empty(m6)
    Jk = np.empty((6, n))
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    bias = np.empty(6)
    r = np.empty(3)
    twist = np.empty(6)
    edot = np.empty(6)
    alpha = stab[0]
    for k in range(N):
        j = tips[k]
        frame_from_joint(Rw[j], pw[j], tipR[k], tipp[k], Rt, pt)
        jacobian_from_placements(topo, body, Rw, pw, j, pt, Jk)
        frame_bias_from_pass(vel, acc, Rw, j, tipp[k], bias)
        mv(Ro, gp[k], r)
        o = 6 * k
        J[o : o + 6, :] = Jk
        for i in range(6):
            A[o + i, i] = 1.0
        # -[r]x in the linear rows' angular columns
        A[o, 4], A[o, 5] = r[2], -r[1]
        A[o + 1, 3], A[o + 1, 5] = -r[2], r[0]
        A[o + 2, 3], A[o + 2, 4] = r[1], -r[0]
        mv(Jk, qd, twist)
        wr0 = wo[1] * r[2] - wo[2] * r[1]
        wr1 = wo[2] * r[0] - wo[0] * r[2]
        wr2 = wo[0] * r[1] - wo[1] * r[0]
        edot[0] = twist[0] - (vo[0] + wr0)
        edot[1] = twist[1] - (vo[1] + wr1)
        edot[2] = twist[2] - (vo[2] + wr2)
        edot[3] = twist[3] - wo[0]
        edot[4] = twist[4] - wo[1]
        edot[5] = twist[5] - wo[2]
        # w x (w x r)
        c0 = wo[1] * wr2 - wo[2] * wr1
        c1 = wo[2] * wr0 - wo[0] * wr2
        c2 = wo[0] * wr1 - wo[1] * wr0
        for i in range(6):
            gamma[o + i] = -bias[i] - 2.0 * alpha * edot[i] - alpha * alpha * err[k, i]
        gamma[o] += c0
        gamma[o + 1] += c1
        gamma[o + 2] += c2
    # the object: its world inertia and the wrench w_o (weight, gyroscopic term)
    mass = obj[0]
    Io = obj[1:10].reshape((3, 3))
    T3 = np.empty((3, 3))
    Iw = np.empty((3, 3))
    mm(Ro, Io, T3)
    mmt(T3, Ro, Iw)
    hw = np.empty(3)
    mv(Iw, wo, hw)
    wext = np.empty(6)
    for i in range(3):
        wext[i] = mass * gvec[i]
    wext[3] = -(wo[1] * hw[2] - wo[2] * hw[1])
    wext[4] = -(wo[2] * hw[0] - wo[0] * hw[2])
    wext[5] = -(wo[0] * hw[1] - wo[1] * hw[0])
    # joint side: M^-1 J^T and M^-1 f
    L = np.empty((n, n))
    if not cholesky_factor(M, L):
        return False
    Y = np.empty((n, m6))
    cn = np.empty(n)
    for c in range(m6):
        for i in range(n):
            cn[i] = J[c, i]
        cholesky_apply(L, cn, cn)
        Y[:, c] = cn
    z = np.empty(n)
    cholesky_apply(L, f, z)
    # [[J M^-1 J^T, -A], [A^T, M_o]] [lam; nudot] = [gamma - J M^-1 f; w_o]: regular while
    # the tip Jacobians have full row rank, also for a massless object (M_o = 0)
    m = m6 + 6
    Kk = np.zeros((m, m))
    mm(J, Y, Kk[:m6, :m6])
    for r in range(m6):
        for c in range(6):
            Kk[r, m6 + c] = -A[r, c]
            Kk[m6 + c, r] = A[r, c]
    for i in range(3):
        Kk[m6 + i, m6 + i] = mass
        for c in range(3):
            Kk[m6 + 3 + i, m6 + 3 + c] = Iw[i, c]
    rhs = np.empty(m)
    for r in range(m6):
        acc = 0.0
        for i in range(n):
            acc += J[r, i] * z[i]
        rhs[r] = gamma[r] - acc
    for i in range(6):
        rhs[m6 + i] = wext[i]
    sol = np.empty(m)
    if not lu_solve(Kk, rhs, sol):
        return False
    for r in range(m6):
        lam[r] = sol[r]
    nud = sol[m6:]
    qdd = np.empty(n)
    mv(Y, lam, qdd)
    for i in range(n):
        qdd[i] += z[i]
    # assemble xdot
    for i in range(n):
        xdot[i] = qd[i]
        xdot[n + 7 + i] = qdd[i]
    for i in range(3):
        xdot[n + i] = vo[i]
    for i in range(6):
        xdot[2 * n + 7 + i] = nud[i]
    # quatdot = 1/2 (0, w) (x) quat + kq (1 - |quat|^2) quat
    qw, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    drift = stab[1] * (1.0 - (qw * qw + qx * qx + qy * qy + qz * qz))
    xdot[n + 3] = 0.5 * (-wo[0] * qx - wo[1] * qy - wo[2] * qz) + drift * qw
    xdot[n + 4] = 0.5 * (wo[0] * qw + wo[1] * qz - wo[2] * qy) + drift * qx
    xdot[n + 5] = 0.5 * (-wo[0] * qz + wo[1] * qw + wo[2] * qx) + drift * qy
    xdot[n + 6] = 0.5 * (wo[0] * qy - wo[1] * qx + wo[2] * qw) + drift * qz
    return True


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
