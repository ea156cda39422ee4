"""Compiled kernels of the quadrotor controllers (models.md §2-§4).

- :func:`law_sdc`: the rotational SDC factorisation at the law's nominal model (the
  plant's :func:`cooplift.plants._quad_kernels.euler_sdc`);
- :func:`cascade_wrench`: the SDRE cascade of
  :class:`~cooplift.controllers.quad_sdre.CascadedSDRELaw` (the ROSMC sliding terms of
  :class:`~cooplift.controllers.rosmc.ROSMCLaw` included), given the step's Riccati
  solution;
- :func:`team_update`: the standard controller slot of
  :class:`~cooplift.controllers.quad_sdre.DecentralisedTeamController`: every law's
  sensing, SDC, warm Riccati step and wrench, the Moore-Penrose shares and the rotor
  commands;
- :func:`swarm_update`: the same for separate quadrotors, each on its own law
  (:class:`~cooplift.controllers.quad_sdre.SwarmController`).

The Python classes call the same kernels (``wrench``, ``update``), so each formula
exists once and both engines give the same bits.
"""

from __future__ import annotations

import math

from numba import njit

from cooplift import _kernelcache
from cooplift.allocation import kernels as ALLOC
from cooplift.controllers import _rosmc_kernels as SMK
from cooplift.controllers import _sdre_kernels as SK
from cooplift.plants import quad_kernels as QUAD
from cooplift.riccati import kernels as RK

#: Named layout of a law's parameter record ``lp``.
L_M, L_G, L_SIN_TILT, L_MIN_ACC = 0, 1, 2, 3
L_IX, L_IY, L_IZ, L_KA, L_JR = 4, 5, 6, 7, 10  # L_KA: K_fa, 3 entries
L_RATE_FF, L_RATE_FILTER, L_FROZEN, L_ROSMC = 11, 12, 13, 14
L_KS_T, L_ETA_T, L_PHI_T = 15, 16, 19  # eta: 3 entries
L_KS_R, L_ETA_R, L_PHI_R = 20, 21, 24
LP_SIZE = 25

#: Named layout of a law's memory: the gyroscopic coefficient Omega_bar, the two sliding
#: surfaces (``SMK.SURF_SIZE`` each) and the desired-rate filter
#: ``[have previous, t, phi_d, theta_d, rate_phi, rate_theta]``.
M_OMEGA_BAR, M_SURF_T, M_SURF_R, M_ATT = 0, 1, 1 + SMK.SURF_SIZE, 1 + 2 * SMK.SURF_SIZE
A_HAVE, A_T, A_PHI, A_THETA, A_RATE = 0, 1, 2, 3, 4  # offsets in the filter (A_RATE: 2)
MEM_SIZE = M_ATT + 6

#: Named layout of the sliding diagnostics ``sl``: s_trans, s_rot, switch_trans, switch_rot.
SL_S_T, SL_S_R, SL_SW_T, SL_SW_R = 0, 3, 6, 9
SL_SIZE = 12

#: Float workspace entries of :func:`cascade_wrench`.
WRENCH_WORK = 51

#: Named layout of the team record ``tr``: centralised (true state), COM offset non-zero,
#: noisy sensing.
T_CENTRAL, T_HAS_COM, T_NOISY = 0, 1, 2
TEAM_SIZE = 3

#: Requests of :func:`team_update` (``on_request``): refill the sensor-noise buffer, or
#: solve the Riccati equation of law ``code - REQUEST_SOLVE`` in Python (cold path, hold).
REQUEST_NOISE, REQUEST_SOLVE = 1, 2

#: Per-law Riccati mode of the step: solve warm, already solved, use the held solution.
MODE_WARM, MODE_SOLVED, MODE_HELD = 0, 1, 2

#: Solver counters ``cnt`` per law: calls, iterations, factorisations.
C_CALLS, C_ITS, C_FACT = 0, 1, 2


