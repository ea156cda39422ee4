"""Compiled disturbance kernels of the standard ``force`` slot (see ``KERNEL_SIGNATURES``).

The wind classes (:mod:`cooplift.disturbances.wind`, :mod:`~cooplift.disturbances.dryden`)
call :func:`gust_profile` and :func:`turbulence` themselves and offer :func:`wind_velocity`
on their record (``compiled()``), so each formula exists once.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache

#: Record of :func:`wind_velocity`: constant part (3), gust amplitude (3), gust start,
#: rise time and end of plateau, gust on (0/1), turbulence on (0/1), turbulence sample time.
W_CONST, W_AMP, W_T0, W_TG, W_T1, W_GUST, W_TURB, W_DT = 0, 3, 6, 7, 8, 9, 10, 11
WIND_SIZE = 12


@njit(cache=True, inline="always")
def no_force(t, x, d):
    """The zero disturbance: ``d`` is left at zero (the engine allocates it zeroed)."""
    return


@njit(cache=True)
def gust_profile(t, t0, tg, t1):
    """The 1 - cos gust shape in ``[0, 1]`` (models.md §4): rise on ``[t0, t0 + tg]``,
    plateau to ``t1``, mirrored decay on ``[t1, t1 + tg]``, zero outside."""
    if t <= t0 or t >= t1 + tg:
        return 0.0
    if t < t0 + tg:
        return 0.5 * (1.0 - math.cos(math.pi * (t - t0) / tg))
    if t <= t1:
        return 1.0
    return 0.5 * (1.0 + math.cos(math.pi * (t - t1) / tg))


@njit(cache=True)
def turbulence(table, dt, t, out):
    """Turbulence samples ``table`` (K, 3) on the grid ``k dt``, interpolated linearly at
    ``t`` into ``out`` (NaN past the table's end: a failure, never a made-up wind)."""
    s = max(t, 0.0) / dt
    k = math.floor(s)
    if k + 1 >= table.shape[0]:
        for j in range(3):
            out[j] = math.nan
        return
    a = s - k
    for j in range(3):
        out[j] = (1.0 - a) * table[k, j] + a * table[k + 1, j]


@njit(cache=True, inline="always")
def wind_velocity(t, x, d, rec, table, tmp):
    """Standard ``force`` slot of the wind models: ``d = constant + gust(t) [+ turbulence(t)]``
    (record layout ``W_*``; ``table`` the turbulence samples, ``tmp`` (3,) a workspace)."""
    prof = 0.0
    if rec[W_GUST] != 0.0:
        prof = gust_profile(t, rec[W_T0], rec[W_TG], rec[W_T1])
    for j in range(3):
        d[j] = rec[W_CONST + j] + prof * rec[W_AMP + j]
    if rec[W_TURB] != 0.0:
        turbulence(table, rec[W_DT], t, tmp)
        for j in range(3):
            d[j] = d[j] + tmp[j]


@njit(cache=True, inline="always")
def shifted_wind_velocity(t, x, d, rec, table, off, tmp):
    """:func:`wind_velocity` at ``t + off[0]``: a wind of a global timeline seen from a
    run that starts at ``off[0]`` (the later parts of Paper A's mission)."""
    wind_velocity(t + off[0], x, d, rec, table, tmp)


_kernelcache.refresh(globals())
