"""Two arms and an object: load sharing, closed chain, scenario validation (SPEC §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams, ArmPlant
from cooplift.plants.dual_arm import (
    DualArm,
    DualArmPlant,
    ObjectParams,
    grasp_transport,
    min_effort_split,
)
from cooplift.scenarios import load_scenario, parse_scenario
from cooplift.sim import check_components
from cooplift.sim.loop import rk4_step


def _model(obj=None) -> DualArm:
    return DualArm(
        ArmParams(base=(-0.5, 0.0)),
        ArmParams(base=(0.5, 0.0)),
        obj if obj is not None else ObjectParams(),
    )


def _grasped_state(model: DualArm, pose=(0.0, -0.3, 0.0)) -> np.ndarray:
    gl, gr = model.grasp_poses(pose)
    ql = model.left.inverse_kinematics(*gl, "up")
    qr = model.right.inverse_kinematics(*gr, "up")
    return np.concatenate([ql, qr, np.zeros(6)])  # plant state [qL, qR, qdL, qdR]


# --------------------------------------------------------------------------- split
def test_min_effort_split_sums_to_object_wrench_and_minimises_effort():
    rng = np.random.default_rng(4)
    for _ in range(20):
        Js = [rng.normal(size=(3, 3)) + 2 * np.eye(3) for _ in range(2)]
        Ws = [grasp_transport(rng.normal(size=2) * 0.2) for _ in range(2)]
        taus = [rng.normal(size=3) * 10 for _ in range(2)]
        f_e = rng.normal(size=3) * 20
        f = min_effort_split(Js, Ws, taus, f_e)
        np.testing.assert_allclose(sum(W @ fk for W, fk in zip(Ws, f)), f_e, atol=1e-10)

        # independent check: the equality-constrained least squares by its KKT system
        # min sum ||tau_k - J_k^T f_k||^2  s.t.  W_1 f_1 + W_2 f_2 = f_e
        A = np.zeros((6, 6))
        A[:3, :3] = Js[0].T
        A[3:, 3:] = Js[1].T
        b = np.concatenate(taus)
        Ceq = np.hstack(Ws)
        kkt = np.block([[A.T @ A, Ceq.T], [Ceq, np.zeros((3, 3))]])
        sol = np.linalg.solve(kkt, np.concatenate([A.T @ b, f_e]))
        np.testing.assert_allclose(np.concatenate(f), sol[:6], rtol=1e-8, atol=1e-8)


def test_min_effort_split_of_a_symmetric_static_hold_is_half_the_weight_each():
    model = _model()
    x = _grasped_state(model, (0.0, 0.0, 0.0))
    Js = [model.left.jacobian(x[0:3]), model.right.jacobian(x[3:6])]
    Ws = [grasp_transport(r) for r in model.obj.grasp_offsets]
    # zero own torques: only the object's weight is shared
    f = min_effort_split(Js, Ws, [np.zeros(3), np.zeros(3)], np.array([0.0, -52.0, 0.0]))
    assert f[0][1] == pytest.approx(-26.0, rel=1e-9)
    assert f[1][1] == pytest.approx(-26.0, rel=1e-9)


def test_sharing_mode_matches_its_numpy_definition():
    """Each arm obeys D qdd + h = u + J^T f_k with f_k the split of f_e(a_o(qdd))."""
    model = _model()
    plant = DualArmPlant(model, "sharing", saturation=False)
    rng = np.random.default_rng(1)
    x = _grasped_state(model)
    x[6:12] = rng.normal(size=6) * 0.3
    u = rng.normal(size=6) * 10
    xd = plant.derivative(0.0, x, u, np.zeros(6))
    f = plant._f.copy()
    qdd = xd[6:12]
    pose, w = model.object_pose(x)
    Js, rs, taus, ags = [], [], [], []
    for k, arm in enumerate(model.arms):
        q, qd = x[3 * k : 3 * k + 3], x[6 + 3 * k : 9 + 3 * k]
        lhs = arm.inverse_dynamics(q, qd, qdd[3 * k : 3 * k + 3])
        np.testing.assert_allclose(lhs, u[3 * k : 3 * k + 3] + arm.jacobian(q).T @ f[k], atol=1e-9)
        Js.append(arm.jacobian(q))
        rs.append(arm.forward_kinematics(q)[:2] - pose[:2])
        taus.append(arm.inverse_dynamics(q, qd, np.zeros(3)))
        ags.append(Js[-1] @ qdd[3 * k : 3 * k + 3] + arm.jacobian_dot_qd(q, qd))
    Ws = [grasp_transport(r) for r in rs]
    T = [W @ np.linalg.inv(J).T for W, J in zip(Ws, Js)]
    S = [t @ t.T for t in T]
    Om = np.linalg.inv(sum(S))
    a_o = sum(
        Om
        @ S[k]
        @ np.array([a[0] + r[1] * a[2] + w * w * r[0], a[1] - r[0] * a[2] + w * w * r[1], a[2]])
        for k, (a, r) in enumerate(zip(ags, rs))
    )
    obj = model.obj
    f_e = -np.array(
        [obj.mass * a_o[0], obj.mass * (a_o[1] + 9.81), obj.centroidal_inertia * a_o[2]]
    )
    np.testing.assert_allclose(np.array(min_effort_split(Js, Ws, taus, f_e)), f, atol=1e-9)


def test_desired_loads_is_object_acceleration_then_sharing_loads_bit_for_bit():
    """The fused kernel of the compensation reuses its terms; its numbers are the two kernels'."""
    from cooplift.plants import dual_arm as DA

    model = _model()
    pL, pR = (arm.kernel_params for arm in model.arms)
    ob = model.obj.packed(model.arms[0].params.gravity)
    rng = np.random.default_rng(7)
    for _ in range(40):
        x = _grasped_state(model, (0.1 * rng.normal(), -0.3 + 0.1 * rng.normal(), 0.0))
        x[6:12] = rng.normal(size=6)
        xa = x[DA.TO_ARM_MAJOR]
        qdd = rng.normal(size=6) * 3.0
        xdot = np.zeros(12)
        xdot[3:6], xdot[9:12] = qdd[0:3], qdd[3:6]
        for inertia in (False, True):
            ao1, ao2 = np.zeros(3), np.zeros(3)
            f1, f2 = np.zeros((2, 3)), np.zeros((2, 3))
            ws3, wv = DA.workspace()
            DA.object_acceleration(pL, pR, ob, xa, xdot, ao1, ws3, wv)
            DA.sharing_loads(pL, pR, ob, xa, qdd, ao1, inertia, f1, ws3, wv)
            ws3, wv = DA.workspace()
            DA.desired_loads(pL, pR, ob, xa, qdd, inertia, ao2, f2, ws3, wv)
            np.testing.assert_array_equal(ao1, ao2)
            np.testing.assert_array_equal(f1, f2)