@njit(cache=True, inline="always")
def law_sdc(z, mm, lp, A, B):
    """The law's rotational SDC at its measured structure state ``z`` (memory ``mm``): the
    plant's :func:`cooplift.plants._quad_kernels.euler_sdc` with the law's nominal model."""
    QUAD.euler_sdc(
        z[0:6],
        lp[L_IX],
        lp[L_IY],
        lp[L_IZ],
        lp[L_KA],
        lp[L_KA + 1],
        lp[L_KA + 2],
        lp[L_JR],
        mm[M_OMEGA_BAR],
        A,
        B,
    )


@njit(cache=True, inline="always")
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always")
def desired_rates(t, phi_d, theta_d, mm, lp):
    """The desired roll and pitch rates: zero (models.md §3) or, with ``L_RATE_FF``, the
    backward differences of the desired angles between control steps, low-pass filtered
    with time constant ``L_RATE_FILTER`` (filter memory at ``mm[M_ATT]``)."""
    if lp[L_RATE_FF] == 0.0:
        return 0.0, 0.0
    f = mm[M_ATT : M_ATT + 6]
    if f[A_HAVE] != 0.0 and t > f[A_T]:
        dta = t - f[A_T]
        raw0 = (phi_d - f[A_PHI]) / dta
        raw1 = (theta_d - f[A_THETA]) / dta
        gain = dta / (lp[L_RATE_FILTER] + dta)
        f[A_RATE] = f[A_RATE] + gain * (raw0 - f[A_RATE])
        f[A_RATE + 1] = f[A_RATE + 1] + gain * (raw1 - f[A_RATE + 1])
    f[A_HAVE] = 1.0
    f[A_T] = t
    f[A_PHI] = phi_d
    f[A_THETA] = theta_d
    return f[A_RATE], f[A_RATE + 1]


@njit(cache=True, inline="always")
def _subsystem_input(A, Bp, K, xd, xdd, e, w6, out):
    """``out = B^+ (xdot_d - A x_d) - K e`` of one subsystem (``w6`` (6,) a workspace)."""
    for a in range(6):
        accv = 0.0
        for c in range(6):
            accv += A[a, c] * xd[c]
        w6[a] = xdd[a] - accv
    for a in range(3):
        acc1 = 0.0
        acc2 = 0.0
        for c in range(6):
            acc1 += Bp[a, c] * w6[c]
            acc2 += K[a, c] * e[c]
        out[a] = acc1 - acc2


@njit(cache=True, inline="always")
def _slide(mm, o, t, e, Acl, G, GB, ks, eta, phi, s, sw, w6, w3, LU, out):
    """Add the subsystem's switching input (surface memory at ``mm[o]``) to ``out``."""
    SMK.sliding_input(mm, o, t, e, Acl, G, GB, ks, eta, phi, s, sw, w6, w3, LU)
    for a in range(3):
        out[a] = out[a] + sw[a]


