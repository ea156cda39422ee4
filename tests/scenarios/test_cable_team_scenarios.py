"""The cable controllers, the ``cable_team`` kind and its built-in scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from cooplift.capacity.scenario import ScenarioFeasibility
from cooplift.controllers.cable import (
    CableGains,
    GeometricCableController,
    SDRECableController,
    allocate,
    allocation_matrix,
)
from cooplift.errors import ConfigError
from cooplift.plants.cable_team import (
    BODY,
    Cable,
    CablePayload,
    CableTeam,
    CableTeamParams,
    cable_team_state,
    quaternion_along,
)
from cooplift.plants.quadrotor import QuadrotorParams
from cooplift.protocols import Reference
from cooplift.scenarios.base import load_scenario, parse_scenario, with_overrides


def rigid_team(n=4) -> CableTeamParams:
    r = [
        (0.4 * math.cos(2 * math.pi * k / n + 0.3), 0.3 * math.sin(2 * math.pi * k / n + 0.3), 0.05)
        for k in range(n)
    ]
    return CableTeamParams(
        (QuadrotorParams(),) * n,
        tuple(Cable(1.0, ri) for ri in r),
        CablePayload(mass=1.0, inertia=(0.03, 0.05, 0.08)),
    )


# -------------------------------------------------------------- allocation
def test_allocation_meets_the_wrench_and_the_null_space_changes_none():
    P = allocation_matrix(rigid_team())
    rng = np.random.default_rng(1)
    w = rng.standard_normal(6)
    mu0 = allocate(P, w)
    assert mu0 == pytest.approx(np.linalg.pinv(P) @ w, abs=1e-12)  # minimum norm
    z = rng.standard_normal(12)
    weights = np.array([1.0, 2.0, 0.5, 3.0])
    mu = allocate(P, w, weights, z)
    assert P @ mu == pytest.approx(w, abs=1e-12)
    # the weighted solution minimises sum w_i |mu_i|^2 among the mu with P mu = w
    mw = allocate(P, w, weights)
    W = np.repeat(weights, 3)
    N = np.linalg.svd(P)[2][6:].T  # null-space basis
    for _ in range(5):
        other = mw + N @ rng.standard_normal(N.shape[1])
        assert W @ mw**2 <= W @ other**2 + 1e-12


@pytest.mark.parametrize("cls", [GeometricCableController, SDRECableController])
def test_hover_is_an_equilibrium_of_the_closed_loop(cls):
    """Vehicles at their cable ends in the allocation's directions, each tilted along
    the force it is asked for: the command holds every body still and the plant's
    tensions equal the allocation's."""
    params = rigid_team()
    ctrl = cls(params, CableGains(rest_height=0.05))
    plant = CableTeam(params)
    pL = np.array([0.0, 0.0, 1.5])
    dirs = ctrl.nominal_directions(np.eye(3))
    pq = pL + params.attachments + params.lengths[:, None] * dirs
    x = cable_team_state(pq, pL)
    x[BODY * 5 : BODY * 5 + 4] = 1.0  # taut
    ref = Reference(np.array([*pL, 0.0]), np.zeros(4), np.zeros(4), pL.copy())
    ctrl.update(0.0, x, ref)
    want = ctrl.diagnostics["tension_ref"].copy()
    assert np.all(want > 0) and ctrl.diagnostics["load_share"][0] == 1.0
    for k, q in enumerate(params.quadrotors):
        f = q.mass * q.gravity * np.array([0, 0, 1.0]) + want[k] * dirs[k]
        x[BODY * k + 6 : BODY * k + 10] = quaternion_along(f)
    u = ctrl.update(0.0, x, ref)
    assert plant.tensions(0.0, x, u, np.zeros(3)) == pytest.approx(want, rel=1e-9)
    xd = plant.derivative(0.0, x, u, np.zeros(3))
    acc = np.concatenate([xd[BODY * k + 3 : BODY * k + 6] for k in range(5)])
    assert np.max(np.abs(acc)) < 1e-9


