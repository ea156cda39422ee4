"""Compiled kernels of the planar references: time scalings, straight lines, joint references.

The Python classes of :mod:`cooplift.trajectories.profiles` and
:mod:`cooplift.trajectories.planar` call these functions, and the compiled
engine composes them, so each formula exists once.  ``@njit(cache=True)``, no LAPACK.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift import _kernelcache
from cooplift.plants import arm_kernels as ARM

TWO_PI = 2.0 * math.pi

#: Profile codes (one per time scaling of :mod:`cooplift.trajectories.profiles`).
PROFILE_QUINTIC = 0.0
PROFILE_LITERAL = 1.0

#: Named layout of a straight line's record ``path`` (see :func:`line_record`).
PATH_X0, PATH_Y0, PATH_X1, PATH_Y1, PATH_PHI, PATH_T, PATH_EXTRAP, PATH_PROFILE = range(8)
PATH_SIZE = 8

#: Return codes of :func:`joint_reference`.
REF_OK, REF_UNREACHABLE, REF_SINGULAR = 0, 1, 2


@njit(cache=True, inline="always")
def quintic(T, extrapolate, t):
    """Rest-to-rest quintic ``(s, s', s'')`` at ``t`` for duration ``T``."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T and not extrapolate:
        return 1.0, 0.0, 0.0
    tau = t / T
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / (T * T)
    return s, ds, dds


@njit(cache=True, inline="always")
def literal_paper_b(T, t):
    """Paper B's OCR'd polynomial ``(s, s', s'')`` at ``t`` for duration ``T``."""
    tau = max(t, 0.0) / T
    s = 6.625 * tau**4 - 12.125 * tau**3 + 6.25 * tau**2
    ds = (26.5 * tau**3 - 36.375 * tau**2 + 12.5 * tau) / T
    dds = (79.5 * tau**2 - 72.75 * tau + 12.5) / (T * T)
    return s, ds, dds


@njit(cache=True, inline="always")
def profile(code, T, extrapolate, t):
    """The time scaling with profile ``code`` (``PROFILE_*``)."""
    if code == PROFILE_QUINTIC:
        return quintic(T, extrapolate != 0.0, t)
    return literal_paper_b(T, t)


@njit(cache=True, inline="always")
def line_pose(path, dx, dy, dphi, t, pose, vel, acc):
    """Pose, velocity and acceleration of the (offset) straight line at ``t``."""
    s, ds, dds = profile(path[PATH_PROFILE], path[PATH_T], path[PATH_EXTRAP], t)
    ax = path[PATH_X0] + dx
    ay = path[PATH_Y0] + dy
    ddx = (path[PATH_X1] + dx) - ax
    ddy = (path[PATH_Y1] + dy) - ay
    pose[0] = ax + ddx * s
    pose[1] = ay + ddy * s
    pose[2] = path[PATH_PHI] + dphi
    vel[0] = ddx * ds
    vel[1] = ddy * ds
    vel[2] = 0.0
    acc[0] = ddx * dds
    acc[1] = ddy * dds
    acc[2] = 0.0


@njit(cache=True, inline="always")
def mat3_vec(M, v, out):
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]


@njit(cache=True, inline="always")
def joint_reference(p_kin, pose, vel, acc, elbow_up, q, qd, qdd, J, Jinv, v3):
    """``q`` by IK, ``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)``; returns ``REF_*``."""
    if not ARM.inverse_kinematics(p_kin, pose[0], pose[1], pose[2], elbow_up, q):
        return REF_UNREACHABLE
    ARM.jacobian(p_kin, q, J)
    det = ARM.inv3(J, Jinv)
    if abs(det) < 1e-9:
        return REF_SINGULAR
    mat3_vec(Jinv, vel, qd)
    ARM.jacobian_dot_qd(p_kin, q, qd, v3)  # (``vel`` may be ``v3``: consumed above)
    for j in range(3):
        v3[j] = acc[j] - v3[j]  # (``acc`` may be ``qdd``: read before written below)
    mat3_vec(Jinv, v3, qdd)
    return REF_OK


@njit(cache=True)
def unwrap_to_anchor(q, anchor, adt, t):
    """Shift each joint of ``q`` by the multiple of 2 pi nearest to the anchor row at ``t``.

    ``adt = inf`` means a single anchor row.
    """
    if adt < math.inf:
        idx = min(max(np.rint(t / adt), 0.0), anchor.shape[0] - 1.0)
    else:
        idx = 0.0
    a = anchor[int(idx)]
    for j in range(q.shape[0]):
        q[j] = q[j] + TWO_PI * np.rint((a[j] - q[j]) / TWO_PI)


@njit(cache=True, inline="always")
def line_reference(path, dx, dy, dphi, t, p_kin, elbow_up, q, qd, qdd, task, J, Jinv, s3, v3):
    """Joint reference of one arm on the (offset) line, before unwrapping; False if none.

    ``s3`` (3,) and a (3, 3) ``J``/``Jinv`` and ``v3`` (3,) are workspaces;
    ``task`` receives the end-effector target ``(x, y)``.
    """
    # pose in s3, velocity in v3, acceleration in qdd: joint_reference consumes each
    # before it overwrites the array (no allocation in the loop)
    line_pose(path, dx, dy, dphi, t, s3, v3, qdd)
    task[0] = s3[0]
    task[1] = s3[1]
    return joint_reference(p_kin, s3, v3, qdd, elbow_up, q, qd, qdd, J, Jinv, v3) == REF_OK


# ------------------------------------------------------------------
# ArmJointReference on a StraightLine as a trajectory of the compiled engine.
# params = (path record, p_kin, elbow_up, anchor, anchor_dt), state = (J, Jinv, s3, v3).
@njit(cache=True, inline="always")
def arm_line_evaluate(t, q, qd, qdd, task, path, p_kin, elbow_up, anchor, adt, J, Jinv, s3, v3):
    """Standard trajectory slot: the unwrapped joint reference at ``t``."""
    if not line_reference(
        path, 0.0, 0.0, 0.0, t, p_kin, elbow_up, q, qd, qdd, task, J, Jinv, s3, v3
    ):
        return False
    unwrap_to_anchor(q, anchor, adt, t)
    return True


_kernelcache.refresh(globals())
