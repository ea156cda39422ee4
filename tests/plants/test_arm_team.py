"""The closed chain of N URDF arms holding one object (:mod:`cooplift.plants.arm_team`).

Oracles: Pinocchio's ``constraintDynamics`` on a model of the same arms plus a
free-flying object with one 6-D rigid constraint per grasp (exact KKT: no
proximal damping, no Baumgarte); theory: a frictionless unforced chain conserves
energy, the stabilised constraints do not drift, and inverse kinematics
followed by forward kinematics returns the grasp.
"""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from cooplift.errors import ConfigError  # noqa: E402
from cooplift.plants import _chain_kernels as CK  # noqa: E402
from cooplift.plants.arm_team import ArmTeam, TeamObject, rpy_matrix  # noqa: E402
from cooplift.plants.urdf_model import read_urdf, reduced_pinocchio_model  # noqa: E402
from cooplift.sim.loop import rk4_step  # noqa: E402

TOL = 1e-10


def _prefixed(model, prefix):
    m = model.copy()
    for i in range(1, m.njoints):
        m.names[i] = prefix + m.names[i]
    for i in range(1, len(m.frames)):
        f = m.frames[i]
        f.name = prefix + f.name
        m.frames[i] = f
    return m


def _pinocchio_team(team, reduced, bases):
    """Pinocchio model of the team: the arms at their bases, then a free-flyer object,
    and one 6-D constraint per grasp between the tip frame and the grasp frame."""
    model = pin.Model()
    for k, (pm, (R, p)) in enumerate(zip(reduced, bases)):
        model = pin.appendModel(model, _prefixed(pm, f"a{k}_"), 0, pin.SE3(R, p))
    jo = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object")
    model.appendBodyToJoint(
        jo, pin.Inertia(team.obj.mass, np.zeros(3), team.obj.inertia_matrix), pin.SE3.Identity()
    )
    constraints = pin.StdVec_RigidConstraintModel()
    for k, arm in enumerate(team.arms):
        fid = model.getFrameId(f"a{k}_{arm.tip_frame}")
        fr = model.frames[fid]
        constraints.append(
            pin.RigidConstraintModel(
                pin.ContactType.CONTACT_6D,
                model,
                fr.parentJoint,
                fr.placement,
                jo,
                pin.SE3(team.gR[k], team.gp[k]),
                pin.ReferenceFrame.LOCAL,
            )
        )
    return model, constraints


def _team(names, bases, grasps_from_state=None):
    arms = [read_urdf(n).placed(R, p) for n, (R, p) in zip(names, bases)]
    reduced = [reduced_pinocchio_model(a.urdf, a.tip_frame) for a in arms]
    return arms, reduced


def _consistent_state(arms, bases, reduced, rng):
    """Random joints and object pose; grasps defined from them (so the chain closes
    exactly) and joint rates from a random object twist (so its velocities close too)."""
    obj = TeamObject(3.0, (0.3, 0.2, 0.15))
    q = np.concatenate([rng.uniform(-1.5, 1.5, a.n) for a in arms])
    R_o, p_o = (
        rpy_matrix(rng.uniform(-0.5, 0.5, 3)),
        np.array([0.0, 0.0, 0.4]) + rng.uniform(-0.2, 0.2, 3),
    )
    # grasps = object^-1 * tip
    grasps, off = [], 0
    for a in arms:
        R, p = np.empty((3, 3)), np.empty(3)
        CK.frame_placement(a.topo, a.body, q[off : off + a.n], a.tip_joint, a.tip_R, a.tip_p, R, p)
        grasps.append((R_o.T @ R, R_o.T @ (p - p_o)))
        off += a.n
    team = ArmTeam(arms, grasps, obj)
    v_o, w_o = rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)
    qd = np.empty(team.n)
    J = np.empty((6, team.n))
    for k, a in enumerate(arms):
        CK.frame_jacobian(team.topo, team.body, q, team.tips[k], a.tip_R, a.tip_p, J)
        Jk = J[:, team.arm_slice(k)]
        r = R_o @ team.gp[k]
        twist = np.concatenate([v_o + np.cross(w_o, r), w_o])
        Jp = np.linalg.pinv(Jk)
        null = (np.eye(a.n) - Jp @ Jk) @ rng.normal(0, 0.5, a.n)
        qd[team.arm_slice(k)] = Jp @ twist + null
    x = team.pack(q, p_o, R_o, qd, v_o, w_o)
    return team, x


BASES2 = [
    (rpy_matrix([0, 0, np.pi / 2]), np.array([0.0, -0.55, 0.0])),
    (rpy_matrix([0.05, -0.02, -np.pi / 2]), np.array([0.02, 0.55, 0.03])),
]
BASES3 = [
    (
        rpy_matrix([0, 0, 2 * np.pi * k / 3]),
        np.array(
            [0.6 * np.cos(2 * np.pi * k / 3 + np.pi), 0.6 * np.sin(2 * np.pi * k / 3 + np.pi), 0.0]
        ),
    )
    for k in range(3)
]


