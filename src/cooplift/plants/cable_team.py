"""n quadrotors lifting one payload on cables: taut and slack cables, ground contact.

Model (``docs/cables.md``)
--------------------------
* Each quadrotor is a rigid body (unit quaternion, body rates; rotors as in
  :mod:`cooplift.plants.quadrotor`: ``[F, tau] = Gamma w^2``, rotational drag
  ``-K_fa w |w|``, rotor gyroscopic torque ``J_r Omega_bar (w x e3)``).  Its cable
  is attached at its centre of mass, so the cable force acts on its translation only.
* The payload is a rigid body (principal inertia; cable ``i`` attached at ``r_i`` in
  its frame) or a point mass (every ``r_i = 0``, no rotation).
* Cable ``i`` (length ``L_i``) is massless.  Inextensible cables are unilateral
  distance constraints ``phi_i = |p_i - a_i| - L_i <= 0``: *taut* (``phi_i = 0``,
  tension ``lambda_i >= 0`` solved from the constrained dynamics) or *slack*
  (``lambda_i = 0``, free flight).  Elastic cables (``Cable.stiffness``) are a
  spring-damper ``k phi + c dphi`` while it pulls (flagged taut; the switches are
  located events), no constraint.
* Ground: the payload *rests* (a resting contact that holds its position and
  attitude: a flat base with friction; tipping is not modelled) until the cable
  forces' lift exceeds its weight; when it comes down to ``rest_height`` above
  the ground it stops (a plastic impact) and rests again.

Taut tensions solve ``(J M^-1 J^T) lambda = J M^-1 F + c + 2 alpha dphi + beta^2 phi``
(``J`` the constraint Jacobian, ``c`` the velocity-product terms of ``d^2 phi/dt^2``,
optional Baumgarte gains ``alpha, beta``); after every step the positions and
velocities are projected back onto the taut constraints (Gauss-Newton in the
metric ``M``), so the residual stays at rounding level.

Events (:meth:`CableTeam.advance`, the step the simulation loop calls instead of
its RK4 step) are located within the step by root finding (Brent) on the event
functions, integrated by RK4 from the step's start to the trial time, to
``event_time_tol``: a taut cable's tension reaching zero, a slack cable's distance
reaching its length, an elastic cable's spring-damper force starting or stopping
to pull, the normal force of the resting payload reaching zero, the airborne
payload reaching its resting height.  A cable going taut (or a touchdown)
applies the inelastic impulse of the velocity-level linear complementarity problem
of every cable at its length (``P >= 0``, ``J v+ <= 0``, ``P . J v+ = 0``, solved by
enumeration, exact for the team sizes here); the modes after an event solve the
acceleration-level complementarity problem (tension >= 0 or the cable slackens;
normal force >= 0 or the payload lifts).

State (the one place it is laid out)::

    x = [quad 0 (13), ..., quad n-1 (13), payload (13), taut flags (n), resting flag (1)]

each body ``[p (3), v (3), q (4) = (w, x, y, z) body to world, w (3) body rates]``;
a flag is 1.0 (taut / resting) or 0.0 and has zero derivative.  Input: the ``4 n``
rotor speeds [rad/s]; disturbance: the world wind velocity (3,) [m/s] (each body's
drag ``K_ft (wind - v)``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cooplift.errors import ConfigError, CoopliftError, PayloadTipped, SimulationDiverged
from cooplift.plants import _cable_kernels as CABLE
from cooplift.plants.quadrotor import QuadrotorParams
from cooplift.protocols import ADVANCE_DISTURBANCE, FloatArray, KernelSpec

__all__ = [
    "Cable",
    "CablePayload",
    "CableTeam",
    "CableTeamParams",
    "Event",
    "Geometry",
    "body_slices",
    "cable_team_state",
    "quat_multiply",
    "quat_rotation",
    "quaternion_along",
]

BODY = 13
P, V, Q, W = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13)
E3 = np.array([0.0, 0.0, 1.0])
#: The largest team whose mode problems are solved by enumeration.
MAX_CABLES = 12
#: Names of the kernels' parameter record (:mod:`cooplift.plants._cable_kernels`), in order.
CABLE_PARAMS = (
    "m", "I", "gamma", "jr", "kfa", "kft", "mL", "point", "JL", "kftL",
    "r", "L", "elastic", "kel", "cel", "grav", "rest", "alpha", "beta", "hi",
)  # fmt: skip


@dataclass(frozen=True)
class Cable:
    """One cable from a quadrotor's centre of mass to a point on the payload."""

    length: float
    """Unstretched length L [m]."""
    attachment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Attachment point on the payload, payload frame, from its centre of mass [m]."""
    stiffness: float | None = None
    """``None``: inextensible (a unilateral constraint).  Else an elastic cable of this
    axial stiffness k [N/m]: tension ``max(0, k phi + c dphi)`` while ``phi > 0``."""
    damping: float = 0.0
    """Elastic cable: axial damping c [N s/m]."""


@dataclass(frozen=True)
class CablePayload:
    """The lifted object."""

    mass: float = 1.0
    """Mass m_L [kg]."""
    inertia: tuple[float, float, float] = (0.01, 0.01, 0.02)
    """Principal moments of inertia about the centre of mass [kg m^2] (unused for a
    point mass)."""
    point_mass: bool = False
    """True: a point mass (every cable attached at its centre, no rotation)."""
    translational_drag: tuple[float, float, float] = (5.567e-4, 5.567e-4, 6.354e-4)
    """Drag on the relative airspeed [N s/m]."""
    rest_height: float = 0.05
    """Height of the centre of mass above the ground when resting [m]."""


@dataclass(frozen=True)
class CableTeamParams:
    """Quadrotors, their cables and the payload; ``cables[i]`` hangs quadrotor ``i``."""

    quadrotors: tuple[QuadrotorParams, ...]
    cables: tuple[Cable, ...]
    payload: CablePayload = field(default_factory=CablePayload)
    ground_z: float | None = 0.0
    """Ground height [m]; ``None``: no ground (the payload never rests)."""
    baumgarte: tuple[float, float] = (0.0, 0.0)
    """``(alpha [1/s], beta [1/s])`` of the constraint stabilisation (0: projection only)."""
    event_time_tol: float = 1e-10
    """Width of the bracket an event time is located to [s]."""
    length_tol: float = 1e-8
    """A slack cable within this of its length joins an impulse / mode problem [m]."""

    def __post_init__(self) -> None:
        n = len(self.quadrotors)
        if n < 1:
            raise ConfigError("quadrotors", "at least one quadrotor", n)
        if n > MAX_CABLES:
            raise ConfigError("quadrotors", f"at most {MAX_CABLES} vehicles", n)
        if len(self.cables) != n:
            raise ConfigError("cables", f"one cable per quadrotor ({n})", len(self.cables))
        for i, c in enumerate(self.cables):
            if not (math.isfinite(c.length) and c.length > 0):
                raise ConfigError(f"cables[{i}].length", "a positive length (m)", c.length)
            if len(c.attachment) != 3 or not all(math.isfinite(v) for v in c.attachment):
                raise ConfigError(f"cables[{i}].attachment", "three finite numbers", c.attachment)
            if self.payload.point_mass and any(v != 0.0 for v in c.attachment):
                raise ConfigError(
                    f"cables[{i}].attachment", "(0, 0, 0) on a point-mass payload", c.attachment
                )
            if c.stiffness is not None and not (math.isfinite(c.stiffness) and c.stiffness > 0):
                raise ConfigError(
                    f"cables[{i}].stiffness", "a positive stiffness (N/m)", c.stiffness
                )
            if not (math.isfinite(c.damping) and c.damping >= 0):
                raise ConfigError(f"cables[{i}].damping", "a damping >= 0 (N s/m)", c.damping)
        pl = self.payload
        if not (math.isfinite(pl.mass) and pl.mass > 0):
            raise ConfigError(
                "payload.mass", "a positive mass (kg; a cable team needs a load)", pl.mass
            )
        if not pl.point_mass and not all(math.isfinite(v) and v > 0 for v in pl.inertia):
            raise ConfigError("payload.inertia", "three positive moments (kg m^2)", pl.inertia)

    # ---------------------------------------------------------------- derived
    @property
    def n(self) -> int:
        """Number of quadrotors (and cables)."""
        return len(self.quadrotors)

    @property
    def gravity(self) -> float:
        """g [m/s^2] (the quadrotors')."""
        return float(self.quadrotors[0].gravity)

    @property
    def attachments(self) -> FloatArray:
        """Attachment points, (n, 3), payload frame [m]."""
        return np.array([c.attachment for c in self.cables], dtype=float)

    @property
    def lengths(self) -> FloatArray:
        """Cable lengths (n,) [m]."""
        return np.array([c.length for c in self.cables], dtype=float)

    @property
    def elastic(self) -> NDArray[np.bool_]:
        """Which cables are elastic (n,)."""
        return np.array([c.stiffness is not None for c in self.cables])

    @property
    def n_states(self) -> int:
        """Length of the state vector."""
        return BODY * (self.n + 1) + self.n + 1


@dataclass(frozen=True, slots=True)
class Event:
    """One located mode change.

    ``kind``: ``"taut"`` (a cable went taut, with an impulse), ``"slack"``,
    ``"liftoff"``, ``"touchdown"``; ``cable``: its index (-1 for the ground events);
    ``impulse``: the cable's tension impulse [N s] (0 for the others).
    """

    time: float
    kind: str
    cable: int = -1
    impulse: float = 0.0


def _same3(a, b: FloatArray) -> bool:
    """Whether the wind ``a`` (3 numbers) has the bits of ``b`` (a NaN never does)."""
    return bool(a[0] == b[0] and a[1] == b[1] and a[2] == b[2])


# ------------------------------------------------------------------ rotations
def quat_rotation(q: FloatArray) -> FloatArray:
    """Rotation matrix of the unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = q / math.sqrt(float(q @ q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a b``."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quaternion_along(z: FloatArray) -> FloatArray:
    """The unit quaternion of the smallest rotation taking ``e3`` to the direction ``z``."""
    z = np.asarray(z, float) / float(np.linalg.norm(z))
    axis = np.cross([0.0, 0.0, 1.0], z)
    s = float(np.linalg.norm(axis))
    if s < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0]) if z[2] > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    ang = math.atan2(s, float(z[2]))
    return np.array([math.cos(ang / 2), *(math.sin(ang / 2) * axis / s)])


def body_slices(n: int) -> dict[str, slice]:
    """Slices of the state: ``quad0..``, ``payload``, ``taut``, ``resting``."""
    out = {f"quad{k}": slice(BODY * k, BODY * (k + 1)) for k in range(n)}
    out["payload"] = slice(BODY * n, BODY * (n + 1))
    out["taut"] = slice(BODY * (n + 1), BODY * (n + 1) + n)
    out["resting"] = slice(BODY * (n + 1) + n, BODY * (n + 1) + n + 1)
    return out


def cable_team_state(
    quad_positions: FloatArray,
    payload_position: Sequence[float] | FloatArray,
    *,
    quad_quaternions: FloatArray | None = None,
    payload_quaternion: Sequence[float] | FloatArray = (1.0, 0.0, 0.0, 0.0),
    quad_velocities: FloatArray | None = None,
    payload_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    payload_rates: Sequence[float] = (0.0, 0.0, 0.0),
    quad_rates: FloatArray | None = None,
) -> FloatArray:
    """Pack a state with every flag 0 (use :meth:`CableTeam.initial_state` to set them)."""
    pq = np.atleast_2d(np.asarray(quad_positions, float))
    n = pq.shape[0]
    x = np.zeros(BODY * (n + 1) + n + 1)
    for k in range(n):
        b = x[BODY * k : BODY * (k + 1)]
        b[P] = pq[k]
        b[V] = 0.0 if quad_velocities is None else quad_velocities[k]
        b[Q] = (1.0, 0.0, 0.0, 0.0) if quad_quaternions is None else quad_quaternions[k]
        b[W] = 0.0 if quad_rates is None else quad_rates[k]
    b = x[BODY * n : BODY * (n + 1)]
    b[P], b[V], b[Q], b[W] = payload_position, payload_velocity, payload_quaternion, payload_rates
    return x


# -------------------------------------------------------------------- plant
class Geometry(NamedTuple):
    """Cable geometry at one state (:func:`cooplift.plants._cable_kernels.geometry`)."""

    R: FloatArray
    a: FloatArray
    n: FloatArray
    b: FloatArray
    phi: FloatArray
    dphi: FloatArray
    c: FloatArray
    dist: FloatArray


class CableTeam:
    """Plant: quadrotors on cables to one payload (see the module docstring for x, u, d).

    Parameters
    ----------
    params
        The team's (true, possibly perturbed) parameters.

    Attributes
    ----------
    events
        Every located :class:`Event` of the steps :meth:`advance` took, in time order
        (the plant is built fresh for each run).
    """

    n_disturbance = 3

    def __init__(self, params: CableTeamParams, *, max_events: int = 20_000) -> None:
        self.params = params
        n = params.n
        self.n = n
        self.n_states = params.n_states
        self.n_inputs = 4 * n
        qs = params.quadrotors
        pl = params.payload
        self._m = np.array([q.mass for q in qs], float)
        self._I = np.array([q.inertia for q in qs], float)
        self._hi = np.repeat([q.omega_max for q in qs], 4).astype(float)
        self._elastic = params.elastic
        self._mL = float(pl.mass)
        self._point = bool(pl.point_mass)
        self._JL = np.array(pl.inertia, float)
        self._g = params.gravity
        self._rest = None if params.ground_z is None else params.ground_z + pl.rest_height
        #: the kernels' parameter record (:mod:`cooplift.plants._cable_kernels`)
        self.kernel_params = (
            self._m,
            self._I,
            np.array([q.gamma for q in qs]),
            np.array([q.rotor_inertia for q in qs], float),
            np.array([q.angular_drag for q in qs], float),
            np.array([q.translational_drag for q in qs], float),
            self._mL,
            1.0 if self._point else 0.0,
            self._JL,
            np.array(pl.translational_drag, float),
            params.attachments,
            params.lengths,
            self._elastic.astype(float),
            np.array([c.stiffness or 0.0 for c in params.cables]),
            np.array([c.damping for c in params.cables], float),
            float(self._g),
            math.nan if self._rest is None else float(self._rest),
            float(params.baumgarte[0]),
            float(params.baumgarte[1]),
            self._hi,
        )
        self._named = dict(
            zip(CABLE_PARAMS, self.kernel_params, strict=True),
            etol=float(params.event_time_tol),
            ltol=float(params.length_tol),
        )
        #: the kernels' event log (time, kind, cable, impulse), its count and a failure time
        self._events = np.zeros((int(max_events), 4))
        self._counts = np.zeros(2, dtype=np.int64)
        self._info = np.zeros(2)
        #: the kernels' work arrays (:func:`~cooplift.plants._cable_kernels.carve`): carved
        #: once per step and reused by every stage, projection and event check
        self._work = dict(zip(CABLE.WORK_RECORDS, CABLE.new_records(n, self.n_states), strict=True))
        self._sl = body_slices(n)
        names = [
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
        ]
        st = [f"q{k}.{s}" for k in range(n) for s in names]
        st += [f"payload.{s}" for s in names]
        st += [f"cable{i}.taut [-]" for i in range(n)] + ["payload.resting [-]"]
        self.state_names = tuple(st)
        self.input_names = tuple(f"q{k}.w{i + 1} [rad/s]" for k in range(n) for i in range(4))
        self.task_names = ("x [m]", "y [m]", "z [m]")
        self.input_groups: Mapping[str, slice] = {
            f"quad{k}": slice(4 * k, 4 * k + 4) for k in range(n)
        }
        self.task_groups: Mapping[str, slice] = {"payload": slice(0, 3)}

    # ------------------------------------------------------------ unpacking
    def _split(self, x: FloatArray):
        n = self.n
        Qb = x[: BODY * n].reshape(n, BODY)
        Lb = x[BODY * n : BODY * (n + 1)]
        flags = x[BODY * (n + 1) : BODY * (n + 1) + n] > 0.5
        resting = bool(x[-1] > 0.5)
        return Qb, Lb, flags, resting

    def geometry(self, x: FloatArray) -> Geometry:
        """Cable directions, stretches and rates at ``x``."""
        kp = self.kernel_params
        return Geometry(*CABLE.geometry(np.ascontiguousarray(x, dtype=float), kp[10], kp[11]))

    def _forces(self, x: FloatArray, u: FloatArray, wind: FloatArray, g: Geometry):
        kp = self.kernel_params
        return CABLE.free_forces(
            np.ascontiguousarray(x, dtype=float),
            np.asarray(u, float),
            np.asarray(wind, float),
            g.n,
            g.b,
            g.phi,
            g.dphi,
            *kp[:10],
            *kp[12:16],
        )

    def _solve(self, S, resting, g: Geometry, Fq, FL, tauL, *, stabilise: bool = True):
        kp = self.kernel_params
        return CABLE.solve_tensions(
            np.asarray(S, np.bool_),
            bool(resting),
            g.n,
            g.b,
            g.phi,
            g.dphi,
            g.c,
            Fq,
            FL,
            tauL,
            kp[0],
            kp[6],
            kp[7],
            kp[8],
            kp[17],
            kp[18],
            stabilise,
        )

    def _accelerations(self, lam, resting, g: Geometry, Fq, FL, tauL):
        kp = self.kernel_params
        return CABLE.accelerations(
            lam, bool(resting), g.n, g.b, Fq, FL, tauL, kp[0], kp[6], kp[7], kp[8]
        )

    def _taut_mask(self, flags: NDArray[np.bool_]) -> NDArray[np.bool_]:
        return flags & ~self._elastic

    def tensions(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """Cable tensions (n,) [N] at ``x`` with rotor speeds ``u`` and wind ``d``
        (the constraint tensions of the taut cables, the elastic cables' forces)."""
        g = self.geometry(x)
        Fq, _, FL, tauL = self._forces(x, u, d, g)
        _, _, flags, resting = self._split(x)
        lam = self._solve(self._taut_mask(flags), resting, g, Fq, FL, tauL)
        el = self._elastic
        if np.any(el):
            kp = self.kernel_params
            ten = np.where(flags, np.maximum(0.0, kp[13] * g.phi + kp[14] * g.dphi), 0.0)
            lam[el] = ten[el]
        return lam

    def normal_force(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> float:
        """Vertical ground reaction on the resting payload [N] (0 when airborne)."""
        if not self._split(x)[3]:
            return 0.0
        out = np.empty(self.n + 1)
        CABLE.event_values(
            float(t),
            np.ascontiguousarray(x, dtype=float),
            np.asarray(u, float),
            np.asarray(d, float),
            out,
            *self.kernel_params,
        )
        return float(out[-1])

    # ------------------------------------------------------------ protocol
    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """Time derivative in the mode the flags of ``x`` hold
        (:func:`cooplift.plants._cable_kernels.derivative`)."""
        xd = np.empty(self.n_states)
        CABLE.derivative(
            float(t),
            np.ascontiguousarray(x, dtype=float),
            np.asarray(u, float),
            np.asarray(d, float),
            xd,
            *self.kernel_params,
        )
        return xd

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Clip each rotor speed to ``[0, omega_max]``; flag the clipped ones."""
        u_cmd = np.asarray(u_cmd, float)
        u = np.clip(u_cmd, 0.0, self._hi)
        return u, u != u_cmd

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotor-speed limits [rad/s]."""
        return np.zeros(self.n_inputs), self._hi.copy()

    def task_output(self, x: FloatArray) -> FloatArray:
        """Payload centre of mass in the world frame [m]."""
        return np.array(x[BODY * self.n : BODY * self.n + 3])

    # ------------------------------------------------------------ hybrid step
    @property
    def events(self) -> list[Event]:
        """Every located :class:`Event` of the steps taken, in time order (from the
        kernel's log, which the Python :meth:`advance` and the compiled loop both fill)."""
        k = int(self._counts[0])
        kinds = ("taut", "slack", "liftoff", "touchdown")
        return [
            Event(float(e[0]), kinds[int(e[1])], int(e[2]), float(e[3])) for e in self._events[:k]
        ]

    def compiled(self) -> KernelSpec:
        """The kernels of :mod:`cooplift.plants._cable_kernels`: ``advance`` (the physics
        step with its events, which the composed loop calls instead of its RK4 block),
        ``derivative``, ``actuate`` and ``task``; the event log is the kernel state."""
        mod = "cooplift.plants._cable_kernels"
        return KernelSpec(
            "plant",
            {
                "advance": f"{mod}:advance",
                "derivative": f"{mod}:derivative",
                "actuate": f"{mod}:actuate",
                "task": f"{mod}:task",
            },
            params=self._named,
            state={
                "events": self._events,
                "counts": self._counts,
                "info": self._info,
                **self._work,
            },
            on_request=self._failed,
        )

    def _failed(self, code: int, t: float) -> None:
        """Raise the error of failure ``code`` of :func:`~cooplift.plants._cable_kernels.advance`
        (the spec's ``on_request``: the compiled loop calls it, as :meth:`advance` does)."""
        te = float(self._info[0])
        if code == CABLE.F_TIPPED:
            raise PayloadTipped(
                f"no consistent cable mode at t = {te:.6g} s: the cables would tip the resting "
                "payload (its contact holds it level; tipping about an edge is not modelled)"
            )
        if code == CABLE.F_NO_MODE:
            raise SimulationDiverged(f"no consistent cable mode at t = {te:.6g} s")
        if code == CABLE.F_ZENO:
            raise SimulationDiverged(
                f"cable modes switched {CABLE.MAX_SWITCHES} times in one step at "
                f"t = {te:.6g} s (a Zeno sequence)"
            )
        if code == CABLE.F_IMPULSE:
            raise SimulationDiverged(
                f"the cable impulse problem has no solution at t = {te:.6g} s (degenerate cables)"
            )
        if code == CABLE.F_LOG_FULL:
            raise CoopliftError(
                f"more than {self._events.shape[0]} cable events by t = {te:.6g} s "
                "(CableTeam(max_events=...) holds more)"
            )
        raise CoopliftError(f"cable advance kernel failed with code {code} at t = {te:.6g} s")

    def advance(
        self,
        t: float,
        x: FloatArray,
        u: FloatArray,
        force: Callable[[float, FloatArray], FloatArray],
        h: float,
    ) -> FloatArray:
        """One step of ``h`` from ``(t, x)`` with rotor speeds ``u`` held
        (:func:`cooplift.plants._cable_kernels.advance`, the kernel the compiled loop
        calls): RK4 in the current mode, projected onto the taut constraints, every event
        inside the step located (Brent, to ``event_time_tol``) and handled.

        The wind is read at the step's start state at ``t``, ``t + h/2`` and ``t + h``
        (the quadratic through them between); a wind that depends on the state is
        refused (:class:`~cooplift.errors.ConfigError`), as in the compiled loop.

        Raises :class:`~cooplift.errors.SimulationDiverged` if the modes keep
        switching without time advancing (a Zeno sequence), and
        :class:`~cooplift.errors.PayloadTipped` if no mode is consistent while the
        payload rests on the ground (the cables would tip it)."""
        x0 = np.array(x, dtype=float)
        d0 = np.array(force(t, x0), dtype=float)
        d1 = np.array(force(t + 0.5 * h, x0), dtype=float)
        d2 = np.array(force(t + h, x0), dtype=float)
        xn = x0.copy()
        u = np.ascontiguousarray(u, dtype=float)
        rec = (
            *self._named.values(),
            self._events,
            self._counts,
            self._info,
            *self._work.values(),
        )
        code = CABLE.advance(float(t), xn, u, d0, d1, d2, float(h), *rec)
        if code:
            self._failed(int(code), t)
        if not _same3(np.asarray(force(t + h, xn), float), d2):
            raise ConfigError(
                "disturbance", ADVANCE_DISTURBANCE, "a disturbance that reads the state"
            )
        return xn

    def _elastic_flags(self, x: FloatArray) -> FloatArray:
        """``x`` with each elastic cable flagged taut where it pulls
        (:func:`~cooplift.plants._cable_kernels.elastic_switch` > 0): the start."""
        el = self._elastic
        if np.any(el):
            g = self.geometry(x)
            kp = self.kernel_params
            fl = x[self._sl["taut"]]
            for i in np.flatnonzero(el):
                fl[i] = float(CABLE.elastic_switch(g.phi[i], g.dphi[i], kp[13][i], kp[14][i]) > 0)
        return x

    def _project(self, x: FloatArray) -> FloatArray:
        x = np.array(x, float)
        CABLE.project(x, *self.kernel_params)
        return x

    # ------------------------------------------------------------- events
    def impulse(self, x: FloatArray, cand: NDArray[np.bool_]) -> FloatArray:
        """Tension impulses (n,) [N s] of the inelastic impact of the cables in ``cand``
        (:func:`cooplift.plants._cable_kernels.impulse`: the LCP ``P >= 0``,
        ``w = A P - J v- >= 0``, ``P . w = 0``, ``A = J M^-1 J^T``, by enumeration of the
        active sets; payload fixed if resting)."""
        x = np.ascontiguousarray(x, dtype=float)
        g = self.geometry(x)
        kp = self.kernel_params
        out = np.zeros(self.n)
        ok = CABLE.impulse(
            x, np.asarray(cand, np.bool_), self._split(x)[3], g.n, g.b, g.dphi,
            kp[0], kp[6], kp[7], kp[8], out,
        )  # fmt: skip
        if not ok:
            raise SimulationDiverged(
                "the cable impulse problem has no solution (degenerate cables)"
            )
        return out

    def apply_impulse(self, x: FloatArray, P: FloatArray, resting: bool) -> FloatArray:
        """The state after tension impulses ``P`` (n,) [N s]: ``v+ = v- - M^-1 J^T P``
        (a resting payload does not move;
        :func:`cooplift.plants._cable_kernels.apply_impulse`)."""
        x = np.array(x, float)
        g = self.geometry(x)
        kp = self.kernel_params
        CABLE.apply_impulse(
            x, np.asarray(P, float), bool(resting), g.n, g.b, kp[0], kp[6], kp[7], kp[8]
        )
        return x

    # ------------------------------------------------------------- helpers
    def initial_state(
        self, x: FloatArray, u: FloatArray | None = None, wind: FloatArray | None = None
    ) -> FloatArray:
        """``x`` with its flags set: the payload rests if it is at its resting height,
        the cables at their length carry tension if the mode problem says so (with
        rotor speeds ``u``, default hover of each vehicle alone)."""
        x = np.array(x, float)
        n = self.n
        if u is None:
            u = np.repeat([q.hover_speed for q in self.params.quadrotors], 4)
        wind = np.zeros(3) if wind is None else np.asarray(wind, float)
        x[self._sl["taut"]] = 0.0
        rest = self._rest is not None and x[BODY * n + 2] <= self._rest + self.params.length_tol
        x[-1] = 1.0 if rest else 0.0
        g = self.geometry(x)
        over = np.where(self._elastic, -np.inf, g.phi)
        if np.any(over > self.params.length_tol):
            i = int(np.argmax(over))
            raise ConfigError(
                f"cables[{i}]", "a start with every cable at most its length", float(g.dist[i])
            )
        cand = ~self._elastic & (g.phi > -self.params.length_tol)
        S = np.zeros(n, np.bool_)
        code, rest = CABLE.settle(
            x, np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(wind, dtype=float),
            np.asarray(cand, np.bool_), bool(rest), np.zeros(n, np.bool_), False,
            self.params.length_tol, S, *self.kernel_params,
        )  # fmt: skip
        if code:
            self._info[0] = 0.0
            self._failed(int(code), 0.0)
        x[self._sl["taut"]] = S.astype(float)
        x[-1] = 1.0 if rest else 0.0
        return self._elastic_flags(self._project(x))

    def kinetic_energy(self, x: FloatArray) -> float:
        """Translational and rotational kinetic energy of every body [J]."""
        Qb, Lb, _, _ = self._split(x)
        e = 0.5 * float(self._m @ np.einsum("ij,ij->i", Qb[:, V], Qb[:, V]))
        e += 0.5 * float(np.sum(self._I * Qb[:, W] ** 2))
        e += 0.5 * self._mL * float(Lb[V] @ Lb[V])
        if not self._point:
            e += 0.5 * float(self._JL @ Lb[W] ** 2)
        return e

    def potential_energy(self, x: FloatArray) -> float:
        """Gravitational potential energy of every body about z = 0 [J]."""
        Qb, Lb, _, _ = self._split(x)
        return self._g * (float(self._m @ Qb[:, 2]) + self._mL * float(Lb[2]))

    def quad_positions(self, x: FloatArray) -> FloatArray:
        """World positions of the quadrotors, (n, 3) [m]."""
        return np.array(x[: BODY * self.n].reshape(self.n, BODY)[:, P])

    def attachment_points(self, x: FloatArray) -> FloatArray:
        """World positions of the cable attachments on the payload, (n, 3) [m]."""
        return self.geometry(x).a

    def drawing(self, states: FloatArray) -> dict[str, tuple[str, FloatArray]]:
        """What a replay draws at each of ``states`` (F, n_states):
        ``name -> ("line" | "points", (F, P, 3))`` world points, NaN rows breaking a line:
        the cables (taut solid, slack too: a cable is drawn straight between its ends),
        the payload outline through its attachments and the vehicles."""
        nan = np.full(3, np.nan)
        cables, outline, quads = [], [], []
        for x in np.atleast_2d(states):
            a = self.attachment_points(x)
            q = self.quad_positions(x)
            cables.append(np.vstack([row for k in range(self.n) for row in (q[k], a[k], nan)]))
            c = x[BODY * self.n : BODY * self.n + 3]
            outline.append(np.vstack([row for k in range(self.n) for row in (c, a[k], nan)]))
            quads.append(q)
        return {
            "cables": ("line", np.array(cables)),
            "payload": ("line", np.array(outline)),
            "quadrotors": ("points", np.array(quads)),
        }

    def swing_angle(self, x: FloatArray) -> float:
        """Largest angle of a taut cable from the vertical [rad] (0 with none taut)."""
        g = self.geometry(x)
        _, _, flags, _ = self._split(x)
        if not np.any(flags):
            return 0.0
        return float(np.max(np.arccos(np.clip(g.n[flags, 2], -1.0, 1.0))))