@njit(cache=True, inline="always")
def cascade_wrench(
    t,
    z,
    mm,
    P,
    Al,
    Bl,
    rpos,
    vel,
    acc,
    lp,
    At,
    Btp,
    Kt,
    Aclt,
    Gt,
    GBt,
    Rrinv,
    Bp,
    Gr,
    GBr,
    U,
    att,
    sl,
    wsp,
    w36,
    Aclr,
    LU,
):
    """The cascade's wrench ``U = (F, tau_phi, tau_theta, tau_psi)`` (models.md §3, §4).

    ``z`` the Euler state, ``mm`` the law's memory (``M_*``), ``P`` the step's rotational
    Riccati solution and ``Al``, ``Bl`` the step's SDC; ``rpos``, ``vel``, ``acc`` the
    pose reference (of the centre of mass) and its derivatives.  Translational data
    ``At``, ``Btp = B_t^+``, ``Kt``, ``Aclt = A_t - B_t K_t``, ``Gt = B_t^+``,
    ``GBt = G_t B_t``; rotational ``Rrinv``, ``Bp = B_r^+``, ``Gr``, ``GBr``.  Writes
    ``(phi_d, theta_d, psi_d)`` into ``att`` and, with ROSMC on, the sliding variables
    and switching inputs into ``sl`` (``SL_*``).  Workspaces: ``wsp`` (``WRENCH_WORK``),
    ``w36`` (2, 3, 6), ``Aclr`` (6, 6), ``LU`` (3, 3).
    """
    xd = wsp[0:6]
    xdd = wsp[6:12]
    et = wsp[12:18]
    er = wsp[18:24]
    xrd = wsp[24:30]
    xrdd = wsp[30:36]
    w6 = wsp[36:42]
    v = wsp[42:45]
    tau = wsp[45:48]
    w3 = wsp[48:51]
    BtP = w36[0]
    Kr = w36[1]
    m = lp[L_M]
    g = lp[L_G]
    stilt = lp[L_SIN_TILT]
    rosmc = lp[L_ROSMC] != 0.0
    # --- translational subsystem (order z, x, y): v = B^+ (xdot_d - A x_d) - K e [+ switch]
    for a in range(3):
        ax = (2, 0, 1)[a]
        xd[2 * a] = rpos[ax]
        xd[2 * a + 1] = vel[ax]
        xdd[2 * a] = vel[ax]
        xdd[2 * a + 1] = acc[ax]
    for j in range(6):
        et[j] = z[6 + j] - xd[j]
    _subsystem_input(At, Btp, Kt, xd, xdd, et, w6, v)
    if rosmc:
        _slide(
            mm,
            M_SURF_T,
            t,
            et,
            Aclt,
            Gt,
            GBt,
            lp[L_KS_T],
            lp[L_ETA_T : L_ETA_T + 3],
            lp[L_PHI_T],
            sl[SL_S_T : SL_S_T + 3],
            sl[SL_SW_T : SL_SW_T + 3],
            w6,
            w3,
            LU,
            v,
        )
    # --- thrust and desired attitude
    phi = z[0]
    theta = z[2]
    acc_z = max(v[0] + g, lp[L_MIN_ACC])
    F = m * acc_z / max(math.cos(phi) * math.cos(theta), 0.2)
    ux = m * v[1] / F
    uy = m * v[2] / F
    psi_d = rpos[3]
    sps = math.sin(psi_d)
    cps = math.cos(psi_d)
    s_phi = min(max(ux * sps - uy * cps, -stilt), stilt)
    phi_d = math.asin(s_phi)
    s_th = min(max((ux * cps + uy * sps) / math.cos(phi_d), -stilt), stilt)
    theta_d = math.asin(s_th)
    dphi_d, dtheta_d = desired_rates(t, phi_d, theta_d, mm, lp)
    # --- rotational subsystem: tau = B^+ (xdot_d - A x_d) - K e [+ switch], K = R^-1 B' P
    xrd[0] = phi_d
    xrd[1] = dphi_d
    xrd[2] = theta_d
    xrd[3] = dtheta_d
    xrd[4] = psi_d
    xrd[5] = vel[3]
    xrdd[0] = dphi_d
    xrdd[1] = 0.0
    xrdd[2] = dtheta_d
    xrdd[3] = 0.0
    xrdd[4] = vel[3]
    xrdd[5] = acc[3]
    for j in range(6):
        er[j] = z[j] - xrd[j]
    er[4] = _wrap(er[4])
    SK.sdre_gain(P, Bl, Rrinv, BtP, Kr)
    _subsystem_input(Al, Bp, Kr, xrd, xrdd, er, w6, tau)
    if rosmc:
        for a in range(6):
            for c in range(6):
                accv = 0.0
                for k in range(3):
                    accv += Bl[a, k] * Kr[k, c]
                Aclr[a, c] = Al[a, c] - accv
        _slide(
            mm,
            M_SURF_R,
            t,
            er,
            Aclr,
            Gr,
            GBr,
            lp[L_KS_R],
            lp[L_ETA_R : L_ETA_R + 3],
            lp[L_PHI_R],
            sl[SL_S_R : SL_S_R + 3],
            sl[SL_SW_R : SL_SW_R + 3],
            w6,
            w3,
            LU,
            tau,
        )
    U[0] = F
    U[1] = tau[0]
    U[2] = tau[1]
    U[3] = tau[2]
    att[0] = phi_d
    att[1] = theta_d
    att[2] = psi_d


