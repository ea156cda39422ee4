"""Benchmark: Paper A closed loops (decentralised quadrotor team).

Rows:

* ``quad.team_derivative``       one evaluation of the rigid-team dynamics (4 vehicles)
* ``quad.rosmc_update``          one decentralised ROSMC control step (SDRE 6x6 solve,
  sliding surfaces, Moore–Penrose split, rotor speeds), perfect sensing
* ``quad.rosmc_update_noisy``    the same with per-vehicle noisy sensing (4 laws)
* ``quad.spiral_realtime``       wall time / simulated time of the 40 s spiral case
  (quick: 8 s), Python loop; < 1 means faster than real time

Baseline for the control step: the same law with ``scipy.linalg.solve_continuous_are``
in place of the warm-started Riccati solver.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla

from _common import Row, median_ns, ratio


def _setup():
    from cooplift.controllers.quad_sdre import DecentralisedTeamController, EulerModel
    from cooplift.controllers.rosmc import ROSMCLaw
    from cooplift.plants.quad_team import QuadTeam, TeamParams, cross_layout, cross_payload
    from cooplift.plants.quadrotor import SET_B

    tp = TeamParams((SET_B,) * 4, cross_layout(4), cross_payload())
    model = EulerModel.from_team(tp)
    return tp, QuadTeam(tp), model, ROSMCLaw, DecentralisedTeamController


class _ScipyCARE:
    def solve(self, A, B, Q, R):
        return sla.solve_continuous_are(A, B, Q, R)


def _states(n: int) -> list[np.ndarray]:
    from cooplift.plants.quad_team import team_state

    t = np.linspace(0, 8, n)
    return [
        team_state(
            [np.cos(0.5 * s), np.sin(0.5 * s), 1 + 0.1 * s],
            (0.05 * np.sin(s), 0.05 * np.cos(s), 0.01),
            (0.0, 0.5, 0.1),
            (0.1 * np.cos(3 * s), 0.1 * np.sin(3 * s), 0.0),
        )
        for s in t
    ]


def _time_controller(ctrl, states, ref_fn) -> float:
    t0 = time.perf_counter_ns()
    for k, x in enumerate(states):
        ctrl.update(k * 0.005, x, ref_fn(k * 0.005))
    return (time.perf_counter_ns() - t0) / len(states) / 1e3


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    from cooplift.controllers.quad_sdre import SensorNoise
    from cooplift.scenarios import load_scenario, with_overrides
    from cooplift.trajectories.spatial import Spiral

    tp, plant, model, Law, Team = _setup()
    rows: list[Row] = []
    x = _states(1)[0]
    w = np.full(16, 220.0)
    wind = np.array([1.0, 0.0, 0.0])
    ns = median_ns(lambda: plant.derivative(0.0, x, w, wind), repeat=200, inner=10)
    rows.append(Row("quad.team_derivative", ns / 1e3, "us", note="4 vehicles + payload"))

    states = _states(200 if quick else 1000)
    ref = Spiral()
    ctrl = Team(tp, lambda: Law(model))
    _time_controller(ctrl, states[:20], ref)  # warm-up (JIT)
    ours = _time_controller(Team(tp, lambda: Law(model)), states, ref)

    def scipy_law():
        law = Law(model)
        law.solver = _ScipyCARE()
        return law

    base = _time_controller(Team(tp, scipy_law), states, ref)
    rows.append(
        Row(
            "quad.rosmc_update",
            ours,
            "us",
            "scipy solve_continuous_are",
            base,
            ratio(base, ours),
            "decentralised, perfect sensing",
        )
    )
    noisy = Team(
        tp,
        lambda: Law(model),
        noise=SensorNoise(0.005, 0.02, 0.005, 0.02),
        rng=np.random.default_rng(0),
    )
    rows.append(
        Row(
            "quad.rosmc_update_noisy",
            _time_controller(noisy, states, ref),
            "us",
            note="4 vehicles, 4 laws",
        )
    )

    t_final = 8.0 if quick else 40.0
    # the Python reference loop (bench_closed_loop.py times the compiled one)
    sc = with_overrides(
        load_scenario("paper-a-spiral"), {"sim.t_final": t_final, "sim.engine": "python"}
    )
    t0 = time.perf_counter()
    res = sc.run()
    wall = time.perf_counter() - t0
    rows.append(
        Row(
            "quad.spiral_realtime",
            wall / t_final,
            "rel",
            note=f"{res.status.value}, dt_control 5 ms, {t_final:g} s simulated",
        )
    )
    return rows
