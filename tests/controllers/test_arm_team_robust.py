"""Robust SDRE and MiSS of URDF arm teams (:mod:`cooplift.controllers.arm_team_robust`).

Oracles: SciPy's CARE on the auxiliary system linearised by Pinocchio's analytical
derivatives (one arm holding the object is exactly the design model); the nominal SDRE
as the limit of a vanishing unmatched channel; each vertex's ``dA`` from the design
model of the perturbed team (another path than the bounds' own); the closed-form
solution of ``sdot = -K_sigma sat(s / Phi) + d``.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

pin = pytest.importorskip("pinocchio")

from cooplift.controllers.arm_team import TeamDesignModel, TeamSDRE  # noqa: E402
from cooplift.controllers.arm_team_robust import TeamMiSS, TeamRobustSDRE  # noqa: E402
from cooplift.plants import _chain_kernels as CK  # noqa: E402
from cooplift.plants.arm_team import ArmTeam, ArmTeamPlant, TeamObject, rpy_matrix  # noqa: E402
from cooplift.plants.arm_team_uncertainty import TeamParameterErrors, scaled_team  # noqa: E402
from cooplift.plants.urdf_model import read_urdf, reduced_pinocchio_model  # noqa: E402
from cooplift.protocols import Reference  # noqa: E402
from cooplift.sim.loop import rk4_step  # noqa: E402

OBJ = TeamObject(3.0, (0.2, 0.3, 0.15))
GRASP = (rpy_matrix([-np.pi / 2, 0, 0]), np.array([0.0, -0.15, 0.0]))
Q_REST = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])


def _one_panda():
    arm = read_urdf("panda")
    team = ArmTeam([arm], [GRASP], OBJ)
    pm = reduced_pinocchio_model(arm.urdf, arm.tip_frame)
    fr = pm.frames[pm.getFrameId(arm.tip_frame)]
    obj_in_tip = pin.SE3(GRASP[0], GRASP[1]).inverse()
    Y = pin.Inertia(OBJ.mass, np.zeros(3), OBJ.inertia_matrix)
    pm.appendBodyToJoint(fr.parentJoint, Y, fr.placement * obj_in_tip)
    return team, pm


def _state(team, q, qd=None):
    """A plant state with the object where the grasp puts it (and its twist if ``qd``)."""
    R, p = np.empty((3, 3)), np.empty(3)
    CK.frame_placement(team.topo, team.body, q, team.tips[0], team.tipR[0], team.tipp[0], R, p)
    R_o = R @ team.gR[0].T
    return team.pack(q, p - R_o @ team.gp[0], R_o)


def _weights(n):
    Qhat = np.diag([16.0] * n + [0.16] * n)  # c^2 Qhat = diag(400, 4) with c = 5
    effort = np.array([87.0] * 4 + [12.0] * 3)
    return Qhat, np.diag(100.0 / effort**2)


def _linearised(team, pm, q):
    """``(A, B)`` of the gravity-compensated arm + object at rest (Pinocchio)."""
    pd = pm.createData()
    n = team.n
    G = pin.computeGeneralizedGravity(pm, pd, q)
    dG = pin.computeGeneralizedGravityDerivatives(pm, pd, q)
    pin.computeABADerivatives(pm, pd, q, np.zeros(n), G)
    Minv = np.triu(pd.Minv) + np.triu(pd.Minv, 1).T
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = pd.ddq_dq + Minv @ dG
    A[n:, n:] = pd.ddq_dv - Minv @ np.diag(team.fric[:, 0])
    return A, np.vstack([np.zeros((n, n)), Minv])


def test_zero_uncertainty_bounds_are_eps():
    team, _ = _one_panda()
    model = TeamDesignModel(team, "team")
    Qhat, Rhat = _weights(team.n)
    x = _state(team, Q_REST)
    x[team.n + 7 : 2 * team.n + 7] = 0.3  # a moving state: C does not vanish
    for eps in (0.0, 1e-6):
        rob = TeamRobustSDRE(model, Qhat, Rhat, eps=eps)
        assert rob.vertex_gammas.shape == (0, 3)
        H, M = rob.bounds(x)
        assert np.array_equal(H, eps * np.eye(2 * team.n))
        assert np.array_equal(M, eps * np.eye(2 * team.n))


def test_robust_gain_at_rest_without_uncertainty_is_the_auxiliary_lqr_gain():
    """With no uncertainty and eps = 0, at rest the design is the LQR problem of the
    auxiliary system (A, [B, alpha (I - B B#)]) with Qbar = c^2 Qhat, Rbar =
    diag(Rhat, (a^2 + b^2) I), linearised by Pinocchio and solved by SciPy."""
    team, pm = _one_panda()
    n = team.n
    A, B = _linearised(team, pm, Q_REST)
    Qhat, Rhat = _weights(n)
    a, b, c, alpha = 15.0, 30.0, 5.0, 0.5
    Bbar = np.hstack([B, alpha * np.vstack([np.eye(n), np.zeros((n, n))])])
    Rbar = scipy.linalg.block_diag(Rhat, (a * a + b * b) * np.eye(n))
    P = scipy.linalg.solve_continuous_are(A, Bbar, c * c * Qhat, Rbar)
    K_ref = np.linalg.solve(Rhat, B.T @ P)
    rob = TeamRobustSDRE(TeamDesignModel(team, "team"), Qhat, Rhat, eps=0.0)
    K = rob.gain(_state(team, Q_REST))
    assert np.abs(K - K_ref).max() <= 1e-7 * np.abs(K_ref).max()


def test_robust_gain_tends_to_the_nominal_sdre_gain_as_alpha_vanishes():
    """The unmatched channel adds alpha^2 / (a^2 + b^2) E E' to B R^-1 B': the robust gain
    differs from the nominal SDRE gain (Q = c^2 Qhat) by O(alpha^2)."""
    team, _ = _one_panda()
    model = TeamDesignModel(team, "team")
    Qhat, Rhat = _weights(team.n)
    x = _state(team, Q_REST)
    K_nom = TeamSDRE(model, 25.0 * Qhat, Rhat).gain(x)
    gaps = []
    for alpha in (0.4, 0.2, 0.1):
        K = TeamRobustSDRE(model, Qhat, Rhat, alpha=alpha, eps=0.0).gain(x)
        gaps.append(np.abs(K - K_nom).max() / np.abs(K_nom).max())
    assert gaps[0] > 1e-6  # the channel does change the gain
    for big, small in itertools.pairwise(gaps):
        assert small / big == pytest.approx(0.25, rel=0.05)


def test_bounds_dominate_every_vertex():
    """H and M are positive semi-definite and above each vertex's N_H, N_M (Loewner),
    with each vertex's dA taken from the design model of the perturbed team."""
    arm = read_urdf("panda")
    team = ArmTeam([replace(arm, damping=np.full(7, 0.5))], [GRASP], OBJ)  # friction to perturb
    unc = TeamParameterErrors(mass=0.3, inertia=0.2, friction=0.5)
    model = TeamDesignModel(team, "team")
    Qhat, Rhat = _weights(team.n)
    rob = TeamRobustSDRE(model, Qhat, Rhat, uncertainty=unc, alpha=0.5, eps=0.0)
    assert rob.vertex_gammas.shape == (7, 3)
    x = _state(team, Q_REST)
    x[team.n + 7 : 2 * team.n + 7] = np.linspace(-0.5, 0.5, 7)
    H, M = rob.bounds(x)
    A0, B0 = model.sdc(x)
    Bsharp = np.linalg.pinv(B0)
    tol = 1e-9 * max(np.abs(H).max(), np.abs(M).max())
    for g in rob.vertex_gammas:
        Av, _ = TeamDesignModel(scaled_team(team, g), "team").sdc(x)
        dA = Av - A0
        assert np.abs(dA).max() > 0
        NH = (Bsharp @ dA).T @ Rhat @ (Bsharp @ dA)
        NM = dA.T @ dA / 0.5**2
        assert np.linalg.eigvalsh(H - NH).min() >= -tol
        assert np.linalg.eigvalsh(M - NM).min() >= -tol


def test_scaled_team_equals_pinocchio_with_scaled_inertias():
    """The plant's perturbed arms: masses and inertias scaled in Pinocchio's model give
    the same mass matrix and gravity as the scaled kernel arrays."""
    arm = read_urdf("panda")
    team = ArmTeam([arm], [GRASP], OBJ)
    gamma = np.array([[0.1, 0.2, 0.3, 0.0, 0.5, 0.1, 0.2], [0.3] * 7, [0.0] * 7])
    pert = scaled_team(team, gamma)
    pm = reduced_pinocchio_model(arm.urdf, arm.tip_frame)
    for j in range(1, pm.njoints):
        Y = pm.inertias[j]
        i = j - 1
        pm.inertias[j] = pin.Inertia(
            Y.mass * (1 + gamma[0, i]), Y.lever, Y.inertia * (1 + gamma[1, i])
        )
    pd = pm.createData()
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = rng.uniform(arm.lower, arm.upper)
        M = np.empty((7, 7))
        CK.crba(pert.topo, pert.body, q, M)
        M_ref = pin.crba(pm, pd, q)
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
        assert np.abs(M - M_ref).max() <= 1e-10 * np.abs(M_ref).max()
        G = np.empty(7)
        CK.rnea(pert.topo, pert.body, pert.gravity, q, np.zeros(7), np.zeros(7), G)
        G_ref = pin.computeGeneralizedGravity(pm, pd, q)
        assert np.abs(G - G_ref).max() <= 1e-10 * np.abs(G_ref).max()
    with pytest.raises(Exception, match="uncertainty"):
        scaled_team(team, np.zeros((3, 5)))


def test_independent_policy_gain_is_block_diagonal():
    pa = read_urdf("panda")
    arms = [
        pa.placed(rpy_matrix([0, 0, np.pi / 2]), [0.0, -0.55, 0.0]),
        pa.placed(rpy_matrix([0, 0, -np.pi / 2]), [0.0, 0.55, 0.0]),
    ]
    grasps = [GRASP, (rpy_matrix([-np.pi / 2, 0, np.pi]), np.array([0.0, 0.15, 0.0]))]
    team = ArmTeam(arms, grasps, OBJ)
    x = team.rest_state(np.eye(3), [0.0, 0.0, 0.45])
    n = team.n
    Qhat = np.diag([16.0] * (2 * n))
    Rhat = np.eye(n) * 1e-2
    unc = TeamParameterErrors(mass=0.2)
    ind = TeamRobustSDRE(TeamDesignModel(team, "independent"), Qhat, Rhat, uncertainty=unc)
    whole = TeamRobustSDRE(TeamDesignModel(team, "team"), Qhat, Rhat, uncertainty=unc)
    Ki, Kw = ind.gain(x), whole.gain(x)
    assert not Ki[:7, 14:].any() and not Ki[7:, :14].any()
    assert np.abs(Kw[:7, 14:]).max() > 1e-3 * np.abs(Kw).max()
    Km = TeamMiSS(TeamDesignModel(team, "independent"), 25 * Qhat, Rhat).gain(x)
    assert not Km[:7, 14:].any() and not Km[7:, :14].any()


def _surface(t, d, ks, phi, t_off):
    """Closed form of sdot = -ks sat(s / phi) + d for t < t_off, d = 0 after; s(0) = 0,
    |d| < ks (s stays inside the layer: sdot = -(ks / phi) (s - phi d / ks))."""
    lam = ks / phi
    s_on = lambda tt: (phi * d / ks) * (1.0 - np.exp(-lam * tt))  # noqa: E731
    return s_on(t) if t < t_off else s_on(t_off) * np.exp(-lam * (t - t_off))


def test_miss_sliding_variable_follows_its_law():
    """One Panda holding the object (the design model is exact), resting reference, a
    matched torque disturbance d for 0.2 s: the surface rises to phi d / k_sigma with
    time constant phi / k_sigma, then decays to zero with the same time constant."""
    team, _ = _one_panda()
    team.fric[:, 1] = 0.0  # the Coulomb term's tanh is compensated, but keep it exact
    n = team.n
    x = _state(team, Q_REST)
    ks, phi, dt, t_off = 2.0, 0.2, 1e-3, 0.2  # time constant 0.1 s
    d = np.array([0.8, -0.5, 0.4, 0.6, -0.3, 0.2, 0.1])
    ctrl = TeamMiSS(
        TeamDesignModel(team, "team"),
        np.diag([400.0] * n + [4.0] * n),
        np.eye(n) * 1e-2,
        k_sigma=ks,
        phi=phi,
        dt=dt,
    )
    ref = Reference(Q_REST.copy(), np.zeros(n), np.zeros(n))
    worst = 0.0
    for i in range(500):
        t = i * dt
        u = ctrl.update(t, x, ref)
        s = ctrl.diagnostics["sliding_surface"]
        expected = np.array([_surface(t, di, ks, phi, t_off) for di in d])
        worst = max(worst, np.abs(s - expected).max())
        di = d if t < t_off else np.zeros(n)
        x = rk4_step(lambda _t, xx, u=u + di: team.derivative(xx, u), t, x, dt)
    assert np.abs(ctrl.diagnostics["sliding_surface"]).max() < 0.06 * phi * np.abs(d).max() / ks
    # the discrete surface lags the continuous one by about one period (lam dt = 1 %)
    assert worst <= 0.03 * phi * np.abs(d).max() / ks


def test_miss_without_disturbance_keeps_the_surface_at_zero_and_regulates():
    """Started off the reference, the exact model's surface stays at s = 0 (no reaching
    phase) while the nominal SDRE gain brings the joints back."""
    team, _ = _one_panda()
    team.fric[:, 1] = 0.0
    n = team.n
    e0 = np.array([0.02, -0.01, 0.015, 0.01, -0.02, 0.01, 0.02])
    x = _state(team, Q_REST + e0)
    ctrl = TeamMiSS(
        TeamDesignModel(team, "team"),
        np.diag([400.0] * n + [4.0] * n),
        np.eye(n) * 1e-2,
        k_sigma=2.0,
        phi=0.2,
    )
    ref = Reference(Q_REST.copy(), np.zeros(n), np.zeros(n))
    smax = 0.0
    for i in range(1000):
        u = ctrl.update(i * 1e-3, x, ref)
        smax = max(smax, np.abs(ctrl.diagnostics["sliding_surface"]).max())
        x = rk4_step(lambda _t, xx, u=u: team.derivative(xx, u), i * 1e-3, x, 1e-3)
    assert np.abs(x[:n] - Q_REST).max() < 0.05 * np.abs(e0).max()
    # s = Mbar (e_rate - int of the nominal closed loop): zero up to Euler's O(dt) drift
    assert smax < 1e-2 * 0.2


@pytest.mark.parametrize("kind", ["robust", "robust, uncertain plant", "miss"])
def test_closed_loop_holds_the_box_with_two_pandas(kind):
    """Two Pandas under either law hold the box at rest on the exact closed chain: within
    1 mm on the nominal plant; with arms 20 % heavier and 50 % more friction than the
    design model (no integral action: the heavier arms sag) within the kind's
    E_max = 0.04 m.  No torque saturates and the
    grasps stay closed."""
    pa = read_urdf("panda")
    arms = [
        pa.placed(rpy_matrix([0, 0, np.pi / 2]), [0.0, -0.55, 0.0]),
        pa.placed(rpy_matrix([0, 0, -np.pi / 2]), [0.0, 0.55, 0.0]),
    ]
    grasps = [GRASP, (rpy_matrix([-np.pi / 2, 0, np.pi]), np.array([0.0, 0.15, 0.0]))]
    team = ArmTeam(arms, grasps, OBJ)
    x0 = team.rest_state(np.eye(3), [0.0, 0.0, 0.45])
    n = team.n
    model = TeamDesignModel(team, "team")
    effort = np.concatenate([a.effort_limit for a in team.arms])
    Q = np.diag([400.0 if i % 14 < 7 else 4.0 for i in range(2 * n)])
    R = np.diag(100.0 / effort**2)
    unc = TeamParameterErrors(mass=0.2, friction=0.5)
    plant = ArmTeamPlant(team)
    if kind.startswith("robust"):
        ctrl = TeamRobustSDRE(model, Q / 25.0, R, uncertainty=unc)
        if kind.endswith("plant"):
            plant = ArmTeamPlant(scaled_team(team, [0.2, 0.0, 0.5]))
    else:
        ctrl = TeamMiSS(model, Q, R, k_sigma=0.05 * effort, phi=0.02)
    ref = Reference(x0[:n].copy(), np.zeros(n), np.zeros(n))
    x = x0
    errs = []
    for i in range(300):
        u, sat = plant.actuate(x, ctrl.update(i * 1e-3, x, ref))
        assert not sat.any()
        x = rk4_step(lambda _t, xx, u=u: plant.derivative(_t, xx, u, None), i * 1e-3, x, 1e-3)
        errs.append(np.abs(plant.task_output(x) - plant.task_output(x0)).max())
    bound = 0.04 if kind.endswith("plant") else 1e-3
    assert max(errs) < bound
    assert plant.monitor(0.0, x)["grasp_error"].max() < 1e-8
    assert np.isfinite(ctrl.diagnostics["riccati_held"]).all()


def _two_pandas():
    pa = read_urdf("panda")
    arms = [
        pa.placed(rpy_matrix([0, 0, np.pi / 2]), [0.0, -0.55, 0.0]),
        pa.placed(rpy_matrix([0, 0, -np.pi / 2]), [0.0, 0.55, 0.0]),
    ]
    grasps = [GRASP, (rpy_matrix([-np.pi / 2, 0, np.pi]), np.array([0.0, 0.15, 0.0]))]
    team = ArmTeam(arms, grasps, OBJ)
    x = team.rest_state(np.eye(3), [0.0, 0.0, 0.45])
    n = team.n
    x[n + 7 : 2 * n + 7] = np.linspace(-0.2, 0.3, n)  # joint rates: C and the bias act
    effort = np.concatenate([a.effort_limit for a in team.arms])
    Q = np.diag([400.0 if i % 14 < 7 else 4.0 for i in range(2 * n)])
    ref = Reference(x[:n] + np.linspace(0.01, -0.02, n), np.full(n, 0.05), np.zeros(n))
    return team, x, Q, np.diag(100.0 / effort**2), effort, ref


def _error(model, x, ref):
    q, qd = model.joint_state(x)
    return np.concatenate([q - ref.position, qd - ref.velocity])[model.to_arm_major]


@pytest.mark.parametrize("policy", ["team", "independent"])
def test_robust_update_is_the_law_of_its_design(policy):
    """The kernel's command and diagnostics equal the module's formulas evaluated in NumPy on
    the inspection methods' design (SciPy's eigenvalues for the theorem's margin)."""
    team, x, Q, R, _, ref = _two_pandas()
    unc = TeamParameterErrors(mass=0.2, friction=0.5)
    model = TeamDesignModel(team, policy)
    make = lambda: TeamRobustSDRE(model, Q / 25.0, R, uncertainty=unc)  # noqa: E731
    ctrl, insp = make(), make()
    u = ctrl.update(0.0, x, ref)
    terms = model.terms(x)
    P, _, B = insp.design(x, terms)
    e = _error(model, x, ref)
    u_ref = -insp.Rhat_inv @ (B.T @ (P @ e)) + model.compensation(terms, terms["F_bias"])
    assert np.abs(u - u_ref).max() <= 1e-8 * np.abs(u_ref).max()
    Omega = -(insp._E.T @ P) / insp.ab2
    d = ctrl.diagnostics
    assert np.abs(d["u_robust"] - Omega @ e).max() <= 1e-8 * np.abs(Omega @ e).max()
    S = insp.c**2 * insp.Qhat - 2.0 * insp.ab2 * (Omega.T @ Omega)
    margin = scipy.linalg.eigvalsh(0.5 * (S + S.T))[0]
    assert abs(d["theorem_margin"][0] - margin) <= 1e-8 * np.abs(S).max()
    H, M = insp.bounds(x, terms)
    assert d["H_trace"][0] == pytest.approx(np.trace(H), rel=1e-12)
    assert d["M_trace"][0] == pytest.approx(np.trace(M), rel=1e-12)
    assert d["riccati_held"][0] == 0.0


@pytest.mark.parametrize("policy", ["team", "independent"])
def test_miss_update_is_the_law_of_its_design(policy):
    """Two steps of the kernel against the module's formulas in NumPy: the first has
    ``s = 0`` (``e(0)`` is the first error), the second the surface of one Euler step of
    ``z``, ``s = Mbar (e - e(0) - z)_rates`` and the saturated switching term."""
    team, x, Q, R, effort, ref = _two_pandas()
    model = TeamDesignModel(team, policy)
    phi = 1e-3
    make = lambda: TeamMiSS(model, Q, R, k_sigma=0.05 * effort, phi=phi)  # noqa: E731
    ctrl, insp = make(), make()
    n = team.n
    terms = model.terms(x)
    A, B = model.sdc(x, terms)
    K = insp.gain(x, terms)
    e0 = _error(model, x, ref)
    u = ctrl.update(0.0, x, ref)
    comp = model.compensation(terms, terms["F_bias"])
    u_ref = -K @ e0 + comp
    assert np.abs(u - u_ref).max() <= 1e-8 * np.abs(u_ref).max()
    assert not ctrl.diagnostics["sliding_surface"].any()
    z = 1e-3 * ((A - B @ K) @ e0)
    x1 = x.copy()
    x1[n + 7 : 2 * n + 7] += np.linspace(0.01, -0.01, n)
    terms1 = model.terms(x1)
    K1 = insp.gain(x1, terms1)
    e1 = _error(model, x1, ref)
    u = ctrl.update(1e-3, x1, ref)
    w = np.empty(2 * n)
    w[model.to_arm_major] = e1 - e0 - z
    s = terms1["Mbar"] @ w[n:]
    sw = 0.05 * effort * np.clip(s / phi, -1.0, 1.0)
    u_ref = -K1 @ e1 - sw + model.compensation(terms1, terms1["F_bias"])
    assert np.abs(ctrl.diagnostics["sliding_surface"] - s).max() <= 1e-7 * np.abs(s).max()
    assert np.abs(sw).max() > 0.0 and np.abs(s / phi).max() > 1.0  # both branches of sat
    assert np.abs(u - u_ref).max() <= 1e-8 * np.abs(u_ref).max()
    s_log = ctrl.diagnostics["sliding_surface"]
    u_switch = -(0.05 * effort * np.clip(s_log / phi, -1.0, 1.0))
    np.testing.assert_array_equal(ctrl.diagnostics["u_switch"], u_switch)


@pytest.mark.parametrize("typ", ["robust_sdre", "miss"])
@pytest.mark.parametrize("policy", ["team", "independent"])
def test_compiled_run_equals_the_python_run(typ, policy):
    """two-panda-box under either law and policy: the compiled loop and the Python loop
    agree to the last bit in every array, extra, status and metric."""
    from cooplift.scenarios import load_scenario, with_overrides
    from sim.test_engine_census import _same

    sc = with_overrides(
        load_scenario("two-panda-box"),
        {
            "sim.t_final": 0.05,
            "requirements.error_after": 0.0,
            "controller.type": typ,
            "controller.policy": policy,
        },
    )
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata["engine"] == "compiled", fast.metadata["engine_reason"]
    assert ref.metadata["engine"] == "python"
    assert fast.status.value == "completed"
    _same(fast, ref)


def test_vertices_differ_from_the_nominal_team_in_inertias_only():
    """robust_bounds computes the joints' placements once, from the nominal links: every
    vertex's team has the nominal joint axes, placements and centres of mass."""
    team, _, Q, R, _, _ = _two_pandas()
    unc = TeamParameterErrors(mass=0.3, inertia=0.2, friction=0.5)
    rob = TeamRobustSDRE(TeamDesignModel(team, "team"), Q / 25.0, R, uncertainty=unc)
    vbody = rob._params[19]
    assert vbody.shape == (7, *team.body.shape)
    inertia = [CK.MASS, *range(CK.IC, CK.IC + 9)]
    keep = [c for c in range(team.body.shape[1]) if c not in inertia]
    for v in range(vbody.shape[0]):
        np.testing.assert_array_equal(vbody[v][:, keep], team.body[:, keep])
    # ... and the vertices with a mass or inertia error have other inertias
    moved = [not np.array_equal(vbody[v], team.body) for v in range(vbody.shape[0])]
    assert moved == [bool(g[0] or g[1]) for g in rob.vertex_gammas]
