"""N URDF arms rigidly grasping one rigid object: the exact closed kinematic chain.

The state packing, the equations and the constraint stabilisation are stated
once, in :mod:`cooplift.plants._team_kernels` (compiled, cached); this module
holds the parameters, packs and unpacks states, solves the initial
configuration from the grasps by inverse kinematics, and offers a NumPy API.

Conventions: world frame with gravity ``(0, 0, -9.81)`` m/s^2 by default; an
arm's base pose and each grasp are position [m] plus roll-pitch-yaw [rad] in
URDF's convention (``R = Rz(yaw) Ry(pitch) Rx(roll)``); a grasp is the placement
of the arm's tip frame in the object's frame, whose origin is the object's centre
of mass.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cooplift.errors import ConfigError, SimulationDiverged
from cooplift.plants import _chain_kernels as CK
from cooplift.plants import _team_kernels as TK
from cooplift.plants.urdf_model import ArmModel, stack_arms
from cooplift.protocols import FloatArray, KernelSpec

__all__ = [
    "DEFAULT_NO_LOAD_FACTOR",
    "ArmTeam",
    "ArmTeamPlant",
    "TeamObject",
    "matrix_to_quat",
    "rpy_matrix",
    "solve_tip_ik",
    "torque_envelope",
]

#: Baumgarte rate of the grasp constraints [1/s] (critically damped error dynamics).  With
#: RK4 at 1 kHz, ``alpha dt = 0.02``: well inside RK4's stability region.
DEFAULT_ALPHA = 20.0
#: Gain holding the object's quaternion at unit norm [1/s].
DEFAULT_KQ = 20.0
#: Velocity scale of the smoothed Coulomb friction ``tanh(qd / eps)`` [rad/s].
DEFAULT_COULOMB_EPS = 0.01


#: No-load speed of a joint's motor as a multiple of the URDF velocity limit [-].  URDF
#: gives a rated speed and torque, not a motor curve: this assumption makes the joint
#: deliver half its effort limit at its velocity limit (the linear torque-speed line of
#: Paper B's motors, Paper B eqs. 39-40, with stall torque = the effort limit).
DEFAULT_NO_LOAD_FACTOR = 2.0


def torque_envelope(effort, velocity, qd, factor: float = DEFAULT_NO_LOAD_FACTOR):
    """Torque-speed envelope ``(lo, hi)`` of joints at rates ``qd``.

    ``hi = min(e, e (1 - qd / w))``, ``lo = max(-e, -e (1 + qd / w))`` with ``e`` the
    effort limit [N m] and ``w = factor * velocity`` the no-load speed [rad/s]: the
    URDF effort limit caps the torque, and a motor turning at speed loses torque in the
    direction of its motion.
    """
    e, v, qd = np.broadcast_arrays(
        np.asarray(effort, dtype=float),
        np.asarray(velocity, dtype=float),
        np.asarray(qd, dtype=float),
    )
    lo, hi = np.empty(e.shape), np.empty(e.shape)
    TK.torque_envelope_into(
        np.ascontiguousarray(e).ravel(),
        np.ascontiguousarray(v).ravel(),
        float(factor),
        np.ascontiguousarray(qd).ravel(),
        lo.reshape(-1),
        hi.reshape(-1),
    )
    return lo, hi


def rpy_matrix(rpy) -> FloatArray:
    """Rotation of URDF roll-pitch-yaw [rad]: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_quat(R) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix, ``w >= 0``."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    out = np.array([w, x, y, z])
    return -out if w < 0 else out


def _rotvec(R) -> FloatArray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


