"""cooplift.linearize / sdc_statespace / closed_loop_statespace (python-control)."""

from __future__ import annotations

import math

import numpy as np
import pytest

control = pytest.importorskip("control")

import cooplift  # noqa: E402
from cooplift.errors import ConfigError  # noqa: E402
from cooplift.linear import jacobians, signal_name  # noqa: E402
from cooplift.plants.arm import ArmParams, ArmPlant, PlanarArm  # noqa: E402
from cooplift.plants.quadrotor import Quadrotor, hover_state  # noqa: E402
from cooplift.scenarios import load_scenario, with_overrides  # noqa: E402


def plant_of(name: str, **overrides):
    sc = load_scenario(name)
    if overrides:
        sc = with_overrides(sc, overrides)
    prep = sc.prepare()
    return prep.plant, prep.x0


CASES = {
    "single arm": lambda: plant_of("single-arm-line"),
    "two arms, independent": lambda: plant_of("paper-b-independent"),
    "two arms, sharing (mode P)": lambda: plant_of("paper-b-cooperative"),
    "two arms, sharing with the lagged inertia": lambda: plant_of(
        "paper-b-cooperative", **{"plant.share_inertia": True}
    ),
    "two arms, closed chain (mode C)": lambda: plant_of(
        "paper-b-cooperative", **{"plant.mode": "closed"}
    ),
    "quadrotor team": lambda: plant_of("paper-a-grasp"),
    "quadrotor team, rigid grasp": lambda: plant_of("paper-a-point-to-point"),
    "one quadrotor": lambda: (Quadrotor(), hover_state(np.array([0.0, 0.0, 1.0]))),
}


def forward_differences(plant, x, u, h=1e-7):
    d = np.zeros(plant.n_disturbance)
    f0 = plant.derivative(0.0, x, u, d)
    A = np.empty((x.size, x.size))
    B = np.empty((x.size, u.size))
    for j in range(x.size):
        z = x.copy()
        z[j] += h
        A[:, j] = (plant.derivative(0.0, z, u, d) - f0) / h
    for j in range(u.size):
        z = u.copy()
        z[j] += h * max(1.0, abs(u[j]))
        B[:, j] = (plant.derivative(0.0, x, z, d) - f0) / (z[j] - u[j])
    return A, B


@pytest.fixture(params=sorted(CASES))
def case(request):
    plant, x0 = CASES[request.param]()
    x = np.array(x0, dtype=float)
    rng = np.random.default_rng(3)
    if hasattr(plant, "quad_positions") or isinstance(plant, Quadrotor):
        u = np.full(plant.n_inputs, 300.0) + rng.uniform(-5, 5, plant.n_inputs)
    else:
        x = x + rng.uniform(-0.05, 0.05, x.size)
        u = rng.uniform(-5, 5, plant.n_inputs)
    return request.param, plant, x, u


def test_named_statespace_for_every_plant_kind(case):
    _, plant, x, u = case
    sys = cooplift.linearize(plant, x, u)
    assert isinstance(sys, control.StateSpace)
    assert sys.nstates == plant.n_states and sys.ninputs == plant.n_inputs
    assert sys.state_labels == [signal_name(s) for s in plant.state_names]
    assert sys.input_labels == [signal_name(s) for s in plant.input_names]
    assert sys.output_labels == sys.state_labels
    np.testing.assert_array_equal(sys.C, np.eye(plant.n_states))
    task = cooplift.linearize(plant, x, u, outputs="task")
    assert task.noutputs == len(plant.task_names)


def test_A_B_equal_finite_differences(case):
    name, plant, x, u = case
    sys = cooplift.linearize(plant, x, u)
    A_fd, B_fd = forward_differences(plant, x, u)
    scale = max(1.0, np.max(np.abs(A_fd)))
    np.testing.assert_allclose(sys.A, A_fd, atol=2e-5 * scale, err_msg=name)
    np.testing.assert_allclose(sys.B, B_fd, atol=2e-5 * max(1.0, np.max(np.abs(B_fd))))


