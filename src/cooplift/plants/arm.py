"""A 3-link planar arm in a vertical plane (Paper B §3, models.md §6).

Equation of motion (Paper B eq. 25)::

    D(q) qdd + C(q, qd) qd + G(q) + b(qd) = u + J(q)^T f_e

with the mass matrix, Christoffel Coriolis matrix and gravity of models.md §6, the
smoothed Stribeck friction ``b`` and the motor torque-speed envelope of Paper B
eqs. (39)-(40) as actuator saturation.  A point-mass payload at the end
effector (models.md §6 Case 1) is folded exactly into link 3 (composite mass,
centre of mass and inertia), which is the same model as the augmentation
``D' = D + m J_v^T J_v``.

The numerical work happens in :mod:`cooplift.plants._arm_kernels` (compiled,
cached); this module holds the parameters and a NumPy-facing API.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, fields, replace
from typing import Literal

import numpy as np

from cooplift.errors import ConfigError, InfeasibleLoadError, UnreachablePoseError
from cooplift.plants import _arm_kernels as K
from cooplift.protocols import FloatArray, KernelSpec

__all__ = [
    "ArmParams",
    "ArmPlant",
    "PlanarArm",
    "arm_jacobians",
    "friction_linearised",
    "friction_nonviscous_slope",
]


def friction_nonviscous_slope(p: FloatArray, qd) -> FloatArray:
    """``d b_nv,j / d qd_j`` (3,) of the kernels' smoothed Stribeck friction [N m s/rad].

    The derivative of :func:`cooplift.plants._arm_kernels.friction_nonviscous_terms`,
    ``b_nv(w) = (b_d + (b_s - b_d) e^{-|w|/eps}) tanh(w/eps_s)``::

        b_nv'(w) = (b_d + (b_s - b_d) e^{-|w|/eps}) (1 - tanh^2(w/eps_s)) / eps_s
                   - (b_s - b_d) / eps e^{-|w|/eps} |tanh(w/eps_s)|

    (``sign(w) tanh(w/eps_s) = |tanh(w/eps_s)|``, so the slope is continuous at
    ``w = 0``, where it is ``b_s / eps_s``).  ``p`` is a packed parameter vector.
    """
    w = np.asarray(qd, dtype=float)
    eps, eps_s = float(p[24]), float(p[25])
    bd = np.asarray(p[18:21], dtype=float)
    bs = np.asarray(p[21:24], dtype=float)
    e = np.exp(-np.abs(w) / eps)
    th = np.tanh(w / eps_s)
    return (bd + (bs - bd) * e) * (1.0 - th * th) / eps_s - (bs - bd) / eps * e * np.abs(th)


def friction_linearised(p: FloatArray, qd) -> FloatArray:
    """A packed parameter vector whose friction is ``b``'s tangent slope at ``qd``, viscous.

    The non-viscous coefficients are zeroed and each joint's viscous
    coefficient becomes ``b_v + b_nv'(qd)``, so the friction's slope at ``qd``
    is kept and its curvature is gone.  The arm's dynamics are affine in the
    joint torque balance's friction term with coefficients that depend on
    ``q`` only, so a plant built on these parameters has the same ``d xdot /
    d qd`` at ``qd`` as the true one (used for exact Jacobians: the rest of
    the model is quadratic in ``qd``).
    """
    out = np.array(p, dtype=float, copy=True)
    out[15:18] = out[15:18] + friction_nonviscous_slope(p, qd)
    out[18:24] = 0.0
    return out


def _vec3(name: str, value, *, positive: bool = False, nonneg: bool = False) -> tuple:
    try:
        arr = tuple(float(v) for v in value)
    except TypeError as err:
        raise ConfigError(name, "a list of 3 numbers", value) from err
    if len(arr) != 3:
        raise ConfigError(name, "a list of 3 numbers", list(value))
    for i, v in enumerate(arr):
        if not math.isfinite(v):
            raise ConfigError(f"{name}[{i}]", "a finite number", v)
        if positive and not v > 0:
            raise ConfigError(f"{name}[{i}]", "a positive number", v)
        if nonneg and v < 0:
            raise ConfigError(f"{name}[{i}]", "a non-negative number", v)
    return arr


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of one 3-link planar arm.

    Defaults are the models.md §6 placeholders ([P]; the parameters of Paper B's
    reference [12] are not available): both arms identical, ``r_i = l_i / 2``
    and ``I_i = m_i l_i^2 / 12`` (uniform bars) unless given.

    Attributes
    ----------
    lengths
        Link lengths ``l_i`` [m].
    masses
        Link masses ``m_i`` [kg].
    com
        Distance from joint ``i`` to the centre of mass of link ``i`` [m];
        ``None`` means mid-link.
    inertias
        Centroidal moments of inertia about the joint axis direction [kg m^2];
        ``None`` means uniform bars ``m l^2 / 12``.
    base
        Position of the first joint in the world plane [m].
    gravity
        Gravitational acceleration along -Y [m/s^2].
    viscous
        Viscous friction coefficients ``b_v`` [N m s/rad].
    coulomb
        Dynamic (Coulomb) friction ``b_d`` [N m].
    static
        Static (breakaway) friction ``b_s`` [N m].
    stribeck_speed
        Stribeck velocity ``epsilon`` of the exponential decay [rad/s].
    smoothing_speed
        Velocity scale ``epsilon_s`` of the ``tanh`` that smooths the sign [rad/s].
    stall_torque
        Motor stall torques ``u_stall`` [N m].
    no_load_speed
        Motor no-load speeds ``omega_nl`` [rad/s].
    payload
        Point mass rigidly held at the end effector [kg].
    """

    lengths: tuple[float, float, float] = (0.5, 0.5, 0.2)
    masses: tuple[float, float, float] = (4.0, 3.0, 1.0)
    com: tuple[float, float, float] | None = None
    inertias: tuple[float, float, float] | None = None
    base: tuple[float, float] = (-0.5, 0.0)
    gravity: float = 9.81
    viscous: tuple[float, float, float] = (0.5, 0.4, 0.2)
    coulomb: tuple[float, float, float] = (0.5, 0.4, 0.2)
    static: tuple[float, float, float] = (0.7, 0.6, 0.3)
    stribeck_speed: float = 0.05
    smoothing_speed: float = 0.01
    stall_torque: tuple[float, float, float] = (150.0, 100.0, 50.0)
    no_load_speed: tuple[float, float, float] = (3.5, 3.5, 3.5)
    payload: float = 0.0
    _packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "lengths", _vec3("lengths", self.lengths, positive=True))
        set_(self, "masses", _vec3("masses", self.masses, positive=True))
        if self.com is not None:
            set_(self, "com", _vec3("com", self.com, nonneg=True))
            for i, (r, ll) in enumerate(zip(self.com, self.lengths)):
                if r > ll:
                    raise ConfigError(f"com[{i}]", f"a distance within the link (<= {ll} m)", r)
        if self.inertias is not None:
            set_(self, "inertias", _vec3("inertias", self.inertias, nonneg=True))
        try:
            base = tuple(float(v) for v in self.base)
        except TypeError as err:
            raise ConfigError("base", "a list of 2 numbers (m)", self.base) from err
        if len(base) != 2 or not all(math.isfinite(b) for b in base):
            raise ConfigError("base", "a list of 2 finite numbers (m)", self.base)
        set_(self, "base", base)
        for name in ("viscous", "coulomb", "static"):
            set_(self, name, _vec3(name, getattr(self, name), nonneg=True))
        set_(self, "stall_torque", _vec3("stall_torque", self.stall_torque, positive=True))
        set_(self, "no_load_speed", _vec3("no_load_speed", self.no_load_speed, positive=True))
        for name in ("gravity", "payload"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0:
                raise ConfigError(name, "a non-negative finite number", getattr(self, name))
            set_(self, name, v)
        for name in ("stribeck_speed", "smoothing_speed"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(name, "a positive number (rad/s)", getattr(self, name))
            set_(self, name, v)
        set_(self, "_packed", self._pack())

    # Derived quantities are properties (never frozen defaults).
    @property
    def com_distances(self) -> tuple[float, float, float]:
        """Centre-of-mass distances actually used (mid-link when ``com`` is None) [m]."""
        if self.com is not None:
            return self.com  # type: ignore[return-value]
        return tuple(ll / 2.0 for ll in self.lengths)  # type: ignore[return-value]

    @property
    def centroidal_inertias(self) -> tuple[float, float, float]:
        """Centroidal inertias actually used (uniform bars when ``inertias`` is None)."""
        if self.inertias is not None:
            return self.inertias  # type: ignore[return-value]
        return tuple(m * ll**2 / 12.0 for m, ll in zip(self.masses, self.lengths))  # type: ignore[return-value]

    @property
    def reach(self) -> float:
        """Maximum distance from the base to the end effector [m]."""
        return float(sum(self.lengths))

    def with_payload(self, mass: float) -> ArmParams:
        """A copy carrying a point mass ``mass`` [kg] at the end effector."""
        return replace(self, payload=float(mass))

    def scaled(self, length_factors, mass_factors) -> ArmParams:
        """A copy with lengths and masses multiplied by the given factors.

        Centre-of-mass distances scale with the lengths and the centroidal
        inertias are recomputed from the scaled masses and lengths (uniform
        bars) when they were defaults, or scaled by ``m l^2`` otherwise.
        """
        lf = np.asarray(length_factors, dtype=float)
        mf = np.asarray(mass_factors, dtype=float)
        lengths = tuple(np.asarray(self.lengths) * lf)
        masses = tuple(np.asarray(self.masses) * mf)
        com = None if self.com is None else tuple(np.asarray(self.com) * lf)
        inert = None
        if self.inertias is not None:
            inert = tuple(np.asarray(self.inertias) * mf * lf**2)
        return replace(self, lengths=lengths, masses=masses, com=com, inertias=inert)

    def _pack(self) -> np.ndarray:
        p = np.zeros(K.N_PARAMS)
        l = self.lengths
        m = list(self.masses)
        r = list(self.com_distances)
        inertia = list(self.centroidal_inertias)
        mp = self.payload
        if mp > 0.0:
            # fold the tip point mass into link 3: composite mass, COM and inertia
            m3, r3, i3, l3 = m[2], r[2], inertia[2], l[2]
            mt = m3 + mp
            rt = (m3 * r3 + mp * l3) / mt
            inertia[2] = i3 + m3 * (r3 - rt) ** 2 + mp * (l3 - rt) ** 2
            m[2], r[2] = mt, rt
        p[0:3] = l
        p[3:6] = m
        p[6:9] = r
        p[9:12] = inertia
        p[12] = self.gravity
        p[13:15] = self.base
        p[15:18] = self.viscous
        p[18:21] = self.coulomb
        p[21:24] = self.static
        p[24] = self.stribeck_speed
        p[25] = self.smoothing_speed
        p[26:29] = self.stall_torque
        p[29:32] = self.no_load_speed
        return p

    @property
    def packed(self) -> np.ndarray:
        """The parameter vector of the compiled kernels (a read-only copy)."""
        out = self._packed.copy()
        out.flags.writeable = False
        return out

    def as_dict(self) -> dict:
        """Parameters as plain Python values (for TOML/JSON)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}


class PlanarArm:
    """Kinematics and dynamics of one 3-link planar arm.

    Parameters
    ----------
    params
        Physical parameters; the payload point mass in ``params.payload`` is
        part of the rigid body.

    Notes
    -----
    Every method returns new arrays.  Angles in rad, lengths in m, torques in
    N m.  The SDC form ``sdc(q, qd)`` is Paper B eq. (30): gravity and the
    non-viscous friction are not in ``A`` and belong in the compensation term.
    """

    n_joints = 3

    def __init__(self, params: ArmParams | None = None) -> None:
        self.params = params if params is not None else ArmParams()
        self._p = self.params._packed
        self._ws = K.workspace()

    @property
    def kernel_params(self) -> FloatArray:
        """The packed parameter vector the kernels of ``_arm_kernels`` read (``P_LAYOUT``).

        Shared, not copied: do not modify it.
        """
        return self._p

    # ------------------------------------------------------------- dynamics
    def mass_matrix(self, q) -> FloatArray:
        """Joint-space inertia ``D(q)`` (3x3, symmetric positive definite) [kg m^2]."""
        out = np.empty((3, 3))
        K.mass_matrix(self._p, np.asarray(q, dtype=float), out)
        return out

    def mass_matrix_derivative(self, q, qd) -> FloatArray:
        """Time derivative ``Ddot = sum_i dD/dq_i qd_i`` (3x3)."""
        dD = np.empty((3, 3, 3))
        K.mass_matrix_partials(self._p, np.asarray(q, dtype=float), dD)
        return np.tensordot(np.asarray(qd, dtype=float), dD, axes=(0, 0))

    def coriolis_matrix(self, q, qd) -> FloatArray:
        """Christoffel Coriolis matrix ``C(q, qd)``; ``C @ qd`` is the Coriolis torque."""
        out = np.empty((3, 3))
        K.coriolis_matrix(
            self._p, np.asarray(q, dtype=float), np.asarray(qd, dtype=float), self._ws["dD"], out
        )
        return out

    def gravity(self, q) -> FloatArray:
        """Gravity torque ``G(q)`` [N m]."""
        out = np.empty(3)
        K.gravity(self._p, np.asarray(q, dtype=float), out)
        return out

    def friction(self, qd) -> FloatArray:
        """Joint friction ``b(qd)`` (viscous + smoothed Stribeck) [N m]."""
        out = np.empty(3)
        K.friction(self._p, np.asarray(qd, dtype=float), out)
        return out

    def friction_nonviscous(self, qd) -> FloatArray:
        """Friction minus its viscous part (the part outside the SDC matrix) [N m]."""
        out = np.empty(3)
        K.friction_nonviscous(self._p, np.asarray(qd, dtype=float), out)
        return out

    def friction_slope(self, qd) -> FloatArray:
        """``d b / d qd`` (3,), diagonal: viscous plus :func:`friction_nonviscous_slope`."""
        return np.asarray(self.params.viscous, float) + friction_nonviscous_slope(self._p, qd)

    def energy(self, q, qd) -> float:
        """Kinetic plus potential energy [J] (potential zero at the base height)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        p = self._p
        l1, l2 = p[0], p[1]
        m1, m2, m3 = p[3:6]
        r1, r2, r3 = p[6:9]
        s1 = math.sin(q[0])
        s12 = math.sin(q[0] + q[1])
        s123 = math.sin(q[0] + q[1] + q[2])
        V = p[12] * (
            m1 * r1 * s1 + m2 * (l1 * s1 + r2 * s12) + m3 * (l1 * s1 + l2 * s12 + r3 * s123)
        )
        return float(0.5 * qd @ self.mass_matrix(q) @ qd + V)

    def forward_dynamics(self, q, qd, u, f_joint=None) -> FloatArray:
        """Joint accelerations for torque ``u`` and extra joint torque ``f_joint``."""
        x = np.concatenate([np.asarray(q, float), np.asarray(qd, float)])
        xdot = np.empty(6)
        fe = np.zeros(3) if f_joint is None else np.asarray(f_joint, float)
        ws = self._ws
        K.forward_dynamics(
            self._p,
            x,
            np.asarray(u, float),
            fe,
            xdot,
            ws["D"],
            ws["Dinv"],
            ws["C"],
            ws["dD"],
            ws["work"],
        )
        return xdot[3:].copy()

    def inverse_dynamics(self, q, qd, qdd) -> FloatArray:
        """Torque ``D qdd + C qd + G + b(qd)`` that produces ``qdd`` [N m]."""
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        return (
            self.mass_matrix(q) @ np.asarray(qdd, float)
            + self.coriolis_matrix(q, qd) @ qd
            + self.gravity(q)
            + self.friction(qd)
        )

    def sdc(self, q, qd) -> tuple[FloatArray, FloatArray]:
        """State-dependent coefficients ``(A, B)`` of Paper B eq. (30), 6x6 and 6x3."""
        x = np.concatenate([np.asarray(q, float), np.asarray(qd, float)])
        A = np.empty((6, 6))
        B = np.empty((6, 3))
        ws = self._ws
        K.sdc(self._p, x, A, B, ws["D"], ws["Dinv"], ws["C"], ws["dD"])
        return A, B

    # ------------------------------------------------------------- actuator
    def torque_limits(self, qd) -> tuple[FloatArray, FloatArray]:
        """Torque-speed envelope ``(u_min, u_max)`` at joint rates ``qd`` [N m]."""
        lo = np.empty(3)
        hi = np.empty(3)
        K.torque_limits(self._p, np.asarray(qd, float), lo, hi)
        return lo, hi

    def saturate(self, qd, u) -> tuple[FloatArray, np.ndarray]:
        """Clip ``u`` to the torque-speed envelope; return ``(applied, saturated)``."""
        lo, hi = self.torque_limits(qd)
        u = np.asarray(u, float)
        applied = np.minimum(np.maximum(u, lo), hi)
        return applied, applied != u

    # ------------------------------------------------------------- kinematics
    def forward_kinematics(self, q) -> FloatArray:
        """End-effector pose ``(x, y, phi)`` [m, m, rad]."""
        out = np.empty(3)
        K.forward_kinematics(self._p, np.asarray(q, float), out)
        return out

    def joint_positions(self, q) -> FloatArray:
        """Base, elbow, wrist and end-effector positions, ``(4, 2)`` [m] (for drawing).

        Each is :meth:`forward_kinematics` of the chain cut after that link
        (the later link lengths set to zero), so the chain's law stays in one
        kernel.
        """
        q = np.asarray(q, float)
        out = np.empty((4, 2))
        out[0] = self._p[13:15]
        p = self._p.copy()
        tip = np.empty(3)
        for k in (1, 2, 3):
            p[k:3] = 0.0
            p[:k] = self._p[:k]
            K.forward_kinematics(p, q, tip)
            out[k] = tip[:2]
        return out

    def jacobian(self, q) -> FloatArray:
        """Planar Jacobian mapping ``qd`` to ``(xd, yd, phid)`` (3x3)."""
        out = np.empty((3, 3))
        K.jacobian(self._p, np.asarray(q, float), out)
        return out

    def jacobian_dot_qd(self, q, qd) -> FloatArray:
        """``Jdot(q, qd) @ qd``, the velocity-product part of the task acceleration."""
        out = np.empty(3)
        K.jacobian_dot_qd(self._p, np.asarray(q, float), np.asarray(qd, float), out)
        return out

    def inverse_kinematics(
        self, x: float, y: float, phi: float, elbow: Literal["up", "down"] = "up"
    ) -> FloatArray:
        """Joint angles placing the end effector at ``(x, y)`` with orientation ``phi``.

        Closed form: wrist point ``p - l3 (cos phi, sin phi)``, two-link IK for
        the first two joints, ``q3 = phi - q1 - q2``.  ``elbow="up"`` picks the
        solution whose elbow is higher (larger y); ``"down"`` the lower one.

        Raises
        ------
        UnreachablePoseError
            When the wrist point is farther than ``l1 + l2`` or closer than
            ``|l1 - l2|`` to the base.
        """
        if elbow not in ("up", "down"):
            raise ConfigError("elbow", "'up' or 'down'", elbow)
        q = np.empty(3)
        if not K.inverse_kinematics(self._p, float(x), float(y), float(phi), elbow == "up", q):
            p = self._p
            l1, l2, l3 = float(p[0]), float(p[1]), float(p[2])
            wx = float(x) - p[K.XB] - l3 * math.cos(phi)
            wy = float(y) - p[K.YB] - l3 * math.sin(phi)
            dist = math.hypot(wx, wy)
            raise UnreachablePoseError(
                f"pose (x={x:.4g} m, y={y:.4g} m, phi={phi:.4g} rad) is unreachable: the wrist "
                f"is {dist:.4g} m from the base, the arm reaches "
                f"{abs(l1 - l2):.4g}..{l1 + l2:.4g} m"
            )
        return q

    def gravity_check(self, q) -> None:
        """Raise :class:`InfeasibleLoadError` if the motors cannot hold ``q`` at rest."""
        g = self.gravity(q) + 0.0
        stall = np.asarray(self.params.stall_torque)
        worst = int(np.argmax(np.abs(g) / stall))
        if abs(g[worst]) > stall[worst]:
            raise InfeasibleLoadError(
                f"joint {worst + 1} needs {abs(g[worst]):.1f} N m to hold the arm at rest but "
                f"its stall torque is {stall[worst]:.1f} N m (payload {self.params.payload} kg)"
            )


class ArmPlant:
    """One arm as a simulation plant: state ``[q1, q2, q3, qd1, qd2, qd3]``, input torques.

    The actuator model clips each commanded torque to the motor's torque-speed
    envelope at the current joint rate.  The task output is the end-effector
    position ``(x, y)``, computed with ``kinematics`` (default: ``arm`` itself).
    models.md §9 evaluates perturbed lengths in the dynamics only and nominal
    lengths for IK/FK, so an uncertain scenario passes the nominal arm here.
    The disturbance input (length 3) is an extra joint torque (zero by default).
    """

    n_states = 6
    n_inputs = 3
    n_disturbance = 3
    state_names = ("q1 [rad]", "q2 [rad]", "q3 [rad]", "qd1 [rad/s]", "qd2 [rad/s]", "qd3 [rad/s]")
    input_names = ("u1 [N m]", "u2 [N m]", "u3 [N m]")
    task_names = ("x [m]", "y [m]")

    def __init__(
        self,
        arm: PlanarArm,
        *,
        saturation: bool = True,
        name: str = "arm",
        kinematics: PlanarArm | None = None,
    ) -> None:
        self.arm = arm
        self.kinematics = kinematics if kinematics is not None else arm
        self.saturation = saturation
        self.input_groups = {name: slice(0, 3)}
        self.task_groups = {name: slice(0, 2)}
        self._p = arm._p
        self._ws = K.workspace()
        self._lo = np.empty(3)
        self._hi = np.empty(3)

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        xdot = np.empty(6)
        ws = self._ws
        K.forward_dynamics(
            self._p, x, u, d, xdot, ws["D"], ws["Dinv"], ws["C"], ws["dD"], ws["work"]
        )
        return xdot

    def jacobians(
        self, t: float, x: FloatArray, u: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(df/dx, df/du)`` at ``(x, u, d)`` to rounding (:func:`arm_jacobians`)."""
        return arm_jacobians(self, t, x, u, d, slice(0, 3), slice(3, 6))

    def _with_params(self, p: FloatArray) -> ArmPlant:
        """A copy of this plant whose dynamics use the packed parameters ``p``."""
        other = copy.copy(self)
        other._p = p
        other._ws = K.workspace()
        return other

    def _friction_linearised(self, x: FloatArray) -> ArmPlant:
        return self._with_params(friction_linearised(self._p, x[3:6]))

    def sdc(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """SDC form ``(A, B)`` of the true arm at ``x`` (Paper B eq. 30, :meth:`PlanarArm.sdc`)."""
        return self.arm.sdc(x[:3], x[3:])

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        lo = np.empty(3)
        hi = np.empty(3)
        if self.saturation:
            K.torque_limits(self._p, x[3:], lo, hi)
        else:
            lo[:] = -np.inf
            hi[:] = np.inf
        return lo, hi

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, np.ndarray]:
        if not self.saturation:
            return u_cmd.copy(), np.zeros(3, dtype=bool)
        K.torque_limits(self._p, x[3:], self._lo, self._hi)
        applied = np.minimum(np.maximum(u_cmd, self._lo), self._hi)
        return applied, applied != u_cmd

    def task_output(self, x: FloatArray) -> FloatArray:
        out = np.empty(3)
        K.forward_kinematics(self.kinematics._p, x[:3], out)
        return out[:2]

    def compiled(self) -> KernelSpec:
        """The arm's kernels for the compiled engine (:mod:`cooplift.plants._arm_kernels`)."""
        ws = K.workspace()
        fn = "cooplift.plants._arm_kernels:plant_"
        return KernelSpec(
            "plant",
            {"derivative": fn + "derivative", "actuate": fn + "actuate", "task": fn + "task"},
            params=(self._p, self.kinematics.kernel_params, float(self.saturation)),
            state=(ws["D"], ws["Dinv"], ws["C"], ws["dD"], ws["work"]),
        )


def arm_jacobians(
    plant, t: float, x: FloatArray, u: FloatArray, d: FloatArray, q_idx, qd_idx
) -> tuple[FloatArray, FloatArray]:
    """``(df/dx, df/du)`` of an arm plant (one arm or several), exact to rounding.

    The columns of the joint angles and the inputs are the zero-step limits of
    central differences of ``plant.derivative`` (:func:`cooplift._numdiff.jacobian`:
    the dynamics are smooth in ``q`` and affine in ``u``).  The columns of the
    joint rates are those of the plant with its friction replaced by the
    tangent slope at ``x`` (``plant._friction_linearised(x)``, built on
    :func:`friction_linearised`): the same derivative at ``x`` without the
    smoothed Coulomb friction's curvature within a few micro rad/s of rest,
    which a finite step straddles; the rest of the model is quadratic in the
    rates, so those columns are exact for any step.

    ``q_idx``, ``qd_idx`` locate the angles and the rates in ``x``.
    """
    from cooplift._numdiff import jacobian

    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    d = np.asarray(d, dtype=float)
    n = x.shape[0]
    A = np.empty((n, n))
    qi = np.arange(n)[q_idx]
    wi = np.arange(n)[qd_idx]
    smooth = plant._friction_linearised(x)

    def in_q(z):
        y = x.copy()
        y[qi] = z
        return plant.derivative(t, y, u, d)

    def in_qd(z):
        y = x.copy()
        y[wi] = z
        return smooth.derivative(t, y, u, d)

    A[:, qi] = jacobian(in_q, x[qi], name="x")[0]
    A[:, wi] = jacobian(in_qd, x[wi], name="x")[0]
    B = jacobian(lambda z: plant.derivative(t, x, z, d), u, name="u")[0]
    return A, B
