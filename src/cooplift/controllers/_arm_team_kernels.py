"""Compiled kernels of the arm-team controllers (:mod:`cooplift.controllers.arm_team`).

The design model's terms (``M``, ``Mbar``, ``C``, ``G``, ``b_c``, the tip Jacobians and
transports, the object's bias wrench), the minimum-effort split of the object's wrench,
the SDC form, the SDRE law and computed torque are written here once:
:class:`~cooplift.controllers.arm_team.TeamDesignModel`,
:class:`~cooplift.controllers.arm_team.TeamSDRE` and
:class:`~cooplift.controllers.arm_team.ComputedTorquePD` call these functions in Python,
and the compiled engine composes :func:`team_sdre_update` and :func:`computed_torque_update`,
so both engines run the same arithmetic (bit for bit).

Layouts (``n`` joints of all arms, ``N`` arms):

- the model record ``model = (topo, body, tips, tipR, tipp, gp, obj, gvec, fric_c, offsets,
  weights, am, policy)``: the team's tree and grasps (:class:`~cooplift.plants.arm_team.ArmTeam`),
  ``fric_c`` its friction with the viscous column zeroed (viscous friction is in the SDC
  model), ``offsets`` (N + 1) each arm's first joint, ``weights`` (n) ``1 / effort^2``,
  ``am`` (2 n) the arm-major order of ``[q, qd]`` and ``policy`` (1) ``0`` team,
  ``1`` independent;
- the terms: ``M, Mbar, C`` (n, n), ``G, bc`` (n), ``J`` (6 N, n) the tip Jacobians
  (``LOCAL_WORLD_ALIGNED``; zero outside each arm's columns), ``A`` (N, 6, 6) the
  transports, ``Mo`` (6, 6) the object's spatial inertia in world axes and ``F`` (6)
  its bias wrench.

Linear solves use the Cholesky factorisation of :mod:`cooplift.plants._chain_kernels`
(every matrix solved here is symmetric positive definite).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift import _kernelcache
from cooplift.controllers._sdre_kernels import sdre_feedback
from cooplift.plants.chain_kernels import (
    cholesky_apply,
    cholesky_factor,
    coriolis_from_world,
    crba_from_local,
    frame_bias_from_pass,
    frame_from_joint,
    jacobian_from_placements,
    joint_friction,
    local_placements,
    quat_to_matrix,
    rnea_from_local,
    world_from_local,
)
from cooplift.riccati import kernels as RK

#: Request code of :func:`team_sdre_update`: the warm Riccati step was not accepted.
REQUEST_SOLVE = 1
#: Modes of the ``mode`` state entry (as :mod:`cooplift.controllers._sdre_kernels`).
MODE_WARM, MODE_GIVEN = 0, 1
#: ``policy`` values.
POLICY_TEAM, POLICY_INDEPENDENT = 0, 1


@njit(cache=True)
def _transport_inverse_apply(r, v, out):
    """``out = A^-1 v`` with ``A = [[I, -[r]x], [0, I]]``: ``(v_lin + r x v_ang, v_ang)``."""
    out[0] = v[0] + (r[1] * v[5] - r[2] * v[4])
    out[1] = v[1] + (r[2] * v[3] - r[0] * v[5])
    out[2] = v[2] + (r[0] * v[4] - r[1] * v[3])
    out[3] = v[3]
    out[4] = v[4]
    out[5] = v[5]


@njit(cache=True)
def team_terms(
    topo,
    body,
    tips,
    tipR,
    tipp,
    gp,
    obj,
    gvec,
    fric_c,
    offsets,
    policy,
    x,
    M,
    Mbar,
    C,
    G,
    bc,
    J,
    A,
    Mo,
    F,
    T,
):
    """The design model's terms at plant state ``x`` into the output arrays (see the module).

    ``T`` (6, n) is a workspace (it receives ``A_k^-1 J_k`` of each arm).  Returns
    ``False`` when a tip Jacobian is not finite."""
    n = topo.shape[0]
    N = tips.shape[0]
    q = x[0:n]
    qd = x[n + 7 : 2 * n + 7]
    w = x[2 * n + 10 : 2 * n + 13]
    # the placements once; M, C, G = rnea(q, 0, 0) and the bodies' bias accelerations
    # (Newton-Euler with qdd = 0 and no gravity)
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    local_placements(topo, body, q, Rl, pl)
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    world_from_local(topo, Rl, pl, Rw, pw)
    crba_from_local(topo, body, Rl, pl, M)
    coriolis_from_world(topo, body, Rw, pw, qd, C)
    zero = np.zeros(n)
    bvel = np.empty((n, 6))
    bacc = np.empty((n, 6))
    rnea_from_local(topo, body, gvec, Rl, pl, zero, zero, G, bvel, bacc)
    hb = np.empty(n)
    rnea_from_local(topo, body, np.zeros(3), Rl, pl, qd, zero, hb, bvel, bacc)
    joint_friction(fric_c, qd, bc)
    Ro = np.empty((3, 3))
    quat_to_matrix(x[n + 3 : n + 7], Ro)
    # the object's spatial inertia in world axes
    mass = obj[0]
    Iw = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for a in range(3):
                for b in range(3):
                    acc += Ro[i, a] * obj[1 + 3 * a + b] * Ro[j, b]
            Iw[i, j] = acc
    for i in range(6):
        for j in range(6):
            Mo[i, j] = 0.0
    for i in range(3):
        Mo[i, i] = mass
        for j in range(3):
            Mo[3 + i, 3 + j] = Iw[i, j]
    for i in range(n):
        for j in range(n):
            Mbar[i, j] = M[i, j]
    Jk = np.empty((6, n))
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    r = np.empty(3)
    col = np.empty(6)
    tcol = np.empty(6)
    bias = np.empty(6)
    nud = np.zeros(6)
    for i in range(6):
        for j in range(n):
            T[i, j] = 0.0
    inv_n = 1.0 / N
    for k in range(N):
        frame_from_joint(Rw[tips[k]], pw[tips[k]], tipR[k], tipp[k], Rt, pt)
        jacobian_from_placements(topo, body, Rw, pw, tips[k], pt, Jk)
        for i in range(3):
            r[i] = Ro[i, 0] * gp[k, 0] + Ro[i, 1] * gp[k, 1] + Ro[i, 2] * gp[k, 2]
        for i in range(6):
            for j in range(6):
                A[k, i, j] = 1.0 if i == j else 0.0
        A[k, 0, 4], A[k, 0, 5] = r[2], -r[1]
        A[k, 1, 3], A[k, 1, 5] = -r[2], r[0]
        A[k, 2, 3], A[k, 2, 4] = r[1], -r[0]
        s0, s1 = offsets[k], offsets[k + 1]
        for i in range(6):
            for j in range(n):
                J[6 * k + i, j] = Jk[i, j] if s0 <= j < s1 else 0.0
        for j in range(s0, s1):
            for i in range(6):
                col[i] = Jk[i, j]
                if not math.isfinite(col[i]):
                    return False
            _transport_inverse_apply(r, col, tcol)
            for i in range(6):
                T[i, j] = tcol[i]
        # the object's acceleration when qdd = 0, from this tip's bias acceleration
        frame_bias_from_pass(bvel, bacc, Rw, tips[k], tipp[k], bias)
        wr0 = w[1] * r[2] - w[2] * r[1]
        wr1 = w[2] * r[0] - w[0] * r[2]
        wr2 = w[0] * r[1] - w[1] * r[0]
        bias[0] -= w[1] * wr2 - w[2] * wr1
        bias[1] -= w[2] * wr0 - w[0] * wr2
        bias[2] -= w[0] * wr1 - w[1] * wr0
        _transport_inverse_apply(r, bias, tcol)
        for i in range(6):
            nud[i] += tcol[i] * inv_n
    # Mbar: the object's inertia as the arms feel it (T holds every arm's A_k^-1 J_k)
    MoT = np.empty((6, n))
    for i in range(6):
        for j in range(n):
            acc = 0.0
            for a in range(6):
                acc += Mo[i, a] * T[a, j]
            MoT[i, j] = acc
    if policy[0] == POLICY_TEAM:
        scale = inv_n * inv_n  # T_all = [T_1 .. T_N] / N
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for a in range(6):
                    acc += T[a, i] * MoT[a, j]
                Mbar[i, j] += scale * acc
    else:
        for k in range(N):
            for i in range(offsets[k], offsets[k + 1]):
                for j in range(offsets[k], offsets[k + 1]):
                    acc = 0.0
                    for a in range(6):
                        acc += T[a, i] * MoT[a, j]
                    Mbar[i, j] += inv_n * acc
    # F = Mo nud - (m g, 0) + (0, w x Iw w)
    hw = np.empty(3)
    for i in range(3):
        hw[i] = Iw[i, 0] * w[0] + Iw[i, 1] * w[1] + Iw[i, 2] * w[2]
    for i in range(6):
        acc = 0.0
        for a in range(6):
            acc += Mo[i, a] * nud[a]
        F[i] = acc
    for i in range(3):
        F[i] -= mass * gvec[i]
    F[3] += w[1] * hw[2] - w[2] * hw[1]
    F[4] += w[2] * hw[0] - w[0] * hw[2]
    F[5] += w[0] * hw[1] - w[1] * hw[0]
    return True


@njit(cache=True)
def effort_shares(J, offsets, A, tau, weights, F, wout):
    """Minimum-effort shares of the object wrench ``F`` into ``wout`` (N, 6).

    Minimises ``sum_k u_k^T W_k u_k``, ``u_k = tau_k + J_k^T w_k``, subject to
    ``sum_k A_k^T w_k = F`` (``J`` (6 N, n) and ``tau``, ``weights`` (n) over every
    arm's joints, ``offsets`` (N + 1) the arms' first joints).  With
    ``S_k = (J_k W_k J_k^T)^-1``: ``mu = -(sum_k A_k^T S_k A_k)^-1 (F + sum_k A_k^T S_k
    J_k W_k tau_k)`` and ``w_k = -S_k (J_k W_k tau_k + A_k mu)``.  Returns ``False`` when
    a ``J_k W_k J_k^T`` or the sum is not positive definite (a singular arm)."""
    N = A.shape[0]
    Sinv = np.empty((6, 6))
    L = np.empty((N, 6, 6))
    jt = np.empty((N, 6))
    SA = np.empty((N, 6, 6))
    col = np.empty(6)
    Om = np.zeros((6, 6))
    rhs = np.empty(6)
    for i in range(6):
        rhs[i] = F[i]
    for k in range(N):
        s0, s1 = offsets[k], offsets[k + 1]
        for i in range(6):
            acc = 0.0
            for j in range(s0, s1):
                acc += J[6 * k + i, j] * weights[j] * tau[j]
            jt[k, i] = acc
            for c in range(6):
                acc = 0.0
                for j in range(s0, s1):
                    acc += J[6 * k + i, j] * weights[j] * J[6 * k + c, j]
                Sinv[i, c] = acc
        if not cholesky_factor(Sinv, L[k]):
            return False
        for c in range(6):  # S_k A_k, column by column
            for i in range(6):
                col[i] = A[k, i, c]
            cholesky_apply(L[k], col, col)
            for i in range(6):
                SA[k, i, c] = col[i]
        cholesky_apply(L[k], jt[k], col)  # S_k J_k W_k tau_k
        for i in range(6):
            acc = 0.0
            for a in range(6):
                acc += A[k, a, i] * col[a]
            rhs[i] += acc
            for c in range(6):
                acc = 0.0
                for a in range(6):
                    acc += A[k, a, i] * SA[k, a, c]
                Om[i, c] += acc
    Lo = np.empty((6, 6))
    if not cholesky_factor(Om, Lo):
        return False
    mu = np.empty(6)
    cholesky_apply(Lo, rhs, mu)
    for i in range(6):
        mu[i] = -mu[i]
    for k in range(N):
        for i in range(6):
            acc = jt[k, i]
            for a in range(6):
                acc += A[k, i, a] * mu[a]
            col[i] = acc
        cholesky_apply(L[k], col, col)
        for i in range(6):
            wout[k, i] = -col[i]
    return True


@njit(cache=True)
def compensation(J, offsets, A, G, bc, weights, F, wsh, out):
    """``u_add = G + b_c + sum_k J_k^T w_k`` into ``out`` with the shares of :func:`effort_shares`
    (into ``wsh`` (N, 6)); ``False`` when the shares' systems are singular."""
    if not effort_shares(J, offsets, A, G, weights, F, wsh):
        return False
    n = G.shape[0]
    for j in range(n):
        out[j] = G[j] + bc[j]
    for k in range(A.shape[0]):
        for j in range(offsets[k], offsets[k + 1]):
            acc = 0.0
            for i in range(6):
                acc += J[6 * k + i, j] * wsh[k, i]
            out[j] += acc
    return True


