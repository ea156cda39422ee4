"""Controllers of URDF arm teams (:mod:`cooplift.controllers.arm_team`).

Oracles: Pinocchio (one arm with the object rigidly attached to its tip is exactly the
team design model of one arm: its mass matrix, gravity and linearisation), SciPy's
CARE for the LQR gain, a direct KKT solve for the minimum-effort split, and the
closed-form error dynamics of computed torque on an exact model.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

pin = pytest.importorskip("pinocchio")

from cooplift.controllers.arm_team import (  # noqa: E402
    ComputedTorquePD,
    TeamDesignModel,
    TeamSDRE,
    min_effort_shares,
)
from cooplift.plants.arm_team import (  # noqa: E402
    ArmTeam,
    ArmTeamPlant,
    TeamObject,
    rpy_matrix,
    torque_envelope,
)
from cooplift.plants.urdf_model import read_urdf, reduced_pinocchio_model  # noqa: E402
from cooplift.protocols import Reference  # noqa: E402
from cooplift.sim.loop import rk4_step  # noqa: E402

OBJ = TeamObject(3.0, (0.2, 0.3, 0.15))
GRASP = (rpy_matrix([-np.pi / 2, 0, 0]), np.array([0.0, -0.15, 0.0]))


def _one_panda():
    arm = read_urdf("panda")
    team = ArmTeam([arm], [GRASP], OBJ)
    # Pinocchio: the panda with the object as a body rigidly fixed to the tip frame
    pm = reduced_pinocchio_model(arm.urdf, arm.tip_frame)
    fr = pm.frames[pm.getFrameId(arm.tip_frame)]
    tip_in_joint = fr.placement
    obj_in_tip = pin.SE3(GRASP[0], GRASP[1]).inverse()  # object frame in the tip frame
    Y = pin.Inertia(OBJ.mass, np.zeros(3), OBJ.inertia_matrix)
    pm.appendBodyToJoint(fr.parentJoint, Y, tip_in_joint * obj_in_tip)
    return team, pm


def _state(team, q):
    """A plant state with the object where the grasp puts it."""
    R, p = np.empty((3, 3)), np.empty(3)
    from cooplift.plants import _chain_kernels as CK

    CK.frame_placement(team.topo, team.body, q, team.tips[0], team.tipR[0], team.tipp[0], R, p)
    R_o = R @ team.gR[0].T
    return team.pack(q, p - R_o @ team.gp[0], R_o)


def test_design_model_of_one_arm_is_the_arm_with_the_object(tmp_path):
    team, pm = _one_panda()
    pd = pm.createData()
    model = TeamDesignModel(team, "team")
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(team.arms[0].lower, team.arms[0].upper)
        x = _state(team, q)
        t = model.terms(x)
        M_ref = pin.crba(pm, pd, q)
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
        assert np.abs(t["Mbar"] - M_ref).max() <= 1e-10 * np.abs(M_ref).max()
        u_add = model.compensation(t, t["F_bias"])
        g_ref = pin.computeGeneralizedGravity(pm, pd, q)
        assert np.abs(u_add - g_ref).max() <= 1e-10 * np.abs(g_ref).max()


def test_sdre_gain_at_equilibrium_is_the_lqr_gain():
    """At rest the SDC pair is the linearisation of the gravity-compensated arm+object
    (from Pinocchio's analytical ABA and gravity derivatives), so the SDRE gain is the
    LQR gain (SciPy's CARE)."""
    team, pm = _one_panda()
    pd = pm.createData()
    n = team.n
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])
    x = _state(team, q)
    G = pin.computeGeneralizedGravity(pm, pd, q)
    dG = pin.computeGeneralizedGravityDerivatives(pm, pd, q)
    pin.computeABADerivatives(pm, pd, q, np.zeros(n), G)
    Minv = np.triu(pd.Minv) + np.triu(pd.Minv, 1).T
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = pd.ddq_dq + Minv @ dG  # the compensation u_add = G(q) moves with q
    A[n:, n:] = pd.ddq_dv - Minv @ np.diag(team.fric[:, 0])
    B = np.vstack([np.zeros((n, n)), Minv])
    Q = np.diag([400.0] * n + [4.0] * n)
    R = np.eye(n) * 1e-2
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K_ref = np.linalg.solve(R, B.T @ P)
    model = TeamDesignModel(team, "team")
    am = model.to_arm_major  # one arm: the identity order
    sdre = TeamSDRE(model, Q[np.ix_(am, am)], R)
    K = sdre.gain(x)
    assert np.abs(K - K_ref[:, am]).max() <= 1e-8 * np.abs(K_ref).max()


