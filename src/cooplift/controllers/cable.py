"""Controllers of a team lifting a payload on cables (:mod:`cooplift.plants.cable_team`).

Both are built from the nominal :class:`~cooplift.plants.cable_team.CableTeamParams`
and command the ``4 n`` rotor speeds; both read the full state.  They share three
stages, one definition each:

1. a *payload wrench* ``(F, M)`` (world force, body moment) that tracks the payload
   reference (position and yaw; the payload held level);
2. an *allocation* of the wrench to cable force vectors ``mu_i`` (world; the force the
   cable puts on the payload, ``mu_i = lambda_i n_i``, ``n_i`` the unit vector from
   the attachment to the vehicle): ``[R^T F; M] = P [R^T mu_1; ...]`` with
   ``P = [I ... I; r_1^ ... r_n^]`` (a point mass: the force rows only);
3. each *vehicle* tracks its cable: the position ``a_i + L_i n_id`` (``a_i`` the actual
   attachment point, ``n_id = mu_i / |mu_i|``) with the desired tension ``|mu_i|`` as
   feed-forward, its thrust direction by the geometric SO(3) attitude law of Lee,
   Leok & McClamroch (CDC 2010) and its rotor speeds by inverting ``Gamma``.

Ground schedule.  ``s = clip((z_ref - z_rest) / blend_height, 0, 1)`` of the payload
reference's height above its resting height scales the tension feed-forward, and the
vehicles hold ``(1 - s) slack_margin`` short of their cables' lengths: with the
reference on the ground the cables are slack, as the reference rises they go taut and
the tensions lift the payload, and when it is put down they go slack again.

:class:`GeometricCableController` -- the baseline: the geometric controller of
Lee, Sreenath & Kumar, "Geometric control of cooperating multiple quadrotor UAVs with
a suspended payload", IEEE CDC 2013 (cooplift's own implementation): payload PD on
the position and on the SO(3) attitude error, the minimum-norm allocation
``mu = P^T (P P^T)^-1 w``, and per vehicle a PD on its cable direction (here on the
cable end, the same error scaled by ``L_i`` when taut) with the tension along the
cable.  Not in the paper: the ground schedule above, and for a point mass (where the
minimum-norm split hangs every cable vertically from one point, the vehicles on top
of each other) the internal spread of the SDRE controller.

:class:`SDRECableController` -- cooplift's: the payload wrench from state-dependent
Riccati equations (the translation a double integrator, so its gain is the LQR one;
the rotation's SDC form ``d omega/dt = J^-1 [J omega]x omega + J^-1 M`` re-solved every
control step by the warm-started Newton-Kleinman solver :class:`~cooplift.riccati.WarmCARE`,
as in the other SDRE controllers), the allocation by the weighted pseudo-inverse
``mu = W^-1 P^T (P W^-1 P^T)^-1 w + (I - W^-1 P^T (P W^-1 P^T)^-1 P) z`` whose null-space
term ``z`` spreads the cables outwards by ``spread_angle`` (internal forces that change
no wrench), and per vehicle an LQR gain on the cable-end error (Bryson weights).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cooplift.controllers import _cable_kernels as CABLE_LAW
from cooplift.plants.cable_team import BODY, CableTeamParams, quat_rotation
from cooplift.protocols import FloatArray, Reference
from cooplift.riccati import WarmCARE
from cooplift.riccati.care import lqr_gain

__all__ = [
    "CableGains",
    "GeometricCableController",
    "SDRECableController",
    "allocate",
    "allocation_gain",
    "allocation_matrix",
    "attitude_wrench",
]

E3 = np.array([0.0, 0.0, 1.0])


def _cross(a, b) -> FloatArray:
    """``a x b`` of two 3-vectors (``np.cross`` costs ten times more on one pair)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@dataclass(frozen=True)
class CableGains:
    """Bandwidths and schedule of the cable controllers (the values are cooplift's [P])."""

    payload_bandwidth: float = 2.0
    """Payload position loop natural frequency [rad/s]."""
    payload_attitude_bandwidth: float = 3.0
    """Payload attitude loop natural frequency [rad/s] (rigid payloads)."""
    cable_bandwidth: float = 4.0
    """Vehicle cable-end loop natural frequency [rad/s]."""
    attitude_bandwidth: float = 25.0
    """Vehicle attitude loop natural frequency [rad/s]."""
    damping: float = 0.9
    """Damping ratio of every PD loop [-]."""
    spread_angle: float = 0.35
    """Internal-force spread of the cables from the vertical [rad] (SDRE; point mass)."""
    max_tilt: float = 0.6
    """Largest commanded vehicle tilt [rad]."""
    slack_margin: float = 0.1
    """How far short of its length a vehicle holds its cable with the payload
    reference on the ground [m]."""
    blend_height: float = 0.05
    """Height of the payload reference above rest over which the load is taken [m]."""
    rest_height: float = 0.05
    """Payload resting height (ground + the payload's rest_height) [m]."""


