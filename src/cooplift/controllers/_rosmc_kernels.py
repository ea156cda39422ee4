"""Compiled kernel of the ROSMC integral sliding surface (Paper A; models.md §4).

:class:`cooplift.controllers.rosmc.IntegralSlidingSurface` and the cascade law's
kernel (:func:`cooplift.controllers._quad_kernels.cascade_wrench`) call
:func:`sliding_input`, so the surface and its switching term exist once.
"""

from __future__ import annotations

from numba import njit

from cooplift import _kernelcache
from cooplift._linalg import solve3

#: Memory of one surface: started (0/1), time of the last step, e(0) (6), the
#: accumulated integral (6) and the last integrand ``(A - B K) e`` (6).
S_STARTED, S_T_PREV, S_E0, S_INTEGRAL, S_RATE = 0, 1, 2, 8, 14
SURF_SIZE = 20


@njit(cache=True, inline="always")
def sliding_input(mem, o, t, e, Acl, G, GB, ks, eta, phi, s, sw, w6, w3, LU):
    """One step of the integral sliding surface whose memory starts at ``mem[o]``.

    ``s = G [e - e(0) - integral]`` (the integral of ``Acl e`` accumulated with the
    rectangle rule at the control instants, ``Acl = A - B K`` of this step) into ``s``,
    and the switching input ``-(G B)^-1 [k_s s + eta sat(s / Phi)]`` into ``sw``.
    ``w6`` (6,), ``w3`` (3,), ``LU`` (3, 3) are workspaces.
    """
    if mem[o + S_STARTED] == 0.0:
        mem[o + S_STARTED] = 1.0
        for j in range(6):
            mem[o + S_E0 + j] = e[j]
            mem[o + S_INTEGRAL + j] = 0.0
    else:
        dt = t - mem[o + S_T_PREV]
        for j in range(6):
            mem[o + S_INTEGRAL + j] = mem[o + S_INTEGRAL + j] + dt * mem[o + S_RATE + j]
    mem[o + S_T_PREV] = t
    for r in range(6):
        acc = 0.0
        for c in range(6):
            acc += Acl[r, c] * e[c]
        mem[o + S_RATE + r] = acc
    for j in range(6):
        w6[j] = e[j] - mem[o + S_E0 + j] - mem[o + S_INTEGRAL + j]
    for r in range(3):
        acc = 0.0
        for c in range(6):
            acc += G[r, c] * w6[c]
        s[r] = acc
    for r in range(3):
        w3[r] = ks * s[r] + eta[r] * min(max(s[r] / phi, -1.0), 1.0)
    solve3(GB, w3, sw, LU)
    for r in range(3):
        sw[r] = -sw[r]


_kernelcache.refresh(globals())
