"""Benchmark: the cable team (issues 26 and 21).

Rows:

* ``cable.derivative``      one evaluation of the cable team's dynamics in its taut mode
  (4 vehicles, rigid payload: geometry, forces, the 4x4 tension solve); baseline: the
  rigid team's ``team_derivative`` (4 vehicles + payload, one rigid body), same run
* ``cable.advance``         one 1 ms physics step without an event (the ``advance``
  kernel: RK4, projection, event functions, in one call); baseline: the same RK4 step
  staged in Python (one ``derivative`` kernel call per stage, NumPy between), same run
* ``cable.lift4_realtime``  loop wall time / simulated time of ``cable-lift-4`` (the fastest
  of 3 runs, 5 without ``--quick``) on the composed compiled loop (the plant's ``advance``
  kernel in the generated loop);
  < 1 means faster than real time, the issue's target is 0.01 (100x real time).
  Baseline, same run: the same composition on the Python loop (``sim.engine =
  "python"``, the same kernels called from Python); the two runs must agree bit for bit.
  The note gives the number of taut/slack events (and lift-off/touchdown) of the run
* ``cable.lift4_floor``     the plant's physics alone, compiled only: the recorded run of
  ``cable-lift-4`` replayed through the ``advance`` kernel in a compiled loop (from each
  logged state, its applied rotor speeds, 5 steps of 1 ms: 1000 ``advance`` calls per
  simulated second, no controller, trajectory, wind or logging), wall / simulated; what
  no loop around this kernel can beat.  The note says whether the 100x target is within
  it and what the rest of the loop (controller, trajectory, wind, logging) costs
* ``cable.step_derivative``, ``cable.step_project``, ``cable.step_events``  the parts of
  one step, compiled only, along the same recorded states [us per step]: the dynamics x 4
  RK4 stages, the projection onto the taut constraints, the event functions at the
  step's end (the rest of ``advance``: the event location at the few steps with one)
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from _common import Row, median_ns, ratio
from cooplift.plants import _cable_kernels as CK

_PLANT_STEPS = 5  # 1 ms physics steps per 5 ms control period of cable-lift-4


@njit
def _replay(X, U, d, h, params, events, counts, info, work):
    """``advance`` from every logged state of a run, its applied input held, for one
    control period of physics steps (compiled only: the tight floor of the plant)."""
    x = X[0].copy()
    code = 0
    t = 0.0
    for k in range(X.shape[0] - 1):
        for j in range(x.shape[0]):
            x[j] = X[k, j]
        for _ in range(_PLANT_STEPS):
            code += CK.advance(t, x, U[k], d, d, d, h, *params, events, counts, info, *work)
            t += h
    return code


@njit
def _parts(X, U, d, params, work, part):
    """Part ``part`` of one step at every logged state (0: four dynamics evaluations,
    1: the projection, 2: the event functions), on the plant's work records."""
    ws = CK.carve(*work)
    xd = ws[27][0]
    xp = ws[29]
    g = ws[32]
    s = 0.0
    for k in range(X.shape[0]):
        if part == 0:
            for _ in range(4):
                CK.derivative_ws(0.0, X[k], U[k], d, xd, *params, ws)
                s += xd[3]
        elif part == 1:
            for j in range(X.shape[1]):
                xp[j] = X[k, j]
            CK.project_ws(xp, *params, ws)
            s += xp[0]
        else:
            CK.event_values_ws(0.0, X[k], U[k], d, g, *params, ws)
            s += g[0]
    return s


