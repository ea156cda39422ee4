"""Compiled closed loop of the ``quad_team`` scenario kind (carry mode).

The whole control period runs in one ``@njit(cache=True)`` function without
Python calls or allocations: the payload reference, the structure state each
law reconstructs from its vehicle's own measurement (SPEC §2 A2; with perfect
sensing every vehicle computes the same wrench, so the reference controller
evaluates one law; with noisy sensing every vehicle runs its own), the SDRE
cascade (constant translational gain, the 6x6 rotational Riccati equation
solved warm), the ROSMC integral sliding terms, the Moore–Penrose split, the
rotor-speed commands and their clipping, the logging and the RK4 substeps of
the rigid team under the wind.

The rotational Riccati state lives in the law's own
:class:`~cooplift.riccati.WarmCARE` arrays, so this loop and the Python loop
share the solver, its warm start and its cold fallback: when the warm path
cannot accept a step the kernel returns to Python, which runs
``solver.solve_with_gain`` (warm retry, then cold) and the law's gain-hold
policy for that step, and resumes the kernel.

Covered (:func:`run_quad_team` returns ``None`` for anything else, which
then runs in Python): ``mode = "carry"`` with the ``rosmc``, ``sdre`` and
``lqr`` controllers; perfect or noisy per-vehicle sensing (noisy: one law and
one Riccati solver per vehicle, as in the reference; every normal the
controller would draw is drawn beforehand from its own generator, in the
same order); spiral, point-to-point and hold trajectories; no wind, constant
wind, the 1-cos gust, Dryden turbulence alone or added to them (its samples
are drawn beforehand from the disturbance's own generator, which nothing
else uses, so the sequence is the reference's); the attitude-rate
feed-forward; RK4 substeps; any ``log_every``.  Not covered: the grasp mode
(a different plant, :class:`~cooplift.plants.quadrotor.QuadSwarm`).

The reference path is :func:`cooplift.sim.simulate` with the objects built by
:meth:`cooplift.scenarios.quad_team.Scenario.prepare`;
``tests/test_compiled_quad_team.py`` checks that both give the same result.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.controllers import _quad_kernels as CK
from cooplift.errors import RiccatiError
from cooplift.riccati import kernels as RK
from cooplift.sim.compiled import _quad_common as QC
from cooplift.sim.compiled._status import (
    CHUNK_STEPS,
    RUN_CHUNK,
    RUN_DIVERGED,
    RUN_DONE,
    RUN_NEED_SOLVE,
    RUN_NON_FINITE,
    RUN_NON_FINITE_COMMAND,
    interrupted,
    stop_status,
)
from cooplift.sim.result import ExitStatus, SimulationResult

__all__ = ["run_quad_team"]


# law parameters ``lp``
L_M, L_G, L_SIN_TILT, L_MIN_ACC = 0, 1, 2, 3
L_IX, L_IY, L_IZ, L_KA, L_JR = 4, 5, 6, 7, 10  # K_fa: 3 entries
L_RATE_FF, L_RATE_FILTER, L_FROZEN, L_ROSMC, L_CENTRAL, L_HAS_COM = 11, 12, 13, 14, 15, 16
L_KS_T, L_ETA_T, L_PHI_T = 17, 18, 21  # eta: 3 entries
L_KS_R, L_ETA_R, L_PHI_R = 22, 23, 26
LP_SIZE = 27

# persistent controller memory ``mem``
M_OMEGA_BAR = 0
M_SURF_T = 1  # one surface: [started, t_prev, e0 (6), integral (6), prev_rate (6)]
M_SURF_R = 21
SURF_SIZE = 20
M_ATT = 41  # [have previous, t, phi_d, theta_d, rate_phi, rate_theta]
MEM_SIZE = 47

# diagnostics columns: wrench_cmd, attitude_ref, riccati_held, s_trans, s_rot,
# switch_trans, switch_rot, wrench_spread
D_WRENCH, D_ATT, D_HELD, D_S_T, D_S_R, D_SW_T, D_SW_R, D_SPREAD = 0, 4, 7, 8, 11, 14, 17, 20
D_SIZE = 24

# solver counters ``cnt``: calls, iterations, factorisations, last iterations
C_CALLS, C_ITS, C_FACT, C_LAST = 0, 1, 2, 3


@njit(cache=True)
def _wrap(a):  # pragma: no cover - compiled
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _solve3(M, b, out, LU):  # pragma: no cover - compiled
    """``out = M^-1 b`` for a 3x3 ``M`` (LU with partial pivoting; ``LU`` workspace)."""
    for i in range(3):
        out[i] = b[i]
        for j in range(3):
            LU[i, j] = M[i, j]
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(LU[i, k]) > abs(LU[p, k]):
                p = i
        if p != k:
            for j in range(3):
                tmp = LU[k, j]
                LU[k, j] = LU[p, j]
                LU[p, j] = tmp
            tmp = out[k]
            out[k] = out[p]
            out[p] = tmp
        for i in range(k + 1, 3):
            f = LU[i, k] / LU[k, k]
            for j in range(k + 1, 3):
                LU[i, j] -= f * LU[k, j]
            out[i] -= f * out[k]
    for k in range(2, -1, -1):
        acc = out[k]
        for j in range(k + 1, 3):
            acc -= LU[k, j] * out[j]
        out[k] = acc / LU[k, k]


@njit(cache=True)
def _surface(mem, o, t, e, Acl, G, GB, ks, eta, phi, s, sw, w6, w3, LU):  # pragma: no cover
    """One step of :meth:`cooplift.controllers.rosmc.IntegralSlidingSurface.input`.

    ``Acl`` = ``A - B K`` of this step; writes the sliding variable into ``s``
    and the switching input ``-(G B)^-1 [k_s s + eta sat(s / Phi)]`` into ``sw``.
    """
    if mem[o] == 0.0:
        mem[o] = 1.0
        for j in range(6):
            mem[o + 2 + j] = e[j]
            mem[o + 8 + j] = 0.0
    else:
        dt = t - mem[o + 1]
        for j in range(6):
            mem[o + 8 + j] = mem[o + 8 + j] + dt * mem[o + 14 + j]
    mem[o + 1] = t
    for r in range(6):
        acc = 0.0
        for c in range(6):
            acc += Acl[r, c] * e[c]
        mem[o + 14 + r] = acc
    for j in range(6):
        w6[j] = e[j] - mem[o + 2 + j] - mem[o + 8 + j]
    for r in range(3):
        acc = 0.0
        for c in range(6):
            acc += G[r, c] * w6[c]
        s[r] = acc
    for r in range(3):
        w3[r] = ks * s[r] + eta[r] * min(max(s[r] / phi, -1.0), 1.0)
    _solve3(GB, w3, sw, LU)
    for r in range(3):
        sw[r] = -sw[r]


@njit(cache=True)
def _rotor_speeds(op, ginv, q, U, uq, out):  # pragma: no cover - compiled
    """Vehicle ``q``'s signed rotor speeds ``signed_sqrt(Gamma_q^-1 [H^+]_q U)`` into ``out``."""
    for a in range(4):
        uq[a] = (op[4 * q + a, 0] * U[0] + op[4 * q + a, 1] * U[1]
                 + op[4 * q + a, 2] * U[2] + op[4 * q + a, 3] * U[3])  # fmt: skip
    for a in range(4):
        w2 = (ginv[q, a, 0] * uq[0] + ginv[q, a, 1] * uq[1]
              + ginv[q, a, 2] * uq[2] + ginv[q, a, 3] * uq[3])  # fmt: skip
        sg = 1.0 if w2 > 0.0 else (-1.0 if w2 < 0.0 else 0.0)
        out[a] = sg * math.sqrt(abs(w2))