def test_linearisation_error_is_second_order(case):
    """f(x + dx, u + du) - f(x, u) - A dx - B du shrinks 4x when the step halves."""
    name, plant, x, u = case
    A, B = jacobians(plant, x, u)
    d = np.zeros(plant.n_disturbance)
    rng = np.random.default_rng(7)
    dx = rng.standard_normal(x.size)
    du = rng.standard_normal(u.size)
    f0 = plant.derivative(0.0, x, u, d)

    def residual(s):
        f1 = plant.derivative(0.0, x + s * dx, u + s * du, d)
        return np.linalg.norm(f1 - f0 - A @ (s * dx) - B @ (s * du))

    r1, r2 = residual(2e-4), residual(1e-4)
    assert 3.0 < r1 / r2 < 5.0, (name, r1, r2)


def test_sdc_form_equals_linearisation_at_an_equilibrium():
    """No gravity, no non-viscous friction, zero rates: A(x) = df/dx and B(x) = df/du."""
    params = ArmParams(gravity=0.0, coulomb=(0.0,) * 3, static=(0.0,) * 3)
    plant = ArmPlant(PlanarArm(params), saturation=False)
    x = np.array([0.3, -0.7, 0.4, 0.0, 0.0, 0.0])
    u = np.zeros(3)
    assert np.allclose(plant.derivative(0.0, x, u, np.zeros(3)), 0.0)  # an equilibrium
    lin = cooplift.linearize(plant, x, u)
    sdc = cooplift.sdc_statespace(plant, x)
    np.testing.assert_allclose(lin.A, sdc.A, atol=1e-8)
    np.testing.assert_allclose(lin.B, sdc.B, atol=1e-8)
    assert sdc.state_labels == lin.state_labels


