"""Compiled kernel of the object-space SDRE (:mod:`cooplift.controllers.object_space`).

- :func:`object_sdc`: the object model's SDC pair at the arms' joint angles;
- :func:`object_state`: the object pose and rate both arms' joints imply;
- :func:`object_update`: the standard controller slot (SDC, warm Riccati step of
  :class:`~cooplift.controllers.robust_sdre.ArmRiccati`, feedback, compensation).

:meth:`ObjectSpaceSDRE.update` calls :func:`object_update` (serving its Riccati
requests in Python) and so does the composed compiled loop, so the law exists once.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache
from cooplift.controllers import _robust_kernels as RB
from cooplift.controllers._compensation_kernels import dual_compensation
from cooplift.plants import arm_kernels as ARM
from cooplift.plants import dual_arm as DA

#: Named layout of the ``cfg`` record: compensation in the kernel (0/1).
C_COMP = 0
N_CFG = 1

#: Rows of the (3,) work vectors ``wv`` and (3, 3) work matrices ``wm`` of the kernels.
V_POSE, V_RL, V_RR, V_FK, V_V, V_T3 = range(6)
V_E, V_K, V_T6 = 6, 8, 10  # two rows each (6 entries)
N_WV = 12
M_TMP, M_D, M_J, M_JINV, M_W, M_T, M_M, M_MI = range(8)
M_G = 8  # two matrices: Gamma = [T_L, T_R] (3 x 6)
N_WM = 10


@njit(cache=True, inline="always")
def object_sdc(xa, pn, ob, A, B, wv, wm):
    """``(A, B)`` of the object model at the joint angles of the arm-major state ``xa``:
    ``A = [[0, I], [0, 0]]``, ``B = [[0], [M^-1 Gamma]]`` with ``T_k = W_k J_k^-T``,
    ``M = M_o + sum_k T_k D_k T_k^T``, ``Gamma = [T_L, T_R]`` (the object pose from both
    grasps, :func:`cooplift.plants.dual_arm.object_pose`)."""
    pose = wv[V_POSE]
    DA.object_pose(pn[0], pn[1], ob, xa, pose, wv[V_RL], wv[V_RR], wm[M_TMP])
    M = wm[M_M]
    for i in range(3):
        for j in range(3):
            M[i, j] = 0.0
    M[0, 0] = ob[0]
    M[1, 1] = ob[0]
    M[2, 2] = ob[1]
    D, J, Ji, W, T = wm[M_D], wm[M_J], wm[M_JINV], wm[M_W], wm[M_T]
    fk = wv[V_FK]
    for k in range(2):
        q = xa[6 * k : 6 * k + 3]
        ARM.forward_kinematics(pn[k], q, fk)
        fk[0] -= pose[0]
        fk[1] -= pose[1]
        DA.grasp_transport_into(fk, W)
        ARM.jacobian(pn[k], q, J)
        ARM.inv3(J, Ji)
        ARM.mass_matrix(pn[k], q, D)
        for i in range(3):  # T = W J^-T
            for j in range(3):
                s = 0.0
                for m in range(3):
                    s += W[i, m] * Ji[j, m]
                T[i, j] = s
        for i in range(3):  # M += T D T^T ; Gamma[:, 3k:3k+3] = T
            for j in range(3):
                s = 0.0
                for m in range(3):
                    for c in range(3):
                        s += T[i, m] * D[m, c] * T[j, c]
                M[i, j] += s
                wm[M_G + k, i, j] = T[i, j]
    Mi = wm[M_MI]
    ARM.inv3(M, Mi)
    for i in range(6):
        for j in range(6):
            A[i, j] = 1.0 if j == i + 3 else 0.0
            B[i, j] = 0.0
    for i in range(3):
        for j in range(6):
            s = 0.0
            for m in range(3):
                s += Mi[i, m] * wm[M_G + j // 3, m, j % 3]
            B[3 + i, j] = s


@njit(cache=True, inline="always")
def object_state(xa, pn, ob, pose, rate, wv, wm):
    """Object pose ``(x, y, phi)`` and rate ``(xd, yd, phid)`` from both arms' joints
    (arm-major ``xa``): the pose of :func:`cooplift.plants.dual_arm.object_pose`, the rate
    the mean over the grasps of ``(v_x + w r_y, v_y - w r_x, w)``, ``v = J qd``."""
    DA.object_pose(pn[0], pn[1], ob, xa, pose, wv[V_RL], wv[V_RR], wm[M_TMP])
    J = wm[M_J]
    fk = wv[V_FK]
    v = wv[V_V]
    for i in range(3):
        rate[i] = 0.0
    for k in range(2):
        q = xa[6 * k : 6 * k + 3]
        qd = xa[6 * k + 3 : 6 * k + 6]
        ARM.jacobian(pn[k], q, J)
        for i in range(3):
            v[i] = J[i, 0] * qd[0] + J[i, 1] * qd[1] + J[i, 2] * qd[2]
        ARM.forward_kinematics(pn[k], q, fk)
        rx = fk[0] - pose[0]
        ry = fk[1] - pose[1]
        rate[0] += 0.5 * (v[0] + v[2] * ry)
        rate[1] += 0.5 * (v[1] - v[2] * rx)
        rate[2] += 0.5 * v[2]


@njit(cache=True)
def object_update(
    t,
    x,
    q_r,
    qd_r,
    qdd_r,
    u,
    diag,
    am,
    pn,
    ob,
    Qk,
    Rk,
    Rinv,
    cols,
    cfg,
    comp,
    fs,
    ist,
    Ps,
    SA,
    SB,
    SQ,
    SR,
    given,
    Plast,
    mode,
    held,
    istat,
    fstat,
    Ak,
    Bk,
    xa,
    xr,
    wv,
    wm,
    cu,
):  # pragma: no cover - compiled
    """Standard controller slot of the object-space SDRE.

    ``u = -R^-1 B' P e + u_add`` with ``e`` the object's pose and rate error (angle
    wrapped), ``P`` the step's Riccati solution of the object model (one 6x6 block, the
    warm step of :func:`cooplift.controllers._robust_kernels.arms_riccati`; a step it
    does not accept returns its request).  ``diag`` = object_error (3), riccati_held (1).
    ``comp``: the trailing arguments of
    :func:`~cooplift.controllers._compensation_kernels.dual_compensation` (used when
    ``cfg[C_COMP]``).
    """
    for j in range(12):
        xa[j] = x[am[j]]
    for k in range(2):
        for j in range(3):
            xr[6 * k + j] = q_r[3 * k + j]
            xr[6 * k + 3 + j] = qd_r[3 * k + j]
    object_sdc(xa, pn, ob, Ak[0], Bk[0], wv, wm)
    req = RB.arms_riccati(
        Ak, Bk, Qk, Rk, cols, SA, SB, SQ, SR, fs, ist, Ps, given, Plast, mode, held, istat, fstat
    )
    if req != 0:
        return req
    e = wv[V_E : V_E + 2].reshape(6)
    Ke = wv[V_K : V_K + 2].reshape(6)
    t6 = wv[V_T6 : V_T6 + 2].reshape(6)
    d3 = wv[V_T3]
    object_state(xr, pn, ob, e[0:3], e[3:6], wv, wm)
    for j in range(3):  # the desired pose and rate, then the error
        d3[j] = e[j]
        t6[j] = e[3 + j]
    object_state(xa, pn, ob, e[0:3], e[3:6], wv, wm)
    for j in range(3):
        e[j] = e[j] - d3[j]
        e[3 + j] = e[3 + j] - t6[j]
    e[2] = math.atan2(math.sin(e[2]), math.cos(e[2]))
    P = Plast[0]
    B = Bk[0]
    for r in range(6):
        s = 0.0
        for c in range(6):
            s += P[r, c] * e[c]
        Ke[r] = s
    for r in range(6):
        s = 0.0
        for c in range(6):
            s += B[c, r] * Ke[c]
        t6[r] = s
    for r in range(6):
        s = 0.0
        for c in range(6):
            s += Rinv[r, c] * t6[c]
        u[r] = -s
    for j in range(3):
        diag[j] = e[j]
    diag[3] = held[0]
    if cfg[C_COMP] != 0.0:
        dual_compensation(xa, q_r, qd_r, qdd_r, cu, *comp)
        for j in range(6):
            u[j] += cu[j]
    RB.step_done(given, mode)
    return 0


_kernelcache.refresh(globals())
