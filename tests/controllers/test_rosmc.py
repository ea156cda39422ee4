"""SDRE / ROSMC laws: theory checks and short closed loops."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from cooplift.controllers.quad_lqr import hover_lqr_law
from cooplift.controllers.quad_sdre import (
    CascadedSDRELaw,
    EulerModel,
    QuadrotorController,
    SDREWeights,
    rotational_sdc,
    translational_sdc,
)
from cooplift.controllers.rosmc import ROSMCLaw, SlidingParams, cascade_modes, min_damping
from cooplift.disturbances import ConstantWind
from cooplift.plants.quadrotor import SET_B, VARIANT_Z, Quadrotor, hover_state
from cooplift.protocols import Reference
from cooplift.sim import SimSettings, simulate
from cooplift.trajectories.spatial import HoldPose, QuinticPose


def _ref(pose):
    z = np.zeros(4)
    return Reference(np.asarray(pose, float), z, z.copy())


def test_weight_rule_gives_the_requested_natural_frequency_and_damping():
    model = dataclasses.replace(
        EulerModel.from_quadrotor(SET_B), translational_drag=(0.0, 0.0, 0.0), angular_drag=(0, 0, 0)
    )
    law = CascadedSDRELaw(model, SDREWeights(attitude_bandwidth=8.0, position_bandwidth=2.0))
    A, B = translational_sdc(model)
    eig = np.linalg.eigvals(A - B @ law.Kt)
    np.testing.assert_allclose(np.sort(np.abs(eig)), [2.0] * 6, rtol=1e-8)
    np.testing.assert_allclose(-eig.real / np.abs(eig), np.sqrt(0.5), rtol=1e-8)
    Ar, Br = rotational_sdc(np.zeros(6), model, 0.0)
    law.wrench(0.0, hover_state([0, 0, 0]), _ref([0, 0, 0, 0]))
    K = law.Rr_inv @ Br.T @ law.P
    eig = np.linalg.eigvals(Ar - Br @ K)
    np.testing.assert_allclose(np.abs(eig), 8.0, rtol=1e-8)


def test_sdre_gain_at_hover_equals_the_lqr_gain():
    model = EulerModel.from_quadrotor(SET_B)
    x = hover_state([0.2, 0.1, 1.0])
    ref = _ref([0.0, 0.0, 1.0, 0.0])
    U1 = CascadedSDRELaw(model).wrench(0.0, x, ref)
    U2 = hover_lqr_law(model).wrench(0.0, x, ref)
    np.testing.assert_allclose(U1, U2, rtol=1e-9, atol=1e-12)
    # away from hover (non-zero rates) the SDRE and frozen gains differ
    x[[1, 3, 5]] = [1.0, -0.5, 2.0]
    U1 = CascadedSDRELaw(model).wrench(0.0, x, ref)
    U2 = hover_lqr_law(model).wrench(0.0, x, ref)
    assert not np.allclose(U1, U2)


def test_cascade_modes_reduce_to_the_nominal_design_without_switching():
    # without switching: s is a free integrator (eigenvalue 0) and the cascade has the
    # characteristic polynomial s^4 + k2 s^3 + k1 s^2 + k1 kd s + k1 kp
    wo, wi = 2.0, 8.0
    kp, kd, k1, k2 = wo**2, np.sqrt(2) * wo, wi**2, np.sqrt(2) * wi
    eig = cascade_modes(wo, wi, 0.0)
    assert np.min(np.abs(eig)) < 1e-9
    nz = eig[np.abs(eig) > 1e-9]
    np.testing.assert_allclose(np.poly(nz).real, [1, k2, k1, k1 * kd, k1 * kp], rtol=1e-9)
    # damping falls as the switching slope rises (SPEC slope 4 rings)
    d = [min_damping(cascade_modes(2.0, 8.0, lam)) for lam in (0.5, 1.0, 2.0, 4.0)]
    assert all(a > b for a, b in itertools.pairwise(d))
    assert d[-1] < 0.05


def _closed_loop(law, params, traj, x0, t_final, wind=None):
    plant = Quadrotor(params)
    ctrl = QuadrotorController(params, law)
    return simulate(
        plant, ctrl, traj, x0, SimSettings(t_final=t_final, dt_control=0.005), disturbance=wind
    )


@pytest.mark.parametrize("make", [CascadedSDRELaw, ROSMCLaw])
def test_a_hovering_quadrotor_stays_put(make):
    law = make(EulerModel.from_quadrotor(SET_B))
    res = _closed_loop(
        law, SET_B, HoldPose([0.3, 0.2, 1.0, 0.1]), hover_state([0.3, 0.2, 1.0], 0.1), 2.0
    )
    assert res.status.ok
    assert res.error_norm().max() < 1e-9


def test_sliding_variable_starts_at_zero_and_stays_in_its_boundary_layer():
    """Nominal case: the plant is the controller's model, no wind, start on the reference."""
    sp = SlidingParams()  # SPEC §4 values, Phi = 0.05
    law = ROSMCLaw(EulerModel.from_quadrotor(SET_B), translational=sp, rotational=sp)
    traj = QuinticPose([0, 0, 1, 0], [0.5, -0.3, 1.4, 0.3], 4.0)
    res = _closed_loop(law, SET_B, traj, hover_state([0, 0, 1]), 5.0)
    assert res.status.ok
    for key in ("s_trans", "s_rot"):
        s = res.extras[key]
        np.testing.assert_array_equal(s[0], 0.0)
        assert np.max(np.abs(s)) < sp.boundary_layer
        assert np.max(np.abs(s)) > 0  # the variable is really computed
    assert res.error_norm().max() < 0.05


