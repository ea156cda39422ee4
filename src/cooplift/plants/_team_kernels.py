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
    cholesky_apply_columns,
    cholesky_factor,
    crba_from_local,
    frame_bias_from_pass,
    frame_from_joint,
    jacobian_from_placements,
    joint_placements,
    local_placements,
    lu_solve,
    mm,
    mmt,
    mv,
    rnea_from_local,
    world_from_local,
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
    joint_placements(topo, body, x[0:n], Rw, pw)
    grasp_errors_placed(tips, tipR, tipp, gR, gp, x, n, Rw, pw, err)


@njit(cache=True)
def grasp_errors_placed(tips, tipR, tipp, gR, gp, x, n, Rw, pw, err):
    """:func:`grasp_errors` from the joints' world placements ``Rw``, ``pw`` (computed)."""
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


@njit(cache=True, inline="always")
def _take1(work, o, a):
    """The next ``a`` entries of ``work`` from ``o`` as a vector, and the offset after them."""
    return work[o : o + a], o + a


@njit(cache=True, inline="always")
def _take2(work, o, a, b):
    """As :func:`_take1`, an (a, b) matrix."""
    return work[o : o + a * b].reshape((a, b)), o + a * b


@njit(cache=True, inline="always")
def _take3(work, o, a, b, c):
    """As :func:`_take1`, an (a, b, c) array."""
    return work[o : o + a * b * c].reshape((a, b, c)), o + a * b * c


@njit(cache=True)
def team_derivative(topo, body, tips, tipR, tipp, gR, gp, obj, gvec, fric, stab, x, tau, xdot, lam):
    """State derivative of the closed chain into ``xdot`` and the grasp wrenches into ``lam``
    (6 N).  ``obj = (mass [kg], I_o (9) [kg m^2] about the centre of mass, object axes)``,
    ``stab = (alpha [1/s], kq [1/s])``.  Returns ``False`` when the constraint system is
    singular (an arm at a singular configuration) or M is not positive definite."""
    work = np.empty(derivative_work_size(topo.shape[0], tips.shape[0]))
    return team_derivative_work(
        topo, body, tips, tipR, tipp, gR, gp, obj, gvec, fric, stab, x, tau, xdot, lam, work
    )


@njit(cache=True)
def derivative_work_size(n, N):
    """Length of the work array of :func:`team_derivative_work` (``n`` joints, ``N`` arms)."""
    m6 = 6 * N
    m = m6 + 6
    # the arrays team_derivative_work carves, in its order of need
    return 3 * n * n + 54 * n + 2 * m6 * n + 48 * N + 69 + m * m + 2 * m


