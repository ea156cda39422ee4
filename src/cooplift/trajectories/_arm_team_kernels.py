"""Compiled kernels of the arm-team references (:mod:`cooplift.trajectories.arm_team`).

:class:`~cooplift.trajectories.arm_team.ObjectPath` and
:class:`~cooplift.trajectories.arm_team.TeamJointReference` call these functions in
Python, and the compiled engine composes :func:`reference_evaluate`, so the reference is
written once and both engines evaluate it to the same bits.

Layouts: the path record ``path = (t_start [s], duration [s])`` with the waypoints
``wp`` (W, 3) [m]; the joint reference is a cubic Hermite spline on a uniform grid
``times[i] = i dt`` (``grid = (dt [s], t_final [s])``), held as the coefficients
``coef`` (steps, 4, n) of ``c0 + c1 s + c2 s^2 + c3 s^3`` on each interval
(``s = t - times[i]``).
"""

from __future__ import annotations

from numba import njit

from cooplift import _kernelcache


@njit(cache=True)
def quintic_scaling(t, t_start, duration):
    """``(s, sd, sdd)`` of the rest-to-rest time scaling ``s(tau) = 10 tau^3 - 15 tau^4 +
    6 tau^5``, ``tau = (t - t_start) / duration`` clipped to ``[0, 1]`` (held before and
    after the move); ``sd``, ``sdd`` its first two time derivatives [1/s, 1/s^2]."""
    tau = min(max((t - t_start) / duration, 0.0), 1.0)
    s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    if 0.0 < tau < 1.0:
        sd = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / duration
        sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (duration * duration)
    else:
        sd = 0.0
        sdd = 0.0
    return s, sd, sdd


@njit(cache=True)
def path_segment(s, nseg):
    """Segment ``i`` and the fraction ``lam`` along it of the path parameter ``s`` in [0, 1]."""
    sigma = s * nseg
    i = min(int(sigma), nseg - 1)
    return i, sigma - i


@njit(cache=True)
def path_position(t, wp, path, out):
    """The object's centre of mass on the path at ``t`` into ``out`` (3) [m]."""
    nseg = wp.shape[0] - 1
    s, _, _ = quintic_scaling(t, path[0], path[1])
    i, lam = path_segment(s, nseg)
    for r in range(3):
        out[r] = wp[i, r] + lam * (wp[i + 1, r] - wp[i, r])


@njit(cache=True)
def hermite_evaluate(t, grid, coef, q, qd, qdd):
    """The spline's value and first two derivatives at ``t`` (clipped to the grid)."""
    dt = grid[0]
    steps = coef.shape[0]
    tc = min(max(t, 0.0), grid[1])
    i = min(int(tc / dt), steps - 1)
    if i > 0 and i * dt > tc:
        i -= 1
    s = tc - i * dt
    for j in range(q.shape[0]):
        c0 = coef[i, 0, j]
        c1 = coef[i, 1, j]
        c2 = coef[i, 2, j]
        c3 = coef[i, 3, j]
        q[j] = ((c3 * s + c2) * s + c1) * s + c0
        qd[j] = (3.0 * c3 * s + 2.0 * c2) * s + c1
        qdd[j] = 6.0 * c3 * s + 2.0 * c2


@njit(cache=True)
def reference_evaluate(t, q, qd, qdd, task, grid, coef, wp, path):
    """Standard trajectory slot: the arms' joint references and the object's position.

    ``params = (grid, coef, wp, path)`` (see the module).  Always ``True``: the
    reference was integrated when it was built."""
    hermite_evaluate(t, grid, coef, q, qd, qdd)
    tc = min(max(t, 0.0), grid[1])
    path_position(tc, wp, path, task)
    return True


_kernelcache.refresh(globals())