@njit(cache=True)
def _law_wrench(t, z, mm, Puse, Al, Bl, rpos, vel, acc4, lp, At, Btp, Kt, Aclt, Gt, GBt,
                Rrinv, Bp, Gr, GBr, U, s_t, s_r, sw_t, sw_r, wsp, LU):  # fmt: skip
    """One law's wrench ``U`` (:meth:`CascadedSDRELaw.wrench`, ROSMC terms included).

    ``z`` the measured structure state, ``mm`` the law's memory (surfaces,
    rate filter), ``Puse`` its Riccati solution and ``Al``, ``Bl`` the step's
    rotational SDC; writes the sliding variables and switching inputs into
    ``s_t``, ``s_r``, ``sw_t``, ``sw_r`` and returns ``(phi_d, theta_d, psi_d)``.
    ``wsp`` is a float workspace of at least 123 entries.
    """  # pragma: no cover - compiled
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
    BtP = wsp[51:69].reshape((3, 6))
    Kr = wsp[69:87].reshape((3, 6))
    Aclr = wsp[87:123].reshape((6, 6))
    m = lp[L_M]
    g = lp[L_G]
    stilt = lp[L_SIN_TILT]
    rosmc = lp[L_ROSMC] != 0.0

    # --- translational subsystem (order z, x, y)
    for a in range(3):
        ax = (2, 0, 1)[a]
        xd[2 * a] = rpos[ax]
        xd[2 * a + 1] = vel[ax]
        xdd[2 * a] = vel[ax]
        xdd[2 * a + 1] = acc4[ax]
    for j in range(6):
        et[j] = z[6 + j] - xd[j]
    for a in range(6):
        accv = 0.0
        for c in range(6):
            accv += At[a, c] * xd[c]
        w6[a] = xdd[a] - accv
    for a in range(3):
        acc1 = 0.0
        acc2 = 0.0
        for c in range(6):
            acc1 += Btp[a, c] * w6[c]
            acc2 += Kt[a, c] * et[c]
        v[a] = acc1 - acc2
    if rosmc:
        _surface(mm, M_SURF_T, t, et, Aclt, Gt, GBt, lp[L_KS_T],
                 lp[L_ETA_T:L_ETA_T + 3], lp[L_PHI_T], s_t, sw_t, w6, w3, LU)  # fmt: skip
        for a in range(3):
            v[a] = v[a] + sw_t[a]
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
    # --- desired attitude rates (optional filtered differences)
    dphi_d = 0.0
    dtheta_d = 0.0
    if lp[L_RATE_FF] != 0.0:
        if mm[M_ATT] != 0.0 and t > mm[M_ATT + 1]:
            dta = t - mm[M_ATT + 1]
            raw0 = (phi_d - mm[M_ATT + 2]) / dta
            raw1 = (theta_d - mm[M_ATT + 3]) / dta
            gain = dta / (lp[L_RATE_FILTER] + dta)
            mm[M_ATT + 4] = mm[M_ATT + 4] + gain * (raw0 - mm[M_ATT + 4])
            mm[M_ATT + 5] = mm[M_ATT + 5] + gain * (raw1 - mm[M_ATT + 5])
        mm[M_ATT] = 1.0
        mm[M_ATT + 1] = t
        mm[M_ATT + 2] = phi_d
        mm[M_ATT + 3] = theta_d
        dphi_d = mm[M_ATT + 4]
        dtheta_d = mm[M_ATT + 5]
    # --- rotational subsystem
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
    xrdd[5] = acc4[3]
    for j in range(6):
        er[j] = z[j] - xrd[j]
    er[4] = _wrap(er[4])
    # K = Rinv (B' P)
    for a in range(3):
        for c in range(6):
            accv = 0.0
            for k in range(6):
                accv += Bl[k, a] * Puse[k, c]
            BtP[a, c] = accv
    for a in range(3):
        for c in range(6):
            accv = 0.0
            for k in range(3):
                accv += Rrinv[a, k] * BtP[k, c]
            Kr[a, c] = accv
    for a in range(6):
        accv = 0.0
        for c in range(6):
            accv += Al[a, c] * xrd[c]
        w6[a] = xrdd[a] - accv
    for a in range(3):
        acc1 = 0.0
        acc2 = 0.0
        for c in range(6):
            acc1 += Bp[a, c] * w6[c]
            acc2 += Kr[a, c] * er[c]
        tau[a] = acc1 - acc2
    if rosmc:
        for a in range(6):
            for c in range(6):
                accv = 0.0
                for k in range(3):
                    accv += Bl[a, k] * Kr[k, c]
                Aclr[a, c] = Al[a, c] - accv
        _surface(mm, M_SURF_R, t, er, Aclr, Gr, GBr, lp[L_KS_R],
                 lp[L_ETA_R:L_ETA_R + 3], lp[L_PHI_R], s_r, sw_r, w6, w3, LU)  # fmt: skip
        for a in range(3):
            tau[a] = tau[a] + sw_r[a]
    U[0] = F
    U[1] = tau[0]
    U[2] = tau[1]
    U[3] = tau[2]
    return phi_d, theta_d, psi_d