@njit(cache=True, inline="always")
def com_reference(x, pos, com, has_com, R, rpos):
    """The payload-centre pose reference shifted to the composite centre of mass,
    ``p_d + R(q) c``, into ``rpos`` (4,); ``R`` (3, 3) a workspace."""
    for j in range(4):
        rpos[j] = pos[j]
    if has_com:
        QUAD.rotation(x[6:10], R)
        for j in range(3):
            rpos[j] = rpos[j] + (R[j, 0] * com[0] + R[j, 1] * com[1] + R[j, 2] * com[2])


@njit(cache=True, inline="always")
def team_commands(op, ginv, Ul, cmd, uq, ws):
    """Every vehicle's signed rotor speeds from its own law's wrench (``Ul`` (n_laws, 4):
    one law shared by all, or one per vehicle) into ``cmd`` (4 n)."""
    nq = op.shape[0] // 4
    nl = Ul.shape[0]
    for q in range(nq):
        ALLOC.rotor_speeds(op, ginv, q, Ul[q if nl > 1 else 0], uq, ws)
        for a in range(4):
            cmd[4 * q + a] = ws[a]


@njit(cache=True, inline="always")
def team_omega_bar(op, ginv, U, uq, ws):
    """``sum_q (w1 - w2 + w3 - w4)`` of the rotor speeds the split of ``U`` gives: the
    gyroscopic coefficient every vehicle computes from its own wrench (no messages)."""
    total = 0.0
    for q in range(op.shape[0] // 4):
        ALLOC.rotor_speeds(op, ginv, q, U, uq, ws)
        total += QUAD.omega_bar(ws)
    return total


@njit(cache=True, inline="always")
def law_riccati(ll, z, lp, Qr, Rr, FS, IST, mem, mode, held, Plast, A, B, cnt):
    """Law ``ll``'s SDC at its measured state ``z`` and its warm Riccati step (the per-law
    stacks of :func:`team_update`); False asks Python to solve it (``REQUEST_SOLVE + ll``).

    The step changes no law state when it fails, so the request repeats it cleanly; a law
    already ``MODE_SOLVED`` (a request of another law repeated the step) is not solved again.
    """
    law_sdc(z, mem[ll], lp, A[ll], B[ll])
    if lp[L_FROZEN] != 0.0:
        return True
    if mode[ll] == MODE_WARM:
        _, ok, its, nfact, _ = RK.warm_solve_blocks(A[ll], B[ll], Qr, Rr, FS[ll], IST[ll])
        cnt[ll, C_FACT] += nfact
        if not ok:
            return False
        cnt[ll, C_CALLS] += 1
        cnt[ll, C_ITS] += its
        mode[ll] = MODE_SOLVED
        held[ll] = 0.0
    if mode[ll] == MODE_SOLVED:
        hp = IST[ll, RK.H_P]
        P = FS[ll, hp : hp + 36].reshape((6, 6))
        for a in range(6):
            for c in range(6):
                Plast[ll, a, c] = P[a, c]
    return True


@njit(cache=True, inline="always")
def law_solution(ll, lp, Pfz, mode, Plast, Phold):
    """The Riccati solution law ``ll`` uses this step (frozen, held or solved); resets its
    mode for the next step."""
    if lp[L_FROZEN] != 0.0:
        Puse = Pfz
    elif mode[ll] == MODE_HELD:
        Puse = Phold[ll]
    else:
        Puse = Plast[ll]
    mode[ll] = MODE_WARM
    return Puse


@njit(cache=True, inline="always")
def law_diagnostics(diag, k, U, att, held, sl, rosmc):
    """One law's diagnostics from ``diag[k]``: wrench_cmd, attitude_ref, riccati_held
    [, s_trans, s_rot, switch_trans, switch_rot]; returns the next free entry."""
    for j in range(4):
        diag[k + j] = U[j]
    for j in range(3):
        diag[k + 4 + j] = att[j]
    diag[k + 7] = held
    k += 8
    if rosmc:
        for j in range(SL_SIZE):
            diag[k + j] = sl[j]
        k += SL_SIZE
    return k


@njit(cache=True)
def team_update(
    t,
    x,
    qr,
    qdr,
    qddr,
    u,
    diag,
    lp,
    At,
    Btp,
    Kt,
    Aclt,
    Gt,
    GBt,
    Qr,
    Rr,
    Rrinv,
    Bp,
    Gr,
    GBr,
    Pfz,
    tr,
    rq,
    Rzq,
    com,
    op,
    ginv,
    sig,
    FS,
    IST,
    mem,
    mode,
    held,
    Plast,
    Phold,
    A,
    B,
    cnt,
    NZ,
    nzk,
    Z,
    Ul,
    att,
    sl,
    wk,
    w33,
    w36,
    w66,
):
    """Standard controller slot of the decentralised team (models.md §2 A2).

    Per law ``l`` (one, or one per vehicle with noisy sensing): ``FS[l]``, ``IST[l]`` its
    :class:`~cooplift.riccati.WarmCARE` state, ``mem[l]`` its memory, ``mode[l]`` the
    step's Riccati mode (``MODE_*``; Python sets SOLVED or HELD after a request),
    ``Plast[l]`` its last solution, ``Phold[l]`` the held one.  ``NZ`` (K, n_laws, 4, 3)
    holds pre-drawn sensor normals from the controller's generator, ``nzk[0]`` the next
    row.  Returns 0, ``REQUEST_NOISE`` or ``REQUEST_SOLVE + l``; the Riccati steps come
    first and change no law state, so a request repeats the step cleanly.
    """
    nl = FS.shape[0]
    noisy = tr[T_NOISY] != 0.0
    if noisy and nzk[0] >= NZ.shape[0]:
        return REQUEST_NOISE
    rpos = wk[0:4]
    uq = wk[4:8]
    ws = wk[8:12]
    sw = wk[12 : 12 + QUAD.SENSE_WORK]
    wsp = wk[12 + QUAD.SENSE_WORK : 12 + QUAD.SENSE_WORK + WRENCH_WORK]
    R = w33[0]
    LU = w33[1]
    sense = w33[2:5]
    row = nzk[0] if noisy else 0
    for ll in range(nl):
        z = Z[ll]
        if tr[T_CENTRAL] != 0.0:
            QUAD.euler_state(x, ws, z)
        else:
            QUAD.measured_structure(x, rq[ll], Rzq[ll], sig, NZ[row, ll], noisy, z, sw, sense)
        if not law_riccati(ll, z, lp, Qr, Rr, FS, IST, mem, mode, held, Plast, A, B, cnt):
            return REQUEST_SOLVE + ll
    com_reference(x, qr, com, tr[T_HAS_COM] != 0.0, R, rpos)
    for ll in range(nl):
        Puse = law_solution(ll, lp, Pfz, mode, Plast, Phold)
        cascade_wrench(
            t,
            Z[ll],
            mem[ll],
            Puse,
            A[ll],
            B[ll],
            rpos,
            qdr,
            qddr,
            lp,
            At,
            Btp,
            Kt,
            Aclt,
            Gt,
            GBt,
            Rrinv,
            Bp,
            Gr,
            GBr,
            Ul[ll],
            att[ll],
            sl[ll],
            wsp,
            w36,
            w66,
            LU,
        )
    team_commands(op, ginv, Ul, u, uq, ws)
    for ll in range(nl):
        mem[ll, M_OMEGA_BAR] = team_omega_bar(op, ginv, Ul[ll], uq, ws)
    if noisy:
        nzk[0] += 1
    # diagnostics (law 0's, as the Python controller reports), then wrench_spread
    k = law_diagnostics(diag, 0, Ul[0], att[0], held[0], sl[0], lp[L_ROSMC] != 0.0)
    for j in range(4):
        lo = Ul[0, j]
        hi = Ul[0, j]
        for ll in range(1, nl):
            lo = min(lo, Ul[ll, j])
            hi = max(hi, Ul[ll, j])
        diag[k + j] = hi - lo
    return 0


@njit(cache=True)
def swarm_update(
    t,
    x,
    qr,
    qdr,
    qddr,
    u,
    diag,
    lp,
    At,
    Btp,
    Kt,
    Aclt,
    Gt,
    GBt,
    Qr,
    Rr,
    Rrinv,
    Bp,
    Gr,
    GBr,
    Pfz,
    ginv,
    FS,
    IST,
    mem,
    mode,
    held,
    Plast,
    Phold,
    A,
    B,
    cnt,
    Ul,
    att,
    sl,
    wk,
    w36,
    w66,
    LU,
):
    """Standard controller slot of separate quadrotors, each on its own law
    (:class:`~cooplift.controllers.quad_sdre.SwarmController`, the grasp's approach).

    Vehicle ``k`` reads its models.md §1 state ``x[12 k : 12 k + 12]`` (entries after the
    vehicles, e.g. a free payload's, are not read) and its pose reference
    ``qr[4 k : 4 k + 4]``; its law ``k`` (the stacks of :func:`team_update`) gives the
    wrench, ``Gamma_k^-1`` (``ginv[k]``) the signed rotor speeds ``u[4 k : 4 k + 4]``,
    and their ``w1 - w2 + w3 - w4`` the law's next gyroscopic speed.  Returns 0 or
    ``REQUEST_SOLVE + k``.
    """
    nl = FS.shape[0]
    ws = wk[0:4]
    wsp = wk[4 : 4 + WRENCH_WORK]
    for ll in range(nl):
        z = x[12 * ll : 12 * ll + 12]
        if not law_riccati(ll, z, lp, Qr, Rr, FS, IST, mem, mode, held, Plast, A, B, cnt):
            return REQUEST_SOLVE + ll
    rosmc = lp[L_ROSMC] != 0.0
    k = 0
    for ll in range(nl):
        Puse = law_solution(ll, lp, Pfz, mode, Plast, Phold)
        cascade_wrench(
            t,
            x[12 * ll : 12 * ll + 12],
            mem[ll],
            Puse,
            A[ll],
            B[ll],
            qr[4 * ll : 4 * ll + 4],
            qdr[4 * ll : 4 * ll + 4],
            qddr[4 * ll : 4 * ll + 4],
            lp,
            At,
            Btp,
            Kt,
            Aclt,
            Gt,
            GBt,
            Rrinv,
            Bp,
            Gr,
            GBr,
            Ul[ll],
            att[ll],
            sl[ll],
            wsp,
            w36,
            w66,
            LU,
        )
        ALLOC.vehicle_speeds(ginv, ll, Ul[ll], ws)
        for a in range(4):
            u[4 * ll + a] = ws[a]
        mem[ll, M_OMEGA_BAR] = QUAD.omega_bar(ws)
        k = law_diagnostics(diag, k, Ul[ll], att[ll], held[ll], sl[ll], rosmc)
    return 0


#: Float workspace entries of :func:`swarm_update` (besides its ``w36`` (2, 3, 6), ``w66``
#: (6, 6) and ``LU`` (3, 3) matrices).
SWARM_WORK = 4 + WRENCH_WORK


#: Float workspace entries of :func:`team_update` (besides its ``w33`` (5, 3, 3),
#: ``w36`` (2, 3, 6) and ``w66`` (6, 6) matrices).
TEAM_WORK = 12 + QUAD.SENSE_WORK + WRENCH_WORK


_kernelcache.refresh(globals())
