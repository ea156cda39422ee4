"""Controllers of N URDF arms holding one object: SDRE, computed torque + PD, wrench sharing.

The design model (:class:`TeamDesignModel`) is the nominal team seen in joint
space, ``z = [q_1, qd_1, q_2, qd_2, ...]`` (arm-major):

    Mbar(q) qdd + (C(q, qd) + D_v) qd + G(q) + b_c(qd) = u + sum_k J_k^T w_k

``M``, ``C`` (Christoffel, ``Mdot - 2C`` skew), ``G`` are the arms' own
(:mod:`cooplift.plants._chain_kernels`), ``D_v`` the URDF's viscous friction,
``b_c`` its smoothed Coulomb friction, ``w_k`` the wrench arm ``k`` applies to the
object at its grasp.  ``Mbar`` adds the object's inertia as the arms feel it through
the grasps, ``nu = A_k^-1 J_k qd_k`` (the object's twist from arm ``k``'s tip twist):

- policy ``"team"``: ``Mbar = M + T^T M_o T`` with ``T = [T_1 .. T_N] / N``,
  ``T_k = A_k^-1 J_k``: the object's twist is the arms' average, which couples the
  arms (off-diagonal blocks), and one Riccati equation holds the whole team;
- policy ``"independent"``: ``Mbar_k = M_k + T_k^T M_o T_k / N``: each arm carries
  ``1/N`` of the object's inertia alone, ``Mbar`` is block-diagonal and each arm has
  its own Riccati equation.

Both equal the chain's kinetic energy on the constraint manifold.

**SDC factorisation** (for each policy's ``Mbar``)::

    A(z) = [[0, I], [0, -Mbar^-1 (C + D_v)]],   B(z) = [[0], [Mbar^-1]]

with ``G``, ``b_c`` and the object's wrench share in the compensation
``u_add = G + b_c + sum_k J_k^T w_k``, as Paper B's arms (models.md §5 eqs. 30-33).  At
an equilibrium (``qd = 0``) ``A, B`` are the Jacobians of the gravity-compensated
dynamics, so the SDRE gain there is the LQR gain (tested).

**Wrench sharing** (:func:`min_effort_shares`): besides what ``Mbar`` holds, the
object needs the wrench ``F`` (about its centre of mass, world axes)
``F = M_o nudot_b + (0, w x I_w w) - (m g, 0)``, ``nudot_b`` its acceleration when
``qdd = 0`` (the arms' tips' bias accelerations, averaged), at the measured state; for one
arm, ``Mbar`` and ``F`` make the design model the arm with the object rigidly attached
(tested against Pinocchio).  The shares ``w_k`` minimise
``sum_k (tau_k + J_k^T w_k)^T W_k (tau_k + J_k^T w_k)`` subject to
``sum_k A_k^T w_k = F``, with ``tau_k = G_k`` and ``W_k = diag(1 / effort^2)``
(normalised effort: each joint's share of its own limit).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Literal

import numpy as np

from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError
from cooplift.plants import _chain_kernels as CK
from cooplift.plants import _team_kernels as TK
from cooplift.plants.arm_team import ArmTeam
from cooplift.protocols import FloatArray, Reference

__all__ = [
    "ComputedTorquePD",
    "TeamDesignModel",
    "TeamSDRE",
    "min_effort_shares",
]

Policy = Literal["independent", "team"]
#: ``(t, x, reference) -> F``: the wrench [N, N m] the arms must apply to the object at its
#: centre of mass, world axes.
ObjectWrench = Callable[[float, FloatArray, Reference], FloatArray]


def _transport(r) -> FloatArray:
    """``A = [[I, -[r]x], [0, I]]``: object twist -> twist of the point at ``r``."""
    A = np.eye(6)
    A[0, 4], A[0, 5] = r[2], -r[1]
    A[1, 3], A[1, 5] = -r[2], r[0]
    A[2, 3], A[2, 4] = r[1], -r[0]
    return A


def min_effort_shares(jacobians, transports, taus, weights, F) -> list[FloatArray]:
    """Minimum-effort split of an object wrench among N arms (spatial, redundant arms too).

    Minimises ``sum_k u_k^T W_k u_k`` with ``u_k = tau_k + J_k^T w_k`` subject to
    ``sum_k A_k^T w_k = F``.

    Parameters
    ----------
    jacobians
        ``J_k`` (6, n_k), tip Jacobians (``LOCAL_WORLD_ALIGNED``), full row rank.
    transports
        ``A_k`` (6, 6): object twist -> tip twist (``A_k^T`` carries a tip wrench to the
        object's centre of mass).
    taus
        ``tau_k`` (n_k), what each arm needs for itself (e.g. its gravity) [N m].
    weights
        ``W_k`` diagonals (n_k), e.g. ``1 / effort_limit^2``.
    F
        The wrench (6) the arms must apply to the object about its centre of mass.

    Returns
    -------
    list of ndarray
        ``w_k`` (6): the wrench arm ``k`` applies to the object at its tip [N, N m].
    """
    S, JWt = [], []
    for J, W, t in zip(jacobians, weights, taus):
        JW = J * np.asarray(W)[None, :]
        S.append(np.linalg.inv(JW @ J.T))
        JWt.append(JW @ t)
    Omega = sum(A.T @ s @ A for A, s in zip(transports, S))
    rhs = np.asarray(F, float) + sum(A.T @ s @ jt for A, s, jt in zip(transports, S, JWt))
    mu = -np.linalg.solve(Omega, rhs)
    return [-s @ (jt + A @ mu) for A, s, jt in zip(transports, S, JWt)]


class TeamDesignModel:
    """The controllers' nominal model of an :class:`~cooplift.plants.arm_team.ArmTeam`.

    Parameters
    ----------
    team
        The nominal team (arms, grasps, object, gravity, friction).
    policy
        ``"team"`` or ``"independent"`` (how ``Mbar`` holds the object, see the module).
    """

    def __init__(self, team: ArmTeam, policy: Policy = "team") -> None:
        if policy not in ("team", "independent"):
            raise ConfigError("controller.policy", "'team' or 'independent'", policy)
        self.team = team
        self.policy = policy
        n = team.n
        # arm-major order of the joint state z = [q_1, qd_1, q_2, qd_2, ...]
        idx = []
        for k in range(team.n_arms):
            s = team.arm_slice(k)
            idx += list(range(s.start, s.stop)) + [n + i for i in range(s.start, s.stop)]
        self.to_arm_major = np.array(idx, dtype=np.int64)
        self.blocks = [
            (
                list(range(2 * team.offsets[k], 2 * team.offsets[k + 1])),
                list(range(team.offsets[k], team.offsets[k + 1])),
            )
            for k in range(team.n_arms)
        ]
        self.effort_weights = [1.0 / np.asarray(a.effort_limit) ** 2 for a in team.arms]

    def joint_state(self, x) -> tuple[FloatArray, FloatArray]:
        """``(q, qd)`` of a plant state."""
        n = self.team.n
        return np.asarray(x[:n], float), np.asarray(x[n + 7 : 2 * n + 7], float)

    def terms(self, x) -> dict[str, Any]:
        """``M, Mbar, C, G, b_c, J_k, A_k`` at plant state ``x`` (object pose measured)."""
        team = self.team
        n, N = team.n, team.n_arms
        q, qd = self.joint_state(x)
        M = np.empty((n, n))
        CK.crba(team.topo, team.body, q, M)
        C = np.empty((n, n))
        CK.coriolis_matrix(team.topo, team.body, q, qd, C)
        G = np.empty(n)
        CK.rnea(team.topo, team.body, team.gravity, q, np.zeros(n), np.zeros(n), G)
        bc = np.empty(n)
        fric = team.fric.copy()
        fric[:, 0] = 0.0  # viscous friction is in the SDC model; Coulomb here
        TK.joint_friction(fric, qd, bc)
        R_o = team.unpack(x)["R_o"]
        Js, As = [], []
        J = np.empty((6, n))
        for k in range(N):
            CK.frame_jacobian(team.topo, team.body, q, team.tips[k], team.tipR[k], team.tipp[k], J)
            Js.append(J[:, team.arm_slice(k)].copy())
            As.append(_transport(R_o @ team.gp[k]))
        Iw = R_o @ team.obj.inertia_matrix @ R_o.T
        Mo = np.zeros((6, 6))
        Mo[:3, :3] = team.obj.mass * np.eye(3)
        Mo[3:, 3:] = Iw
        T = [np.linalg.solve(A, Jk) for A, Jk in zip(As, Js)]  # A_k^-1 J_k
        Mbar = M.copy()
        if self.policy == "team":
            Tall = np.hstack(T) / N
            Mbar += Tall.T @ Mo @ Tall
        else:
            for k in range(N):
                s = team.arm_slice(k)
                Mbar[s, s] += T[k].T @ Mo @ T[k] / N
        # the object's acceleration when qdd = 0 (the arms' average), from each tip's bias
        # acceleration: nudot = A_k^-1 (J_k qdd + Jdot_k qd - (w x (w x r_k), 0))
        w = np.asarray(x[2 * n + 10 :], float)
        bias = np.empty(6)
        nud = np.zeros(6)
        for k in range(N):
            CK.frame_bias_acceleration(
                team.topo, team.body, q, qd, team.tips[k], team.tipR[k], team.tipp[k], bias
            )
            r = R_o @ team.gp[k]
            bias[:3] -= np.cross(w, np.cross(w, r))
            nud += np.linalg.solve(As[k], bias) / N
        F = Mo @ nud
        F[:3] -= team.obj.mass * team.gravity
        F[3:] += np.cross(w, Iw @ w)
        return {"M": M, "Mbar": Mbar, "C": C, "G": G, "bc": bc, "J": Js, "A": As, "Mo": Mo,
                "F_bias": F}  # fmt: skip

    def sdc(self, x, terms=None) -> tuple[FloatArray, FloatArray]:
        """``(A, B)`` of the joint state in arm-major order (2n, 2n), (2n, n)."""
        t = self.terms(x) if terms is None else terms
        n = self.team.n
        Minv = np.linalg.inv(t["Mbar"])
        Minv = 0.5 * (Minv + Minv.T)
        A = np.zeros((2 * n, 2 * n))
        B = np.zeros((2 * n, n))
        A[:n, n:] = np.eye(n)
        A[n:, n:] = -Minv @ (t["C"] + np.diag(self.team.fric[:, 0]))
        B[n:, :] = Minv
        am = self.to_arm_major
        return A[np.ix_(am, am)], B[am, :]

    def shares(self, terms, F) -> list[FloatArray]:
        """Minimum-effort shares ``w_k`` of the object wrench ``F`` (see the module)."""
        team = self.team
        taus = [terms["G"][team.arm_slice(k)] for k in range(team.n_arms)]
        return min_effort_shares(terms["J"], terms["A"], taus, self.effort_weights, F)

    def compensation(self, terms, F) -> FloatArray:
        """``u_add = G + b_c + sum_k J_k^T w_k`` [N m]."""
        u = terms["G"] + terms["bc"]
        for k, w in enumerate(self.shares(terms, F)):
            u[self.team.arm_slice(k)] += terms["J"][k].T @ w
        return u


def _object_wrench(fn, t, state, reference, terms) -> FloatArray:
    return terms["F_bias"] if fn is None else np.asarray(fn(t, state, reference), float)


class TeamSDRE:
    """SDRE tracking of the arms' joint references, with the object's wrench shared.

    ``u = -K(z) (z - z_d) + u_add``, ``K = R^-1 B' P`` from the SDC model of
    :class:`TeamDesignModel` (one Riccati equation for the team, or one per arm under
    the ``independent`` policy), warm-started (:class:`~cooplift.riccati.WarmCARE`).

    Parameters
    ----------
    model
        The design model.
    Q, R
        Weights of the arm-major joint state (2n) and of the torques (n).
    object_wrench
        ``(t, x, reference) -> F``, the wrench the arms apply to the object besides what
        ``Mbar`` holds; default the measured-state bias ``F_bias`` of
        :meth:`TeamDesignModel.terms` (weight, gyroscopic and velocity-product terms).
    riccati_hold_steps
        Failed solves that may reuse the last gain (:class:`RiccatiGainHold`).
    """

    def __init__(
        self,
        model: TeamDesignModel,
        Q,
        R,
        *,
        object_wrench: ObjectWrench | None = None,
        riccati_hold_steps: int = 0,
    ) -> None:
        from cooplift.riccati import WarmCARE

        n = model.team.n
        self.model = model
        self.Q = check_weight("controller.Q", Q, 2 * n, definite=False)
        self.R = check_weight("controller.R", R, n, definite=True)
        blocks = model.blocks if model.policy == "independent" else None
        self.solver = WarmCARE(2 * n, n, blocks=blocks)
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self.object_wrench = object_wrench
        self._K: FloatArray | None = None
        self._diag = {"riccati_held": np.zeros(1)}

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def gain(self, x, terms=None) -> FloatArray:
        """``K(z)`` (n, 2n) in the arm-major joint state."""
        A, B = self.model.sdc(x, terms)

        def solve():
            return self.solver.gain(A, B, self.Q, self.R)

        self._K = self.hold.guard(solve, self._K)
        self._diag["riccati_held"][0] = self.hold.held
        return self._K

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        terms = self.model.terms(state)
        K = self.gain(state, terms)
        q, qd = self.model.joint_state(state)
        e = np.concatenate([q - reference.position, qd - reference.velocity])
        u = -K @ e[self.model.to_arm_major]
        return u + self.model.compensation(
            terms, _object_wrench(self.object_wrench, t, state, reference, terms)
        )


class ComputedTorquePD:
    """Computed torque with PD: the baseline.

    ``u = Mbar (qdd_d - Kd (qd - qd_d) - Kp (q - q_d)) + (C + D_v) qd + u_add`` on the
    design model (``u_add`` as :class:`TeamSDRE`'s).

    Parameters
    ----------
    model
        The design model.
    kp, kd
        Position [1/s^2] and rate [1/s] gains, scalars or one per joint.
    object_wrench
        As :class:`TeamSDRE`'s.
    """

    def __init__(self, model: TeamDesignModel, kp, kd, *, object_wrench=None) -> None:
        n = model.team.n
        self.model = model
        self.kp = np.broadcast_to(np.asarray(kp, float), (n,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, float), (n,)).copy()
        if not (np.all(self.kp > 0) and np.all(self.kd > 0)):
            raise ConfigError("controller.kp", "positive gains", kp)
        self.object_wrench = object_wrench
        self._diag: dict[str, FloatArray] = {}

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        terms = self.model.terms(state)
        q, qd = self.model.joint_state(state)
        v = reference.acceleration - self.kd * (qd - reference.velocity)
        v = v - self.kp * (q - reference.position)
        u = terms["Mbar"] @ v + (terms["C"] + np.diag(self.model.team.fric[:, 0])) @ qd
        return u + self.model.compensation(
            terms, _object_wrench(self.object_wrench, t, state, reference, terms)
        )
