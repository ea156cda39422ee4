"""Compiled kernel of the Moore–Penrose split and the rotor commands (models.md §2).

:class:`cooplift.allocation.moore_penrose.Allocator` and the quadrotor-team
controller kernel call :func:`rotor_speeds`, and the one-vehicle controller
:func:`vehicle_speeds`, so the formula exists once.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache


@njit(cache=True, inline="always")
def share(op, q, U, out):
    """Quadrotor ``q``'s own ``u_q = [W^-1 H^T (H W^-1 H^T)^-1]_q U`` (4,) into ``out``."""
    for a in range(4):
        out[a] = (
            op[4 * q + a, 0] * U[0]
            + op[4 * q + a, 1] * U[1]
            + op[4 * q + a, 2] * U[2]
            + op[4 * q + a, 3] * U[3]
        )


@njit(cache=True, inline="always")
def speed_squares(ginv, q, uq, out):
    """Quadrotor ``q``'s requested squared rotor speeds ``Gamma_q^-1 u_q`` into ``out``."""
    for a in range(4):
        out[a] = (
            ginv[q, a, 0] * uq[0]
            + ginv[q, a, 1] * uq[1]
            + ginv[q, a, 2] * uq[2]
            + ginv[q, a, 3] * uq[3]
        )


@njit(cache=True, inline="always")
def rotor_speeds(op, ginv, q, U, uq, out):
    """Quadrotor ``q``'s signed rotor speeds ``sign(w2) sqrt|w2|``, ``w2 = Gamma_q^-1 u_q``
    of the share ``u_q`` of the wrench ``U``, into ``out`` (4,); ``uq`` (4,) a workspace."""
    share(op, q, U, uq)
    vehicle_speeds(ginv, q, uq, out)


@njit(cache=True, inline="always")
def vehicle_speeds(ginv, q, uq, out):
    """Quadrotor ``q``'s signed rotor speeds ``sign(w2) sqrt|w2|``, ``w2 = Gamma_q^-1 u_q``,
    for its own wrench ``u_q`` (4,) into ``out`` (4,): a request below zero becomes a
    negative speed command that the actuator then clips (so the clipping is logged)."""
    speed_squares(ginv, q, uq, out)
    for a in range(4):
        w2 = out[a]
        sg = 1.0 if w2 > 0.0 else (-1.0 if w2 < 0.0 else 0.0)
        out[a] = sg * math.sqrt(abs(w2))


_kernelcache.refresh(globals())
