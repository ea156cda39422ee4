"""Compiled kernel of the arms' compensation term on a shared object (models.md §5 eq. 32).

:class:`cooplift.controllers.compensation.DualArmCompensation` calls
:func:`dual_compensation`, and so do the dual-arm controller kernels
(:mod:`cooplift.controllers._robust_kernels`, :mod:`cooplift.controllers._miss_kernels`),
so the law exists once.  Per arm it is the single arm's
:func:`~cooplift.controllers._sdre_kernels.arm_compensation` minus ``J^T f_e``.  The
object's minimum-effort split on the desired motion is the two-arm kernel of
:mod:`cooplift.plants.dual_arm` for two arms and :func:`narm_shares` for any other
number (the NumPy :meth:`~cooplift.controllers.compensation.DualArmCompensation.shares_reference`
is its test oracle).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cooplift import _kernelcache
from cooplift.controllers import _sdre_kernels as SK
from cooplift.plants import arm_kernels as ARM
from cooplift.plants import dual_arm as DA

#: Named layout of the ``flags`` record (the first two are
#: :mod:`~cooplift.controllers._sdre_kernels`' ``FLAG_FRICTION``, ``FLAG_FEEDFORWARD``).
FLAG_FRICTION, FLAG_FEEDFORWARD, FLAG_SHARE_INERTIA, FLAG_SHARES = 0, 1, 2, 3
N_FLAGS = 4


#: Per-arm matrices of :func:`narm_shares` (``A3[k, i]``): D, D^-1, C, J, J^-1, W, T, S.
NA_D, NA_DINV, NA_C, NA_J, NA_JINV, NA_W, NA_T, NA_S = range(8)
#: Per-arm vectors (``V3[k, i]``): h, Jdot qd, tau, pose, F~.
NV_H, NV_JD, NV_TAU, NV_POSE, NV_FT = range(5)


@njit(cache=True)
def narm_shares(pn, ob, q_r, qd_r, qdd_r, use_inertia, fsh, A3, V3, G3, G):
    """Minimum-effort shares ``fsh`` (n_arms, 3) of the object wrench on the desired motion,
    for any number of arms (models.md §6, Paper B eqs. 26-27;
    :func:`~cooplift.plants.dual_arm.min_effort_split`).

    The object centre is the mean of the grasp points and its rate the mean of the arms'
    joint-rate sums; its acceleration the mean grasp acceleration with the centripetal
    terms of each grasp's offset; ``f_e = -[m_o a_x, m_o (a_y + g), I_o phi_dd]`` (``ob``
    packed).  Arm ``k``: ``tau_k = h_k`` (``+ D_k qdd_k`` with ``use_inertia``),
    ``T_k = W_k J_k^-T``, ``F~_k = T_k tau_k``, ``S_k = T_k T_k^T``; then
    ``F_k = F~_k + S_k (sum S)^-1 (f_e - sum F~)`` and ``f_k = W_k^-1 F_k``.  Workspaces:
    ``A3`` (n, 8, 3, 3), ``V3`` (n, 5, 3), ``G3`` (2, 3, 3), ``G`` (5, 3).
    """
    n = pn.shape[0]
    acc = G[0]
    ao = G[1]
    fe = G[2]
    lam = G[3]
    a = G[4]
    for i in range(3):
        acc[i] = 0.0
    cx = 0.0
    cy = 0.0
    w = 0.0
    for k in range(n):
        p = pn[k]
        q = q_r[3 * k : 3 * k + 3]
        qd = qd_r[3 * k : 3 * k + 3]
        qdd = qdd_r[3 * k : 3 * k + 3]
        D = A3[k, NA_D]
        J = A3[k, NA_J]
        h = V3[k, NV_H]
        jd = V3[k, NV_JD]
        tau = V3[k, NV_TAU]
        ARM.arm_terms(p, q, qd, D, A3[k, NA_DINV], A3[k, NA_C], J, A3[k, NA_JINV], h, jd)
        for i in range(3):
            t = h[i]
            if use_inertia:
                for j in range(3):
                    t += D[i, j] * qdd[j]
            tau[i] = t
        ARM.forward_kinematics(p, q, V3[k, NV_POSE])
        cx += V3[k, NV_POSE, 0]
        cy += V3[k, NV_POSE, 1]
        w += qd[0] + qd[1] + qd[2]
        for i in range(3):
            s = jd[i]
            for j in range(3):
                s += J[i, j] * qdd[j]
            acc[i] += s / n
    cx /= n
    cy /= n
    w /= n
    for i in range(3):
        ao[i] = acc[i]
    Ssum = G3[0]
    for i in range(3):
        for j in range(3):
            Ssum[i, j] = 0.0
    for k in range(n):
        rx = V3[k, NV_POSE, 0] - cx
        ry = V3[k, NV_POSE, 1] - cy
        ao[0] += (acc[2] * ry + w * w * rx) / n
        ao[1] += (-acc[2] * rx + w * w * ry) / n
        W = A3[k, NA_W]  # grasp_transport(r): [[1, 0, 0], [0, 1, 0], [-r_y, r_x, 1]]
        for i in range(3):
            for j in range(3):
                W[i, j] = 1.0 if i == j else 0.0
        W[2, 0] = -ry
        W[2, 1] = rx
        # T = W J^-T
        T = A3[k, NA_T]
        Ji = A3[k, NA_JINV]
        for i in range(3):
            for j in range(3):
                s = 0.0
                for m in range(3):
                    s += W[i, m] * Ji[j, m]
                T[i, j] = s
        S = A3[k, NA_S]
        for i in range(3):
            for j in range(3):
                s = 0.0
                for m in range(3):
                    s += T[i, m] * T[j, m]
                S[i, j] = s
                Ssum[i, j] += s
        Ft = V3[k, NV_FT]
        tau = V3[k, NV_TAU]
        for i in range(3):
            s = 0.0
            for m in range(3):
                s += T[i, m] * tau[m]
            Ft[i] = s
    fe[0] = -ob[0] * ao[0]
    fe[1] = -ob[0] * (ao[1] + ob[8])
    fe[2] = -ob[1] * ao[2]
    for k in range(n):
        for i in range(3):
            fe[i] -= V3[k, NV_FT, i]
    Om = G3[1]
    ARM.inv3(Ssum, Om)
    for i in range(3):
        lam[i] = Om[i, 0] * fe[0] + Om[i, 1] * fe[1] + Om[i, 2] * fe[2]
    for k in range(n):
        S = A3[k, NA_S]
        Ft = V3[k, NV_FT]
        for i in range(3):
            a[i] = Ft[i] + (S[i, 0] * lam[0] + S[i, 1] * lam[1] + S[i, 2] * lam[2])
        W = A3[k, NA_W]
        # W^-1 = [[1, 0, 0], [0, 1, 0], [r_y, -r_x, 1]]
        fsh[k, 0] = a[0]
        fsh[k, 1] = a[1]
        fsh[k, 2] = a[2] - W[2, 0] * a[0] - W[2, 1] * a[1]


def narm_workspace(n: int) -> tuple:
    """The workspaces ``(A3, V3, G3, G)`` of :func:`narm_shares` for ``n`` arms."""
    return np.zeros((n, 8, 3, 3)), np.zeros((n, 5, 3)), np.zeros((2, 3, 3)), np.zeros((5, 3))


@njit(cache=True)
def dual_compensation(
    xa,
    q_r,
    qd_r,
    qdd_r,
    out,
    pn,
    ob,
    flags,
    fsh,
    xd,
    ao,
    ws3,
    wv,
    D,
    Cm,
    dD,
    J,
    t3,
    t4,
    A3,
    V3,
    G3,
    G,
):  # pragma: no cover - compiled
    """``u_add`` (3 per arm) into ``out`` at the arm-major state ``xa``.

    ``pn`` (n_arms, N_PARAMS) the nominal arms, ``ob`` the packed object.  With
    ``flags[FLAG_SHARES]`` (the arms hold an object, of any mass) the shares ``fsh``
    (n_arms, 3) are the minimum-effort split of the object wrench on the desired
    motion (two arms: :func:`cooplift.plants.dual_arm.desired_loads`, on the object's
    grasp geometry; another number: :func:`narm_shares`); otherwise ``fsh`` is used as
    given (zeros).  The rest are workspaces.
    """
    n = pn.shape[0]
    if flags[FLAG_SHARES] != 0.0 and n == 2:
        for k in range(2):
            for j in range(3):
                xd[6 * k + j] = q_r[3 * k + j]
                xd[6 * k + 3 + j] = qd_r[3 * k + j]
        DA.desired_loads(
            pn[0], pn[1], ob, xd, qdd_r, flags[FLAG_SHARE_INERTIA] != 0.0, ao, fsh, ws3, wv
        )
    elif flags[FLAG_SHARES] != 0.0:
        narm_shares(pn, ob, q_r, qd_r, qdd_r, flags[FLAG_SHARE_INERTIA] != 0.0, fsh, A3, V3, G3, G)
    for k in range(n):
        p = pn[k]
        o = 6 * k
        SK.arm_compensation(
            p,
            xa[o : o + 6],
            qd_r[3 * k : 3 * k + 3],
            qdd_r[3 * k : 3 * k + 3],
            flags,
            D,
            Cm,
            dD,
            t4,
            t3,
        )
        ARM.jacobian(p, xa[o : o + 3], J)
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += J[m, j] * fsh[k, m]
            out[3 * k + j] = t3[j] - acc


_kernelcache.refresh(globals())
