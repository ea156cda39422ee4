"""The fixed-step loop, exit statuses, and the result object."""

from __future__ import annotations

import json
import math
from typing import ClassVar

import numpy as np
import pytest
import scipy.linalg

from cooplift.controllers.sdre import SDRETracking
from cooplift.errors import ConfigError
from cooplift.protocols import Reference
from cooplift.sim import ExitStatus, SimSettings, check_components, rk4_step, simulate
from cooplift.sim.output import save_result
from cooplift.trajectories import JointHold


class LinearPlant:
    """xdot = A x + B u; two-state toy plant with an optional input envelope."""

    n_states = 2
    n_inputs = 1
    n_disturbance = 0
    state_names = ("p [m]", "v [m/s]")
    input_names = ("f [N]",)
    task_names = ("p [m]",)
    input_groups: ClassVar = {"toy": slice(0, 1)}
    task_groups: ClassVar = {"toy": slice(0, 1)}

    def __init__(self, A, B, limit=math.inf):
        self.A = np.asarray(A, float)
        self.B = np.asarray(B, float)
        self.limit = limit

    def derivative(self, t, x, u, d):
        return self.A @ x + self.B @ u

    def input_limits(self, x):
        return np.array([-self.limit]), np.array([self.limit])

    def actuate(self, x, u):
        a = np.clip(u, -self.limit, self.limit)
        return a, a != u

    def task_output(self, x):
        return x[:1].copy()


class Zero:
    def update(self, t, state, reference):
        return np.zeros(1)


def test_rk4_is_fourth_order():
    A = np.array([[0.0, 1.0], [-4.0, -0.3]])
    x0 = np.array([1.0, 0.0])
    exact = scipy.linalg.expm(A * 1.0) @ x0
    errs = []
    for h in (0.1, 0.05):
        x = x0.copy()
        for i in range(round(1.0 / h)):
            x = rk4_step(lambda t, xx: A @ xx, i * h, x, h)
        errs.append(np.linalg.norm(x - exact))
    assert 14.0 < errs[0] / errs[1] < 18.0  # 2^4 = 16


def test_zero_order_hold_and_substeps_match_exact_discretisation():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    plant = LinearPlant(A, B)

    class Ramp:
        def update(self, t, state, reference):
            return np.array([1.0 + t])

    res = simulate(
        plant,
        Ramp(),
        JointHold((0.0,)),
        np.zeros(2),
        SimSettings(t_final=1.0, dt_control=0.1, dt_sim=0.025),
    )
    # exact ZOH solution for a double integrator: piecewise constant input
    x = np.zeros(2)
    for k in range(10):
        u = 1.0 + 0.1 * k
        x = np.array([x[0] + x[1] * 0.1 + 0.5 * u * 0.01, x[1] + u * 0.1])
    np.testing.assert_allclose(res.states[-1], x, atol=1e-12)
    assert res.time.shape == (11,)


def test_settings_are_validated():
    with pytest.raises(ConfigError, match="sim.dt_sim"):
        SimSettings(t_final=1.0, dt_control=0.01, dt_sim=0.003)
    with pytest.raises(ConfigError, match="sim.t_final"):
        SimSettings(t_final=-1.0)
    with pytest.raises(ConfigError, match="sim.dt_control"):
        SimSettings(t_final=1.0, dt_control=math.nan)


def test_divergence_is_a_status_with_time_and_partial_data():
    plant = LinearPlant([[1.0, 0.0], [0.0, 1.0]], [[0.0], [1.0]])
    res = simulate(
        plant,
        Zero(),
        JointHold((0.0,)),
        np.array([1.0, 0.0]),
        SimSettings(t_final=20.0, dt_control=0.01, state_bound=1e3),
    )
    assert res.status is ExitStatus.DIVERGED
    assert res.partial
    assert res.status_time == pytest.approx(math.log(1e3), abs=0.02)
    assert res.time[-1] < res.status_time
    assert np.all(np.isfinite(res.states))
    assert res.metrics["partial"] is True


def test_non_finite_command_stops_the_run():
    class Nan:
        def update(self, t, state, reference):
            return np.array([np.nan if t > 0.5 else 0.0])

    plant = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    res = simulate(plant, Nan(), JointHold((0.0,)), np.zeros(2), SimSettings(t_final=1.0))
    assert res.status is ExitStatus.NON_FINITE
    assert 0.5 < res.status_time < 0.51


def _losing_stabilisability():
    """SDRE on an unstable plant whose input channel vanishes once p > 0.5."""
    A = np.array([[0.0, 1.0], [2.0, 0.0]])  # unstable

    def sdc(x):
        b = 1.0 if x[0] < 0.5 else 0.0
        return A, np.array([[0.0], [b]])

    plant = LinearPlant(A, [[0.0], [1.0]])
    ref_target = Reference(np.array([1.0]), np.zeros(1), np.zeros(1), np.array([1.0]))

    class Step:
        def __call__(self, t):
            return ref_target

    return plant, sdc, Step()