def test_rosmc_removes_the_steady_error_of_a_constant_matched_disturbance():
    """Constant wind on a high-drag vehicle: the SDRE settles at an offset of about
    a/w_n^2 (a = K_ft V / m); the integral sliding term removes it."""
    p = VARIANT_Z
    wind = ConstantWind((3.0, 0.0, 0.0))
    model = EulerModel.from_quadrotor(p)
    x0 = hover_state([0, 0, 1])
    traj = HoldPose([0, 0, 1, 0])
    r_sdre = _closed_loop(CascadedSDRELaw(model), p, traj, x0, 12.0, wind)
    slow = SlidingParams(k_s=0.5, eta0=0.05, boundary_layer=0.1)
    r_smc = _closed_loop(ROSMCLaw(model, translational=slow), p, traj, x0, 12.0, wind)
    a = p.translational_drag[0] * 3.0 / p.mass
    # SDRE offset: a / w_n^2 up to the drag term in the loop
    assert r_sdre.task_error[-1, 0] == pytest.approx(a / 2.0**2, rel=0.05)
    assert abs(r_smc.task_error[-1, 0]) < 0.05 * abs(r_sdre.task_error[-1, 0])


def test_chattering_index_of_a_sinusoid():
    from cooplift.controllers.rosmc import chattering_index

    dt, w = 1e-3, 3.0
    t = np.arange(0, 2 * np.pi / w * 10, dt)
    u = np.column_stack([np.sin(w * t), 2 * np.sin(w * t)])
    # mean |du/dt| of A sin(w t) over whole periods is 2 A w / pi, summed over columns
    assert chattering_index(u, dt) == pytest.approx(2 * 3 * w / np.pi, rel=1e-3)
    assert chattering_index(np.ones((50, 3)), dt) == 0.0


def test_attitude_rate_feedforward_differences_the_desired_angles():
    law = CascadedSDRELaw(
        EulerModel.from_quadrotor(SET_B), attitude_rate_feedforward=True, rate_filter=0.0
    )
    assert law.desired_rates(0.0, 0.1, -0.2) == (0.0, 0.0)  # no history yet
    np.testing.assert_allclose(law.desired_rates(0.01, 0.1 + 0.003, -0.2 - 0.001), [0.3, -0.1])
    off = CascadedSDRELaw(EulerModel.from_quadrotor(SET_B))
    off.desired_rates(0.0, 0.1, 0.0)
    assert off.desired_rates(0.01, 0.2, 0.0) == (0.0, 0.0)