@njit(cache=True)
def _rk4_period(x, ua, sub, h, t, wind, wtab, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang,
                yrot, yrot_t, wk, Kst, xs, wnd):  # fmt: skip  # pragma: no cover - compiled
    """``sub`` RK4 steps of ``h`` from ``t`` with the rotor speeds ``ua`` held
    (:func:`cooplift.sim.rk4_step`, the wind read at each stage's time); ``Kst`` (4, 13)."""
    tt = t
    for _ in range(sub):
        for st in range(4):
            if st == 0:
                for j in range(13):
                    xs[j] = x[j]
                QC.wind_eval(wind, wtab, tt, wnd)
            elif st < 3:
                for j in range(13):
                    xs[j] = x[j] + (0.5 * h) * Kst[st - 1, j]
                if st == 1:
                    QC.wind_eval(wind, wtab, tt + 0.5 * h, wnd)
            else:
                for j in range(13):
                    xs[j] = x[j] + h * Kst[2, j]
                QC.wind_eval(wind, wtab, tt + h, wnd)
            QC.team_derivative(xs, ua, wnd, mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang,
                               yrot, yrot_t, wk, Kst[st])  # fmt: skip
        for j in range(13):
            x[j] = x[j] + (h / 6.0) * (Kst[0, j] + 2.0 * Kst[1, j] + 2.0 * Kst[2, j] + Kst[3, j])
        tt += h