# ---------------------------------------------------------------- scenarios
def test_cable_lift_4_lifts_carries_and_puts_down():
    """The built-in: every cable goes taut before the lift-off (not all at once: the
    load is uneven), none is slack while carrying, the payload is put down at the goal
    and the cables go slack again; the constraint residual stays at rounding level."""
    res = load_scenario("cable-lift-4").run()
    assert res.status.ok and res.verdict.passed, res.verdict.reasons
    m = res.extra_metrics
    ev = m["events"]
    taut = [e for e in ev if e["kind"] == "taut"]
    slack = [e for e in ev if e["kind"] == "slack"]
    assert sorted(e["cable"] for e in taut) == [0, 1, 2, 3]
    assert len({round(e["time_s"], 6) for e in taut}) > 1  # one by one
    (lift,) = m["liftoff_times_s"]
    (down,) = m["touchdown_times_s"]
    assert max(e["time_s"] for e in taut) <= lift < down
    assert sorted(e["cable"] for e in slack) == [0, 1, 2, 3]
    assert min(e["time_s"] for e in slack) >= down
    assert m["max_constraint_residual_m"] <= 1e-9
    assert res.states[-1, BODY * 4 : BODY * 4 + 3] == pytest.approx([3.0, 0.0, 0.05], abs=0.01)
    assert m["taut_events"] == 4 and m["slack_events"] == 4  # regression (docs/cables.md)


def short(name: str, t_final: float, **over):
    return with_overrides(load_scenario(name), {"sim.t_final": t_final, **over})


@pytest.mark.parametrize(
    ("name", "controller", "seconds"),
    [
        ("cable-point-3", "sdre", 2.0),
        ("cable-point-3", "geometric", 2.0),
        ("cable-lift-4", "sdre", 2.5),
    ],
)
def test_the_compiled_loop_equals_the_python_loop_through_the_events(name, controller, seconds):
    """Both engines of the same composition (the plant's advance kernel in the generated
    loop; ``CableTeam.advance`` and the controllers' ``update`` on the Python loop) give
    the same bits through the taut events and the lift-off, and the same event log."""
    from sim.test_engine_census import _same

    sc = short(name, seconds, **{"controller.type": controller})
    fast = sc.run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata["engine"] == "compiled", fast.metadata["engine_reason"]
    assert ref.metadata["engine"] == "python"
    assert fast.extra_metrics["taut_events"] >= 3 and fast.extra_metrics["liftoff_times_s"]
    _same(fast, ref)
    assert fast.extra_metrics == ref.extra_metrics


def test_a_subclass_replacing_a_stage_runs_its_python_stages_not_the_kernel():
    """A controller subclass whose Riccati step is its own (a cold solve) offers no
    kernel, so the run takes the Python loop and its own stage runs."""
    from cooplift.riccati.care import lqr_gain

    class ColdSDRE(SDRECableController):
        def attitude_gain(self, w):
            A, B = self.attitude_sdc(w)
            return lqr_gain(A, B, self._Qr, self._Rw)

    ctrl = ColdSDRE(rigid_team())
    assert ctrl.compiled() is None and "attitude_gain" in ctrl.compiled_reason()
    assert SDRECableController(rigid_team()).compiled() is not None


def test_geometric_baseline_lifts_the_point_mass():
    res = short("cable-point-3", 4.0, **{"controller.type": "geometric"}).run()
    assert res.status.ok
    m = res.extra_metrics
    assert len(m["liftoff_times_s"]) == 1 and m["taut_events"] == 3
    assert m["max_constraint_residual_m"] <= 1e-9
    assert res.states[-1, BODY * 3 + 2] > 0.5  # in the air


def test_cable_requirements_judge_tension_swing_and_slack():
    sc = short(
        "cable-point-3",
        3.0,
        **{
            "requirements.tension_bound": 1.0,
            "requirements.swing_bound": 0.1,
            "requirements.taut_window": [0.0, 3.0],
        },
    )
    res = sc.run()
    assert not res.verdict.passed
    names = " ".join(res.verdict.reasons)
    for name in ("cable_tension", "payload_swing", "slack_cable"):
        assert name in names
    # the same definition decides a DLCC evaluation: a heavy load breaks the tension bound
    feas = ScenarioFeasibility(short("cable-point-3", 3.0, **{"requirements.tension_bound": 4.0}))
    ev = feas(2.0)
    assert not ev.feasible and ev.binding.name == "cable_tension"


def test_bad_cable_input_is_one_config_error():
    doc = {
        "kind": "cable_team",
        "sim": {"t_final": 1.0},
        "payload": {"shape": "point"},
        "cables": [{"attachment": [0.1, 0.0, 0.0]}],
    }
    with pytest.raises(ConfigError, match="attachment"):
        parse_scenario(doc)
    doc = {
        "kind": "cable_team",
        "sim": {"t_final": 1.0},
        "trajectory": {"waypoints": [[0, 0, 0, 0], [1, 0, 0, 0]], "durations": [1.0, 2.0]},
    }
    with pytest.raises(ConfigError, match="trajectory"):
        parse_scenario(doc)
    sc = short("cable-point-3", 1.0, **{"sim.engine": "compiled"})
    assert sc.run().metadata["engine"] == "compiled"  # no longer refused: the kind compiles


