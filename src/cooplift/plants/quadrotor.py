"""Single quadrotor: parameters, rotor mapping, motor envelope and the models.md §1 model.

The Euler-angle model of models.md §1 (Bouadi/Zeghlache form) with rotor speeds as
the actuator.  State order (models.md §1)::

    x = [phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy]

Rotor numbering and spin (models.md §1): rotor 1 on ``+x_b``, 2 on ``+y_b``, 3 on
``-x_b``, 4 on ``-y_b``.  The rotor mapping is ``[F, tau_phi, tau_theta,
tau_psi] = Gamma @ omega**2`` with Gamma as printed in models.md §1.

Gyroscopic sign.  The yaw row of Gamma, ``k_D (w1^2 - w2^2 + w3^2 - w4^2)``,
means the drag reaction of rotor 1 pushes the body towards ``+z``, so rotor 1
spins about ``-z_b``.  The rotors' total angular momentum is then
``-J_r * Omega_bar * e3`` with ``Omega_bar = w1 - w2 + w3 - w4``, and the
gyroscopic torque on the body is ``J_r * Omega_bar * (q, -p, 0)``.  Hence
``a3 = +J_r/I_x`` and ``a6 = -J_r/I_y``: the opposite sign to models.md §1 / Bouadi,
whose printed signs belong to the opposite spin convention.  We keep Gamma
and derive the gyroscopic sign from the angular momentum so the two agree.

Rotational aerodynamic drag is applied as ``-K_fa * w * |w|`` (Bouadi's form
``a2 * dphi**2``, which has the wrong sign for negative rates).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cooplift.errors import ConfigError
from cooplift.plants import _quad_kernels as QK
from cooplift.protocols import FloatArray, KernelSpec

__all__ = [
    "PRESETS",
    "SET_B",
    "VARIANT_Z",
    "QuadSwarm",
    "Quadrotor",
    "QuadrotorParams",
    "euler_derivative",
    "hover_state",
    "motor_available_torque",
    "motor_torque",
    "rotor_mapping",
]

# state indices (the one place the models.md §1 vector is laid out)
PHI, DPHI, THETA, DTHETA, PSI, DPSI, Z, DZ, X, DX, Y, DY = range(12)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of one quadrotor (models.md §1, set B by default)."""

    mass: float = 0.486
    """Vehicle mass m [kg]."""
    arm_length: float = 0.25
    """Distance l from the centre to each rotor axis [m]."""
    inertia: tuple[float, float, float] = (3.8278e-3, 3.8278e-3, 7.6566e-3)
    """Principal moments of inertia (I_x, I_y, I_z) [kg m^2]."""
    rotor_inertia: float = 2.8385e-5
    """Rotor (plus motor) moment of inertia J_r [kg m^2]."""
    thrust_coefficient: float = 2.9842e-5
    """Rotor thrust coefficient k_T: F_i = k_T w_i^2 [N s^2]."""
    drag_coefficient: float = 3.2320e-7
    """Rotor drag-torque coefficient k_D: Q_i = k_D w_i^2 [N m s^2]."""
    angular_drag: tuple[float, float, float] = (5.567e-4, 5.567e-4, 6.354e-4)
    """Aerodynamic rotational drag K_fa (x, y, z) [N m s]."""
    translational_drag: tuple[float, float, float] = (5.567e-4, 5.567e-4, 6.354e-4)
    """Aerodynamic translational drag K_ft (x, y, z) on the relative airspeed [N s/m]."""
    gravity: float = 9.81
    """Gravitational acceleration g [m/s^2]."""
    motor_stall_torque: float = 0.1
    """Motor stall torque tau_s of the torque-speed envelope [N m] (models.md §8, [P])."""
    motor_no_load_speed: float = 1000.0
    """Motor no-load speed w_nl of the envelope [rad/s] (models.md §8, [P])."""
    rotor_speed_limit: float | None = None
    """Upper rotor-speed limit [rad/s]; ``None`` means the steady-state speed at
    which the rotor drag torque ``k_D w^2`` meets the motor envelope
    ``tau_s (1 - w / w_nl)`` (about 423 rad/s for set B)."""

    def __post_init__(self) -> None:
        validate_quadrotor(self, "quadrotor")

    # ---------------------------------------------------------------- derived
    @property
    def Ix(self) -> float:
        """I_x [kg m^2]."""
        return float(self.inertia[0])

    @property
    def Iy(self) -> float:
        """I_y [kg m^2]."""
        return float(self.inertia[1])

    @property
    def Iz(self) -> float:
        """I_z [kg m^2]."""
        return float(self.inertia[2])

    @property
    def euler_coefficients(self) -> dict[str, float]:
        """The models.md §1 coefficients a1..a8 (with the gyroscopic sign derived above), read
        off the model's SDC kernel (:func:`cooplift.plants._quad_kernels.euler_sdc`): at
        unit rates without rotor spin ``A_r`` holds ``a1, a2, a4, a5, a7, a8``, at zero
        rates with ``Omega_bar = 1`` it holds ``a3, a6``."""
        A0, _ = self.euler_sdc(np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0]), 0.0)
        A1, _ = self.euler_sdc(np.zeros(6), 1.0)
        return {
            "a1": float(A0[1, 3]),
            "a2": float(A0[1, 1]),
            "a3": float(A1[1, 3]),
            "a4": float(A0[3, 1]),
            "a5": float(A0[3, 3]),
            "a6": float(A1[3, 1]),
            "a7": float(A0[5, 1]),
            "a8": float(A0[5, 5]),
        }

    def euler_sdc(self, xr: FloatArray, omega_bar: float) -> tuple[FloatArray, FloatArray]:
        """models.md §1 rotational SDC ``(A_r(xr), B_r)`` of ``[phi, dphi, theta, dtheta, psi,
        dpsi]`` at gyroscopic speed ``omega_bar = w1 - w2 + w3 - w4`` [rad/s]
        (:func:`cooplift.plants._quad_kernels.euler_sdc`)."""
        A, B = np.empty((6, 6)), np.empty((6, 3))
        Ix, Iy, Iz = (float(v) for v in self.inertia)
        ka_x, ka_y, ka_z = (float(v) for v in self.angular_drag)
        QK.euler_sdc(
            np.ascontiguousarray(xr, dtype=float),
            Ix,
            Iy,
            Iz,
            ka_x,
            ka_y,
            ka_z,
            float(self.rotor_inertia),
            float(omega_bar),
            A,
            B,
        )
        return A, B

    @property
    def gamma(self) -> FloatArray:
        """Rotor mapping Gamma (4x4): ``[F, tau_phi, tau_theta, tau_psi] = Gamma w^2``."""
        return rotor_mapping(self.thrust_coefficient, self.drag_coefficient, self.arm_length)

    @property
    def omega_envelope(self) -> float:
        """Steady rotor speed where ``k_D w^2 = tau_s (1 - w/w_nl)`` [rad/s]."""
        a = self.drag_coefficient
        b = self.motor_stall_torque / self.motor_no_load_speed
        c = -self.motor_stall_torque
        return float((-b + math.sqrt(b * b - 4 * a * c)) / (2 * a))

    @property
    def omega_max(self) -> float:
        """Effective upper rotor-speed limit [rad/s]."""
        if self.rotor_speed_limit is not None:
            return float(self.rotor_speed_limit)
        return self.omega_envelope

    @property
    def max_thrust(self) -> float:
        """Total thrust with all four rotors at ``omega_max`` [N]."""
        return 4.0 * self.thrust_coefficient * self.omega_max**2

    @property
    def hover_speed(self) -> float:
        """Rotor speed at which four rotors carry the vehicle's own weight [rad/s]."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.thrust_coefficient))

    @property
    def thrust_to_weight(self) -> float:
        """``max_thrust / (m g)`` [-]."""
        return self.max_thrust / (self.mass * self.gravity)


def validate_quadrotor(p: QuadrotorParams, where: str) -> None:
    """Raise :class:`ConfigError` naming ``where.<field>`` for an invalid parameter."""
    for name in (
        "mass",
        "arm_length",
        "rotor_inertia",
        "thrust_coefficient",
        "drag_coefficient",
        "gravity",
        "motor_stall_torque",
        "motor_no_load_speed",
    ):
        v = getattr(p, name)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{where}.{name}", "a positive finite number", v)
    for name in ("inertia", "angular_drag", "translational_drag"):
        v = getattr(p, name)
        if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
            raise ConfigError(f"{where}.{name}", "three finite numbers", v)
        if name == "inertia" and min(v) <= 0:
            raise ConfigError(f"{where}.{name}", "three positive numbers (kg m^2)", v)
        if name != "inertia" and min(v) < 0:
            raise ConfigError(f"{where}.{name}", "three non-negative numbers", v)
    if p.rotor_speed_limit is not None and not (
        math.isfinite(p.rotor_speed_limit) and p.rotor_speed_limit > 0
    ):
        raise ConfigError(
            f"{where}.rotor_speed_limit", "a positive number (rad/s)", p.rotor_speed_limit
        )


SET_B = QuadrotorParams()
"""models.md §1 default parameter set B (Bouadi)."""

VARIANT_Z = QuadrotorParams(
    mass=0.4,
    arm_length=0.205,
    inertia=(3.8278e-3, 3.8278e-3, 7.1345e-3),
    translational_drag=(0.032, 0.032, 0.048),
)
"""models.md §1 variant Z (Zeghlache): m, l, I_z and K_ft differ from set B."""

PRESETS: dict[str, QuadrotorParams] = {"B": SET_B, "Z": VARIANT_Z}
"""Named presets (used by scenario files)."""


def rotor_mapping(k_t: float, k_d: float, arm: float) -> FloatArray:
    """Gamma of models.md §1: squared rotor speeds to ``(F, tau_phi, tau_theta, tau_psi)``."""
    lk = arm * k_t
    return np.array(
        [
            [k_t, k_t, k_t, k_t],
            [0.0, lk, 0.0, -lk],
            [-lk, 0.0, lk, 0.0],
            [k_d, -k_d, k_d, -k_d],
        ]
    )


def motor_torque(omega: FloatArray, omega_dot: FloatArray, params: QuadrotorParams) -> FloatArray:
    """Motor torque a rotor demands: ``J_r dw/dt + k_D w^2`` [N m] (models.md §8 C1)."""
    return params.rotor_inertia * omega_dot + params.drag_coefficient * omega**2


def motor_available_torque(omega: FloatArray, params: QuadrotorParams) -> FloatArray:
    """Torque-speed envelope ``tau_s (1 - w / w_nl)`` [N m] (models.md §8 C1)."""
    return params.motor_stall_torque * (1.0 - np.asarray(omega) / params.motor_no_load_speed)


def euler_derivative(
    t: float,
    x: FloatArray,
    omega: FloatArray,
    wind: FloatArray,
    params: QuadrotorParams,
) -> FloatArray:
    """models.md §1 quadrotor model: time derivative of the 12-vector state
    (:func:`cooplift.plants._quad_kernels.euler_derivative`).

    Parameters
    ----------
    t
        Time [s] (unused; the model is autonomous).
    x
        State in models.md §1 order.
    omega
        Applied rotor speeds (4,) [rad/s].
    wind
        Wind velocity in the world frame (3,) [m/s]; drag acts on ``wind - velocity``.
    params
        Physical parameters.
    """
    xd = np.empty(12)
    f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    QK.euler_derivative(f(x), f(omega), f(wind), xd, *_euler_constants(params))
    return xd


@functools.lru_cache(maxsize=64)
def _euler_constants(p: QuadrotorParams) -> tuple:
    """The arguments of :func:`cooplift.plants._quad_kernels.euler_derivative` after
    ``xd``: the parameters as arrays and the two SDC workspaces."""
    f = lambda v: np.array(v, dtype=float)  # noqa: E731
    return (
        float(p.mass),
        float(p.gravity),
        f(p.inertia),
        f(p.angular_drag),
        f(p.translational_drag),
        float(p.rotor_inertia),
        p.gamma,
        np.empty((6, 6)),
        np.empty((6, 3)),
    )


def euler_jacobians(
    x: FloatArray, omega: FloatArray, wind: FloatArray, params: QuadrotorParams
) -> tuple[FloatArray, FloatArray]:
    """``(A, B) = (d xdot / dx, d xdot / d omega)`` of :func:`euler_derivative`, exact.

    A complex step (:func:`cooplift._numdiff.complex_step`) through the compiled
    kernel itself, compiled for complex128: no second copy of the model, and no
    truncation error (the rotational drag's ``|rate|`` is differentiated as
    ``sign(rate)``, :func:`cooplift.plants._quad_kernels.rabs`).
    """
    from cooplift._numdiff import complex_step

    consts = _euler_constants(params)[:-2]
    A_ws, B_ws = np.empty((6, 6), complex), np.empty((6, 3), complex)
    xc = np.asarray(x, dtype=float).astype(complex)
    oc = np.asarray(omega, dtype=float).astype(complex)
    wc = np.asarray(wind, dtype=float).astype(complex)
    kernel: Any = QK.euler_derivative  # (numba's Dispatcher stubs take no argument tuple)

    def f(xz: np.ndarray, oz: np.ndarray) -> np.ndarray:
        xd = np.empty(12, complex)
        kernel(xz, oz, wc, xd, *consts, A_ws, B_ws)
        return xd

    return complex_step(lambda z: f(z, oc), xc.real), complex_step(lambda w: f(xc, w), oc.real)


@dataclass
class Quadrotor:
    """One quadrotor (models.md §1 Euler-angle model) with rotor speeds as input.

    The actuator clips each commanded rotor speed to ``[0, omega_max]``; the
    disturbance vector is the world-frame wind velocity (3,) [m/s].
    """

    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    n_states: int = 12
    n_inputs: int = 4
    n_disturbance: int = 3
    state_names: tuple[str, ...] = (
        "phi [rad]",
        "dphi [rad/s]",
        "theta [rad]",
        "dtheta [rad/s]",
        "psi [rad]",
        "dpsi [rad/s]",
        "z [m]",
        "dz [m/s]",
        "x [m]",
        "dx [m/s]",
        "y [m]",
        "dy [m/s]",
    )
    input_names: tuple[str, ...] = ("w1 [rad/s]", "w2 [rad/s]", "w3 [rad/s]", "w4 [rad/s]")
    task_names: tuple[str, ...] = ("x [m]", "y [m]", "z [m]")
    input_groups: Mapping[str, slice] = field(default_factory=lambda: {"rotors": slice(0, 4)})
    task_groups: Mapping[str, slice] = field(default_factory=lambda: {"position": slice(0, 3)})

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """models.md §1 dynamics for applied rotor speeds ``u`` and wind ``d``."""
        return euler_derivative(t, x, u, d, self.params)

    def jacobians(
        self, t: float, x: FloatArray, u: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(df/dx, df/du)`` exactly (:func:`euler_jacobians`)."""
        return euler_jacobians(x, u, d, self.params)

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Clip rotor speeds to ``[0, omega_max]``."""
        hi = self.params.omega_max
        u = np.clip(u_cmd, 0.0, hi)
        return u, u != u_cmd

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotor-speed limits ``(0, omega_max)`` [rad/s]."""
        return np.zeros(4), np.full(4, self.params.omega_max)

    def task_output(self, x: FloatArray) -> FloatArray:
        """Position ``(x, y, z)`` [m]."""
        return np.array([x[X], x[Y], x[Z]])


