"""Paper A's continuous mission (models.md §10): free vehicles, a payload on the ground, the
inelastic grasp and the release.

Two plants and the two discrete maps between them:

* :class:`FreeFlight` -- ``n`` separate quadrotors (models.md §1 model each, the
  :class:`~cooplift.plants.quadrotor.QuadSwarm` dynamics) and the payload as a
  free rigid body resting on the ground.  State ``[x_1 .. x_n (12 each, models.md §1
  order), payload (13: p, v, q, w as in :mod:`cooplift.plants.quad_team`)]``.
* :class:`GroundedTeam` -- the rigidly grasped team of
  :class:`~cooplift.plants.quad_team.QuadTeam` plus the same ground contact on
  the payload.  State: the 13-vector of the team.
* :func:`attach_state` -- the perfectly inelastic grasp: the composite's linear
  momentum and its angular momentum about the composite centre of mass equal the
  sums over the vehicles and the payload just before contact (models.md §10); the
  vehicles snap onto their grasp points with the payload's attitude.
* :func:`release_state` -- the reverse map: every body leaves with the rigid-body
  velocity of its own point, ``v + R (w x r)``, and the team's angular velocity,
  so linear and angular momentum are unchanged (parallel-axis theorem).

Ground contact ([P], models.md §10 proposal): a unilateral spring-damper at the
payload's support points (the tips of the cross, ``contact_depth`` below its
centre).  At each point with penetration ``d > 0`` the normal force is
``max(0, k d - c dz)`` (no pull: it never holds the payload down), and the
tangential force is a regularised Coulomb friction ``-min(c_t |v_t|, mu f_n)
v_t / |v_t|``.  The rigid-body dynamics themselves are the kernels of
:mod:`cooplift.plants.quad_team` (:func:`team_derivative`; the free payload is a
"team" with no rotors); this module only adds the contact wrench.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cooplift.errors import ConfigError
from cooplift.plants import _quad_kernels as QK
from cooplift.plants.quad_team import (
    N_STATES,
    Payload,
    QuadTeam,
    TeamConstants,
    TeamParams,
    euler_rate_matrix,
    measure_quadrotor,
    quaternion_from_euler,
    rotation_matrix,
    team_derivative,
    yaw_rotation,
)
from cooplift.plants.quadrotor import QuadSwarm
from cooplift.protocols import FloatArray, KernelSpec

__all__ = [
    "FreeFlight",
    "GroundContact",
    "GroundedTeam",
    "attach_state",
    "contact_points",
    "contact_rate",
    "contact_wrench",
    "free_momentum",
    "ground_record",
    "payload_constants",
    "payload_rest_state",
    "release_state",
    "release_states",
    "team_momentum",
    "vehicle_kinematics",
    "yaw_rotation",
]

P, V, Q, W = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13)


@dataclass(frozen=True)
class GroundContact:
    """Unilateral spring-damper ground under the payload (models.md §10, every value [P])."""

    stiffness: float = 2.0e3
    """k per support point [N/m]; four points give a static sink of ``m_p g / (4 k)``
    (0.6 mm for 0.5 kg)."""
    damping: float = 15.0
    """c per support point [N s/m]: damping ratio about 0.5 vertically and 0.8 in
    rocking for the 0.5 kg cross (the fastest contact mode stays inside RK4's
    stability region at a 5 ms step; :func:`contact_rate` checks it)."""
    friction: float = 0.5
    """Coulomb coefficient mu [-]."""
    tangential_damping: float = 15.0
    """Slope c_t of the regularised friction below the Coulomb limit [N s/m]."""
    height: float = 0.0
    """Ground height [m]."""
    contact_depth: float = 0.2
    """Support points below the payload centre [m] (legs under the cross's tips)."""

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping", "friction", "tangential_damping", "contact_depth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0) or (name == "stiffness" and v == 0):
                raise ConfigError(f"mission.ground.{name}", "a non-negative finite number", v)
        if not math.isfinite(self.height):
            raise ConfigError("mission.ground.height", "a finite number (m)", self.height)


