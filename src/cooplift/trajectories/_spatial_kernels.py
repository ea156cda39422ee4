"""Compiled kernels of the pose trajectories (:mod:`cooplift.trajectories.spatial`,
:mod:`cooplift.trajectories.mission`).

The Python classes call :func:`pose_eval` (:func:`hermite_eval`) on their record
(``kernel_record()``) and the composed compiled loop calls :func:`pose_reference`, or
:func:`stacked_reference` on *programs* (piecewise, time-shifted, stacked poses), so
each formula exists once.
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
#: ``[TRAJ_HERMITE, T, t0, p0(4), v0(4), p1(4), v1(4), c(6 x 4, row-major)]``
#: (:class:`~cooplift.trajectories.mission.HermitePose`).
TRAJ_HERMITE = 3.0
HERMITE_SIZE = 43
#: A program row: ``[start, shift, record(HERMITE_SIZE)]``: active from ``start`` (global
#: time of its program) to the next row's, evaluated at that time plus ``shift``.
ROW_START, ROW_SHIFT, ROW_REC = 0, 1, 2
ROW_SIZE = 2 + HERMITE_SIZE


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


@njit(cache=True)
def hermite_eval(rec, t, pos, vel, acc):
    """The quintic Hermite piece of record ``rec`` (``TRAJ_HERMITE``) at ``t``: outside its
    interval the nearer end state continues at its own constant velocity."""
    T = rec[1]
    t0 = rec[2]
    tau = (t - t0) / T
    if tau <= 0.0 or tau >= 1.0:
        o = 3 if tau <= 0.0 else 11  # p0, v0 or p1, v1
        dt = t - t0 if tau <= 0.0 else t - t0 - T
        for j in range(4):
            vel[j] = rec[o + 4 + j]
            pos[j] = rec[o + j] + rec[o + 4 + j] * dt
            acc[j] = 0.0
        return
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    t5 = t4 * tau
    c = rec[19:43]
    for j in range(4):
        c0 = c[j]
        c1 = c[4 + j]
        c2 = c[8 + j]
        c3 = c[12 + j]
        c4 = c[16 + j]
        c5 = c[20 + j]
        pos[j] = c0 + c1 * tau + c2 * t2 + c3 * t3 + c4 * t4 + c5 * t5
        vel[j] = (c1 + 2.0 * tau * c2 + 3.0 * t2 * c3 + 4.0 * t3 * c4 + 5.0 * t4 * c5) / T
        acc[j] = (2.0 * c2 + 6.0 * tau * c3 + 12.0 * t2 * c4 + 20.0 * t3 * c5) / (T * T)


@njit(cache=True, inline="always")
def program_eval(rows, nrows, off, t, pos, vel, acc):
    """Pose of a program (``rows[:nrows]``, :data:`ROW_SIZE` each, increasing starts) at
    ``t``: the time ``t + off`` selects the last row that has started (the first if
    none), which is evaluated at that time plus its shift."""
    t1 = t + off
    i = 0
    for r in range(1, nrows):
        if rows[r, ROW_START] <= t1:
            i = r
    rec = rows[i, ROW_REC:]
    tt = t1 + rows[i, ROW_SHIFT]
    if rec[0] == TRAJ_HERMITE:
        hermite_eval(rec, tt, pos, vel, acc)
    else:
        pose_eval(rec, tt, pos, vel, acc)


@njit(cache=True, inline="always")
def stacked_reference(t, q, qd, qdd, task, offs, nrows, rows, w):
    """Standard trajectory slot of pose programs side by side
    (:class:`~cooplift.trajectories.spatial.Stacked`): program ``k`` (``rows[k]``,
    ``nrows[k]`` rows, time offset ``offs[k]``) gives ``q[4 k : 4 k + 4]`` and its rates,
    ``task[3 k : 3 k + 3]`` its position; ``w`` (3, 4) is a workspace."""
    for k in range(offs.shape[0]):
        program_eval(rows[k], nrows[k], offs[k], t, w[0], w[1], w[2])
        for j in range(4):
            q[4 * k + j] = w[0, j]
            qd[4 * k + j] = w[1, j]
            qdd[4 * k + j] = w[2, j]
        for j in range(3):
            task[3 * k + j] = w[0, j]
    return True


_kernelcache.refresh(globals())