@dataclass(frozen=True)
class TeamObject:
    """The rigid object the arms hold.

    Attributes
    ----------
    mass
        [kg]; zero is allowed (the arms then hold a massless rigid link).
    size
        Edge lengths of its box shape along the object's axes [m] (drawn in reports;
        the inertia of a uniform box when ``inertia`` is not given).
    inertia
        Rotational inertia about the centre of mass in the object's axes [kg m^2]:
        a 3x3 matrix, three principal moments, or ``None`` for the uniform box.
    """

    mass: float
    size: tuple[float, float, float]
    inertia: tuple | None = None

    def __post_init__(self) -> None:
        m = float(self.mass)
        if not (math.isfinite(m) and m >= 0):
            raise ConfigError("object.mass", "a non-negative number (kg)", self.mass)
        object.__setattr__(self, "mass", m)
        try:
            size = tuple(float(v) for v in self.size)
        except (TypeError, ValueError) as err:
            raise ConfigError("object.size", "3 edge lengths (m)", self.size) from err
        if len(size) != 3 or not all(math.isfinite(v) and v > 0 for v in size):
            raise ConfigError("object.size", "3 positive edge lengths (m)", self.size)
        object.__setattr__(self, "size", size)
        I = self.inertia_matrix
        psd = np.linalg.eigvalsh(I).min() >= -1e-12 * max(np.abs(I).max(), 1e-300)
        if not (np.allclose(I, I.T) and psd):
            raise ConfigError(
                "object.inertia", "a symmetric positive semi-definite inertia", self.inertia
            )

    @property
    def inertia_matrix(self) -> FloatArray:
        """3x3 inertia about the centre of mass, object axes [kg m^2]."""
        if self.inertia is None:
            a, b, c = self.size
            return self.mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        arr = np.asarray(self.inertia, dtype=float)
        if arr.shape == (3,):
            return np.diag(arr)
        if arr.shape != (3, 3) or not np.isfinite(arr).all():
            raise ConfigError("object.inertia", "3 principal moments or a 3x3 matrix", self.inertia)
        return arr

    def packed(self) -> FloatArray:
        """``(mass, I (9))`` as :func:`~cooplift.plants._team_kernels.team_derivative` reads it."""
        return np.concatenate([[self.mass], self.inertia_matrix.ravel()])


def solve_tip_ik(
    arm: ArmModel, R_goal, p_goal, seed, *, tol: float = 1e-12, iterations: int = 200
) -> tuple[FloatArray, float]:
    """Joint angles placing ``arm``'s tip frame at ``(R_goal, p_goal)`` (world).

    Damped least squares (Levenberg-Marquardt step control) from ``seed``, within the
    position limits.  Returns ``(q, residual)``; ``residual`` is the final pose error
    (position [m] plus rotation angle [rad]); the caller decides what is reached.
    """
    lo = np.where(np.isfinite(arm.lower), arm.lower, -np.inf)
    hi = np.where(np.isfinite(arm.upper), arm.upper, np.inf)
    q = np.clip(np.asarray(seed, dtype=float), lo, hi)
    R, p = np.empty((3, 3)), np.empty(3)
    J = np.empty((6, arm.n))

    def error(qq):
        CK.frame_placement(arm.topo, arm.body, qq, arm.tip_joint, arm.tip_R, arm.tip_p, R, p)
        return np.concatenate([p_goal - p, _rotvec(R_goal @ R.T)])

    e = error(q)
    mu = 1e-3
    for _ in range(iterations):
        if np.linalg.norm(e) <= tol:
            break
        CK.frame_jacobian(arm.topo, arm.body, q, arm.tip_joint, arm.tip_R, arm.tip_p, J)
        step = J.T @ np.linalg.solve(J @ J.T + mu * np.eye(6), e)
        q_new = np.clip(q + step, lo, hi)
        e_new = error(q_new)
        if np.linalg.norm(e_new) < np.linalg.norm(e):
            q, e, mu = q_new, e_new, max(mu / 3.0, 1e-12)
        else:
            mu *= 4.0
            if mu > 1e6:
                break
    return q, float(np.linalg.norm(e[:3]) + np.linalg.norm(e[3:]))


