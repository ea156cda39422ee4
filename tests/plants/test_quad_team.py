"""Quadrotor and rigid-team models: checks from mechanics, not from stored numbers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cooplift.errors import ConfigError
from cooplift.plants.quad_team import (
    Attachment,
    Payload,
    QuadTeam,
    TeamParams,
    cross_layout,
    cross_payload,
    euler_from_quaternion,
    euler_rate_matrix,
    measure_quadrotor,
    quaternion_from_euler,
    rotation_matrix,
    structure_from_measurement,
    team_euler_state,
    team_state,
)
from cooplift.plants.quadrotor import (
    SET_B,
    VARIANT_Z,
    Quadrotor,
    euler_derivative,
    hover_state,
    motor_available_torque,
)
from cooplift.sim import rk4_step


def _team(n=4, payload=None, quad=SET_B, radius=0.5):
    return TeamParams((quad,) * n, cross_layout(n, radius), payload or cross_payload())


def test_gamma_matches_the_explicit_rotor_speed_formulas():
    p = SET_B
    F, tp, tt, ts = 5.0, 0.01, -0.02, 0.003
    kT, kD, l = p.thrust_coefficient, p.drag_coefficient, p.arm_length
    w2 = np.linalg.solve(p.gamma, [F, tp, tt, ts])
    expected = [
        F / (4 * kT) - tt / (2 * l * kT) + ts / (4 * kD),
        F / (4 * kT) + tp / (2 * l * kT) - ts / (4 * kD),
        F / (4 * kT) + tt / (2 * l * kT) + ts / (4 * kD),
        F / (4 * kT) - tp / (2 * l * kT) - ts / (4 * kD),
    ]
    np.testing.assert_allclose(w2, expected, rtol=1e-12)


def test_speed_limit_is_where_drag_torque_meets_the_motor_envelope():
    p = SET_B
    w = p.omega_max
    assert p.drag_coefficient * w**2 == pytest.approx(
        float(motor_available_torque(w, p)), rel=1e-12
    )
    assert 420 < w < 426  # SPEC §8: about 423 rad/s for set B
    assert p.hover_speed == pytest.approx(200, rel=0.01)  # SPEC §1: about 200 rad/s
    limited = dataclasses.replace(p, rotor_speed_limit=300.0)
    assert limited.omega_max == 300.0


def test_single_quadrotor_hovers_at_hover_speed():
    p = SET_B
    x = hover_state([0.3, -0.2, 1.0], yaw=0.4)
    xd = euler_derivative(0.0, x, np.full(4, p.hover_speed), np.zeros(3), p)
    np.testing.assert_allclose(xd, 0.0, atol=1e-12)


def test_euler_coefficients_read_off_the_sdc_kernel_are_the_spec_closed_forms():
    p = VARIANT_Z
    Ix, Iy, Iz = p.inertia
    Kfa, Jr = p.angular_drag, p.rotor_inertia
    expected = {
        "a1": (Iy - Iz) / Ix,
        "a2": -Kfa[0] / Ix,
        "a3": Jr / Ix,
        "a4": (Iz - Ix) / Iy,
        "a5": -Kfa[1] / Iy,
        "a6": -Jr / Iy,
        "a7": (Ix - Iy) / Iz,
        "a8": -Kfa[2] / Iz,
    }
    got = p.euler_coefficients
    assert got.keys() == expected.keys()
    for k, v in expected.items():
        assert got[k] == pytest.approx(v, rel=1e-15, abs=1e-300), k


def test_single_quadrotor_rotational_rows_are_its_sdc_form():
    """The plant's angular accelerations are ``A_r(x) x + B_r tau`` with the vehicle's
    own ``Omega_bar``, written out from SPEC §1 here (drag ``-K_fa w |w| / I``)."""
    p = SET_B
    rng = np.random.default_rng(5)
    Ix, Iy, Iz = p.inertia
    Kfa, Jr = p.angular_drag, p.rotor_inertia
    for _ in range(5):
        x = rng.normal(size=12)
        om = rng.uniform(150, 250, 4)
        ob = om[0] - om[1] + om[2] - om[3]
        _, tp, tt, ts = p.gamma @ om**2
        dph, dth, dps = x[1], x[3], x[5]
        spec = [
            (Iy - Iz) / Ix * dth * dps
            - Kfa[0] / Ix * dph * abs(dph)
            + Jr / Ix * ob * dth
            + tp / Ix,
            (Iz - Ix) / Iy * dph * dps
            - Kfa[1] / Iy * dth * abs(dth)
            - Jr / Iy * ob * dph
            + tt / Iy,
            (Ix - Iy) / Iz * dph * dth - Kfa[2] / Iz * dps * abs(dps) + ts / Iz,
        ]
        xd = euler_derivative(0.0, x, om, np.zeros(3), p)
        np.testing.assert_allclose(xd[[1, 3, 5]], spec, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(xd[[0, 2, 4]], x[[1, 3, 5]])
        A, B = p.euler_sdc(x[:6], ob)
        np.testing.assert_allclose(A @ x[:6] + B @ [tp, tt, ts], xd[:6], rtol=1e-13, atol=1e-13)


def test_actuator_clips_to_zero_and_the_speed_limit():
    plant = Quadrotor(SET_B)
    u, sat = plant.actuate(np.zeros(12), np.array([-10.0, 100.0, 1e4, 200.0]))
    np.testing.assert_allclose(u, [0.0, 100.0, SET_B.omega_max, 200.0])
    assert sat.tolist() == [True, False, True, False]


def test_one_vehicle_team_matches_the_euler_model_at_level_attitude():
    q = dataclasses.replace(SET_B, angular_drag=(0.0, 0.0, 0.0))
    tp = TeamParams((q,), (Attachment((0.0, 0.0, 0.0)),), Payload(0.0, (0.0, 0.0, 0.0), (0, 0, 0)))
    team = QuadTeam(tp)
    rng = np.random.default_rng(3)
    for _ in range(5):
        omega = rng.uniform(150, 250, 4)
        wind = rng.normal(size=3)
        v = rng.normal(size=3)
        x_team = team_state([0.1, 0.2, 1.0], (0.0, 0.0, 0.3), v)
        xe = hover_state([0.1, 0.2, 1.0], 0.3)
        xe[[9, 11, 7]] = v
        d_team = team.derivative(0.0, x_team, omega, wind)
        d_eul = euler_derivative(0.0, xe, omega, wind, q)
        np.testing.assert_allclose(d_team[3:6], d_eul[[9, 11, 7]], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(d_team[10:13], d_eul[[1, 3, 5]], rtol=1e-12, atol=1e-12)


def test_tilted_thrust_direction_agrees_between_models():
    q = SET_B
    tp = TeamParams((q,), (Attachment((0.0, 0.0, 0.0)),), Payload(0.0, (0.0, 0.0, 0.0), (0, 0, 0)))
    team = QuadTeam(tp)
    eul = (0.2, -0.3, 0.7)
    omega = np.full(4, 220.0)
    xe = hover_state([0, 0, 0], eul[2])
    xe[0], xe[2] = eul[0], eul[1]
    d_team = team.derivative(0.0, team_state([0, 0, 0], eul), omega, np.zeros(3))
    d_eul = euler_derivative(0.0, xe, omega, np.zeros(3), q)
    np.testing.assert_allclose(d_team[3:6], d_eul[[9, 11, 7]], rtol=1e-12, atol=1e-12)


def test_rotor_gyroscopic_term_conserves_total_angular_momentum():
    """No thrust moments, no drag: body plus rotor angular momentum is conserved in
    the world frame.  This fixes the sign of the gyroscopic term against Gamma."""
    q = dataclasses.replace(
        SET_B,
        angular_drag=(0.0, 0.0, 0.0),
        drag_coefficient=1e-30,
        rotor_speed_limit=1e3,
        translational_drag=(0.0, 0.0, 0.0),
    )
    tp = TeamParams((q,), (Attachment((0.0, 0.0, 0.0)),), Payload(0.0, (0.0, 0.0, 0.0), (0, 0, 0)))
    team = QuadTeam(tp)
    omega = np.array([260.0, 180.0, 260.0, 180.0])  # w1 = w3, w2 = w4: no thrust moments
    ob = omega[0] - omega[1] + omega[2] - omega[3]
    x = team_state([0, 0, 0], (0.1, -0.2, 0.3), body_rates=(1.0, -0.5, 0.2))
    I = tp.inertia

    def H(x):
        h_rotor = -q.rotor_inertia * ob * np.array([0.0, 0.0, 1.0])
        return rotation_matrix(x[6:10]) @ (I @ x[10:13] + h_rotor)

    H0 = H(x)
    for _ in range(2000):
        x = rk4_step(lambda t, s: team.derivative(t, s, omega, np.zeros(3)), 0.0, x, 5e-4)
    np.testing.assert_allclose(H(x), H0, atol=1e-9 * np.linalg.norm(H0) + 1e-12)
    # and the gyroscopic torque is not negligible in this test
    assert abs(q.rotor_inertia * ob * 1.0) > 1e-3 * np.linalg.norm(I @ np.array([1.0, -0.5, 0.2]))


def _point_mass_inertia(tp: TeamParams) -> np.ndarray:
    """Inertia from six point masses per body (no parallel-axis formula involved)."""
    pts, ms = [], []

    def body(center, R, mass, principal):
        if mass == 0:
            return
        # six masses m/6 at +-a_i along the principal axes reproduce diag(principal):
        # I_x = (m/3)(a_y^2 + a_z^2) etc.  Solve for a_i^2.
        Ix, Iy, Iz = principal
        s = 3.0 / mass
        a2 = np.array([(Iy + Iz - Ix), (Ix + Iz - Iy), (Ix + Iy - Iz)]) * s / 2.0
        a = np.sqrt(np.maximum(a2, 0.0))
        for i in range(3):
            for sign in (1, -1):
                d = np.zeros(3)
                d[i] = sign * a[i]
                pts.append(center + R @ d)
                ms.append(mass / 6.0)

    body(np.zeros(3), np.eye(3), tp.payload.mass, tp.payload.inertia)
    for qp, att in zip(tp.quadrotors, tp.attachments):
        c, s = math.cos(att.yaw), math.sin(att.yaw)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        body(np.asarray(att.position, float), Rz, qp.mass, qp.inertia)
    P, M = np.array(pts), np.array(ms)
    com = M @ P / M.sum()
    r = P - com
    return sum(m * (float(v @ v) * np.eye(3) - np.outer(v, v)) for m, v in zip(M, r))


@pytest.mark.parametrize(
    "atts",
    [
        cross_layout(4),
        cross_layout(3, 0.6, yaw=0.3),
        (
            Attachment((0.7, 0.1, 0.05), 0.4),
            Attachment((-0.2, 0.5, 0.0), -1.0),
            Attachment((-0.3, -0.6, -0.1), 2.0),
        ),
    ],
)
def test_composite_inertia_matches_a_direct_point_mass_sum(atts):
    # set B's I_z exceeds I_x + I_y by 1e-6 kg m^2 (not realisable by any mass
    # distribution), so the point-mass model uses a physically valid I_z.
    quad = dataclasses.replace(SET_B, inertia=(3.8278e-3, 3.8278e-3, 7.0e-3))
    tp = TeamParams((quad,) * len(atts), tuple(atts), cross_payload(0.8, 0.5))
    np.testing.assert_allclose(tp.inertia, _point_mass_inertia(tp), rtol=1e-10, atol=1e-14)
    assert tp.mass == pytest.approx(0.8 + len(atts) * quad.mass)


def test_cross_inertia_closed_form():
    tp = _team()
    m, mq, L = 0.5, SET_B.mass, 0.5
    Ixx = m * L**2 / 6 + 4 * SET_B.Ix + 2 * mq * L**2
    Izz = m * L**2 / 3 + 4 * SET_B.Iz + 4 * mq * L**2
    np.testing.assert_allclose(np.diag(tp.inertia), [Ixx, Ixx, Izz], rtol=1e-12)


def test_hover_speeds_hold_the_team_still():
    tp = _team()
    plant = QuadTeam(tp)
    w = math.sqrt(tp.mass * tp.gravity / (4 * tp.n * SET_B.thrust_coefficient))
    xd = plant.derivative(0.0, team_state([0, 0, 1]), np.full(16, w), np.zeros(3))
    np.testing.assert_allclose(xd, 0.0, atol=1e-12)


def test_quaternion_euler_roundtrip_and_rate_matrix():
    rng = np.random.default_rng(0)
    for _ in range(20):
        e = rng.uniform([-1.2, -1.2, -3], [1.2, 1.2, 3])
        np.testing.assert_allclose(euler_from_quaternion(quaternion_from_euler(*e)), e, atol=1e-12)
    # E maps body rates to Euler rates: check against a finite difference of R
    e = np.array([0.3, -0.4, 1.0])
    w = np.array([0.5, -0.2, 0.8])
    R = rotation_matrix(quaternion_from_euler(*e))
    h = 1e-6
    R2 = R @ (np.eye(3) + h * np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]))
    phi2 = math.atan2(R2[2, 1], R2[2, 2])
    th2 = -math.asin(R2[2, 0])
    psi2 = math.atan2(R2[1, 0], R2[0, 0])
    np.testing.assert_allclose(
        (np.array([phi2, th2, psi2]) - e) / h, euler_rate_matrix(*e[:2]) @ w, rtol=1e-4
    )


def test_each_quadrotor_reconstructs_the_structure_state_exactly():
    tp = TeamParams((SET_B,) * 3, cross_layout(3, 0.6, yaw=0.5), cross_payload())
    x = team_state([0.3, -1.0, 2.0], (0.2, -0.1, 0.7), (0.4, 0.1, -0.3), (0.3, -0.2, 0.5))
    z = team_euler_state(x)
    for r, yaw in zip(tp.positions, tp.yaws):
        meas = measure_quadrotor(x, r, yaw)
        np.testing.assert_allclose(structure_from_measurement(*meas, r, yaw), z, atol=1e-12)


def test_coincident_attachments_are_rejected_naming_the_field():
    atts = (*cross_layout(4)[:2], Attachment((0.0, 0.5, 0.0)), cross_layout(4)[3])
    with pytest.raises(ConfigError, match=r"quadrotors\[2\]\.position"):
        TeamParams((SET_B,) * 4, atts, cross_payload())


def test_a_payload_heavier_than_full_thrust_is_rejected():
    lift = 4 * SET_B.max_thrust / 9.81 - 4 * SET_B.mass
    TeamParams((SET_B,) * 4, cross_layout(4), cross_payload(0.95 * lift))
    with pytest.raises(ConfigError, match=r"payload\.mass") as err:
        TeamParams((SET_B,) * 4, cross_layout(4), cross_payload(1.01 * lift))
    assert "\n" not in str(err.value)


def test_bad_quadrotor_parameter_names_the_field():
    with pytest.raises(ConfigError, match=r"quadrotor\.mass"):
        dataclasses.replace(SET_B, mass=-1.0)


def test_variant_z_differs_where_the_spec_says():
    assert VARIANT_Z.mass == 0.4 and VARIANT_Z.arm_length == 0.205
    assert VARIANT_Z.inertia[2] == 7.1345e-3 and VARIANT_Z.translational_drag == (
        0.032,
        0.032,
        0.048,
    )
    assert VARIANT_Z.thrust_coefficient == SET_B.thrust_coefficient


def test_every_paper_a_plant_and_controller_passes_the_conformance_check():
    from cooplift.controllers.quad_lqr import CentralisedLQR
    from cooplift.controllers.quad_sdre import (
        DecentralisedTeamController,
        EulerModel,
        QuadrotorController,
        SwarmController,
    )
    from cooplift.controllers.rosmc import ROSMCLaw
    from cooplift.plants.quadrotor import QuadSwarm
    from cooplift.sim import check_components
    from cooplift.trajectories.spatial import HoldPose, Spiral, Stacked

    tp = _team()
    model = EulerModel.from_team(tp)
    x_team = team_state([1.0, 0.0, 1.0])
    check_components(
        QuadTeam(tp), DecentralisedTeamController(tp, lambda: ROSMCLaw(model)), Spiral(), x_team
    )
    check_components(QuadTeam(tp), CentralisedLQR(tp), Spiral(), x_team)
    qm = EulerModel.from_quadrotor(SET_B)
    x1 = hover_state([0, 0, 1])
    check_components(
        Quadrotor(SET_B), QuadrotorController(SET_B, ROSMCLaw(qm)), HoldPose([0, 0, 1, 0]), x1
    )
    swarm = QuadSwarm((SET_B, SET_B))
    ctrl = SwarmController([QuadrotorController(SET_B, ROSMCLaw(qm)) for _ in range(2)])
    check_components(
        swarm,
        ctrl,
        Stacked([HoldPose([0, 0, 1, 0]), HoldPose([1, 0, 1, 0])]),
        np.concatenate([x1, hover_state([1, 0, 1])]),
    )