def test_the_augmented_solve_of_the_sharing_system_solves_it():
    from cooplift._linalg import gauss_solve

    rng = np.random.default_rng(3)
    for n in (1, 3, 6):
        A = rng.normal(size=(n, n)) + n * np.eye(n)
        A[[0, -1]] = A[[-1, 0]]  # a pivot to find
        b = rng.normal(size=n)
        Ab = np.hstack([A, b[:, None]])
        gauss_solve(Ab, Ab[:, n], n, -1.0)  # the form sharing_derivative calls
        np.testing.assert_allclose(Ab[:, n], np.linalg.solve(A, b), rtol=1e-12, atol=1e-13)


# --------------------------------------------------------------------------- closed chain
def test_closed_chain_keeps_the_grasp_constraint_and_obeys_newton_euler():
    model = _model()
    plant = DualArmPlant(model, "closed", saturation=False)
    x = _grasped_state(model)
    assert model.constraint_violation(x)[0] < 1e-12
    ql, qr = x[0:3], x[3:6]
    u_hold = np.concatenate([model.left.gravity(ql), model.right.gravity(qr)]) + 20.0
    worst = 0.0
    for i in range(2000):  # 2 s at 1 ms: the object falls and swings under these torques
        t = i * 1e-3
        u = u_hold * (1.0 + 0.3 * math.sin(3.0 * t))
        x = rk4_step(lambda tt, xx, u=u: plant.derivative(tt, xx, u, np.zeros(6)), t, x, 1e-3)
        worst = max(worst, model.constraint_violation(x)[0])
    assert worst < 1e-6
    mon = plant.monitor(0.0, x)
    assert mon["constraint_position_m"][0] == pytest.approx(model.constraint_violation(x)[0])
    # Newton-Euler of the object with the wrenches the arms feel (independent of the solver)
    w = model.grasp_wrenches(x, u)
    pose, phid = model.object_pose(x)
    xd = plant.derivative(0.0, x, u, np.zeros(6))
    ag = model.left.jacobian(x[0:3]) @ xd[6:9] + model.left.jacobian_dot_qd(x[0:3], x[6:9])
    r = model.left.forward_kinematics(x[0:3])[:2] - pose[:2]
    a_o = np.array(
        [ag[0] + ag[2] * r[1] + phid**2 * r[0], ag[1] - ag[2] * r[0] + phid**2 * r[1], ag[2]]
    )
    obj = model.obj
    lhs = np.array([obj.mass * a_o[0], obj.mass * (a_o[1] + 9.81), obj.centroidal_inertia * a_o[2]])
    rhs = np.zeros(3)
    for k, arm in enumerate(model.arms):
        rk = arm.forward_kinematics(x[3 * k : 3 * k + 3])[:2] - pose[:2]
        rhs -= grasp_transport(rk) @ w[k]
    np.testing.assert_allclose(lhs, rhs, atol=1e-8)


