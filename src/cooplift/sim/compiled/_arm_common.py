"""Compiled building blocks shared by the arm closed loops.

Each function mirrors one piece of the reference Python path exactly (same
formulas, same order of operations where it matters), so that the compiled
loops reproduce :func:`cooplift.sim.simulate` to rounding:

- :func:`profile_eval`  <- :class:`cooplift.trajectories.profiles.Quintic`,
  :class:`~cooplift.trajectories.profiles.LiteralPaperB`;
- :func:`inverse_kinematics` <- :meth:`cooplift.plants.arm.PlanarArm.inverse_kinematics`;
- :func:`line_reference` <- :class:`cooplift.trajectories.planar.ArmJointReference`
  on a :class:`~cooplift.trajectories.planar.StraightLine`;
- :func:`rk4_inplace` <- :func:`cooplift.sim.rk4_step`.

All are ``@njit(cache=True)`` and call no LAPACK.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.plants import _arm_kernels as K

# layout of the ``path`` vector
PATH_X0, PATH_Y0, PATH_X1, PATH_Y1, PATH_PHI, PATH_T, PATH_EXTRAP, PATH_PROFILE = range(8)
PATH_SIZE = 8
TWO_PI = 2.0 * math.pi
PROFILE_QUINTIC = 0.0
PROFILE_LITERAL = 1.0

# loop return codes (shared by every compiled loop)
from cooplift.sim.compiled._status import (  # noqa: E402, F401
    RUN_BAD_REFERENCE,
    RUN_DIVERGED,
    RUN_DONE,
    RUN_NEED_SOLVE,
    RUN_NON_FINITE,
    RUN_NON_FINITE_COMMAND,
)


@njit(cache=True)
def profile_eval(path, t, out):
    """Time scaling ``(s, s', s'')`` of the path into ``out`` (3,)."""
    T = path[PATH_T]
    if path[PATH_PROFILE] == PROFILE_QUINTIC:
        if t <= 0.0:
            out[0] = 0.0
            out[1] = 0.0
            out[2] = 0.0
            return
        if t >= T and path[PATH_EXTRAP] == 0.0:
            out[0] = 1.0
            out[1] = 0.0
            out[2] = 0.0
            return
        tau = t / T
        out[0] = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        out[1] = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        out[2] = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / (T * T)
    else:
        tau = max(t, 0.0) / T
        out[0] = 6.625 * tau**4 - 12.125 * tau**3 + 6.25 * tau**2
        out[1] = (26.5 * tau**3 - 36.375 * tau**2 + 12.5 * tau) / T
        out[2] = (79.5 * tau**2 - 72.75 * tau + 12.5) / (T * T)


@njit(cache=True)
def inverse_kinematics(p, x, y, phi, elbow_up, q):
    """Closed-form IK into ``q``; returns False when the pose is unreachable.

    Same branch rule as the Python method: ``elbow_up`` picks the solution
    with the higher elbow, ties broken towards ``q2 < 0`` (up) / ``q2 > 0``.
    """
    l1 = p[0]
    l2 = p[1]
    l3 = p[2]
    wx = x - p[13] - l3 * math.cos(phi)
    wy = y - p[14] - l3 * math.sin(phi)
    r2 = wx * wx + wy * wy
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    tol = 1e-12
    if c2 > 1.0 + tol or c2 < -1.0 - tol:
        return False
    c2 = min(1.0, max(-1.0, c2))
    best_y = 0.0
    best_s = 0.0
    best_q1 = 0.0
    best_q2 = 0.0
    for k in range(2):
        sign = 1.0 if k == 0 else -1.0
        q2 = sign * math.acos(c2)
        q1 = math.atan2(wy, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        ey = p[14] + l1 * math.sin(q1)
        if k == 0:
            take = True
        elif elbow_up:
            take = ey > best_y or (ey == best_y and -sign > best_s)
        else:
            take = ey < best_y or (ey == best_y and -sign < best_s)
        if take:
            best_y = ey
            best_s = -sign
            best_q1 = q1
            best_q2 = q2
    q1 = math.atan2(math.sin(best_q1), math.cos(best_q1))
    q[0] = q1
    q[1] = best_q2
    q[2] = phi - q1 - best_q2
    return True


@njit(cache=True)
def mat3_vec(M, v, out):
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]


@njit(cache=True)
def line_reference(path, dx, dy, dphi, t, p_kin, elbow_up, q, qd, qdd, task, J, Jinv, s3, v3):
    """Joint reference of one arm following the (offset) line; False if unreachable.

    ``dx, dy, dphi`` shift the line (grasp offsets of a shared object).
    ``s3`` and ``v3`` are (3,) workspaces.
    """
    profile_eval(path, t, s3)
    s = s3[0]
    ds = s3[1]
    dds = s3[2]
    x0 = path[PATH_X0] + dx
    y0 = path[PATH_Y0] + dy
    ddx = path[PATH_X1] - path[PATH_X0]
    ddy = path[PATH_Y1] - path[PATH_Y0]
    x = x0 + ddx * s
    y = y0 + ddy * s
    phi = path[PATH_PHI] + dphi
    if not inverse_kinematics(p_kin, x, y, phi, elbow_up, q):
        return False
    K.jacobian(p_kin, q, J)
    det = K.inv3(J, Jinv)
    if abs(det) < 1e-9:
        return False
    v3[0] = ddx * ds
    v3[1] = ddy * ds
    v3[2] = 0.0
    mat3_vec(Jinv, v3, qd)
    K.jacobian_dot_qd(p_kin, q, qd, s3)
    v3[0] = ddx * dds - s3[0]
    v3[1] = ddy * dds - s3[1]
    v3[2] = 0.0 - s3[2]
    mat3_vec(Jinv, v3, qdd)
    task[0] = x
    task[1] = y
    return True


@njit(cache=True)
def unwrap_to_anchor(q, anchor, adt, t):
    """Shift each joint of ``q`` by the multiple of 2 pi nearest to the anchor row at ``t``.

    Mirrors :meth:`cooplift.trajectories.planar.ArmJointReference.__call__`;
    ``adt = inf`` means a single anchor row.
    """
    if adt < math.inf:
        idx = min(max(np.round(t / adt), 0.0), anchor.shape[0] - 1.0)
    else:
        idx = 0.0
    a = anchor[int(idx)]
    for j in range(q.shape[0]):
        q[j] = q[j] + TWO_PI * np.round((a[j] - q[j]) / TWO_PI)
