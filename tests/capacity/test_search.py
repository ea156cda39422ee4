"""The DLCC search: synthetic thresholds, constraint margins from theory, real scenarios."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import pytest

from cooplift.capacity import (
    Evaluation,
    ScenarioFeasibility,
    scenario_capacity,
    search_capacity,
)
from cooplift.errors import ConfigError
from cooplift.protocols import Reference
from cooplift.requirements import (
    ErrorBound,
    InputEnvelope,
    Margin,
    RunCompleted,
    actuator_label,
    standard_constraints,
)
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus, SimSettings, simulate


# ------------------------------------------------------------------ synthetic search
def _grid_cost(threshold: float, step: float, start: float = 0.0) -> int:
    """Masses of the probe + coarse grid: 0 .. upper = 2 x the first failing grid mass."""
    fail = start + (math.floor((threshold - start) / step) + 1) * step
    upper = max(2 * fail, fail + step)
    return math.floor(upper / step + 1e-9) + 1


@pytest.mark.parametrize("batch", [1, 2, 3])
@pytest.mark.parametrize("threshold", [0.004, 2.5, 7.3219, 11.2434])
def test_bisection_brackets_a_known_threshold(threshold, batch):
    calls = []

    def feasible(m):
        calls.append(m)
        return m <= threshold

    step, tol = 1.0, 0.01
    r = search_capacity(feasible, step=step, tol=tol, batch=batch)
    assert r.capacity_kg <= threshold < r.upper_kg
    assert r.upper_kg - r.capacity_kg <= tol
    assert r.bounded and r.monotone
    assert r.intervals == [(0.0, r.capacity_kg)] and not r.notes()
    assert len(calls) == len(set(calls)), "a mass was evaluated twice"
    # cost from theory: the coarse grid on [0, 2 x first failure], then rounds that
    # shrink the bracket by (batch + 1) each
    rounds = math.ceil(math.log(step / tol) / math.log(batch + 1))
    assert len(calls) <= _grid_cost(threshold, step) + batch * rounds


def _linear(threshold, slope=0.3):
    """Margin linear in the mass, zero at the threshold (a 'torque' constraint)."""

    def f(m):
        g = slope * (threshold - m)
        return Evaluation(m, g >= 0, (Margin("c", g), Margin("other", 10.0)))

    return f


def test_guided_search_is_exact_for_a_linear_margin():
    # with a linear margin the secant through the two heaviest feasible grid masses
    # hits the threshold, so one refinement round (just below and just above it)
    # closes the bracket, wherever the threshold lies
    for T in (6.4321, 3.3, 7.9):
        r = search_capacity(_linear(T), step=1.0, tol=0.01, batch=2)
        assert r.capacity_kg <= T < r.upper_kg <= r.capacity_kg + 0.01
        assert len(r.evaluations) == _grid_cost(T, 1.0) + 2
        plain = search_capacity(_linear(T), step=1.0, tol=0.01, batch=2, guided=False)
        assert plain.capacity_kg <= T < plain.upper_kg
        assert plain.rounds > r.rounds


@pytest.mark.parametrize("power", [0.5, 1.5, 4.0])
@pytest.mark.parametrize("batch", [1, 2, 3])
def test_guided_search_keeps_the_guarantee_for_curved_margins(power, batch):
    # a curved margin makes the predictions miss (a concave one overshoots); the
    # safeguards must still deliver a bracket narrower than tol around the threshold,
    # in no more rounds than plain grid + k-section
    T = 3.77

    def f(m):
        g = 0.6 * (1 - (m / T) ** power)
        return Evaluation(m, g >= 0, (Margin("c", g),))

    r = search_capacity(f, step=0.5, tol=0.01, batch=batch)
    assert r.capacity_kg <= T < r.upper_kg <= r.capacity_kg + 0.01
    assert r.binding_constraint == "c"
    plain = search_capacity(f, step=0.5, tol=0.01, batch=batch, guided=False)
    assert r.rounds <= plain.rounds


def test_infeasible_start_scans_down_to_zero_and_nothing_feasible_is_none():
    r = search_capacity(lambda m: m <= 0.7, start=2.0, step=1.0, tol=0.01)
    assert r.capacity_kg <= 0.7 < r.upper_kg and r.monotone
    assert r.intervals == [(0.0, r.capacity_kg)]
    r = search_capacity(lambda m: False, start=0.0, step=1.0)
    assert r.capacity_kg is None and r.upper_kg == 0.0 and r.intervals == []
    assert r.binding_constraint == "infeasible"
    assert r.lightest_fails and "the lightest payload tried, 0 kg, fails" in r.notes()[0]


def test_unbounded_search_says_so():
    r = search_capacity(lambda m: True, step=1.0, max_mass=5.0)
    assert not r.bounded and r.capacity_kg == 5.0 and r.binding_constraint == "none"
    assert any("still feasible at the end of the scan" in n for n in r.notes())


def test_non_monotone_feasibility_finds_every_interval_and_is_flagged():
    # feasible on [0, 2.3] and again on [4.5, 6]: the largest feasible payload is 6 kg,
    # and the scan reports both intervals with both ends of each refined to tol
    def f(m):
        return m <= 2.3 or 4.5 <= m <= 6.0

    for batch in (1, 3):
        r = search_capacity(f, step=1.0, batch=batch, start=3.0, tol=0.01)
        assert not r.monotone
        assert r.capacity_kg <= 6.0 < r.upper_kg <= r.capacity_kg + 0.01
        (a0, b0), (a1, b1) = r.intervals
        assert a0 == 0.0 and b0 <= 2.3 < b0 + 0.01
        assert a1 - 0.01 < 4.5 <= a1 and b1 == r.capacity_kg
        assert any("not monotone" in n for n in r.notes())


def test_a_failing_lightest_probe_is_not_the_end():
    # infeasible at 0 kg only (like MiSS at zero payload): the capacity is still found,
    # the interval starts just above 0 and the result says the lightest probe failed
    r = search_capacity(lambda m: 0.0 < m <= 4.2, step=1.0, tol=0.01)
    assert r.capacity_kg <= 4.2 < r.upper_kg and not r.monotone
    ((a, b),) = r.intervals
    assert 0.0 < a <= 0.01 and b == r.capacity_kg
    assert r.lightest_fails and r.notes()[0].startswith("the lightest payload tried, 0 kg")


def test_a_monotone_flag_comes_from_the_measurements():
    # a hole between grid points cannot be seen; the flag says what was measured
    r = search_capacity(lambda m: not (1.2 < m < 1.4) and m <= 3.5, step=1.0, tol=0.01)
    assert r.monotone and r.capacity_kg <= 3.5 < r.upper_kg


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"tol": 0.0}, "tol"),
        ({"step": -1.0}, "step"),
        ({"start": math.nan}, "start"),
        ({"batch": 0}, "batch"),
        ({"max_mass": 1.0, "start": 2.0}, "max_mass"),
    ],
)
def test_bad_search_parameters_name_the_field(kw, field):
    with pytest.raises(ConfigError, match=f"^{field}:"):
        search_capacity(lambda m: True, **kw)


def test_binding_is_the_earliest_violation():
    ev = Evaluation(
        1.0,
        False,
        (
            Margin("error_bound[arm]", -3.0, 4.0, 3.5),
            Margin("torque_envelope[arm.u2]", -0.1, 3.0, 2.0),
            Margin("status", 1.0),
        ),
    )
    assert ev.binding.name == "torque_envelope[arm.u2]"
    ok = Evaluation(1.0, True, (Margin("a", 0.4), Margin("b", 0.1)))
    assert ok.binding.name == "b"


# ------------------------------------------------------------- margins from theory
class _Point:
    """x = (p, v): pdot = v, vdot = u; an input envelope |u| <= limit."""

    n_states, n_inputs, n_disturbance = 2, 1, 0
    state_names = ("p [m]", "v [m/s]")
    input_names = ("f [N]",)
    task_names = ("p [m]",)
    input_groups: ClassVar = {"toy": slice(0, 1)}
    task_groups: ClassVar = {"toy": slice(0, 1)}

    def __init__(self, limit):
        self.limit = limit

    def derivative(self, t, x, u, d):
        return np.array([x[1], u[0]])

    def input_limits(self, x):
        return np.array([-self.limit]), np.array([self.limit])

    def actuate(self, x, u):
        a = np.clip(u, -self.limit, self.limit)
        return a, a != u

    def task_output(self, x):
        return x[:1].copy()


class _Ramp:
    def update(self, t, state, reference):
        return np.array([t])


class _Zero:
    def __call__(self, t):
        z = np.zeros(1)
        return Reference(z, z, z, task=z)


def _run(limit=0.5, x0=(0.0, 1.0), t_final=1.0):
    return simulate(
        _Point(limit), _Ramp(), _Zero(), np.array(x0), SimSettings(t_final, dt_control=0.01)
    )


def test_input_envelope_margin_matches_theory():
    # u(t) = t against |u| <= 0.5: margin (0.5 - t) / 0.5, worst -1 at t = 1,
    # first violation at the first sample with t > 0.5
    res = _run(limit=0.5)
    m = InputEnvelope(0, "torque_envelope[toy.f]").margin(res)
    assert m.value == pytest.approx(-1.0)
    assert m.time == pytest.approx(1.0)
    assert m.violation_time == pytest.approx(0.51)
    wide = InputEnvelope(0, "x").margin(_run(limit=4.0))
    assert wide.value == pytest.approx(0.75) and not wide.violated  # (4 - 1) / 4
    assert math.isnan(wide.violation_time)


def _exact_position(t, dt=0.01, v0=1.0):
    """p(t) for pdot = v, vdot = u_k held on [k dt, (k+1) dt), u_k = k dt (RK4 is exact here)."""
    n = round(t / dt)
    p = v0 * t
    for k in range(n):
        a, b = k * dt, (k + 1) * dt
        p += k * dt * ((t - a) ** 2 - (t - b) ** 2) / 2
    return p


def test_error_bound_margin_matches_theory():
    # reference 0, so the error is p(t), about t + t^3/6 (the ramp is held per period)
    res = _run(limit=10.0)
    e_max = 0.3
    m = ErrorBound("toy", e_max).margin(res)
    assert m.value == pytest.approx((e_max - _exact_position(1.0)) / e_max, rel=1e-9)
    first = next(t for t in res.time if _exact_position(t) > e_max)
    assert m.violation_time == pytest.approx(first)
    # applied from t = 0.6 s on: same worst sample, first violation at 0.6 s
    late = ErrorBound("toy", e_max, after=0.6).margin(res)
    assert late.value == m.value and late.violation_time == pytest.approx(0.6)
    assert ErrorBound("toy", 2.0, after=0.6).margin(res).value == pytest.approx(
        (2.0 - _exact_position(1.0)) / 2.0
    )
    with pytest.raises(ConfigError, match="error_bound"):
        ErrorBound("toy", 0.0)
    with pytest.raises(ConfigError, match="error_after"):
        ErrorBound("toy", 0.1, after=-1.0)


def test_run_completed_margin_uses_the_exit_status():
    res = _run(limit=10.0)
    assert RunCompleted().margin(res).value == 1.0
    res.status, res.status_time = ExitStatus.DIVERGED, 0.42
    m = RunCompleted().margin(res)
    assert m.violated and m.label == "diverged" and m.violation_time == 0.42
    res.status = ExitStatus.INTERRUPTED
    with pytest.raises(KeyboardInterrupt):
        RunCompleted().margin(res)


def test_standard_constraints_and_labels():
    res = _run()
    names = [c.name for c in standard_constraints(res, 0.04)]
    assert names == ["torque_envelope[toy.f]", "error_bound[toy]", "status"]
    res.input_names = ("q0.w1 [rad/s]",)
    assert actuator_label(res, 0) == "q0.w1"


# ------------------------------------------------------------------- real scenarios
# the straight line in 2.5 s (not 5 s) at a 2 ms control period: the motors bind near 4.5 kg
FAST = {"sim.t_final": 2.5, "path.duration": 2.5, "sim.dt_control": 0.002}


def _arm(**over):
    return with_overrides(load_scenario("single-arm-line"), {**FAST, **over})


def _envelope_margin(res, arm):
    """Independent C1: SPEC eqs. 39-40 from the logged joint rates."""
    stall = np.asarray(arm.stall_torque)
    wnl = np.asarray(arm.no_load_speed)
    qd = res.states[:, 3:6]
    hi = stall - stall / wnl * qd
    lo = -stall - stall / wnl * qd
    u = res.input_commanded
    return float(np.min(np.minimum(hi - u, u - lo) / stall))


def test_arm_capacity_binds_on_the_torque_envelope_checked_independently():
    sc = _arm()
    r = scenario_capacity(sc, tol=0.05, step=1.5)
    assert r.bounded and r.monotone and r.capacity_kg is not None
    assert r.binding_constraint.startswith("torque_envelope[arm.u")
    assert 0.0 <= r.binding_time_s <= 2.5
    at = sc.with_payload(r.capacity_kg).run()
    above = sc.with_payload(r.upper_kg).run()
    assert _envelope_margin(at, sc.arm) >= 0.0 > _envelope_margin(above, sc.arm)


def test_capacity_is_monotone_in_a_looser_error_bound():
    # within the envelope the errors are below a millimetre and grow with the
    # payload, so sub-millimetre bounds bind before the motors do
    sc = _arm()
    caps, binds = [], []
    for e_max in (0.0003, 0.0005, 0.04):
        r = scenario_capacity(sc, error_bound=e_max, tol=0.1, step=1.0)
        assert r.bounded
        caps.append(r.capacity_kg if r.capacity_kg is not None else -1.0)
        binds.append(r.binding_constraint)
    assert caps == sorted(caps)
    assert caps[0] < caps[-1], "the tight bound should bind before the motors"
    assert binds[0] == "error_bound[arm]" and binds[-1].startswith("torque_envelope")


@pytest.mark.parametrize(
    ("name", "policy", "fields"),
    [
        ("single-arm-line", None, {"payload.mass"}),
        ("paper-b-cooperative", "cooperative", {"object.mass"}),
        ("paper-b-cooperative", "independent", {"payload.left", "payload.right"}),
    ],
)
def test_a_payload_the_motors_cannot_hold_is_a_static_failure(name, policy, fields):
    from cooplift.capacity.scenario import select

    sc = select(load_scenario(name), None, policy)
    feas = ScenarioFeasibility(sc)
    assert feas.payload_fields == fields
    ev = feas(500.0)  # refused when the scenario is built: no simulation
    assert not ev.feasible and ev.binding.label == "static_hold"
    assert ev.binding.violation_time == 0.0


def test_parallel_search_agrees_with_serial():
    sc = _arm()
    serial = scenario_capacity(sc, tol=0.1, step=2.0)
    par = scenario_capacity(sc, tol=0.1, step=2.0, workers=2)
    assert abs(serial.capacity_kg - par.capacity_kg) <= 0.1
    assert serial.binding_constraint == par.binding_constraint


# ---------------------------------------------------------------- command line
def test_dlcc_command_writes_json_and_margin_plot(tmp_path, capsys):
    from cooplift.cli import main

    out = tmp_path / "d"
    sets = [a for k, v in FAST.items() for a in ("--set", f"{k}={v}")]
    args = ["dlcc", "single-arm-line", "--compare", "--out", str(out), "--workers", "1"]
    assert main([*args, "--tol", "0.1", "--step", "1.5", *sets]) == 0
    printed = capsys.readouterr().out
    assert "torque_envelope[arm.u" in printed and "capacity" in printed
    doc = __import__("json").loads((out / "dlcc.json").read_text())
    entry = doc["sdre"]["single"]
    assert set(entry) == {"capacity_kg", "binding_constraint", "binding_time_s"}
    assert entry["binding_constraint"].startswith("torque_envelope[arm.u")
    assert 0 < entry["capacity_kg"] < 10
    assert (out / "margins_sdre_single.png").stat().st_size > 1000
    details = __import__("json").loads((out / "dlcc_details.json").read_text())
    evs = details["sdre"]["single"]["evaluations"]
    assert any(e["feasible"] for e in evs) and any(not e["feasible"] for e in evs)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--controller", "nope"], "--controller"),
        (["--policy", "cooperative"], "--policy"),
        (["--compare", "--controller", "sdre"], "--compare"),
        (["--tol", "0"], "tol"),
        (["--error-bound", "-1"], "--error-bound"),
    ],
)
def test_dlcc_bad_options_are_one_line_exit_2(tmp_path, capsys, args, field):
    from cooplift.cli import main

    out = tmp_path / "d"
    assert main(["dlcc", "single-arm-line", "--out", str(out), "--workers", "1", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err
    assert not out.exists()