@njit(cache=True)
def _loop(
    i0, i1, N, sub, dt, every, bound, x, given, held,
    mass, grav, Ic, Iinv, Wm, gyro, rb, kft, ang, yrot, yrot_t, poff, hi,
    traj, wind, wtab,
    lp, At, Btp, Kt, Aclt, Gt, GBt, Qr, Rr, Rrinv, Bp, Gr, GBr, Pfz,
    rq, Rzq, com, op, ginv, sig, NZ,
    FS, IST, Plast, Phold, A, B, mem, cnt,
    T, X, RP, RV, Y, YR, UC, UA, SAT, LO, HI, DG,
):  # fmt: skip  # pragma: no cover - compiled
    """Run control steps ``i0..N``; return ``(code, i, law)`` (``RUN_*`` codes).

    Per law ``l`` (one, or one per vehicle with noisy sensing): ``FS[l]``,
    ``IST[l]`` its Riccati solver state, ``given[l]`` 0 solve the step's
    Riccati equation warm, 1 already solved (P in the solver state), 2 use
    ``Phold[l]`` (gain hold); ``held[l]`` its logged ``riccati_held``.
    ``RUN_NEED_SOLVE`` names the law whose warm solve failed.
    """
    n_in = hi.shape[0]
    nq = n_in // 4
    nl = FS.shape[0]
    h = dt / sub
    noisy = NZ.shape[0] > 1
    # workspaces
    R = np.zeros((3, 3))
    Rq = np.zeros((3, 3))
    Rs = np.zeros((3, 3))
    LU = np.zeros((3, 3))
    v3a = np.zeros(3)
    v3b = np.zeros(3)
    v3c = np.zeros(3)
    v3d = np.zeros(3)
    pos = np.zeros(4)
    vel = np.zeros(4)
    acc4 = np.zeros(4)
    rpos = np.zeros(4)
    Z = np.zeros((nl, 12))
    s_t = np.zeros(3)
    s_r = np.zeros(3)
    sw_t = np.zeros(3)
    sw_r = np.zeros(3)
    wsp = np.zeros(123)
    Ul = np.zeros((nl, 4))
    uq = np.zeros(4)
    ws = np.zeros(4)
    cmd = np.zeros(n_in)
    ua = np.zeros(n_in)
    wnd = np.zeros(3)
    hold_now = np.zeros(nl, dtype=np.int64)
    sd0 = np.zeros(12)  # law 0's s_trans, s_rot, switch_trans, switch_rot
    wk = np.zeros(48 + 7 * rb.shape[0])
    Kst = np.zeros((4, 13))
    xs = np.zeros(13)
    hp = IST[0, RK.H_P]
    phi_d0 = 0.0
    theta_d0 = 0.0
    psi_d0 = 0.0
    for i in range(i0, N + 1):
        t = i * dt
        QC.trajectory_eval(traj, t, pos, vel, acc4)
        # --- every law: its measured structure state, rotational SDC and Riccati
        # equation (first: the only step that can fail, and it changes no law state)
        for ll in range(nl):
            z = Z[ll]
            if lp[L_CENTRAL] != 0.0:
                QC.euler_state(x, R, v3a, z)
            else:
                QC.measured_structure(x, rq[ll], Rzq[ll], sig, NZ[i if noisy else 0, ll],
                                      noisy, R, Rq, Rs, v3a, v3b, v3c, v3d, z)  # fmt: skip
            ka = L_KA
            CK.rotational_sdc(z[0:6], lp[L_IX], lp[L_IY], lp[L_IZ], lp[ka], lp[ka + 1],
                              lp[ka + 2], lp[L_JR], mem[ll, M_OMEGA_BAR], A[ll], B[ll])  # fmt: skip
            if lp[L_FROZEN] != 0.0:
                continue
            if given[ll] == 0:
                _, ok, its, nfact, _ = RK.warm_solve_blocks(A[ll], B[ll], Qr, Rr, FS[ll], IST[ll])
                cnt[ll, C_FACT] += nfact
                if not ok:
                    return RUN_NEED_SOLVE, i, ll
                cnt[ll, C_CALLS] += 1
                cnt[ll, C_ITS] += its
                cnt[ll, C_LAST] = its
                given[ll] = 1
                held[ll] = 0.0
            if given[ll] != 2:
                P = FS[ll, hp : hp + 36].reshape((6, 6))
                for a in range(6):
                    for c in range(6):
                        Plast[ll, a, c] = P[a, c]
        for ll in range(nl):
            hold_now[ll] = given[ll] == 2
            given[ll] = 0
        # --- reference of the composite centre of mass
        for j in range(4):
            rpos[j] = pos[j]
        if lp[L_HAS_COM] != 0.0:
            QC.rotation(x[6:10], R)
            for j in range(3):
                rpos[j] = rpos[j] + (R[j, 0] * com[0] + R[j, 1] * com[1] + R[j, 2] * com[2])
        for ll in range(nl):
            z = Z[ll]
            mm = mem[ll]
            if lp[L_FROZEN] != 0.0:
                Puse = Pfz
            elif hold_now[ll] != 0:
                Puse = Phold[ll]
            else:
                Puse = Plast[ll]
            phi_d, theta_d, psi_d = _law_wrench(
                t, z, mm, Puse, A[ll], B[ll], rpos, vel, acc4, lp, At, Btp, Kt, Aclt, Gt, GBt,
                Rrinv, Bp, Gr, GBr, Ul[ll], s_t, s_r, sw_t, sw_r, wsp, LU,
            )  # fmt: skip
            if ll == 0:  # the logged diagnostics are those of law 0
                phi_d0 = phi_d
                theta_d0 = theta_d
                psi_d0 = psi_d
                for a in range(3):
                    sd0[a] = s_t[a]
                    sd0[3 + a] = s_r[a]
                    sd0[6 + a] = sw_t[a]
                    sd0[9 + a] = sw_r[a]
        # --- Moore-Penrose shares -> signed rotor speeds (vehicle q applies its own law's)
        for q in range(nq):
            lq = q if nl > 1 else 0
            _rotor_speeds(op, ginv, q, Ul[lq], uq, ws)
            for a in range(4):
                cmd[4 * q + a] = ws[a]
        # every law's next gyroscopic coefficient: the team's Omega_bar from its own wrench
        for ll in range(nl):
            total = 0.0
            for q in range(nq):
                _rotor_speeds(op, ginv, q, Ul[ll], uq, ws)
                total += ws[0] - ws[1] + ws[2] - ws[3]
            mem[ll, M_OMEGA_BAR] = total
        for j in range(n_in):
            if not abs(cmd[j]) < math.inf:
                return RUN_NON_FINITE_COMMAND, i, 0
        # --- actuator: clip to [0, omega_max]
        for j in range(n_in):
            ua[j] = min(max(cmd[j], 0.0), hi[j])
        # --- log
        if i % every == 0:
            row = i // every
            T[row] = t
            for j in range(13):
                X[row, j] = x[j]
            for j in range(4):
                RP[row, j] = pos[j]
                RV[row, j] = vel[j]
            QC.rotation(x[6:10], R)
            for j in range(3):
                Y[row, j] = x[j] + (R[j, 0] * poff[0] + R[j, 1] * poff[1] + R[j, 2] * poff[2])
                YR[row, j] = pos[j]
            for j in range(n_in):
                UC[row, j] = cmd[j]
                UA[row, j] = ua[j]
                SAT[row, j] = ua[j] != cmd[j]
                LO[row, j] = 0.0
                HI[row, j] = hi[j]
            for j in range(4):
                DG[row, D_WRENCH + j] = Ul[0, j]
                lo_u = Ul[0, j]
                hi_u = Ul[0, j]
                for ll in range(1, nl):
                    lo_u = min(lo_u, Ul[ll, j])
                    hi_u = max(hi_u, Ul[ll, j])
                DG[row, D_SPREAD + j] = hi_u - lo_u
            DG[row, D_ATT] = phi_d0
            DG[row, D_ATT + 1] = theta_d0
            DG[row, D_ATT + 2] = psi_d0
            DG[row, D_HELD] = held[0]
            for j in range(12):
                DG[row, D_S_T + j] = sd0[j]
        if i == N:
            break
        # --- RK4 substeps with the input held
        _rk4_period(x, ua, sub, h, t, wind, wtab, mass, grav, Ic, Iinv, Wm, gyro, rb, kft,
                    ang, yrot, yrot_t, wk, Kst, xs, wnd)  # fmt: skip
        big = 0.0
        for j in range(13):
            if not abs(x[j]) < math.inf:
                return RUN_NON_FINITE, i + 1, 0
            big = max(big, abs(x[j]))
        if big > bound:
            return RUN_DIVERGED, i + 1, 0
        if i == i1:
            return RUN_CHUNK, i + 1, 0
    return RUN_DONE, N, 0


