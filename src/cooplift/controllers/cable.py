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
from cooplift.plants.cable_team import BODY, CableTeamParams
from cooplift.protocols import FloatArray, KernelSpec, Reference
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
    :func:`allocation_gain` of ``P`` and ``weights`` if already known;
    :func:`cooplift.controllers._cable_kernels.allocate`)."""
    if G is None:
        G = allocation_gain(P, weights)
    mu = np.empty(G.shape[0])
    zz = np.zeros(G.shape[0]) if z is None else np.ascontiguousarray(z, dtype=float)
    CABLE_LAW.allocate(
        np.ascontiguousarray(G, dtype=float),
        np.ascontiguousarray(P, dtype=float),
        np.ascontiguousarray(w, dtype=float),
        zz,
        z is not None,
        mu,
    )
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


#: The stage methods the cable kernel runs (``_cable_kernels.cable_update``): a subclass
#: that replaces one runs its Python stages (and no kernel).
_STAGES = (
    "update",
    "payload_wrench",
    "cable_forces",
    "vehicle_gains",
    "attitude_gain",
    "attitude_sdc",
)


class _CableTeamController:
    """The stages every cable controller shares (see the module docstring)."""

    name = "cable"
    _law = CABLE_LAW.LAW_GEOMETRIC
    _G: FloatArray  # the allocation gain (each law's weights)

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

    def vehicle_gains(self) -> tuple[FloatArray, FloatArray]:
        """Cable-end position and velocity gains (n,) [N/m], [N s/m]."""
        raise NotImplementedError

    def _uses_spread(self) -> bool:
        raise NotImplementedError

    def _law_records(self) -> dict:
        """The law's records of :func:`~cooplift.controllers._cable_kernels.cable_update`."""
        raise NotImplementedError

    # -- shared -------------------------------------------------------------
    def _force(self, ep, ev, acc_ref, kx: float, kv: float) -> FloatArray:
        F = np.empty(3)
        CABLE_LAW.payload_force(
            _vec(ep), _vec(ev), _vec(acc_ref), float(self._mL), float(self._g), kx, kv, F
        )
        return F

    def _attitude_error(self, R, yaw: float) -> FloatArray:
        eR = np.empty(3)
        CABLE_LAW.yaw_error(float(yaw), np.ascontiguousarray(R, dtype=float), eR)
        return eR

    def cable_forces(self, F, M, R, share) -> FloatArray:
        """Cable force vectors (n, 3), world
        (:func:`cooplift.controllers._cable_kernels.cable_forces`)."""
        mu = np.empty((self.n, 3))
        CABLE_LAW.cable_forces(
            _vec(F), _vec(M), np.ascontiguousarray(R, dtype=float), float(share), self._G,
            self._P, self._out, math.tan(self.gains.spread_angle),
            1.0 if self._uses_spread() else 0.0, 1.0 if self._point else 0.0, mu,
        )  # fmt: skip
        return mu

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def nominal_directions(self, R: FloatArray) -> FloatArray:
        """Unit cable directions (n, 3) (attachment to vehicle) the allocation asks for
        when the payload hangs still with attitude ``R``."""
        F = self._mL * self._g * E3
        mu = self.cable_forces(F, np.zeros(3), R, F[2] / self.n)
        return mu / np.linalg.norm(mu, axis=1)[:, None]

    def _records(self) -> dict:
        """The parameter records of :func:`~cooplift.controllers._cable_kernels.cable_update`."""
        g = self.gains
        kp, kd = self.vehicle_gains()
        z3 = np.zeros(3)
        rec = dict(
            law=int(self._law), m=self._m, I=self._I, kR=self._kR, kW=self._kW,
            gamma_inv=self._gamma_inv, r=self._r, L=self._L, kp=np.asarray(kp, float),
            kd=np.asarray(kd, float), grav=float(self._g), slack_margin=float(g.slack_margin),
            max_tilt=float(g.max_tilt), rest_height=float(g.rest_height),
            blend_height=float(g.blend_height), mL=float(self._mL), JL=self._JL,
            point=1.0 if self._point else 0.0, G=self._G, P=self._P, out=self._out,
            tan_spread=math.tan(g.spread_angle), use_spread=1.0 if self._uses_spread() else 0.0,
            kx=0.0, kv=0.0, kRL=z3, kWL=z3, Qr=np.zeros((6, 6)), Rw=np.eye(3),
        )  # fmt: skip
        rec.update(self._law_records())
        return rec

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not): a subclass that
        replaces a stage the kernel runs keeps its Python stages."""
        for verb in _STAGES:
            definer = next((c for c in type(self).__mro__ if verb in vars(c)), None)
            if definer is not None and definer.__module__ != __name__:
                return f"{definer.__qualname__} replaces {verb}(), which the cable kernel runs"
        return ""

    def compiled(self) -> KernelSpec | None:
        """The cable kernel (:func:`cooplift.controllers._cable_kernels.cable_update`),
        the one law of both controllers: :meth:`update` calls it too."""
        if self.compiled_reason():
            return None
        return KernelSpec(
            "controller",
            {"update": "cooplift.controllers._cable_kernels:cable_update"},
            params=self._records(),
            state=self._state(),
            diagnostics={"tension_ref": self.n, "load_share": 1},
            on_request=self._serve,
            finish=self._finish,
        )

    def _state(self) -> dict:
        z = np.zeros
        return dict(
            fs=z(1), ist=z(1, dtype=np.int64), A=z((6, 6)), B=z((6, 3)), Kg=z((3, 6)),
            mode=z(4, dtype=np.int64),
        )  # fmt: skip

    def _serve(self, code: int, t: float) -> None:
        raise AssertionError(f"the cable kernel asked for {code} (no Riccati solve)")

    def _finish(self) -> None:
        return

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        x = np.ascontiguousarray(state, dtype=float)
        n = self.n
        pr, vr, ar = (
            np.ascontiguousarray(v, dtype=float)
            for v in (reference.position, reference.velocity, reference.acceleration)
        )
        u = np.empty(4 * n)
        diag = np.empty(n + 1)
        if not self.compiled_reason():  # the kernel: the one definition of the law
            if self._args is None:
                spec = self.compiled()
                assert spec is not None
                self._args = spec.arguments("update")
            while True:
                req = CABLE_LAW.cable_update(float(t), x, pr, vr, ar, u, diag, *self._args)
                if req == 0:
                    break
                self._serve(int(req), float(t))
            self._finish()
        else:  # a subclass's own stages, between the kernel's
            self._python_stages(x, pr, vr, ar, u, diag)
        self._diag = {"tension_ref": diag[:n].copy(), "load_share": diag[n:].copy()}
        return u

    _args: tuple | None = None

    def _python_stages(self, x, pr, vr, ar, u, diag) -> None:
        n, g = self.n, self.gains
        o = BODY * n
        R = np.empty((3, 3))
        ep, ev = np.empty(3), np.empty(3)
        s = CABLE_LAW.payload_errors(x, pr, vr, g.rest_height, g.blend_height, R, ep, ev)
        F, M = self.payload_wrench(ep, ev, R, x[o + 10 : o + 13], ar[:3], pr[3])
        F = np.array([F[0], F[1], max(F[2], 0.0)])  # cables only pull
        mu = self.cable_forces(F, M, R, F[2] / n)
        kp, kd = self.vehicle_gains()
        ten = np.empty(n)
        CABLE_LAW.vehicle_commands(
            x, R, np.ascontiguousarray(mu), s, ar[:3].copy(), self._m, self._I, self._kR,
            self._kW, self._gamma_inv, self._r, self._L, np.asarray(kp, float),
            np.asarray(kd, float), self._g, g.slack_margin, g.max_tilt, u, ten,
        )  # fmt: skip
        diag[:n] = ten
        diag[n] = s


def _vec(v) -> FloatArray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(v, float), (3,)))


class GeometricCableController(_CableTeamController):
    """Baseline: Lee, Sreenath & Kumar (CDC 2013), cooplift's implementation (module doc)."""

    name = "geometric"
    _law = CABLE_LAW.LAW_GEOMETRIC

    def __init__(self, params: CableTeamParams, gains: CableGains = CableGains()) -> None:
        super().__init__(params, gains)
        self._G = allocation_gain(self._P)
        z = gains.damping
        wl, wr = gains.payload_bandwidth, gains.payload_attitude_bandwidth
        wq = gains.cable_bandwidth
        self._kx, self._kv = self._mL * wl**2, self._mL * 2 * z * wl
        self._kRL, self._kWL = self._JL * wr**2, self._JL * 2 * z * wr
        self._kp, self._kd = self._m * wq**2, self._m * 2 * z * wq

    def _uses_spread(self) -> bool:
        return bool(self._point)

    def _law_records(self) -> dict:
        return dict(kx=float(self._kx), kv=float(self._kv), kRL=self._kRL, kWL=self._kWL)

    def payload_wrench(self, ep, ev, R, w, acc_ref, yaw=0.0):
        F = self._force(ep, ev, acc_ref, float(self._kx), float(self._kv))
        M = np.zeros(3)
        if not self._point:
            eR = self._attitude_error(R, yaw)
            CABLE_LAW.geometric_moment(eR, _vec(w), self._JL, self._kRL, self._kWL, M)
        return F, M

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
    _law = CABLE_LAW.LAW_SDRE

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
        self._Kg = np.zeros((3, 6))
        self._mode = np.zeros(4, dtype=np.int64)

    def attitude_sdc(self, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The rotation's SDC form at body rate ``w`` (the states ``[e_R, w]``):
        ``A = [[0, I], [0, J^-1 [J w]x]]``, ``B = [0; J^-1]`` (``A`` is this
        controller's array, rewritten by the next call;
        :func:`cooplift.controllers._cable_kernels.attitude_sdc`)."""
        CABLE_LAW.attitude_sdc(_vec(w), self._JL, self._A)
        return self._A, self._B

    def attitude_gain(self, w: FloatArray) -> FloatArray:
        """Gain (3 x 6) on ``[e_R, w]``: the stabilising CARE solution of
        :meth:`attitude_sdc` from :attr:`solver`, warm-started (equal to the cold
        :func:`~cooplift.riccati.solve_care` one to its ``tol``, 1e-9 relative).
        The returned array is the solver's, overwritten by the next call."""
        A, _ = self.attitude_sdc(w)
        return self.attitude_gain_of(A)

    def payload_wrench(self, ep, ev, R, w, acc_ref, yaw=0.0):
        F = self._force(ep, ev, acc_ref, float(self._Kx[0]), float(self._Kx[1]))
        M = np.zeros(3)
        if not self._point:
            eR = self._attitude_error(R, yaw)
            K = np.ascontiguousarray(self.attitude_gain(w), dtype=float)
            CABLE_LAW.gain_moment(K, eR, _vec(w), M)
        return F, M

    def vehicle_gains(self):
        return self._kp, self._kd

    def _uses_spread(self) -> bool:
        return True

    def _law_records(self) -> dict:
        return dict(kx=float(self._Kx[0]), kv=float(self._Kx[1]), Qr=self._Qr, Rw=self._Rw)

    def _state(self) -> dict:
        if self._point:
            return super()._state()
        fs, ist, _ = self.solver.kernel_state()
        st = super()._state()
        st.update(fs=fs, ist=ist, A=self._A, B=self._B, Kg=self._Kg, mode=self._mode)
        return st

    def _serve(self, code: int, t: float) -> None:
        """The kernel's warm Riccati step was not accepted: the solver's whole step here
        (its cold path), the gain for the kernel to use in this control step."""
        K = self.attitude_gain_of(self._A)
        self._Kg[:] = K
        self._mode[0] = CABLE_LAW.MODE_GIVEN

    def attitude_gain_of(self, A: FloatArray) -> FloatArray:
        """The gain of :meth:`attitude_gain` for the SDC matrix ``A`` already built."""
        _, K = self.solver.solve_with_gain(A.copy(), self._B, self._Qr, self._Rw, copy=False)
        self.riccati_solves += 1
        return K

    def _finish(self) -> None:
        """The solves the kernel made, into the solver's statistics and the counter."""
        mode = self._mode
        st = self.solver.stats
        st.calls += int(mode[1])
        st.newton_iterations += int(mode[2])
        st.factorisations += int(mode[3])
        self.riccati_solves += int(mode[1])
        mode[1:] = 0
