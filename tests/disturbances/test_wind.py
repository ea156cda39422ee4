"""Wind models and parametric uncertainty."""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.disturbances import (
    ConstantWind,
    DiscreteGust,
    DrydenTurbulence,
    NoDisturbance,
    SumWind,
    perturb_quadrotor,
    perturb_team,
)
from cooplift.errors import ConfigError
from cooplift.plants.quad_team import QuadTeam, TeamParams, cross_layout, cross_payload, team_state
from cooplift.plants.quadrotor import SET_B


def test_gust_has_the_right_peak_duration_and_shape():
    g = DiscreteGust((3.0, -1.0, 0.5), start=5.0, rise_time=2.0, end=11.0)
    t = np.linspace(0, 20, 20001)
    v = np.array([g.force(tt, None) for tt in t])
    np.testing.assert_allclose(v.max(axis=0), [3.0, 0.0, 0.5], atol=1e-12)
    nonzero = t[np.abs(v[:, 0]) > 1e-12]
    assert nonzero.min() == pytest.approx(5.0, abs=2e-3)
    assert nonzero.max() == pytest.approx(13.0, abs=2e-3)
    assert g.duration == pytest.approx(8.0)
    # 1 - cos: half the peak half-way up and down, full on the plateau
    assert g.force(6.0, None)[0] == pytest.approx(1.5)
    assert g.force(12.0, None)[0] == pytest.approx(1.5)
    assert g.force(9.0, None)[0] == pytest.approx(3.0)
    # continuous with zero slope at the corners
    dv = np.diff(v[:, 0])
    assert np.max(np.abs(dv)) < 3.0 * np.pi / 4 * (t[1] - t[0]) * 1.01


def test_gust_rejects_an_end_before_the_rise_is_over():
    with pytest.raises(ConfigError, match=r"wind\.end"):
        DiscreteGust(start=5.0, rise_time=2.0, end=6.0)


def test_constant_sum_and_none():
    c = ConstantWind((1.0, 2.0, 0.0))
    g = DiscreteGust()
    s = SumWind([c, g])
    np.testing.assert_allclose(s.force(9.0, None), [4.0, 2.0, 0.0])
    np.testing.assert_allclose(NoDisturbance(3).force(0.0, None), 0.0)


def test_dryden_is_reproducible_with_one_seed_and_has_the_requested_spread():
    a = DrydenTurbulence(
        np.random.default_rng(7), sigma=(1.0, 0.8, 0.4), length_scale=(6, 6, 3), sample_time=0.1
    )
    b = DrydenTurbulence(
        np.random.default_rng(7), sigma=(1.0, 0.8, 0.4), length_scale=(6, 6, 3), sample_time=0.1
    )
    c = DrydenTurbulence(
        np.random.default_rng(8), sigma=(1.0, 0.8, 0.4), length_scale=(6, 6, 3), sample_time=0.1
    )
    t = np.arange(0, 1500, 0.25)
    # evaluation order must not matter (RK4 stages revisit times)
    va = np.array([a.force(tt, None) for tt in t])
    vb = np.array([b.force(tt, None) for tt in t[::-1]])[::-1]
    vc = np.array([c.force(tt, None) for tt in t])
    np.testing.assert_array_equal(va, vb)
    assert not np.allclose(va, vc)
    # ~ 750 correlation times for u (tau = 2 s): the sample std is within a few %
    np.testing.assert_allclose(va.std(axis=0), [1.0, 0.8, 0.4], rtol=0.15)
    with pytest.raises(ConfigError, match=r"wind\.rng"):
        DrydenTurbulence(np.random.RandomState(0))  # type: ignore[arg-type]


def test_drag_acts_on_the_relative_airspeed_of_every_body():
    tp = TeamParams((SET_B,) * 4, cross_layout(4), cross_payload())
    plant = QuadTeam(tp)
    w = (tp.mass * tp.gravity / (16 * SET_B.thrust_coefficient)) ** 0.5
    wind = np.array([3.0, -1.0, 0.0])
    xd = plant.derivative(0.0, team_state([0, 0, 1]), np.full(16, w), wind)
    k_total = 4 * np.array(SET_B.translational_drag) + np.array(tp.payload.translational_drag)
    np.testing.assert_allclose(xd[3:6], k_total * wind / tp.mass, rtol=1e-12, atol=1e-12)
    # moving with the air: no drag
    xd = plant.derivative(0.0, team_state([0, 0, 1], velocity=wind), np.full(16, w), wind)
    np.testing.assert_allclose(xd[3:6], 0.0, atol=1e-12)


def test_perturbations_stay_in_their_bounds_and_leave_nominal_alone():
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = perturb_quadrotor(SET_B, rng, mass=0.1, inertia=0.2, drag=0.25)
        assert abs(p.mass / SET_B.mass - 1) <= 0.1
        assert np.all(np.abs(np.array(p.inertia) / SET_B.inertia - 1) <= 0.2)
        assert np.all(np.abs(np.array(p.translational_drag) / SET_B.translational_drag - 1) <= 0.25)
    assert SET_B.mass == 0.486
    tp = TeamParams((SET_B,) * 4, cross_layout(4), cross_payload())
    a = perturb_team(tp, np.random.default_rng(3), mass=0.1)
    b = perturb_team(tp, np.random.default_rng(3), mass=0.1)
    assert a == b and a != tp
    with pytest.raises(ConfigError, match=r"uncertainty\.drag"):
        perturb_quadrotor(SET_B, rng, drag=1.5)


def _kernel_force(spec, t: float) -> np.ndarray:
    from cooplift.disturbances._kernels import wind_velocity

    d = np.empty(3)
    wind_velocity(float(t), np.zeros(13), d, *spec.params, *spec.state)
    return d


def test_the_compiled_wind_is_the_python_wind_to_the_bit():
    gust = DiscreteGust((2.0, -1.0, 0.5), start=0.3, rise_time=0.4, end=0.9)
    steady = ConstantWind((1.0, 0.5, -0.2))
    turb = DrydenTurbulence(np.random.default_rng(5))
    twin = DrydenTurbulence(np.random.default_rng(5))  # the same draws, read in Python
    models = {"gust": gust, "steady": steady, "sum": SumWind([steady, gust])}
    specs = {k: m.compiled() for k, m in models.items()}
    specs["turbulence"] = turb.compiled(horizon=2.0)
    models["turbulence"] = twin
    specs["gust+turbulence"] = SumWind([gust, turb]).compiled(horizon=2.0)
    models["gust+turbulence"] = SumWind([gust, twin])
    for t in np.linspace(0.0, 2.0, 97):
        for key, model in models.items():
            np.testing.assert_array_equal(_kernel_force(specs[key], t), model.force(t, None), key)


def test_winds_the_kernel_cannot_sum_say_why_and_turbulence_needs_the_horizon():
    g1, g2 = DiscreteGust(), DiscreteGust((0.0, 1.0, 0.0))
    two = SumWind([g1, g2])
    assert two.compiled() is None
    assert "more than one wind of a kind" in two.compiled_reason()
    turb = DrydenTurbulence(np.random.default_rng(0))
    assert turb.compiled() is None and "horizon" in turb.compiled_reason()
    assert SumWind([turb, ConstantWind(), g1]).compiled(horizon=1.0) is None  # adds it last
    # past the samples drawn for the horizon the kernel gives NaN (the run then fails
    # as non-finite) instead of a made-up wind
    spec = turb.compiled(horizon=1.0)
    assert np.all(np.isnan(_kernel_force(spec, 5.0)))
