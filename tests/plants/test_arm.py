"""Theory checks of the 3-link planar arm (SPEC §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cooplift.errors import ConfigError, InfeasibleLoadError, UnreachablePoseError
from cooplift.plants import _arm_kernels as K
from cooplift.plants.arm import ArmParams, ArmPlant, PlanarArm
from cooplift.sim import rk4_step

angles = st.floats(-math.pi, math.pi, allow_nan=False)
rates = st.floats(-3.0, 3.0, allow_nan=False)
q_strategy = st.tuples(angles, angles, angles).map(np.array)
qd_strategy = st.tuples(rates, rates, rates).map(np.array)
SETTINGS = settings(derandomize=True, deadline=None, max_examples=60)


@pytest.fixture(scope="module")
def arm() -> PlanarArm:
    return PlanarArm(ArmParams(payload=1.3))


def fd(f, x, h=1e-6):
    """Central finite-difference Jacobian of f at x (columns = d/dx_i)."""
    x = np.asarray(x, float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@SETTINGS
@given(q=q_strategy)
def test_mass_matrix_symmetric_positive_definite(arm, q):
    D = arm.mass_matrix(q)
    np.testing.assert_allclose(D, D.T, atol=0)
    assert np.linalg.eigvalsh(D).min() > 0


@SETTINGS
@given(q=q_strategy, qd=qd_strategy)
def test_mdot_minus_2c_is_skew(arm, q, qd):
    Ddot = arm.mass_matrix_derivative(q, qd)
    # the analytic derivative agrees with a finite difference along qd
    h = 1e-6
    Ddot_fd = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(Ddot, Ddot_fd, atol=1e-7)
    N = Ddot - 2.0 * arm.coriolis_matrix(q, qd)
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-10)


@SETTINGS
@given(q=q_strategy, qd=qd_strategy)
def test_coriolis_vector_from_lagrangian(arm, q, qd):
    # Euler-Lagrange: C qd = Ddot qd - 1/2 d/dq (qd' D qd), with D differentiated numerically
    h = 1e-6
    Ddot = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
    grad = fd(lambda qq: qd @ arm.mass_matrix(qq) @ qd, q)
    expected = Ddot @ qd - 0.5 * grad
    np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, expected, atol=1e-6)


@SETTINGS
@given(q=q_strategy)
def test_gravity_is_gradient_of_potential(arm, q):
    grad = fd(lambda qq: arm.energy(qq, np.zeros(3)), q)
    np.testing.assert_allclose(arm.gravity(q), grad, atol=1e-6)


@SETTINGS
@given(q=q_strategy, qd=qd_strategy)
def test_jacobian_and_jdot_match_finite_differences(arm, q, qd):
    J = arm.jacobian(q)
    np.testing.assert_allclose(J, fd(arm.forward_kinematics, q), atol=1e-7)
    h = 1e-6
    Jdot = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(arm.jacobian_dot_qd(q, qd), Jdot @ qd, atol=1e-6)


@SETTINGS
@given(q=q_strategy, elbow=st.sampled_from(["up", "down"]))
def test_fk_ik_round_trip(arm, q, elbow):
    x, y, phi = arm.forward_kinematics(q)
    if abs(math.sin(q[1])) < 1e-3:  # stretched or folded: the two branches coincide
        return
    q_ik = arm.inverse_kinematics(x, y, phi, elbow)
    np.testing.assert_allclose(arm.forward_kinematics(q_ik)[:2], [x, y], atol=1e-9)
    dphi = arm.forward_kinematics(q_ik)[2] - phi
    assert abs(math.remainder(dphi, 2 * math.pi)) < 1e-9
    # one of the two branches is the configuration we started from
    other = arm.inverse_kinematics(x, y, phi, "down" if elbow == "up" else "up")
    wrap = lambda a: np.remainder(a + math.pi, 2 * math.pi) - math.pi  # noqa: E731
    assert min(np.abs(wrap(q_ik - q)).max(), np.abs(wrap(other - q)).max()) < 1e-7


def test_ik_elbow_branches_are_up_and_down(arm):
    up = arm.inverse_kinematics(0.0, -0.2, 0.0, "up")
    down = arm.inverse_kinematics(0.0, -0.2, 0.0, "down")
    base_y = arm.params.base[1]
    l1 = arm.params.lengths[0]
    assert base_y + l1 * math.sin(up[0]) > base_y + l1 * math.sin(down[0])


def test_unreachable_pose_has_clear_error(arm):
    with pytest.raises(UnreachablePoseError, match="unreachable"):
        arm.inverse_kinematics(3.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="elbow"):
        arm.inverse_kinematics(0.0, 0.0, 0.0, "sideways")  # type: ignore[arg-type]


@SETTINGS
@given(q=q_strategy, qd=qd_strategy, u=qd_strategy)
def test_forward_and_inverse_dynamics_agree(arm, q, qd, u):
    qdd = arm.forward_dynamics(q, qd, 10.0 * u)
    np.testing.assert_allclose(arm.inverse_dynamics(q, qd, qdd), 10.0 * u, atol=1e-9)


@SETTINGS
@given(q=q_strategy, qd=qd_strategy)
def test_sdc_reproduces_the_dynamics_without_gravity_and_nonviscous_friction(arm, q, qd):
    A, B = arm.sdc(q, qd)
    u = np.array([3.0, -2.0, 1.0])
    x = np.concatenate([q, qd])
    # A x + B u equals the dynamics with G and b_nv added back to the input
    comp = u + arm.gravity(q) + arm.friction_nonviscous(qd)
    qdd = arm.forward_dynamics(q, qd, comp)
    np.testing.assert_allclose(A @ x + B @ u, np.concatenate([qd, qdd]), atol=1e-9)


def test_payload_point_mass_equals_augmented_model():
    """Folding the tip mass into link 3 equals SPEC's D' = D + m Jv'Jv, G' += m g Jv' e_y."""
    mp = 2.2
    bare = PlanarArm(ArmParams())
    loaded = PlanarArm(ArmParams(payload=mp))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 3)
        qd = rng.uniform(-2, 2, 3)
        Jv = bare.jacobian(q)[:2]
        np.testing.assert_allclose(
            loaded.mass_matrix(q), bare.mass_matrix(q) + mp * Jv.T @ Jv, atol=1e-12
        )
        np.testing.assert_allclose(
            loaded.gravity(q), bare.gravity(q) + mp * 9.81 * Jv.T @ [0.0, 1.0], atol=1e-12
        )
        jdq = bare.jacobian_dot_qd(q, qd)[:2]
        np.testing.assert_allclose(
            loaded.coriolis_matrix(q, qd) @ qd,
            bare.coriolis_matrix(q, qd) @ qd + mp * Jv.T @ jdq,
            atol=1e-10,
        )


