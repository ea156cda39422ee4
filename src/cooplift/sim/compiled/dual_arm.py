"""Compiled closed loop of the ``dual_arm`` scenario kind (Paper B).

One ``@njit(cache=True)`` function runs the whole control period: the joint
references of both arms (IK of each grasp line, unwrapped against the
reference's anchor), the controller (robust SDRE through the auxiliary system
with its vertex uncertainty bounds, or the SDRE-SMC MiSS, of which the nominal
SDRE is the zero-gain case), the object-sharing compensation ``u_add``, the
torque-speed envelope, the RK4 substeps of the plant (modes ``independent``,
``sharing`` and ``closed``) and the logging, including the controller's
diagnostics and the plant's grasp-constraint monitor.

The physics are the reference's own compiled kernels
(:mod:`cooplift.plants.dual_arm` for the plant modes and the object shares,
:mod:`cooplift.plants._arm_kernels`, the line references of
:mod:`cooplift.trajectories._planar_kernels`); the
robust design's vertex bounds come from
:func:`cooplift.controllers._robust_kernels.uncertainty_bounds`, which is
the kernel the Python robust SDRE calls too.  What the reference does in NumPy
(reference assembly and unwrapping, feedback laws, MiSS surface, compensation,
theorem matrix, constraint violation) is ported here in the same order of
operations.

The Riccati equations are solved on the controller's own
:class:`~cooplift.riccati.WarmCARE` state (one stacked block-diagonal solver
under the ``overall`` policy, one per arm under ``independent``).  When a warm
solve is not accepted the kernel returns to Python, which runs the solver's
cold path exactly as :meth:`WarmCARE.solve_with_gain` would after the same
kernel call, applies the controller's gain-hold policy and resumes the kernel.

The theorem margin (smallest eigenvalue of a symmetric 6x6 matrix, LAPACK in
the reference) is not computed in the kernel: the kernel stores the matrices
and Python evaluates them with the same :func:`numpy.linalg.eigvalsh` after
the run.

The reference path is :func:`cooplift.sim.simulate` with the objects of
:meth:`cooplift.scenarios.dual_arm.Scenario.prepare`;
``tests/test_compiled_dual_arm.py`` checks that both give the same result.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.controllers import _robust_kernels as DC
from cooplift.errors import RiccatiError
from cooplift.plants import _arm_kernels as K
from cooplift.plants import dual_arm as DA
from cooplift.riccati import kernels as RK
from cooplift.sim.compiled import _status as C
from cooplift.sim.compiled._status import CHUNK_STEPS, interrupted, stop_status
from cooplift.sim.result import ExitStatus, SimulationResult
from cooplift.trajectories import _planar_kernels as PK

__all__ = ["run_dual_arm"]

# controller kinds
CTRL_ROBUST = 0
CTRL_MISS = 1
# plant modes
MODE_INDEPENDENT = 0
MODE_SHARING = 1
MODE_CLOSED = 2
# layout of the ``cfg`` vector
(
    CF_DT, CF_SUB, CF_BOUND, CF_ALPHA, CF_AB2, CF_A2, CF_EPS, CF_DOMINANT, CF_CTRL, CF_MODE,
    CF_SAT, CF_FRICTION, CF_FF, CF_SHARE, CF_THEOREM, CF_TH_EVERY, CF_KPHI, CF_ZDT, CF_ADT,
    CF_ELBOW_UP,
) = range(20)  # fmt: skip
CF_SIZE = 20
# layout of the ``flags`` int vector (state kept across kernel re-entries)
FL_HOLD, FL_SUCCESS, FL_SOLVER, FL_CODE, FL_NFACT, FL_E0 = range(6)
TWO_PI = 2.0 * np.pi


@njit(cache=True)
def _round_half_even(v):  # pragma: no cover - compiled
    """``round(v)`` as Python and NumPy do it (ties to even)."""
    r = math.floor(v + 0.5)
    if r - v == 0.5 and r % 2.0 != 0.0:
        r -= 1.0
    return r


@njit(cache=True)
def _reference(cfg, t, paths, pn, anchor, rq, rqd, rqdd, rtask, q3, J, Jinv, s3, v3,
               task2):  # fmt: skip  # pragma: no cover - compiled
    """Both arms' joint references (``DualArmReference``); False if a pose is unreachable."""
    elbow_up = cfg[CF_ELBOW_UP] != 0.0
    for k in range(2):
        if not PK.line_reference(paths[k], 0.0, 0.0, 0.0, t, pn[k], elbow_up, q3, rqd[3 * k :],
                                rqdd[3 * k :], task2, J, Jinv, s3, v3):  # fmt: skip
            return False
        for j in range(3):
            rq[3 * k + j] = q3[j]
        rtask[2 * k] = task2[0]
        rtask[2 * k + 1] = task2[1]
    # unwrap against the anchor (DualArmReference._unwrap)
    idx = _round_half_even(t / cfg[CF_ADT])
    idx = min(max(idx, 0.0), anchor.shape[0] - 1.0)
    a = anchor[int(idx)]
    for j in range(6):
        rq[j] = rq[j] + TWO_PI * np.rint((a[j] - rq[j]) / TWO_PI)
    return True