def allocation_matrix(params: CableTeamParams) -> FloatArray:
    """``P`` (6 x 3n; 3 x 3n for a point mass): body wrench of body-frame cable forces."""
    n = params.n
    top = np.hstack([np.eye(3)] * n)
    if params.payload.point_mass:
        return top
    r = params.attachments
    hat = [np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) for v in r]
    return np.vstack([top, np.hstack(hat)])


def allocation_gain(P: FloatArray, weights: FloatArray | None = None) -> FloatArray:
    """``G = W^-1 P^T (P W^-1 P^T)^-1`` (3n x rows of ``P``) of :func:`allocate`
    (``weights``: one per vehicle, default 1).  With fewer than three cables on a rigid
    payload ``P`` has rank < 6: the inverse is then the pseudo-inverse (the
    least-squares wrench; the moment about the cable line cannot be made)."""
    n3 = P.shape[1]
    winv = np.ones(n3) if weights is None else np.repeat(1.0 / np.asarray(weights, float), 3)
    PW = P * winv[None, :]
    PP = P @ PW.T
    full = n3 >= P.shape[0] and np.linalg.matrix_rank(P) == P.shape[0]
    return PW.T @ (np.linalg.inv(PP) if full else np.linalg.pinv(PP))


def allocate(
    P: FloatArray,
    w: FloatArray,
    weights: FloatArray | None = None,
    z: FloatArray | None = None,
    *,
    G: FloatArray | None = None,
) -> FloatArray:
    """Cable forces ``mu`` (3n) with ``P mu = w``: the weighted pseudo-inverse
    ``G w = W^-1 P^T (P W^-1 P^T)^-1 w`` plus the null-space projection of ``z``
    (``weights``: one per vehicle, default 1: the minimum-norm split; ``G``: the
    :func:`allocation_gain` of ``P`` and ``weights`` if already known)."""
    if G is None:
        G = allocation_gain(P, weights)
    mu = G @ w
    if z is not None:
        mu = mu + z - G @ (P @ z)
    return mu


def attitude_wrench(
    f: FloatArray, yaw: float, R: FloatArray, w: FloatArray, inertia: FloatArray, kR, kW
) -> tuple[float, FloatArray]:
    """Thrust and body moment that turn ``R e3`` towards the force ``f`` (world) with
    heading ``yaw``: the geometric SO(3) law ``M = -kR e_R - kW w + w x J w``,
    ``e_R = 1/2 (Rd^T R - R^T Rd)^v`` (Lee, Leok & McClamroch 2010); thrust ``f . R e3``
    (:func:`cooplift.controllers._cable_kernels.attitude_wrench`)."""
    M = np.empty(3)
    c = lambda v: np.ascontiguousarray(np.broadcast_to(np.asarray(v, float), (3,)))  # noqa: E731
    T = CABLE_LAW.attitude_wrench(
        c(f), float(yaw), np.ascontiguousarray(R, dtype=float), c(w), c(inertia), c(kR), c(kW), M
    )
    return float(T), M