def test_unforced_frictionless_arm_conserves_energy():
    params = ArmParams(viscous=(0, 0, 0), coulomb=(0, 0, 0), static=(0, 0, 0), payload=0.5)
    arm = PlanarArm(params)
    plant = ArmPlant(arm, saturation=False)
    x = np.array([0.4, -0.9, 0.6, 1.5, -1.0, 2.0])
    E0 = arm.energy(x[:3], x[3:])
    assert E0 > 1.0
    zero = np.zeros(3)
    h = 1e-4

    def f(t, xx):
        return plant.derivative(t, xx, zero, zero)

    drift = 0.0
    for i in range(20000):  # 2 s
        x = rk4_step(f, i * h, x, h)
        if i % 1000 == 999:
            drift = max(drift, abs(arm.energy(x[:3], x[3:]) - E0) / abs(E0))
    assert drift < 1e-6


def test_friction_model():
    arm = PlanarArm()
    p = arm.params
    assert np.all(arm.friction(np.zeros(3)) == 0)
    # far above the Stribeck speed, friction -> b_v w + b_d sign(w)
    w = np.array([2.0, -2.0, 3.0])
    expected = np.asarray(p.viscous) * w + np.asarray(p.coulomb) * np.sign(w)
    np.testing.assert_allclose(arm.friction(w), expected, rtol=1e-9)
    # just above breakaway the Stribeck term lifts friction above the Coulomb level
    w = np.array([0.03, 0.03, 0.03])  # 3 smoothing speeds, below the Stribeck speed
    got = arm.friction_nonviscous(w)
    assert np.all(got > np.asarray(p.coulomb))


def test_torque_speed_envelope():
    arm = PlanarArm()
    stall = np.asarray(arm.params.stall_torque)
    nl = np.asarray(arm.params.no_load_speed)
    lo, hi = arm.torque_limits(np.zeros(3))
    np.testing.assert_allclose(hi, stall)
    np.testing.assert_allclose(lo, -stall)
    lo, hi = arm.torque_limits(nl)
    np.testing.assert_allclose(hi, 0.0, atol=1e-12)
    np.testing.assert_allclose(lo, -2 * stall)
    applied, sat = arm.saturate(np.zeros(3), np.array([200.0, 0.0, -60.0]))
    np.testing.assert_allclose(applied, [150.0, 0.0, -50.0])
    assert sat.tolist() == [True, False, True]


def test_params_validation_names_the_field():
    with pytest.raises(ConfigError, match=r"masses\[1\]"):
        ArmParams(masses=(1.0, -2.0, 1.0))
    with pytest.raises(ConfigError, match="lengths"):
        ArmParams(lengths=(1.0, 1.0))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="payload"):
        ArmParams(payload=float("nan"))


