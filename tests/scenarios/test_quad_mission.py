"""Paper A's continuous mission (SPEC §10): references, maps, ground contact, phase log.

The checks come from the theory of each piece: the time-scaled references meet their
boundary conditions; the grasp conserves linear momentum and angular momentum about
the composite centre of mass (computed here body by body); the release map is its
inverse; a payload at rest on the ground stays at rest with the normal force equal to
its weight; lift-off and put-down are detected from the normal force.  A short
mission (about 6 s of simulated time) runs once for the module.  Regenerate its
regression fixture after an intended change with::

    MPLBACKEND=Agg .venv/bin/python tests/scenarios/test_quad_mission.py --regenerate
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from cooplift.errors import ConfigError
from cooplift.plants.quad_mission import (
    FreeFlight,
    GroundContact,
    GroundedTeam,
    attach_state,
    free_momentum,
    payload_rest_state,
    release_state,
    team_momentum,
    vehicle_kinematics,
)
from cooplift.plants.quad_team import cross_layout, identical_team, team_state
from cooplift.plants.quadrotor import SET_B
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.scenarios.quad_mission import PHASES
from cooplift.sim import SimSettings, simulate
from cooplift.sim.output import save_result
from cooplift.trajectories.mission import (
    HermitePose,
    arrival_spread_bound,
    docking_distance,
    time_scaled_approach,
)
from cooplift.trajectories.spatial import HoldPose

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "quad_mission_short.json"

#: a short mission: contact at 3 s, release at 6.8 s, end at 7.4 s
SHORT = {
    "sim.t_final": 7.4,
    "sim.dt_control": 0.01,
    "sim.dt_sim": 0.005,
    "mission.contact_time": 3.0,
    "mission.hold_time": 0.5,
    "mission.dock_time": 1.0,
    "mission.standoff": 0.2,
    "mission.ground_hold": 0.3,
    "mission.lift_time": 1.0,
    "mission.carry_time": 1.0,
    "mission.put_down_time": 1.0,
    "mission.settle_time": 0.5,
    "mission.climb_time": 0.5,
    "trajectory.start": [0.0, 0.0, 0.6, 0.0],
    "trajectory.goal": [0.2, 0.0, 0.7, 0.0],
    "trajectory.duration": 1.0,
    "quadrotors": [
        {"position": [0.5, 0, 0], "start_offset": [0.6, 0.2, 0.4], "start_velocity": [0.1, 0, 0]},
        {"position": [0, 0.5, 0], "start_offset": [-0.1, 0.15, 0.2]},
        {"position": [-0.5, 0, 0], "start_offset": [-0.4, -0.2, 0.3]},
        {"position": [0, -0.5, 0], "start_offset": [0.1, -0.2, 0.4], "start_attitude": [0.1, 0, 0]},
    ],
}


def _short():
    return with_overrides(load_scenario("paper-a-mission"), SHORT)


@pytest.fixture(scope="module")
def short_run():
    sc = _short()
    return sc, sc.run()


# ------------------------------------------------------------ references
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_time_scaled_reference_reaches_the_grasp_at_t_c_at_rest_from_any_start(seed):
    rng = np.random.default_rng(seed)
    goal = np.array([0.5, 0.0, 0.2, 0.3])
    t_c, T_d, delta = 4.0, 1.0, 0.3
    dists = []
    for _ in range(3):
        start = np.append(goal[:3] + rng.uniform(-2, 2, 3), rng.uniform(-0.5, 0.5))
        v0 = np.append(rng.uniform(-0.5, 0.5, 3), 0.0)
        ref = time_scaled_approach(start, v0, goal, t_c, T_d, delta, hold_time=0.5)
        r0, rc = ref(0.0), ref(t_c)
        np.testing.assert_allclose(r0.position, start, atol=1e-12)
        np.testing.assert_allclose(r0.velocity, v0, atol=1e-12)
        np.testing.assert_allclose(rc.position, goal, atol=1e-12)
        np.testing.assert_allclose(rc.velocity, 0.0, atol=1e-12)
        np.testing.assert_allclose(rc.acceleration, 0.0, atol=1e-12)
        ts = np.linspace(t_c - T_d, t_c, 41)
        dists.append([np.linalg.norm(ref(t).position[:3] - goal[:3]) for t in ts])
    # the docking piece: the same distance law for every start
    np.testing.assert_allclose(dists[0], dists[1], atol=1e-12)
    np.testing.assert_allclose(dists[0], dists[2], atol=1e-12)
    f, df = docking_distance(0.5)
    assert f == pytest.approx(0.5) and df < 0


@pytest.mark.parametrize("kind", ["point_to_point", "spiral"])
def test_carry_reference_is_continuous_across_its_pieces(kind):
    from cooplift.scenarios.quad_mission import _carry_reference

    ov = dict(SHORT)
    if kind == "spiral":
        ov.update({"trajectory.type": "spiral", "trajectory.radius": 0.3, "trajectory.z0": 0.8})
    sc = with_overrides(load_scenario("paper-a-mission"), ov)
    ms = sc.mission
    rest = np.array([0.0, 0.0, 0.2, 0.0])
    ref = _carry_reference(sc, rest, ms.contact_time, 0.2)
    t_g = ms.contact_time + ms.ground_hold
    t_l = t_g + ms.lift_time
    t_p = t_l + ms.carry_time
    for tb in (t_g, t_l, t_p):
        a, b = ref(tb - 1e-9), ref(tb + 1e-9)
        np.testing.assert_allclose(a.position, b.position, atol=1e-6)
        np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-6)
        np.testing.assert_allclose(a.acceleration, b.acceleration, atol=1e-5)
    end = ref(t_p + ms.put_down_time)
    np.testing.assert_allclose(end.position[2], 0.2, atol=1e-12)  # back on the ground
    np.testing.assert_allclose(end.velocity, 0.0, atol=1e-12)


def test_hermite_piece_has_the_derivatives_it_reports():
    h = HermitePose(
        [0, 0, 0, 0],
        [1, -1, 0.5, 0],
        [0, 2, 0, 0],
        [1, 2, 3, 0.4],
        [0, 0, -1, 0],
        [0.5, 0, 0, 0],
        2.0,
        t0=1.0,
    )
    for t in (1.3, 2.0, 2.7):
        e = 1e-6
        r, rp, rm = h(t), h(t + e), h(t - e)
        np.testing.assert_allclose((rp.position - rm.position) / (2 * e), r.velocity, atol=1e-6)
        np.testing.assert_allclose((rp.velocity - rm.velocity) / (2 * e), r.acceleration, atol=1e-5)
    np.testing.assert_allclose(h(1.0).velocity, [1, -1, 0.5, 0], atol=1e-12)
    np.testing.assert_allclose(h(3.0 - 1e-9).acceleration, [0.5, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(h(3.0).position, [1, 2, 3, 0.4], atol=1e-12)


def test_arrival_spread_bound_grows_with_the_tracking_error():
    a = arrival_spread_bound(0.02, 0.002, 1.5, 0.3)
    b = arrival_spread_bound(0.02, 0.005, 1.5, 0.3)
    assert 0 < a < b < math.inf
    assert arrival_spread_bound(0.02, 0.03, 1.5, 0.3) == math.inf


# ------------------------------------------------------------ maps
def _team():
    return identical_team(SET_B, cross_layout(4, 0.5))


def _free_state_near_grasp(team, rng):
    ground = GroundContact()
    xp = payload_rest_state(np.zeros(3), 0.2, team.payload, ground, team.gravity)
    xp[3:6] = rng.normal(0, 0.02, 3)
    xp[10:13] = rng.normal(0, 0.05, 3)
    x = np.zeros(12 * team.n + 13)
    x[12 * team.n :] = xp
    for k, att in enumerate(team.attachments):
        xq = np.zeros(12)
        c, s = math.cos(0.2), math.sin(0.2)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        p = xp[:3] + Rz @ np.asarray(att.position) + rng.normal(0, 0.003, 3)
        xq[[8, 10, 6]] = p
        xq[[9, 11, 7]] = rng.normal(0, 0.1, 3)
        xq[[0, 2, 4]] = rng.normal(0, 0.05, 3) + np.array([0, 0, 0.2])
        xq[[1, 3, 5]] = rng.normal(0, 0.2, 3)
        x[12 * k : 12 * k + 12] = xq
    return x


def test_attach_conserves_linear_and_angular_momentum_about_the_composite_com():
    team = _team()
    rng = np.random.default_rng(3)
    x = _free_state_near_grasp(team, rng)
    xt, info = attach_state(x, team)
    # independent sums, body by body, about the composite centre of mass
    com = xt[:3]
    L = np.zeros(3)
    H = np.zeros(3)
    for k, q in enumerate(team.quadrotors):
        p, v, R, wb = vehicle_kinematics(x[12 * k : 12 * k + 12])
        L += q.mass * v
        H += q.mass * np.cross(p - com, v) + R @ np.diag(q.inertia) @ wb
    xp = x[12 * team.n :]
    from cooplift.plants.quad_team import rotation_matrix

    Rp = rotation_matrix(xp[6:10])
    L += team.payload.mass * xp[3:6]
    H += team.payload.mass * np.cross(xp[:3] - com, xp[3:6])
    H += Rp @ np.diag(team.payload.inertia) @ xp[10:13]
    L2, H2 = team_momentum(xt, team)
    np.testing.assert_allclose(L2, L, atol=1e-12)
    np.testing.assert_allclose(H2, H, atol=1e-12)
    assert info["kinetic_energy_lost_J"] > 0  # inelastic
    assert len(info["contact_speeds_m_s"]) == 4


def test_release_is_the_reverse_map_and_conserves_momentum():
    team = _team()
    xt = team_state([0.3, -0.2, 1.0], (0.05, -0.04, 0.3), [0.4, -0.1, 0.2], [0.3, -0.2, 0.5])
    xf = release_state(xt, team)
    L, H = free_momentum(xf, team, xt[:3])
    L2, H2 = team_momentum(xt, team)
    np.testing.assert_allclose(L, L2, atol=1e-12)
    np.testing.assert_allclose(H, H2, atol=1e-12)
    back, info = attach_state(xf, team)
    np.testing.assert_allclose(back, xt, atol=1e-12)
    assert max(info["grasp_offsets_m"]) < 1e-12
    assert abs(info["kinetic_energy_lost_J"]) < 1e-12  # nothing to lose: already rigid


# ------------------------------------------------------------ ground contact
class _Hold:
    def __init__(self, w):
        self.w = w

    def update(self, t, x, ref):
        return self.w.copy()


def test_payload_at_rest_on_the_ground_stays_at_rest_with_normal_force_equal_weight():
    team = _team()
    ground = GroundContact()
    free = FreeFlight(team, ground, 0.5)
    xp = payload_rest_state([0.1, 0.2, 0.0], 0.0, team.payload, ground, team.gravity)
    x0 = np.zeros(free.n_states)
    for k in range(4):
        x0[12 * k + 6] = 2.0 + k  # hovering vehicles far above
    x0[48:] = xp
    hover = np.full(16, SET_B.hover_speed)
    res = simulate(
        free, _Hold(hover), lambda t: HoldPose([0, 0, 0])(t), x0, SimSettings(1.0, 0.005)
    )
    assert res.status.ok
    np.testing.assert_allclose(res.states[:, 48:], np.tile(xp, (len(res.time), 1)), atol=1e-10)
    np.testing.assert_allclose(
        res.extras["normal_force_N"][:, 0], team.payload.mass * 9.81, rtol=1e-9
    )


def test_grounded_team_with_the_vehicles_own_weight_as_thrust_stays_and_more_lifts_off():
    team = _team()
    ground = GroundContact()
    plant = GroundedTeam(team, ground, 0.5)
    xp = payload_rest_state([0, 0, 0], 0.0, team.payload, ground, team.gravity)
    x0 = team_state(xp[:3] + team.com_offset)
    w_own = np.full(16, SET_B.hover_speed)  # each rotor carries its vehicle only
    res = simulate(plant, _Hold(w_own), HoldPose([0, 0, 0]), x0, SimSettings(1.0, 0.005))
    np.testing.assert_allclose(res.states[-1], x0, atol=1e-9)
    np.testing.assert_allclose(
        res.extras["normal_force_N"][:, 0], team.payload.mass * 9.81, rtol=1e-8
    )
    # 10 % more thrust than the whole team's weight: the normal force reaches zero
    w_lift = np.full(16, math.sqrt(1.1 * team.mass * 9.81 / (16 * SET_B.thrust_coefficient)))
    res = simulate(plant, _Hold(w_lift), HoldPose([0, 0, 0]), x0, SimSettings(1.0, 0.005))
    nf = res.extras["normal_force_N"][:, 0]
    assert nf[-1] == 0.0 and res.states[-1, 2] > x0[2] + 0.01


# ------------------------------------------------------------ the mission
def test_vehicles_from_different_distances_touch_together(short_run):
    sc, res = short_run
    m = res.extra_metrics
    d = m["initial_distances_m"]
    assert max(d) > 2.5 * min(d)  # really different distances
    assert m["mission_status"] == "completed", m["mission_status"]
    assert all(a is not None and a <= sc.mission.contact_time for a in m["arrival_times_s"])
    assert m["arrival_time_spread_s"] <= 0.05
    assert m["arrival_time_spread_s"] <= m["arrival_spread_bound_s"] + 1e-9
    assert m["contact_speed_max_m_s"] < 0.05


def test_mission_phase_log_lift_off_and_put_down(short_run):
    sc, res = short_run
    m = res.extra_metrics
    ms = sc.mission
    assert [p["name"] for p in m["phases"]] == list(PHASES)
    for a, b in zip(m["phases"], m["phases"][1:]):
        assert a["end_s"] <= b["start_s"] + 1e-9 or a["name"] in ("attach",)
    t_c = ms.contact_time
    t_carry = t_c + ms.ground_hold + ms.lift_time
    assert t_c < m["liftoff_time_s"] <= t_carry
    assert t_carry + ms.carry_time < m["touchdown_time_s"] < ms.release_time
    assert m["normal_force_initial_N"] == pytest.approx(m["payload_weight_N"], rel=1e-9)
    # after release the payload rests where it was put down, its weight on the ground
    assert m["final_payload_height_m"] == pytest.approx(m["payload_rest_height_m"], abs=1e-3)
    assert m["final_payload_speed_m_s"] < 1e-3
    assert res.extras["normal_force_N"][-1, 0] == pytest.approx(m["payload_weight_N"], rel=0.01)
    for p in m["phases"]:
        # the short run is brisk (1 s carry and put-down): bounded, not accurate
        assert p["max_position_error_m"] is not None and p["max_position_error_m"] < 0.25
    # equal to the Python loop: tests/sim/compiled/test_compose_mission.py
    assert res.metadata["engine"] == "compiled"
    # one continuous timeline in the free layout
    assert np.all(np.diff(res.time) > 0)
    assert res.states.shape[1] == 12 * 4 + 13


def test_a_missed_grasp_is_reported_and_stops_the_run():
    sc = with_overrides(_short(), {"mission.capture_radius": 1e-6})
    res = sc.run()
    assert res.extra_metrics["mission_status"] == "grasp_missed"
    assert res.status.value == "task_failed" and res.partial and "grasp missed" in res.message
    assert res.time[-1] <= sc.mission.contact_time  # nothing after the failed grasp


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"mission.ground.stiffness": 1e6}, r"mission\.ground"),
        ({"sim.t_final": 5.0}, r"sim\.t_final"),
        ({"mission.dock_time": 2.6}, r"mission\.dock_time"),
        ({"mission.contact_time": 3.003}, r"mission\.contact_time"),
    ],
)
def test_bad_mission_input_is_one_config_error(overrides, field):
    with pytest.raises(ConfigError, match=field) as err:
        with_overrides(_short(), overrides).prepare()
    assert "\n" not in str(err.value)


def test_builtin_mission_validates():
    prep = load_scenario("paper-a-mission").prepare()
    assert prep.metadata["mode"] == "mission"


@pytest.mark.slow
def test_reproduce_paper_a_has_the_mission_case(tmp_path, monkeypatch):
    from cooplift_studies import paper_a

    monkeypatch.setattr(paper_a, "CASES", {"mission": ("paper-a-mission", SHORT, True)})
    metrics = paper_a.reproduce(tmp_path / "pa", quick=True)
    on_disk = json.loads((tmp_path / "pa" / "metrics.json").read_text())
    m = on_disk["cases"]["mission"]
    assert m == metrics["cases"]["mission"]
    assert [p["name"] for p in m["phases"]] == list(PHASES)
    assert set(m["phases"][0]) == {"name", "start_s", "end_s", "max_position_error_m"}
    for key in ("arrival_time_spread_s", "contact_speed_max_m_s", "final_payload_height_m"):
        assert isinstance(m[key], float)
    for name in ("mission_path3d.png", "mission_errors.png", "mission_rotors.png", "mission.gif"):
        assert (tmp_path / "pa" / name).stat().st_size > 0
    report = (tmp_path / "pa" / "report.md").read_text()
    assert "## Continuous mission" in report and "| carry |" in report
    assert any("same time (continuous mission)" in c["claim"] for c in on_disk["checks"])


# ------------------------------------------------------------ regression
def _summary(res) -> dict:
    m = res.extra_metrics
    return {
        "arrival_times_s": m["arrival_times_s"],
        "contact_speeds_m_s": m["contact_speeds_m_s"],
        "liftoff_time_s": m["liftoff_time_s"],
        "touchdown_time_s": m["touchdown_time_s"],
        "phase_errors_m": [p["max_position_error_m"] for p in m["phases"]],
        "final_payload_height_m": m["final_payload_height_m"],
        "payload_every_50": res.task[::50, 12:15].tolist(),
    }


def test_short_mission_matches_the_fixture(short_run):
    ref = json.loads(FIXTURE.read_text())
    got = _summary(short_run[1])
    for key in ("arrival_times_s", "liftoff_time_s", "touchdown_time_s"):
        np.testing.assert_allclose(got[key], ref[key], atol=1e-9)
    for key in (
        "contact_speeds_m_s",
        "phase_errors_m",
        "final_payload_height_m",
        "payload_every_50",
    ):
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-5, atol=1e-7)


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        FIXTURE.parent.mkdir(parents=True, exist_ok=True)
        FIXTURE.write_text(json.dumps(_summary(_short().run()), indent=1) + "\n")
        print(f"wrote {FIXTURE}")


def test_log_every_thins_only_what_a_mission_saves(tmp_path):
    full = _short().run()
    thin = with_overrides(_short(), {"sim.log_every": 5}).run()
    for key in ("status", "max_error_m", "rms_error_m", "max_input_norm", "saturated_fraction"):
        assert full.metrics[key] == thin.metrics[key], key
    np.testing.assert_array_equal(full.states, thin.states)
    save_result(thin, tmp_path / "r", plots=False, timeseries="npz")
    with np.load(tmp_path / "r" / "timeseries.npz") as z:
        t = z[next(k for k in z.files if k.startswith("t"))]
    np.testing.assert_array_equal(t, full.time[::5])