def contact_points(half_length: float, depth: float) -> FloatArray:
    """Support points of the cross in its own frame (from its centre): the four tips,
    ``depth`` below it, (4, 3) [m]."""
    L = float(half_length)
    return np.array([[L, 0.0, -depth], [0.0, L, -depth], [-L, 0.0, -depth], [0.0, -L, -depth]])


def contact_rate(ground: GroundContact, payload: Payload, half_length: float) -> float:
    """Largest modulus of the free payload's contact eigenvalues [1/s] (vertical bounce,
    rocking on two tips, viscous sliding and the rocking that sliding at depth
    drives); the team's are slower (more mass and inertia).  RK4 needs
    ``rate * h`` below about 2.5.  A massless payload (or one without inertia) is the limit of
    light ones: its contact modes are infinitely fast (``inf``)."""
    m, I = payload.mass, payload.inertia
    if not (m > 0 and min(I) > 0):
        return math.inf
    L, d = float(half_length), ground.contact_depth
    k, c, ct = ground.stiffness, ground.damping, ground.tangential_damping
    rates = [4 * ct / m, 4 * ct * d * d / min(I[0], I[1]), 4 * ct * L * L / I[2]]
    for mass, kk, cc in ((m, 4 * k, 4 * c), (min(I[0], I[1]), 2 * k * L * L, 2 * c * L * L)):
        rates += [float(abs(r)) for r in np.roots([mass, cc, kk])]
    return max(rates)


def ground_record(ground: GroundContact) -> FloatArray:
    """The ground as the record of the contact kernels (``G_*`` of ``plants._quad_kernels``)."""
    rec = np.zeros(QK.GROUND_SIZE)
    rec[QK.G_K], rec[QK.G_C], rec[QK.G_MU] = ground.stiffness, ground.damping, ground.friction
    rec[QK.G_CT], rec[QK.G_H] = ground.tangential_damping, ground.height
    return rec


def contact_wrench(
    x: FloatArray, points: FloatArray, ground: GroundContact
) -> tuple[FloatArray, FloatArray, float]:
    """Ground force on a rigid body with state ``x`` (13: p, v, q, w) and support
    ``points`` (body frame, from its reference point ``p``): world force (3,), torque
    about ``p`` in the body frame (3,), and the total normal force [N]
    (:func:`cooplift.plants._quad_kernels.contact_wrench`)."""
    f, tau, ws = np.zeros(3), np.zeros(3), np.zeros((2, 3, 3))
    normal = QK.contact_wrench(
        np.ascontiguousarray(x, dtype=float), points, ground_record(ground), f, tau, ws[0], ws[1]
    )
    return f, tau, float(normal)


def payload_constants(payload: Payload, gravity: float) -> TeamConstants:
    """The payload alone as a rotor-less rigid body for :func:`team_derivative`."""
    I = np.diag(payload.inertia).astype(float)
    if min(payload.inertia) <= 0 or payload.mass <= 0:
        raise ConfigError("payload", "a positive mass and inertia for the mission's free payload")
    return TeamConstants(
        mass=float(payload.mass),
        gravity=float(gravity),
        inertia=I,
        inertia_inv=np.linalg.inv(I),
        wrench_map=np.zeros((4, 0)),
        gyro=np.zeros(0),
        r_bodies=np.zeros((1, 3)),
        kft=np.array([payload.translational_drag], dtype=float),
        angular_drag=np.zeros((0, 3)),
        yaw_rot=np.zeros((0, 3, 3)),
        yaw_rot_t=np.zeros((0, 3, 3)),
        payload_offset=np.zeros(3),
    )


def payload_rest_state(
    centre: FloatArray,
    yaw: float,
    payload: Payload,
    ground: GroundContact,
    gravity: float,
    n: int = 4,
) -> FloatArray:
    """The payload at static equilibrium on the ground below ``centre`` (x, y used):
    the springs' compression carries its weight exactly."""
    sink = payload.mass * gravity / (n * ground.stiffness)
    x = np.zeros(N_STATES)
    x[P] = [centre[0], centre[1], ground.height + ground.contact_depth - sink]
    x[Q] = quaternion_from_euler(0.0, 0.0, yaw)
    return x


