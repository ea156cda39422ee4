"""Compiled kernels of the SDRE tracking law and the arm's compensation (models.md §3, §5).

:class:`cooplift.controllers.sdre.SDRETracking` and
:class:`~cooplift.controllers.sdre.ArmCompensation` call these functions, and
the compiled engine composes :func:`arm_sdre_update`, so each formula exists once.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache
from cooplift.plants import arm_kernels as ARM
from cooplift.riccati import kernels as RK

#: Request code of :func:`arm_sdre_update`: the warm Riccati step was not accepted.
REQUEST_SOLVE = 1

#: Modes of the ``mode`` state entry.
MODE_WARM, MODE_GIVEN = 0, 1

#: Named layout of the ``flags`` record: friction compensation, model feed-forward.
FLAG_FRICTION, FLAG_FEEDFORWARD = 0, 1


@njit(cache=True, inline="always")
def sdre_feedback(P, B, Rinv, e, xs, tmp, u):
    """``u = -(R^-1 (B' (P e)))``; ``xs`` (n,) and ``tmp`` (m,) are workspaces."""
    n = e.shape[0]
    m = u.shape[0]
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += P[r, c] * e[c]
        xs[r] = acc
    for r in range(m):
        acc = 0.0
        for c in range(n):
            acc += B[c, r] * xs[c]
        tmp[r] = acc
    for r in range(m):
        acc = 0.0
        for c in range(m):
            acc += Rinv[r, c] * tmp[c]
        u[r] = -acc


@njit(cache=True, inline="always")
def sdre_gain(P, B, Rinv, BtP, K):
    """The SDRE gain ``K = R^-1 (B' P)`` (m, n) of the step's Riccati solution ``P`` (n, n);
    ``BtP`` (m, n) receives ``B' P``."""
    n = B.shape[0]
    m = B.shape[1]
    for a in range(m):
        for c in range(n):
            acc = 0.0
            for k in range(n):
                acc += B[k, a] * P[k, c]
            BtP[a, c] = acc
    for a in range(m):
        for c in range(n):
            acc = 0.0
            for k in range(m):
                acc += Rinv[a, k] * BtP[k, c]
            K[a, c] = acc


@njit(cache=True, inline="always")
def arm_compensation(p, x, qd_r, qdd_r, flags, D, Cm, dD, tmp, out):
    """``u_add = G(q) [+ b_nv(qd)] [+ D qdd_r + (C + diag b_v) qd_r]`` into ``out`` (3,).

    The model is the controller's (packed parameters ``p``), evaluated at the
    measured state ``x``; ``tmp`` (3,) is a workspace.
    """
    ARM.gravity(p, x[:3], out)
    if flags[FLAG_FRICTION] != 0.0:
        ARM.friction_nonviscous(p, x[3:], tmp)
        for j in range(3):
            out[j] = out[j] + tmp[j]
    if flags[FLAG_FEEDFORWARD] != 0.0:
        ARM.mass_matrix(p, x[:3], D)
        ARM.coriolis_matrix(p, x[:3], x[3:], dD, Cm)
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += D[r, c] * qdd_r[c] + Cm[r, c] * qd_r[c]
            out[r] = out[r] + (acc + p[ARM.BV1 + r] * qd_r[r])


@njit(cache=True, inline="always")
def arm_sdre_update(
    t,
    x,
    q_r,
    qd_r,
    qdd_r,
    u,
    diag,
    p,
    Q,
    R,
    Rinv,
    flags,
    fs,
    ist,
    P,
    Pgiven,
    Plast,
    mode,
    held,
    A,
    B,
    D,
    Dinv,
    Cm,
    dD,
    e,
    xs,
    tmp,
    comp,
):
    """Standard controller slot: SDRE tracking of one arm plus its compensation.

    ``params = (p_ctrl, Q, R, Rinv, flags)``;
    ``state = (fs, ist, P, Pgiven, Plast, mode, held, A, B, D, Dinv, Cm, dD, e, xs, tmp, comp)``
    with ``fs, ist, P`` the arrays of the controller's
    :class:`~cooplift.riccati.WarmCARE` (:meth:`~cooplift.riccati.WarmCARE.kernel_state`).
    Returns :data:`REQUEST_SOLVE` when the warm Riccati step is not accepted;
    the controller's ``on_request`` then solves in Python, puts the solution
    (or the held one) in ``Pgiven``, sets ``mode`` to ``MODE_GIVEN`` and this
    function is called again for the same step.
    """
    ARM.sdc(p, x, A, B, D, Dinv, Cm, dD)
    if mode[0] == MODE_WARM:
        if not RK.warm_solve_blocks(A, B, Q, R, fs, ist)[1]:
            return REQUEST_SOLVE
        Puse = P
        for r in range(P.shape[0]):
            for c in range(P.shape[1]):
                Plast[r, c] = P[r, c]
        held[0] = 0.0
        mode[1] = 1  # a solution exists
    else:
        Puse = Pgiven
        mode[0] = MODE_WARM
    for j in range(3):
        e[j] = x[j] - q_r[j]
        e[3 + j] = x[3 + j] - qd_r[j]
    sdre_feedback(Puse, B, Rinv, e, xs, tmp, u)
    arm_compensation(p, x, qd_r, qdd_r, flags, D, Cm, dD, tmp, comp)
    for j in range(3):
        u[j] = u[j] + comp[j]
    diag[0] = held[0]
    if not math.isfinite(diag[0]):
        diag[0] = 0.0
    return 0


_kernelcache.refresh(globals())
