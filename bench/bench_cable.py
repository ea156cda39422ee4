"""Benchmark: the cable team (issue 26).

Rows:

* ``cable.derivative``      one evaluation of the cable team's dynamics in its taut mode
  (4 vehicles, rigid payload: geometry, forces, the 4x4 tension solve); baseline: the
  rigid team's ``team_derivative`` (4 vehicles + payload, one rigid body), same run
* ``cable.advance``         one 1 ms physics step without an event (RK4, projection,
  event functions: one kernel call, the stage winds checked in Python); baseline: the
  same step staged as before (one kernel call per stage, NumPy between), same run
* ``cable.lift4_realtime``  wall time / simulated time of ``cable-lift-4`` (quick: the
  first 4 s: lift-off and climb), Python loop; < 1 means faster than real time; the
  issue's target is 0.01 (100x real time).  Baseline, same run: the loop as it was
  before the warm Riccati solve and the step kernel (a cold ``solve_care`` every
  control step, the staged step); the final states must agree to 1e-9 m
* ``cable.lift4_floor``     the plant's dynamics alone: ``cable.derivative`` x 4 RK4
  stages x 1000 steps per simulated second (wall / simulated), what no loop that
  evaluates the dynamics through this kernel can beat
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from _common import Row, median_ns, ratio


def _baseline_classes():
    """The loop before this session's speed work, rebuilt from today's kernels: the
    plant's RK4 staged in Python (one kernel call per stage, as the step was) and the
    SDRE controller with a cold Riccati solve every control step."""
    from cooplift.controllers.cable import SDRECableController
    from cooplift.plants import _cable_kernels as CK
    from cooplift.plants.cable_team import CableTeam
    from cooplift.riccati.care import lqr_gain

    class StagedCableTeam(CableTeam):
        def _step(self, t, x, u, force, h):
            kp = self.kernel_params
            k1, k2, k3, k4 = (np.empty(self.n_states) for _ in range(4))
            CK.derivative(t, x, u, np.asarray(force(t, x), float), k1, *kp)
            x2 = x + (0.5 * h) * k1
            CK.derivative(t + 0.5 * h, x2, u, np.asarray(force(t + 0.5 * h, x2), float), k2, *kp)
            x3 = x + (0.5 * h) * k2
            CK.derivative(t + 0.5 * h, x3, u, np.asarray(force(t + 0.5 * h, x3), float), k3, *kp)
            x4 = x + h * k3
            CK.derivative(t + h, x4, u, np.asarray(force(t + h, x4), float), k4, *kp)
            xn = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            CK.project(xn, *kp)
            return xn, self._events(t + h, xn, u, force)

    class ColdSDRE(SDRECableController):
        def attitude_gain(self, w):
            A, B = self.attitude_sdc(w)
            return lqr_gain(A, B, self._Qr, self._Rw)

    return StagedCableTeam, ColdSDRE


def _wall(prep) -> tuple[float, object]:
    t0 = time.perf_counter()
    res = prep.run()
    return time.perf_counter() - t0, res


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    from cooplift.plants.quad_team import QuadTeam, TeamParams, cross_layout, cross_payload
    from cooplift.plants.quadrotor import SET_B
    from cooplift.scenarios import load_scenario, with_overrides

    sc = load_scenario("cable-lift-4")
    prep = sc.prepare()
    plant = prep.plant
    x = prep.x0.copy()
    n = plant.n
    x[13 * (n + 1) : 13 * (n + 1) + n] = 1.0  # every cable taut, payload resting
    x = plant._project(x)
    u = np.full(4 * n, 220.0)
    wind = np.array([0.0, 1.0, 0.0])
    ours = median_ns(lambda: plant.derivative(0.0, x, u, wind), repeat=200, inner=10) / 1e3
    rigid = QuadTeam(TeamParams((SET_B,) * 4, cross_layout(4), cross_payload()))
    from cooplift.plants.quad_team import team_state

    xr = team_state([0, 0, 1.0])
    base = median_ns(lambda: rigid.derivative(0.0, xr, u, wind), repeat=200, inner=10) / 1e3
    rows = [
        Row(
            "cable.derivative",
            ours,
            "us",
            "rigid team_derivative",
            base,
            ratio(base, ours),
            "4 vehicles on taut cables, rigid payload resting",
        ),
    ]
    force = lambda t, s: wind  # noqa: E731
    Staged, ColdSDRE = _baseline_classes()
    staged = Staged(plant.params)
    step = median_ns(lambda: plant.advance(0.0, x, u, force, 1e-3), repeat=100, inner=5) / 1e3
    step0 = median_ns(lambda: staged.advance(0.0, x, u, force, 1e-3), repeat=100, inner=5) / 1e3
    rows.append(
        Row(
            "cable.advance",
            step,
            "us",
            "staged RK4 step",
            step0,
            ratio(step0, step),
            "one 1 ms step, no event",
        )
    )
    t_final = 4.0 if quick else sc.sim.t_final

    def both(seconds: float):
        run_sc = with_overrides(sc, {"sim.t_final": seconds})
        params = run_sc.team_params()
        prep = run_sc.prepare()
        old = dataclasses.replace(
            prep, plant=Staged(prep.plant.params), controller=ColdSDRE(params, run_sc.gains(params))
        )
        return prep, old

    for p in both(0.2):  # warm-up: every kernel loaded before the timed runs
        p.run()
    prep_new, prep_old = both(t_final)
    wall0, res0 = _wall(prep_old)
    wall, res = _wall(prep_new)
    dx = float(np.max(np.abs(res.states[-1] - res0.states[-1])))
    if res.status != res0.status or not dx <= 1e-9:
        raise AssertionError(f"the runs disagree: {res.status} / {res0.status}, |dx| = {dx:.3g}")
    rows.append(
        Row(
            "cable.lift4_realtime",
            wall / t_final,
            "rel",
            "cold Riccati + staged step",
            wall0 / t_final,
            ratio(wall0, wall),
            note=f"{res.status.value}, {res.extra_metrics['taut_events']} taut events, "
            f"1 kHz physics, 5 ms control, {t_final:g} s simulated; target 0.01; "
            f"final states within {dx:.1e}",
        ),
    )
    floor = ours * 4 * 1000 / 1e6
    rows.append(
        Row("cable.lift4_floor", floor, "rel", note="derivative x 4 stages x 1000 steps / s")
    )
    return rows
