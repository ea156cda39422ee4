"""The minimum-effort split of an object's wrench between any number of arms is one
kernel (:func:`cooplift.controllers._compensation_kernels.narm_shares`), used by
:class:`~cooplift.controllers.compensation.DualArmCompensation` for every number of arms
other than two; the plain-NumPy ``shares_reference`` (on
:func:`~cooplift.plants.dual_arm.min_effort_split`) is its oracle.

Theory: the shares sum, through each grasp's transport, to the object wrench the desired
motion needs (SPEC §6 eq. 26), and no share in the null space of that constraint lowers
the total effort ``sum ||tau_k - J_k^T f_k||^2`` (eq. 27).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cooplift.controllers.compensation import DualArmCompensation
from cooplift.plants.arm import ArmParams, PlanarArm
from cooplift.plants.dual_arm import ObjectParams, grasp_transport
from cooplift.protocols import Reference


def _team(n: int, rng):
    angles = [2 * math.pi * k / n for k in range(n)]
    arms = [PlanarArm(ArmParams(base=(math.cos(a), math.sin(a)))) for a in angles]
    q = rng.uniform(-1.0, 1.0, 3 * n)
    ref = Reference(q, rng.normal(0.0, 0.5, 3 * n), rng.normal(0.0, 2.0, 3 * n))
    return arms, ref


def _geometry(arms, ref, share_inertia):
    Js, taus, poses = [], [], []
    for k, arm in enumerate(arms):
        q, qd = ref.position[3 * k : 3 * k + 3], ref.velocity[3 * k : 3 * k + 3]
        qdd = ref.acceleration[3 * k : 3 * k + 3]
        Js.append(arm.jacobian(q))
        taus.append(arm.inverse_dynamics(q, qd, qdd if share_inertia else 0.0 * qdd))
        poses.append(arm.forward_kinematics(q))
    centre = np.mean([p[:2] for p in poses], axis=0)
    Ws = [grasp_transport(p[:2] - centre) for p in poses]
    return Js, Ws, taus


@pytest.mark.parametrize("n", [1, 3, 4, 5])
@pytest.mark.parametrize("share_inertia", [False, True])
def test_kernel_split_of_n_arms_equals_the_numpy_oracle(n, share_inertia):
    rng = np.random.default_rng(n)
    arms, ref = _team(n, rng)
    comp = DualArmCompensation(
        arms, ObjectParams(mass=3.0, inertia=0.2), share_inertia=share_inertia
    )
    assert comp.compiled_reason() == "" and comp.kernel_args() is not None
    got = comp.shares(ref)
    want = comp.shares_reference(ref)
    assert np.abs(want).max() > 1.0
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("n", [3, 4])
def test_shares_carry_the_object_and_minimise_the_effort(n):
    rng = np.random.default_rng(10 + n)
    arms, ref = _team(n, rng)
    comp = DualArmCompensation(arms, ObjectParams(mass=2.0, inertia=0.1))
    f = comp.shares(ref)
    Js, Ws, taus = _geometry(arms, ref, False)
    # eq. 26: sum_k W_k f_k is the object's wrench; its reference value from the oracle's f
    f_ref = comp.shares_reference(ref)
    total = sum(W @ fk for W, fk in zip(Ws, f))
    np.testing.assert_allclose(total, sum(W @ fk for W, fk in zip(Ws, f_ref)), atol=1e-10)

    def effort(shares):
        return sum(float(np.sum((t - J.T @ s) ** 2)) for t, J, s in zip(taus, Js, shares))

    # eq. 27: moving wrench between two grasps (keeping sum W f) never lowers the effort
    base = effort(f)
    for _ in range(20):
        d = rng.normal(size=3)
        g = f.copy()
        g[0] += np.linalg.solve(Ws[0], d)
        g[1] -= np.linalg.solve(Ws[1], d)
        np.testing.assert_allclose(sum(W @ gk for W, gk in zip(Ws, g)), total, atol=1e-9)
        assert effort(g) >= base - 1e-9 * max(1.0, base)


def test_compensation_of_n_arms_is_the_unloaded_term_minus_the_share():
    # u_add,k = G_k + b_nv,k - J_k^T f_k: the object enters through its share only
    rng = np.random.default_rng(7)
    arms, ref = _team(3, rng)
    comp = DualArmCompensation(arms, ObjectParams(mass=2.5, inertia=0.15))
    bare = DualArmCompensation(arms, None)
    x = np.concatenate([ref.position, ref.velocity])
    du = comp(0.0, x, ref) - bare(0.0, x, ref)
    f = comp.shares_reference(ref)
    for k, arm in enumerate(arms):
        want = -arm.jacobian(ref.position[3 * k : 3 * k + 3]).T @ f[k]
        np.testing.assert_allclose(du[3 * k : 3 * k + 3], want, rtol=1e-9, atol=1e-9)


def test_no_object_gives_no_shares_and_a_massless_one_shares_the_arms_own_loads():
    arms, ref = _team(3, np.random.default_rng(1))
    np.testing.assert_array_equal(DualArmCompensation(arms, None).shares(ref), np.zeros((3, 3)))
    # a held object of no mass still couples the arms: f_e = 0, internal wrenches remain
    comp = DualArmCompensation(arms, ObjectParams(mass=0.0, inertia=0.0))
    want = comp.shares_reference(ref)
    assert np.abs(want).max() > 0.1
    np.testing.assert_allclose(comp.shares(ref), want, rtol=1e-11, atol=1e-11)