class _CableTeamController:
    """The stages every cable controller shares (see the module docstring)."""

    name = "cable"

    def __init__(self, params: CableTeamParams, gains: CableGains = CableGains()) -> None:
        self.params = params
        self.gains = gains
        n = params.n
        self.n = n
        self._P = allocation_matrix(params)
        self._m = np.array([q.mass for q in params.quadrotors])
        self._I = np.array([q.inertia for q in params.quadrotors], float)
        self._gamma_inv = np.array([np.linalg.inv(q.gamma) for q in params.quadrotors])
        self._L = params.lengths
        self._r = params.attachments
        self._mL = params.payload.mass
        self._JL = np.array(params.payload.inertia, float)
        self._point = params.payload.point_mass
        self._g = params.gravity
        wa, z = gains.attitude_bandwidth, gains.damping
        self._kR = self._I * wa**2
        self._kW = self._I * 2 * z * wa
        # outward horizontal directions of the spread (payload frame)
        out = []
        for k in range(n):
            v = np.array([self._r[k, 0], self._r[k, 1], 0.0])
            if np.linalg.norm(v) < 1e-9:
                a = 2 * math.pi * k / n
                v = np.array([math.cos(a), math.sin(a), 0.0])
            out.append(v / np.linalg.norm(v))
        self._out = np.array(out)
        self._diag: dict[str, FloatArray] = {
            "tension_ref": np.zeros(n),
            "load_share": np.zeros(1),
        }

    # -- to be provided ---------------------------------------------------
    def payload_wrench(self, ep, ev, R, w, acc_ref, yaw=0.0) -> tuple[FloatArray, FloatArray]:
        """World force and body moment on the payload (reference heading ``yaw``)."""
        raise NotImplementedError

    def cable_forces(self, F, M, R, share) -> FloatArray:
        """Cable force vectors (n, 3), world."""
        raise NotImplementedError

    def vehicle_gains(self) -> tuple[FloatArray, FloatArray]:
        """Cable-end position and velocity gains (n,) [N/m], [N s/m]."""
        raise NotImplementedError

    # -- shared -------------------------------------------------------------
    def _spread(self, R, share) -> FloatArray:
        """The null-space preference: outward horizontal forces, ``tan(spread) * share``."""
        zb = math.tan(self.gains.spread_angle) * share * self._out
        return zb.reshape(-1)

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def nominal_directions(self, R: FloatArray) -> FloatArray:
        """Unit cable directions (n, 3) (attachment to vehicle) the allocation asks for
        when the payload hangs still with attitude ``R``."""
        F = self._mL * self._g * E3
        mu = self.cable_forces(F, np.zeros(3), R, F[2] / self.n)
        return mu / np.linalg.norm(mu, axis=1)[:, None]

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        x = np.ascontiguousarray(state, dtype=float)
        n, g = self.n, self.gains
        o = BODY * n
        pL, vL = x[o : o + 3], x[o + 3 : o + 6]
        R = quat_rotation(x[o + 6 : o + 10])
        wL = x[o + 10 : o + 13]
        pr, vr, ar = (
            np.asarray(v, float)
            for v in (reference.position, reference.velocity, reference.acceleration)
        )
        s = min(1.0, max(0.0, (pr[2] - g.rest_height) / g.blend_height))
        ep, ev = pL - pr[:3], vL - vr[:3]
        F, M = self.payload_wrench(ep, ev, R, wL, ar[:3], pr[3])
        F = np.array([F[0], F[1], max(F[2], 0.0)])  # cables only pull
        mu = self.cable_forces(F, M, R, F[2] / n)
        kp, kd = self.vehicle_gains()
        u = np.empty(4 * n)
        ten = np.empty(n)
        CABLE_LAW.vehicle_commands(
            x,
            R,
            np.ascontiguousarray(mu),
            s,
            np.ascontiguousarray(ar[:3]),
            self._m,
            self._I,
            self._kR,
            self._kW,
            self._gamma_inv,
            self._r,
            self._L,
            kp,
            kd,
            self._g,
            g.slack_margin,
            g.max_tilt,
            u,
            ten,
        )
        self._diag = {"tension_ref": ten, "load_share": np.array([s])}
        return u


class GeometricCableController(_CableTeamController):
    """Baseline: Lee, Sreenath & Kumar (CDC 2013), cooplift's implementation (module doc)."""

    name = "geometric"

    def __init__(self, params: CableTeamParams, gains: CableGains = CableGains()) -> None:
        super().__init__(params, gains)
        self._G = allocation_gain(self._P)
        z = gains.damping
        wl, wr = gains.payload_bandwidth, gains.payload_attitude_bandwidth
        wq = gains.cable_bandwidth
        self._kx, self._kv = self._mL * wl**2, self._mL * 2 * z * wl
        self._kRL, self._kWL = self._JL * wr**2, self._JL * 2 * z * wr
        self._kp, self._kd = self._m * wq**2, self._m * 2 * z * wq

    def payload_wrench(self, ep, ev, R, w, acc_ref, yaw=0.0):
        F = self._mL * (acc_ref + self._g * E3) - self._kx * ep - self._kv * ev
        if self._point:
            return F, np.zeros(3)
        c, s = math.cos(yaw), math.sin(yaw)
        Rd = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        E = Rd.T @ R - R.T @ Rd
        eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        M = -self._kRL * eR - self._kWL * w + _cross(w, self._JL * w)
        return F, M

    def cable_forces(self, F, M, R, share):
        wb = R.T @ F if self._point else np.concatenate([R.T @ F, M])
        z = self._spread(R, share) if self._point else None
        mub = allocate(self._P, wb, z=z, G=self._G).reshape(self.n, 3)
        return mub @ R.T

    def vehicle_gains(self):
        return self._kp, self._kd