def test_derived_quantities_follow_parameters():
    p = ArmParams(lengths=(0.6, 0.4, 0.2), masses=(2.0, 2.0, 1.0))
    assert p.com_distances == (0.3, 0.2, 0.1)
    np.testing.assert_allclose(p.centroidal_inertias, [2 * 0.36 / 12, 2 * 0.16 / 12, 0.04 / 12])
    s = p.scaled([1.1, 1.0, 1.0], [1.0, 1.5, 1.0])
    assert s.lengths[0] == pytest.approx(0.66) and s.masses[1] == pytest.approx(3.0)


def test_gravity_check_rejects_a_payload_the_motors_cannot_hold():
    arm = PlanarArm(ArmParams(payload=100.0))
    with pytest.raises(InfeasibleLoadError, match="stall torque"):
        arm.gravity_check(np.zeros(3))


@SETTINGS
@given(q=q_strategy, qd=qd_strategy)
def test_coriolis_terms_are_the_christoffel_sum_over_the_full_partials(arm, q, qd):
    # the scalar Coriolis kernel writes out the zero structure of dD/dq by hand; the
    # plain Christoffel sum over the full 3x3x3 tensor, in the same order, is the oracle
    dD = np.empty((3, 3, 3))
    K.mass_matrix_partials(arm.kernel_params, q, dD)
    assert np.all(dD[0] == 0.0) and dD[1, 1, 1] == dD[1, 1, 2] == dD[1, 2, 2] == dD[2, 2, 2] == 0.0
    np.testing.assert_array_equal(dD, dD.transpose(0, 2, 1))
    expected = np.empty((3, 3))
    for k in range(3):
        for j in range(3):
            acc = 0.0
            for i in range(3):
                acc += 0.5 * (float(dD[i, k, j]) + float(dD[j, k, i]) - float(dD[k, i, j])) * qd[i]
            expected[k, j] = acc
    np.testing.assert_array_equal(arm.coriolis_matrix(q, qd), expected)


def test_inv3_inverts_general_matrices_and_reports_singular_ones():
    rng = np.random.default_rng(3)
    out = np.empty((3, 3))
    for _ in range(50):
        a = rng.normal(size=(3, 3))
        det = K.inv3(a, out)
        assert det == pytest.approx(np.linalg.det(a), rel=1e-10)
        np.testing.assert_allclose(out @ a, np.eye(3), atol=1e-9 * np.linalg.cond(a))
    out[:] = 7.0
    assert K.inv3(np.ones((3, 3)), out) == 0.0
    assert np.all(np.isnan(out))  # marked, not a stale inverse


@SETTINGS
@given(qd=qd_strategy)
def test_friction_is_viscous_plus_nonviscous_part(qd):
    arm = PlanarArm()
    np.testing.assert_array_equal(
        arm.friction(qd), np.asarray(arm.params.viscous) * qd + arm.friction_nonviscous(qd)
    )


def test_arm_terms_are_the_separate_kernels_bit_for_bit():
    # arm_terms shares the joint trigonometry between the laws; it must not change a bit
    arm = PlanarArm(ArmParams(payload=0.7))
    p = arm.kernel_params
    rng = np.random.default_rng(5)
    states = [rng.uniform(-4, 4, 6) for _ in range(200)] + [np.zeros(6), np.r_[0.0, 0, 0, 1, -2, 0]]
    for x in states:
        q, qd = x[:3], x[3:]
        got = [np.full((3, 3), 9.0) for _ in range(5)] + [np.empty(3), np.empty(3)]
        det = K.arm_terms(p, q, qd, *got)
        D, Dinv, C, J, Jinv = (np.full((3, 3), 9.0) for _ in range(5))
        K.mass_matrix(p, q, D)
        K.inv3(D, Dinv)
        K.coriolis_matrix(p, q, qd, np.empty((3, 3, 3)), C)
        G, b, jd = np.empty(3), np.empty(3), np.empty(3)
        K.gravity(p, q, G)
        K.friction(p, qd, b)
        h = np.empty(3)
        for i in range(3):  # h = C qd + G + b, summed as the closed-chain plant did
            acc = float(G[i]) + float(b[i])
            for j in range(3):
                acc += float(C[i, j]) * float(qd[j])
            h[i] = acc
        K.jacobian(p, q, J)
        det_ref = K.inv3(J, Jinv)
        K.jacobian_dot_qd(p, q, qd, jd)
        want = [D, Dinv, C, J, Jinv, h, jd]
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g.view(np.int64), w.view(np.int64))
        assert det == det_ref