# ----------------------------------------------------------------- Python side
def _trajectory_vector(traj) -> np.ndarray | None:
    """The trajectory's own kernel record (None if it offers none)."""
    rec = getattr(traj, "kernel_record", None)
    if not callable(rec):
        return None
    out = np.asarray(rec(), dtype=float)
    return out if out.shape == (QC.TRAJ_SIZE,) else None


def _wind_vector(dist, t_end: float) -> tuple[np.ndarray, np.ndarray] | None:
    from cooplift.disturbances import (
        ConstantWind,
        DiscreteGust,
        DrydenTurbulence,
        NoDisturbance,
        SumWind,
    )

    w = np.zeros(QC.WIND_SIZE)
    table = np.zeros((2, 3))
    parts = list(dist.parts) if type(dist) is SumWind else [dist]
    turb = None
    if len(parts) == 2 and type(parts[1]) is DrydenTurbulence:
        turb = parts.pop()
    elif len(parts) == 1 and type(parts[0]) is DrydenTurbulence:
        turb = parts.pop()
    if len(parts) > 1:
        return None
    base = parts[0] if parts else None
    if base is None or type(base) is NoDisturbance:
        if base is not None and base.force(0.0, np.zeros(13)).shape != (3,):
            return None
        w[0] = QC.WIND_NONE
    elif type(base) is ConstantWind:
        w[0] = QC.WIND_CONSTANT
        w[1:4] = base.velocity
    elif type(base) is DiscreteGust:
        w[0] = QC.WIND_GUST
        w[1:4] = base.amplitude
        w[4], w[5], w[6] = base.start, base.rise_time, base.end
    else:
        return None
    if turb is not None:
        # draw the samples the run will read, from the disturbance's own generator
        table = np.ascontiguousarray(turb.sample_table(t_end + 2.0 * turb.dt))
        w[7], w[8] = 1.0, turb.dt
    return w, table


