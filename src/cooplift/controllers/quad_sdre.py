"""Nominal SDRE control of a quadrotor or of a rigidly grasped team (models.md §3).

The law works on the models.md §1 Euler-angle state
``z = [phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy]`` of one rigid
body (a single quadrotor, or the composite structure with its mass and
inertia) and returns the wrench ``U = (F, tau_phi, tau_theta, tau_psi)``.
It is a cascade:

1. translational subsystem ``[z, dz, x, dx, y, dy]`` with virtual
   accelerations ``v = (v_z, v_x, v_y)``: ``A_t`` is constant (models.md §3), so its
   Riccati gain is computed once;
2. thrust ``F = m (v_z + g) / (c_phi c_theta)``, virtual inputs
   ``u_x = m v_x / F``, ``u_y = m v_y / F`` and the desired roll and pitch
   (models.md §3, with the desired rates taken as zero);
3. rotational subsystem ``[phi, dphi, theta, dtheta, psi, dpsi]`` in SDC form,
   its 6x6 Riccati equation solved (warm-started) at every control step.

Each subsystem uses ``u = u_ff - R^-1 B' P(x) e`` with
``u_ff = B^+ (xdot_d - A(x) x_d)``.  :class:`cooplift.controllers.rosmc.ROSMCLaw`
adds the integral sliding-mode terms (the law's ``sliding`` parameters).  The law is
the kernel :func:`cooplift.controllers._quad_kernels.cascade_wrench`, which
:meth:`CascadedSDRELaw.wrench` calls and the compiled engine composes.

Weights (models.md §4, [P]): per second-order channel ``Q_i = diag(q_p, 0)`` and
``R_i = q_p (b_i / w_n^2)^2``, which gives an LQR loop with natural frequency
``w_n`` and damping 0.707 for the double integrator ``b_i u``.

Team controllers: :class:`DecentralisedTeamController` (models.md §2 A2: every
quadrotor turns its own measured state into the structure state, runs its own
copy of the law and applies its own Moore–Penrose share) and
:class:`QuadrotorController` (one vehicle, used by the grasp phase).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cooplift.allocation import kernels as ALLOC
from cooplift.allocation.moore_penrose import Allocator
from cooplift.controllers import _quad_kernels as QCK
from cooplift.controllers.sdre import RiccatiGainHold
from cooplift.errors import ConfigError, RiccatiError
from cooplift.plants import quad_kernels as QUAD
from cooplift.plants.quad_team import TeamParams, yaw_rotation
from cooplift.plants.quadrotor import QuadrotorParams
from cooplift.protocols import FloatArray, KernelSpec, Reference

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


@dataclass(frozen=True)
class EulerModel:
    """The nominal rigid-body model a controller believes in (models.md §1 form)."""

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

    @staticmethod
    def _vec3(v) -> tuple[float, float, float]:
        a, b, c = v
        return a, b, c

    @classmethod
    def from_quadrotor(cls, p: QuadrotorParams) -> EulerModel:
        """One vehicle's nominal model."""
        return cls(
            p.mass,
            cls._vec3(p.inertia),
            p.rotor_inertia,
            cls._vec3(p.angular_drag),
            cls._vec3(p.translational_drag),
            p.gravity,
        )

    @classmethod
    def from_team(cls, tp: TeamParams) -> EulerModel:
        """The composite structure's nominal model (models.md §2): mass, diagonal of the
        parallel-axis inertia, summed drag coefficients."""
        I = np.diag(tp.inertia)
        ka = np.sum([q.angular_drag for q in tp.quadrotors], axis=0)
        kt = np.sum([q.translational_drag for q in tp.quadrotors], axis=0)
        kt = kt + np.asarray(tp.payload.translational_drag)
        return cls(
            tp.mass,
            cls._vec3(float(v) for v in I),
            tp.quadrotors[0].rotor_inertia,
            cls._vec3(float(v) for v in ka),
            cls._vec3(float(v) for v in kt),
            tp.gravity,
        )


