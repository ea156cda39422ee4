"""n quadrotors rigidly grasping one payload: the composite rigid body.

The team is simulated as one rigid body with full 3-D rotational dynamics
(unit quaternion, no small-angle assumption).  Controllers may use the
Euler-angle SDC form of models.md §1/§3 with the composite mass and inertia; the
conversion helpers are here.

State (13), the one place it is laid out::

    x = [p (3), v (3), q (4), w (3)]

``p`` is the composite centre of mass in the world frame [m], ``v`` its
velocity [m/s], ``q = (q_w, q_x, q_y, q_z)`` the unit quaternion rotating the
payload frame B into the world frame, ``w`` the body angular velocity in B
[rad/s].  Frame B is parallel to the payload axes with its origin at the
composite centre of mass (models.md §2; for a symmetric layout this is the
payload centre).

Input: the ``4 n`` rotor speeds, quadrotor by quadrotor, rotors numbered as in
:mod:`cooplift.plants.quadrotor` [rad/s].  Disturbance: the world-frame wind
velocity (3,) [m/s]; each body (every quadrotor and the payload) feels drag
``K_ft * (wind - v_body)`` on its own relative airspeed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cooplift.errors import ConfigError
from cooplift.plants import _quad_kernels as QK
from cooplift.plants.quadrotor import QuadrotorParams, rotor_mapping
from cooplift.protocols import FloatArray, KernelSpec

__all__ = [
    "Attachment",
    "Payload",
    "QuadTeam",
    "TeamParams",
    "allocation_matrix",
    "cross_layout",
    "cross_payload",
    "euler_from_quaternion",
    "euler_rate_matrix",
    "measure_quadrotor",
    "quaternion_from_euler",
    "rotation_matrix",
    "structure_from_measurement",
    "team_derivative",
    "team_euler_state",
    "team_state",
    "yaw_rotation",
]

P, V, Q, W = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13)
N_STATES = 13


@dataclass(frozen=True)
class Attachment:
    """Where one quadrotor grasps the payload."""

    position: tuple[float, float, float]
    """Quadrotor centre in the payload frame, relative to the payload centre [m]."""
    yaw: float = 0.0
    """Yaw of the quadrotor's body frame relative to the payload frame [rad]."""


@dataclass(frozen=True)
class Payload:
    """The carried object (payload frame at its centre of mass, principal axes)."""

    mass: float = 0.5
    """Payload mass m_p [kg] (models.md §2 nominal 0.5 kg)."""
    inertia: tuple[float, float, float] = (0.5 * 0.25 / 6, 0.5 * 0.25 / 6, 0.5 * 0.25 / 3)
    """Principal moments of inertia about its centre [kg m^2]; the default is the
    models.md §2 cross of two bars, half-length 0.5 m, 0.5 kg."""
    translational_drag: tuple[float, float, float] = (5.567e-4, 5.567e-4, 6.354e-4)
    """Drag on the payload's relative airspeed [N s/m]; [P] default: one set-B
    quadrotor's K_ft (the cross is slender)."""


def cross_payload(mass: float = 0.5, half_length: float = 0.5) -> Payload:
    """Homogeneous cross of two crossed uniform bars (models.md §2)."""
    ip = mass * half_length**2 / 6.0
    return Payload(mass=mass, inertia=(ip, ip, 2.0 * ip))


def cross_layout(n: int = 4, radius: float = 0.5, yaw: float = 0.0) -> tuple[Attachment, ...]:
    """``n`` quadrotors evenly spaced on a circle (``n = 4``: the models.md §2 cross).

    Quadrotor ``k`` sits at angle ``2 pi k / n`` from the payload ``x`` axis.
    """
    if n < 1:
        raise ConfigError("quadrotors", "at least one quadrotor", n)
    out = []
    for k in range(n):
        a = 2.0 * math.pi * k / n
        c, s = round(math.cos(a), 15), round(math.sin(a), 15)
        out.append(Attachment(position=(radius * c, radius * s, 0.0), yaw=yaw))
    return tuple(out)