def _best_s(fn, repeat: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _staged_step(plant, x, u, wind, h):
    """The RK4 step staged in Python: one ``derivative`` kernel call per stage."""
    kp = plant.kernel_params
    k1, k2, k3, k4 = (np.empty(plant.n_states) for _ in range(4))
    CK.derivative(0.0, x, u, wind, k1, *kp)
    CK.derivative(0.5 * h, x + (0.5 * h) * k1, u, wind, k2, *kp)
    CK.derivative(0.5 * h, x + (0.5 * h) * k2, u, wind, k3, *kp)
    CK.derivative(h, x + h * k3, u, wind, k4, *kp)
    xn = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    CK.project(xn, *kp)
    return xn


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    from cooplift.plants.quad_team import (
        QuadTeam,
        TeamParams,
        cross_layout,
        cross_payload,
        team_state,
    )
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
    step0 = median_ns(lambda: _staged_step(plant, x, u, wind, 1e-3), repeat=100, inner=5) / 1e3
    rows.append(
        Row(
            "cable.advance",
            step,
            "us",
            "staged RK4 step",
            step0,
            ratio(step0, step),
            "one 1 ms step, no event (the advance kernel from Python)",
        )
    )
    t_final = 4.0 if quick else float(sc.sim.t_final)
    fast_sc = with_overrides(sc, {"sim.t_final": t_final})
    py_sc = with_overrides(fast_sc, {"sim.engine": "python"})
    for warm in (fast_sc, py_sc):  # every kernel and the loop loaded before the timed runs
        with_overrides(warm, {"sim.t_final": 0.2}).run()
    res = fast_sc.run()
    ref = py_sc.run()
    if res.metadata["engine"] != "compiled":
        raise AssertionError(f"cable-lift-4 did not run compiled: {res.metadata['engine_reason']}")
    if res.status != ref.status or not np.array_equal(res.states, ref.states):
        raise AssertionError("the compiled and the Python loop disagree on cable-lift-4")
    runs = [res] + [fast_sc.run() for _ in range(2 if quick else 4)]  # the fastest loop
    wall = min(float(r.metadata["loop_seconds"]) for r in runs) / t_final
    wall0 = float(ref.metadata["loop_seconds"]) / t_final
    m = res.extra_metrics
    events = (
        f"{m['taut_events']} taut, {m['slack_events']} slack, "
        f"{len(m['liftoff_times_s'])} lift-off, {len(m['touchdown_times_s'])} touchdown events"
    )
    rows.append(
        Row(
            "cable.lift4_realtime",
            wall,
            "rel",
            "the Python loop, same kernels",
            wall0,
            ratio(wall0, wall),
            note=f"{res.status.value}, {events}; 1 kHz physics, 5 ms control, "
            f"{t_final:g} s simulated; {1 / wall:.0f}x real time against the target 100x; "
            "bit-identical to the Python loop",
        ),
    )
    # the tight floor: the recorded run replayed through the advance kernel, compiled only
    X = np.ascontiguousarray(res.states)
    U = np.ascontiguousarray(res.input_applied)
    h = float(fast_sc.sim.dt_sim)
    d = np.zeros(3)
    named = tuple(plant._named.values())  # params, then etol, ltol
    work = tuple(plant._work.values())
    log = (np.zeros((20_000, 4)), np.zeros(2, dtype=np.int64), np.zeros(2))
    sim_s = (X.shape[0] - 1) * _PLANT_STEPS * h
    rep = 3 if quick else 5
    floor = _best_s(lambda: _replay(X, U, d, h, named, *log, work), rep) / sim_s
    within = "within" if floor <= 0.01 else "beyond"
    rest = wall - floor
    rows.append(
        Row(
            "cable.lift4_floor",
            floor,
            "rel",
            note=f"advance x 1000 / s along the recorded run, compiled only: {1 / floor:.0f}x "
            f"real time at best; the 100x target is {within} the floor; the loop is "
            f"{wall / floor:.2f}x the floor ("
            + (
                f"controller, trajectory, wind, logging: {rest * 1e3:.1f} ms per simulated s)"
                if rest > 0
                else "the rest of the loop is within the noise of the timings)"
            ),
        )
    )
    kp = plant.kernel_params
    steps = X.shape[0]
    for part, name, what in (
        (0, "cable.step_derivative", "the dynamics x 4 RK4 stages"),
        (1, "cable.step_project", "the projection onto the taut constraints"),
        (2, "cable.step_events", "the event functions at the step's end"),
    ):
        us = _best_s(lambda p=part: _parts(X, U, d, kp, work, p), rep) / steps * 1e6
        rows.append(
            Row(name, us, "us", note=f"{what}, compiled only, at the {steps} logged states")
        )
    return rows
