"""URDF arm team (issue 23): ``two-panda-box``, 5 s at 1 kHz, on the compiled engine.

Three figures per controller policy (SDRE on the whole team, ``team``; one SDRE per
arm, ``independent``), all CPU seconds of this process (``time.process_time``; the
machine is shared, so wall time measures the neighbours more than the run):

- **compiled**: the run on the compiled engine (``sim.engine = "compiled"``), warm (the
  loop's machine code loaded from the cache), best of a few;
- **baseline**: the same run, same controller, on the Python loop with the plant
  replaced by one built on Pinocchio's own forward dynamics (``pin.aba`` and
  ``pin.computeMinverse`` per arm, frame Jacobians and classical tip accelerations from
  Pinocchio, and the closed chain's constraint solve in NumPy); the issue's baseline;
- **floor**: the plant kernel alone, RK4 over the recorded inputs of the run (4 calls of
  :func:`cooplift.plants._team_kernels.plant_derivative` per step), from compiled code.

Beside them, the controller's step split phase by phase (``.phases`` rows, CPU
microseconds per step over the run's recorded states, from compiled code): the design
model's terms (:func:`~cooplift.controllers._arm_team_kernels.team_terms`), the SDC form
(``team_sdc``), the minimum-effort split and compensation (``compensation``) and the
rest of the update, which is the warm Riccati step (:mod:`cooplift.riccati`'s kernels)
and the gain products (``team_sdre_update`` minus the three).

The targets of issue 23 (quiet machine): team <= 1.0 s, independent <= 0.25 s.  Each
run's row says whether it met its target, or that the target is blocked when the floor
alone is above it (no controller can make a run faster than its plant), or when the
floor and the warm Riccati step together are (the controller's own phases aside).
"""

from __future__ import annotations

import time

import numpy as np

from _common import Row, ratio

T_FINAL = 5.0


