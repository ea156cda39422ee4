"""The quadrotor team on the composed compiled loop equals the Python loop bit for bit.

Both engines call the same kernels (sensing, SDRE cascade, ROSMC surfaces,
Moore–Penrose split, plant, pose reference, wind), so each case runs a short
``quad_team`` scenario on ``sim.engine = "compiled"`` and ``"python"`` and
compares every logged array, diagnostic, status and metric exactly.  A
component without a kernel (a user's controller or law) runs on the Python loop
under ``auto`` and is refused, by name, under ``compiled``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cooplift.errors import ConfigError, RiccatiError
from cooplift.riccati import WarmCARE
from cooplift.riccati import kernels as RK
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.scenarios.quad_team import Scenario as QuadScenario
from cooplift.sim import ExitStatus
from cooplift.sim.compiled.compose import kernel_plan, run_composed
from cooplift.sim.period import TIMING_KEYS
from cooplift.sim.result import ARRAYS


def both(overrides: dict, name: str = "paper-a-spiral"):
    # a short run: E_max from t = 0 (the spiral's window from 5 s would check nothing)
    sc = with_overrides(load_scenario(name), {"requirements.error_after": 0.0, **overrides})
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata.pop("engine") == "compiled"
    assert ref.metadata.pop("engine") == "python"
    assert fast.metadata.pop("engine_reason") == "every component offers kernels"
    assert fast.metadata.pop("loop_module").endswith(".py")  # the generated loop's file
    ref.metadata.pop("engine_reason")
    return fast, ref


def _same(a, b) -> bool:
    if isinstance(b, dict):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in b)
    if isinstance(b, float) and math.isnan(b):
        return isinstance(a, float) and math.isnan(a)
    return a == b


def assert_same(fast, ref) -> None:
    assert fast.status is ref.status
    assert fast.message == ref.message
    assert _same(fast.status_time, ref.status_time)
    drop = {*TIMING_KEYS, "loop_module"}  # wall times, the compiled loop's file; all else equal
    assert {k: v for k, v in fast.metadata.items() if k not in drop} == {
        k: v for k, v in ref.metadata.items() if k not in drop
    }
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert list(fast.extras) == list(ref.extras)
    for key, b in ref.extras.items():
        np.testing.assert_array_equal(fast.extras[key], b, err_msg=key)
    assert set(fast.metrics) == set(ref.metrics)
    for key, value in ref.metrics.items():
        assert _same(fast.metrics[key], value), (key, fast.metrics[key], value)


CASES = {
    # the Paper A spiral: decentralised ROSMC, 1-cos gust, 25 % drag error
    "spiral-rosmc": {"sim.t_final": 3.0},
    # the gust itself (t0 = 5 s) with a shortened start
    "gust-rosmc": {"sim.t_final": 2.0, "wind.start": 0.5, "wind.end": 1.5, "wind.rise_time": 0.5},
    # the nominal SDRE of the spiral_sdre comparison
    "spiral-sdre": {"sim.t_final": 3.0, "controller.type": "sdre"},
    # the centralised hover LQR
    "spiral-lqr": {"sim.t_final": 2.0, "controller.type": "lqr"},
    # attitude-rate feed-forward, RK4 substeps, thinned saves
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
    # Dryden turbulence alone
    "dryden-alone": {"sim.t_final": 1.0, "wind.type": "dryden", "seed": 4},
    # 30 % mass and inertia errors in the plant (the uncertainty study's draws)
    "uncertainty": {"sim.t_final": 1.5, "uncertainty.mass": 0.3, "uncertainty.inertia": 0.3},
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
    # hold a pose
    "hold": {"sim.t_final": 1.0, "trajectory.type": "hold", "trajectory.start": [0, 0, 1, 0.1]},
}


@pytest.mark.parametrize("overrides", list(CASES.values()), ids=list(CASES))
def test_compiled_quad_team_equals_python(overrides):
    fast, ref = both(overrides)
    assert ref.status is ExitStatus.COMPLETED
    assert_same(fast, ref)


def test_point_to_point_scenario_equals_python():
    fast, ref = both({"sim.t_final": 2.0}, name="paper-a-point-to-point")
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
    # the report's spiral_noise cases: four laws, four Riccati solvers; 1.5 s is 301 steps,
    # so the kernel refills its 256-step buffer of normals from the controller's generator
    fast, ref = both({**NOISE, "sim.t_final": 1.5, "controller.type": kind, "seed": 2})
    assert ref.extras["wrench_spread"].max() > 0.0
    assert_same(fast, ref)


def test_grasp_mode_runs_compiled():
    # bit identity of the grasp: tests/sim/compiled/test_compose_mission.py
    grasp = with_overrides(load_scenario("paper-a-grasp"), {"sim.t_final": 0.1})
    res = grasp.run()
    assert res.metadata["engine"] == "compiled"
    assert res.metadata["engine_reason"] == "every component offers kernels"


def test_solver_state_and_law_memory_are_left_where_python_leaves_them():
    sc = with_overrides(
        load_scenario("paper-a-spiral"), {"sim.t_final": 0.5, "requirements.error_after": 0.0}
    )
    runs = []
    for engine in ("compiled", "python"):
        prep = sc.prepare()
        if engine == "compiled":
            plan, why = kernel_plan(prep)
            assert plan is not None, why
            res = run_composed(prep, plan)
        else:
            res = prep.run()
        runs.append((prep.controller.laws[0], res))
    (law, res), (law_py, _) = runs
    assert res.status.ok
    # the first step solved cold in Python, then the warm kernel took over
    assert law.solver.stats.cold_solves == law_py.solver.stats.cold_solves == 1
    assert law.solver.stats.calls == law_py.solver.stats.calls == res.time.size
    np.testing.assert_array_equal(law.P, law.solver.kernel_state()[2])
    np.testing.assert_array_equal(law.P, law_py.P)
    np.testing.assert_array_equal(law.memory, law_py.memory)
    assert law.omega_bar > 0.0


def _failing_solves(monkeypatch, fail_at: set[int]) -> None:
    """Make every warm solve fall back to the cold path, and the cold path of each
    solver raise on its ``fail_at`` calls (counted per solver, from 1)."""
    slow = WarmCARE._slow

    def flaky(self, A, B, Q, R, code):
        self._n_slow = getattr(self, "_n_slow", 0) + 1
        if self._n_slow in fail_at:
            self.reset()
            raise RiccatiError("not-converged", f"injected failure {self._n_slow}")
        return slow(self, A, B, Q, R, code)

    monkeypatch.setattr(WarmCARE, "_slow", flaky)


def _both_prepared(sc):
    """Compiled and Python runs of ``sc`` whose warm Riccati path never converges."""
    out = []
    for engine in ("compiled", "python"):
        prep = sc.prepare()
        for law in prep.controller.laws:
            law.solver.kernel_state()[0][RK.F_TOL] = 1e-300  # warm never accepted
        if engine == "compiled":
            plan, why = kernel_plan(prep)
            assert plan is not None, why
            res = run_composed(prep, plan)
            prep.finalize(res)  # the scenario's metrics, as Prepared.run applies them
            out.append(res)
        else:
            out.append(prep.run())
    return out


@pytest.mark.parametrize("noise", [False, True], ids=["one-law", "four-laws"])
def test_riccati_gain_hold_and_failure_match_python(monkeypatch, noise):
    base = {**NOISE, "seed": 1} if noise else {}
    # failures 5-6 of each solver are held (2 steps allowed); failures 9-11 end the run
    _failing_solves(monkeypatch, {5, 6, 9, 10, 11})
    sc = with_overrides(
        load_scenario("paper-a-spiral"),
        {
            **base,
            "sim.t_final": 0.5,
            "requirements.error_after": 0.0,
            "controller.riccati_hold_steps": 2,
        },
    )
    fast, ref = _both_prepared(sc)
    assert ref.status is ExitStatus.RICCATI_FAILURE
    assert ref.extras["riccati_held"].max() > 0.0
    assert_same(fast, ref)


# ----------------------------------------------------------- a user's components
class HoverThrust:
    """A user's controller: every rotor at the speed that carries the team's weight."""

    def __init__(self, team) -> None:
        k_t = team.quadrotors[0].thrust_coefficient
        self.w = np.full(4 * team.n, math.sqrt(team.mass * team.gravity / (4 * team.n * k_t)))

    def update(self, t, state, reference):
        return self.w.copy()


class HoverScenario(QuadScenario):
    """The spiral scenario with the user's controller in place of ROSMC."""

    def prepare(self):
        prep = super().prepare()
        prep.controller = HoverThrust(self.team_params())
        return prep