@njit(cache=True)
def team_sdc(Mbar, C, damping, am, Asdc, Bsdc):
    """The SDC form in the arm-major joint state: ``A = [[0, I], [0, -Mbar^-1 (C + D_v)]]``,
    ``B = [[0], [Mbar^-1]]`` (``Mbar^-1`` symmetrised), into ``Asdc`` (2n, 2n) and
    ``Bsdc`` (2n, n).  ``False`` when ``Mbar`` is not positive definite."""
    n = Mbar.shape[0]
    L = np.empty((n, n))
    if not cholesky_factor(Mbar, L):
        return False
    Minv = np.empty((n, n))
    col = np.empty(n)
    for c in range(n):
        for i in range(n):
            col[i] = 1.0 if i == c else 0.0
        cholesky_apply(L, col, col)
        for i in range(n):
            Minv[i, c] = col[i]
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (Minv[i, j] + Minv[j, i])
            Minv[i, j] = s
            Minv[j, i] = s
    # natural order [q, qd]: a, b; then permuted to arm-major
    a = np.zeros((2 * n, 2 * n))
    b = np.zeros((2 * n, n))
    for i in range(n):
        a[i, n + i] = 1.0
        for j in range(n):
            acc = 0.0
            for k in range(n):
                ck = C[k, j] + (damping[k] if k == j else 0.0)
                acc += Minv[i, k] * ck
            a[n + i, n + j] = -acc
            b[n + i, j] = Minv[i, j]
    for i in range(2 * n):
        for j in range(2 * n):
            Asdc[i, j] = a[am[i], am[j]]
        for j in range(n):
            Bsdc[i, j] = b[am[i], j]
    return True


