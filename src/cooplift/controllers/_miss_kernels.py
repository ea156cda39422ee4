"""Compiled kernel of the mixed SDRE-SMC law (MiSS, models.md §7) of several arms.

:class:`cooplift.controllers.miss.MiSS` (and the nominal
:class:`~cooplift.controllers.stacked.StackedSDRE`, its zero-gain case) call
:func:`miss_update`, and the compiled engine composes it, so the law, its
sliding surface and the surface integrator exist once.
"""

from __future__ import annotations

from numba import njit

from cooplift import _kernelcache
from cooplift.controllers import _robust_kernels as RB
from cooplift.controllers._compensation_kernels import dual_compensation
from cooplift.controllers._sdre_kernels import sdre_gain
from cooplift.plants import arm_kernels as ARM

#: Named layout of the ``cfg`` record: boundary layer, control period, compensation
#: in the kernel, full diagnostics (sliding_surface, u_switch, riccati_held) or the held count.
C_PHI, C_DT, C_COMP, C_FULL = range(4)
N_CFG = 4


@njit(cache=True)
def miss_design(x, am, pn, xa, Ak, Bk, Dk, Dinvk, Cm, dD):  # pragma: no cover - compiled
    """Nominal SDC ``(A, B)`` of every arm at plant-order ``x`` (``Dk`` gets ``D(q)``)."""
    for j in range(am.shape[0]):
        xa[j] = x[am[j]]
    for k in range(pn.shape[0]):
        ARM.sdc(pn[k], xa[6 * k : 6 * k + 6], Ak[k], Bk[k], Dk[k], Dinvk[k], Cm, dD)


@njit(cache=True)
def miss_update(
    t,
    x,
    q_r,
    qd_r,
    qdd_r,
    u,
    diag,
    am,
    pn,
    Q,
    R,
    Rinv,
    ksig,
    cols,
    cfg,
    comp,
    fs,
    ist,
    Ps,
    SA,
    SB,
    SQ,
    SR,
    given,
    Plast,
    mode,
    held,
    istat,
    fstat,
    z,
    e0,
    Ak,
    Bk,
    Dk,
    Dinvk,
    Cm,
    dD,
    xa,
    e,
    t3,
    t6,
    G,
    w6,
    cu,
):  # pragma: no cover
    """Standard controller slot of :class:`~cooplift.controllers.miss.MiSS`.

    ``u = -R^-1 B' K e + u_add - K_sigma sat(s / Phi)``, ``s = D (e - e(0) - z)[3:6]``,
    ``z += dt (A - B R^-1 B' K) e``.  ``diag``: sliding_surface (3n), u_switch
    (3n), riccati_held (1); or riccati_held alone when ``cfg[C_FULL]`` is 0.
    """
    n = pn.shape[0]
    miss_design(x, am, pn, xa, Ak, Bk, Dk, Dinvk, Cm, dD)
    req = RB.arms_riccati(
        Ak, Bk, Q, R, cols, SA, SB, SQ, SR, fs, ist, Ps, given, Plast, mode, held, istat, fstat
    )
    if req != 0:
        return req
    for k in range(n):
        for j in range(3):
            e[k, j] = xa[6 * k + j] - q_r[3 * k + j]
            e[k, 3 + j] = xa[6 * k + 3 + j] - qd_r[3 * k + j]
    if mode[RB.M_E0] == 0:
        for k in range(n):
            for j in range(6):
                e0[k, j] = e[k, j]
        mode[RB.M_E0] = 1
    full = cfg[C_FULL] != 0.0
    for k in range(n):
        P = Plast[k]
        sdre_gain(P, Bk[k], Rinv[k], t6, G)  # G = R^-1 (B' P); u_opt = -(G e)
        for r in range(3):
            acc = 0.0
            for c in range(6):
                acc += G[r, c] * e[k, c]
            t3[r] = -acc
        for j in range(6):
            w6[j] = e[k, j] - e0[k, j] - z[k, j]
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += Dk[k, r, c] * w6[3 + c]
            usw = -ksig[r] * min(max(acc / cfg[C_PHI], -1.0), 1.0)
            u[3 * k + r] = t3[r] + usw
            if full:
                diag[3 * k + r] = acc
                diag[3 * n + 3 * k + r] = usw
        for r in range(6):  # z(t + dt) = z(t) + dt (A - B G) e
            acc = 0.0
            for c in range(6):
                bg = 0.0
                for m in range(3):
                    bg += Bk[k, r, m] * G[m, c]
                acc += (Ak[k, r, c] - bg) * e[k, c]
            w6[r] = acc
        for r in range(6):
            z[k, r] += cfg[C_DT] * w6[r]
    diag[6 * n if full else 0] = held[0]
    if cfg[C_COMP] != 0.0:
        dual_compensation(xa, q_r, qd_r, qdd_r, cu, *comp)
        for j in range(3 * n):
            u[j] += cu[j]
    RB.step_done(given, mode)
    return 0


_kernelcache.refresh(globals())