class ArmTeam:
    """N arms (placed in the world) rigidly grasping one :class:`TeamObject`.

    Parameters
    ----------
    arms
        The arms, each :meth:`~cooplift.plants.urdf_model.ArmModel.placed` at its base.
    grasps
        Per arm, the tip frame's placement in the object's frame: ``(R, p)`` [-, m].
    obj
        The object.
    gravity
        World gravity vector [m/s^2].
    alpha, kq
        Constraint stabilisation rates [1/s] (:mod:`cooplift.plants._team_kernels`).
    coulomb_eps
        Velocity scale of the smoothed Coulomb friction [rad/s].
    """

    def __init__(
        self,
        arms: Sequence[ArmModel],
        grasps: Sequence[tuple],
        obj: TeamObject,
        *,
        gravity=(0.0, 0.0, -9.81),
        alpha: float = DEFAULT_ALPHA,
        kq: float = DEFAULT_KQ,
        coulomb_eps: float = DEFAULT_COULOMB_EPS,
    ) -> None:
        if len(arms) < 1 or len(grasps) != len(arms):
            raise ConfigError("arms", "one or more arms, each with a grasp", len(arms))
        self.arms = tuple(arms)
        self.obj = obj
        self.topo, self.body, self.offsets = stack_arms(self.arms)
        self.tips = np.array([o + a.tip_joint for o, a in zip(self.offsets, self.arms)])
        self.tipR = np.ascontiguousarray([a.tip_R for a in self.arms], dtype=float)
        self.tipp = np.ascontiguousarray([a.tip_p for a in self.arms], dtype=float)
        self.gR = np.ascontiguousarray([np.asarray(g[0], dtype=float) for g in grasps])
        self.gp = np.ascontiguousarray([np.asarray(g[1], dtype=float) for g in grasps])
        self.obj_packed = obj.packed()
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        self.fric = np.zeros((self.n, TK.FRICTION_COLS))
        self.fric[:, 0] = np.concatenate([a.damping for a in self.arms])
        self.fric[:, 1] = np.concatenate([a.friction for a in self.arms])
        self.fric[:, 2] = coulomb_eps
        self.stab = np.array([float(alpha), float(kq)])

    # ------------------------------------------------------------ sizes and packing
    @property
    def n(self) -> int:
        """Joints of all arms."""
        return int(self.topo.shape[0])

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def nx(self) -> int:
        """State length ``2 n + 13``."""
        return 2 * self.n + 13

    def pack(self, q, p_o, R_o, qd=None, v_o=None, w_o=None) -> FloatArray:
        """State vector from joints, object position [m], rotation and velocities."""
        n = self.n
        x = np.zeros(self.nx)
        x[:n] = q
        x[n : n + 3] = p_o
        x[n + 3 : n + 7] = matrix_to_quat(R_o)
        if qd is not None:
            x[n + 7 : 2 * n + 7] = qd
        if v_o is not None:
            x[2 * n + 7 : 2 * n + 10] = v_o
        if w_o is not None:
            x[2 * n + 10 :] = w_o
        return x

    def unpack(self, x) -> dict[str, FloatArray]:
        """``q, p_o, R_o, qd, v_o, w_o`` of a state."""
        n = self.n
        R = np.empty((3, 3))
        TK.quat_to_matrix(np.asarray(x[n + 3 : n + 7], dtype=float), R)
        return {
            "q": x[:n],
            "p_o": x[n : n + 3],
            "R_o": R,
            "qd": x[n + 7 : 2 * n + 7],
            "v_o": x[2 * n + 7 : 2 * n + 10],
            "w_o": x[2 * n + 10 :],
        }

    def arm_slice(self, k: int) -> slice:
        """Arm ``k``'s joints in ``q`` (and in ``qd``, ``tau``)."""
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    # ------------------------------------------------------------ dynamics
    def _kernel_args(self):
        return (
            self.topo,
            self.body,
            self.tips,
            self.tipR,
            self.tipp,
            self.gR,
            self.gp,
            self.obj_packed,
            self.gravity,
            self.fric,
            self.stab,
        )

    def derivative(self, x, tau) -> FloatArray:
        """``xdot`` at state ``x`` under joint forces ``tau`` [N m]."""
        xdot, _ = self.derivative_and_wrenches(x, tau)
        return xdot

    def derivative_and_wrenches(self, x, tau) -> tuple[FloatArray, FloatArray]:
        """``xdot`` and the wrench the object applies to each tip, (N, 6) [N, N m], world axes.

        Raises
        ------
        SimulationDiverged
            The constraint system is singular (an arm at a kinematic singularity).
        """
        xdot = np.empty(self.nx)
        lam = np.empty(6 * self.n_arms)
        ok = TK.team_derivative(  # type: ignore[call-arg]  # numba
            *self._kernel_args(),
            np.asarray(x, dtype=float),
            np.asarray(tau, dtype=float),
            xdot,
            lam,
        )
        if not ok:
            raise SimulationDiverged("the grasp constraints are singular (an arm is singular)")
        return xdot, lam.reshape(self.n_arms, 6)

    def grasp_errors(self, x) -> FloatArray:
        """Per grasp: position error [m] and rotation error vector [rad], (N, 6)."""
        n = self.n
        Rw, pw = np.empty((n, 3, 3)), np.empty((n, 3))
        err = np.empty((self.n_arms, 6))
        TK.grasp_errors(
            self.topo,
            self.body,
            self.tips,
            self.tipR,
            self.tipp,
            self.gR,
            self.gp,
            np.asarray(x, dtype=float),
            Rw,
            pw,
            err,
        )
        return err

    def velocity_errors(self, x) -> FloatArray:
        """Per grasp: tip twist minus the grasp point's twist, (N, 6) [m/s, rad/s]."""
        s = self.unpack(x)
        out = np.empty((self.n_arms, 6))
        J = np.empty((6, self.n))
        for k in range(self.n_arms):
            CK.frame_jacobian(
                self.topo, self.body, s["q"], self.tips[k], self.tipR[k], self.tipp[k], J
            )
            r = s["R_o"] @ self.gp[k]
            twist = J @ s["qd"]
            out[k, :3] = twist[:3] - (s["v_o"] + np.cross(s["w_o"], r))
            out[k, 3:] = twist[3:] - s["w_o"]
        return out

    def energy(self, x) -> float:
        """Kinetic plus gravitational potential energy [J] (zero height at the world origin)."""
        s = self.unpack(x)
        n = self.n
        M = np.empty((n, n))
        CK.crba(self.topo, self.body, s["q"], M)
        Rw, pw = np.empty((n, 3, 3)), np.empty((n, 3))
        CK.joint_placements(self.topo, self.body, s["q"], Rw, pw)
        com = np.einsum("nij,nj->ni", Rw, self.body[:, CK.COM : CK.COM + 3]) + pw
        potential = -float(self.body[:, CK.MASS] @ (com @ self.gravity))
        potential -= self.obj.mass * float(self.gravity @ s["p_o"])
        Iw = s["R_o"] @ self.obj.inertia_matrix @ s["R_o"].T
        kinetic = 0.5 * float(s["qd"] @ M @ s["qd"])
        kinetic += 0.5 * self.obj.mass * float(s["v_o"] @ s["v_o"])
        kinetic += 0.5 * float(s["w_o"] @ Iw @ s["w_o"])
        return kinetic + potential

    # ------------------------------------------------------------ initial configuration
    def grasp_targets(self, R_o, p_o) -> list[tuple[FloatArray, FloatArray]]:
        """World pose each tip must reach when the object is at ``(R_o, p_o)``."""
        R_o = np.asarray(R_o, dtype=float)
        p_o = np.asarray(p_o, dtype=float)
        return [(R_o @ self.gR[k], p_o + R_o @ self.gp[k]) for k in range(self.n_arms)]

    def solve_configuration(
        self, R_o, p_o, seeds=None, *, tol: float = 1e-10, restarts: int = 12
    ) -> FloatArray:
        """Joint angles of every arm holding the object at ``(R_o, p_o)`` at rest.

        Each arm's inverse kinematics starts from its seed (default: the middle of its
        position limits), then from ``restarts`` seeded random configurations.

        Raises
        ------
        ConfigError
            ``arms[k].grasp``: no configuration within the limits reaches the grasp.
        """
        q = np.empty(self.n)
        rng = np.random.default_rng(0)
        for k, (arm, (Rg, pg)) in enumerate(zip(self.arms, self.grasp_targets(R_o, p_o))):
            lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
            hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
            first = 0.5 * (lo + hi) if seeds is None or seeds[k] is None else seeds[k]
            tries = [np.asarray(first, dtype=float)]
            tries += [rng.uniform(lo, hi) for _ in range(restarts)]
            best: tuple[float, FloatArray | None] = (np.inf, None)
            for seed in tries:
                qk, res = solve_tip_ik(arm, Rg, pg, seed)
                if res < best[0]:
                    best = (res, qk)
                if res <= tol:
                    break
            if best[0] > tol:
                raise ConfigError(
                    f"arms[{k}].grasp",
                    f"a grasp that arm {k} ({arm.name}) reaches within its joint limits"
                    f" (closest pose error {best[0]:.3g} m + rad)",
                )
            q[self.arm_slice(k)] = best[1]
        return q

    def rest_state(self, R_o, p_o, seeds=None) -> FloatArray:
        """The state at rest with the object at ``(R_o, p_o)``."""
        return self.pack(self.solve_configuration(R_o, p_o, seeds), p_o, R_o)


