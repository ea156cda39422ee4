"""cooplift's rigid-body kernels for URDF arms against Pinocchio as the oracle.

Every kernel of :mod:`cooplift.plants._chain_kernels` is compared with the
Pinocchio algorithm that computes the same quantity, on random states, for every
robot of :data:`cooplift.plants.urdf_model.ROBOTS` and for a URDF written here
(unaligned and prismatic joints, a continuous joint, rotated joint origins, a
fixed joint carrying mass, a side branch that is locked): to 1e-10 relative to
the quantity's largest entry.  Properties from theory need no oracle: M(q) is
symmetric positive definite, ``Mdot - 2 C`` is skew-symmetric (Mdot from
Pinocchio's analytical RNEA derivatives), and a team's tree is block-diagonal.
"""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from cooplift.errors import ConfigError  # noqa: E402
from cooplift.plants import _chain_kernels as K  # noqa: E402
from cooplift.plants.urdf_model import (  # noqa: E402
    ROBOTS,
    read_urdf,
    reduced_pinocchio_model,
    stack_arms,
)

TOL = 1e-10
GRAVITY = np.array([0.0, 0.0, -9.81])

# A URDF written for this test: 5 moving joints to the tip (revolute with an unaligned
# axis, prismatic, continuous, revolute about x, revolute about a rotated y), rotated
# joint origins, a fixed joint carrying a mass (merged by the reader), a side branch off
# link2 (locked), and a <dynamics> tag on two joints only.
HANDMADE = """<?xml version="1.0"?>
<robot name="handmade">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.01 -0.02 0.12" rpy="0.1 0.2 0.3"/><mass value="2.5"/>
      <inertia ixx="0.03" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.012"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.0 0.05 0.15"/><mass value="1.7"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.018" iyz="0.001" izz="0.006"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial><origin xyz="0.03 0.0 0.1" rpy="0 0.4 0"/><mass value="1.1"/>
      <inertia ixx="0.009" ixy="0.0005" ixz="0" iyy="0.008" iyz="0" izz="0.003"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial><origin xyz="0.0 0.0 0.08"/><mass value="0.8"/>
      <inertia ixx="0.004" ixy="0" ixz="0.0003" iyy="0.005" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <link name="link5">
    <inertial><origin xyz="0.0 0.01 0.03"/><mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <link name="payload_mount">
    <inertial><origin xyz="0.02 0 0.01"/><mass value="0.3"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0002"/>
    </inertial>
  </link>
  <link name="side">
    <inertial><origin xyz="0.1 0 0"/><mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0.1 0.0 0.2" rpy="0.0 0.0 0.5"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="2.0"/>
    <dynamics damping="0.7" friction="1.2"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.0 0.0 0.25" rpy="0.3 0.0 0.0"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.3" effort="200" velocity="0.5"/>
  </joint>
  <joint name="j3" type="continuous">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.0 0.05 0.3" rpy="0.0 -0.4 0.2"/><axis xyz="0 0 1"/>
    <limit effort="20" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="j4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.02 0.0 0.2" rpy="0.1 0.2 0.3"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="3.0"/>
  </joint>
  <joint name="j5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0.0 0.0 0.16" rpy="0 0 0.7"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="5" velocity="4.0"/>
  </joint>
  <joint name="mount" type="fixed">
    <parent link="link5"/><child link="payload_mount"/><origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="payload_mount"/><child link="tool"/><origin xyz="0.01 0.02 0.06" rpy="0.2 0 0"/>
  </joint>
  <joint name="side_joint" type="revolute">
    <parent link="link2"/><child link="side"/>
    <origin xyz="0.05 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="1.0"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def handmade_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "handmade.urdf"
    path.write_text(HANDMADE)
    return path


CASES = [*ROBOTS, "handmade"]


@pytest.fixture(scope="module")
def arms(handmade_file):
    """Each case's ArmModel and its (reduced) Pinocchio model."""
    out = {}
    for name in CASES:
        arm = read_urdf(handmade_file, "tool") if name == "handmade" else read_urdf(name)
        out[name] = (arm, reduced_pinocchio_model(arm.urdf, arm.tip_frame))
    return out