@pytest.fixture(scope="module")
def two_pandas():
    pa = read_urdf("panda")
    arms = [
        pa.placed(rpy_matrix([0, 0, np.pi / 2]), [0.0, -0.55, 0.0]),
        pa.placed(rpy_matrix([0, 0, -np.pi / 2]), [0.0, 0.55, 0.0]),
    ]
    grasps = [GRASP, (rpy_matrix([-np.pi / 2, 0, np.pi]), np.array([0.0, 0.15, 0.0]))]
    team = ArmTeam(arms, grasps, OBJ)
    return team, team.rest_state(np.eye(3), [0.0, 0.0, 0.45])


def test_policies_independent_blocks_and_coupled_team(two_pandas):
    team, x = two_pandas
    n = team.n
    Q = np.diag([400.0] * (2 * n))
    R = np.eye(n) * 1e-2
    ind = TeamSDRE(TeamDesignModel(team, "independent"), Q, R).gain(x)
    whole = TeamSDRE(TeamDesignModel(team, "team"), Q, R).gain(x)
    # independent: arm k's torques read only arm k's states (arm-major: 14 states each)
    assert not ind[:7, 14:].any() and not ind[7:, :14].any()
    assert np.abs(whole[:7, 14:]).max() > 1e-3 * np.abs(whole).max()
    # each independent block is the LQR gain of that arm's own block (SciPy)
    A, B = TeamDesignModel(team, "independent").sdc(x)
    for k in range(2):
        s, u = slice(14 * k, 14 * k + 14), slice(7 * k, 7 * k + 7)
        P = scipy.linalg.solve_continuous_are(A[s, s], B[s, u], Q[s, s], R[u, u])
        Kk = np.linalg.solve(R[u, u], B[s, u].T @ P)
        assert np.abs(ind[u, s] - Kk).max() <= 1e-8 * np.abs(Kk).max()


@pytest.mark.parametrize("policy", ["team", "independent"])
def test_sdc_form_is_its_definition(two_pandas, policy):
    """``A = [[0, I], [0, -Mbar^-1 (C + D_v)]]``, ``B = [[0], [Mbar^-1]]`` in the arm-major
    state (NumPy's inverse as the reference), for both policies' ``Mbar``."""
    team, x = two_pandas
    n = team.n
    model = TeamDesignModel(team, policy)
    rng = np.random.default_rng(11)
    x = x.copy()
    x[n + 7 : 2 * n + 7] = rng.normal(0.0, 0.5, n)  # a moving state: C is not zero
    t = model.terms(x)
    A, B = model.sdc(x, t)
    Minv = np.linalg.inv(t["Mbar"])
    A_ref = np.zeros((2 * n, 2 * n))
    A_ref[:n, n:] = np.eye(n)
    A_ref[n:, n:] = -Minv @ (t["C"] + np.diag(team.fric[:, 0]))
    B_ref = np.vstack([np.zeros((n, n)), Minv])
    am = model.to_arm_major
    assert np.abs(A - A_ref[np.ix_(am, am)]).max() <= 1e-10 * np.abs(A_ref).max()
    assert np.abs(B - B_ref[am]).max() <= 1e-10 * np.abs(B_ref).max()


def test_sdc_blocks_equal_the_whole_factorisation_bit_for_bit(two_pandas):
    """Under ``independent`` the SDC kernel factorises ``Mbar`` arm by arm; the terms it
    leaves out are exact zeros, so it equals the whole matrix's factorisation (the kernel's
    ``team`` path on the same block-diagonal ``Mbar``) to the last bit."""
    from cooplift.controllers import _arm_team_kernels as TL

    team, x = two_pandas
    n = team.n
    model = TeamDesignModel(team, "independent")
    p = model.kernel_params
    rng = np.random.default_rng(12)
    for _ in range(3):
        xs = x.copy()
        xs[:n] += rng.normal(0.0, 0.05, n)
        xs[n + 7 : 2 * n + 7] = rng.normal(0.0, 0.5, n)
        t = model.terms(xs)
        out = {}
        for code in (TL.POLICY_INDEPENDENT, TL.POLICY_TEAM):
            A, B = np.full((2 * n, 2 * n), np.nan), np.full((2 * n, n), np.nan)
            pol = np.array([code], dtype=np.int64)
            assert TL.team_sdc(t["Mbar"], t["C"], p[13], p[11], p[9], pol, A, B)
            out[code] = (A.tobytes(), B.tobytes())
        assert out[TL.POLICY_INDEPENDENT] == out[TL.POLICY_TEAM]