@pytest.mark.parametrize(
    "names,bases", [(["panda", "panda"], BASES2), (["ur5"] * 3, BASES3), (["panda", "ur5"], BASES2)]
)
def test_closed_chain_equals_pinocchio_constraint_dynamics(names, bases):
    arms, reduced = _team(names, bases)
    rng = np.random.default_rng(4)
    for _ in range(3):
        team, x = _consistent_state(arms, bases, reduced, rng)
        assert np.abs(team.grasp_errors(x)).max() < 1e-13
        assert np.abs(team.velocity_errors(x)).max() < 1e-12
        model, cms = _pinocchio_team(team, reduced, bases)
        data = model.createData()
        cds = pin.StdVec_RigidConstraintData()
        for c in cms:
            cds.append(c.createData())
        s = team.unpack(x)
        tau = rng.normal(0, 10.0, team.n)
        b = np.empty(team.n)
        from cooplift.plants._team_kernels import joint_friction

        joint_friction(team.fric, s["qd"], b)
        xq = s["q"]  # panda and ur5 have no continuous joints: the angles
        qo = x[team.n + 3 : team.n + 7]  # (w, x, y, z) -> Pinocchio's (x, y, z, w)
        pq = np.concatenate([xq, s["p_o"], qo[1:], qo[:1]])
        R = s["R_o"]
        pv = np.concatenate([s["qd"], R.T @ s["v_o"], R.T @ s["w_o"]])
        pin.initConstraintDynamics(model, data, cms, cds)
        prox = pin.ProximalSettings(1e-14, 0.0, 1)
        ptau = np.concatenate([tau - b, np.zeros(6)])
        a = pin.constraintDynamics(model, data, pq, pv, ptau, cms, cds, prox)
        xdot, lam = team.derivative_and_wrenches(x, tau)
        n = team.n
        ref_qdd = a[:n]
        al, aw = a[n : n + 3], a[n + 3 : n + 6]
        wl, vl = R.T @ s["w_o"], R.T @ s["v_o"]
        ref_vdot = R @ (al + np.cross(wl, vl))
        ref_wdot = R @ aw
        scale = np.abs(ref_qdd).max()
        assert np.abs(xdot[n + 7 : 2 * n + 7] - ref_qdd).max() <= TOL * scale
        assert np.abs(xdot[2 * n + 7 : 2 * n + 10] - ref_vdot).max() <= TOL * scale
        assert np.abs(xdot[2 * n + 10 :] - ref_wdot).max() <= TOL * scale
        # the object's Newton-Euler balance with the wrenches the tips apply to it
        r = [R @ team.gp[k] for k in range(team.n_arms)]
        force = team.obj.mass * team.gravity - lam[:, :3].sum(axis=0)
        assert np.abs(team.obj.mass * xdot[2 * n + 7 : 2 * n + 10] - force).max() <= 1e-9 * (
            np.abs(lam).max()
        )
        moment = -sum(lam[k, 3:] + np.cross(r[k], lam[k, :3]) for k in range(team.n_arms))
        Iw = R @ team.obj.inertia_matrix @ R.T
        euler = Iw @ xdot[2 * n + 10 :] + np.cross(s["w_o"], Iw @ s["w_o"])
        assert np.abs(euler - moment).max() <= 1e-9 * np.abs(lam).max()


@pytest.fixture(scope="module")
def two_pandas():
    pa = read_urdf("panda")
    arms = [pa.placed(R, p) for R, p in BASES2[:1]] + [
        pa.placed(rpy_matrix([0, 0, -np.pi / 2]), [0.0, 0.55, 0.0])
    ]
    grasps = [
        (rpy_matrix([-np.pi / 2, 0, 0]), [0.0, -0.15, 0.0]),
        (rpy_matrix([-np.pi / 2, 0, np.pi]), [0.0, 0.15, 0.0]),
    ]
    return ArmTeam(arms, grasps, TeamObject(3.0, (0.2, 0.3, 0.15)))


def test_ik_round_trip(two_pandas):
    team = two_pandas
    R_o, p_o = rpy_matrix([0.1, -0.05, 0.3]), np.array([0.05, 0.02, 0.42])
    q = team.solve_configuration(R_o, p_o)
    for k, (Rg, pg) in enumerate(team.grasp_targets(R_o, p_o)):
        a = team.arms[k]
        qk = q[team.arm_slice(k)]
        assert np.all(qk >= a.lower) and np.all(qk <= a.upper)
        R, p = np.empty((3, 3)), np.empty(3)
        CK.frame_placement(a.topo, a.body, qk, a.tip_joint, a.tip_R, a.tip_p, R, p)
        assert np.abs(p - pg).max() < 1e-10
        assert np.abs(R - Rg).max() < 1e-10
    x = team.pack(q, p_o, R_o)
    assert np.abs(team.grasp_errors(x)).max() < 1e-10