def _states(arm, seed, count=3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
        hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
        q = rng.uniform(lo, hi)
        yield q, rng.normal(0.0, 1.5, arm.n), rng.normal(0.0, 3.0, arm.n)


def _close(ours, ref, tol=TOL):
    ours, ref = np.asarray(ours), np.asarray(ref)
    assert ours.shape == ref.shape
    scale = np.abs(ref).max()
    assert np.abs(ours - ref).max() <= tol * scale, (np.abs(ours - ref).max(), scale)


def _sym(upper):
    return np.triu(upper) + np.triu(upper, 1).T


@pytest.mark.parametrize("name", CASES)
def test_dynamics_equal_pinocchio(arms, name):
    arm, pm = arms[name]
    pd = pm.createData()
    n = arm.n
    assert pm.nv == n
    for q, qd, qdd in _states(arm, 1):
        pq = arm.to_pinocchio_q(q)
        tau = np.empty(n)
        K.rnea(arm.topo, arm.body, GRAVITY, q, qd, qdd, tau)
        _close(tau, pin.rnea(pm, pd, pq, qd, qdd))
        M = np.empty((n, n))
        K.crba(arm.topo, arm.body, q, M)
        _close(M, _sym(pin.crba(pm, pd, pq)))
        u = np.random.default_rng(2).normal(0, 5.0, n)
        out = np.empty(n)
        assert K.forward_dynamics(arm.topo, arm.body, GRAVITY, q, qd, u, out)
        _close(out, pin.aba(pm, pd, pq, qd, u))
        C = np.empty((n, n))
        K.coriolis_matrix(arm.topo, arm.body, q, qd, C)
        _close(C, pin.computeCoriolisMatrix(pm, pd, pq, qd))
        g = np.empty(n)
        K.rnea(arm.topo, arm.body, GRAVITY, q, np.zeros(n), np.zeros(n), g)
        _close(g, pin.computeGeneralizedGravity(pm, pd, pq))
        # C qd is the velocity term of the inverse dynamics
        _close(C @ qd + g, pin.rnea(pm, pd, pq, qd, np.zeros(n)))


@pytest.mark.parametrize("name", CASES)
def test_kinematics_equal_pinocchio(arms, name):
    arm, pm = arms[name]
    pd = pm.createData()
    n = arm.n
    fid = pm.getFrameId(arm.tip_frame)
    for q, qd, _ in _states(arm, 3):
        pq = arm.to_pinocchio_q(q)
        pin.framesForwardKinematics(pm, pd, pq)
        Rw, pw = np.empty((n, 3, 3)), np.empty((n, 3))
        K.joint_placements(arm.topo, arm.body, q, Rw, pw)
        for i in range(n):
            _close(Rw[i], pd.oMi[i + 1].rotation)
            _close(pw[i], pd.oMi[i + 1].translation)
        R, p = np.empty((3, 3)), np.empty(3)
        K.frame_placement(arm.topo, arm.body, q, arm.tip_joint, arm.tip_R, arm.tip_p, R, p)
        _close(R, pd.oMf[fid].rotation)
        _close(p, pd.oMf[fid].translation)
        pin.computeJointJacobians(pm, pd, pq)
        J = np.empty((6, n))
        K.frame_jacobian(arm.topo, arm.body, q, arm.tip_joint, arm.tip_R, arm.tip_p, J)
        _close(J, pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED))
        pin.forwardKinematics(pm, pd, pq, qd, np.zeros(n))
        b = np.empty(6)
        K.frame_bias_acceleration(arm.topo, arm.body, q, qd, arm.tip_joint, arm.tip_R, arm.tip_p, b)
        ref = pin.getFrameClassicalAcceleration(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
        _close(b, ref.vector)


@pytest.mark.parametrize("name", CASES)
def test_mass_matrix_spd_and_passivity(arms, name):
    """M(q) is SPD; Mdot - 2C is skew with Mdot from Pinocchio's RNEA derivatives."""
    arm, pm = arms[name]
    pm = pm.copy()
    pm.gravity.linear[:] = 0.0  # d(M(q) y)/dq alone
    pd = pm.createData()
    n = arm.n
    for q, qd, _ in _states(arm, 5):
        M = np.empty((n, n))
        K.crba(arm.topo, arm.body, q, M)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0
        pq = arm.to_pinocchio_q(q)
        Mdot = np.empty((n, n))
        for i in range(n):
            dtau_dq, _, _ = pin.computeRNEADerivatives(pm, pd, pq, np.zeros(n), np.eye(n)[i])
            Mdot[:, i] = dtau_dq @ qd
        C = np.empty((n, n))
        K.coriolis_matrix(arm.topo, arm.body, q, qd, C)
        S = Mdot - 2.0 * C
        assert np.abs(S + S.T).max() <= TOL * np.abs(Mdot).max()


def _rpy(r, p, y):
    return np.array(pin.rpy.rpyToMatrix(r, p, y))


def test_base_pose_moves_frames_and_gravity(arms):
    """An arm placed at (R, p): frames are the base pose times Pinocchio's, and the
    dynamics are Pinocchio's with gravity seen in the base frame."""
    arm, pm = arms["panda"]
    R0, p0 = _rpy(0.3, -0.2, 1.1), np.array([0.4, -0.3, 0.1])
    placed = arm.placed(R0, p0)
    pm = pm.copy()
    pm.gravity.linear[:] = R0.T @ GRAVITY
    pd = pm.createData()
    n = arm.n
    fid = pm.getFrameId(arm.tip_frame)
    for q, qd, qdd in _states(arm, 7):
        tau = np.empty(n)
        K.rnea(placed.topo, placed.body, GRAVITY, q, qd, qdd, tau)
        _close(tau, pin.rnea(pm, pd, q, qd, qdd))
        pin.framesForwardKinematics(pm, pd, q)
        R, p = np.empty((3, 3)), np.empty(3)
        K.frame_placement(placed.topo, placed.body, q, arm.tip_joint, arm.tip_R, arm.tip_p, R, p)
        _close(R, R0 @ pd.oMf[fid].rotation)
        _close(p, R0 @ pd.oMf[fid].translation + p0)


def test_team_tree_is_the_arms_side_by_side(arms):
    """Two arms in one tree: block-diagonal M, and each arm's own torques and Jacobian."""
    a, _ = arms["panda"]
    b, _ = arms["ur5"]
    b = b.placed(_rpy(0, 0, np.pi), [1.0, 0.0, 0.0])
    topo, body, off = stack_arms([a, b])
    n = a.n + b.n
    rng = np.random.default_rng(11)
    q, qd, qdd = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    M = np.empty((n, n))
    K.crba(topo, body, q, M)
    tau = np.empty(n)
    K.rnea(topo, body, GRAVITY, q, qd, qdd, tau)
    for arm, sl in ((a, slice(off[0], off[1])), (b, slice(off[1], off[2]))):
        Mi = np.empty((arm.n, arm.n))
        K.crba(arm.topo, arm.body, q[sl], Mi)
        assert np.array_equal(M[sl, sl], Mi)
        ti = np.empty(arm.n)
        K.rnea(arm.topo, arm.body, GRAVITY, q[sl], qd[sl], qdd[sl], ti)
        assert np.array_equal(tau[sl], ti)
    assert not M[: a.n, a.n :].any()
    J = np.empty((6, n))
    K.frame_jacobian(topo, body, q, off[1] + b.tip_joint, b.tip_R, b.tip_p, J)
    Jb = np.empty((6, b.n))
    K.frame_jacobian(b.topo, b.body, q[off[1] :], b.tip_joint, b.tip_R, b.tip_p, Jb)
    assert not J[:, : a.n].any()
    assert np.array_equal(J[:, a.n :], Jb)


def test_reader_arrays(arms, handmade_file):
    """What the reader keeps from the handmade file: limits, friction and its source,
    the locked branch, the continuous joint, and the fixed joint's mass merged."""
    arm, _ = arms["handmade"]
    assert arm.joint_names == ("j1", "j2", "j3", "j4", "j5")
    assert list(arm.topo[:, 0]) == [K.REVOLUTE, K.PRISMATIC, K.REVOLUTE, K.REVOLUTE, K.REVOLUTE]
    assert list(arm.topo[:, 1]) == [-1, 0, 1, 2, 3]
    assert list(arm.continuous) == [False, False, True, False, False]
    np.testing.assert_allclose(arm.body[0, K.AXIS : K.AXIS + 3], [0.0, 0.6, 0.8])
    assert list(arm.effort_limit) == [40.0, 200.0, 20.0, 10.0, 5.0]
    assert list(arm.velocity_limit) == [2.0, 0.5, 3.0, 3.0, 4.0]
    assert arm.lower[2] == -np.inf and arm.upper[2] == np.inf
    assert (arm.lower[0], arm.upper[1]) == (-2.5, 0.3)
    assert list(arm.damping) == [0.7, 0.0, 0.1, 0.0, 0.0]
    assert list(arm.friction) == [1.2, 0.0, 0.0, 0.0, 0.0]
    assert arm.friction_source[0] == ("urdf", "urdf")
    assert arm.friction_source[2] == ("urdf", "default")
    assert arm.friction_source[1] == ("default", "default")
    # links 1..5 + the fixed payload_mount; the locked side link rides on link2
    assert arm.total_mass == pytest.approx(2.5 + 1.7 + 1.1 + 0.8 + 0.4 + 0.3 + 0.6)
    assert arm.body[4, K.MASS] == pytest.approx(0.7)
    other = read_urdf(handmade_file, "tool", default_damping=0.25, default_friction=0.5)
    assert list(other.damping) == [0.7, 0.25, 0.1, 0.25, 0.25]
    assert list(other.friction) == [1.2, 0.5, 0.5, 0.5, 0.5]


def test_reader_refuses_bad_input(tmp_path, handmade_file):
    with pytest.raises(ConfigError, match=r"^arms\[0\]\.urdf: expected an existing URDF file"):
        read_urdf(tmp_path / "nothing.urdf", "tool", field="arms[0].urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ConfigError, match=r"^arms\[1\]\.urdf: expected a URDF file that parses"):
        read_urdf(bad, "tool", field="arms[1].urdf")
    with pytest.raises(ConfigError, match=r"^arms\[0\]\.tip: expected a frame of handmade"):
        read_urdf(handmade_file, "flange", tip_field="arms[0].tip")
    with pytest.raises(ConfigError, match=r"^arms\[0\]\.tip: expected a frame moved by"):
        read_urdf(handmade_file, "base", tip_field="arms[0].tip")
    with pytest.raises(ConfigError, match=r"^urdf: expected an existing URDF file or one of"):
        read_urdf("pandaa_not_a_file_either", "x")
    with pytest.raises(ConfigError, match=r"^tip: expected the name of the tip frame"):
        read_urdf(handmade_file)