@dataclass(frozen=True)
class SDREWeights:
    """Bandwidths of the models.md §4 weight rule (defaults from models.md §4, [P])."""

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
    """models.md §3 ``(A_t, B_t)`` of ``[z, dz, x, dx, y, dy]`` with virtual accelerations."""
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
    """models.md §3 ``(A_r(x), B_r)`` of ``[phi, dphi, theta, dtheta, psi, dpsi]``: the plant's
    SDC kernel (:func:`cooplift.plants._quad_kernels.euler_sdc`) at the nominal ``model``.

    ``omega_bar`` is the total ``sum_q J_r Omega_bar_q / J_r`` (rad/s) used in the
    gyroscopic entries; aerodynamic drag enters as ``-K_fa |rate| / I``.
    """
    Ix, Iy, Iz = (float(v) for v in model.inertia)
    ka = model.angular_drag
    A = np.empty((6, 6))
    B = np.empty((6, 3))
    QUAD.euler_sdc(
        np.asarray(xr, float),
        Ix,
        Iy,
        Iz,
        float(ka[0]),
        float(ka[1]),
        float(ka[2]),
        float(model.rotor_inertia),
        float(omega_bar),
        A,
        B,
    )
    return A, B


class CascadedSDRELaw:
    """Nominal SDRE cascade producing the wrench of one rigid body.

    Parameters
    ----------
    model
        Nominal model (controller side).
    weights
        models.md §4 bandwidth rule.
    max_tilt
        Largest commanded roll/pitch [rad] ([P] safety limit, default 0.6).
    min_thrust_fraction
        Floor of ``v_z + g`` as a fraction of ``g`` (keeps the thrust positive).
    attitude_rate_feedforward
        If True, the desired roll and pitch rates are the backward difference of
        the desired angles between control steps, low-pass filtered with time
        constant ``rate_filter`` [s]; if False (default, models.md §3), they are zero.
    rate_filter
        Time constant of that filter [s].
    frozen
        If True, the rotational SDC is evaluated once at hover (zero rates):
        the law becomes the LQR at hover (see :mod:`cooplift.controllers.quad_lqr`).
    riccati_hold_steps
        Failed Riccati solves that may reuse the last solution before the
        :class:`~cooplift.errors.RiccatiError` propagates.
    sliding
        ``(translational, rotational)`` :class:`~cooplift.controllers.rosmc.SlidingParams`
        of the integral sliding terms (ROSMC), or ``None`` (the nominal cascade).

    Notes
    -----
    ``memory`` (layout ``M_*`` of :mod:`cooplift.controllers._quad_kernels`) holds
    what the law carries from step to step: ``omega_bar``, the sliding surfaces and
    the desired-rate filter.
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
        sliding=None,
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
        _, Br = rotational_sdc(np.zeros(6), model, 0.0)  # B_r does not depend on the state
        self.Br_pinv = np.linalg.pinv(Br)
        self.solver = WarmCARE(6, 3)
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self.frozen = frozen
        self._Pr: FloatArray | None = None
        if frozen:
            A0, B0 = rotational_sdc(np.zeros(6), model, 0.0)
            self._Pr = self.solver.solve(A0, B0, self.Qr, self.Rr)
        self.rate_ff = attitude_rate_feedforward
        if not (math.isfinite(rate_filter) and rate_filter >= 0):
            raise ConfigError(
                "controller.rate_filter", "a non-negative time constant (s)", rate_filter
            )
        self.rate_filter = rate_filter
        self.sliding = sliding
        self.memory = np.zeros(QCK.MEM_SIZE)
        lp = np.zeros(QCK.LP_SIZE)
        lp[QCK.L_M], lp[QCK.L_G] = model.mass, model.gravity
        lp[QCK.L_SIN_TILT], lp[QCK.L_MIN_ACC] = self.sin_tilt, self.min_acc
        lp[QCK.L_IX : QCK.L_IZ + 1] = model.inertia
        lp[QCK.L_KA : QCK.L_KA + 3] = model.angular_drag
        lp[QCK.L_JR] = model.rotor_inertia
        lp[QCK.L_RATE_FF], lp[QCK.L_RATE_FILTER] = float(self.rate_ff), self.rate_filter
        lp[QCK.L_FROZEN] = float(frozen)
        if sliding is not None:
            lp[QCK.L_ROSMC] = 1.0
            fields = (
                (QCK.L_KS_T, QCK.L_ETA_T, QCK.L_PHI_T),
                (QCK.L_KS_R, QCK.L_ETA_R, QCK.L_PHI_R),
            )
            for sp, (ks, eta, phi) in zip(sliding, fields):
                lp[ks], lp[eta : eta + 3], lp[phi] = sp.k_s, sp.eta, sp.boundary_layer
        self.lp = lp
        Gt, Gr = np.linalg.pinv(self.Bt), np.linalg.pinv(Br)
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        # the law's constant arrays, in the order of the kernels' arguments
        self._consts = tuple(
            f(a)
            for a in (
                lp,
                self.At,
                self.Bt_pinv,
                self.Kt,
                self.At - self.Bt @ self.Kt,
                Gt,
                Gt @ self.Bt,
                self.Qr,
                self.Rr,
                self.Rr_inv,
                self.Br_pinv,
                Gr,
                Gr @ Br,
            )
        )
        self._A, self._B = np.zeros((6, 6)), np.zeros((6, 3))
        self._sl = np.zeros(QCK.SL_SIZE)
        self._wsp = np.zeros(QCK.WRENCH_WORK)
        self._w36, self._w66 = np.zeros((2, 3, 6)), np.zeros((6, 6))
        self._LU = np.zeros((3, 3))
        self.diag: dict[str, FloatArray] = {
            "wrench_cmd": np.zeros(4),
            "attitude_ref": np.zeros(3),
            "riccati_held": np.zeros(1),
        }
        if sliding is not None:
            for key in ("s_trans", "s_rot", "switch_trans", "switch_rot"):
                self.diag[key] = np.zeros(3)

    @property
    def omega_bar(self) -> float:
        """Total ``sum_q J_r Omega_bar_q / J_r`` [rad/s] of the next step's gyroscopic terms."""
        return float(self.memory[QCK.M_OMEGA_BAR])

    @omega_bar.setter
    def omega_bar(self, value: float) -> None:
        self.memory[QCK.M_OMEGA_BAR] = value

    @property
    def P(self) -> FloatArray | None:
        """The latest rotational Riccati solution (None before the first step)."""
        return self._Pr

    def set_solution(self, P: FloatArray | None) -> None:
        """Set the latest solution (a compiled run leaves its last one here)."""
        if not self.frozen:
            self._Pr = None if P is None else np.array(P, dtype=float)

    # ---------------------------------------------------------------- law
    def desired_rates(self, t: float, phi_d: float, theta_d: float) -> tuple[float, float]:
        """The desired roll and pitch rates of this step (zero unless
        ``attitude_rate_feedforward``); advances the law's filter."""
        return QCK.desired_rates(float(t), float(phi_d), float(theta_d), self.memory, self.lp)

    def _riccati(self, A: FloatArray, B: FloatArray) -> FloatArray:
        if self.frozen and self._Pr is not None:
            return self._Pr
        self._Pr = self.hold.guard(lambda: self.solver.solve(A, B, self.Qr, self.Rr), self._Pr)
        self.diag["riccati_held"][0] = self.hold.held
        return self._Pr

    def wrench(self, t: float, z: FloatArray, ref: Reference) -> FloatArray:
        """Wrench ``(F, tau_phi, tau_theta, tau_psi)`` for Euler state ``z`` and a pose
        reference ``(x, y, z, psi)`` with rates and accelerations
        (:func:`cooplift.controllers._quad_kernels.cascade_wrench`)."""
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        z = f(z)
        A, B = self._A, self._B
        QCK.law_sdc(z, self.memory, self.lp, A, B)
        P = self._riccati(A, B)
        lp, At, Btp, Kt, Aclt, Gt, GBt, _, _, Rrinv, Bp, Gr, GBr = self._consts
        U, att = np.empty(4), np.empty(3)
        QCK.cascade_wrench(
            float(t),
            z,
            self.memory,
            P,
            A,
            B,
            f(ref.position),
            f(ref.velocity),
            f(ref.acceleration),
            lp,
            At,
            Btp,
            Kt,
            Aclt,
            Gt,
            GBt,
            Rrinv,
            Bp,
            Gr,
            GBr,
            U,
            att,
            self._sl,
            self._wsp,
            self._w36,
            self._w66,
            self._LU,
        )
        self.diag["wrench_cmd"] = U
        self.diag["attitude_ref"] = att
        if self.sliding is not None:
            slots = (
                ("s_trans", QCK.SL_S_T),
                ("s_rot", QCK.SL_S_R),
                ("switch_trans", QCK.SL_SW_T),
                ("switch_rot", QCK.SL_SW_R),
            )
            for key, at in slots:
                self.diag[key] = self._sl[at : at + 3].copy()
        return U

    def compiled_reason(self) -> str:
        """Why :meth:`kernel_params` returns None (empty if it does not)."""
        base = CascadedSDRELaw
        for name in ("wrench", "_riccati"):
            if getattr(type(self), name) is not getattr(base, name):
                return f"{type(self).__qualname__} overrides {name}()"
        return ""

    def kernel_params(self) -> tuple | None:
        """The constant arrays of :func:`cooplift.controllers._quad_kernels.team_update`
        (``lp, At, Btp, Kt, Aclt, Gt, GBt, Qr, Rr, Rrinv, Bp, Gr, GBr, Pfz``), or None
        when this law is not the kernel's (a subclass that changes the law)."""
        if self.compiled_reason():
            return None
        Pfz = self._Pr if self.frozen else np.zeros((6, 6))
        return (*self._consts, np.ascontiguousarray(Pfz, dtype=float))

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        """Commanded wrench, attitude reference, Riccati holds (and sliding variables)."""
        return self.diag