@njit(cache=True)
def _compensation(cfg, pn, ob, xc, rq, rqd, rqdd, u, xd, xdotd, ao, fsh, ws3, wv, D, Cm, dD,
                  J, t3, t4):  # fmt: skip  # pragma: no cover - compiled
    """``u += u_add`` of :class:`DualArmCompensation` (``xc`` arm-major state it sees)."""
    if cfg[CF_MODE] != MODE_INDEPENDENT and not (ob[0] == 0.0 and ob[1] == 0.0):
        for k in range(2):
            for j in range(3):
                xd[6 * k + j] = rq[3 * k + j]
                xd[6 * k + 3 + j] = rqd[3 * k + j]
                xdotd[6 * k + j] = rqd[3 * k + j]
                xdotd[6 * k + 3 + j] = rqdd[3 * k + j]
        DA.object_acceleration(pn[0], pn[1], ob, xd, xdotd, ao, ws3, wv)
        DA.sharing_loads(pn[0], pn[1], ob, xd, rqdd, ao, cfg[CF_SHARE] != 0.0, fsh, ws3, wv)
    else:
        for k in range(2):
            for j in range(3):
                fsh[k, j] = 0.0
    for k in range(2):
        p = pn[k]
        q = xc[6 * k : 6 * k + 3]
        qd = xc[6 * k + 3 : 6 * k + 6]
        K.gravity(p, q, t3)
        if cfg[CF_FRICTION] != 0.0:
            K.friction_nonviscous(p, qd, t4)
            for j in range(3):
                t3[j] += t4[j]
        K.jacobian(p, q, J)
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += J[m, j] * fsh[k, m]
            t3[j] -= acc
        if cfg[CF_FF] != 0.0:
            K.mass_matrix(p, q, D)
            K.coriolis_matrix(p, q, qd, dD, Cm)
            for r in range(3):
                a1 = 0.0
                for c in range(3):
                    a1 += D[r, c] * rqdd[3 * k + c]
                a2 = 0.0
                for c in range(3):
                    cc = Cm[r, c] + (p[15 + r] if r == c else 0.0)
                    a2 += cc * rqd[3 * k + c]
                t3[r] += a1 + a2
        for j in range(3):
            u[3 * k + j] += t3[j]


@njit(cache=True)
def _plant_derivative(mode, pt, ob, xa, u, xdot, fsh, ws3, wv, big):  # pragma: no cover
    """Arm-major ``xdot`` of :class:`DualArmPlant` (``share_inertia`` False)."""
    if mode == MODE_CLOSED:
        DA.closed_chain_derivative(pt[0], pt[1], ob, xa, u, xdot, ws3, wv)
    elif mode == MODE_SHARING:
        DA.sharing_derivative(pt[0], pt[1], ob, xa, u, xdot, fsh, ws3, wv, big)
    else:
        DA.loaded_derivative(pt[0], pt[1], xa, u, fsh, xdot, ws3, wv)


