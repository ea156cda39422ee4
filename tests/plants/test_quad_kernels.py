"""The quadrotor kernels compile for complex states: exact Jacobians by a complex step.

The plants' ``jacobians`` (one quadrotor, the separate vehicles, the rigid team) call
the compiled dynamics with complex128 arrays.  Checked here: the real part of a complex
call is the real kernel's result bit for bit (the generic helpers change nothing for
reals), the Jacobians agree with an independent method (central differences
extrapolated to the zero step, :func:`cooplift._numdiff.jacobian`), the rotational
drag's ``|rate| rate`` is differentiated as ``2 |rate|`` (also at rest), and
``cooplift.linear.jacobians`` returns the plant's own.
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift import linear
from cooplift._numdiff import jacobian
from cooplift.plants import _quad_kernels as QK
from cooplift.plants.quadrotor import Quadrotor, _euler_constants, hover_state
from cooplift.scenarios import load_scenario


def _plant(name: str):
    if name == "one quadrotor":
        return Quadrotor(), hover_state(np.array([0.0, 0.0, 1.0]))
    prep = load_scenario(name).prepare()
    return prep.plant, np.array(prep.x0, dtype=float)


NAMES = ("one quadrotor", "paper-a-grasp", "paper-a-point-to-point")


def _points(plant, x0):
    """(label, x, u): at rest, in motion, and with rates a micro rad/s off zero."""
    rng = np.random.default_rng(5)
    u = np.full(plant.n_inputs, 300.0) + rng.uniform(-5, 5, plant.n_inputs)
    rates = np.array([s.endswith("/s]") for s in plant.state_names])
    moving = x0.copy()
    moving[rates] += rng.uniform(-0.8, 0.8, int(rates.sum()))
    micro = x0.copy()
    micro[rates] += rng.uniform(-1e-6, 1e-6, int(rates.sum()))
    return [("at rest", x0, u), ("in motion", moving, u), ("micro", micro, u)]


@pytest.mark.parametrize("name", NAMES)
def test_complex_step_equals_the_zero_step_limit(name):
    plant, x0 = _plant(name)
    d = np.array([0.5, -0.3, 0.1])  # wind: the drag's airspeed is not the velocity
    for label, x, u in _points(plant, x0):
        A, B = plant.jacobians(0.0, x, u, d)
        assert A.shape == (plant.n_states, plant.n_states)
        assert B.shape == (plant.n_states, plant.n_inputs)
        A_fd = jacobian(lambda z: plant.derivative(0.0, z, u, d), x)[0]  # noqa: B023
        B_fd = jacobian(lambda z: plant.derivative(0.0, x, z, d), u)[0]  # noqa: B023
        for got, want in ((A, A_fd), (B, B_fd)):
            err = np.max(np.abs(got - want)) / max(1.0, np.max(np.abs(want)))
            assert err < 1e-8, (name, label, err)
        A2, B2 = linear.jacobians(plant, x, u, d)
        assert np.array_equal(A, A2) and np.array_equal(B, B2)


def test_the_complex_kernels_real_part_is_the_real_kernel():
    q = Quadrotor()
    rng = np.random.default_rng(2)
    consts = _euler_constants(q.params)
    for _ in range(5):
        x = rng.uniform(-0.5, 0.5, 12)
        om = rng.uniform(250, 350, 4)
        wind = rng.uniform(-1, 1, 3)
        xd = np.empty(12, complex)
        QK.euler_derivative(
            x.astype(complex),
            om.astype(complex),
            wind.astype(complex),
            xd,
            *consts[:-2],
            np.empty((6, 6), complex),
            np.empty((6, 3), complex),
        )
        want = np.empty(12)
        QK.euler_derivative(x, om, wind, want, *consts)
        assert np.array_equal(xd.real, want)
        assert np.all(xd.imag == 0.0)


def test_rotational_drag_is_differentiated_as_twice_its_rate():
    """xdot[1] = -K_fa,x / I_x |dphi| dphi + ...: d/d dphi = -2 K_fa,x / I_x |dphi| exactly,
    0 at rest (where |.| has no derivative but |.| . has)."""
    q = Quadrotor()
    Ix = q.params.Ix
    ka = q.params.angular_drag[0]
    u = np.full(4, q.params.hover_speed)
    for rate in (0.0, 0.3, -0.7, 2e-9):
        x = hover_state(np.zeros(3))
        x[1] = rate
        A, _ = q.jacobians(0.0, x, u, np.zeros(3))
        np.testing.assert_allclose(A[1, 1], -2.0 * ka / Ix * abs(rate), rtol=1e-14, atol=0.0)


def test_the_grounded_team_in_the_air_has_the_teams_jacobians():
    """Off the ground the contact adds nothing: the grounded team's extrapolated
    differences equal the rigid team's complex step."""
    from cooplift.plants.quad_mission import GroundContact, GroundedTeam

    team, x0 = _plant("paper-a-point-to-point")
    grounded = GroundedTeam(team.params, GroundContact(), 0.5)
    x = x0.copy()
    x[2] += 5.0  # well above the ground
    x[10:13] = [0.2, -0.1, 0.3]
    u = np.full(team.n_inputs, 305.0)
    d = np.zeros(3)
    assert grounded.normal_force(x) == 0.0
    A, B = team.jacobians(0.0, x, u, d)
    A_g, B_g = grounded.jacobians(0.0, x, u, d)
    np.testing.assert_allclose(A_g, A, rtol=0, atol=1e-8 * max(1.0, np.max(np.abs(A))))
    np.testing.assert_allclose(B_g, B, rtol=0, atol=1e-8 * max(1.0, np.max(np.abs(B))))
