"""Compiled kernels of the pose trajectories (:mod:`cooplift.trajectories.spatial`).

The Python classes call :func:`pose_eval` on their record (``kernel_record()``)
and the composed compiled loop calls :func:`pose_reference`, so each formula exists once.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache

#: Record layout: ``[TRAJ_SPIRAL, r, w, z0, climb, cx, cy, yaw]``,
#: ``[TRAJ_QUINTIC, T, t0, start(4), goal(4)]`` or ``[TRAJ_HOLD, pose(4)]``.
TRAJ_SPIRAL = 0.0
TRAJ_QUINTIC = 1.0
TRAJ_HOLD = 2.0
TRAJ_SIZE = 12


@njit(cache=True)
def quintic_profile(tau):
    """Rest-to-rest quintic ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its first two
    derivatives with respect to ``tau`` (clamped to ``[0, 1]``)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    t3 = math.pow(tau, 3.0)
    return (
        10 * t3 - 15 * t3 * tau + 6 * t3 * t2,
        30 * t2 - 60 * t3 + 30 * t2 * t2,
        60 * tau - 180 * t2 + 120 * t3,
    )


@njit(cache=True)
def pose_eval(traj, t, pos, vel, acc):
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
        s, ds, dds = quintic_profile((t - traj[2]) / T)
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


@njit(cache=True, inline="always")
def pose_reference(t, q, qd, qdd, task, rec):
    """Standard trajectory slot: the pose of record ``rec`` (:func:`pose_eval`) and
    ``task = (x, y, z)``."""
    pose_eval(rec, t, q, qd, qdd)
    for j in range(3):
        task[j] = q[j]
    return True


_kernelcache.refresh(globals())
