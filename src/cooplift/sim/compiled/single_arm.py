"""Compiled closed loop of the ``single_arm`` scenario kind.

The whole control period (reference, SDC factorisation, warm Riccati solve,
compensation, actuator envelope, RK4 substeps, logging) runs in one
``@njit(cache=True)`` function without Python calls or allocations.  The
Riccati state lives in the controller's own :class:`~cooplift.riccati.WarmCARE`
arrays, so the compiled loop and the Python loop share the solver, its warm
start and its fallback: when the warm Newton-Kleinman path cannot accept a
step, the kernel returns to Python, which runs the solver's cold path (and
the controller's gain-hold policy) for that step and resumes the kernel.

The reference path is :func:`cooplift.sim.simulate` with the objects built by
:meth:`cooplift.scenarios.single_arm.Scenario.prepare`; ``tests/test_compiled.py``
checks that both give the same trajectory.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cooplift.errors import RiccatiError
from cooplift.plants import _arm_kernels as K
from cooplift.riccati import kernels as RK
from cooplift.sim.compiled import _arm_common as C
from cooplift.sim.compiled._status import stop_status
from cooplift.sim.result import ExitStatus, SimulationResult

__all__ = ["run_single_arm"]


@njit(cache=True)
def _loop(
    i0, N, sub, dt, bound, x, p_true, p_ctrl, path, elbow_up, anchor, adt, flags,
    Q, R, Rinv, fs, ist, P, Plast, Phold, use_given,
    T, X, RP, RV, Y, YR, UC, UA, SAT, LO, HI, HELD, held_now,
    A, B, D, Dinv, Cm, dD, work, J, Jinv, s3, v3, qr, qdr, qddr, task, e, u, ua, lo, hi,
    xs, k1, k2, k3, k4, d0, out3,
):  # fmt: skip  # pragma: no cover - compiled
    """Run control steps ``i0..N``; return ``(code, i)`` (see ``_arm_common.RUN_*``).

    ``use_given``: 0 solve the step's Riccati equation warm; 1 the caller has
    just solved it (P in the solver state); 2 use ``Phold`` (gain hold).
    ``flags``: [saturation, friction compensation, feedforward].
    """
    h = dt / sub
    for i in range(i0, N + 1):
        t = i * dt
        if not C.line_reference(path, 0.0, 0.0, 0.0, t, p_ctrl, elbow_up, qr, qdr, qddr,
                                task, J, Jinv, s3, v3):  # fmt: skip
            return C.RUN_BAD_REFERENCE, i
        C.unwrap_to_anchor(qr, anchor, adt, t)
        # --- controller: SDC at the measured state, Riccati, feedback + u_add
        K.sdc(p_ctrl, x, A, B, D, Dinv, Cm, dD)
        if use_given == 0:
            if not RK.warm_solve_blocks(A, B, Q, R, fs, ist)[1]:
                return C.RUN_NEED_SOLVE, i
            Puse = P
        elif use_given == 1:
            Puse = P
        else:
            Puse = Phold
        if use_given != 2:
            for r in range(6):
                for c in range(6):
                    Plast[r, c] = P[r, c]
        use_given = 0
        for j in range(3):
            e[j] = x[j] - qr[j]
            e[3 + j] = x[3 + j] - qdr[j]
        # u = -(Rinv (B' (P e)))  (same association as the Python controller)
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += Puse[r, c] * e[c]
            xs[r] = acc
        for r in range(3):
            acc = 0.0
            for c in range(6):
                acc += B[c, r] * xs[c]
            out3[r] = acc
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += Rinv[r, c] * out3[c]
            u[r] = -acc
        K.gravity(p_ctrl, x[:3], out3)
        for j in range(3):
            u[j] += out3[j]
        if flags[1] != 0.0:
            K.friction_nonviscous(p_ctrl, x[3:], out3)
            for j in range(3):
                u[j] += out3[j]
        if flags[2] != 0.0:
            K.mass_matrix(p_ctrl, x[:3], D)
            K.coriolis_matrix(p_ctrl, x[:3], x[3:], dD, Cm)
            for r in range(3):
                acc = 0.0
                for c in range(3):
                    acc += D[r, c] * qddr[c] + Cm[r, c] * qdr[c]
                u[r] += acc + p_ctrl[15 + r] * qdr[r]
        for j in range(3):
            if not abs(u[j]) < math.inf:
                return C.RUN_NON_FINITE_COMMAND, i
        # --- actuator: torque-speed envelope of the true motors
        if flags[0] != 0.0:
            K.torque_limits(p_true, x[3:], lo, hi)
            for j in range(3):
                ua[j] = min(max(u[j], lo[j]), hi[j])
        else:
            for j in range(3):
                lo[j] = -math.inf
                hi[j] = math.inf
                ua[j] = u[j]
        # --- log
        T[i] = t
        for j in range(6):
            X[i, j] = x[j]
        for j in range(3):
            RP[i, j] = qr[j]
            RV[i, j] = qdr[j]
            UC[i, j] = u[j]
            UA[i, j] = ua[j]
            SAT[i, j] = ua[j] != u[j]
            LO[i, j] = lo[j]
            HI[i, j] = hi[j]
        K.forward_kinematics(p_ctrl, x[:3], out3)
        Y[i, 0] = out3[0]
        Y[i, 1] = out3[1]
        YR[i, 0] = task[0]
        YR[i, 1] = task[1]
        HELD[i] = held_now
        if i == N:
            break
        # --- RK4 substeps with the input held
        for _ in range(sub):
            K.forward_dynamics(p_true, x, ua, d0, k1, D, Dinv, Cm, dD, work)
            for j in range(6):
                xs[j] = x[j] + 0.5 * h * k1[j]
            K.forward_dynamics(p_true, xs, ua, d0, k2, D, Dinv, Cm, dD, work)
            for j in range(6):
                xs[j] = x[j] + 0.5 * h * k2[j]
            K.forward_dynamics(p_true, xs, ua, d0, k3, D, Dinv, Cm, dD, work)
            for j in range(6):
                xs[j] = x[j] + h * k3[j]
            K.forward_dynamics(p_true, xs, ua, d0, k4, D, Dinv, Cm, dD, work)
            for j in range(6):
                x[j] = x[j] + (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        big = 0.0
        for j in range(6):
            if not abs(x[j]) < math.inf:
                return C.RUN_NON_FINITE, i + 1
            big = max(big, abs(x[j]))
        if big > bound:
            return C.RUN_DIVERGED, i + 1
        held_now = 0.0
    return C.RUN_DONE, N


def run_single_arm(scenario, prep) -> SimulationResult:
    """Run a prepared ``single_arm`` scenario with the compiled loop.

    Parameters
    ----------
    scenario
        The :class:`cooplift.scenarios.single_arm.Scenario`.
    prep
        Its :class:`~cooplift.scenarios.base.Prepared` objects (plant,
        controller, trajectory, x0, settings): the compiled loop reads their
        parameters and uses the controller's own Riccati solver state.
    """
    st = prep.settings
    if st.log_every != 1:
        return None  # the compiled loop logs every sample; let the Python loop decimate
    ctrl = prep.controller
    plant = prep.plant
    ref = prep.trajectory
    line = ref.path
    N = st.n_control_steps
    sub = st.substeps
    dt = st.dt_control
    path = np.zeros(C.PATH_SIZE)
    path[C.PATH_X0], path[C.PATH_Y0] = line.start
    path[C.PATH_X1], path[C.PATH_Y1] = line.end
    path[C.PATH_PHI] = line.phi
    prof = line.profile
    path[C.PATH_T] = prof.duration
    path[C.PATH_EXTRAP] = float(getattr(prof, "extrapolate", False))
    path[C.PATH_PROFILE] = (
        C.PROFILE_QUINTIC if type(prof).__name__ == "Quintic" else C.PROFILE_LITERAL
    )
    comp = ctrl.compensation
    flags = np.array([float(plant.saturation), float(comp.use_friction), float(comp.use_ff)])
    p_true = plant.arm._p
    p_ctrl = comp.arm._p
    if plant.kinematics._p is not p_ctrl and not np.array_equal(plant.kinematics._p, p_ctrl):
        return None  # task output through other kinematics: not compiled
    solver = ctrl.solver
    fs, ist = solver._fs, solver._ist
    P = solver._P
    n1 = N + 1
    T = np.zeros(n1)
    X = np.zeros((n1, 6))
    RP = np.zeros((n1, 3))
    RV = np.zeros((n1, 3))
    Y = np.zeros((n1, 2))
    YR = np.zeros((n1, 2))
    UC = np.zeros((n1, 3))
    UA = np.zeros((n1, 3))
    SAT = np.zeros((n1, 3), dtype=np.bool_)
    LO = np.zeros((n1, 3))
    HI = np.zeros((n1, 3))
    HELD = np.zeros(n1)
    ws = K.workspace()
    z3 = lambda: np.zeros(3)  # noqa: E731
    z6 = lambda: np.zeros(6)  # noqa: E731
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    x = np.array(prep.x0, dtype=float)
    Phold = np.zeros((6, 6))
    Plast = np.zeros((6, 6))
    scratch = dict(
        J=np.zeros((3, 3)), Jinv=np.zeros((3, 3)), s3=z3(), v3=z3(), qr=z3(), qdr=z3(),
        qddr=z3(), task=np.zeros(2), e=z6(), u=z3(), ua=z3(), lo=z3(), hi=z3(),
        xs=z6(), k1=z6(), k2=z6(), k3=z6(), k4=z6(), d0=z3(), out3=z3(),
    )  # fmt: skip
    Q, R, Rinv = ctrl.Q, ctrl.R, ctrl.Rinv
    elbow_up = ref.elbow == "up"
    status, status_time, message = ExitStatus.COMPLETED, math.nan, ""
    i = 0
    use_given = 0
    held_now = 0.0
    solved_any = False
    n_logged = 0
    while True:
        code, i = _loop(
            i, N, sub, dt, st.state_bound, x, p_true, p_ctrl, path, elbow_up,
            ref.anchor, ref.anchor_dt, flags,
            Q, R, Rinv, fs, ist, P, Plast, Phold, use_given,
            T, X, RP, RV, Y, YR, UC, UA, SAT, LO, HI, HELD, held_now,
            A, B, ws["D"], ws["Dinv"], ws["C"], ws["dD"], ws["work"], **scratch,
        )  # fmt: skip
        if code == C.RUN_NEED_SOLVE:
            # the kernel has A, B of step i: run the solver's cold path here
            Ai, Bi = A.copy(), B.copy()
            last_good = Plast.copy() if solved_any else None
            try:
                solver.solve_with_gain(Ai, Bi, Q, R, copy=False)  # warm retry, then cold
            except RiccatiError as err:
                try:
                    Phold[:] = ctrl.hold.on_failure(err, last_good)
                except RiccatiError as final:
                    status, status_time, message = ExitStatus.RICCATI_FAILURE, i * dt, str(final)
                    n_logged = i
                    break
                use_given, held_now = 2, float(ctrl.hold.held)
                continue
            ctrl.hold.on_success()
            solved_any = True
            use_given, held_now = 1, 0.0
            continue
        if code == C.RUN_DONE:
            n_logged = N + 1
            break
        t_stop = i * dt
        n_logged = i
        status, status_time, message = stop_status(code, t_stop, x, st.state_bound)
        break
    # keep the controller's P consistent with the Python loop
    ctrl._P = Plast.copy() if solved_any else None
    k = n_logged
    res = SimulationResult(
        time=T[:k], states=X[:k], reference_position=RP[:k], reference_velocity=RV[:k],
        task=Y[:k], task_reference=YR[:k], input_commanded=UC[:k], input_applied=UA[:k],
        saturated=SAT[:k], input_lower=LO[:k], input_upper=HI[:k],
        state_names=tuple(plant.state_names), input_names=tuple(plant.input_names),
        task_names=tuple(plant.task_names), input_groups=dict(plant.input_groups),
        task_groups=dict(plant.task_groups), extras={"riccati_held": HELD[:k, None]},
        status=status, status_time=status_time, message=message,
        metadata={**prep.metadata, "engine": "compiled"},
    )  # fmt: skip
    return res
