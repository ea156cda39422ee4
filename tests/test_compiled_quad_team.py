"""The compiled quadrotor-team loop reproduces the reference Python loop.

Each case runs a short (1-3 s) ``quad_team`` scenario twice: through
:func:`cooplift.sim.compiled.quad_team.run_quad_team` and through the Python
loop (``sim.engine = "python"``), and compares every logged array, the
diagnostics, the status and the metrics (the scenario's extra metrics too).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cooplift.errors import RiccatiError
from cooplift.riccati import WarmCARE
from cooplift.riccati import kernels as RK
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus
from cooplift.sim.compiled.quad_team import run_quad_team

ARRAYS = (
    "time",
    "states",
    "reference_position",
    "reference_velocity",
    "task",
    "task_reference",
    "input_commanded",
    "input_applied",
    "input_lower",
    "input_upper",
)


def compiled(sc):
    prep = sc.prepare()
    prep.metadata.update(scenario=sc.name, kind=sc.kind, seed=sc.seed)
    return run_quad_team(sc, prep)


def both(overrides: dict, name: str = "paper-a-spiral"):
    sc = with_overrides(load_scenario(name), overrides)
    fast = compiled(sc)
    assert fast is not None, "configuration not covered by the compiled loop"
    sc.judge(fast)  # status and verdict from [requirements], as ScenarioBase.run does
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata.pop("engine") == "compiled"
    assert ref.metadata.pop("engine") == "python"
    ref.metadata.pop("engine_reason")
    return fast, ref


def _close(a, b, rtol: float) -> bool:
    if isinstance(b, dict):
        return set(a) == set(b) and all(_close(a[k], b[k], rtol) for k in b)
    if isinstance(b, float):
        if math.isnan(b):
            return math.isnan(a)
        return abs(a - b) <= rtol * abs(b) + 1e-12
    return a == b


def assert_same(fast, ref, *, rtol: float = 1e-9) -> None:
    assert fast.status is ref.status
    assert fast.message == ref.message
    assert fast.status_time == ref.status_time or (
        math.isnan(fast.status_time) and math.isnan(ref.status_time)
    )
    assert fast.metadata == ref.metadata
    for name in ARRAYS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.shape == b.shape, name
        scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
        np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale, err_msg=name)
    np.testing.assert_array_equal(fast.saturated, ref.saturated)
    assert list(fast.extras) == list(ref.extras)
    for key, b in ref.extras.items():
        scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
        np.testing.assert_allclose(fast.extras[key], b, rtol=0, atol=rtol * scale, err_msg=key)
    fm, rm = fast.metrics, ref.metrics
    assert set(fm) == set(rm)
    for key, value in rm.items():
        assert _close(fm[key], value, rtol), (key, fm[key], value)


CASES = {
    # the Paper A spiral: decentralised ROSMC, 1-cos gust, 25 % drag error
    "spiral-rosmc": {"sim.t_final": 3.0},
    # the gust itself (t0 = 5 s) with a shortened start
    "gust-rosmc": {"sim.t_final": 2.0, "wind.start": 0.5, "wind.end": 1.5, "wind.rise_time": 0.5},
    # the nominal SDRE of the spiral_sdre comparison
    "spiral-sdre": {"sim.t_final": 3.0, "controller.type": "sdre"},
    # the centralised hover LQR
    "spiral-lqr": {"sim.t_final": 2.0, "controller.type": "lqr"},
    # attitude-rate feed-forward, RK4 substeps, decimated log
    "rate-ff-substeps": {
        "sim.t_final": 1.5,
        "controller.attitude_rate_feedforward": True,
        "sim.dt_sim": 0.0025,
        "sim.log_every": 3,
    },
    # Dryden turbulence on top of a constant wind (samples from the wind's own stream)
    "dryden": {
        "sim.t_final": 1.5,
        "wind.type": "constant",
        "wind.velocity": [1.0, -0.5, 0.0],
        "wind.turbulence": True,
        "seed": 3,
    },
    # quintic point-to-point, asymmetric layout (COM off the payload centre), yaw offsets
    "p2p-asymmetric": {
        "sim.t_final": 1.5,
        "trajectory.type": "point_to_point",
        "trajectory.start": [0.0, 0.0, 1.0, 0.0],
        "trajectory.goal": [0.5, 0.3, 1.4, 0.2],
        "trajectory.duration": 3.0,
        "wind.type": "none",
        "quadrotors": [
            {"position": [0.6, 0.0, 0.0], "yaw": 0.3},
            {"position": [0.0, 0.5, 0.0]},
            {"position": [-0.5, 0.0, 0.05], "yaw": -0.2},
        ],
        "uncertainty.mass": 0.1,
        "uncertainty.inertia": 0.1,
    },
}


@pytest.mark.parametrize("overrides", list(CASES.values()), ids=list(CASES))
def test_compiled_quad_team_equals_python(overrides):
    fast, ref = both(overrides)
    assert ref.status is ExitStatus.COMPLETED
    assert_same(fast, ref)


def test_compiled_divergence_status_matches_python():
    # a tight state bound: the climbing spiral crosses it (z = 1 + 0.1 t) after about 1 s
    fast, ref = both({"sim.t_final": 2.0, "sim.state_bound": 1.1})
    assert fast.status is ExitStatus.DIVERGED
    assert 0 < fast.time.size < 401
    assert_same(fast, ref)


def test_clipped_rotors_are_reproduced():
    # a large yaw error saturates the rotors (the team's yaw authority is small)
    fast, ref = both({"sim.t_final": 1.0, "initial_attitude": [0.0, 0.0, 0.6]})
    assert fast.saturated.any()
    assert_same(fast, ref)


NOISE = {
    "controller.sensor_noise.position": 0.005,
    "controller.sensor_noise.velocity": 0.02,
    "controller.sensor_noise.attitude": 0.005,
    "controller.sensor_noise.rate": 0.02,
    "controller.yaw_bandwidth": 2.0,
}


@pytest.mark.parametrize("kind", ["rosmc", "sdre"])
def test_noisy_sensing_one_law_per_vehicle_equals_python(kind):
    # the report's spiral_noise cases: four laws, four Riccati solvers, pre-drawn noise
    fast, ref = both({**NOISE, "sim.t_final": 1.5, "controller.type": kind, "seed": 2})
    assert ref.extras["wrench_spread"].max() > 0.0
    assert_same(fast, ref)


def test_grasp_mode_is_left_to_python():
    grasp = with_overrides(load_scenario("paper-a-grasp"), {"sim.t_final": 0.1})
    assert compiled(grasp) is None


def test_solver_state_is_shared_with_the_controller():
    sc = with_overrides(load_scenario("paper-a-spiral"), {"sim.t_final": 0.5})
    prep = sc.prepare()
    law = prep.controller.laws[0]
    res = run_quad_team(sc, prep)
    assert res.status.ok
    # the first step solved cold in Python, then the warm kernel took over
    assert law.solver.stats.cold_solves == 1
    assert law.solver.stats.calls == res.time.size
    np.testing.assert_array_equal(law._Pr, law.solver._P)
    assert law.omega_bar > 0.0


def _failing_solves(monkeypatch, fail_at: set[int]) -> None:
    """Make every warm solve fall back to the cold path, and the cold path of each
    solver raise on its ``fail_at`` calls (counted per solver, from 1)."""
    slow = WarmCARE._slow

    def flaky(self, A, B, Q, R, code):
        self._n_slow = getattr(self, "_n_slow", 0) + 1
        if self._n_slow in fail_at:
            self._active[:] = 0
            raise RiccatiError("not-converged", f"injected failure {self._n_slow}")
        return slow(self, A, B, Q, R, code)

    monkeypatch.setattr(WarmCARE, "_slow", flaky)


def _both_prepared(sc):
    """Compiled and Python runs of ``sc`` whose warm Riccati path never converges."""
    out = []
    for engine in ("compiled", "python"):
        prep = sc.prepare()
        prep.metadata.update(scenario=sc.name, kind=sc.kind, seed=sc.seed)
        for law in prep.controller.laws:
            law.solver._fs[RK.F_TOL] = 1e-300  # warm never accepted: cold every step
        out.append(run_quad_team(sc, prep) if engine == "compiled" else prep.run())
    fast, ref = out
    assert fast.metadata.pop("engine") == "compiled"
    return fast, ref


@pytest.mark.parametrize("noise", [False, True], ids=["one-law", "four-laws"])
def test_riccati_gain_hold_and_failure_match_python(monkeypatch, noise):
    base = {**NOISE, "seed": 1} if noise else {}
    # failures 5-6 of each solver are held (2 steps allowed); failures 9-11 end the run
    _failing_solves(monkeypatch, {5, 6, 9, 10, 11})
    sc = with_overrides(
        load_scenario("paper-a-spiral"),
        {**base, "sim.t_final": 0.5, "controller.riccati_hold_steps": 2},
    )
    fast, ref = _both_prepared(sc)
    assert ref.status is ExitStatus.RICCATI_FAILURE
    assert ref.extras["riccati_held"].max() > 0.0
    assert_same(fast, ref)
