"""The SDRE tracking controller: theory checks and a closed loop along Paper B's line."""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.controllers.sdre import ArmCompensation, SDRETracking, check_weight
from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams, ArmPlant, PlanarArm
from cooplift.protocols import Reference
from cooplift.scenarios import load_scenario, with_overrides


def _controller(arm: PlanarArm, Q, R) -> SDRETracking:
    return SDRETracking(
        lambda x: arm.sdc(x[:3], x[3:]),
        Q,
        R,
        compensation=ArmCompensation(arm),
        blocks=[(list(range(6)), list(range(3)))],
    )


def test_sdre_gain_at_equilibrium_equals_lqr_gain_of_the_linearisation():
    """At rest with u_add cancelling gravity, the SDC A equals the true linearisation."""
    control = pytest.importorskip("control")
    arm = PlanarArm(ArmParams(payload=1.0))
    plant = ArmPlant(arm, saturation=False)
    Q = np.diag([5e4] * 3 + [0.0] * 3)
    R = np.diag([1e-3, 1e-3, 1e-2])
    ctrl = _controller(arm, Q, R)
    q_eq = np.array([0.3, -1.1, 0.7])
    x_eq = np.concatenate([q_eq, np.zeros(3)])
    comp = ArmCompensation(arm)
    ref = Reference(q_eq, np.zeros(3), np.zeros(3))

    def f(x, v):  # compensated closed-loop vector field, input v on top of u_add
        return plant.derivative(0.0, x, comp(0.0, x, ref) + v, np.zeros(3))

    h = 1e-6
    A_lin = np.column_stack(
        [(f(x_eq + h * e, np.zeros(3)) - f(x_eq - h * e, np.zeros(3))) / (2 * h) for e in np.eye(6)]
    )
    B_lin = np.column_stack([(f(x_eq, h * e) - f(x_eq, -h * e)) / (2 * h) for e in np.eye(3)])
    K_lqr, _, _ = control.lqr(A_lin, B_lin, Q, R)
    K_sdre = ctrl.gain(x_eq)
    np.testing.assert_allclose(K_sdre, K_lqr, rtol=1e-6, atol=1e-6 * np.abs(K_lqr).max())


def test_weights_are_validated():
    with pytest.raises(ConfigError, match="R: expected a positive definite"):
        check_weight("R", np.diag([1.0, 0.0, 1.0]), 3, definite=True)
    with pytest.raises(ConfigError, match="Q: expected a positive semi-definite"):
        check_weight("Q", np.diag([1.0, -1.0]), 2, definite=False)
    with pytest.raises(ConfigError, match="Q: expected a 2x2"):
        check_weight("Q", np.eye(3), 2, definite=False)
    with pytest.raises(ConfigError, match="symmetric"):
        check_weight("Q", np.array([[1.0, 1.0], [0.0, 1.0]]), 2, definite=False)


def test_closed_loop_tracks_the_line_within_the_documented_bound():
    """README: the built-in single-arm-line run tracks within 1 mm, no saturation."""
    res = load_scenario("single-arm-line").run()
    assert res.status.ok
    m = res.metrics
    assert m["max_error_m"] < 1e-3
    assert m["saturated_fraction"] == 0.0
    # the end of the path is reached
    np.testing.assert_allclose(res.task[-1], [0.0, 0.5], atol=1e-3)
    # every applied torque inside its envelope
    assert np.all(res.input_applied <= res.input_upper + 1e-12)
    assert np.all(res.input_applied >= res.input_lower - 1e-12)


def test_uncertain_plant_is_still_tracked_and_seed_reproducible():
    sc = with_overrides(
        load_scenario("single-arm-line"),
        {"uncertainty.gamma0": [0.3, 0.1, 0.05, 0.5, 0.3, 0.2], "sim.t_final": 2.0, "seed": 7},
    )
    a = sc.run()
    b = sc.run()
    assert a.status.ok
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.input_applied, b.input_applied)
    other = with_overrides(sc, {"seed": 8}).run()
    assert not np.array_equal(a.states, other.states)
    # parametric error degrades tracking but keeps it bounded
    assert a.metrics["max_error_m"] < 0.04


def test_joint_reference_is_continuous_where_the_closed_form_wraps():
    """An arm whose base is right of its target crosses q1 = +-pi on Paper B's line."""
    from cooplift.trajectories.planar import ArmJointReference, StraightLine
    from cooplift.trajectories.profiles import Quintic

    arm = PlanarArm(ArmParams(base=(0.5, 0.0)))
    line = StraightLine((0.1, -0.5), (0.1, 0.5), np.pi, Quintic(5.0))
    ref = ArmJointReference(arm, line, elbow="down", t_check=5.0)
    raw = np.array([ref._evaluate(t).position for t in np.linspace(0, 5, 501)])
    assert np.abs(np.diff(raw, axis=0)).max() > 6.0  # the closed form jumps by 2 pi
    q = np.array([ref(t).position for t in np.linspace(0, 5, 501)])
    assert np.abs(np.diff(q, axis=0)).max() < 0.05
    for t in (0.0, 1.3, 2.5, 4.9):  # still an IK solution of the same pose
        np.testing.assert_allclose(
            arm.forward_kinematics(ref(t).position)[:2], line(t).pose[:2], atol=1e-12
        )


def test_right_handed_arm_tracks_through_the_wrap():
    sc = with_overrides(
        load_scenario("single-arm-line"),
        {
            "arm.base": [0.5, 0.0],
            "path.start": [0.1, -0.5],
            "path.end": [0.1, 0.5],
            "path.phi": 3.141592653589793,
            "path.elbow": "down",
            "sim.t_final": 5.0,
        },
    )
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    for res in (fast, ref):
        assert res.status.ok
        assert res.metrics["max_error_m"] < 1e-3
    np.testing.assert_allclose(fast.states, ref.states, atol=1e-9)


def test_a_solver_that_overrides_warmcare_runs_the_python_law():
    """A user's solver subclass is honoured: the arm kernel (which runs WarmCARE's own
    warm step) is not used, and ``update`` agrees with ``gain`` on the override."""
    from cooplift.riccati import WarmCARE

    class Scaled(WarmCARE):
        def solve(self, A, B, Q, R):
            return 4.0 * super().solve(A, B, Q, R)

    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.01})
    ctrl = sc.prepare().controller
    assert isinstance(ctrl, SDRETracking) and ctrl.compiled_reason() == ""
    stock = sc.prepare().controller
    ctrl.solver = Scaled(ctrl.n, ctrl.m)
    assert "overrides WarmCARE's solve" in ctrl.compiled_reason()
    assert ctrl.compiled() is None
    ctrl.solver = object()
    assert "not a WarmCARE" in ctrl.compiled_reason()
    ctrl.solver = Scaled(ctrl.n, ctrl.m)
    x = np.array([0.3, -1.1, 0.7, 0.2, -0.1, 0.05])
    ref = Reference(np.array([0.31, -1.05, 0.72]), np.zeros(3), np.zeros(3))
    u, u_stock = ctrl.update(0.0, x, ref), stock.update(0.0, x, ref)
    assert not np.allclose(u, u_stock)  # the override's P = 4 P* changes the command
    K = ctrl.gain(x)
    A, B = ctrl.sdc(x)
    want = 4.0 * ctrl.Rinv @ B.T @ WarmCARE(ctrl.n, ctrl.m).solve(A, B, ctrl.Q, ctrl.R)
    # (a warm and a cold solve agree to the solver's tolerance, 1e-9 relative)
    np.testing.assert_allclose(K, want, rtol=0, atol=1e-7 * np.abs(want).max())