def test_independent_mode_is_two_single_arm_plants():
    pl, pr = ArmParams(base=(-0.5, 0.0), payload=3.1), ArmParams(base=(0.5, 0.0), payload=2.2)
    model = DualArm(pl, pr, None)
    plant = DualArmPlant(model, "independent", saturation=True)
    rng = np.random.default_rng(2)
    x = rng.normal(size=12)
    u = rng.normal(size=6) * 30
    xd = plant.derivative(0.0, x, u, np.zeros(6))
    for k, p in enumerate((pl, pr)):
        single = ArmPlant(model.arms[k])
        arm_k = np.r_[3 * k : 3 * k + 3, 6 + 3 * k : 9 + 3 * k]  # [q_k, qd_k] in the plant state
        want = single.derivative(0.0, x[arm_k], u[3 * k : 3 * k + 3], np.zeros(3))
        np.testing.assert_allclose(xd[arm_k], want, rtol=1e-12, atol=1e-12)
        ua, _sat = single.actuate(x[arm_k], 1e3 * np.ones(3))
        ub, _satb = plant.actuate(x, 1e3 * np.ones(6))
        np.testing.assert_allclose(ub[3 * k : 3 * k + 3], ua)
        assert p.payload > 0


@pytest.mark.parametrize("mode", ["independent", "sharing", "closed"])
def test_plant_conformance(mode):
    model = _model() if mode != "independent" else DualArm(ArmParams(), ArmParams(base=(0.5, 0)))
    plant = DualArmPlant(model, mode)  # type: ignore[arg-type]
    check_components(plant, x0=_grasped_state(_model()))


# --------------------------------------------------------------------------- bad input
def _doc(**changes):
    sc = load_scenario("paper-b-cooperative")
    doc = sc.model_dump(mode="json", exclude_none=True)
    for dotted, value in changes.items():
        cur = doc
        parts = dotted.split("__")
        for p in parts[:-1]:
            cur = cur[p]
        cur[parts[-1]] = value
    return doc


def test_object_wider_than_the_arms_reach_names_object_width():
    with pytest.raises(ConfigError) as info:
        parse_scenario(_doc(object__width=2.5)).prepare()
    assert info.value.field == "object.width"
    assert "\n" not in str(info.value)


def test_payload_the_motors_cannot_hold_names_the_mass_field():
    with pytest.raises(ConfigError) as info:
        parse_scenario(_doc(object__mass=200.0)).prepare()
    assert info.value.field == "object.mass"
    doc = load_scenario("paper-b-independent").model_dump(mode="json", exclude_none=True)
    doc["payload"]["left"] = 150.0
    with pytest.raises(ConfigError) as info:
        parse_scenario(doc).prepare()
    assert info.value.field == "payload.left"


def test_negative_gamma0_names_the_entry():
    doc = _doc()
    doc["uncertainty"]["gamma0"][2] = -0.05
    with pytest.raises(ConfigError) as info:
        parse_scenario(doc)
    assert info.value.field == "uncertainty.gamma0[2]"


def test_object_params_reject_negative_mass():
    with pytest.raises(ConfigError) as info:
        ObjectParams(mass=-1.0)
    assert info.value.field == "object.mass"


@pytest.mark.parametrize("name", ["paper-b-cooperative", "paper-b-independent"])
def test_the_two_arm_anchor_from_the_line_kernels_equals_each_arm_reference_bit_for_bit(name):
    """The anchor table is filled by the arms' line kernels (one call per arm), and is what
    evaluating each arm reference at every anchor time gives, as a user's reference would."""
    from cooplift.trajectories.dual_arm import DualArmReference

    ref = load_scenario(name)._prepared().trajectory
    assert isinstance(ref, DualArmReference) and ref._arm_specs is not None
    n, dt = ref.anchor.shape[0], ref.anchor_dt
    raw = np.array([np.concatenate([r(i * dt).position for r in ref.refs]) for i in range(n)])
    assert np.unwrap(raw, axis=0).tobytes() == ref.anchor.tobytes()

    class NoKernel:  # an arm reference without kernels: evaluated sample by sample
        def __init__(self, inner):
            self.inner = inner

        def __call__(self, t):
            return self.inner(t)

    t_final = (n - 2) * dt
    plain = DualArmReference((NoKernel(ref.refs[0]), NoKernel(ref.refs[1])), t_final, dt)
    assert plain._arm_specs is None and plain.anchor.tobytes() == ref.anchor.tobytes()
