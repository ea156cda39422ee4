"""Robust SDRE via the auxiliary system (SPEC §5): limits, bounds, policies."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cooplift.controllers.robust_sdre import RobustSDRE, uncertainty_bounds, vertex_parameters
from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams, PlanarArm
from cooplift.protocols import Reference
from cooplift.riccati import care_residual, solve_care
from cooplift.scenarios import load_scenario, with_overrides

GAMMA0 = (0.3, 0.1, 0.05, 0.5, 0.3, 0.2)
QHAT = np.diag([50.0] * 3 + [0.0] * 3)
RHAT = np.diag([1e-3, 1e-3, 1e-2])


def _arm() -> PlanarArm:
    return PlanarArm(ArmParams(inertias=(1.0, 0.5, 0.2), viscous=(0.1, 0.1, 0.05)))


def _state(rng) -> np.ndarray:
    return np.concatenate([rng.uniform(-2, 2, 3), rng.normal(size=3)])


def test_bounds_vanish_without_uncertainty():
    arm = _arm()
    x = _state(np.random.default_rng(0))
    H, M = uncertainty_bounds(arm, x, RHAT, 0.5, [0.0] * 6, eps=1e-6)
    np.testing.assert_allclose(H, 1e-6 * np.eye(6), atol=1e-18)
    np.testing.assert_allclose(M, 1e-6 * np.eye(6), atol=1e-18)


def test_dominant_bounds_dominate_every_vertex_in_the_loewner_order():
    """Independent check: Delta A from PlanarArm.sdc of the perturbed parameters."""
    arm = _arm()
    rng = np.random.default_rng(3)
    alpha = 0.5
    pv = vertex_parameters(arm, GAMMA0)
    assert pv.shape == (63, arm._p.size)
    for _ in range(5):
        x = _state(rng)
        H, M = uncertainty_bounds(arm, x, RHAT, alpha, GAMMA0, bound="dominant", eps=0.0)
        A0, B0 = arm.sdc(x[:3], x[3:])
        Bsharp = np.linalg.solve(B0.T @ B0, B0.T)
        for mask in range(1, 64):
            g = np.array([GAMMA0[i] if mask >> i & 1 else 0.0 for i in range(6)])
            Av, _ = PlanarArm(arm.params.scaled(1 + g[:3], 1 + g[3:])).sdc(x[:3], x[3:])
            dA = Av - A0
            NH = (Bsharp @ dA).T @ RHAT @ (Bsharp @ dA)
            NM = dA.T @ dA / alpha**2
            assert np.linalg.eigvalsh(H - NH).min() >= -1e-9 * max(1.0, np.abs(H).max())
            assert np.linalg.eigvalsh(M - NM).min() >= -1e-9 * max(1.0, np.abs(M).max())


def test_gain_tends_to_the_nominal_sdre_gain_as_a2_plus_b2_grows():
    """gamma0 = 0 (H = M = 0): Rbar's auxiliary block -> inf removes the extra channel."""
    arm = _arm()
    x = _state(np.random.default_rng(5))
    c = 5.0
    A, B = arm.sdc(x[:3], x[3:])
    P_nom = solve_care(A, B, c**2 * QHAT, RHAT)
    K_nom = np.linalg.solve(RHAT, B.T @ P_nom)
    errs = []
    for b in (1.0, 10.0, 100.0, 1000.0):
        ctrl = RobustSDRE([arm], [QHAT], [RHAT], a=1.0, b=b, c=c, gamma0=[0.0] * 6, eps=0.0)
        (K,) = ctrl.gains(x)
        errs.append(np.abs(K - K_nom).max() / np.abs(K_nom).max())
    assert all(e2 < e1 for e1, e2 in itertools.pairwise(errs))
    assert errs[-1] < 1e-4


def test_auxiliary_riccati_residual_is_small():
    arm = _arm()
    x = _state(np.random.default_rng(7))
    ctrl = RobustSDRE([arm], [QHAT], [RHAT], gamma0=GAMMA0)
    (P,) = ctrl.design(x)
    A, B = arm.sdc(x[:3], x[3:])
    Bbar = np.hstack([B, 0.5 * np.vstack([np.eye(3), np.zeros((3, 3))])])
    Rbar = np.diag([*np.diag(RHAT), *[15.0**2 + 30.0**2] * 3])
    H, M = ctrl.bounds(0, x)
    Qbar = H + 15.0**2 * M + 25.0 * QHAT
    assert care_residual(A, Bbar, Qbar, Rbar, P) < 1e-9