def hover_state(position: FloatArray, yaw: float = 0.0) -> FloatArray:
    """models.md §1 state vector at rest at ``position`` with yaw ``yaw``."""
    x = np.zeros(12)
    x[X], x[Y], x[Z] = position
    x[PSI] = yaw
    return x


class QuadSwarm:
    """``n`` independent quadrotors (no coupling) simulated side by side.

    Used for the grasp phase, where every vehicle flies separately to its grasp
    point.  State: the models.md §1 states stacked (12 n); input: rotor speeds (4 n);
    disturbance: one shared world-frame wind velocity (3,).  Task output: the
    stacked positions ``(x, y, z)`` (3 n).
    """

    n_disturbance = 3

    def __init__(self, params: tuple[QuadrotorParams, ...]) -> None:
        self.params = tuple(params)
        n = len(self.params)
        self.n = n
        self.n_states = 12 * n
        self.n_inputs = 4 * n
        self._hi = np.repeat([p.omega_max for p in self.params], 4)
        base = Quadrotor().state_names
        self.state_names = tuple(f"q{k}.{s}" for k in range(n) for s in base)
        self.input_names = tuple(f"q{k}.w{i + 1} [rad/s]" for k in range(n) for i in range(4))
        self.task_names = tuple(f"q{k}.{a} [m]" for k in range(n) for a in "xyz")
        self.input_groups: Mapping[str, slice] = {
            f"quad{k}": slice(4 * k, 4 * k + 4) for k in range(n)
        }
        self.task_groups: Mapping[str, slice] = {
            f"quad{k}": slice(3 * k, 3 * k + 3) for k in range(n)
        }

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """Each vehicle's models.md §1 dynamics."""
        out = np.empty(self.n_states)
        for k, p in enumerate(self.params):
            out[12 * k : 12 * k + 12] = euler_derivative(
                t, x[12 * k : 12 * k + 12], u[4 * k : 4 * k + 4], d, p
            )
        return out

    def jacobians(
        self, t: float, x: FloatArray, u: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(df/dx, df/du)`` exactly: each vehicle's :func:`euler_jacobians` on the
        block diagonal (the vehicles are not coupled)."""
        A = np.zeros((self.n_states, self.n_states))
        B = np.zeros((self.n_states, self.n_inputs))
        for k, p in enumerate(self.params):
            s, r = slice(12 * k, 12 * k + 12), slice(4 * k, 4 * k + 4)
            A[s, s], B[s, r] = euler_jacobians(x[s], u[r], d, p)
        return A, B

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Clip rotor speeds to ``[0, omega_max]``."""
        u = np.clip(u_cmd, 0.0, self._hi)
        return u, u != u_cmd

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotor-speed limits [rad/s]."""
        return np.zeros(self.n_inputs), self._hi.copy()

    def task_output(self, x: FloatArray) -> FloatArray:
        """Stacked positions (3 n) [m]."""
        xs = x.reshape(self.n, 12)
        return xs[:, [X, Y, Z]].reshape(-1)

    def compiled(self) -> KernelSpec:
        """The swarm's kernels (``swarm_*`` of :mod:`cooplift.plants._quad_kernels`): each
        vehicle's :func:`~cooplift.plants._quad_kernels.euler_derivative` with the
        constants :meth:`derivative` passes it, stacked per vehicle."""
        cs = [_euler_constants(p) for p in self.params]
        stack = lambda i: np.ascontiguousarray([c[i] for c in cs], dtype=float)  # noqa: E731
        mod = "cooplift.plants._quad_kernels"
        return KernelSpec(
            "plant",
            {slot: f"{mod}:swarm_{slot}" for slot in ("derivative", "actuate", "task")},
            params=(*(stack(i) for i in range(7)), self._hi.astype(float)),
            state=(np.zeros((6, 6)), np.zeros((6, 3))),
        )