class FreeFlight:
    """Separate quadrotors and a free payload on the ground (see the module docstring).

    Input: ``4 n`` rotor speeds; disturbance: the world wind (3,).  Task output:
    the vehicles' positions (3 n) and the payload centre (3).
    """

    n_disturbance = 3

    def __init__(self, team: TeamParams, ground: GroundContact, half_length: float) -> None:
        self.team = team
        self.ground = ground
        self.swarm = QuadSwarm(team.quadrotors)
        self.n = team.n
        self.nq = 12 * team.n
        self.pc = payload_constants(team.payload, team.gravity)
        self.points = contact_points(half_length, ground.contact_depth)
        self._gnd = ground_record(ground)
        self._cw = np.zeros((3, 3, 3))
        self.n_states = self.nq + N_STATES
        self.n_inputs = self.swarm.n_inputs
        self.state_names = self.swarm.state_names + tuple(
            f"payload.{s}" for s in QuadTeam(team).state_names
        )
        self.input_names = self.swarm.input_names
        self.task_names = (
            *self.swarm.task_names,
            "payload.x [m]",
            "payload.y [m]",
            "payload.z [m]",
        )
        self.input_groups: Mapping[str, slice] = dict(self.swarm.input_groups)
        self.task_groups: Mapping[str, slice] = {
            **self.swarm.task_groups,
            "payload": slice(self.nq // 4, self.nq // 4 + 3),
        }

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """Each vehicle's models.md §1 dynamics; the payload's rigid body with the ground."""
        out = np.empty(self.n_states)
        out[: self.nq] = self.swarm.derivative(t, x[: self.nq], u, d)
        xp = x[self.nq :]
        xd = team_derivative(t, xp, np.zeros(0), d, self.pc)
        QK.add_contact(xp, xd, self.pc.mass, self.pc.inertia_inv, self.points, self._gnd, self._cw)
        out[self.nq :] = xd
        return out

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Clip rotor speeds to ``[0, omega_max]``."""
        return self.swarm.actuate(x[: self.nq], u_cmd)

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotor-speed limits [rad/s]."""
        return self.swarm.input_limits(x[: self.nq])

    def task_output(self, x: FloatArray) -> FloatArray:
        """Vehicle positions (3 n) and payload centre (3) [m]."""
        return np.concatenate([self.swarm.task_output(x[: self.nq]), x[self.nq : self.nq + 3]])

    def normal_force(self, x: FloatArray) -> float:
        """Total ground normal force on the payload [N]."""
        return contact_wrench(x[self.nq :], self.points, self.ground)[2]

    def monitor(self, t: float, x: FloatArray) -> dict[str, FloatArray]:
        """Logged each control step: the ground's normal force on the payload [N]."""
        return {"normal_force_N": np.array([self.normal_force(x)])}

    def compiled(self) -> KernelSpec:
        """The free flight's kernels (``free_*`` of :mod:`cooplift.plants._quad_kernels`):
        the vehicles' :meth:`QuadSwarm.compiled` records, the payload's rigid body and
        the ground, and the normal force as the ``monitor`` slot."""
        c = self.pc
        mod = "cooplift.plants._quad_kernels"
        swarm = self.swarm.compiled()
        payload = (
            float(c.mass),
            float(c.gravity),
            c.inertia,
            c.inertia_inv,
            c.wrench_map,
            c.gyro,
            c.r_bodies,
            c.kft,
            c.angular_drag,
            c.yaw_rot,
            c.yaw_rot_t,
            c.payload_offset,
        )
        return KernelSpec(
            "plant",
            {slot: f"{mod}:free_{slot}" for slot in _SLOTS},
            params=(*swarm.params, *payload, self.points, self._gnd),
            state=(*swarm.state, np.zeros(0), np.zeros((3, 3)), np.zeros((3, 3, 3))),
            diagnostics={"normal_force_N": 1},
        )


_SLOTS = ("derivative", "actuate", "task", "monitor")


class GroundedTeam(QuadTeam):
    """The rigidly grasped team (:class:`QuadTeam`) with the ground under its payload."""

    def __init__(self, params: TeamParams, ground: GroundContact, half_length: float) -> None:
        super().__init__(params)
        self.ground = ground
        # support points relative to the composite centre of mass, frame B
        self.points = np.ascontiguousarray(
            contact_points(half_length, ground.contact_depth) - params.com_offset
        )
        self._gnd = ground_record(ground)
        self._cw = np.zeros((3, 3, 3))

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """:func:`team_derivative` plus the ground's wrench."""
        xd = super().derivative(t, x, u, d)
        QK.add_contact(
            np.ascontiguousarray(x, dtype=float),
            xd,
            self.consts.mass,
            self.consts.inertia_inv,
            self.points,
            self._gnd,
            self._cw,
        )
        return xd

    def jacobians(
        self, t: float, x: FloatArray, u: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(df/dx, df/du)`` by central differences extrapolated to the zero step
        (:func:`cooplift._numdiff.jacobian`): the ground's wrench is not differentiated
        by the team's complex step."""
        from cooplift._numdiff import jacobian

        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        A = jacobian(lambda z: self.derivative(t, z, u, d), x, name="x")[0]
        B = jacobian(lambda z: self.derivative(t, x, z, d), u, name="u")[0]
        return A, B

    def normal_force(self, x: FloatArray) -> float:
        """Total ground normal force on the payload [N]."""
        return contact_wrench(x, self.points, self.ground)[2]

    def compiled(self) -> KernelSpec:
        """The team's kernels with the ground (``grounded_*`` of
        :mod:`cooplift.plants._quad_kernels`), the normal force as the ``monitor`` slot."""
        mod = "cooplift.plants._quad_kernels"
        return KernelSpec(
            "plant",
            {slot: f"{mod}:grounded_{slot}" for slot in _SLOTS},
            params=(*self._kernel_params(), self.points, self._gnd),
            state=(np.zeros((3, 3)), np.zeros((3, 3, 3))),
            diagnostics={"normal_force_N": 1},
        )

    def monitor(self, t: float, x: FloatArray) -> dict[str, FloatArray]:
        """Logged each control step: the ground's normal force on the payload [N]."""
        return {"normal_force_N": np.array([self.normal_force(x)])}


# ------------------------------------------------------------------ kinematics
def _euler_rotation(phi: float, theta: float, psi: float) -> FloatArray:
    return rotation_matrix(quaternion_from_euler(phi, theta, psi))


def vehicle_kinematics(xq: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """World position, world velocity, rotation and body rates of one models.md §1 state.

    The Euler rates are turned into body rates exactly (``w_b = E^-1 (dphi, dtheta,
    dpsi)``); at the small angles of a grasp the two differ by the models.md §1
    small-angle approximation only.
    """
    phi, theta, psi = xq[0], xq[2], xq[4]
    R = _euler_rotation(phi, theta, psi)
    wb = np.linalg.solve(euler_rate_matrix(phi, theta), np.array([xq[1], xq[3], xq[5]]))
    return np.array([xq[8], xq[10], xq[6]]), np.array([xq[9], xq[11], xq[7]]), R, wb


def free_momentum(
    x: FloatArray, team: TeamParams, about: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Linear momentum [kg m/s] and angular momentum about the world point ``about``
    [kg m^2/s] of the separate bodies (vehicles and payload), world frame."""
    n = team.n
    L = np.zeros(3)
    H = np.zeros(3)
    for k, qp in enumerate(team.quadrotors):
        p, v, R, wb = vehicle_kinematics(x[12 * k : 12 * k + 12])
        L += qp.mass * v
        H += qp.mass * np.cross(p - about, v) + R @ (np.diag(qp.inertia) @ wb)
    xp = x[12 * n :]
    Rp = rotation_matrix(xp[Q])
    mp = team.payload.mass
    L += mp * xp[V]
    H += mp * np.cross(xp[P] - about, xp[V]) + Rp @ (np.diag(team.payload.inertia) @ xp[W])
    return L, H


def team_momentum(x: FloatArray, team: TeamParams) -> tuple[FloatArray, FloatArray]:
    """Linear momentum and angular momentum about the composite centre of mass of the
    rigid team, world frame."""
    R = rotation_matrix(x[Q])
    return team.mass * x[V], R @ (team.inertia @ x[W])


def attach_state(x: FloatArray, team: TeamParams) -> tuple[FloatArray, dict[str, Any]]:
    """Perfectly inelastic grasp: the free state (12 n + 13) -> the team state (13).

    The composite frame takes the payload's attitude; its centre of mass the point
    that makes the vehicles sit on their grasp points.  Velocity and angular
    velocity follow from conservation of the linear momentum and of the angular
    momentum about that centre of mass (computed with the bodies' actual
    positions and velocities just before contact).  Returns the team state and a
    record of the impact (momenta, kinetic energy lost, contact speeds, offsets
    from the grasp points, vehicle and payload attitudes).
    """
    n = team.n
    xp = x[12 * n :]
    Rp = rotation_matrix(xp[Q])
    p_com = xp[P] + Rp @ team.com_offset
    L, H = free_momentum(x, team, p_com)
    v_com = L / team.mass
    w_body = np.linalg.solve(team.inertia, Rp.T @ H)
    xt = np.zeros(N_STATES)
    xt[P] = p_com
    xt[V] = v_com
    xt[Q] = xp[Q] / np.linalg.norm(xp[Q])
    xt[W] = w_body
    # record
    speeds, offsets, atts, ke_before = [], [], [], 0.0
    for k, (qp, att) in enumerate(zip(team.quadrotors, team.attachments)):
        p, v, _R, wb = vehicle_kinematics(x[12 * k : 12 * k + 12])
        grasp, grasp_v, _, _ = measure_quadrotor(xp, np.asarray(att.position, float), 0.0)
        speeds.append(float(np.linalg.norm(v - grasp_v)))
        offsets.append(float(np.linalg.norm(p - grasp)))
        atts.append([float(x[12 * k]), float(x[12 * k + 2]), float(x[12 * k + 4])])
        ke_before += 0.5 * qp.mass * float(v @ v) + 0.5 * float(wb @ np.diag(qp.inertia) @ wb)
    ke_before += 0.5 * team.payload.mass * float(xp[V] @ xp[V]) + 0.5 * float(
        xp[W] @ np.diag(team.payload.inertia) @ xp[W]
    )
    ke_after = 0.5 * team.mass * float(v_com @ v_com) + 0.5 * float(w_body @ team.inertia @ w_body)
    L2, H2 = team_momentum(xt, team)
    from cooplift.plants.quad_team import euler_from_quaternion

    info = {
        "contact_speeds_m_s": speeds,
        "grasp_offsets_m": offsets,
        "vehicle_attitudes_rad": atts,
        "payload_attitude_rad": list(euler_from_quaternion(xp[Q])),
        "linear_momentum_before": L.tolist(),
        "linear_momentum_after": L2.tolist(),
        "angular_momentum_before": H.tolist(),
        "angular_momentum_after": H2.tolist(),
        "kinetic_energy_lost_J": ke_before - ke_after,
    }
    return xt, info


def release_state(x: FloatArray, team: TeamParams) -> FloatArray:
    """Reverse map: the team state (13) -> the free state (12 n + 13).

    Vehicle ``k`` leaves from ``p + R r_k`` with velocity ``v + R (w x r_k)``,
    attitude ``R R_z(psi_k)`` and body rates ``R_z(psi_k)^T w`` (what it measures,
    :func:`~cooplift.plants.quad_team.measure_quadrotor`); the payload from its centre
    with the same rigid-body velocity field (:func:`release_states` of one state).
    """
    return release_states(np.asarray(x, float)[None, :], team)[0]


def release_states(X: FloatArray, team: TeamParams) -> FloatArray:
    """:func:`release_state` of every row of ``X`` (N, 13) -> (N, 12 n + 13)
    (:func:`cooplift.plants._quad_kernels.release_rows`)."""
    X = np.ascontiguousarray(X, dtype=float).reshape(-1, N_STATES)
    rq = np.ascontiguousarray(team.positions, dtype=float)
    Rz = np.ascontiguousarray([yaw_rotation(float(a)) for a in team.yaws]).reshape(-1, 3, 3)
    out = np.zeros((X.shape[0], 12 * team.n + N_STATES))
    QK.release_rows(
        X,
        rq,
        Rz,
        np.ascontiguousarray(-team.com_offset, dtype=float),
        yaw_rotation(0.0),
        out,
        np.zeros((8, 3)),
        np.zeros((2, 3, 3)),
    )
    return out
