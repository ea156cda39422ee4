"""Benchmark: the cable team (issue 26).

Rows:

* ``cable.derivative``      one evaluation of the cable team's dynamics in its taut mode
  (4 vehicles, rigid payload: geometry, forces, the 4x4 tension solve); baseline: the
  rigid team's ``team_derivative`` (4 vehicles + payload, one rigid body), same run
* ``cable.advance``         one 1 ms physics step without an event (RK4, projection,
  event functions)
* ``cable.lift4_realtime``  wall time / simulated time of ``cable-lift-4`` (quick: the
  first 4 s: lift-off and climb), Python loop; < 1 means faster than real time; the
  issue's target is 0.01 (100x real time), which needs the compiled engine (not built)
"""

from __future__ import annotations

import time

import numpy as np

from _common import Row, median_ns, ratio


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
    step = median_ns(lambda: plant.advance(0.0, x, u, force, 1e-3), repeat=100, inner=5) / 1e3
    rows.append(Row("cable.advance", step, "us", note="one 1 ms step, no event"))
    t_final = 4.0 if quick else sc.sim.t_final
    run_sc = with_overrides(sc, {"sim.t_final": t_final})
    t0 = time.perf_counter()
    res = run_sc.run()
    wall = time.perf_counter() - t0
    rows.append(
        Row(
            "cable.lift4_realtime",
            wall / t_final,
            "rel",
            note=f"{res.status.value}, {res.extra_metrics['taut_events']} taut events, "
            f"1 kHz physics, 5 ms control, {t_final:g} s simulated",
        ),
    )
    return rows