def test_unreachable_grasp_names_the_arm(two_pandas):
    with pytest.raises(ConfigError, match=r"^arms\[0\]\.grasp: expected a grasp that arm 0"):
        two_pandas.solve_configuration(np.eye(3), [0.0, 0.0, 1.6], restarts=2)


def _run(team, x, tau_of, steps, dt=1e-3, each=None):
    for i in range(steps):
        tau = tau_of(i * dt, x)
        x = rk4_step(lambda _t, xx, tau=tau: team.derivative(xx, tau), i * dt, x, dt)
        if each is not None:
            each(x)
    return x


def test_constraint_drift_10s_at_1khz(two_pandas):
    """10 s at 1 kHz (RK4) under gravity compensation of the arms and of the object's weight
    (half per tip), joint damping of 1 N m s/rad and a joint excitation of 3 N m at 2 rad/s
    (joint rates reach a few rad/s): the grasps' position error stays at or below 1e-8 m."""
    team = two_pandas
    x = team.rest_state(np.eye(3), [0.0, 0.0, 0.45])
    n = team.n
    phase = np.arange(n, dtype=float)
    g = np.empty(n)
    J = np.empty((6, n))
    weight_share = np.concatenate([team.obj.mass * team.gravity / team.n_arms, np.zeros(3)])

    def tau_of(t, xx):
        q, qd = xx[:n], xx[n + 7 : 2 * n + 7]
        CK.rnea(team.topo, team.body, team.gravity, q, np.zeros(n), np.zeros(n), g)
        tau = g - qd + 3.0 * np.sin(2.0 * t + phase)
        for k in range(team.n_arms):
            CK.frame_jacobian(team.topo, team.body, q, team.tips[k], team.tipR[k], team.tipp[k], J)
            tau -= J.T @ weight_share
        return tau

    worst = [0.0, 0.0]

    def each(xx):
        e = team.grasp_errors(xx)
        worst[0] = max(worst[0], float(np.abs(e[:, :3]).max()))
        worst[1] = max(worst[1], abs(float(np.linalg.norm(xx[n + 3 : n + 7])) - 1.0))

    x = _run(team, x, tau_of, 10_000, each=each)
    assert np.abs(x[n + 7 :]).max() > 0.5  # it moves
    assert worst[0] <= 1e-8
    assert worst[1] <= 1e-10


def test_energy_conserved_unforced_frictionless(two_pandas):
    """No torque, no friction: the chain falls and swings, its energy stays constant up to
    RK4's error, which shrinks as dt^4 (halving dt divides it by about 16)."""
    team = ArmTeam(list(two_pandas.arms), list(zip(two_pandas.gR, two_pandas.gp)), two_pandas.obj)
    team.fric[:, :2] = 0.0
    x0 = team.rest_state(np.eye(3), [0.0, 0.0, 0.45])
    n = team.n
    E0 = team.energy(x0)
    zero = np.zeros(n)
    swings = []
    for dt in (1e-3, 5e-4):
        energies = []
        x = _run(
            team,
            x0,
            lambda t, xx: zero,
            round(0.5 / dt),
            dt,
            lambda xx, e=energies: e.append(team.energy(xx)),
        )
        assert 0.5 * float(x[n + 7 : 2 * n + 7] @ x[n + 7 : 2 * n + 7]) > 1.0  # it fell
        swings.append(max(abs(e - E0) for e in energies))
    assert swings[0] <= 1e-6 * abs(E0)
    assert swings[0] / swings[1] > 10.0


def test_massless_object_is_a_rigid_link(two_pandas):
    """Zero mass (where DLCC starts): the tips' wrenches on the object balance and the
    motion is the limit of a vanishing mass."""
    base = two_pandas
    x = base.rest_state(np.eye(3), [0.0, 0.0, 0.45])
    x[base.n + 7 : 2 * base.n + 7] = np.linspace(-0.3, 0.3, base.n)  # not consistent: Baumgarte
    tau = np.linspace(-5.0, 5.0, base.n)
    out = {}
    for m in (0.0, 1e-9):
        obj = TeamObject(m, base.obj.size)
        team = ArmTeam(list(base.arms), list(zip(base.gR, base.gp)), obj)
        out[m] = team.derivative_and_wrenches(x, tau)
    xdot, lam = out[0.0]
    assert np.all(np.isfinite(xdot))
    R = base.unpack(x)["R_o"]
    r = [R @ base.gp[k] for k in range(2)]
    assert np.abs(lam[:, :3].sum(axis=0)).max() < 1e-9 * np.abs(lam).max()
    moment = sum(lam[k, 3:] + np.cross(r[k], lam[k, :3]) for k in range(2))
    assert np.abs(moment).max() < 1e-9 * np.abs(lam).max()
    assert np.abs(out[1e-9][0] - xdot).max() < 1e-6 * np.abs(xdot).max()
