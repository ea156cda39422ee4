"""Nominal SDRE control of a quadrotor or of a rigidly grasped team (SPEC §3).

The law works on the SPEC §1 Euler-angle state
``z = [phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy]`` of one rigid
body (a single quadrotor, or the composite structure with its mass and
inertia) and returns the wrench ``U = (F, tau_phi, tau_theta, tau_psi)``.
It is a cascade:

1. translational subsystem ``[z, dz, x, dx, y, dy]`` with virtual
   accelerations ``v = (v_z, v_x, v_y)``: ``A_t`` is constant (SPEC §3), so its
   Riccati gain is computed once;
2. thrust ``F = m (v_z + g) / (c_phi c_theta)``, virtual inputs
   ``u_x = m v_x / F``, ``u_y = m v_y / F`` and the desired roll and pitch
   (SPEC §3, with the desired rates taken as zero);
3. rotational subsystem ``[phi, dphi, theta, dtheta, psi, dpsi]`` in SDC form,
   its 6x6 Riccati equation solved (warm-started) at every control step.

Each subsystem uses ``u = u_ff - R^-1 B' P(x) e`` with
``u_ff = B^+ (xdot_d - A(x) x_d)``.  :class:`cooplift.controllers.rosmc.ROSMCLaw`
adds the integral sliding-mode term through :meth:`CascadedSDRELaw.correction`.

Weights (SPEC §4, [P]): per second-order channel ``Q_i = diag(q_p, 0)`` and
``R_i = q_p (b_i / w_n^2)^2``, which gives an LQR loop with natural frequency
``w_n`` and damping 0.707 for the double integrator ``b_i u``.

Team controllers: :class:`DecentralisedTeamController` (SPEC §2 A2: every
quadrotor turns its own measured state into the structure state, runs its own
copy of the law and applies its own Moore–Penrose share) and
:class:`QuadrotorController` (one vehicle, used by the grasp phase).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from cooplift.allocation.moore_penrose import Allocator
from cooplift.controllers import _quad_kernels as CK
from cooplift.controllers.sdre import RiccatiGainHold
from cooplift.errors import ConfigError
from cooplift.plants.quad_team import (
    TeamParams,
    measure_quadrotor,
    rotation_matrix,
    structure_from_measurement,
)
from cooplift.plants.quadrotor import QuadrotorParams, signed_sqrt
from cooplift.protocols import FloatArray, Reference

__all__ = [
    "CascadedSDRELaw",
    "DecentralisedTeamController",
    "EulerModel",
    "QuadrotorController",
    "SDREWeights",
    "SensorNoise",
    "SwarmController",
    "rotational_sdc",
    "translational_sdc",
]

ROT = slice(0, 6)
TRANS = slice(6, 12)


@dataclass(frozen=True)
class EulerModel:
    """The nominal rigid-body model a controller believes in (SPEC §1 form)."""

    mass: float
    """m [kg]."""
    inertia: tuple[float, float, float]
    """Principal moments (I_x, I_y, I_z) [kg m^2] (diagonal of the composite inertia)."""
    rotor_inertia: float
    """J_r of one rotor [kg m^2]."""
    angular_drag: tuple[float, float, float]
    """Total K_fa [N m s]."""
    translational_drag: tuple[float, float, float]
    """Total K_ft [N s/m]."""
    gravity: float = 9.81
    """g [m/s^2]."""

    @classmethod
    def from_quadrotor(cls, p: QuadrotorParams) -> EulerModel:
        """One vehicle's nominal model."""
        return cls(
            p.mass,
            tuple(p.inertia),
            p.rotor_inertia,
            tuple(p.angular_drag),
            tuple(p.translational_drag),
            p.gravity,
        )

    @classmethod
    def from_team(cls, tp: TeamParams) -> EulerModel:
        """The composite structure's nominal model (SPEC §2): mass, diagonal of the
        parallel-axis inertia, summed drag coefficients."""
        I = np.diag(tp.inertia)
        ka = np.sum([q.angular_drag for q in tp.quadrotors], axis=0)
        kt = np.sum([q.translational_drag for q in tp.quadrotors], axis=0)
        kt = kt + np.asarray(tp.payload.translational_drag)
        return cls(
            tp.mass,
            tuple(float(v) for v in I),
            tp.quadrotors[0].rotor_inertia,
            tuple(float(v) for v in ka),
            tuple(float(v) for v in kt),
            tp.gravity,
        )