LawFactory = Callable[[], CascadedSDRELaw]


class QuadrotorController:
    """One quadrotor: law -> wrench -> ``Gamma^-1`` -> (signed) rotor-speed commands.

    ``update`` expects the models.md §1 state
    (the :class:`~cooplift.plants.quadrotor.Quadrotor` plant).
    """

    def __init__(self, params: QuadrotorParams, law: CascadedSDRELaw) -> None:
        self.law = law
        self.gamma_inv = np.linalg.inv(params.gamma)
        self.jr = params.rotor_inertia
        self._ginv = self.gamma_inv[None]

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        U = self.law.wrench(t, state, reference)
        w = np.empty(4)
        ALLOC.vehicle_speeds(self._ginv, 0, np.ascontiguousarray(U, dtype=float), w)
        self.law.omega_bar = float(QUAD.omega_bar(w))
        return w

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self.law.diagnostics


class SwarmController:
    """Independent controllers of ``n`` separate quadrotors (the grasp phase).

    ``state`` is the stacked models.md §1 states, ``reference`` the stacked poses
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

    # ------------------------------------------------------------ compiled form
    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if type(self).update is not SwarmController.update:
            return f"{type(self).__qualname__} overrides update()"
        for c in self.controllers:
            if type(c) is not QuadrotorController:
                return f"its vehicle controller {type(c).__qualname__} is not QuadrotorController"
        return _laws_reason([c.law for c in self.controllers])

    def compiled(self) -> KernelSpec | None:
        """The swarm kernel (:func:`cooplift.controllers._quad_kernels.swarm_update`): every
        vehicle's law as :class:`DecentralisedTeamController`'s kernel runs it (warm
        Riccati step in the kernel, the cold path and the gain hold in Python through
        ``on_request``), its rotor speeds from its own ``Gamma^-1``."""
        if self.compiled_reason():
            return None
        laws = [c.law for c in self.controllers]
        made = _law_stacks(laws)
        if made is None:
            return None
        k, solve, finish = made
        z, nl = np.zeros, len(laws)
        ginv = np.ascontiguousarray([c.gamma_inv for c in self.controllers], dtype=float)
        work = dict(
            Ul=z((nl, 4)),
            att=z((nl, 3)),
            sl=z((nl, QCK.SL_SIZE)),
            wk=z(QCK.SWARM_WORK),
            w36=z((2, 3, 6)),
            w66=z((6, 6)),
            LU=z((3, 3)),
        )
        one = _law_diagnostics(laws[0])
        diag = {f"q{q}.{key}": size for q in range(nl) for key, size in one.items()}
        return KernelSpec(
            "controller",
            {"update": "cooplift.controllers._quad_kernels:swarm_update"},
            params=(*_params_of(laws[0]), ginv),
            state=(*(k[n] for n in _LAW_STACKS), *work.values()),
            diagnostics=diag,
            on_request=lambda code, t: solve(code - QCK.REQUEST_SOLVE),
            finish=finish,
        )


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


class DecentralisedTeamController:
    """models.md §2 A2: each quadrotor controls the structure from its own measurement.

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
        weights: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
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
        self.com = np.ascontiguousarray(team.com_offset, dtype=float)
        self._has_com = bool(np.any(self.com))
        self._diag: dict[str, FloatArray] = {}
        # the sensing model's arrays: attachments, yaw rotations, noise levels
        self._rq = np.ascontiguousarray(self.r, dtype=float)
        self._Rzq = np.array([yaw_rotation(float(a)) for a in self.yaw]).reshape(self.n, 3, 3)
        nz = self.noise
        self._sig = (
            np.array([nz.position, nz.velocity, nz.attitude, nz.rate]) if nz else np.zeros(4)
        )
        self._no_noise = np.zeros((4, 3))
        self._sense = (np.zeros(QUAD.SENSE_WORK), np.zeros((3, 3, 3)))
        self._uq, self._ws = np.zeros(4), np.zeros(4)

    def _structure_state(self, x: FloatArray, ll: int) -> FloatArray:
        """The structure's Euler state as law ``ll``'s vehicle measures it (models.md §2 A2)."""
        z = np.empty(12)
        if self.centralised:
            QUAD.euler_state(x, np.empty(3), z)
            return z
        nz = self._no_noise
        if self.noise is not None:
            assert self.rng is not None  # required with noise (__init__)
            nz = self.rng.standard_normal(12).reshape(4, 3)
        QUAD.measured_structure(
            x, self._rq[ll], self._Rzq[ll], self._sig, nz, self.noise is not None, z, *self._sense
        )
        return z

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        x = np.ascontiguousarray(state, dtype=float)
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        rpos = np.empty(4)
        QCK.com_reference(x, f(reference.position), self.com, self._has_com, np.empty((3, 3)), rpos)
        ref = Reference(rpos, f(reference.velocity), f(reference.acceleration), reference.task)
        U_all = np.empty((len(self.laws), 4))
        for ll, law in enumerate(self.laws):
            U_all[ll] = law.wrench(t, self._structure_state(x, ll), ref)
        cmd = np.empty(4 * self.n)
        op, ginv, uq, ws = self.allocator.operator, self.allocator.gamma_inv, self._uq, self._ws
        QCK.team_commands(op, ginv, U_all, cmd, uq, ws)
        # gyroscopic coefficient of the next step: every vehicle knows the allocation, so
        # it computes the whole team's sum of Omega_bar from its own wrench, no messages
        for ll, law in enumerate(self.laws):
            law.omega_bar = QCK.team_omega_bar(op, ginv, U_all[ll], uq, ws)
        diag = dict(self.laws[0].diagnostics)
        diag["wrench_spread"] = np.max(U_all, axis=0) - np.min(U_all, axis=0)
        self._diag = diag
        return cmd

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        """Law diagnostics of quadrotor 0 plus the spread of ``U^(q)`` across quadrotors."""
        return self._diag

    # ------------------------------------------------------------ compiled form
    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if type(self).update is not DecentralisedTeamController.update:
            return f"{type(self).__qualname__} overrides update()"
        return _laws_reason(self.laws)

    def compiled(self) -> KernelSpec | None:
        """The team kernel (:func:`cooplift.controllers._quad_kernels.team_update`).

        Offered when every law is the kernel's cascade (SDRE, ROSMC or the hover LQR).
        The kernel runs each law's warm Riccati step on a stacked copy of the law's own
        solver state; a step it cannot accept is solved in Python (``on_request``: the
        solver's cold path and the law's gain-hold policy), and the sensor normals are
        drawn from this controller's generator in the Python loop's order, 256 steps at a
        time (so after a run the generator may stand up to 255 steps further on than after
        the Python loop).  ``finish`` leaves the laws' memory, solutions and solver
        counters where the Python loop would.
        """
        if self.compiled_reason():
            return None
        laws, nl = self.laws, len(self.laws)
        made = _law_stacks(laws)
        if made is None:
            return None
        k, solve, finish = made
        z = np.zeros
        noisy = self.noise is not None and not self.centralised
        tr = z(QCK.TEAM_SIZE)
        tr[QCK.T_CENTRAL], tr[QCK.T_HAS_COM] = self.centralised, self._has_com
        tr[QCK.T_NOISY] = noisy
        k.update(
            NZ=z((256 if noisy else 1, nl, 4, 3)),
            nzk=np.array([256 if noisy else 0]),
            Z=z((nl, 12)),
            Ul=z((nl, 4)),
            att=z((nl, 3)),
            sl=z((nl, QCK.SL_SIZE)),
            wk=z(QCK.TEAM_WORK),
            w33=z((5, 3, 3)),
            w36=z((2, 3, 6)),
            w66=z((6, 6)),
        )

        def serve(code: int, t: float) -> None:
            if code == QCK.REQUEST_NOISE:
                assert self.rng is not None  # required with noise (__init__)
                k["NZ"][:] = self.rng.standard_normal(k["NZ"].size).reshape(k["NZ"].shape)
                k["nzk"][0] = 0
                return
            solve(code - QCK.REQUEST_SOLVE)

        diag = {**_law_diagnostics(laws[0]), "wrench_spread": 4}
        team = (
            tr,
            self._rq,
            self._Rzq,
            self.com,
            self.allocator.operator,
            self.allocator.gamma_inv,
            self._sig,
        )
        names = (*_LAW_STACKS, "NZ", "nzk", "Z", "Ul", "att", "sl", "wk", "w33", "w36", "w66")
        return KernelSpec(
            "controller",
            {"update": "cooplift.controllers._quad_kernels:team_update"},
            params=(*_params_of(laws[0]), *team),
            state=tuple(k[n] for n in names),
            diagnostics=diag,
            on_request=serve,
            finish=finish,
        )