def yaw_rotation(a: float) -> FloatArray:
    """``R_z(a)`` (3, 3): a quadrotor's body frame relative to the payload frame."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def allocation_matrix(positions: FloatArray, yaws: FloatArray) -> FloatArray:
    """The team's wrench map ``H = [H_1 ... H_n]`` (4 x 4n).

    ``U = H u_bar`` sums the vehicles' wrenches ``u_q = (F_q, M_xq, M_yq, M_zq)``
    into the composite's ``(F, tau_x, tau_y, tau_z)``; ``H_q`` depends only on
    where vehicle ``q`` holds the payload: its attachment point ``positions[q]``
    (n, 3) [m] relative to the composite centre of mass and its yaw offset
    ``yaws[q]`` (n,) [rad] (Paper A's allocation; :mod:`cooplift.allocation`
    inverts it).
    """
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[0]
    H = np.zeros((4, 4 * n))
    for k in range(n):
        x, y = positions[k, 0], positions[k, 1]
        c, s = math.cos(yaws[k]), math.sin(yaws[k])
        H[:, 4 * k : 4 * k + 4] = [[1, 0, 0, 0], [y, c, -s, 0], [-x, s, c, 0], [0, 0, 0, 1]]
    return H


@dataclass(frozen=True)
class TeamParams:
    """Quadrotors, their attachments and the payload.

    Raises :class:`ConfigError` naming the offending field for coincident or
    overlapping attachments, mismatched lengths and a payload the rotors cannot
    lift at full speed.
    """

    quadrotors: tuple[QuadrotorParams, ...]
    """One parameter set per quadrotor."""
    attachments: tuple[Attachment, ...]
    """One attachment per quadrotor."""
    payload: Payload = field(default_factory=cross_payload)
    """The carried object."""

    def __post_init__(self) -> None:
        n = len(self.quadrotors)
        if n < 1:
            raise ConfigError("quadrotors", "at least one quadrotor", n)
        if len(self.attachments) != n:
            raise ConfigError(
                "quadrotors", f"{n} attachments (one per quadrotor)", len(self.attachments)
            )
        if not (math.isfinite(self.payload.mass) and self.payload.mass >= 0):
            raise ConfigError("payload.mass", "a non-negative number (kg)", self.payload.mass)
        if min(self.payload.inertia) < 0:
            raise ConfigError(
                "payload.inertia", "non-negative moments (kg m^2)", self.payload.inertia
            )
        pos = np.array([a.position for a in self.attachments], dtype=float)
        if pos.shape != (n, 3) or not np.all(np.isfinite(pos)):
            raise ConfigError("quadrotors[*].position", "three finite numbers each (m)")
        for j in range(n):
            for i in range(j):
                dist = float(np.linalg.norm(pos[j] - pos[i]))
                need = max(self.quadrotors[i].arm_length, self.quadrotors[j].arm_length)
                if dist < need:
                    raise ConfigError(
                        f"quadrotors[{j}].position",
                        f"a point at least one arm length ({need:g} m) from quadrotors[{i}] "
                        f"at {pos[i].tolist()} (attachments coincide or overlap)",
                        pos[j].tolist(),
                    )
        lift, weight = self.max_total_thrust, self.mass * self.gravity
        if lift <= weight:
            raise ConfigError(
                "payload.mass",
                f"a payload the rotors can lift: at full speed they give {lift:.3g} N, "
                f"the team weighs {weight:.3g} N (payload at most "
                f"{(lift / self.gravity) - sum(q.mass for q in self.quadrotors):.3g} kg)",
                self.payload.mass,
            )

    # ---------------------------------------------------------------- derived
    @property
    def n(self) -> int:
        """Number of quadrotors."""
        return len(self.quadrotors)

    @property
    def gravity(self) -> float:
        """g [m/s^2] (from the first quadrotor's parameters)."""
        return self.quadrotors[0].gravity

    @property
    def mass(self) -> float:
        """Composite mass m_p + sum m_q [kg]."""
        return self.payload.mass + sum(q.mass for q in self.quadrotors)

    @property
    def com_offset(self) -> FloatArray:
        """Composite centre of mass in the payload frame, from the payload centre [m]."""
        pos = np.array([a.position for a in self.attachments], dtype=float)
        mq = np.array([q.mass for q in self.quadrotors])
        return (mq @ pos) / self.mass

    @property
    def positions(self) -> FloatArray:
        """Quadrotor centres relative to the composite centre of mass, (n, 3) [m]."""
        pos = np.array([a.position for a in self.attachments], dtype=float)
        return pos - self.com_offset

    @property
    def yaws(self) -> FloatArray:
        """Yaw offsets (n,) [rad]."""
        return np.array([a.yaw for a in self.attachments], dtype=float)

    @property
    def inertia(self) -> FloatArray:
        """Composite inertia about the centre of mass in frame B (3x3) [kg m^2].

        ``I_p`` shifted by the parallel-axis theorem, plus each quadrotor's
        ``R_z(psi_q) I_q R_z^T(psi_q) + m_q (|r_q|^2 I - r_q r_q^T)`` (models.md §2).
        """
        c = -self.com_offset  # payload centre relative to the composite COM
        I = np.diag(self.payload.inertia).astype(float)
        I += self.payload.mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
        for qp, r, psi in zip(self.quadrotors, self.positions, self.yaws):
            Rz = yaw_rotation(psi)
            I += Rz @ np.diag(qp.inertia) @ Rz.T + qp.mass * (
                float(r @ r) * np.eye(3) - np.outer(r, r)
            )
        return I

    @property
    def max_total_thrust(self) -> float:
        """Sum of all rotors' thrust at their speed limits [N]."""
        return float(sum(q.max_thrust for q in self.quadrotors))

    @property
    def wrench_map(self) -> FloatArray:
        """``(4, 4n)`` map from squared rotor speeds to the composite wrench
        ``(F, tau_x, tau_y, tau_z)``: ``sum_q H_q Gamma_q`` (models.md §2)."""
        H = allocation_matrix(self.positions, self.yaws)
        blocks = [
            H[:, 4 * k : 4 * k + 4]
            @ rotor_mapping(q.thrust_coefficient, q.drag_coefficient, q.arm_length)
            for k, q in enumerate(self.quadrotors)
        ]
        return np.hstack(blocks)

    @property
    def omega_max(self) -> FloatArray:
        """Upper rotor-speed limits per input (4n,) [rad/s]."""
        return np.repeat([q.omega_max for q in self.quadrotors], 4)

    def constants(self) -> TeamConstants:
        """Pack the numbers :func:`team_derivative` needs into plain arrays."""
        n = self.n
        I = self.inertia
        r_bodies = np.vstack([self.positions, -self.com_offset[None, :]])
        kft = np.array(
            [q.translational_drag for q in self.quadrotors] + [self.payload.translational_drag],
            dtype=float,
        )
        ang = np.zeros((n, 3))
        rz = np.zeros((n, 3, 3))
        for k, (qp, psi) in enumerate(zip(self.quadrotors, self.yaws)):
            ang[k] = qp.angular_drag
            rz[k] = yaw_rotation(psi)
        gyro = np.concatenate(
            [q.rotor_inertia * np.array([1.0, -1.0, 1.0, -1.0]) for q in self.quadrotors]
        )
        return TeamConstants(
            mass=self.mass,
            gravity=self.gravity,
            inertia=I,
            inertia_inv=np.asarray(np.linalg.inv(I), dtype=np.float64),
            wrench_map=self.wrench_map,
            gyro=gyro,
            r_bodies=r_bodies,
            kft=kft,
            angular_drag=ang,
            yaw_rot=rz,
            yaw_rot_t=np.ascontiguousarray(np.transpose(rz, (0, 2, 1))),
            payload_offset=-self.com_offset,
        )


def identical_team(
    quad: QuadrotorParams, attachments: Sequence[Attachment], payload: Payload | None = None
) -> TeamParams:
    """A team of identical quadrotors."""
    return TeamParams(
        quadrotors=tuple(quad for _ in attachments),
        attachments=tuple(attachments),
        payload=cross_payload() if payload is None else payload,
    )


class TeamConstants(NamedTuple):
    """Plain-array form of :class:`TeamParams` for the pure dynamics function."""

    mass: float
    gravity: float
    inertia: FloatArray
    inertia_inv: FloatArray
    wrench_map: FloatArray
    gyro: FloatArray
    r_bodies: FloatArray
    kft: FloatArray
    angular_drag: FloatArray
    yaw_rot: FloatArray
    yaw_rot_t: FloatArray
    payload_offset: FloatArray


# ------------------------------------------------------------------ rotations
def rotation_matrix(q: FloatArray) -> FloatArray:
    """Rotation matrix of a (not necessarily unit) quaternion ``(w, x, y, z)``."""
    R = np.empty((3, 3))
    QK.rotation(np.asarray(q, float), R)
    return R


def quaternion_from_euler(phi: float, theta: float, psi: float) -> FloatArray:
    """Unit quaternion of ``R = R_z(psi) R_y(theta) R_x(phi)`` (ZYX, models.md §1)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def euler_from_quaternion(q: FloatArray) -> tuple[float, float, float]:
    """ZYX Euler angles ``(phi, theta, psi)`` of a quaternion [rad]
    (:func:`cooplift.plants._quad_kernels.euler_angles`)."""
    phi, theta, psi = QK.euler_angles(np.ascontiguousarray(q, dtype=float))
    return float(phi), float(theta), float(psi)


def euler_rate_matrix(phi: float, theta: float) -> FloatArray:
    """``E`` with ``(dphi, dtheta, dpsi) = E @ w_body`` for ZYX angles: the columns of
    :func:`cooplift.plants._quad_kernels.euler_rates` applied to the unit body rates."""
    E = np.empty((3, 3))
    col = np.empty(3)
    for j, e in enumerate(np.eye(3)):
        QK.euler_rates(float(phi), float(theta), e, col)
        E[:, j] = col
    return E


def team_state(
    position: Sequence[float],
    euler: Sequence[float] = (0.0, 0.0, 0.0),
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    body_rates: Sequence[float] = (0.0, 0.0, 0.0),
) -> FloatArray:
    """Pack a team state vector (composite COM position, ZYX angles, ...)."""
    x = np.zeros(N_STATES)
    x[P] = position
    x[V] = velocity
    x[Q] = quaternion_from_euler(*euler)
    x[W] = body_rates
    return x


def team_euler_state(x: FloatArray) -> FloatArray:
    """The team state in the models.md §1 Euler order
    ``[phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy]``."""
    z = np.empty(12)
    QK.euler_state(np.asarray(x, float), np.empty(3), z)
    return z


def team_derivative(
    t: float,
    x: FloatArray,
    omega: FloatArray,
    wind: FloatArray,
    c: TeamConstants,
) -> FloatArray:
    """Rigid-body dynamics of the team.

    ``m dv/dt = -m g e3 + R e3 F + sum_b K_ft,b (wind - v_b)`` and
    ``I dw/dt = -w x I w + tau + tau_gyro + tau_drag``, with ``(F, tau) =
    wrench_map @ omega**2`` and the rotor gyroscopic torque
    ``sum_q J_r Omega_bar_q (w x e3)``.
    """
    xd = np.empty(N_STATES)
    wk = np.empty((3, 3))  # the plant slots' workspace (unused by the dynamics)
    QK.team_derivative(
        float(t),
        np.asarray(x, float),
        np.asarray(omega, float),
        np.asarray(wind, float),
        xd,
        c.mass,
        c.gravity,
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
        c.payload_offset,
        wk,
    )
    return xd


# ----------------------------------------------------------- measurement model
def measure_quadrotor(x: FloatArray, r: FloatArray, yaw: float) -> tuple[FloatArray, ...]:
    """What quadrotor at ``r`` (from the COM, frame B) with yaw offset ``yaw`` measures.

    Returns its own world position, world velocity, rotation matrix and body
    rates in its own frame (:func:`cooplift.plants._quad_kernels.measure`).
    """
    pq, vq, Rq, wq = np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3)
    QK.measure(
        np.asarray(x, float),
        np.asarray(r, float),
        yaw_rotation(yaw),
        pq,
        vq,
        Rq,
        wq,
        np.empty((3, 3)),
        np.empty(3),
        np.empty(3),
    )
    return pq, vq, Rq, wq


def structure_from_measurement(
    p_q: FloatArray, v_q: FloatArray, R_q: FloatArray, w_q: FloatArray, r: FloatArray, yaw: float
) -> FloatArray:
    """Invert :func:`measure_quadrotor`: the structure's Euler state (models.md §1 order)
    as quadrotor ``q`` reconstructs it from its own measurement (models.md §2 A2)."""
    z = np.empty(12)
    f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    QK.structure_state(
        f(p_q),
        f(v_q),
        f(R_q),
        f(w_q),
        f(r),
        yaw_rotation(yaw),
        z,
        np.empty((3, 3)),
        *(np.empty(3) for _ in range(4)),
    )
    return z


class QuadTeam:
    """Plant: the rigidly grasped team (see the module docstring for x, u, d).

    Parameters
    ----------
    params
        The team's (true, possibly perturbed) parameters.
    """

    n_disturbance = 3

    def __init__(self, params: TeamParams) -> None:
        self.params = params
        self.consts = params.constants()
        n = params.n
        self.n_states = N_STATES
        self.n_inputs = 4 * n
        self._hi = np.ascontiguousarray(params.omega_max, dtype=float)
        self._wk = np.zeros((3, 3))  # the plant slots' workspace
        self.state_names = (
            "x [m]",
            "y [m]",
            "z [m]",
            "vx [m/s]",
            "vy [m/s]",
            "vz [m/s]",
            "qw [-]",
            "qx [-]",
            "qy [-]",
            "qz [-]",
            "p [rad/s]",
            "q [rad/s]",
            "r [rad/s]",
        )
        self.input_names = tuple(f"q{k}.w{i + 1} [rad/s]" for k in range(n) for i in range(4))
        self.task_names = ("x [m]", "y [m]", "z [m]")
        self.input_groups: Mapping[str, slice] = {
            f"quad{k}": slice(4 * k, 4 * k + 4) for k in range(n)
        }
        self.task_groups: Mapping[str, slice] = {"payload": slice(0, 3)}

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """Composite rigid-body dynamics (:func:`team_derivative`)."""
        return team_derivative(t, x, u, d, self.consts)

    def jacobians(
        self, t: float, x: FloatArray, u: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(df/dx, df/du)`` exactly: a complex step
        (:func:`cooplift._numdiff.complex_step`) through the compiled
        :func:`~cooplift.plants._quad_kernels.team_derivative`, compiled for complex128
        (the quadratic drag's ``w |w|`` differentiated as ``2 |w|``)."""
        from cooplift._numdiff import complex_step

        c = self.consts
        xc = np.asarray(x, dtype=float).astype(complex)
        uc = np.asarray(u, dtype=float).astype(complex)
        dc = np.asarray(d, dtype=float).astype(complex)
        wk = np.empty((3, 3))

        def f(xz: np.ndarray, uz: np.ndarray) -> np.ndarray:
            xd = np.empty(N_STATES, complex)
            QK.team_derivative(
                float(t),
                xz,
                uz,
                dc,
                xd,
                c.mass,
                c.gravity,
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
                c.payload_offset,
                wk,
            )
            return xd

        return complex_step(lambda z: f(z, uc), xc.real), complex_step(lambda w: f(xc, w), uc.real)

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Clip each rotor speed to ``[0, omega_max]``; flag the clipped ones."""
        u_cmd = np.asarray(u_cmd, float)
        u, lo, hi = np.empty_like(u_cmd), np.empty_like(u_cmd), np.empty_like(u_cmd)
        QK.plant_actuate(x, u_cmd, u, lo, hi, *self._kernel_params(), self._wk)  # type: ignore[call-arg]  # numba
        return u, u != u_cmd

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotor-speed limits [rad/s]."""
        return np.zeros(self.n_inputs), self._hi.copy()

    def task_output(self, x: FloatArray) -> FloatArray:
        """Payload centre in the world frame [m]."""
        y = np.empty(3)
        QK.plant_task(np.asarray(x, float), y, *self._kernel_params(), self._wk)  # type: ignore[call-arg]  # numba
        return y

    def _kernel_params(self) -> tuple:
        c = self.consts
        return (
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
            self._hi,
            c.payload_offset,
        )

    def compiled(self) -> KernelSpec:
        """The team's kernels (:mod:`cooplift.plants._quad_kernels`, the standard plant slots)."""
        mod = "cooplift.plants._quad_kernels"
        return KernelSpec(
            "plant",
            {
                "derivative": f"{mod}:team_derivative",
                "actuate": f"{mod}:plant_actuate",
                "task": f"{mod}:plant_task",
            },
            params=self._kernel_params(),
            state=(np.zeros((3, 3)),),
        )

    def quad_positions(self, x: FloatArray) -> FloatArray:
        """World positions of the quadrotor centres, (n, 3) [m]."""
        R = rotation_matrix(x[Q])
        return x[P][None, :] + self.params.positions @ R.T

    def delivered_wrench(self, omega: FloatArray) -> FloatArray:
        """Composite wrench ``(F, tau_x, tau_y, tau_z)`` the rotor speeds produce."""
        return self.consts.wrench_map @ (np.asarray(omega) ** 2)