class PinocchioTeamPlant:
    """The closed chain of :class:`~cooplift.plants.arm_team.ArmTeam` through Pinocchio.

    Per arm: ``a0 = aba(q, qd, tau - b(qd))``, ``M^-1``, the tip's ``LOCAL_WORLD_ALIGNED``
    Jacobian and classical acceleration at ``qdd = 0`` and its placement; then the KKT
    system of the grasps (as :mod:`cooplift.plants._team_kernels` states it) in NumPy.
    The actuator, task and monitor are the plant's own.
    """

    def __init__(self, plant) -> None:
        import pinocchio as pin

        from cooplift.plants.urdf_model import reduced_pinocchio_model

        self.pin, self.plant, self.team = pin, plant, plant.team
        team = self.team
        self.models, self.datas, self.fids = [], [], []
        for arm in team.arms:
            if np.any(arm.continuous):
                raise ValueError("the baseline handles arms without continuous joints")
            reduced = reduced_pinocchio_model(arm.urdf, arm.tip_frame)
            # the placed arm's root joint frame is the base pose times the URDF's
            base = arm.body[0, 3:12].reshape(3, 3) @ reduced.jointPlacements[1].rotation.T
            pbase = arm.body[0, 12:15] - base @ reduced.jointPlacements[1].translation
            model = pin.appendModel(pin.Model(), reduced, 0, pin.SE3(base, pbase))
            model.gravity.linear = team.gravity
            self.models.append(model)
            self.datas.append(model.createData())
            self.fids.append(model.getFrameId(arm.tip_frame))
        for name in (
            "n_states",
            "n_inputs",
            "n_disturbance",
            "state_names",
            "input_names",
            "task_names",
            "input_groups",
            "task_groups",
        ):
            setattr(self, name, getattr(plant, name))
        self.actuate, self.input_limits = plant.actuate, plant.input_limits
        self.task_output, self.monitor = plant.task_output, plant.monitor

    def derivative(self, t, x, u, d):
        pin, team = self.pin, self.team
        n, N = team.n, team.n_arms
        s = team.unpack(x)
        Ro, vo, wo = s["R_o"], s["v_o"], s["w_o"]
        fric = team.fric
        b = fric[:, 0] * s["qd"] + fric[:, 1] * np.tanh(s["qd"] / fric[:, 2])
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        a0, Minv, J = np.zeros(n), np.zeros((n, n)), np.zeros((6 * N, n))
        A, gamma = np.zeros((6 * N, 6)), np.zeros(6 * N)
        alpha = team.stab[0]
        for k, (model, data, fid) in enumerate(zip(self.models, self.datas, self.fids)):
            sl = team.arm_slice(k)
            q, v = s["q"][sl], s["qd"][sl]
            a0[sl] = pin.aba(model, data, q, v, u[sl] - b[sl])
            Minv[sl, sl] = pin.computeMinverse(model, data, q)
            pin.forwardKinematics(model, data, q, v, np.zeros(len(v)))
            pin.updateFramePlacements(model, data)
            Jk = pin.computeFrameJacobian(model, data, q, fid, lwa)
            bias = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
            tip = data.oMf[fid]
            r = Ro @ team.gp[k]
            Ak = np.eye(6)
            Ak[:3, 3:] = -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            e = np.concatenate([tip.translation - (s["p_o"] + r), np.zeros(3)])
            E = tip.rotation @ (Ro @ team.gR[k]).T
            e[3:] = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
            edot = Jk @ v - Ak @ np.concatenate([vo, wo])
            g = -bias - 2.0 * alpha * edot - alpha * alpha * e
            g[:3] += np.cross(wo, np.cross(wo, r))
            J[6 * k : 6 * k + 6, sl], A[6 * k : 6 * k + 6], gamma[6 * k : 6 * k + 6] = Jk, Ak, g
        m = team.obj.mass
        Iw = Ro @ team.obj.inertia_matrix @ Ro.T
        Mo = np.zeros((6, 6))
        Mo[:3, :3], Mo[3:, 3:] = m * np.eye(3), Iw
        wext = np.concatenate([m * team.gravity, -np.cross(wo, Iw @ wo)])
        Y = Minv @ J.T
        K = np.block([[J @ Y, -A], [A.T, Mo]])
        sol = np.linalg.solve(K, np.concatenate([gamma - J @ a0, wext]))
        lam, nud = sol[: 6 * N], sol[6 * N :]
        qdd = a0 + Y @ lam
        xdot = np.zeros(team.nx)
        xdot[:n], xdot[n : n + 3], xdot[n + 7 : 2 * n + 7] = s["qd"], vo, qdd
        xdot[2 * n + 7 :] = nud
        quat = x[n + 3 : n + 7]
        qw, qx, qy, qz = quat
        drift = team.stab[1] * (1.0 - quat @ quat)
        xdot[n + 3 : n + 7] = (
            0.5
            * np.array(
                [
                    -wo[0] * qx - wo[1] * qy - wo[2] * qz,
                    wo[0] * qw + wo[1] * qz - wo[2] * qy,
                    -wo[0] * qz + wo[1] * qw + wo[2] * qx,
                    wo[0] * qy - wo[1] * qx + wo[2] * qw,
                ]
            )
            + drift * quat
        )
        return xdot


