"""Closed loops of the rigidly grasped team."""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.controllers.quad_lqr import CentralisedLQR
from cooplift.controllers.quad_sdre import (
    CascadedSDRELaw,
    DecentralisedTeamController,
    EulerModel,
    SensorNoise,
)
from cooplift.controllers.rosmc import ROSMCLaw
from cooplift.plants.quad_team import QuadTeam, TeamParams, cross_layout, cross_payload, team_state
from cooplift.plants.quadrotor import SET_B
from cooplift.sim import SimSettings, simulate
from cooplift.trajectories.spatial import HoldPose, QuinticPose


def _team(n=4, radius=0.5):
    return TeamParams((SET_B,) * n, cross_layout(n, radius), cross_payload())


def _controller(tp, kind, **kw):
    model = EulerModel.from_team(tp)
    if kind == "lqr":
        return CentralisedLQR(tp)
    law = {"sdre": CascadedSDRELaw, "rosmc": ROSMCLaw}[kind]
    return DecentralisedTeamController(tp, lambda: law(model), **kw)


@pytest.mark.parametrize("kind", ["rosmc", "sdre", "lqr"])
def test_a_hovering_team_with_zero_wind_stays_put(kind):
    tp = _team()
    res = simulate(
        QuadTeam(tp),
        _controller(tp, kind),
        HoldPose([1.0, -0.5, 2.0, 0.3]),
        team_state([1.0, -0.5, 2.0], (0, 0, 0.3)),
        SimSettings(t_final=2.0, dt_control=0.01),
    )
    assert res.status.ok
    assert res.error_norm().max() < 1e-9
    assert np.ptp(res.input_applied, axis=0).max() < 1e-6


def test_decentralised_shares_add_up_to_the_commanded_wrench():
    tp = _team()
    ctrl = _controller(tp, "rosmc")
    plant = QuadTeam(tp)
    # (small yaw error: the team's yaw authority is only the rotors' drag torque)
    x = team_state([0.1, 0.0, 0.9], (0.05, -0.03, 0.005), (0.2, 0.0, -0.1), (0.1, 0.2, 0.0))
    ref = QuinticPose([0, 0, 1, 0], [1, 1, 2, 0], 5.0)(1.0)
    cmd = ctrl.update(0.0, x, ref)
    assert np.all(cmd > 0) and np.all(cmd < tp.omega_max)
    np.testing.assert_allclose(
        plant.delivered_wrench(cmd), ctrl.diagnostics["wrench_cmd"], rtol=1e-10
    )


@pytest.mark.parametrize("n", [2, 3, 6])
def test_other_team_sizes_carry_the_payload(n):
    tp = _team(n, 0.6)
    traj = QuinticPose([0, 0, 1, 0], [0.5, -0.5, 1.5, 0.2], 3.0)
    res = simulate(
        QuadTeam(tp),
        _controller(tp, "rosmc"),
        traj,
        team_state([0, 0, 1]),
        SimSettings(t_final=4.0, dt_control=0.01),
    )
    assert res.status.ok
    assert res.error_norm().max() < 0.02
    assert res.error_norm()[-1] < 0.005


def test_sensor_noise_is_seeded_and_per_quadrotor():
    tp = _team()
    noise = SensorNoise(position=0.002, velocity=0.01, attitude=0.002, rate=0.01)

    def run(seed):
        ctrl = _controller(tp, "sdre", noise=noise, rng=np.random.default_rng(seed))
        return simulate(
            QuadTeam(tp),
            ctrl,
            HoldPose([0, 0, 1, 0]),
            team_state([0, 0, 1]),
            SimSettings(t_final=0.5, dt_control=0.01),
        )

    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)
    # each vehicle computes its own wrench: the estimates differ across vehicles
    assert np.max(a.extras["wrench_spread"]) > 0