@njit(cache=True)
def team_derivative_work(
    topo, body, tips, tipR, tipp, gR, gp, obj, gvec, fric, stab, x, tau, xdot, lam, work
):
    """:func:`team_derivative` with its arrays carved from ``work`` (float64, at least
    :func:`derivative_work_size` long): no allocation per call."""
    n = topo.shape[0]
    N = tips.shape[0]
    m6 = 6 * N
    m = m6 + 6
    off = 0  # the next free entry of work
    q = x[0:n]
    qd = x[n + 7 : 2 * n + 7]
    vo = x[2 * n + 7 : 2 * n + 10]
    wo = x[2 * n + 10 : 2 * n + 13]
    quat = x[n + 3 : n + 7]
    Ro, off = _take2(work, off, 3, 3)
    quat_to_matrix(quat, Ro)
    # one pass of placements: M, h = C qd + G (Newton-Euler with gravity, qdd = 0), friction
    Rl, off = _take3(work, off, n, 3, 3)
    pl, off = _take2(work, off, n, 3)
    local_placements(topo, body, q, Rl, pl)
    M, off = _take2(work, off, n, n)
    crba_from_local(topo, body, Rl, pl, M)
    f, off = _take1(work, off, n)
    vel, off = _take2(work, off, n, 6)
    acc, off = _take2(work, off, n, 6)
    zq, off = _take1(work, off, n)
    zq[:] = 0.0
    rnea_from_local(topo, body, gvec, Rl, pl, qd, zq, f, vel, acc)
    b, off = _take1(work, off, n)
    joint_friction(fric, qd, b)
    for i in range(n):
        f[i] = tau[i] - f[i] - b[i]
    # tips: placements, Jacobians, bias accelerations (the pass's accelerations carry the
    # roots' -g: a tip's classical acceleration there is its bias minus g), pose errors
    Rw, off = _take3(work, off, n, 3, 3)
    pw, off = _take2(work, off, n, 3)
    world_from_local(topo, Rl, pl, Rw, pw)
    err, off = _take2(work, off, N, 6)
    grasp_errors_placed(tips, tipR, tipp, gR, gp, x, n, Rw, pw, err)
    J, off = _take2(work, off, m6, n)
    J[:, :] = 0.0
    A, off = _take2(work, off, m6, 6)
    A[:, :] = 0.0
    gamma, off = _take1(work, off, m6)
    Jk, off = _take2(work, off, 6, n)
    Rt, off = _take2(work, off, 3, 3)
    pt, off = _take1(work, off, 3)
    bias, off = _take1(work, off, 6)
    r, off = _take1(work, off, 3)
    twist, off = _take1(work, off, 6)
    edot, off = _take1(work, off, 6)
    alpha = stab[0]
    for k in range(N):
        j = tips[k]
        frame_from_joint(Rw[j], pw[j], tipR[k], tipp[k], Rt, pt)
        jacobian_from_placements(topo, body, Rw, pw, j, pt, Jk)
        frame_bias_from_pass(vel, acc, Rw, j, tipp[k], bias)
        for i in range(3):
            bias[i] += gvec[i]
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
    T3, off = _take2(work, off, 3, 3)
    Iw, off = _take2(work, off, 3, 3)
    mm(Ro, Io, T3)
    mmt(T3, Ro, Iw)
    hw, off = _take1(work, off, 3)
    mv(Iw, wo, hw)
    wext, off = _take1(work, off, 6)
    for i in range(3):
        wext[i] = mass * gvec[i]
    wext[3] = -(wo[1] * hw[2] - wo[2] * hw[1])
    wext[4] = -(wo[2] * hw[0] - wo[0] * hw[2])
    wext[5] = -(wo[0] * hw[1] - wo[1] * hw[0])
    # joint side, arm by arm: M^-1 J^T and M^-1 f.  The arms are separate subtrees (each
    # from its root joint to the next root), so M is block-diagonal, J_k lives in arm k's
    # columns and J M^-1 J^T is block-diagonal too.
    Kk, off = _take2(work, off, m, m)
    Kk[:, :] = 0.0
    Y, off = _take2(work, off, n, m6)
    Y[:, :] = 0.0
    z, off = _take1(work, off, n)
    Mk, off = _take2(work, off, n, n)
    L, off = _take2(work, off, n, n)
    Bc, off = _take2(work, off, n, 7)
    for k in range(N):
        s0 = tips[k]
        while topo[s0, 1] >= 0:
            s0 = topo[s0, 1]
        s1 = s0 + 1
        while s1 < n and topo[s1, 1] >= 0:
            s1 += 1
        nk = s1 - s0
        Mv = Mk[:nk, :nk]
        Lv = L[:nk, :nk]
        for i in range(nk):
            for j in range(nk):
                Mv[i, j] = M[s0 + i, s0 + j]
        if not cholesky_factor(Mv, Lv):
            return False
        # the six columns of J_k^T and f solved together: [M_k^-1 J_k^T, M_k^-1 f_k]
        o = 6 * k
        Bv = Bc[:nk]
        for i in range(nk):
            for a in range(6):
                Bv[i, a] = J[o + a, s0 + i]
            Bv[i, 6] = f[s0 + i]
        cholesky_apply_columns(Lv, Bv, Bv, 7)
        for i in range(nk):
            for a in range(6):
                Y[s0 + i, o + a] = Bv[i, a]
            z[s0 + i] = Bv[i, 6]
        for a in range(6):
            for bb in range(6):
                sacc = 0.0
                for i in range(s0, s1):
                    sacc += J[o + a, i] * Y[i, o + bb]
                Kk[o + a, o + bb] = sacc
    # [[J M^-1 J^T, -A], [A^T, M_o]] [lam; nudot] = [gamma - J M^-1 f; w_o]: regular while
    # the tip Jacobians have full row rank, also for a massless object (M_o = 0)
    for r in range(m6):
        for c in range(6):
            Kk[r, m6 + c] = -A[r, c]
            Kk[m6 + c, r] = A[r, c]
    for i in range(3):
        Kk[m6 + i, m6 + i] = mass
        for c in range(3):
            Kk[m6 + 3 + i, m6 + 3 + c] = Iw[i, c]
    rhs, off = _take1(work, off, m)
    for r in range(m6):
        acc = 0.0
        for i in range(n):
            acc += J[r, i] * z[i]
        rhs[r] = gamma[r] - acc
    for i in range(6):
        rhs[m6 + i] = wext[i]
    sol, off = _take1(work, off, m)
    if not lu_solve(Kk, rhs, sol):
        return False
    for r in range(m6):
        lam[r] = sol[r]
    nud = sol[m6:]
    qdd, off = _take1(work, off, n)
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


