"""Compiled disturbance kernels of the standard ``force`` slot (see ``KERNEL_SIGNATURES``)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def no_force(t, x, d):
    """The zero disturbance: ``d`` is left at zero (the engine allocates it zeroed)."""
    return