def test_same_seed_same_bytes_and_a_massless_load_is_a_static_failure():
    a = short("cable-point-3", 2.0).run()
    b = short("cable-point-3", 2.0).run()
    assert a.states.tobytes() == b.states.tobytes()
    assert a.extra_metrics["events"] == b.extra_metrics["events"]
    ev = ScenarioFeasibility(short("cable-point-3", 2.0))(0.0)
    assert not ev.feasible and ev.binding.name == "static_hold" and "payload.mass" in ev.message


def test_gym_env_with_a_zero_residual_is_the_scenario_run_events_included():
    from cooplift.envs import ScenarioEnv

    over = {"sim.t_final": 2.0}
    env = ScenarioEnv("cable-point-3", residual=True, randomize=False, overrides=over)
    env.reset(seed=0)
    n = env.plant.n_states
    states = []
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape))
        states.append(obs[:n])
        done = term or trunc
    res = short("cable-point-3", 2.0).run()
    np.testing.assert_array_equal(np.array(states), res.states[1:])
    assert [e.kind for e in env.plant.events] == [e["kind"] for e in res.extra_metrics["events"]]


def test_replay_draws_the_cables(tmp_path):
    from cooplift.report.animate import scene

    sc = short("cable-point-3", 2.0)
    res = sc.run()
    scn = scene(res, sc, frames=5)
    names = [ly.name for ly in scn.layers]
    assert {"cables", "payload", "quadrotors"} <= set(names)
    cab = scn.layers[names.index("cables")].data
    assert cab.shape == (5, 9, 3)  # 3 cables: vehicle, attachment, break
    # every drawn cable is at most its length long
    seg = np.linalg.norm(cab[:, 0::3] - cab[:, 1::3], axis=2)
    assert np.all(seg <= 1.0 + 1e-9)


@pytest.mark.parametrize("shape", ["point", "box"])
def test_a_single_vehicle_lifts_its_load(shape):
    """n = 1: a point mass, or a box on one cable above its centre of mass (the
    allocation's moment rows are then rank-deficient: least squares)."""
    doc = {
        "kind": "cable_team",
        "name": "one",
        "sim": {"t_final": 3.0},
        "payload": {"shape": shape, "mass": 0.2, "size": [0.2, 0.2, 0.1]},
        "cables": [{"attachment": [0.0, 0.0, 0.0 if shape == "point" else 0.05]}],
    }
    res = parse_scenario(doc).run()
    assert res.status.ok, res.message
    m = res.extra_metrics
    assert m["taut_events"] == 1 and len(m["liftoff_times_s"]) == 1
    assert res.states[-1, BODY + 2] > 0.3


PLUGIN = '''
from pydantic import BaseModel, ConfigDict

from cooplift.controllers.cable import CableGains, GeometricCableController


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    cable_bandwidth: float = 4.0


def controller(context, params: Params):
    """A user's controller of the whole cable team: the baseline with its own gain."""
    return GeometricCableController(
        context.model, CableGains(cable_bandwidth=params.cable_bandwidth, rest_height=0.05)
    )
'''


def test_a_plugin_controller_runs_the_cable_team(tmp_path, monkeypatch):
    from conftest import make_importable

    (tmp_path / "my_cable_law.py").write_text(PLUGIN)
    make_importable(monkeypatch, tmp_path)
    sc = short(
        "cable-point-3",
        2.5,
        **{
            "controller.type": "my_cable_law:controller",
            "controller.params": {"cable_bandwidth": 5.0},
        },
    )
    res = sc.run()
    assert res.status.ok and res.extra_metrics["taut_events"] == 3
    assert sc.with_controller("sdre").controller.params == {}
    with pytest.raises(ConfigError, match="controller"):
        short(
            "cable-point-3",
            1.0,
            **{"controller.type": "my_cable_law:controller", "controller.params": {"gain": 1.0}},
        ).run()


# ------------------------------------------------------- tipping, uncertainty
def test_a_box_its_first_cables_would_tip_ends_as_payload_tipped_and_fails_its_verdict():
    """cable-lift-4 with a 50 g box: the first taut corner cables would tip it (the
    plant-level case is in test_cable_team.py); the run stops with its own status."""
    from cooplift.status import ExitStatus
    from sim.test_engine_census import _same

    sc = short("cable-lift-4", 2.2, **{"payload.mass": 0.05})
    res = sc.run()
    assert res.metadata["engine"] == "compiled"  # the kernel's failure code, raised by its spec
    assert res.status is ExitStatus.PAYLOAD_TIPPED and "tip" in res.message
    assert 1.0 < res.status_time < 2.2
    assert not res.verdict.passed and "payload_tipped" in " ".join(res.verdict.reasons)
    _same(res, with_overrides(sc, {"sim.engine": "python"}).run())  # the same stop, row, time