def test_min_effort_shares_solve_the_kkt_system():
    rng = np.random.default_rng(5)
    sizes = (7, 6, 7)
    Js = [rng.normal(size=(6, m)) for m in sizes]
    As = []
    for _ in sizes:
        A = np.eye(6)
        r = rng.normal(0, 0.2, 3)
        A[0, 4], A[0, 5], A[1, 3], A[1, 5], A[2, 3], A[2, 4] = r[2], -r[1], -r[2], r[0], r[1], -r[0]
        As.append(A)
    taus = [rng.normal(size=m) for m in sizes]
    Ws = [rng.uniform(0.5, 2.0, m) for m in sizes]
    F = rng.normal(size=6)
    shares = min_effort_shares(Js, As, taus, Ws, F)
    assert np.abs(sum(A.T @ w for A, w in zip(As, shares)) - F).max() < 1e-10
    # the same problem as one KKT system in the stacked unknowns w = (w_1, .., w_N), mu
    N = len(sizes)
    H = np.zeros((6 * N, 6 * N))
    g = np.zeros(6 * N)
    for k, (J, W, t) in enumerate(zip(Js, Ws, taus)):
        H[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = (J * W) @ J.T
        g[6 * k : 6 * k + 6] = -(J * W) @ t
    C = np.hstack([A.T for A in As])
    kkt = np.block([[H, C.T], [C, np.zeros((6, 6))]])
    sol = np.linalg.solve(kkt, np.concatenate([g, F]))
    assert np.abs(np.concatenate(shares) - sol[: 6 * N]).max() < 1e-10


def test_torque_envelope_and_actuator(two_pandas):
    team, x = two_pandas
    e, v = np.array([87.0, 12.0]), np.array([2.175, 2.61])
    lo, hi = torque_envelope(e, v, np.zeros(2))
    assert list(lo) == [-87.0, -12.0] and list(hi) == [87.0, 12.0]
    lo, hi = torque_envelope(e, v, v)  # at the velocity limit: half the effort forwards
    np.testing.assert_allclose(hi, e / 2)
    np.testing.assert_allclose(lo, -e)
    plant = ArmTeamPlant(team)
    u = np.full(team.n, 100.0)
    applied, sat = plant.actuate(x, u)
    effort = np.concatenate([a.effort_limit for a in team.arms])
    np.testing.assert_array_equal(applied, np.minimum(u, effort))
    np.testing.assert_array_equal(sat, u > effort)


def test_computed_torque_error_follows_its_linear_dynamics():
    """One arm holding the object is exactly the design model: computed torque leaves
    e'' + kd e' + kp e = 0, up to the zero-order hold of the control (0.1 ms here)."""
    team, _ = _one_panda()
    team.fric[:, 1] = 0.0
    q_d = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])
    e0 = np.array([0.02, -0.01, 0.015, 0.01, -0.02, 0.01, 0.02])
    x = _state(team, q_d + e0)
    kp, kd = 100.0, 20.0  # critically damped: e(t) = e0 (1 + 10 t) exp(-10 t)
    ctrl = ComputedTorquePD(TeamDesignModel(team, "team"), kp, kd)
    n = team.n
    ref = Reference(q_d, np.zeros(n), np.zeros(n))
    dt = 1e-4
    for i in range(2000):
        u = ctrl.update(i * dt, x, ref)
        x = rk4_step(lambda _t, xx, u=u: team.derivative(xx, u), i * dt, x, dt)
    t = 2000 * dt
    expected = e0 * (1.0 + 10.0 * t) * np.exp(-10.0 * t)
    assert np.abs(x[:n] - q_d - expected).max() <= 1e-3 * np.abs(e0).max()


def test_sdre_holds_the_box(two_pandas):
    """Two Pandas under the team SDRE hold the 3 kg box at rest for 0.5 s: the object stays
    within 1 mm, no torque saturates, the grasps stay closed."""
    team, x0 = two_pandas
    n = team.n
    model = TeamDesignModel(team, "team")
    Q = np.diag([400.0 if i % 14 < 7 else 4.0 for i in range(2 * n)])
    ctrl = TeamSDRE(model, Q, np.eye(n) * 1e-2)
    plant = ArmTeamPlant(team)
    ref = Reference(x0[:n].copy(), np.zeros(n), np.zeros(n))
    x = x0
    for i in range(500):
        u, sat = plant.actuate(x, ctrl.update(i * 1e-3, x, ref))
        assert not sat.any()
        x = rk4_step(lambda _t, xx, u=u: plant.derivative(_t, xx, u, None), i * 1e-3, x, 1e-3)
    assert np.abs(plant.task_output(x) - plant.task_output(x0)).max() < 1e-3
    assert plant.monitor(0.0, x)["grasp_error"].max() < 1e-8