@njit(cache=True)
def team_sdre_update(
    t,
    x,
    q_r,
    qd_r,
    qdd_r,
    u,
    diag,
    topo,
    body,
    tips,
    tipR,
    tipp,
    gp,
    obj,
    gvec,
    fric_c,
    offsets,
    weights,
    am,
    policy,
    damping,
    Q,
    R,
    Rinv,
    fs,
    ist,
    P,
    Pgiven,
    Plast,
    mode,
    held,
    Asdc,
    Bsdc,
    M,
    Mbar,
    C,
    G,
    bc,
    J,
    A,
    Mo,
    F,
    T,
    wsh,
    e,
    xs,
    tmp,
    comp,
):
    """Standard controller slot: the team SDRE ``u = -R^-1 B' P (z - z_d) + u_add``.

    ``params = (topo, body, tips, tipR, tipp, gp, obj, gvec, fric_c, offsets, weights, am,
    policy, damping, Q, R, Rinv)``; ``state = (fs, ist, P, Pgiven, Plast, mode, held,
    Asdc, Bsdc, M, Mbar, C, G, bc, J, A, Mo, F, T, wsh, e, xs, tmp, comp)`` with ``fs, ist,
    P`` the arrays of the controller's :class:`~cooplift.riccati.WarmCARE`.

    Returns :data:`REQUEST_SOLVE` when the warm Riccati step is not accepted:
    ``on_request`` then solves in Python (cold path and gain hold), puts the solution in
    ``Pgiven``, sets ``mode`` to ``MODE_GIVEN`` and this function runs again for the same
    step.  The ``diag`` entry is the number of held gains.  A singular model (a singular
    arm) gives a non-finite command, which stops the run.
    """
    n = topo.shape[0]
    if mode[0] == MODE_WARM:
        ok = team_terms(
            topo,
            body,
            tips,
            tipR,
            tipp,
            gp,
            obj,
            gvec,
            fric_c,
            offsets,
            policy,
            x,
            M,
            Mbar,
            C,
            G,
            bc,
            J,
            A,
            Mo,
            F,
            T,
        )
        if not ok or not team_sdc(Mbar, C, damping, am, Asdc, Bsdc):
            for j in range(n):
                u[j] = math.nan  # a singular model: the non-finite command stops the run
            diag[0] = held[0]
            return 0
        if not RK.warm_solve_blocks(Asdc, Bsdc, Q, R, fs, ist)[1]:
            return REQUEST_SOLVE
        Puse = P
        for r in range(P.shape[0]):
            for c in range(P.shape[1]):
                Plast[r, c] = P[r, c]
        held[0] = 0.0
        mode[1] = 1  # a solution exists
    else:
        Puse = Pgiven
        mode[0] = MODE_WARM
    for k in range(n):
        e[k] = x[k] - q_r[k]
        e[n + k] = x[n + 7 + k] - qd_r[k]
    ez = np.empty(2 * n)
    for i in range(2 * n):
        ez[i] = e[am[i]]
    sdre_feedback(Puse, Bsdc, Rinv, ez, xs, tmp, u)
    if not compensation(J, offsets, A, G, bc, weights, F, wsh, comp):
        for j in range(n):
            comp[j] = math.nan  # singular shares: a non-finite command stops the run
    for j in range(n):
        u[j] = u[j] + comp[j]
    diag[0] = held[0]
    return 0