def test_riccati_failure_mid_run_ends_with_status_and_saves_partial(tmp_path):
    plant, sdc, traj = _losing_stabilisability()
    ctrl = SDRETracking(sdc, np.diag([10.0, 1.0]), np.eye(1))
    res = simulate(plant, ctrl, traj, np.zeros(2), SimSettings(t_final=5.0, dt_control=0.01))
    assert res.status is ExitStatus.RICCATI_FAILURE
    assert "not-stabilisable" in res.message
    assert 0.0 < res.status_time < 5.0
    # the last logged state is the last good one: its SDC still had an input
    assert res.states[-1, 0] < 0.5
    out = save_result(res, tmp_path / "run", plots=False, timeseries="csv")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["partial"] is True and metrics["status"] == "riccati_failure"
    assert (out / "timeseries.csv").read_text().count("\n") == res.time.size + 1


def test_gain_hold_fallback_bridges_a_bounded_number_of_failures():
    plant, sdc, traj = _losing_stabilisability()
    ctrl = SDRETracking(sdc, np.diag([10.0, 1.0]), np.eye(1), riccati_hold_steps=5)
    res = simulate(plant, ctrl, traj, np.zeros(2), SimSettings(t_final=5.0, dt_control=0.01))
    assert res.status is ExitStatus.RICCATI_FAILURE
    held = res.extras["riccati_held"][:, 0]
    assert held.max() == 5  # five steps were bridged with the last good solution


def test_saturation_is_logged_with_commanded_and_applied():
    plant = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], limit=0.5)

    class Push:
        def update(self, t, state, reference):
            return np.array([2.0])

    res = simulate(plant, Push(), JointHold((0.0,)), np.zeros(2), SimSettings(t_final=0.1))
    assert np.all(res.input_commanded == 2.0)
    assert np.all(res.input_applied == 0.5)
    assert res.metrics["saturated_fraction"] == 1.0
    assert res.metrics["saturation_events"] == {"f [N]": 1}


def test_save_is_atomic_on_failure(tmp_path, monkeypatch):
    plant = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    res = simulate(plant, Zero(), JointHold((0.0,)), np.zeros(2), SimSettings(t_final=0.1))

    def boom(*a, **k):
        raise RuntimeError("disk full")

    from cooplift.sim import output

    monkeypatch.setattr(output, "write_npz", boom)
    with pytest.raises(RuntimeError):
        output.save_result(res, tmp_path / "out", plots=False)
    assert list(tmp_path.iterdir()) == []


def test_to_pandas_has_named_columns():
    pytest.importorskip("pandas")
    plant = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    res = simulate(plant, Zero(), JointHold((0.0,)), np.zeros(2), SimSettings(t_final=0.1))
    df = res.to_pandas()
    assert "p [m]" in df.columns and "f [N] applied" in df.columns
    assert len(df) == res.time.size


def test_conformance_check_catches_a_bad_plant():
    class Bad(LinearPlant):
        def derivative(self, t, x, u, d):
            return np.zeros(3)

    plant = Bad([[0.0]], [[0.0]])
    with pytest.raises(ConfigError, match="plant.derivative"):
        check_components(plant)


def test_builtin_arm_components_conform():
    from cooplift.scenarios import load_scenario

    prep = load_scenario("single-arm-line").prepare()
    check_components(prep.plant, prep.controller, prep.trajectory, prep.x0)


def test_timeseries_npz_and_csv_hold_the_same_exact_numbers(tmp_path):
    plant = LinearPlant([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]])
    res = simulate(plant, Zero(), JointHold((0.0,)), np.array([0.3, 0.1]), SimSettings(t_final=0.2))
    save_result(res, tmp_path / "a", plots=False, timeseries="npz")
    save_result(res, tmp_path / "b", plots=False, timeseries="csv")
    save_result(res, tmp_path / "c", plots=False, timeseries="none")
    z = np.load(tmp_path / "a" / "timeseries.npz")
    csv = np.genfromtxt(tmp_path / "b" / "timeseries.csv", delimiter=",", skip_header=1)
    names = list(res.columns())
    assert list(z.keys()) == names
    for j, name in enumerate(names):
        np.testing.assert_array_equal(z[name], res.columns()[name])
        np.testing.assert_array_equal(csv[:, j], np.asarray(res.columns()[name], float))
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [
        ".cooplift-result.json",
        "metrics.json",
    ]
    with pytest.raises(ConfigError, match="timeseries"):
        save_result(res, tmp_path / "d", timeseries="xlsx")
