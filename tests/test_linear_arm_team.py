"""``cooplift.linear`` on the ``arm_team`` kind: the closed chain and its SDRE closed loop.

Oracles: independent central differences of the plant (Richardson-extrapolated), the
convergence of plain central differences to the zero-step limit as ``h^2``, the
kinematics (rates integrate to positions; the grasps hold at the acceleration level),
Gauss's principle (the joints' acceleration response to joint torques is symmetric
positive semi-definite of the chain's rank) and the SDRE gain (the closed loop's rate
columns are the plant's minus ``B K``).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("control")
pytest.importorskip("pinocchio")

from cooplift.linear import closed_loop_statespace, linearize
from cooplift.plants import _chain_kernels as CK
from cooplift.scenarios import load_scenario, with_overrides


@pytest.fixture(scope="module")
def operating_point():
    """two-panda-box at rest on its start pose, under the SDRE's holding torques."""
    sc = with_overrides(load_scenario("two-panda-box"), {"sim.t_final": 0.1})
    prep = sc.prepare()
    x0 = np.asarray(prep.x0, float)
    u0 = prep.controller.update(0.0, x0.copy(), prep.trajectory(0.0))
    return sc, prep.plant, x0, np.asarray(prep.plant.actuate(x0, u0)[0])


def _richardson(f, z, h):
    """Central differences at h and h/2, extrapolated (error O(h^4))."""

    def central(hh):
        cols = []
        for j in range(z.size):
            zp, zm = z.copy(), z.copy()
            zp[j] += hh
            zm[j] -= hh
            cols.append((f(zp) - f(zm)) / (2 * hh))
        return np.array(cols).T

    return (4 * central(h / 2) - central(h)) / 3


def test_linearize_equals_finite_differences_of_the_plant(operating_point):
    _, plant, x0, u0 = operating_point
    sys = linearize(plant, x0, u0)
    A_fd = _richardson(lambda z: plant.derivative(0.0, z, u0, None), x0, 1e-4)
    B_fd = _richardson(lambda z: plant.derivative(0.0, x0, z, None), u0, 1e-2)
    scale_A, scale_B = np.abs(sys.A).max(), np.abs(sys.B).max()
    assert np.abs(sys.A - A_fd).max() <= 1e-6 * scale_A
    assert np.abs(sys.B - B_fd).max() <= 1e-8 * scale_B
    assert sys.state_labels[0].startswith("arm0") and len(sys.input_labels) == plant.n_inputs


def test_plain_central_differences_converge_to_the_zero_step_limit(operating_point):
    """linearize(step=h) differs from the zero-step limit by O(h^2): halving h quarters it."""
    _, plant, x0, u0 = operating_point
    exact = linearize(plant, x0, u0).A
    gaps = [np.abs(linearize(plant, x0, u0, step=h).A - exact).max() for h in (4e-3, 2e-3)]
    assert gaps[0] > 1e-9 * np.abs(exact).max()
    assert gaps[1] / gaps[0] == pytest.approx(0.25, rel=0.1)


def test_linearised_chain_keeps_its_kinematics_and_obeys_gauss(operating_point):
    _, plant, x0, u0 = operating_point
    team = plant.team
    n = team.n
    sys = linearize(plant, x0, u0)
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    iq, ip = slice(0, n), slice(n, n + 3)
    iqd, iv = slice(n + 7, 2 * n + 7), slice(2 * n + 7, 2 * n + 10)
    # rates integrate to positions; torques act on accelerations only
    np.testing.assert_allclose(A[iq, iqd], np.eye(n), atol=1e-9)
    np.testing.assert_allclose(A[ip, iv], np.eye(3), atol=1e-9)
    assert np.abs(B[: n + 7]).max() <= 1e-9 * np.abs(B).max()
    # a torque's change of acceleration keeps every grasp: J_k dqdd_k = A_k dnudot_o
    Bq, Bnu = B[iqd], B[2 * n + 7 :]
    q = x0[:n]
    R_o = team.unpack(x0)["R_o"]
    J = np.empty((6, n))
    for k in range(team.n_arms):
        CK.frame_jacobian(team.topo, team.body, q, team.tips[k], team.tipR[k], team.tipp[k], J)
        r = R_o @ team.gp[k]
        T = np.eye(6)
        T[0, 4], T[0, 5], T[1, 3], T[1, 5], T[2, 3], T[2, 4] = r[2], -r[1], -r[2], r[0], r[1], -r[0]
        s = team.arm_slice(k)
        gap = J[:, s] @ Bq[s] - T @ Bnu
        assert np.abs(gap).max() <= 1e-7 * np.abs(J[:, s] @ Bq[s]).max()
    # Gauss: the joints' response to joint torques is symmetric positive semi-definite, of
    # rank n + 6 - 6 N (the chain's degrees of freedom)
    np.testing.assert_allclose(Bq, Bq.T, atol=1e-8 * np.abs(Bq).max())
    ev = np.linalg.eigvalsh(0.5 * (Bq + Bq.T))
    assert ev.min() >= -1e-8 * ev.max()
    assert int(np.sum(ev > 1e-6 * ev.max())) == n + 6 - 6 * team.n_arms


def test_closed_loop_rate_columns_are_the_plant_minus_b_k(operating_point):
    """At rest on the reference, the closed loop's joint-rate columns are
    A_plant - B K_rates (+ the compensated Coulomb friction's slope): the SDRE's gain."""
    sc, plant, x0, u0 = operating_point
    team = plant.team
    n = team.n
    cl = closed_loop_statespace(sc)
    Ap = np.asarray(linearize(plant, x0, u0).A)
    Bp = np.asarray(cl.B)
    prep = sc.prepare()
    K = prep.controller.gain(x0)  # arm-major (n, 2n)
    Kp = np.empty_like(K)
    Kp[:, prep.controller.model.to_arm_major] = K  # plant order [q; qd]
    slope = np.diag(team.fric[:, 1] / team.fric[:, 2])  # d/dqd of friction tanh(qd / eps)
    iqd = slice(n + 7, 2 * n + 7)
    expect = Ap[:, iqd] + Bp @ (-Kp[:, n:] + slope)
    got = np.asarray(cl.A)[:, iqd]
    assert np.abs(got - expect).max() <= 1e-5 * np.abs(expect).max()
    assert cl.input_labels[0].startswith("w_")