def _floor_driver():
    from numba import njit

    from cooplift.plants._team_kernels import plant_derivative

    @njit
    def rk4(x0, U, h, params_state):  # the plant alone: RK4 with the recorded inputs held
        x = x0.copy()
        n = x.shape[0]
        k1, k2, k3, k4, xs = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        d = np.zeros(0)
        for i in range(U.shape[0]):
            u = U[i]
            plant_derivative(0.0, x, u, d, k1, *params_state)
            for j in range(n):
                xs[j] = x[j] + 0.5 * h * k1[j]
            plant_derivative(0.0, xs, u, d, k2, *params_state)
            for j in range(n):
                xs[j] = x[j] + 0.5 * h * k2[j]
            plant_derivative(0.0, xs, u, d, k3, *params_state)
            for j in range(n):
                xs[j] = x[j] + h * k3[j]
            plant_derivative(0.0, xs, u, d, k4, *params_state)
            for j in range(n):
                x[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        return x

    return rk4


def _phase_drivers():
    from numba import njit

    from cooplift.controllers import _arm_team_kernels as TL

    @njit
    def terms(X, p, ws):  # the design model's terms at every recorded state
        for i in range(X.shape[0]):
            TL.team_terms(*p[:10], p[12], X[i], *ws)

    @njit
    def terms_sdc(X, p, ws, A, B):  # the terms, then the SDC form
        for i in range(X.shape[0]):
            TL.team_terms(*p[:10], p[12], X[i], *ws)
            TL.team_sdc(ws[1], ws[2], p[13], p[11], p[9], p[12], A, B)

    @njit
    def terms_comp(X, p, ws, wsh, out):  # the terms, then the wrench split and u_add
        for i in range(X.shape[0]):
            TL.team_terms(*p[:10], p[12], X[i], *ws)
            TL.compensation(ws[5], p[9], ws[6], ws[3], ws[4], p[10], ws[8], wsh, out)

    @njit
    def update(start, X, n, args):  # the whole update; stops at a request for Python
        u, dg, z = np.empty(n), np.empty(8), np.zeros(n)
        for i in range(start, X.shape[0]):
            if TL.team_sdre_update(0.0, X[i], X[i, :n], z, z, u, dg, *args) != 0:
                return i
        return -1

    return terms, terms_sdc, terms_comp, update


def _phases(make_prep, X, repeat: int) -> dict[str, float]:
    """CPU microseconds per step of the controller's phases over the recorded states ``X``
    (the reference is the state itself: the arithmetic does not depend on its value); each
    repetition runs the update on a fresh controller (``make_prep()``), as the run does."""
    terms, terms_sdc, terms_comp, update = _phase_drivers()
    model = make_prep().controller.model
    n = model.team.n
    p = model.kernel_params
    w = model.workspace()
    names = ("M", "Mbar", "C", "G", "bc", "Jall", "Aall", "Mo", "F_bias", "T")
    ws = tuple(w[k] for k in names)
    A, B = np.empty((2 * n, 2 * n)), np.empty((2 * n, n))
    wsh, out = w["shares"], np.empty(n)

    def run_update(spec):
        args = (*spec.params, *spec.state)
        start, requests = 0, 0
        while (start := update(start, X, n, args)) >= 0:
            spec.on_request(1, 0.0)  # the cold path in Python, as the engine serves it
            requests += 1
        return requests

    terms(X[:2], p, ws)
    terms_sdc(X[:2], p, ws, A, B)
    terms_comp(X[:2], p, ws, wsh, out)
    run_update(make_prep().controller.compiled())
    best = {k: float("inf") for k in ("terms", "terms_sdc", "terms_comp", "update")}
    requests = 0
    for _ in range(repeat):  # interleaved, the minimum of each
        spec = make_prep().controller.compiled()
        runs = {
            "terms": lambda: terms(X, p, ws),
            "terms_sdc": lambda: terms_sdc(X, p, ws, A, B),
            "terms_comp": lambda: terms_comp(X, p, ws, wsh, out),
            "update": lambda spec=spec: run_update(spec),
        }
        for key, fn in runs.items():
            t, got = _cpu(fn, 1)
            best[key] = min(best[key], t)
            if key == "update":
                requests = int(got)
    us = {k: 1e6 * v / X.shape[0] for k, v in best.items()}
    out_us = {
        "terms": us["terms"],
        "sdc": max(us["terms_sdc"] - us["terms"], 0.0),
        "comp": max(us["terms_comp"] - us["terms"], 0.0),
        "update": us["update"],
    }
    rest = out_us["update"] - out_us["terms"] - out_us["sdc"] - out_us["comp"]
    out_us["riccati"] = max(rest, 0.0)
    out_us["requests"] = float(requests)
    return out_us


def _verdict(run_s: float, floor_s: float, target_s: float, riccati_s: float = 0.0) -> str:
    """The target's status: met, missed, or blocked when the plant kernel alone (the floor,
    which no controller can go below), or the floor and the warm Riccati step together,
    already take longer than the target."""
    if floor_s > target_s:
        return f"target <= {target_s:g} s blocked: the floor is {floor_s:.3f} s"
    if run_s > target_s and floor_s + riccati_s > target_s:
        return (
            f"target <= {target_s:g} s blocked: the floor ({floor_s:.3f} s) and the warm "
            f"Riccati step with the gain products ({riccati_s:.3f} s) take "
            f"{floor_s + riccati_s:.3f} s"
        )
    if run_s <= target_s:
        return f"target <= {target_s:g} s met (quiet-machine target)"
    return (
        f"target <= {target_s:g} s missed (quiet-machine target): the controller and loop "
        f"take {run_s - floor_s:.3f} s beside the floor, the target leaves them "
        f"{target_s - floor_s:.3f} s"
    )


def _cpu(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def run(quick: bool) -> list[Row]:
    from cooplift.scenarios import load_scenario, with_overrides

    t_final = 1.0 if quick else T_FINAL
    base = with_overrides(load_scenario("two-panda-box"), {"sim.t_final": t_final})
    rk4 = _floor_driver()
    rows: list[Row] = []
    for policy, target in (("team", 1.0), ("independent", 0.25)):
        sc = with_overrides(base, {"controller.policy": policy, "sim.engine": "compiled"})
        sc.run()  # load (or compile) the loop
        t_c, res = _cpu(sc.run, 1 if quick else 3)
        assert res.metadata["engine"] == "compiled", res.metadata["engine_reason"]
        prep = sc.prepare()
        prep_pin = type(prep)(
            PinocchioTeamPlant(prep.plant),
            prep.controller,
            prep.trajectory,
            prep.x0,
            prep.settings,
            metadata=prep.metadata,
        )
        t_b, res_b = _cpu(prep_pin.run, 1)
        spec = prep.plant.compiled()
        args = (*spec.params, *spec.state)
        U = np.ascontiguousarray(res.input_applied[:-1])
        x0 = np.array(prep.x0, dtype=float)
        h = prep.settings.dt_control / prep.settings.substeps
        assert prep.settings.substeps == 1
        rk4(x0, U[:2], h, args)
        t_f, _ = _cpu(lambda x0=x0, U=U, h=h, args=args: rk4(x0, U, h, args), 3)
        drift = float(np.abs(np.asarray(res.states) - np.asarray(res_b.states)).max())
        fig = f"arm_team.two_panda_box.{policy}_sdre.{t_final:g}s"
        goal = target * t_final / T_FINAL
        X = np.ascontiguousarray(np.asarray(res.states)[:-1])
        ph = _phases(sc.prepare, X, 1 if quick else 3)
        riccati_s = ph["riccati"] * 1e-6 * X.shape[0]
        rows += [
            Row(
                fig,
                t_c,
                "s",
                "python loop, plant on pinocchio.aba + numpy KKT",
                t_b,
                ratio(t_b, t_c),
                f"CPU s, shared machine; {t_final / t_c:.1f}x real time; "
                f"{_verdict(t_c, t_f, goal, riccati_s)}; floor {t_f:.3f} s; "
                f"runs differ by {drift:.1e} in the state",
            ),
            Row(
                fig + ".floor",
                t_f,
                "s",
                "",
                None,
                None,
                f"the plant kernel alone (RK4, {U.shape[0]} steps); {t_f / t_c:.0%} of the run",
            ),
            Row(
                fig + ".phases",
                ph["update"],
                "us",
                "",
                None,
                None,
                f"CPU us per control step, shared machine: plant RK4 {1e6 * t_f / U.shape[0]:.1f}"
                f"; controller {ph['update']:.1f} = terms {ph['terms']:.1f} + SDC "
                f"{ph['sdc']:.1f} + wrench split {ph['comp']:.1f} + warm Riccati and gain "
                f"{ph['riccati']:.1f} ({ph['requests']:.0f} cold requests); the rest of the "
                f"run (loop, logging, reference) "
                f"{1e6 * t_c / U.shape[0] - 1e6 * t_f / U.shape[0] - ph['update']:.1f}",
            ),
        ]
    return rows


if __name__ == "__main__":
    import sys

    for row in run("--quick" in sys.argv):
        print(row)