def _law_vectors(law, ctrl) -> dict | None:
    from cooplift.controllers.quad_sdre import CascadedSDRELaw, rotational_sdc
    from cooplift.controllers.rosmc import ROSMCLaw

    rosmc = type(law) is ROSMCLaw
    if not (rosmc or type(law) is CascadedSDRELaw):
        return None
    md = law.model
    lp = np.zeros(LP_SIZE)
    lp[L_M], lp[L_G], lp[L_SIN_TILT], lp[L_MIN_ACC] = md.mass, md.gravity, law.sin_tilt, law.min_acc
    lp[L_IX : L_IZ + 1] = md.inertia
    lp[L_KA : L_KA + 3] = md.angular_drag
    lp[L_JR] = md.rotor_inertia
    lp[L_RATE_FF] = float(law.rate_ff)
    lp[L_RATE_FILTER] = law.rate_filter
    lp[L_FROZEN] = float(law.frozen)
    lp[L_ROSMC] = float(rosmc)
    lp[L_CENTRAL] = float(ctrl.centralised)
    lp[L_HAS_COM] = float(bool(np.any(ctrl.com)))
    _, Br = rotational_sdc(np.zeros(6), md, 0.0)
    Gt = np.linalg.pinv(law.Bt)
    Gr = np.linalg.pinv(Br)
    out = {
        "At": law.At, "Btp": law.Bt_pinv, "Kt": law.Kt, "Aclt": law.At - law.Bt @ law.Kt,
        "Gt": Gt, "GBt": Gt @ law.Bt, "Qr": law.Qr, "Rr": law.Rr, "Rrinv": law.Rr_inv,
        "Bp": np.linalg.pinv(Br), "Gr": Gr, "GBr": Gr @ Br,
        "Pfz": law._Pr if law.frozen else np.zeros((6, 6)),
    }  # fmt: skip
    if rosmc:
        for key, o_ks, o_eta, o_phi in (
            ("trans", L_KS_T, L_ETA_T, L_PHI_T),
            ("rot", L_KS_R, L_ETA_R, L_PHI_R),
        ):
            p = law.surfaces[key].params
            lp[o_ks], lp[o_eta : o_eta + 3], lp[o_phi] = p.k_s, p.eta, p.boundary_layer
    out = {k: np.ascontiguousarray(v, dtype=float) for k, v in out.items()}
    out["lp"] = lp
    return out


def _diag_names(rosmc: bool) -> list[tuple[str, slice]]:
    names = [
        ("wrench_cmd", slice(D_WRENCH, D_WRENCH + 4)),
        ("attitude_ref", slice(D_ATT, D_ATT + 3)),
        ("riccati_held", slice(D_HELD, D_HELD + 1)),
    ]
    if rosmc:
        names += [
            ("s_trans", slice(D_S_T, D_S_T + 3)),
            ("s_rot", slice(D_S_R, D_S_R + 3)),
            ("switch_trans", slice(D_SW_T, D_SW_T + 3)),
            ("switch_rot", slice(D_SW_R, D_SW_R + 3)),
        ]
    names.append(("wrench_spread", slice(D_SPREAD, D_SPREAD + 4)))
    return names


