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
from cooplift.controllers._sdre_kernels import sdre_feedback, sdre_gain
from cooplift.plants.chain_kernels import (
    cholesky_apply,
    cholesky_apply_columns,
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
        for i in range(6):  # S_k A_k, the six columns solved together
            for c in range(6):
                SA[k, i, c] = A[k, i, c]
        cholesky_apply_columns(L[k], SA[k], SA[k], 6)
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
def _spd_inverse(M, out):
    """``out = M^-1`` (symmetrised) by Cholesky, column by column; ``False`` when ``M`` is
    not positive definite."""
    n = M.shape[0]
    L = np.empty((n, n))
    if not cholesky_factor(M, L):
        return False
    for c in range(n):
        for i in range(n):
            out[i, c] = 1.0 if i == c else 0.0
    cholesky_apply_columns(L, out, out, n)  # the identity's columns, solved together
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = s
            out[j, i] = s
    return True


@njit(cache=True)
def team_sdc(Mbar, C, damping, am, offsets, policy, Asdc, Bsdc):
    """The SDC form in the arm-major joint state: ``A = [[0, I], [0, -Mbar^-1 (C + D_v)]]``,
    ``B = [[0], [Mbar^-1]]`` (``Mbar^-1`` symmetrised), into ``Asdc`` (2n, 2n) and
    ``Bsdc`` (2n, n).  ``False`` when ``Mbar`` is not positive definite.

    Under the ``independent`` policy ``Mbar`` (and ``C``, the arms being separate subtrees)
    is block-diagonal by arm (``offsets``), so ``Mbar^-1`` is factorised and applied block by
    block; the terms this leaves out are exact zeros, so the result equals the whole
    matrix's factorisation to the last bit (its off-block rate entries are ``-0.0``)."""
    n = Mbar.shape[0]
    nb = offsets.shape[0] - 1 if policy[0] == POLICY_INDEPENDENT else 1
    Minv = np.zeros((n, n))
    if nb == 1:
        if not _spd_inverse(Mbar, Minv):
            return False
    else:
        for blk in range(nb):
            s0, s1 = offsets[blk], offsets[blk + 1]
            nk = s1 - s0
            Mk = np.empty((nk, nk))
            Ik = np.empty((nk, nk))
            for i in range(nk):
                for j in range(nk):
                    Mk[i, j] = Mbar[s0 + i, s0 + j]
            if not _spd_inverse(Mk, Ik):
                return False
            for i in range(nk):
                for j in range(nk):
                    Minv[s0 + i, s0 + j] = Ik[i, j]
    # (C + D_v) transposed, so the products below run along rows
    CDt = np.empty((n, n))
    for k in range(n):
        for j in range(n):
            CDt[j, k] = C[k, j] + (damping[k] if k == j else 0.0)
    pos = np.empty(2 * n, dtype=np.int64)  # natural [q, qd] index -> arm-major row
    for i in range(2 * n):
        pos[am[i]] = i
    for i in range(2 * n):
        for j in range(2 * n):
            Asdc[i, j] = 0.0
        for j in range(n):
            Bsdc[i, j] = 0.0
    for blk in range(nb):
        s0 = offsets[blk] if nb > 1 else 0
        s1 = offsets[blk + 1] if nb > 1 else n
        for i in range(s0, s1):
            ri = pos[n + i]
            Asdc[pos[i], ri] = 1.0
            for j in range(n):
                acc = 0.0
                for k in range(s0, s1):
                    acc += Minv[i, k] * CDt[j, k]
                Asdc[ri, pos[n + j]] = -acc
            for j in range(s0, s1):
                Bsdc[ri, j] = Minv[i, j]
    return True


@njit(cache=True)
def warm_step(Asdc, Bx, Qx, Rx, fs, ist, P, Plast, mode, held):
    """The step's warm Riccati solve (:func:`~cooplift.riccati.kernels.warm_solve_blocks` on
    the controller's :class:`~cooplift.riccati.WarmCARE` arrays ``fs, ist``).  Accepted: ``P``
    is copied to ``Plast``, ``held`` cleared, ``mode[1]`` (a solution exists) set and ``True``
    returned; otherwise ``False`` (the caller returns :data:`REQUEST_SOLVE`)."""
    if not RK.warm_solve_blocks(Asdc, Bx, Qx, Rx, fs, ist)[1]:
        return False
    for r in range(P.shape[0]):
        for c in range(P.shape[1]):
            Plast[r, c] = P[r, c]
    held[0] = 0.0
    mode[1] = 1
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
        if not ok or not team_sdc(Mbar, C, damping, am, offsets, policy, Asdc, Bsdc):
            for j in range(n):
                u[j] = math.nan  # a singular model: the non-finite command stops the run
            diag[0] = held[0]
            return 0
        if not warm_step(Asdc, Bsdc, Q, R, fs, ist, P, Plast, mode, held):
            return REQUEST_SOLVE
        Puse = P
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


#: Named layout of the robust SDRE's ``cfg`` record: ``a^2``, ``a^2 + b^2``, ``alpha``,
#: ``eps``, the bound (1 dominant, 0 elementwise) and the theorem's period in steps.
RC_A2, RC_AB2, RC_ALPHA, RC_EPS, RC_DOMINANT, RC_EVERY = range(6)
N_RCFG = 6
#: The robust SDRE's and MiSS's ``mode`` entries besides ``MODE_WARM``/``MODE_GIVEN`` (0) and
#: a solution exists (1): ``2`` the control steps done (robust SDRE) or ``e(0)`` stored (MiSS).
M_COUNT = 2
#: Named layout of MiSS's ``cfg`` record: the boundary layer ``Phi`` and the control period.
MC_PHI, MC_DT = range(2)
N_MCFG = 2


@njit(cache=True)
def _solve_columns(L, X, out):
    """``out = S^-1 X`` for the Cholesky factor ``L`` of ``S`` (the columns solved together)."""
    for i in range(X.shape[0]):
        for c in range(X.shape[1]):
            out[i, c] = X[i, c]
    cholesky_apply_columns(L, out, out, X.shape[1])


@njit(cache=True)
def robust_bounds(
    topo, body, x, Mbar, M, C, damping, am, Rhat, vbody, vdamp, mask, cfg, H, Hm, store
):
    """The robust SDRE's bounds ``(H, M)`` (2n, 2n, arm-major) into ``H`` and ``Hm``
    (:mod:`cooplift.controllers.arm_team_robust`).

    ``Mbar, M, C`` are the nominal terms at plant state ``x`` (:func:`team_terms`),
    ``vbody`` (nv, n, .) and ``vdamp`` (nv, n) the links and viscous friction of the
    uncertainty box's vertices, ``mask`` (2n, 2n) ``1`` on the entries the policy's blocks
    keep.  ``dA`` is the rate block ``Mbar^-1 (C + D_v) - (M_v + Mbar - M)^-1 (C_v + D_v,v)``,
    ``N_H = (Mbar dA)' Rhat (Mbar dA)``, ``N_M = alpha^-2 dA' dA``.  ``store[1]`` and
    ``store[2]`` get the traces of ``H`` and ``M``.  Returns ``False`` when a vertex's
    ``Mbar`` is not positive definite."""
    n = topo.shape[0]
    q = x[0:n]
    qd = x[n + 7 : 2 * n + 7]
    L = np.empty((n, n))
    X = np.empty((n, n))
    A0 = np.empty((n, n))
    Av = np.empty((n, n))
    if not cholesky_factor(Mbar, L):
        return False
    for i in range(n):
        for j in range(n):
            X[i, j] = C[i, j] + (damping[j] if i == j else 0.0)
    _solve_columns(L, X, A0)
    EH = np.zeros((n, n))
    EM = np.zeros((n, n))
    Mv = np.empty((n, n))
    Cv = np.empty((n, n))
    BdA = np.empty((n, n))
    RB = np.empty((n, n))
    ia2 = 1.0 / (cfg[RC_ALPHA] * cfg[RC_ALPHA])
    # the vertices differ from the nominal team in their links' masses and inertias only,
    # so the joints' placements are computed once
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    local_placements(topo, body, q, Rl, pl)
    world_from_local(topo, Rl, pl, Rw, pw)
    for v in range(vbody.shape[0]):
        crba_from_local(topo, vbody[v], Rl, pl, Mv)
        coriolis_from_world(topo, vbody[v], Rw, pw, qd, Cv)
        for i in range(n):
            for j in range(n):
                Mv[i, j] = Mv[i, j] + (Mbar[i, j] - M[i, j])
                X[i, j] = Cv[i, j] + (vdamp[v, j] if i == j else 0.0)
        if not cholesky_factor(Mv, L):
            return False
        _solve_columns(L, X, Av)
        for i in range(n):
            for j in range(n):
                Av[i, j] = A0[i, j] - Av[i, j]  # dA
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for a in range(n):
                    acc += Mbar[i, a] * Av[a, j]
                BdA[i, j] = acc
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for a in range(n):
                    acc += Rhat[i, a] * BdA[a, j]
                RB[i, j] = acc
        for i in range(n):
            for j in range(n):
                acc = 0.0
                acc2 = 0.0
                for a in range(n):
                    acc += BdA[a, i] * RB[a, j]
                    acc2 += Av[a, i] * Av[a, j]
                EH[i, j] = max(EH[i, j], abs(acc))
                EM[i, j] = max(EM[i, j], abs(acc2) * ia2)
    # natural order [q, qd]: only the rate block is bounded; then arm-major and masked
    big = np.zeros((2 * n, 2 * n))
    tr = np.zeros(2)
    for w in range(2):
        E = EH if w == 0 else EM
        out = H if w == 0 else Hm
        for i in range(2 * n):
            for j in range(2 * n):
                big[i, j] = 0.0
        for i in range(n):
            if cfg[RC_DOMINANT] != 0.0:
                acc = 0.0
                for j in range(n):
                    acc += E[i, j]
                big[n + i, n + i] = acc
            else:
                for j in range(n):
                    big[n + i, n + j] = E[i, j]
        for i in range(2 * n):
            big[i, i] += cfg[RC_EPS]
        for i in range(2 * n):
            for j in range(2 * n):
                out[i, j] = big[am[i], am[j]] if mask[i, j] != 0.0 else 0.0
            tr[w] += out[i, i]
    store[1] = tr[0]
    store[2] = tr[1]
    return True


@njit(cache=True)
def _arm_major_error(x, q_r, qd_r, am, e, ez):
    """``e = [q - q_d, qd - qd_d]`` (plant order) and ``ez = e[am]`` (arm-major)."""
    n = q_r.shape[0]
    for k in range(n):
        e[k] = x[k] - q_r[k]
        e[n + k] = x[n + 7 + k] - qd_r[k]
    for i in range(2 * n):
        ez[i] = e[am[i]]


@njit(cache=True)
def team_robust_update(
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
    Qc2,
    Rhat,
    Rhat_inv,
    Rbar,
    Ech,
    vbody,
    vdamp,
    mask,
    cfg,
    fs,
    ist,
    P,
    Pgiven,
    Plast,
    mode,
    held,
    Asdc,
    Bsdc,
    Bbar,
    Qbar,
    H,
    Hm,
    store,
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
    ez,
    xs,
    tmp,
    comp,
    Om,
):
    """Standard controller slot: the arm team's robust SDRE
    (:class:`~cooplift.controllers.arm_team_robust.TeamRobustSDRE`).

    ``u = -Rhat^-1 B' K e + u_add`` with ``K`` the solution of the auxiliary Riccati
    equation ``(A, Bbar = [B, Ech], Qbar = H + a^2 M + c^2 Qhat, Rbar)``.  ``params =
    (topo, body, tips, tipR, tipp, gp, obj, gvec, fric_c, offsets, weights, am, policy,
    damping, Qc2, Rhat, Rhat_inv, Rbar, Ech, vbody, vdamp, mask, cfg)`` with ``Qc2 = c^2
    Qhat`` and ``Ech`` (2n, n) the unmatched channel ``alpha (I - B B#)`` (arm-major);
    ``state = (fs, ist, P, Pgiven, Plast, mode, held, Asdc, Bsdc, Bbar, Qbar, H, Hm, store,
    <the terms of team_terms>, wsh, e, ez, xs, tmp, comp, Om)``, ``store`` = (theorem
    margin, trace H, trace M).  ``diag``: theorem_margin (1), u_robust (n), H_trace,
    M_trace, riccati_held.  Requests as :func:`team_sdre_update` (``Bbar``, ``Qbar`` and
    ``Rbar`` are the data of the Python solve).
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
        if (
            not ok
            or not team_sdc(Mbar, C, damping, am, offsets, policy, Asdc, Bsdc)
            or not robust_bounds(
                topo, body, x, Mbar, M, C, damping, am, Rhat, vbody, vdamp, mask, cfg, H, Hm, store
            )
        ):
            for j in range(n):
                u[j] = math.nan  # a singular model: the non-finite command stops the run
            diag[n + 3] = held[0]
            return 0
        for i in range(2 * n):
            for j in range(2 * n):
                Qbar[i, j] = (H[i, j] + cfg[RC_A2] * Hm[i, j]) + Qc2[i, j]
            for j in range(n):
                Bbar[i, j] = Bsdc[i, j]
                Bbar[i, n + j] = Ech[i, j]
        if not warm_step(Asdc, Bbar, Qbar, Rbar, fs, ist, P, Plast, mode, held):
            return REQUEST_SOLVE
        Puse = P
    else:
        Puse = Pgiven
        mode[0] = MODE_WARM
    _arm_major_error(x, q_r, qd_r, am, e, ez)
    # Omega = -(Ech' K) / (a^2 + b^2); u_robust = Omega e (logged)
    for i in range(n):
        acc = 0.0
        for c in range(2 * n):
            s = 0.0
            for a in range(2 * n):
                s += Ech[a, i] * Puse[a, c]
            Om[i, c] = -s / cfg[RC_AB2]
            acc += Om[i, c] * ez[c]
        diag[1 + i] = acc
    if mode[M_COUNT] % int(cfg[RC_EVERY]) == 0:
        S = np.empty((2 * n, 2 * n))
        for i in range(2 * n):
            for j in range(2 * n):
                acc = 0.0
                for a in range(n):
                    acc += Om[a, i] * Om[a, j]
                S[i, j] = Qc2[i, j] - 2.0 * cfg[RC_AB2] * acc
        for i in range(2 * n):
            for j in range(i + 1, 2 * n):
                s = 0.5 * (S[i, j] + S[j, i])
                S[i, j] = s
                S[j, i] = s
        store[0] = np.linalg.eigvalsh(S)[0]
    mode[M_COUNT] += 1
    sdre_feedback(Puse, Bsdc, Rhat_inv, ez, xs, tmp, u)
    if not compensation(J, offsets, A, G, bc, weights, F, wsh, comp):
        for j in range(n):
            comp[j] = math.nan  # singular shares: a non-finite command stops the run
    for j in range(n):
        u[j] = u[j] + comp[j]
    diag[0] = store[0]
    diag[n + 1] = store[1]
    diag[n + 2] = store[2]
    diag[n + 3] = held[0]
    return 0


@njit(cache=True)
def team_miss_update(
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
    ksig,
    cfg,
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
    ez,
    e0,
    z,
    BtP,
    K,
    w,
    comp,
):
    """Standard controller slot: the arm team's MiSS
    (:class:`~cooplift.controllers.arm_team_robust.TeamMiSS`).

    ``u = -K e - K_sigma sat(s / Phi) + u_add``, ``K = R^-1 B' P``, ``s = Mbar w[n:]`` with
    ``w[am] = e - e(0) - z`` and ``z += dt (A - B K) e``.  ``params = (topo, ..., damping,
    Q, R, Rinv, ksig, cfg)``, ``state = (fs, ist, P, Pgiven, Plast, mode, held, Asdc, Bsdc,
    <the terms of team_terms>, wsh, e, ez, e0, z, BtP, K, w, comp)``.  ``diag``:
    sliding_surface (n), u_switch (n), riccati_held (1).  Requests as
    :func:`team_sdre_update`.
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
        if not ok or not team_sdc(Mbar, C, damping, am, offsets, policy, Asdc, Bsdc):
            for j in range(n):
                u[j] = math.nan  # a singular model: the non-finite command stops the run
            diag[2 * n] = held[0]
            return 0
        if not warm_step(Asdc, Bsdc, Q, R, fs, ist, P, Plast, mode, held):
            return REQUEST_SOLVE
        Puse = P
    else:
        Puse = Pgiven
        mode[0] = MODE_WARM
    sdre_gain(Puse, Bsdc, Rinv, BtP, K)
    _arm_major_error(x, q_r, qd_r, am, e, ez)
    if mode[M_COUNT] == 0:
        for i in range(2 * n):
            e0[i] = ez[i]
        mode[M_COUNT] = 1
    for i in range(2 * n):
        w[am[i]] = (ez[i] - e0[i]) - z[i]
    for i in range(2 * n):  # z(t + dt) = z(t) + dt (A - B K) e
        acc = 0.0
        for c in range(2 * n):
            bk = 0.0
            for m in range(n):
                bk += Bsdc[i, m] * K[m, c]
            acc += (Asdc[i, c] - bk) * ez[c]
        e[i] = acc  # e is free once ez holds the error
    for i in range(2 * n):
        z[i] += cfg[MC_DT] * e[i]
    if not compensation(J, offsets, A, G, bc, weights, F, wsh, comp):
        for j in range(n):
            comp[j] = math.nan  # singular shares: a non-finite command stops the run
    for i in range(n):
        s = 0.0
        for c in range(n):
            s += Mbar[i, c] * w[n + c]
        sw = ksig[i] * min(max(s / cfg[MC_PHI], -1.0), 1.0)
        acc = 0.0
        for c in range(2 * n):
            acc += K[i, c] * ez[c]
        u[i] = (-acc - sw) + comp[i]
        diag[i] = s
        diag[n + i] = -sw
    diag[2 * n] = held[0]
    return 0


_kernelcache.refresh(globals())
