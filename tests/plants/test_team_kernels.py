"""The URDF arm team on the compiled engine (issue 23): the closed chain's constraint drift
over 10 s at 1 kHz, and every policy x law bit for bit against the Python loop.

Both engines run the same kernels (:mod:`cooplift.plants._team_kernels`,
:mod:`cooplift.controllers._arm_team_kernels`,
:mod:`cooplift.trajectories._arm_team_kernels`): the compiled loop composes them and the
Python components call them, so the runs must agree to the last bit.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from sim.test_engine_census import _same


def _scenario(name: str, **over):
    sc = load_scenario(name)
    try:
        sc.prepare()
    except ConfigError as err:  # a robot model from an extra that is not installed
        if "extra installed" in str(err):
            pytest.skip(str(err))
        raise
    return with_overrides(sc, {"requirements.error_after": 0.0, **over})


def test_constraint_drift_over_10s_at_1khz_on_the_compiled_engine():
    """two-panda-box under its SDRE, 10 s at 1 kHz (the move, then holding still): every
    grasp's position error, logged by the plant's monitor kernel at each sample, stays at
    or below 1e-8 m, and the object did follow its path."""
    sc = _scenario("two-panda-box", **{"sim.t_final": 10.0, "sim.engine": "compiled"})
    assert sc.sim.dt_control == 1e-3 and sc.sim.settings().substeps == 1
    res = sc.run()
    assert res.metadata["engine"] == "compiled"
    assert res.status.name == "COMPLETED", res.message
    err = res.extras["grasp_error"]
    assert err.shape == (10_001, 2)
    assert np.all(np.isfinite(err)) and err.max() <= 1e-8, err.max()
    moved = np.linalg.norm(res.task[-1] - res.task[0])
    assert moved > 0.35  # 0.4 m along x (tracked to within the bound)
    assert np.abs(res.task[-1] - res.task_reference[-1]).max() < 0.04


@pytest.mark.parametrize("policy", ["team", "independent"])
@pytest.mark.parametrize("law", ["sdre", "computed_torque"])
def test_both_engines_agree_bit_for_bit(policy, law):
    sc = _scenario(
        "two-panda-box", **{"sim.t_final": 0.3, "controller.policy": policy, "controller.type": law}
    )
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata["engine"] == "compiled" and ref.metadata["engine"] == "python"
    _same(fast, ref)
    assert fast.extras["grasp_error"].max() <= 1e-8


def test_unsaturated_plant_and_three_arms_agree_bit_for_bit():
    """Saturation off (the actuator kernel passes the commands through, the envelope is
    still logged), and three UR5s under the independent policy (three Riccati blocks)."""
    sc = _scenario("two-panda-box", **{"sim.t_final": 0.2, "saturation": False})
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    _same(fast, with_overrides(sc, {"sim.engine": "python"}).run())
    assert np.isfinite(fast.input_upper).all()
    sc = _scenario("three-ur5-plate", **{"sim.t_final": 0.2, "controller.policy": "independent"})
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    assert fast.metadata["engine"] == "compiled"
    _same(fast, with_overrides(sc, {"sim.engine": "python"}).run())


def test_a_python_object_wrench_keeps_the_run_on_the_python_loop():
    from cooplift.controllers.arm_team import ComputedTorquePD, TeamDesignModel, TeamSDRE

    sc = load_scenario("two-panda-box")
    prep = sc.prepare()
    model = TeamDesignModel(prep.plant.team)

    def wrench(t, x, ref):
        return model.terms(x)["F_bias"]

    n = model.team.n
    for ctrl in (
        TeamSDRE(model, np.ones(2 * n), np.ones(n), object_wrench=wrench),
        ComputedTorquePD(model, 100.0, 20.0, object_wrench=wrench),
    ):
        assert ctrl.compiled() is None
        assert "Python callable" in ctrl.compiled_reason()
