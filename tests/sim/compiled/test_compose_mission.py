"""Paper A's grasp and continuous mission on the composed compiled loop equal the Python
loop bit for bit.

Both engines call the same kernels: the separate vehicles' SDRE / ROSMC laws (the swarm
kernel, each vehicle's warm Riccati step, the cold path and gain hold in Python), the
swarm's SPEC §1 dynamics, the free payload's and the grounded team's rigid bodies with
the ground's spring-damper, the pose programs of the references (quintics, Hermite
pieces, piecewise and time-shifted) and the time-shifted wind.  Each case runs a short
scenario on ``sim.engine = "compiled"`` and ``"python"`` and compares every logged
array, diagnostic, status and metric exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.controllers.quad_sdre import CascadedSDRELaw
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.scenarios.quad_mission import _Setup
from cooplift.sim import ExitStatus
from cooplift.sim.compiled.compose import kernel_plan
from scenarios.test_quad_mission import SHORT
from sim.compiled.test_compose_quad_team import assert_same


def both(sc):
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata.pop("engine") == "compiled"
    assert ref.metadata.pop("engine") == "python"
    assert fast.metadata.pop("engine_reason") == "every component offers kernels"
    assert ref.metadata.pop("engine_reason") == "sim.engine = 'python'"
    return fast, ref


GRASP = {
    # Paper A's grasp: ROSMC, the 1-cos gust starting early so that it acts
    "rosmc-gust": {"sim.t_final": 1.5, "wind.start": 0.5, "wind.end": 1.0, "wind.rise_time": 0.3},
    "sdre": {"sim.t_final": 1.0, "controller.type": "sdre"},
    "lqr": {"sim.t_final": 1.0, "controller.type": "lqr"},
    # 30 % mass and inertia errors of each vehicle, rate feed-forward, RK4 substeps
    "uncertain-ff-substeps": {
        "sim.t_final": 1.0,
        "uncertainty.mass": 0.3,
        "uncertainty.inertia": 0.3,
        "controller.attitude_rate_feedforward": True,
        "sim.dt_sim": 0.0025,
    },
}


@pytest.mark.parametrize("overrides", list(GRASP.values()), ids=list(GRASP))
def test_compiled_grasp_equals_python(overrides):
    fast, ref = both(with_overrides(load_scenario("paper-a-grasp"), overrides))
    assert ref.status is ExitStatus.COMPLETED
    assert "q3.wrench_cmd" in ref.extras
    assert_same(fast, ref)


def test_compiled_grasp_clips_rotors_as_python():
    # a 1.7 m approach in 0.5 s: the rotors saturate (and the vehicle hits the ground)
    over = {
        "sim.t_final": 0.5,
        "grasp.duration": 0.5,
        "quadrotors[0].start_offset": [1.0, 1.0, -1.0],
    }
    sc = with_overrides(load_scenario("paper-a-grasp"), over)
    fast, ref = both(sc)
    assert ref.saturated.any()
    assert_same(fast, ref)


def _mission(overrides=None):
    return with_overrides(load_scenario("paper-a-mission"), {**SHORT, **(overrides or {})})


def test_compiled_mission_equals_python():
    # approach, grasp, ground, lift, carry, put down, settle, release, hover
    fast, ref = both(_mission())
    assert ref.extra_metrics["mission_status"] == "completed"
    assert fast.extra_metrics.pop("engine") == "compiled"
    assert ref.extra_metrics.pop("engine") == "python"
    assert ref.extras["normal_force_N"].max() > 0.0
    assert_same(fast, ref)


def test_compiled_mission_spiral_carry_with_dryden_equals_python():
    # the carry on a (time-shifted) spiral piece, turbulence drawn across the three loops
    over = {
        "trajectory.type": "spiral",
        "trajectory.z0": 0.7,
        "trajectory.radius": 0.2,
        "wind.turbulence": True,
        "seed": 3,
    }
    fast, ref = both(_mission(over))
    fast.extra_metrics.pop("engine")
    ref.extra_metrics.pop("engine")
    assert_same(fast, ref)


def test_every_loop_of_the_mission_offers_kernels():
    sc = _mission()
    st = _Setup(sc, sc.law_factory)
    from cooplift.scenarios.base import Prepared

    prep = Prepared(
        st.free, st.swarm(), st.approach_ref, st.x0, st.settings(3.0), disturbance=st.wind
    )
    plan, why = kernel_plan(prep)
    assert plan is not None, why
    assert set(plan["plant"].functions) == {"derivative", "actuate", "task", "monitor"}


class _UserLaw(CascadedSDRELaw):
    def wrench(self, t, z, ref):
        return super().wrench(t, z, ref)


def test_a_vehicle_law_of_a_user_runs_the_mission_in_python_and_is_named(monkeypatch):
    import cooplift.scenarios.quad_team as QT

    monkeypatch.setattr(QT, "CascadedSDRELaw", _UserLaw)
    sc = _mission({"controller.type": "sdre", "sim.t_final": 7.4})
    with pytest.raises(ConfigError, match="_UserLaw overrides wrench"):
        with_overrides(sc, {"sim.engine": "compiled"}).run()
    res = sc.run()
    assert res.metadata["engine"] == "python"
    assert "_UserLaw overrides wrench" in res.metadata["engine_reason"]


def test_swarm_kernel_reads_only_the_vehicles_states():
    # the payload's 13 states after the vehicles' do not reach the vehicles' laws
    sc = _mission()
    st = _Setup(sc, sc.law_factory)
    spec = st.swarm().compiled()
    assert spec is not None
    x = st.x0.copy()
    a = st.swarm().update(0.0, x, st.approach_ref(0.0))
    x[12 * st.n :] = 7.0
    b = st.swarm().update(0.0, x, st.approach_ref(0.0))
    np.testing.assert_array_equal(a, b)