def _store_controller_state(law, mem, Plast, solved_any: bool, rosmc: bool) -> None:
    """Leave a law's Python state where the Python loop would (P, Omega_bar, surfaces)."""
    law.omega_bar = float(mem[M_OMEGA_BAR])
    if not law.frozen:
        law._Pr = Plast.copy() if solved_any else None
    if rosmc:
        for key, o in (("trans", M_SURF_T), ("rot", M_SURF_R)):
            surf = law.surfaces[key]
            if mem[o] != 0.0:
                surf.t_prev = float(mem[o + 1])
                surf.e0 = mem[o + 2 : o + 8].copy()
                surf.integral = mem[o + 8 : o + 14].copy()
                surf.prev_rate = mem[o + 14 : o + 20].copy()
    if law.rate_ff and mem[M_ATT] != 0.0:
        law._att_prev = (float(mem[M_ATT + 1]), float(mem[M_ATT + 2]), float(mem[M_ATT + 3]))
        law._att_rate = mem[M_ATT + 4 : M_ATT + 6].copy()


def _noise_draws(ctrl, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-noise sigmas and every standard normal the Python controller would draw.

    ``DecentralisedTeamController`` draws, at each control step and for each
    vehicle in order, 3 normals each for position, velocity, attitude and rate
    from its own generator; drawing them in one call gives the same sequence.
    """
    nz = ctrl.noise
    if nz is None or ctrl.centralised:
        return np.zeros(4), np.zeros((1, 1, 4, 3))
    sig = np.array([nz.position, nz.velocity, nz.attitude, nz.rate], dtype=float)
    draws = ctrl.rng.standard_normal(n_steps * ctrl.n * 12).reshape(n_steps, ctrl.n, 4, 3)
    return sig, draws


def run_quad_team(scenario, prep) -> SimulationResult | None:
    """Run a prepared ``quad_team`` scenario with the compiled loop.

    Parameters
    ----------
    scenario
        The :class:`cooplift.scenarios.quad_team.Scenario`.
    prep
        Its :class:`~cooplift.scenarios.base.Prepared` objects (plant,
        controller, trajectory, x0, settings, disturbance), freshly built: the
        compiled loop reads their parameters, uses the laws' own Riccati
        solver states and draws the sensor noise from the controller's
        generator.  ``prep.finalize`` (the scenario's extra metrics) is
        applied to the result.

    Returns
    -------
    SimulationResult or None
        ``None`` for a configuration the loop does not cover (see the module
        docstring); the caller then runs the Python loop.
    """
    from cooplift.controllers.quad_sdre import DecentralisedTeamController
    from cooplift.plants.quad_team import QuadTeam

    plant, ctrl = prep.plant, prep.controller
    if type(plant) is not QuadTeam or type(ctrl) is not DecentralisedTeamController:
        return None
    laws = ctrl.laws
    law = laws[0]
    lv = _law_vectors(law, ctrl)
    traj = _trajectory_vector(prep.trajectory)
    st = prep.settings
    N, sub, dt, every = st.n_control_steps, st.substeps, st.dt_control, st.log_every
    if lv is None or traj is None or prep.disturbance is None:
        return None
    if len(laws) not in (1, ctrl.n) or any(type(w) is not type(law) for w in laws):
        return None
    wv = _wind_vector(prep.disturbance, N * dt)
    if wv is None:
        return None
    wind, wtab = wv
    solvers = [w.solver for w in laws]
    if any(s.kernel_state()[0].shape != solvers[0].kernel_state()[0].shape
           or s.kernel_state()[1].shape != solvers[0].kernel_state()[1].shape
           for s in solvers):  # fmt: skip
        return None
    rosmc = lv["lp"][L_ROSMC] != 0.0
    c = plant.consts
    n_in = plant.n_inputs
    nl = len(laws)
    Rzq = np.zeros((ctrl.n, 3, 3))
    for q in range(ctrl.n):
        cy, sy = math.cos(float(ctrl.yaw[q])), math.sin(float(ctrl.yaw[q]))
        Rzq[q] = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]]
    sig, NZ = _noise_draws(ctrl, N + 1)
    # the solver states, stacked (copied back into each solver around its cold solves)
    FS = np.array([s.kernel_state()[0] for s in solvers])
    IST = np.array([s.kernel_state()[1] for s in solvers])
    n_log = N // every + 1
    T = np.zeros(n_log)
    X = np.zeros((n_log, 13))
    RP = np.zeros((n_log, 4))
    RV = np.zeros((n_log, 4))
    Y = np.zeros((n_log, 3))
    YR = np.zeros((n_log, 3))
    UC = np.zeros((n_log, n_in))
    UA = np.zeros((n_log, n_in))
    SAT = np.zeros((n_log, n_in), dtype=np.bool_)
    LO = np.zeros((n_log, n_in))
    HI = np.zeros((n_log, n_in))
    DG = np.zeros((n_log, D_SIZE))
    x = np.array(prep.x0, dtype=float)
    A = np.zeros((nl, 6, 6))
    B = np.zeros((nl, 6, 3))
    Plast = np.zeros((nl, 6, 6))
    Phold = np.zeros((nl, 6, 6))
    mem = np.zeros((nl, MEM_SIZE))
    mem[:, M_OMEGA_BAR] = [w.omega_bar for w in laws]
    cnt = np.zeros((nl, 4), dtype=np.int64)
    given = np.zeros(nl, dtype=np.int64)
    held = np.zeros(nl)
    f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    plant_args = (
        float(c.mass), float(c.gravity), f(c.inertia), f(c.inertia_inv), f(c.wrench_map),
        f(c.gyro), f(c.r_bodies), f(c.kft), f(c.angular_drag), f(c.yaw_rot), f(c.yaw_rot_t),
        f(c.payload_offset), f(plant._hi),
    )  # fmt: skip
    law_args = tuple(lv[k] for k in ("lp", "At", "Btp", "Kt", "Aclt", "Gt", "GBt", "Qr", "Rr",
                                     "Rrinv", "Bp", "Gr", "GBr", "Pfz"))  # fmt: skip
    team_args = (f(ctrl.r), Rzq, f(ctrl.com), f(ctrl.allocator.operator),
                 f(ctrl.allocator.gamma_inv), sig, NZ)  # fmt: skip
    logs = (T, X, RP, RV, Y, YR, UC, UA, SAT, LO, HI, DG)
    status, status_time, message = ExitStatus.COMPLETED, math.nan, ""
    i = 0
    solved_any = [bool(law.frozen)] * nl
    try:
        while True:
            code, i, ll = _loop(
                i, i + CHUNK_STEPS - 1, N, sub, dt, every, st.state_bound, x, given, held,
                *plant_args, traj, wind, wtab, *law_args, *team_args,
                FS, IST, Plast, Phold, A, B, mem, cnt, *logs,
            )  # fmt: skip
            if code == RUN_CHUNK:
                continue
            if code == RUN_NEED_SOLVE:
                # the kernel has law ll's A, B of step i: run its solver's cold path and
                # its hold policy on the solver's own arrays
                lw, solver = laws[ll], solvers[ll]
                solver.kernel_state()[0][:] = FS[ll]
                solver.kernel_state()[1][:] = IST[ll]
                last_good = Plast[ll].copy() if solved_any[ll] else None
                try:
                    solver.solve_with_gain(A[ll].copy(), B[ll].copy(), lw.Qr, lw.Rr, copy=False)
                except RiccatiError as err:
                    FS[ll], IST[ll] = solver.kernel_state()[:2]
                    try:
                        Phold[ll] = lw.hold.on_failure(err, last_good)
                    except RiccatiError as final:
                        status, status_time = ExitStatus.RICCATI_FAILURE, i * dt
                        message = str(final)
                        break
                    given[ll], held[ll] = 2, float(lw.hold.held)
                    continue
                FS[ll], IST[ll] = solver.kernel_state()[:2]
                lw.hold.on_success()
                solved_any[ll] = True
                given[ll], held[ll] = 1, 0.0
                continue
            if code == RUN_DONE:
                break
            t_stop = i * dt
            status, status_time, message = stop_status(code, t_stop, x, st.state_bound)
            break
    except KeyboardInterrupt:  # seen between chunks: keep the steps already run
        status, status_time, message = interrupted(i * dt)
        code = RUN_CHUNK
    # rows logged: every control instant before the stop (the stop step itself is
    # logged only when the run completed)
    n_steps = N + 1 if code == RUN_DONE else i
    k = (n_steps - 1) // every + 1 if n_steps > 0 else 0
    for ll, (lw, solver) in enumerate(zip(laws, solvers)):
        solver.kernel_state()[0][:] = FS[ll]
        solver.kernel_state()[1][:] = IST[ll]
        _store_controller_state(lw, mem[ll], Plast[ll], solved_any[ll], rosmc)
        stats = solver.stats
        stats.calls += int(cnt[ll, C_CALLS])
        stats.newton_iterations += int(cnt[ll, C_ITS])
        stats.factorisations += int(cnt[ll, C_FACT])
    extras = {name: DG[:k, sl].copy() for name, sl in _diag_names(rosmc)}
    res = SimulationResult(
        time=T[:k], states=X[:k], reference_position=RP[:k], reference_velocity=RV[:k],
        task=Y[:k], task_reference=YR[:k], input_commanded=UC[:k], input_applied=UA[:k],
        saturated=SAT[:k], input_lower=LO[:k], input_upper=HI[:k],
        state_names=tuple(plant.state_names), input_names=tuple(plant.input_names),
        task_names=tuple(plant.task_names), input_groups=dict(plant.input_groups),
        task_groups=dict(plant.task_groups), extras=extras,
        status=status, status_time=status_time, message=message,
        metadata={**prep.metadata, "engine": "compiled"},
    )  # fmt: skip
    if prep.finalize is not None:
        prep.finalize(res)
    return res


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