def test_sdc_B_and_gravity_block_at_a_loaded_equilibrium():
    """With gravity, at rest under the holding torque: B = [0; D^-1] and the top of A = [0 I]."""
    plant, x0 = plant_of("single-arm-line")
    x = np.concatenate([x0[:3], np.zeros(3)])
    u = plant.arm.gravity(x[:3])  # friction(0) = 0: the holding torque is G(q)
    assert np.allclose(plant.derivative(0.0, x, u, np.zeros(3)), 0.0, atol=1e-9)
    lin = cooplift.linearize(plant, x, u)
    sdc = cooplift.sdc_statespace(plant, x)
    np.testing.assert_allclose(lin.B, sdc.B, atol=1e-8)
    np.testing.assert_allclose(lin.A[:3], sdc.A[:3], atol=1e-8)
    # the lower-left block is -D^-1 dG/dq, which the SDC form leaves to the compensation
    Dinv = np.linalg.inv(plant.arm.mass_matrix(x[:3]))
    h = 1e-6
    dG = np.column_stack(
        [
            (plant.arm.gravity(x[:3] + h * e) - plant.arm.gravity(x[:3] - h * e)) / (2 * h)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(lin.A[3:, :3], -Dinv @ dG, rtol=1e-6, atol=1e-6)


def test_dual_arm_sdc_is_block_diagonal_of_the_arms():
    plant, x0 = plant_of("paper-b-independent")
    A, B = plant.sdc(x0)
    AL, BL = plant.model.arms[0].sdc(x0[0:3], x0[6:9])
    left = [0, 1, 2, 6, 7, 8]
    np.testing.assert_array_equal(A[np.ix_(left, left)], AL)
    np.testing.assert_array_equal(B[left, 0:3], BL)
    assert not np.any(A[np.ix_(left, [3, 4, 5, 9, 10, 11])])


def test_analytic_jacobians_are_used_when_the_plant_has_them():
    class Pendulum:
        n_states, n_inputs, n_disturbance = 2, 1, 0
        state_names = ("theta [rad]", "omega [rad/s]")
        input_names = ("tau [N m]",)
        task_names = ("theta [rad]",)
        calls = 0

        def derivative(self, t, x, u, d):
            return np.array([x[1], -9.81 * math.sin(x[0]) - 0.1 * x[1] + u[0]])

        def jacobians(self, t, x, u, d):
            Pendulum.calls += 1
            return np.array([[0.0, 1.0], [-9.81 * math.cos(x[0]), -0.1]]), np.array([[0.0], [1.0]])

        def task_output(self, x):
            return x[:1]

    p = Pendulum()
    sys = cooplift.linearize(p, [0.2, 0.0], [9.81 * math.sin(0.2)])
    assert Pendulum.calls == 1
    A_fd, B_fd = forward_differences(p, np.array([0.2, 0.0]), np.array([9.81 * math.sin(0.2)]))
    np.testing.assert_allclose(sys.A, A_fd, atol=1e-6)
    np.testing.assert_allclose(sys.B, B_fd, atol=1e-6)
    # the hanging pendulum's poles: s^2 + 0.1 s + 9.81 cos(0.2)
    poles = np.sort_complex(sys.poles())
    expect = np.sort_complex(np.roots([1.0, 0.1, 9.81 * math.cos(0.2)]))
    np.testing.assert_allclose(poles, expect, rtol=1e-12)
    with pytest.raises(ConfigError, match="SDC form"):
        cooplift.sdc_statespace(p, [0.0, 0.0])


def test_bad_points_are_one_line_errors():
    plant, x0 = plant_of("single-arm-line")
    with pytest.raises(ConfigError, match="x"):
        cooplift.linearize(plant, x0[:3], np.zeros(3))
    with pytest.raises(ConfigError, match="u"):
        cooplift.linearize(plant, x0, [np.nan, 0.0, 0.0])
    with pytest.raises(ConfigError, match="outputs"):
        cooplift.linearize(plant, x0, np.zeros(3), outputs="joints")


def test_closed_loop_of_the_single_arm_is_stable_about_its_reference():
    sc = load_scenario("single-arm-line")
    cl = cooplift.closed_loop_statespace(sc, t=1.0)
    assert cl.nstates == 6 and cl.input_labels[0] == "w_u1"
    assert np.all(cl.poles().real < 0), cl.poles()
    # its input is a disturbance on the applied input: B is the plant's
    prep = sc.prepare()
    ref = prep.trajectory(1.0)
    x = np.concatenate([ref.position, ref.velocity])
    u = prep.plant.actuate(x, prep.controller.update(1.0, x, ref))[0]
    _, B = jacobians(prep.plant, x, u)
    np.testing.assert_allclose(cl.B, B, atol=1e-6)


def test_closed_loop_for_teams_and_two_arms():
    for name in ("paper-b-cooperative", "paper-a-grasp"):
        cl = cooplift.closed_loop_statespace(load_scenario(name), t=0.0)
        assert np.all(np.isfinite(cl.A))


# ------------------------------------------------------------ zero-step limit
def zero_step_limit(fun, z, h0, side=None):
    """Oracle: differences at steps h0 2^-k (k < 8) fitted by a quintic in h, at h = 0.

    Central differences, or one-sided ones towards ``side[j] = +-1`` (from a point close to a
    kink, away from it, so that the steps stay long and the rounding small).  Independent of
    cooplift's differentiator (a least-squares fit in every power of h, so a ``w |w|`` term at
    the point, whose central difference is linear in h, is extrapolated too).
    """
    from numpy.polynomial import polynomial as P

    f0 = np.asarray(fun(z), float)
    J = np.empty((f0.size, z.size))
    for j in range(z.size):
        hs = h0[j] * 2.0 ** -np.arange(8)
        cols = []
        for h in hs:
            zp, zm = z.copy(), z.copy()
            if side is not None and side[j]:
                zp[j] += side[j] * h
            else:
                zp[j] += h
                zm[j] -= h
            cols.append((np.asarray(fun(zp), float) - np.asarray(fun(zm), float)) / (zp[j] - zm[j]))
        J[:, j] = P.polyfit(hs, np.array(cols), 5)[0]
    return J


def _arm_rates(plant):
    if isinstance(plant, ArmPlant):
        return slice(3, 6)
    if getattr(plant, "n_states", 0) == 12 and hasattr(plant, "model"):
        return slice(6, 12)
    return None


def _points(name):
    """(label, plant, x, u): at rest and in motion, and for arms at micro rad/s."""
    plant, x0 = CASES[name]()
    x0 = np.array(x0, dtype=float)
    rng = np.random.default_rng(11)
    rates = _arm_rates(plant)
    out = []
    if rates is None:  # quadrotors: hover rotor speeds about the start (at rest)
        u = np.full(plant.n_inputs, 300.0) + rng.uniform(-5, 5, plant.n_inputs)
        out.append(("at rest", plant, x0, u))
        moving = x0.copy()
        for i, s in enumerate(plant.state_names):  # velocities and body rates
            if s.endswith("/s]"):
                moving[i] += rng.uniform(-0.8, 0.8)
        assert np.any(moving != x0)
        out.append(("in motion", plant, moving, u))
        return out
    u = rng.uniform(-5, 5, plant.n_inputs)
    rest = x0.copy()
    rest[rates] = 0.0
    out.append(("at rest", plant, rest, u))
    moving = rest.copy()
    moving[rates] = rng.uniform(-0.8, 0.8, moving[rates].size)
    out.append(("in motion", plant, moving, u))
    micro = rest.copy()
    micro[rates] = rng.uniform(-5e-6, 5e-6, micro[rates].size)
    out.append(("micro rad/s", plant, micro, u))
    return out


def _zero_step_error(plant, x, u) -> tuple[float, float]:
    """Largest error of linearize's A and B against the oracle, relative to max(1, max |.|)."""
    d = np.zeros(plant.n_disturbance)
    sys = cooplift.linearize(plant, x, u)
    # steps that never straddle a joint rate's zero (the friction's kink there): one-sided,
    # away from zero, for a component within 4e-3 of it
    side = np.where((x != 0.0) & (np.abs(x) < 4e-3), np.sign(x), 0.0)
    h0 = np.array([2e-3 * max(1.0, abs(v)) for v in x])
    A = zero_step_limit(lambda z: plant.derivative(0.0, z, u, d), x, h0, side)
    B = zero_step_limit(
        lambda z: plant.derivative(0.0, x, z, d), u, np.array([2e-3 * max(1.0, abs(v)) for v in u])
    )
    return tuple(
        float(np.max(np.abs(got - want)) / max(1.0, np.max(np.abs(want))))
        for got, want in ((sys.A, A), (sys.B, B))
    )


@pytest.mark.parametrize("name", sorted(CASES))
def test_linearize_is_the_zero_step_limit(name):
    """A and B agree with the extrapolated zero-step limit to 1e-8, at rest and in motion."""
    for label, plant, x, u in _points(name):
        err_a, err_b = _zero_step_error(plant, x, u)
        assert err_a < 1e-8 and err_b < 1e-8, (name, label, err_a, err_b)


def test_the_old_fixed_step_misses_the_friction_slope_at_rest():
    """The issue's case: a step of eps^(1/3) straddles the friction's curvature about rest."""
    plant, x0 = plant_of("single-arm-line")
    x = np.concatenate([x0[:3], np.zeros(3)])
    u = plant.arm.gravity(x[:3])
    d = np.zeros(3)
    exact = jacobians(plant, x, u)[0]
    fixed = jacobians(plant, x, u, step=np.finfo(float).eps ** (1 / 3))[0]
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(fixed - exact)) / scale > 1e-6  # what the default step gave
    oracle = zero_step_limit(lambda z: plant.derivative(0.0, z, u, d), x, np.full(6, 2e-3))
    assert np.max(np.abs(exact - oracle)) / scale < 1e-10


def test_friction_slope_is_the_derivative_of_the_friction():
    from cooplift.plants.arm import friction_nonviscous_slope

    arm = PlanarArm()
    p = arm.kernel_params
    for w in (0.0, 1e-7, -3e-6, 4e-3, -0.05, 0.3, 2.0):
        qd = np.full(3, w)
        side = np.full(3, np.sign(w) if 0.0 < abs(w) < 4e-3 else 0.0)
        want = np.diag(zero_step_limit(arm.friction_nonviscous, qd, np.full(3, 2e-3), side))
        got = friction_nonviscous_slope(p, qd)
        peak = np.asarray(p[21:24]) / p[25]  # the slope at rest, its largest
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * peak.max(), err_msg=str(w))
        np.testing.assert_allclose(arm.friction_slope(qd), got + np.asarray(arm.params.viscous))
    # continuous through rest, where it is b_s / eps_s
    np.testing.assert_allclose(
        friction_nonviscous_slope(p, np.zeros(3)), np.asarray(p[21:24]) / p[25], rtol=1e-15
    )


def test_zero_step_limit_refuses_a_jump():
    from cooplift._numdiff import jacobian

    J, err = jacobian(lambda z: np.array([z[0] * abs(z[0]), math.sin(z[1])]), np.array([0.0, 0.3]))
    np.testing.assert_allclose(J, [[0.0, 0.0], [0.0, math.cos(0.3)]], atol=1e-12)
    assert np.all(err < 1e-9)
    with pytest.raises(ConfigError, match="does not converge"):
        jacobian(lambda z: np.array([1.0 if z[0] > 0 else 0.0]), np.array([0.0]))