@njit(cache=True)
def state_wind(t, x, d):
    """A disturbance kernel that reads the state (the first vehicle's x velocity)."""
    d[0] = 0.5 * x[3]
    d[1] = 0.0
    d[2] = 0.0


class StateWind:
    """A wind that depends on the state, with its kernel."""

    def force(self, t, state):
        return np.array([0.5 * state[3], 0.0, 0.0])

    def compiled(self):
        from cooplift.protocols import KernelSpec

        return KernelSpec("disturbance", {"force": f"{__name__}:state_wind"})


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_a_wind_that_reads_the_state_is_refused_on_both_engines(engine):
    """The plant reads the wind at each physics step's start state, so a wind of the
    state is refused in one line naming the disturbance, not silently approximated."""
    import dataclasses

    sc = short("cable-point-3", 0.05, **{"sim.engine": engine})
    prep = dataclasses.replace(sc.prepare(), disturbance=StateWind())
    if engine == "compiled":
        from cooplift.sim.compiled.compose import kernel_plan, run_composed

        plan, why = kernel_plan(prep)
        assert plan is not None, why
        with pytest.raises(ConfigError, match="^disturbance: .*does not depend on the state"):
            run_composed(prep, plan)
    else:
        with pytest.raises(ConfigError, match="^disturbance: .*does not depend on the state"):
            prep.run()


UNC = {
    "uncertainty.cable_length": 0.05,
    "uncertainty.payload_mass": 0.2,
    "uncertainty.payload_inertia": 0.2,
    "uncertainty.mass": 0.1,
    "uncertainty.inertia": 0.1,
    "uncertainty.drag": 0.25,
}


def test_uncertainty_draws_the_plants_team_and_the_controller_keeps_the_nominal():
    sc = load_scenario("cable-lift-4")
    assert sc.random_sources() == ()
    assert sc.prepare().plant.params == sc.team_params()  # every default 0: nominal
    unc = with_overrides(sc, UNC)
    assert unc.random_sources() == ("uncertainty",)
    a, a2, b = (unc.with_draw(k).prepare() for k in (0, 0, 1))
    nominal = unc.team_params()
    La = a.plant.params.lengths
    assert np.all(np.abs(La / nominal.lengths - 1.0) <= 0.05) and np.all(La != nominal.lengths)
    assert La.tobytes() == a2.plant.params.lengths.tobytes()  # same draw, same bytes
    assert not np.array_equal(La, b.plant.params.lengths)
    pa, pn = a.plant.params.payload, nominal.payload
    assert abs(pa.mass / pn.mass - 1.0) <= 0.2 and pa.mass != pn.mass
    assert all(abs(i / j - 1.0) <= 0.2 for i, j in zip(pa.inertia, pn.inertia, strict=True))
    qa = a.plant.params.quadrotors
    assert len({q.mass for q in qa}) == 4  # each vehicle drawn on its own
    assert a.controller.params == nominal  # the controller keeps the nominal team
    # the vehicles start start_slack short of their drawn lengths
    slack = np.array([c.start_slack for c in unc.cables])
    assert a.plant.geometry(a.x0).dist == pytest.approx(La - slack, abs=1e-12)


def test_dlcc_uncertain_runs_on_the_cable_team(tmp_path):
    import json

    from cooplift.cli import main

    args = [
        "dlcc",
        "cable-lift-4",
        "--set",
        "uncertainty.payload_mass=0.1",
        "--set",
        "sim.t_final=2.0",
        "--uncertain",
        "2",
        "--confidence",
        "0.5",
        "--pass-probability",
        "0.5",
        "--step",
        "2",
        "--tol",
        "1.5",
        "--workers",
        "1",
        "-q",
        "--out",
        str(tmp_path / "u"),
    ]
    assert main(args) == 0
    (per,) = json.loads((tmp_path / "u" / "dlcc.json").read_text()).values()
    (s,) = per.values()
    assert s["draws"] == 2 and s["capacity_kg"] is not None
    # without a random source the same search is refused in one line (exit 2)
    bare = [a for a in args if a != "uncertainty.payload_mass=0.1"]
    bare.remove("--set")
    assert main([*bare[:-1], str(tmp_path / "v")]) == 2