def _user_scenario(**sim) -> HoverScenario:
    base = with_overrides(
        load_scenario("paper-a-spiral"), {"sim.t_final": 0.2, "requirements.error_after": 0.0}
    )
    data = base.model_dump()
    data["sim"].update(sim)
    return HoverScenario.model_validate(data)


def test_a_users_controller_runs_on_the_python_loop_and_says_why():
    res = _user_scenario().run()
    assert res.status is ExitStatus.COMPLETED
    assert res.metadata["engine"] == "python"
    assert "HoverThrust" in res.metadata["engine_reason"]
    assert "no compiled kernel" in res.metadata["engine_reason"]
    # it really ran the user's law: every command is the hover speed
    np.testing.assert_array_equal(
        res.input_commanded, np.broadcast_to(res.input_commanded[0], res.input_commanded.shape)
    )


def test_a_users_controller_on_the_compiled_engine_is_one_line_naming_it():
    with pytest.raises(ConfigError) as err:
        _user_scenario(engine="compiled").run()
    msg = str(err.value)
    assert "\n" not in msg and "HoverThrust" in msg and "sim.engine" in msg


def test_a_users_law_is_never_replaced_by_the_built_in_kernel():
    from cooplift.controllers.rosmc import ROSMCLaw

    class DampedROSMC(ROSMCLaw):  # a user's variant of the law: its own wrench
        def wrench(self, t, z, ref):
            return 0.9 * super().wrench(t, z, ref)

    sc = with_overrides(
        load_scenario("paper-a-spiral"), {"sim.t_final": 0.1, "requirements.error_after": 0.0}
    )
    prep = sc.prepare()
    model = prep.controller.laws[0].model
    prep.controller.laws = [DampedROSMC(model)]
    plan, why = kernel_plan(prep)
    assert plan is None
    assert "DampedROSMC overrides wrench()" in why
