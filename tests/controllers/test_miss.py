"""The MiSS baseline (SPEC §7)."""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.controllers.miss import MiSS
from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams, PlanarArm
from cooplift.protocols import Reference
from cooplift.riccati import solve_care

Q = np.diag([50.0] * 3 + [0.0] * 3)
R = np.diag([1e-3, 1e-3, 1e-2])


def _arm() -> PlanarArm:
    return PlanarArm(ArmParams(inertias=(1.0, 0.5, 0.2)))


def test_without_switching_miss_is_the_nominal_sdre_law():
    arm = _arm()
    ctrl = MiSS([arm], [Q], [R], k_sigma=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = np.concatenate([rng.uniform(-2, 2, 3), rng.normal(size=3)])
        ref = Reference(x[:3] + rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.1, np.zeros(3))
        A, B = arm.sdc(x[:3], x[3:])
        P = solve_care(A, B, Q, R)
        e = x - np.concatenate([ref.position, ref.velocity])
        np.testing.assert_allclose(
            ctrl.update(0.0, x, ref), -np.linalg.solve(R, B.T @ P @ e), rtol=1e-8, atol=1e-8
        )


def test_surface_starts_at_zero_and_switching_is_bounded_by_k_sigma():
    arm = _arm()
    ks = np.array([5.0, 5.0, 2.0])
    ctrl = MiSS([arm], [Q], [R], k_sigma=ks, phi=0.02, dt=1e-3)
    x = np.array([0.3, -1.0, 0.5, 0.0, 0.0, 0.0])
    ref = Reference(x[:3] + 0.05, np.zeros(3), np.zeros(3))
    ctrl.update(0.0, x, ref)
    np.testing.assert_allclose(ctrl.diagnostics["sliding_surface"], 0.0, atol=1e-14)
    # the error does not evolve as the nominal closed loop predicts: the surface leaves zero
    x2 = x.copy()
    x2[3:] = [1.0, -1.0, 0.5]
    for i in range(1, 20):
        ctrl.update(i * 1e-3, x2, ref)
    s = ctrl.diagnostics["sliding_surface"]
    assert np.abs(s).max() > 0
    assert np.all(np.abs(ctrl.diagnostics["u_switch"]) <= ks + 1e-12)


def test_policies_agree():
    arms = [_arm(), PlanarArm(ArmParams(base=(0.5, 0.0), inertias=(1.0, 0.5, 0.2)))]
    x = np.array([0.3, -1.0, 0.5, 0.1, 0.0, -0.2, 2.8, 1.0, -0.5, 0.0, 0.3, 0.1])
    Ko = MiSS(arms, [Q, Q], [R, R], policy="overall").gains(x)
    Ki = MiSS(arms, [Q, Q], [R, R], policy="independent").gains(x)
    for a, b in zip(Ko, Ki):
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8 * np.abs(a).max())


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"k_sigma": (1.0, -1.0, 1.0)}, "controller.k_sigma"), ({"phi": 0.0}, "controller.phi")],
)
def test_bad_parameters_are_config_errors(kw, field):
    with pytest.raises(ConfigError) as info:
        MiSS([_arm()], [Q], [R], **kw)
    assert info.value.field == field


def test_two_arms_with_compensation_match_an_independent_per_arm_computation():
    """Plant state is positions first [qL, qR, qdL, qdR]; u_add gets that state unchanged."""
    from cooplift.controllers.compensation import DualArmCompensation

    arms = [_arm(), PlanarArm(ArmParams(base=(0.5, 0.0), inertias=(1.0, 0.5, 0.2)))]
    comp = DualArmCompensation(arms)
    ctrl = MiSS(arms, [Q, Q], [R, R], k_sigma=(0.0, 0.0, 0.0), compensation=comp)
    rng = np.random.default_rng(8)
    x = np.concatenate([rng.uniform(-2, 2, 6), rng.normal(size=6)])  # [qL, qR, qdL, qdR]
    ref = Reference(x[:6] + 0.01, np.zeros(6), np.zeros(6))
    u = ctrl.update(0.0, x, ref)
    for k, arm in enumerate(arms):
        q, qd = x[3 * k : 3 * k + 3], x[6 + 3 * k : 9 + 3 * k]
        A, B = arm.sdc(q, qd)
        P = solve_care(A, B, Q, R)
        e = np.concatenate([q - ref.position[3 * k : 3 * k + 3], qd])
        want = -np.linalg.solve(R, B.T @ P @ e) + arm.gravity(q) + arm.friction_nonviscous(qd)
        np.testing.assert_allclose(u[3 * k : 3 * k + 3], want, rtol=1e-8, atol=1e-8)