@dataclass(frozen=True)
class SDREWeights:
    """Bandwidths of the SPEC §4 weight rule (defaults from SPEC §4, [P])."""

    attitude_bandwidth: float = 8.0
    """Natural frequency of the attitude channels [rad/s]."""
    position_bandwidth: float = 2.0
    """Natural frequency of the position channels [rad/s]."""
    q_p: float = 1.0
    """Position weight of each channel (sets the scale of P only)."""
    yaw_bandwidth: float | None = None
    """Natural frequency of the yaw channel [rad/s]; ``None``: ``attitude_bandwidth``.
    A team's yaw authority is only the rotors' drag torque, so a lower value avoids
    saturating the rotors on yaw errors."""

    def __post_init__(self) -> None:
        for name in ("attitude_bandwidth", "position_bandwidth", "q_p", "yaw_bandwidth"):
            v = getattr(self, name)
            if v is None and name == "yaw_bandwidth":
                continue
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"controller.{name}", "a positive number", v)

    @property
    def rotational_bandwidths(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) natural frequencies [rad/s]."""
        wy = self.attitude_bandwidth if self.yaw_bandwidth is None else self.yaw_bandwidth
        return (self.attitude_bandwidth, self.attitude_bandwidth, wy)

    def channel(self, b: float, wn: float) -> tuple[FloatArray, float]:
        """``(Q_i, R_i)`` of one second-order channel with input gain ``b``."""
        return np.diag([self.q_p, 0.0]), self.q_p * (b / wn**2) ** 2


def translational_sdc(model: EulerModel) -> tuple[FloatArray, FloatArray]:
    """SPEC §3 ``(A_t, B_t)`` of ``[z, dz, x, dx, y, dy]`` with virtual accelerations."""
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    k = model.translational_drag
    for i, kk in enumerate((k[2], k[0], k[1])):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i + 1] = -kk / model.mass
        B[2 * i + 1, i] = 1.0
    return A, B


def rotational_sdc(
    xr: FloatArray, model: EulerModel, omega_bar: float
) -> tuple[FloatArray, FloatArray]:
    """SPEC §3 ``(A_r(x), B_r)`` of ``[phi, dphi, theta, dtheta, psi, dpsi]``.

    ``omega_bar`` is the total ``sum_q J_r Omega_bar_q / J_r`` (rad/s) used in the
    gyroscopic entries; aerodynamic drag enters as ``-K_fa |rate| / I``.
    """
    Ix, Iy, Iz = (float(v) for v in model.inertia)
    ka = model.angular_drag
    A = np.empty((6, 6))
    B = np.empty((6, 3))
    CK.rotational_sdc(np.asarray(xr, float), Ix, Iy, Iz, float(ka[0]), float(ka[1]),
                      float(ka[2]), float(model.rotor_inertia), float(omega_bar), A, B)  # fmt: skip
    return A, B


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class CascadedSDRELaw:
    """Nominal SDRE cascade producing the wrench of one rigid body.

    Parameters
    ----------
    model
        Nominal model (controller side).
    weights
        SPEC §4 bandwidth rule.
    max_tilt
        Largest commanded roll/pitch [rad] ([P] safety limit, default 0.6).
    min_thrust_fraction
        Floor of ``v_z + g`` as a fraction of ``g`` (keeps the thrust positive).
    attitude_rate_feedforward
        If True, the desired roll and pitch rates are the backward difference of
        the desired angles between control steps, low-pass filtered with time
        constant ``rate_filter`` [s]; if False (default, SPEC §3), they are zero.
    rate_filter
        Time constant of that filter [s].
    frozen
        If True, the rotational SDC is evaluated once at hover (zero rates):
        the law becomes the LQR at hover (see :mod:`cooplift.controllers.quad_lqr`).
    riccati_hold_steps
        Failed Riccati solves that may reuse the last solution before the
        :class:`~cooplift.errors.RiccatiError` propagates.
    """

    name = "sdre"

    def __init__(
        self,
        model: EulerModel,
        weights: SDREWeights | None = None,
        *,
        max_tilt: float = 0.6,
        min_thrust_fraction: float = 0.1,
        attitude_rate_feedforward: bool = False,
        rate_filter: float = 0.02,
        frozen: bool = False,
        riccati_hold_steps: int = 0,
    ) -> None:
        from cooplift.riccati import WarmCARE, lqr_gain

        self.model = model
        self.weights = weights or SDREWeights()
        if not 0 < max_tilt < math.pi / 2:
            raise ConfigError("controller.max_tilt", "an angle in (0, pi/2) rad", max_tilt)
        self.sin_tilt = math.sin(max_tilt)
        self.min_acc = min_thrust_fraction * model.gravity
        w = self.weights
        # translational: constant, block-diagonal
        self.At, self.Bt = translational_sdc(model)
        self.Qt = np.zeros((6, 6))
        self.Rt = np.zeros((3, 3))
        for i in range(3):
            q, r = w.channel(1.0, w.position_bandwidth)
            self.Qt[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = q
            self.Rt[i, i] = r
        self.Kt = lqr_gain(self.At, self.Bt, self.Qt, self.Rt)
        self.Bt_pinv = np.linalg.pinv(self.Bt)
        # rotational
        self.Qr = np.zeros((6, 6))
        self.Rr = np.zeros((3, 3))
        for i, (I, wn) in enumerate(zip(model.inertia, w.rotational_bandwidths)):
            q, r = w.channel(1.0 / I, wn)
            self.Qr[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = q
            self.Rr[i, i] = r
        self.Rr_inv = np.linalg.inv(self.Rr)
        self.solver = WarmCARE(6, 3)
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self.frozen = frozen
        self._Pr: FloatArray | None = None
        if frozen:
            A0, B0 = rotational_sdc(np.zeros(6), model, 0.0)
            self._Pr = self.solver.solve(A0, B0, self.Qr, self.Rr)
        self.omega_bar = 0.0
        self.rate_ff = attitude_rate_feedforward
        if not (math.isfinite(rate_filter) and rate_filter >= 0):
            raise ConfigError(
                "controller.rate_filter", "a non-negative time constant (s)", rate_filter
            )
        self.rate_filter = rate_filter
        self._att_prev: tuple[float, float, float] | None = None
        self._att_rate = np.zeros(2)
        self.diag: dict[str, FloatArray] = {
            "wrench_cmd": np.zeros(4),
            "attitude_ref": np.zeros(3),
            "riccati_held": np.zeros(1),
        }

    # -------------------------------------------------------------- hooks
    def correction(
        self, sub: str, t: float, e: FloatArray, A: FloatArray, B: FloatArray, K: FloatArray
    ) -> FloatArray:
        """Extra input of subsystem ``sub`` (``"trans"`` or ``"rot"``); zero here."""
        return np.zeros(B.shape[1])

    # ---------------------------------------------------------------- law
    def _riccati(self, A: FloatArray, B: FloatArray) -> FloatArray:
        if self.frozen and self._Pr is not None:
            return self._Pr
        self._Pr = self.hold.guard(lambda: self.solver.solve(A, B, self.Qr, self.Rr), self._Pr)
        self.diag["riccati_held"][0] = self.hold.held
        return self._Pr

    def _desired_rates(self, t: float, phi_d: float, theta_d: float) -> tuple[float, float]:
        if not self.rate_ff:
            return 0.0, 0.0
        if self._att_prev is not None and t > self._att_prev[0]:
            dt = t - self._att_prev[0]
            raw = np.array([phi_d - self._att_prev[1], theta_d - self._att_prev[2]]) / dt
            self._att_rate = self._att_rate + dt / (self.rate_filter + dt) * (raw - self._att_rate)
        self._att_prev = (t, phi_d, theta_d)
        return float(self._att_rate[0]), float(self._att_rate[1])

    def wrench(self, t: float, z: FloatArray, ref: Reference) -> FloatArray:
        """Wrench ``(F, tau_phi, tau_theta, tau_psi)`` for Euler state ``z`` and a pose
        reference ``(x, y, z, psi)`` with rates and accelerations."""
        m, g = self.model.mass, self.model.gravity
        p, dp, ddp = ref.position, ref.velocity, ref.acceleration
        # ---- translational (order z, x, y)
        xd = np.array([p[2], dp[2], p[0], dp[0], p[1], dp[1]])
        xd_dot = np.array([dp[2], ddp[2], dp[0], ddp[0], dp[1], ddp[1]])
        et = z[TRANS] - xd
        v = self.Bt_pinv @ (xd_dot - self.At @ xd) - self.Kt @ et
        v = v + self.correction("trans", t, et, self.At, self.Bt, self.Kt)
        phi, theta = z[0], z[2]
        acc_z = max(v[0] + g, self.min_acc)
        F = m * acc_z / max(math.cos(phi) * math.cos(theta), 0.2)
        ux, uy = m * v[1] / F, m * v[2] / F
        psi_d = p[3]
        sps, cps = math.sin(psi_d), math.cos(psi_d)
        s_phi = float(np.clip(ux * sps - uy * cps, -self.sin_tilt, self.sin_tilt))
        phi_d = math.asin(s_phi)
        s_th = float(
            np.clip((ux * cps + uy * sps) / math.cos(phi_d), -self.sin_tilt, self.sin_tilt)
        )
        theta_d = math.asin(s_th)
        # ---- rotational
        xr = z[ROT]
        dphi_d, dtheta_d = self._desired_rates(t, phi_d, theta_d)
        xrd = np.array([phi_d, dphi_d, theta_d, dtheta_d, psi_d, dp[3]])
        xrd_dot = np.array([dphi_d, 0.0, dtheta_d, 0.0, dp[3], ddp[3]])
        er = xr - xrd
        er[4] = _wrap(er[4])
        A, B = rotational_sdc(xr, self.model, self.omega_bar)
        P = self._riccati(A, B)
        K = self.Rr_inv @ (B.T @ P)
        Bp = np.linalg.pinv(B)
        tau = Bp @ (xrd_dot - A @ xrd) - K @ er
        tau = tau + self.correction("rot", t, er, A, B, K)
        U = np.array([F, tau[0], tau[1], tau[2]])
        self.diag["wrench_cmd"] = U
        self.diag["attitude_ref"] = np.array([phi_d, theta_d, psi_d])
        return U

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        """Commanded wrench, attitude reference, Riccati holds (and sliding variables)."""
        return self.diag


LawFactory = Callable[[], CascadedSDRELaw]


class QuadrotorController:
    """One quadrotor: law -> wrench -> ``Gamma^-1`` -> (signed) rotor-speed commands.

    ``update`` expects the SPEC §1 state (the :class:`~cooplift.plants.quadrotor.Quadrotor` plant).
    """

    def __init__(self, params: QuadrotorParams, law: CascadedSDRELaw) -> None:
        self.law = law
        self.gamma_inv = np.linalg.inv(params.gamma)
        self.jr = params.rotor_inertia

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        U = self.law.wrench(t, state, reference)
        w = signed_sqrt(self.gamma_inv @ U)
        self.law.omega_bar = float(w[0] - w[1] + w[2] - w[3])
        return w

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self.law.diagnostics


class SwarmController:
    """Independent controllers of ``n`` separate quadrotors (the grasp phase).

    ``state`` is the stacked SPEC §1 states, ``reference`` the stacked poses
    (see :class:`cooplift.trajectories.spatial.Stacked`)."""

    def __init__(self, controllers: Sequence[QuadrotorController]) -> None:
        self.controllers = list(controllers)

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        out = []
        for k, c in enumerate(self.controllers):
            ref = Reference(
                reference.position[4 * k : 4 * k + 4],
                reference.velocity[4 * k : 4 * k + 4],
                reference.acceleration[4 * k : 4 * k + 4],
            )
            out.append(c.update(t, state[12 * k : 12 * k + 12], ref))
        return np.concatenate(out)

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        out: dict[str, FloatArray] = {}
        for k, c in enumerate(self.controllers):
            for key, val in c.diagnostics.items():
                out[f"q{k}.{key}"] = val
        return out


@dataclass(frozen=True)
class SensorNoise:
    """Per-quadrotor measurement noise (standard deviations), zero-mean Gaussian."""

    position: float = 0.0
    """[m]"""
    velocity: float = 0.0
    """[m/s]"""
    attitude: float = 0.0
    """Small rotation about each body axis [rad]."""
    rate: float = 0.0
    """[rad/s]"""

    @property
    def active(self) -> bool:
        return any(v > 0 for v in (self.position, self.velocity, self.attitude, self.rate))


def _small_rotation(v: FloatArray) -> FloatArray:
    a = float(np.linalg.norm(v))
    if a == 0.0:
        return np.eye(3)
    k = v / a
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * Kx + (1 - math.cos(a)) * (Kx @ Kx)


class DecentralisedTeamController:
    """SPEC §2 A2: each quadrotor controls the structure from its own measurement.

    Quadrotor ``q`` measures its own position, velocity, attitude and rates
    (optionally with noise from its own seeded stream), reconstructs the
    structure state with its nominal attachment ``(r_q, psi_q)``, runs its own
    copy of the law to get ``U^(q)`` and applies only its share
    ``u_q = [W^-1 H^T (H W^-1 H^T)^-1]_q U^(q)`` as rotor speeds
    ``sqrt(Gamma_q^-1 u_q)``.  With perfect sensing every ``U^(q)`` is the same
    and ``sum_q H_q u_q = U`` exactly; the law is then evaluated once and its
    result shared (identical by construction, ``n`` times cheaper).

    Parameters
    ----------
    team
        Nominal team parameters.
    make_law
        Builds one law (called once per quadrotor when sensing is noisy).
    weights
        ``(w_F, w_M, w_M, w_psi)`` of the allocation.
    noise, rng
        Sensor noise and the generator it is drawn from (required if noise is active).
    centralised
        If True, one law uses the true composite state (no per-quadrotor
        measurement): the centralised baseline.
    """

    def __init__(
        self,
        team: TeamParams,
        make_law: LawFactory,
        *,
        weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
        noise: SensorNoise | None = None,
        rng: np.random.Generator | None = None,
        centralised: bool = False,
    ) -> None:
        self.team = team
        self.n = team.n
        self.r = team.positions
        self.yaw = team.yaws
        gammas = np.array([q.gamma for q in team.quadrotors])
        self.allocator = Allocator(self.r, self.yaw, gammas, weights)
        self.noise = noise if noise is not None and noise.active else None
        if self.noise is not None and rng is None:
            raise ConfigError("controller.sensor_noise", "a seeded generator (pass rng)")
        self.rng = rng
        self.centralised = centralised
        n_laws = self.n if self.noise is not None and not centralised else 1
        self.laws = [make_law() for _ in range(n_laws)]
        self.com = team.com_offset
        self._diag: dict[str, FloatArray] = {}

    def _team_omega_bar(self, U: FloatArray) -> float:
        """``sum_q (w1 - w2 + w3 - w4)`` of the rotor speeds the split of ``U`` gives."""
        total = 0.0
        for q in range(self.n):
            w = signed_sqrt(self.allocator.rotor_speed_squares(q, self.allocator.share(q, U)))
            total += float(w[0] - w[1] + w[2] - w[3])
        return total

    def _measured_structure(self, x: FloatArray, q: int) -> FloatArray:
        p, v, R, w = measure_quadrotor(x, self.r[q], self.yaw[q])
        if self.noise is not None:
            nz = self.noise
            rng = self.rng
            p = p + nz.position * rng.standard_normal(3)
            v = v + nz.velocity * rng.standard_normal(3)
            R = R @ _small_rotation(nz.attitude * rng.standard_normal(3))
            w = w + nz.rate * rng.standard_normal(3)
        return structure_from_measurement(p, v, R, w, self.r[q], self.yaw[q])

    def _com_reference(self, x: FloatArray, ref: Reference) -> Reference:
        """The payload-centre reference shifted to the composite centre of mass."""
        if not np.any(self.com):
            return ref
        pos = ref.position.copy()
        pos[:3] = pos[:3] + rotation_matrix(x[6:10]) @ self.com
        return Reference(pos, ref.velocity, ref.acceleration, ref.task)

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        ref = self._com_reference(state, reference)
        cmd = np.zeros(4 * self.n)
        U_all = []
        if len(self.laws) == 1:
            if self.centralised:
                from cooplift.plants.quad_team import team_euler_state

                z = team_euler_state(state)
            else:
                z = self._measured_structure(state, 0)
            U = self.laws[0].wrench(t, z, ref)
            U_all = [U] * self.n
        else:
            for q in range(self.n):
                U_all.append(self.laws[q].wrench(t, self._measured_structure(state, q), ref))
        for q in range(self.n):
            u_q = self.allocator.share(q, U_all[q])
            cmd[4 * q : 4 * q + 4] = signed_sqrt(self.allocator.rotor_speed_squares(q, u_q))
        # gyroscopic coefficient of the next step: every vehicle knows the allocation, so
        # it computes the whole team's sum of Omega_bar from its own wrench, no messages
        for k, law in enumerate(self.laws):
            law.omega_bar = self._team_omega_bar(U_all[k])
        diag = dict(self.laws[0].diagnostics)
        U_arr = np.array(U_all)
        diag["wrench_spread"] = np.max(U_arr, axis=0) - np.min(U_arr, axis=0)
        self._diag = diag
        return cmd

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        """Law diagnostics of quadrotor 0 plus the spread of ``U^(q)`` across quadrotors."""
        return self._diag
