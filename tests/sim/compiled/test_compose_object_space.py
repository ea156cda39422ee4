"""The object-space SDRE on the composed compiled loop equals the Python loop bit for bit.

:class:`~cooplift.controllers.object_space.ObjectSpaceSDRE` is the kernel
:func:`~cooplift.controllers._object_kernels.object_update` (the object model's SDC,
the warm Riccati step, the feedback and the object compensation), which its Python
``update`` calls too; its SDC pair is checked against the plain NumPy composition of the
arms' models (``M = M_o + sum_k T_k D_k T_k^T``, ``B = M^-1 [T_L, T_R]``).
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.errors import ConfigError
from cooplift.plants.dual_arm import grasp_transport
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus
from cooplift.sim.compiled.compose import kernel_plan
from sim.compiled.test_compose_dual_arm import assert_same, both

OBJECT = {"controller.policy": "object", "controller.type": "sdre", "plant.mode": "closed"}


@pytest.mark.parametrize(
    "overrides",
    [
        {"sim.t_final": 1.0},
        # RK4 substeps, no compensation of friction, a held Riccati step allowed
        {
            "sim.t_final": 0.5,
            "sim.dt_sim": 0.0005,
            "controller.compensate_friction": False,
            "controller.riccati_hold_steps": 2,
        },
        # a heavier object, a lighter pose weight
        {"sim.t_final": 0.5, "object.mass": 8.0, "controller.object_q": 5e3},
    ],
    ids=["case-2", "substeps-hold", "heavy"],
)
def test_compiled_object_policy_equals_python(overrides):
    fast, ref = both("paper-b-cooperative", {**OBJECT, **overrides})
    assert ref.status is ExitStatus.COMPLETED
    assert fast.metadata["engine_reason"] == "every component offers kernels"
    assert ref.extras["object_error"].shape[1] == 3
    assert_same(fast, ref)


def test_object_sdc_is_the_numpy_composition_of_the_arms():
    sc = with_overrides(load_scenario("paper-b-cooperative"), {**OBJECT, "sim.t_final": 0.01})
    ctrl = sc.prepare().controller
    model = ctrl.model
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = sc.prepare().x0[0:6] + rng.normal(0.0, 0.05, 6)
        A, B = ctrl.sdc(q)
        pose, _ = model.object_pose(np.concatenate([q, np.zeros(6)]))
        ob = model.obj
        M = np.diag([ob.mass, ob.mass, ob.centroidal_inertia])
        Gam = np.empty((3, 6))
        for k, arm in enumerate(model.arms):
            qk = q[3 * k : 3 * k + 3]
            T = (
                grasp_transport(arm.forward_kinematics(qk)[:2] - pose[:2])
                @ np.linalg.inv(arm.jacobian(qk)).T
            )
            M += T @ arm.mass_matrix(qk) @ T.T
            Gam[:, 3 * k : 3 * k + 3] = T
        np.testing.assert_allclose(B[3:6], np.linalg.solve(M, Gam), rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(B[0:3], 0.0)
        np.testing.assert_array_equal(
            A, np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
        )


def test_a_python_compensation_of_the_object_policy_runs_in_python_and_is_named():
    sc = with_overrides(load_scenario("paper-b-cooperative"), {**OBJECT, "sim.t_final": 0.02})
    prep = sc.prepare()
    comp = prep.controller.compensation
    prep.controller.compensation = lambda t, x, ref: comp(t, x, ref)
    plan, why = kernel_plan(prep)
    assert plan is None and "ObjectSpaceSDRE" in why and "compensation" in why
    np.testing.assert_array_equal(prep.run().input_applied, sc.prepare().run().input_applied)


def test_object_policy_outside_the_closed_chain_is_still_refused():
    with pytest.raises(ConfigError, match="controller.policy"):
        with_overrides(
            load_scenario("paper-b-cooperative"), {**OBJECT, "plant.mode": "sharing"}
        ).prepare()
