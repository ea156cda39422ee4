"""Compiled disturbance kernels of the standard ``force`` slot (see ``KERNEL_SIGNATURES``)."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def no_force(t, x, d):
    """The zero disturbance: ``d`` is left at zero (the engine allocates it zeroed)."""
    return


@njit(cache=True)
def gust_profile(t, t0, tg, t1):
    """The 1 - cos gust shape in ``[0, 1]`` (SPEC §4): rise on ``[t0, t0 + tg]``,
    plateau to ``t1``, mirrored decay on ``[t1, t1 + tg]``, zero outside."""
    if t <= t0 or t >= t1 + tg:
        return 0.0
    if t < t0 + tg:
        return 0.5 * (1.0 - math.cos(math.pi * (t - t0) / tg))
    if t <= t1:
        return 1.0
    return 0.5 * (1.0 + math.cos(math.pi * (t - t1) / tg))