# ------------------------------------------------------------------ the plant's slots
@njit(cache=True)
def torque_envelope_into(effort, velocity, factor, qd, lo, hi):
    """Torque-speed envelope of every joint into ``lo``, ``hi``: ``hi = min(e, e (1 - qd / w))``,
    ``lo = max(-e, -e (1 + qd / w))`` with ``w = factor * velocity`` (the no-load speed)."""
    for i in range(qd.shape[0]):
        e = effort[i]
        w = factor * velocity[i]
        r = qd[i] / w
        hi[i] = min(e, e * (1.0 - r))
        lo[i] = max(-e, -e * (1.0 + r))


@njit(cache=True)
def plant_derivative(
    t,
    x,
    u,
    d,
    xdot,
    topo,
    body,
    tips,
    tipR,
    tipp,
    gR,
    gp,
    obj,
    gvec,
    fric,
    stab,
    effort,
    velocity,
    limits,
    lam,
    Rw,
    pw,
    err,
    work,
):
    """Standard plant slot ``derivative``: :func:`team_derivative` under the applied torques
    ``u`` (on the state's ``work`` array, :func:`derivative_work_size` long).  A singular
    constraint system (an arm at a singularity) gives a non-finite derivative, which stops
    the run."""
    if not team_derivative_work(
        topo, body, tips, tipR, tipp, gR, gp, obj, gvec, fric, stab, x, u, xdot, lam, work
    ):
        for i in range(xdot.shape[0]):
            xdot[i] = math.nan


@njit(cache=True)
def plant_actuate(
    x,
    u_cmd,
    u_app,
    lo,
    hi,
    topo,
    body,
    tips,
    tipR,
    tipp,
    gR,
    gp,
    obj,
    gvec,
    fric,
    stab,
    effort,
    velocity,
    limits,
    lam,
    Rw,
    pw,
    err,
    work,
):
    """Standard plant slot ``actuate``: the torque-speed envelope at the joint rates into
    ``lo``, ``hi``, and the commands clipped to it when ``limits = (no-load factor,
    saturation flag)`` says so."""
    n = topo.shape[0]
    torque_envelope_into(effort, velocity, limits[0], x[n + 7 : 2 * n + 7], lo, hi)
    for i in range(n):
        v = u_cmd[i]
        if limits[1] != 0.0:
            v = min(max(v, lo[i]), hi[i])
        u_app[i] = v


@njit(cache=True)
def plant_task(
    x,
    y,
    topo,
    body,
    tips,
    tipR,
    tipp,
    gR,
    gp,
    obj,
    gvec,
    fric,
    stab,
    effort,
    velocity,
    limits,
    lam,
    Rw,
    pw,
    err,
    work,
):
    """Standard plant slot ``task``: the object's position [m]."""
    n = topo.shape[0]
    for i in range(3):
        y[i] = x[n + i]


@njit(cache=True)
def plant_monitor(
    t,
    x,
    out,
    topo,
    body,
    tips,
    tipR,
    tipp,
    gR,
    gp,
    obj,
    gvec,
    fric,
    stab,
    effort,
    velocity,
    limits,
    lam,
    Rw,
    pw,
    err,
    work,
):
    """Optional plant slot ``monitor``: each grasp's position error [m] (``grasp_error``)."""
    grasp_errors(topo, body, tips, tipR, tipp, gR, gp, x, Rw, pw, err)
    for k in range(tips.shape[0]):
        out[k] = math.sqrt(err[k, 0] * err[k, 0] + err[k, 1] * err[k, 1] + err[k, 2] * err[k, 2])


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