# ------------------------------------------------- the laws' stacks of the kernels
#: Per-law stacks shared by :func:`~cooplift.controllers._quad_kernels.team_update` and
#: :func:`~cooplift.controllers._quad_kernels.swarm_update`, in their argument order.
_LAW_STACKS = ("FS", "IST", "mem", "mode", "held", "Plast", "Phold", "A", "B", "cnt")


def _laws_reason(laws: Sequence[CascadedSDRELaw]) -> str:
    """Why these laws cannot run in one kernel (empty if they can): each must be the
    kernel's cascade, all with the same parameters."""
    for law in laws:
        why = getattr(law, "compiled_reason", None)
        if not callable(why) or not callable(getattr(law, "kernel_params", None)):
            return f"its law {type(law).__qualname__} offers no kernel parameters"
        if why():
            return f"its law: {why()}"
    first = _params_of(laws[0])
    for law in laws[1:]:
        if not all(np.array_equal(a, b) for a, b in zip(first, _params_of(law))):
            return "its vehicles' laws have different parameters"
    return ""


def _params_of(law: Any) -> tuple:
    """``law.kernel_params()``, which a law the kernel runs returns (never None)."""
    params = law.kernel_params()
    if params is None:
        raise TypeError(f"{type(law).__qualname__} is not the kernel's law (no kernel params)")
    return params