@njit(cache=True)
def computed_torque_update(
    t,
    x,
    q_r,
    qd_r,
    qdd_r,
    u,
    diag,
    topo,
    body,
    tips,
    tipR,
    tipp,
    gp,
    obj,
    gvec,
    fric_c,
    offsets,
    weights,
    am,
    policy,
    damping,
    kp,
    kd,
    M,
    Mbar,
    C,
    G,
    bc,
    J,
    A,
    Mo,
    F,
    T,
    wsh,
    v,
    comp,
):
    """Standard controller slot: computed torque with PD,
    ``u = Mbar (qdd_d - kd (qd - qd_d) - kp (q - q_d)) + (C + D_v) qd + u_add``.

    ``params = (topo, body, tips, tipR, tipp, gp, obj, gvec, fric_c, offsets, weights, am,
    policy, damping, kp, kd)``; ``state = (M, Mbar, C, G, bc, J, A, Mo, F, T, wsh, v, comp)``.
    A singular model gives a non-finite command (the run stops there)."""
    n = topo.shape[0]
    ok = team_terms(
        topo,
        body,
        tips,
        tipR,
        tipp,
        gp,
        obj,
        gvec,
        fric_c,
        offsets,
        policy,
        x,
        M,
        Mbar,
        C,
        G,
        bc,
        J,
        A,
        Mo,
        F,
        T,
    )
    if not ok or not compensation(J, offsets, A, G, bc, weights, F, wsh, comp):
        for j in range(n):
            u[j] = math.nan
        return 0
    for j in range(n):
        qd = x[n + 7 + j]
        v[j] = (qdd_r[j] - kd[j] * (qd - qd_r[j])) - kp[j] * (x[j] - q_r[j])
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Mbar[i, j] * v[j]
        acc2 = 0.0
        for j in range(n):
            acc2 += C[i, j] * x[n + 7 + j]
        acc2 += damping[i] * x[n + 7 + i]
        u[i] = (acc + acc2) + comp[i]
    return 0


_kernelcache.refresh(globals())