class SDRECableController(_CableTeamController):
    """cooplift's SDRE cable controller (module doc).

    Parameters
    ----------
    params, gains
        The nominal team and the schedule; the bandwidths set the Bryson weights
        (``1 / error^2`` with the error a unit step would leave at that bandwidth).
    weights
        Allocation weights, one per vehicle (larger: a smaller share), default 1.
    """

    name = "sdre"

    def __init__(
        self,
        params: CableTeamParams,
        gains: CableGains = CableGains(),
        weights: FloatArray | None = None,
    ) -> None:
        super().__init__(params, gains)
        self._w = np.ones(self.n) if weights is None else np.asarray(weights, float)
        self._G = allocation_gain(self._P, self._w)
        A2 = np.array([[0.0, 1.0], [0.0, 0.0]])
        B2 = np.array([[0.0], [1.0]])
        wl, wq = gains.payload_bandwidth, gains.cable_bandwidth
        # Bryson: position error 1 m costs as much as an acceleration of wl^2 (wq^2)
        K = lqr_gain(A2, B2, np.diag([wl**4, 0.0]), np.eye(1))
        self._Kx = K[0] * self._mL  # force per (position, velocity) error
        Kq = lqr_gain(A2, B2, np.diag([wq**4, 0.0]), np.eye(1))
        self._kp = self._m * Kq[0, 0]
        self._kd = self._m * Kq[0, 1]
        wr = gains.payload_attitude_bandwidth
        self._Qr = np.diag([wr**4] * 3 + [0.0] * 3)
        J = self._JL
        # the rotation's SDC data: A's lower-right block is rewritten every step
        self._A = np.zeros((6, 6))
        self._A[:3, 3:] = np.eye(3)
        self._B = np.zeros((6, 3))
        self._B[3:, :] = np.diag(1.0 / J)
        # input weight: a unit angular acceleration costs 1 (J^-1 M scaled)
        self._Rw = np.diag(1.0 / J**2)
        #: the rotation's Riccati solver, warm-started from its last solution
        self.solver = WarmCARE(6, 3)
        self.riccati_solves = 0

    def attitude_sdc(self, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The rotation's SDC form at body rate ``w`` (the states ``[e_R, w]``):
        ``A = [[0, I], [0, J^-1 [J w]x]]``, ``B = [0; J^-1]`` (``A`` is this
        controller's array, rewritten by the next call)."""
        J = self._JL
        Jw = J * w
        A = self._A
        A[3:, 3:] = (
            np.array([[0.0, -Jw[2], Jw[1]], [Jw[2], 0.0, -Jw[0]], [-Jw[1], Jw[0], 0.0]])
            / J[:, None]
        )
        return A, self._B

    def attitude_gain(self, w: FloatArray) -> FloatArray:
        """Gain (3 x 6) on ``[e_R, w]``: the stabilising CARE solution of
        :meth:`attitude_sdc` from :attr:`solver`, warm-started (equal to the cold
        :func:`~cooplift.riccati.solve_care` one to its ``tol``, 1e-9 relative).
        The returned array is the solver's, overwritten by the next call."""
        A, B = self.attitude_sdc(w)
        _, K = self.solver.solve_with_gain(A, B, self._Qr, self._Rw, copy=False)
        self.riccati_solves += 1
        return K

    def payload_wrench(self, ep, ev, R, w, acc_ref, yaw=0.0):
        F = self._mL * (acc_ref + self._g * E3) - self._Kx[0] * ep - self._Kx[1] * ev
        if self._point:
            return F, np.zeros(3)
        c, s = math.cos(yaw), math.sin(yaw)
        Rd = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        E = Rd.T @ R - R.T @ Rd
        eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        M = -self.attitude_gain(w) @ np.concatenate([eR, w])
        return F, M

    def cable_forces(self, F, M, R, share):
        wb = R.T @ F if self._point else np.concatenate([R.T @ F, M])
        mub = allocate(self._P, wb, z=self._spread(R, share), G=self._G).reshape(self.n, 3)
        return mub @ R.T

    def vehicle_gains(self):
        return self._kp, self._kd