def _law_diagnostics(law: CascadedSDRELaw) -> dict[str, int]:
    """Names and sizes of one law's diagnostics, in the order it reports them."""
    diag = {"wrench_cmd": 4, "attitude_ref": 3, "riccati_held": 1}
    if law.lp[QCK.L_ROSMC] != 0.0:
        diag.update(s_trans=3, s_rot=3, switch_trans=3, switch_rot=3)
    return diag


def _law_stacks(laws: Sequence[CascadedSDRELaw]):
    """``(stacks, solve, finish)`` of a kernel that runs ``laws``, or None when their
    solvers' states differ in shape.

    ``stacks`` holds the per-law arrays (:data:`_LAW_STACKS`); ``solve(l)`` serves a
    ``REQUEST_SOLVE + l``: law ``l``'s Riccati step in Python (the solver's cold path and
    the law's gain-hold policy); ``finish()`` leaves the laws' memory, solutions and
    solver counters where the Python loop would.
    """
    nl = len(laws)
    st = [law.solver.kernel_state() for law in laws]
    if any(a[0].shape != st[0][0].shape or a[1].shape != st[0][1].shape for a in st):
        return None
    z = np.zeros
    k = dict(
        FS=np.array([a[0] for a in st]),
        IST=np.array([a[1] for a in st]),
        mem=np.array([law.memory for law in laws]),
        mode=z(nl, dtype=np.int64),
        held=z(nl),
        Plast=z((nl, 6, 6)),
        Phold=z((nl, 6, 6)),
        A=z((nl, 6, 6)),
        B=z((nl, 6, 3)),
        cnt=z((nl, 3), dtype=np.int64),
    )
    solved = [law.P is not None and not law.frozen for law in laws]
    for ll, law in enumerate(laws):
        if solved[ll]:
            k["Plast"][ll] = law.P

    def solve(ll: int) -> None:
        law, (fs, ist, _) = laws[ll], st[ll]
        fs[:], ist[:] = k["FS"][ll], k["IST"][ll]
        last = k["Plast"][ll].copy() if solved[ll] else None
        try:
            law.solver.solve_with_gain(
                k["A"][ll].copy(), k["B"][ll].copy(), law.Qr, law.Rr, copy=False
            )
        except RiccatiError as err:
            k["FS"][ll], k["IST"][ll] = fs, ist
            k["Phold"][ll] = law.hold.on_failure(err, last)  # re-raises when it may not hold
            k["mode"][ll], k["held"][ll] = QCK.MODE_HELD, float(law.hold.held)
            return
        k["FS"][ll], k["IST"][ll] = fs, ist
        law.hold.on_success()
        solved[ll] = True
        k["mode"][ll], k["held"][ll] = QCK.MODE_SOLVED, 0.0

    def finish() -> None:
        for ll, law in enumerate(laws):
            fs, ist, _ = st[ll]
            fs[:], ist[:] = k["FS"][ll], k["IST"][ll]
            law.memory[:] = k["mem"][ll]
            if solved[ll]:
                law.set_solution(k["Plast"][ll])
            stats = law.solver.stats
            stats.calls += int(k["cnt"][ll, QCK.C_CALLS])
            stats.newton_iterations += int(k["cnt"][ll, QCK.C_ITS])
            stats.factorisations += int(k["cnt"][ll, QCK.C_FACT])

    return k, solve, finish