class ArmTeamPlant:
    """The team as a :class:`~cooplift.protocols.Plant`: joint torques in, the chain's state out.

    The actuator clips each commanded torque to its joint's
    :func:`torque_envelope` (``saturation=True``); the task output is the object's
    position [m]; :meth:`monitor` logs each grasp's position error [m].

    Parameters
    ----------
    team
        The (true) team.
    saturation
        Clip the torques to the envelope.
    no_load_factor
        See :data:`DEFAULT_NO_LOAD_FACTOR`.
    """

    def __init__(
        self,
        team: ArmTeam,
        *,
        saturation: bool = True,
        no_load_factor: float = DEFAULT_NO_LOAD_FACTOR,
    ) -> None:
        self.team = team
        self.saturation = bool(saturation)
        self.no_load_factor = float(no_load_factor)
        self.effort = np.concatenate([a.effort_limit for a in team.arms])
        self.velocity = np.concatenate([a.velocity_limit for a in team.arms])
        n = team.n
        self.n_states, self.n_inputs, self.n_disturbance = team.nx, n, 0
        groups = [f"arm{k}" for k in range(team.n_arms)]
        joints = [f"{g}.{j}" for g, a in zip(groups, team.arms) for j in a.joint_names]
        self.state_names = (
            *(f"{j} q [rad]" for j in joints),
            "object x [m]",
            "object y [m]",
            "object z [m]",
            "object qw [-]",
            "object qx [-]",
            "object qy [-]",
            "object qz [-]",
            *(f"{j} qd [rad/s]" for j in joints),
            "object vx [m/s]",
            "object vy [m/s]",
            "object vz [m/s]",
            "object wx [rad/s]",
            "object wy [rad/s]",
            "object wz [rad/s]",
        )
        self.input_names = tuple(
            f"{g} {j} [N m]" for g, a in zip(groups, team.arms) for j in a.joint_names
        )
        self.task_names = ("object x [m]", "object y [m]", "object z [m]")
        self.input_groups = {g: team.arm_slice(k) for k, g in enumerate(groups)}
        self.task_groups = {"object": slice(0, 3)}
        self._record = self._kernel_record()

    def _kernel_record(self) -> tuple[tuple, tuple]:
        """``(params, state)`` of the plant's kernels (:mod:`cooplift.plants._team_kernels`)."""
        team = self.team
        n, N = team.n, team.n_arms
        limits = np.array([self.no_load_factor, float(self.saturation)])
        params = (*team._kernel_args(), self.effort, self.velocity, limits)
        state = (
            np.zeros(6 * N),
            np.zeros((n, 3, 3)),
            np.zeros((n, 3)),
            np.zeros((N, 6)),
            np.zeros(TK.derivative_work_size(n, N)),
        )
        return params, state

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        return self.team.derivative(x, u)

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        n = self.team.n
        return torque_envelope(
            self.effort, self.velocity, x[n + 7 : 2 * n + 7], self.no_load_factor
        )

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, np.ndarray]:
        u = np.ascontiguousarray(u_cmd, dtype=float)
        n = self.team.n
        applied, lo, hi = np.empty(n), np.empty(n), np.empty(n)
        params, state = self._record
        TK.plant_actuate(np.ascontiguousarray(x, dtype=float), u, applied, lo, hi, *params, *state)
        return applied, applied != u

    def task_output(self, x: FloatArray) -> FloatArray:
        n = self.team.n
        return np.asarray(x[n : n + 3], dtype=float).copy()

    def monitor(self, t: float, x: FloatArray) -> dict[str, FloatArray]:
        out = np.empty(self.team.n_arms)
        params, state = self._record
        TK.plant_monitor(float(t), np.ascontiguousarray(x, dtype=float), out, *params, *state)
        return {"grasp_error": out}

    def compiled(self) -> KernelSpec:
        """The plant's kernels for the compiled engine (:mod:`cooplift.plants._team_kernels`):
        the closed chain's derivative, the torque-speed envelope and the grasp errors."""
        fn = "cooplift.plants._team_kernels:plant_"
        params, state = self._kernel_record()
        slots = {s: fn + s for s in ("derivative", "actuate", "task", "monitor")}
        return KernelSpec(
            "plant",
            slots,
            params=params,
            state=state,
            diagnostics={"grasp_error": self.team.n_arms},
        )
