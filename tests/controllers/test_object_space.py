"""Object-space SDRE (cooplift's own policy): its model against the closed-chain plant."""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.controllers.object_space import ObjectSpaceSDRE
from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams
from cooplift.plants.dual_arm import DualArm, ObjectParams
from cooplift.protocols import Reference
from cooplift.scenarios import load_scenario, with_overrides


def _model() -> DualArm:
    return DualArm(ArmParams(base=(-0.5, 0.0)), ArmParams(base=(0.5, 0.0)), ObjectParams())


def _state(model: DualArm) -> np.ndarray:
    gl, gr = model.grasp_poses((0.02, -0.2, 0.05))
    ql = model.left.inverse_kinematics(*gl, "up")
    qr = model.right.inverse_kinematics(*gr, "up")
    return np.concatenate([ql, qr, np.zeros(6)])


def test_input_matrix_is_the_closed_chain_response_to_torques():
    """At rest, B's acceleration rows map a torque change to the object acceleration change."""
    model = _model()
    ctrl = ObjectSpaceSDRE(model, np.eye(6), np.eye(6))
    x = _state(model)
    q = x[0:6]
    _, B = ctrl.sdc(q)
    u0 = np.concatenate([model.left.gravity(x[0:3]), model.right.gravity(x[3:6])])
    du = np.random.default_rng(0).normal(size=6)
    pose, _ = model.object_pose(x)
    r = model.left.forward_kinematics(x[0:3])[:2] - pose[:2]

    def a_obj(u):
        qdd = model.closed_chain_accelerations(x, u)
        a = model.left.jacobian(x[0:3]) @ qdd[0:3]
        return np.array([a[0] + a[2] * r[1], a[1] - a[2] * r[0], a[2]])

    np.testing.assert_allclose(a_obj(u0 + du) - a_obj(u0), B[3:6] @ du, rtol=1e-8, atol=1e-10)


def test_feedback_torques_are_the_r_weighted_minimum_norm_distribution():
    model = _model()
    R = np.diag([1e-3, 1e-3, 1e-2, 1e-3, 1e-3, 1e-3])
    ctrl = ObjectSpaceSDRE(model, np.diag([1e4] * 3 + [0] * 3), R)
    x = _state(model)
    ref_q = x[0:6] + 0.01
    u = ctrl.update(0.0, x, Reference(ref_q, np.zeros(6), np.zeros(6)))
    _, B = ctrl.sdc(x[0:6])
    G = B[3:6]  # M^-1 Gamma: torques -> object acceleration
    w = G @ u  # the object acceleration the feedback commands
    Ri = np.linalg.inv(R)
    u_min = Ri @ G.T @ np.linalg.solve(G @ Ri @ G.T, w)  # argmin u'Ru s.t. G u = w
    np.testing.assert_allclose(u, u_min, rtol=1e-8, atol=1e-8 * np.abs(u).max())


def test_object_policy_tracks_on_the_closed_chain_without_uncertainty():
    sc = with_overrides(
        load_scenario("paper-b-cooperative"),
        {
            "plant.mode": "closed",
            "controller.type": "sdre",
            "controller.policy": "object",
            "uncertainty.gamma0": [0.0] * 6,
            "sim.t_final": 0.5,
        },
    )
    res = sc.run()
    assert res.status.ok
    assert max(res.group_metrics()[a]["max_error_m"] for a in ("left", "right")) < 5e-3


def test_object_policy_needs_the_closed_chain_and_the_nominal_law():
    sc = load_scenario("paper-b-cooperative")
    with pytest.raises(ConfigError) as info:
        with_overrides(sc, {"controller.policy": "object"}).prepare()
    assert info.value.field == "controller.policy"