def test_overall_and_independent_policies_give_the_same_gains():
    arms = [_arm(), PlanarArm(ArmParams(base=(0.5, 0.0), inertias=(1.0, 0.5, 0.2)))]
    rng = np.random.default_rng(11)
    x = np.concatenate([_state(rng), _state(rng)])
    kw = dict(gamma0=GAMMA0)
    Rs = [RHAT, np.diag([1e-3] * 3)]
    Kov = RobustSDRE(arms, [QHAT, QHAT], Rs, policy="overall", **kw).gains(x)
    Kin = RobustSDRE(arms, [QHAT, QHAT], Rs, policy="independent", **kw).gains(x)
    for a, b in zip(Kov, Kin):
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8 * np.abs(a).max())


def test_update_logs_theorem_margin_and_robust_input():
    arm = _arm()
    ctrl = RobustSDRE([arm], [QHAT], [RHAT], gamma0=GAMMA0, theorem_every=1)
    x = _state(np.random.default_rng(2))
    ref = Reference(x[:3] + 0.01, np.zeros(3), np.zeros(3))
    u = ctrl.update(0.0, x, ref)
    d = ctrl.diagnostics
    assert u.shape == (3,) and np.all(np.isfinite(u))
    np.testing.assert_allclose(d["u_feedback"], u)  # no compensation given
    (P,) = ctrl.P
    e = np.concatenate([x[:3] - ref.position, x[3:]])
    Omega = -(0.5 / 1125.0) * P[:3]
    np.testing.assert_allclose(d["u_robust"], Omega @ e)
    T = 25.0 * QHAT - 2 * 1125.0 * Omega.T @ Omega
    assert d["theorem_margin"][0] == pytest.approx(np.linalg.eigvalsh(T)[0])


def test_bad_design_values_are_config_errors():
    arm = _arm()
    with pytest.raises(ConfigError) as info:
        RobustSDRE([arm], [QHAT], [RHAT], alpha=-1.0)
    assert info.value.field == "controller.alpha"
    with pytest.raises(ConfigError) as info:
        vertex_parameters(arm, [0.3, 0.1, -0.05, 0.5, 0.3, 0.2])
    assert info.value.field == "uncertainty.gamma0[2]"


def test_scenario_policies_give_the_same_closed_loop():
    """Block-diagonal model: per-arm and overall Riccati equations, same run."""
    sc = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.2})
    a = sc.run()
    b = with_overrides(sc, {"controller.policy": "independent"}).run()
    assert a.status.ok and b.status.ok
    np.testing.assert_allclose(a.input_applied, b.input_applied, rtol=1e-7, atol=1e-7)


def test_two_arms_with_compensation_use_the_plant_state_order():
    """Plant state [qL, qR, qdL, qdR]: each arm's feedback and u_add at its own joints."""
    from cooplift.controllers.compensation import DualArmCompensation

    arms = [_arm(), PlanarArm(ArmParams(base=(0.5, 0.0), inertias=(1.0, 0.5, 0.2)))]
    comp = DualArmCompensation(arms)
    ctrl = RobustSDRE(arms, [QHAT, QHAT], [RHAT, RHAT], gamma0=GAMMA0, compensation=comp)
    rng = np.random.default_rng(9)
    x = np.concatenate([rng.uniform(-2, 2, 6), rng.normal(size=6)])
    ref = Reference(x[:6] + 0.01, np.zeros(6), np.zeros(6))
    u = ctrl.update(0.0, x, ref)
    for k, arm in enumerate(arms):
        q, qd = x[3 * k : 3 * k + 3], x[6 + 3 * k : 9 + 3 * k]
        single = RobustSDRE([arm], [QHAT], [RHAT], gamma0=GAMMA0)
        u_k = single.update(
            0.0, np.concatenate([q, qd]), Reference(q + 0.01, np.zeros(3), np.zeros(3))
        )
        want = u_k + arm.gravity(q) + arm.friction_nonviscous(qd)
        np.testing.assert_allclose(u[3 * k : 3 * k + 3], want, rtol=1e-8, atol=1e-8)