@njit(cache=True)
def _loop(
    i0, i1, N, cfg, flags, held_now, xa, pn, pt, ob, obt, paths, anchor, to_plant, comp_idx,
    pv, Rhat, Rinv, cQ, Wq, Wr, ksig, cols, ns,
    SA, SB, SQ, SR, fs0, ist0, fs1, ist1, P0, P1, given, Plast, istat, fstat,
    z, e0, Tbuf,
    T, X, RP, RV, Y, YR, UC, UA, SAT, LO, HI, EX,
    Ak, Bk, Hk, Mk, Dk, Dinvk, A0, B0, Wb, D, Dinv, Cm, dD, E,
    ws3, wv, ws3c, wvc, big, fsh, fplant, rq, rqd, rqdd, rtask, q3, J, Jinv, s3, v3, task2,
    xc, e, Ke, u, ua, lo, hi, xd, xdotd, ao, t3, t4, t6, G, xs, kk,
):  # fmt: skip  # pragma: no cover - compiled
    """Run control steps ``i0..N``; return ``(code, i)`` (``_status.RUN_*``).

    ``flags[FL_HOLD]`` 1: this step reuses ``Plast`` (gain hold); ``given[s]``
    1: solver ``s`` already holds this step's solution.  On ``RUN_NEED_SOLVE``
    ``flags[FL_SOLVER]``, ``flags[FL_CODE]``, ``flags[FL_NFACT]`` tell which
    solver failed and how (the return values of ``warm_solve_blocks``).
    ``EX`` columns: theorem margin placeholder (2), u_robust (6), u_feedback
    (6), H_trace (2), M_trace (2), riccati_held (1), sliding_surface (6),
    u_switch (6), constraint position (1) and angle (1).
    """
    dt = cfg[CF_DT]
    sub = int(cfg[CF_SUB])
    h = dt / sub
    mode = int(cfg[CF_MODE])
    robust = cfg[CF_CTRL] == CTRL_ROBUST
    alpha = cfg[CF_ALPHA]
    ab2 = cfg[CF_AB2]
    a2 = cfg[CF_A2]
    every = int(cfg[CF_TH_EVERY])
    nu = SB.shape[2] // 2 if ns == 1 else SB.shape[2]
    for i in range(i0, N + 1):
        t = i * dt
        if not _reference(cfg, t, paths, pn, anchor, rq, rqd, rqdd, rtask, q3, J, Jinv, s3,
                          v3, task2):  # fmt: skip
            return C.RUN_BAD_REFERENCE, i
        # ---------------------------------------------------------- SDC / bounds
        for k in range(2):
            xk = xa[6 * k : 6 * k + 6]
            if robust:
                DC.uncertainty_bounds(pn[k], pv[k], xk, Rhat[k], alpha, cfg[CF_DOMINANT] != 0.0,
                                      cfg[CF_EPS], Hk[k], Mk[k], A0, B0, D, Dinv, Cm, dD, E,
                                      Wb)  # fmt: skip
                for r in range(6):
                    for c in range(6):
                        Ak[k, r, c] = A0[r, c]
                        Wq[k, r, c] = Hk[k, r, c] + a2 * Mk[k, r, c]
                    for c in range(3):
                        Bk[k, r, c] = B0[r, c]
                        Bk[k, r, 3 + c] = alpha if (r == c) else 0.0
                for r in range(6):
                    for c in range(6):
                        Wq[k, r, c] += cQ[k, r, c]
            else:
                K.sdc(pn[k], xk, Ak[k], Bk[k], Dk[k], Dinvk[k], Cm, dD)
        # ---------------------------------------------------------- Riccati
        if flags[FL_HOLD] == 0:
            if ns == 1:
                for k in range(2):
                    for r in range(6):
                        for c in range(6):
                            SA[0, 6 * k + r, 6 * k + c] = Ak[k, r, c]
                            SQ[0, 6 * k + r, 6 * k + c] = Wq[k, r, c]
                        for c in range(nu):
                            SB[0, 6 * k + r, cols[k, c]] = Bk[k, r, c]
                    for r in range(nu):
                        for c in range(nu):
                            SR[0, cols[k, r], cols[k, c]] = Wr[k, r, c]
            else:
                for k in range(2):
                    for r in range(6):
                        for c in range(6):
                            SA[k, r, c] = Ak[k, r, c]
                            SQ[k, r, c] = Wq[k, r, c]
                        for c in range(nu):
                            SB[k, r, c] = Bk[k, r, c]
                    for r in range(nu):
                        for c in range(nu):
                            SR[k, r, c] = Wr[k, r, c]
            for s in range(ns):
                if given[s] != 0:
                    continue
                # one call site: the solver kernel is compiled into this loop once
                fs = fs0 if s == 0 else fs1
                ist = ist0 if s == 0 else ist1
                res = RK.warm_solve_blocks(SA[s], SB[s], SQ[s], SR[s], fs, ist)
                istat[s, 0] += 1
                istat[s, 2] += res[3]
                if not res[1]:
                    flags[FL_SOLVER] = s
                    flags[FL_CODE] = res[0]
                    flags[FL_NFACT] = res[3]
                    return C.RUN_NEED_SOLVE, i
                istat[s, 1] += res[2]
                istat[s, 3] = res[2]
                fstat[s] = res[4]
                given[s] = 1
            for k in range(2):
                for r in range(6):
                    for c in range(6):
                        if ns == 1:
                            Plast[k, r, c] = P0[6 * k + r, 6 * k + c]
                        elif k == 0:
                            Plast[k, r, c] = P0[r, c]
                        else:
                            Plast[k, r, c] = P1[r, c]
            flags[FL_SUCCESS] = 1
            held_now = 0.0
        # ---------------------------------------------------------- feedback law
        for k in range(2):
            for j in range(3):
                e[k, j] = xa[6 * k + j] - rq[3 * k + j]
                e[k, 3 + j] = xa[6 * k + 3 + j] - rqd[3 * k + j]
        if not robust and flags[FL_E0] == 0:
            for k in range(2):
                for j in range(6):
                    e0[k, j] = e[k, j]
            flags[FL_E0] = 1
        for k in range(2):
            P = Plast[k]
            for r in range(6):
                acc = 0.0
                for c in range(6):
                    acc += P[r, c] * e[k, c]
                Ke[r] = acc
            if robust:
                # uk = -(Rhat^-1 (B' (K e)))
                for r in range(3):
                    acc = 0.0
                    for c in range(6):
                        acc += Bk[k, c, r] * Ke[c]
                    t3[r] = acc
                for r in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += Rinv[k, r, c] * t3[c]
                    u[3 * k + r] = -acc
                    EX[i, 8 + 3 * k + r] = -acc
                    EX[i, 2 + 3 * k + r] = -(alpha / ab2) * Ke[r]
                if cfg[CF_THEOREM] != 0.0 and i % every == 0:
                    # T = cQ - 2 ab2 (Omega' Omega), Omega = -(alpha / ab2) P[0:3, :]
                    TT = Tbuf[i // every, k]
                    for r in range(3):
                        for c in range(6):
                            G[r, c] = -(alpha / ab2) * P[r, c]
                    for r in range(6):
                        for c in range(6):
                            acc = 0.0
                            for m in range(3):
                                acc += G[m, r] * G[m, c]
                            TT[r, c] = cQ[k, r, c] - 2.0 * ab2 * acc
                EX[i, 14 + k] = np.trace(Hk[k])
                EX[i, 16 + k] = np.trace(Mk[k])
            else:
                # G = R^-1 (B' P); u_opt = -(G e)
                for r in range(3):
                    for c in range(6):
                        acc = 0.0
                        for m in range(6):
                            acc += Bk[k, m, r] * P[m, c]
                        t6[r, c] = acc
                for r in range(3):
                    for c in range(6):
                        acc = 0.0
                        for m in range(3):
                            acc += Rinv[k, r, m] * t6[m, c]
                        G[r, c] = acc
                for r in range(3):
                    acc = 0.0
                    for c in range(6):
                        acc += G[r, c] * e[k, c]
                    t3[r] = -acc
                # s = D (e - e0 - z)[3:6]
                for j in range(6):
                    xs[j] = e[k, j] - e0[k, j] - z[k, j]
                for r in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += Dk[k, r, c] * xs[3 + c]
                    sv = acc
                    w = min(max(sv / cfg[CF_KPHI], -1.0), 1.0)
                    usw = -ksig[r] * w
                    u[3 * k + r] = t3[r] + usw
                    EX[i, 19 + 3 * k + r] = sv
                    EX[i, 25 + 3 * k + r] = usw
                # z += dt ((A - B G) e)
                for r in range(6):
                    acc = 0.0
                    for c in range(6):
                        bg = 0.0
                        for m in range(3):
                            bg += Bk[k, r, m] * G[m, c]
                        acc += (Ak[k, r, c] - bg) * e[k, c]
                    xs[r] = acc
                for r in range(6):
                    z[k, r] += cfg[CF_ZDT] * xs[r]
        EX[i, 18] = held_now
        # ---------------------------------------------------------- u_add
        for j in range(12):
            xc[j] = xa[comp_idx[j]]
        for j in range(6):
            ua[j] = 0.0
        _compensation(cfg, pn, ob, xc, rq, rqd, rqdd, ua, xd, xdotd, ao, fsh, ws3c, wvc, D,
                      Cm, dD, J, t3, t4)  # fmt: skip
        for j in range(6):
            u[j] += ua[j]
        for j in range(6):
            if not abs(u[j]) < math.inf:
                return C.RUN_NON_FINITE_COMMAND, i
        # ---------------------------------------------------------- actuator
        if cfg[CF_SAT] != 0.0:
            K.torque_limits(pt[0], xa[3:6], lo[0:3], hi[0:3])
            K.torque_limits(pt[1], xa[9:12], lo[3:6], hi[3:6])
            for j in range(6):
                ua[j] = min(max(u[j], lo[j]), hi[j])
        else:
            for j in range(6):
                lo[j] = -math.inf
                hi[j] = math.inf
                ua[j] = u[j]
        # ---------------------------------------------------------- log
        T[i] = t
        for j in range(12):
            X[i, to_plant[j]] = xa[j]
        for j in range(6):
            RP[i, j] = rq[j]
            RV[i, j] = rqd[j]
            UC[i, j] = u[j]
            UA[i, j] = ua[j]
            SAT[i, j] = ua[j] != u[j]
            LO[i, j] = lo[j]
            HI[i, j] = hi[j]
        for j in range(4):
            YR[i, j] = rtask[j]
        for k in range(2):
            K.forward_kinematics(pn[k], xa[6 * k : 6 * k + 3], t3)
            Y[i, 2 * k] = t3[0]
            Y[i, 2 * k + 1] = t3[1]
        if mode != MODE_INDEPENDENT:
            # DualArm.constraint_violation on the true model
            K.forward_kinematics(pt[0], xa[0:3], t3)
            K.forward_kinematics(pt[1], xa[6:9], t4)
            phl = t3[2] - obt[6]
            phr = t4[2] - obt[7]
            dphi = math.atan2(math.sin(phr - phl), math.cos(phr - phl))
            ph = phl + 0.5 * dphi
            cph = math.cos(ph)
            sph = math.sin(ph)
            dx = (t3[0] - (cph * obt[2] - sph * obt[3])) - (t4[0] - (cph * obt[4] - sph * obt[5]))
            dy = (t3[1] - (sph * obt[2] + cph * obt[3])) - (t4[1] - (sph * obt[4] + cph * obt[5]))
            EX[i, 31] = math.sqrt(dx * dx + dy * dy)
            EX[i, 32] = abs(dphi)
        if i == N:
            break
        # ---------------------------------------------------------- RK4 substeps
        # (one derivative call site: stage s evaluates at xa + c_s h k_{s-1}, with
        # c_s h formed as the Python rk4_step forms it, (0.5 h) or h)
        for _ in range(sub):
            for stage in range(4):
                if stage == 0:
                    for j in range(12):
                        xs[j] = xa[j]
                else:
                    ch = h if stage == 3 else 0.5 * h
                    kp = kk[stage - 1]
                    for j in range(12):
                        xs[j] = xa[j] + ch * kp[j]
                _plant_derivative(mode, pt, obt, xs, ua, kk[stage], fplant, ws3, wv, big)
            for j in range(12):
                xa[j] = xa[j] + (h / 6.0) * (kk[0, j] + 2.0 * kk[1, j] + 2.0 * kk[2, j] + kk[3, j])
        bigv = 0.0
        for j in range(12):
            if not abs(xa[j]) < math.inf:
                return C.RUN_NON_FINITE, i + 1
            bigv = max(bigv, abs(xa[j]))
        if bigv > cfg[CF_BOUND]:
            return C.RUN_DIVERGED, i + 1
        flags[FL_HOLD] = 0
        for s in range(ns):
            given[s] = 0
        if i == i1:
            return C.RUN_CHUNK, i + 1
    return C.RUN_DONE, N


# --------------------------------------------------------------------------- driver
def _paths(ref) -> np.ndarray | None:
    """``(2, PATH_SIZE)`` line records of both arms' grasp lines (None if not lines).

    Each arm reference offers its own record through ``compiled()``.
    """
    out = np.zeros((2, PK.PATH_SIZE))
    for k, r in enumerate(ref.refs):
        spec = r.compiled() if callable(getattr(r, "compiled", None)) else None
        if spec is None:
            return None
        out[k] = spec.params[0]
    return out


def _law(ctrl):
    """``(kind, law object, extra keys)`` of a dual-arm controller, or None if not compiled."""
    from cooplift.controllers.miss import MiSS
    from cooplift.controllers.robust_sdre import RobustSDRE
    from cooplift.controllers.stacked import StackedSDRE

    if type(ctrl) is RobustSDRE:
        return CTRL_ROBUST, ctrl, ("theorem_margin", "u_robust", "u_feedback", "H_trace",
                                   "M_trace", "riccati_held")  # fmt: skip
    if type(ctrl) is MiSS:
        return CTRL_MISS, ctrl, ("sliding_surface", "u_switch", "riccati_held")
    if type(ctrl) is StackedSDRE and type(ctrl.law) is MiSS:
        return CTRL_MISS, ctrl.law, ("riccati_held",)
    return None


#: Columns of each logged diagnostic in the kernel's ``EX`` array.
_EX_COLUMNS = {
    "theorem_margin": slice(0, 2),
    "u_robust": slice(2, 8),
    "u_feedback": slice(8, 14),
    "H_trace": slice(14, 16),
    "M_trace": slice(16, 18),
    "riccati_held": slice(18, 19),
    "sliding_surface": slice(19, 25),
    "u_switch": slice(25, 31),
    "constraint_position_m": slice(31, 32),
    "constraint_angle_rad": slice(32, 33),
}
_EX_SIZE = 33


def run_dual_arm(scenario, prep) -> SimulationResult | None:
    """Run a prepared ``dual_arm`` scenario with the compiled loop.

    Parameters
    ----------
    scenario
        The :class:`cooplift.scenarios.dual_arm.Scenario`.
    prep
        Its :class:`~cooplift.scenarios.base.Prepared` objects; the loop reads
        their parameters and uses the controller's own Riccati solver state.

    Returns
    -------
    SimulationResult or None
        ``None`` for configurations without a compiled loop (``log_every > 1``,
        a disturbance, the ``object`` policy, ``share_inertia``, other
        trajectories or controllers); those run in Python.
    """
    from cooplift.controllers.compensation import DualArmCompensation
    from cooplift.plants.dual_arm import DualArmPlant
    from cooplift.trajectories.dual_arm import DualArmReference

    st = prep.settings
    plant = prep.plant
    ref = prep.trajectory
    if st.log_every != 1 or prep.disturbance is not None:
        return None
    if type(plant) is not DualArmPlant or plant.share_inertia:
        return None
    if type(ref) is not DualArmReference or len(ref.refs) != 2:
        return None
    found = _law(prep.controller)
    if found is None:
        return None
    kind, law, keys = found
    comp = law.compensation
    if comp is not None and (type(comp) is not DualArmCompensation or comp.share_inertia):
        return None
    arms = law.arms
    if len(arms) != 2:
        return None
    paths = _paths(ref)
    if paths is None:
        return None
    pn = np.ascontiguousarray(np.stack([a.kernel_params for a in arms]))
    kin = [0, 1, 2, 13, 14]  # lengths and base: all the reference's IK reads
    if any(
        not np.array_equal(r.arm.kernel_params[kin], a.kernel_params[kin])
        for r, a in zip(ref.refs, arms)
    ):
        return None  # the reference's IK uses other kinematics than the controller
    if not (np.array_equal(plant._oL, pn[0]) and np.array_equal(plant._oR, pn[1])):
        return None  # task output through other kinematics
    mode = {"independent": MODE_INDEPENDENT, "sharing": MODE_SHARING, "closed": MODE_CLOSED}[
        plant.mode
    ]
    pt = np.ascontiguousarray(np.stack([plant._pL, plant._pR]))
    obt = np.array(plant._ob, dtype=float)
    if comp is not None and comp.obj is not None:
        ob = comp.obj.packed(comp.arms[0].params.gravity)
    else:
        ob = np.zeros(9)
    if comp is not None and (mode == MODE_INDEPENDENT) != (comp.obj is None):
        return None  # compensation and plant disagree on the object: not compiled

    N = st.n_control_steps
    dt = st.dt_control
    cfg = np.zeros(CF_SIZE)
    cfg[CF_DT] = dt
    cfg[CF_SUB] = st.substeps
    cfg[CF_BOUND] = st.state_bound
    cfg[CF_CTRL] = kind
    cfg[CF_MODE] = mode
    cfg[CF_SAT] = float(plant.saturation)
    cfg[CF_ADT] = ref.anchor_dt
    cfg[CF_ELBOW_UP] = float(ref.refs[0].elbow == "up")
    if ref.refs[1].elbow != ref.refs[0].elbow:
        return None
    if comp is not None:
        cfg[CF_FRICTION] = float(comp.friction)
        cfg[CF_FF] = float(comp.feedforward)
        cfg[CF_SHARE] = float(comp.share_inertia)
        # no compensation at all is not a configuration of the scenario kind
    else:
        return None
    every = 1
    if kind == CTRL_ROBUST:
        cfg[CF_ALPHA] = law.alpha
        cfg[CF_AB2] = law.ab2
        cfg[CF_A2] = law.a**2
        cfg[CF_EPS] = law.eps
        cfg[CF_DOMINANT] = float(law.bound == "dominant")
        cfg[CF_THEOREM] = float(law.check_theorem)
        every = law.theorem_every
        cfg[CF_TH_EVERY] = every
        if law._step != 0:
            return None  # a used controller: its theorem cadence is not the loop's
        pv = np.ascontiguousarray(np.stack(law.pv)) if law.pv[0].shape == law.pv[1].shape else None
        if pv is None:
            return None
        Rhat = np.stack(law.Rhat)
        Rinv = np.stack(law.Rhat_inv)
        cQ = np.stack(law._cQ)
        Wq = np.zeros((2, 6, 6))
        Wr = np.stack(law._Rbar)
        ksig = np.zeros(3)
        nu = 6
    else:
        cfg[CF_KPHI] = law.phi
        cfg[CF_ZDT] = law.dt
        cfg[CF_TH_EVERY] = 1
        if law._e0 is not None:
            return None
        pv = np.zeros((2, 0, K.N_PARAMS))
        Rhat = np.stack(law.R)
        Rinv = np.stack(law.Rinv)
        cQ = np.zeros((2, 6, 6))
        Wq = np.ascontiguousarray(np.stack(law.Q))
        Wr = np.ascontiguousarray(np.stack(law.R))
        ksig = np.array(law.k_sigma, dtype=float)
        nu = 3
    riccati = law.riccati
    if riccati.policy == "overall":
        solvers = [riccati.solver]
        cols = np.array(riccati.cols, dtype=np.int64)
        SA = np.zeros((1, 12, 12))
        SB = np.zeros((1, 12, 2 * nu))
        SQ = np.zeros((1, 12, 12))
        SR = np.zeros((1, 2 * nu, 2 * nu))
    else:
        solvers = list(riccati.solvers)
        cols = np.zeros((2, nu), dtype=np.int64)
        SA = np.zeros((2, 6, 6))
        SB = np.zeros((2, 6, nu))
        SQ = np.zeros((2, 6, 6))
        SR = np.zeros((2, nu, nu))
    ns = len(solvers)
    s1 = solvers[-1]
    fs0, ist0, P0 = solvers[0].kernel_state()
    fs1, ist1, P1 = s1.kernel_state()
    hold = law.hold

    n1 = N + 1
    T = np.zeros(n1)
    X = np.zeros((n1, 12))
    RP = np.zeros((n1, 6))
    RV = np.zeros((n1, 6))
    Y = np.zeros((n1, 4))
    YR = np.zeros((n1, 4))
    UC = np.zeros((n1, 6))
    UA = np.zeros((n1, 6))
    SAT = np.zeros((n1, 6), dtype=np.bool_)
    LO = np.zeros((n1, 6))
    HI = np.zeros((n1, 6))
    EX = np.zeros((n1, _EX_SIZE))
    Tbuf = np.zeros((N // every + 1 if kind == CTRL_ROBUST else 1, 2, 6, 6))
    xa = np.array(prep.x0, dtype=float)[DA.TO_ARM_MAJOR]
    ws3, wv = DA._workspace()
    ws3c, wvc = DA._workspace()
    z3 = lambda: np.zeros(3)  # noqa: E731
    work = dict(
        Ak=np.zeros((2, 6, 6)), Bk=np.zeros((2, 6, nu)), Hk=np.zeros((2, 6, 6)),
        Mk=np.zeros((2, 6, 6)), Dk=np.zeros((2, 3, 3)), Dinvk=np.zeros((2, 3, 3)),
        A0=np.zeros((6, 6)), B0=np.zeros((6, 3)), Wb=np.zeros((5, 3, 3)),
        D=np.zeros((3, 3)), Dinv=np.zeros((3, 3)), Cm=np.zeros((3, 3)), dD=np.zeros((3, 3, 3)),
        E=np.zeros((2, 3, 3)), ws3=ws3, wv=wv, ws3c=ws3c, wvc=wvc, big=np.zeros((6, 7)),
        fsh=np.zeros((2, 3)), fplant=np.array(plant._f, dtype=float), rq=np.zeros(6),
        rqd=np.zeros(6), rqdd=np.zeros(6), rtask=np.zeros(4), q3=z3(), J=np.zeros((3, 3)),
        Jinv=np.zeros((3, 3)), s3=z3(), v3=z3(), task2=np.zeros(2), xc=np.zeros(12),
        e=np.zeros((2, 6)), Ke=np.zeros(6), u=np.zeros(6), ua=np.zeros(6), lo=np.zeros(6),
        hi=np.zeros(6), xd=np.zeros(12), xdotd=np.zeros(12), ao=z3(), t3=z3(), t4=z3(),
        t6=np.zeros((3, 6)), G=np.zeros((3, 6)), xs=np.zeros(12), kk=np.zeros((4, 12)),
    )  # fmt: skip
    flags = np.zeros(6, dtype=np.int64)
    given = np.zeros(2, dtype=np.int64)
    Plast = np.zeros((2, 6, 6))
    istat = np.zeros((2, 4), dtype=np.int64)
    fstat = np.zeros(2)
    z = np.zeros((2, 6))
    e0 = np.zeros((2, 6))
    comp_idx = np.arange(12)  # both laws hand u_add the plant state (arm-major inside)
    anchor = np.ascontiguousarray(ref.anchor)

    status, status_time, message = ExitStatus.COMPLETED, math.nan, ""
    i = 0
    held_now = 0.0
    solved_any = False
    n_logged = 0
    try:
        while True:
            code, i = _loop(
                i, i + CHUNK_STEPS - 1, N, cfg, flags, held_now, xa, pn, pt, ob, obt, paths,
                anchor, DA.TO_ARM_MAJOR, comp_idx, pv, Rhat, Rinv, cQ, Wq, Wr, ksig,
                cols, ns, SA, SB, SQ, SR, fs0, ist0, fs1, ist1, P0, P1, given, Plast, istat, fstat,
                z, e0, Tbuf, T, X, RP, RV, Y, YR, UC, UA, SAT, LO, HI, EX, **work,
            )  # fmt: skip
            if flags[FL_SUCCESS]:
                # steps solved inside the kernel since the last return
                hold.on_success()
                solved_any = True
                flags[FL_SUCCESS] = 0
            if code == C.RUN_CHUNK:
                continue
            if code == C.RUN_NEED_SOLVE:
                s = int(flags[FL_SOLVER])
                solver = solvers[s]
                try:
                    # what WarmCARE._run does after a kernel call that was not accepted
                    solver._slow(SA[s], SB[s], SQ[s], SR[s], int(flags[FL_CODE]))
                except RiccatiError as err:
                    if not solved_any:
                        status, status_time, message = ExitStatus.RICCATI_FAILURE, i * dt, str(err)
                        n_logged = i
                        break
                    try:
                        hold.on_failure(err, Plast[0])
                    except RiccatiError as final:
                        status, status_time = ExitStatus.RICCATI_FAILURE, i * dt
                        message = str(final)
                        n_logged = i
                        break
                    flags[FL_HOLD] = 1
                    held_now = float(hold.held)
                    continue
                given[s] = 1
                continue
            if code == C.RUN_DONE:
                n_logged = N + 1
                break
            t_stop = i * dt
            n_logged = i
            # xa holds the same magnitudes as the plant-order state
            status, status_time, message = stop_status(code, t_stop, xa, st.state_bound)
            break
    except KeyboardInterrupt:  # seen between chunks: keep the steps already run
        status, status_time, message = interrupted(i * dt)
        n_logged = i
    k = n_logged
    # solver counters of the warm calls made inside the kernel
    for s, solver in enumerate(solvers):
        sst = solver.stats
        sst.calls += int(istat[s, 0])
        sst.newton_iterations += int(istat[s, 1])
        sst.factorisations += int(istat[s, 2])
    # keep the controller consistent with the Python loop
    if solved_any:
        law._P = [Plast[0].copy(), Plast[1].copy()]
    if kind == CTRL_MISS:
        law._z[:] = z
        if flags[FL_E0]:
            law._e0 = e0.copy()
    else:
        law._step = k
    extras = {}  # the Python loop creates each diagnostic at its first logged row
    for key in keys if k else ():
        extras[key] = EX[:k, _EX_COLUMNS[key]].copy()
    if kind == CTRL_ROBUST and k:
        margin = extras["theorem_margin"]
        if law.check_theorem:
            ev = np.linalg.eigvalsh(Tbuf[: (k - 1) // every + 1])[..., 0]
            margin[:] = ev[np.arange(k) // every]
        else:
            margin[:] = 0.0
    if mode != MODE_INDEPENDENT and k:
        extras["constraint_position_m"] = EX[:k, 31:32].copy()
        extras["constraint_angle_rad"] = EX[:k, 32:33].copy()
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
