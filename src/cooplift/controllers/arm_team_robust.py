"""Robust SDRE and MiSS for N URDF arms holding one object (models.md §5, §7, for ``arm_team``).

Both laws generalise Paper B's planar-arm controllers (:mod:`cooplift.controllers.robust_sdre`,
:mod:`cooplift.controllers.miss`) to the team design model of
:class:`~cooplift.controllers.arm_team.TeamDesignModel`: the arm-major joint state
``z = [q_1, qd_1, q_2, qd_2, ...]``, the SDC pair

    A(z) = [[0, I], [0, -Mbar^-1 (C + D_v)]],   B(z) = [[0], [Mbar^-1]]

and the compensation ``u_add = G + b_c + sum_k J_k^T w_k`` (gravity, Coulomb friction,
the minimum-effort shares of the object's wrench).  For this ``B``,
``B# = (B'B)^-1 B' = [0, Mbar]`` and ``I - B B# = blkdiag(I, 0)``: the unmatched
channel is the joint positions, one column per joint (the zero columns dropped as in
the planar case).

**Robust SDRE** (:class:`TeamRobustSDRE`, models.md §5).  At every step the Riccati
equation of the auxiliary system

    Bbar = [B, alpha (I - B B#)],   Qbar = H + a^2 M + c^2 Qhat,
    Rbar = diag(Rhat, (a^2 + b^2) I),   0 = K A + A'K - K Bbar Rbar^-1 Bbar' K + Qbar

is solved and ``u = -Rhat^-1 B' K e + u_add`` applied; ``u_hat = Omega e`` with
``Omega = -(a^2 + b^2)^-1 alpha (I - B B#)' K`` is logged.  The bounds come from
``dA = A(z, v) - A(z, v0)`` at the vertices ``v`` of the box of relative errors of the
links' masses, the links' inertias and the joints' friction
(:class:`~cooplift.plants.arm_team_uncertainty.TeamParameterErrors`):
``N_H = (B# dA)' Rhat (B# dA)``, ``N_M = alpha^-2 dA' dA``, their element-wise worst
case ``E`` over the vertices, and ``H = diag(row sums of E) + eps I``
(``bound="dominant"``, positive semi-definite and above every vertex's matrix) or the
literal ``E + eps I`` (``"elementwise"``).  Only ``A``'s rate block depends on the
parameters, so ``dA`` and both bounds act on the joint rates alone.  The vertices are
group-wise (every joint of a group at the same relative error), a heuristic as in
the planar case: ``dA`` is not affine in the parameters.  The object's inertia
in ``Mbar`` stays nominal (its mass is what the load-capacity search varies).

With zero uncertainty and ``eps = 0`` the bounds vanish and the design is the
nominal SDRE with ``Q = c^2 Qhat`` plus the cheap-to-ignore unmatched channel: its
gain tends to the nominal one as ``alpha^2 / (a^2 + b^2) -> 0`` (tested).

**MiSS** (:class:`TeamMiSS`, models.md §7): the nominal SDRE gain plus boundary-layer
switching on an SDRE-designed integral surface,

    u = -R^-1 B' K e + u_add - K_sigma sat(s / Phi),
    s = B# [e - e(0) - z],   zdot = (A - B R^-1 B' K) e,   z(0) = 0,

``z`` integrated by forward Euler at the control period.  ``s = Mbar w_rates`` is a
generalised momentum [N m s].  On an exact model with a resting reference,
``sdot = -K_sigma sat(s / Phi) + d`` for a matched torque disturbance ``d`` (up to
``Mbar``'s rate of change and the zero-order hold): the layer is reached at the rate
``K_sigma`` and inside it ``s`` decays with the time constant ``Phi / K_sigma``
(tested).

Both run on the Python loop (the compiled loop does not take them).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cooplift.controllers.arm_team import ObjectWrench, TeamDesignModel, _object_wrench
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError
from cooplift.plants import chain_kernels as CHAIN
from cooplift.plants.arm_team_uncertainty import TeamParameterErrors, scaled_team
from cooplift.protocols import FloatArray, Reference

__all__ = ["TeamMiSS", "TeamRobustSDRE"]


def _positive(name: str, v: float) -> float:
    v = float(v)
    if not (np.isfinite(v) and v > 0):
        raise ConfigError(f"controller.{name}", "a positive number", v)
    return v


def _per_joint(name: str, v, n: int) -> FloatArray:
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError(f"controller.{name}", f"a non-negative number or {n} of them", v)
    return arr


class _Riccati:
    """The step's Riccati solve under the gain hold (one block per arm if independent)."""

    def __init__(self, model: TeamDesignModel, n_inputs: int, blocks, hold_steps: int) -> None:
        from cooplift.riccati import WarmCARE

        n = model.team.n
        self.solver = WarmCARE(2 * n, n_inputs, blocks=blocks)
        self.hold = RiccatiGainHold(hold_steps)
        self.P: FloatArray | None = None

    def solve(self, A, B, Q, R) -> FloatArray:
        def run() -> FloatArray:
            P, _ = self.solver.solve_with_gain(A, B, Q, R)
            return np.array(P)

        self.P = self.hold.guard(run, self.P)
        return self.P

    def reset(self) -> None:
        self.solver.reset()
        self.P = None


class TeamRobustSDRE:
    """Robust SDRE of an arm team through the auxiliary system (see the module).

    Parameters
    ----------
    model
        The nominal design model (its policy chooses one Riccati equation for the team or
        one per arm).
    Qhat, Rhat
        Weights of the arm-major joint state (2n, positive semi-definite) and of the
        torques (n, positive definite).
    a, b, c, alpha
        Design parameters (Paper B: 15, 30, 5, 0.5).
    uncertainty
        Bounds of the relative parameter errors the design covers.
    vertices
        ``"all"`` group-wise vertices or ``"upper"`` (only ``gamma = gamma0``).
    bound
        ``"dominant"`` or ``"elementwise"`` (see the module).
    eps
        The ``eps I`` added to ``H`` and ``M`` (>= 0).
    object_wrench
        As :class:`~cooplift.controllers.arm_team.TeamSDRE`'s.
    riccati_hold_steps
        Failed solves that may reuse the last solution.
    theorem_every
        Evaluate the theorem's margin every this many steps (held in between).

    Notes
    -----
    ``diagnostics``: ``theorem_margin`` (smallest eigenvalue of
    ``c^2 Qhat - 2 (a^2 + b^2) Omega' Omega``, logged, not enforced: with no weight on
    the rates it cannot be positive), ``u_robust`` (``Omega e``, one per joint),
    ``H_trace``, ``M_trace`` and ``riccati_held``.
    """

    def __init__(
        self,
        model: TeamDesignModel,
        Qhat,
        Rhat,
        *,
        a: float = 15.0,
        b: float = 30.0,
        c: float = 5.0,
        alpha: float = 0.5,
        uncertainty: TeamParameterErrors | None = None,
        vertices: str = "all",
        bound: str = "dominant",
        eps: float = 1e-6,
        object_wrench: ObjectWrench | None = None,
        riccati_hold_steps: int = 0,
        theorem_every: int = 10,
    ) -> None:
        team = model.team
        n = team.n
        self.model = model
        self.Qhat = check_weight("controller.Qhat", Qhat, 2 * n, definite=False)
        self.Rhat = check_weight("controller.Rhat", Rhat, n, definite=True)
        self.Rhat_inv = np.linalg.inv(self.Rhat)
        self.a, self.b = _positive("a", a), _positive("b", b)
        self.c, self.alpha = _positive("c", c), _positive("alpha", alpha)
        self.ab2 = self.a**2 + self.b**2
        if bound not in ("dominant", "elementwise"):
            raise ConfigError("controller.bound", "'dominant' or 'elementwise'", bound)
        self.bound = bound
        if not (np.isfinite(eps) and eps >= 0):
            raise ConfigError("controller.eps", "a non-negative number", eps)
        self.eps = float(eps)
        if int(theorem_every) < 1:
            raise ConfigError("controller.theorem_every", "an integer >= 1", theorem_every)
        self.theorem_every = int(theorem_every)
        self.uncertainty = uncertainty or TeamParameterErrors()
        self.vertex_gammas = self.uncertainty.vertices(vertices)
        teams = [scaled_team(team, g) for g in self.vertex_gammas]
        self._vertex_data = [(t.body, t.fric[:, 0].copy()) for t in teams]
        am = model.to_arm_major
        # the unmatched channel alpha (I - B B#): one column per joint position
        E = np.zeros((2 * n, n))
        E[:n, :] = np.eye(n)
        self._E = alpha * E[am, :]
        self.Rbar = np.zeros((2 * n, 2 * n))
        self.Rbar[:n, :n] = self.Rhat
        self.Rbar[n:, n:] = self.ab2 * np.eye(n)
        blocks = None
        if model.policy == "independent":
            blocks = [(s, u + [n + j for j in u]) for s, u in model.blocks]
            self._mask = np.zeros((2 * n, 2 * n), dtype=bool)
            for s, _ in model.blocks:
                self._mask[np.ix_(s, s)] = True
        else:
            self._mask = np.ones((2 * n, 2 * n), dtype=bool)
        self.riccati = _Riccati(model, 2 * n, blocks, riccati_hold_steps)
        self.hold = self.riccati.hold
        self.object_wrench = object_wrench
        self._step = 0
        self._diag = {
            "theorem_margin": np.zeros(1),
            "u_robust": np.zeros(n),
            "H_trace": np.zeros(1),
            "M_trace": np.zeros(1),
            "riccati_held": np.zeros(1),
        }

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def reset(self) -> None:
        """Forget the warm start and the last solution."""
        self.riccati.reset()
        self._step = 0

    def bounds(self, x, terms=None) -> tuple[FloatArray, FloatArray]:
        """``(H, M)`` (2n, 2n, arm-major) at plant state ``x`` (see the module)."""
        t = self.model.terms(x) if terms is None else terms
        team = self.model.team
        n = team.n
        q, qd = self.model.joint_state(x)
        Mbar0, M0, C0 = (np.asarray(t[k], dtype=float) for k in ("Mbar", "M", "C"))
        obj_part = Mbar0 - M0
        A0 = np.linalg.solve(Mbar0, C0 + np.diag(team.fric[:, 0]))
        EH = np.zeros((n, n))
        EM = np.zeros((n, n))
        Mv, Cv = np.empty((n, n)), np.empty((n, n))
        for body, damping in self._vertex_data:
            CHAIN.crba(team.topo, body, q, Mv)
            CHAIN.coriolis_matrix(team.topo, body, q, qd, Cv)
            dA = A0 - np.linalg.solve(Mv + obj_part, Cv + np.diag(damping))  # rate block of dA
            BdA = Mbar0 @ dA
            np.maximum(EH, np.abs(BdA.T @ self.Rhat @ BdA), out=EH)
            np.maximum(EM, np.abs(dA.T @ dA) / self.alpha**2, out=EM)
        H = np.zeros((2 * n, 2 * n))
        M = np.zeros((2 * n, 2 * n))
        for big, E in ((H, EH), (M, EM)):
            big[n:, n:] = np.diag(E.sum(axis=1)) if self.bound == "dominant" else E
            big += self.eps * np.eye(2 * n)
        am = self.model.to_arm_major
        H, M = H[np.ix_(am, am)], M[np.ix_(am, am)]
        return np.where(self._mask, H, 0.0), np.where(self._mask, M, 0.0)

    def design(self, x, terms=None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(P, A, B)``: the auxiliary Riccati solution and the nominal SDC pair at ``x``."""
        t = self.model.terms(x) if terms is None else terms
        A, B = self.model.sdc(x, t)
        H, M = self.bounds(x, t)
        Qbar = H + self.a**2 * M + self.c**2 * self.Qhat
        P = self.riccati.solve(A, np.hstack([B, self._E]), Qbar, self.Rbar)
        self._diag["H_trace"][0] = np.trace(H)
        self._diag["M_trace"][0] = np.trace(M)
        self._diag["riccati_held"][0] = self.hold.held
        return P, A, B

    def gain(self, x, terms=None) -> FloatArray:
        """The applied gain ``Rhat^-1 B' K`` (n, 2n) in the arm-major joint state."""
        P, _, B = self.design(x, terms)
        return self.Rhat_inv @ (B.T @ P)

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        terms = self.model.terms(state)
        P, _, B = self.design(state, terms)
        q, qd = self.model.joint_state(state)
        e = np.concatenate([q - reference.position, qd - reference.velocity])
        e = e[self.model.to_arm_major]
        Omega = -(self._E.T @ P) / self.ab2
        self._diag["u_robust"][:] = Omega @ e
        if self._step % self.theorem_every == 0:
            S = self.c**2 * self.Qhat - 2.0 * self.ab2 * (Omega.T @ Omega)
            self._diag["theorem_margin"][0] = np.linalg.eigvalsh(0.5 * (S + S.T))[0]
        self._step += 1
        u = -self.Rhat_inv @ (B.T @ (P @ e))
        return u + self.model.compensation(
            terms, _object_wrench(self.object_wrench, t, state, reference, terms)
        )


class TeamMiSS:
    """Mixed SDRE-SMC of an arm team (models.md §7; see the module).

    Parameters
    ----------
    model
        The nominal design model (its policy chooses the Riccati equations).
    Q, R
        Weights of the arm-major joint state (2n) and of the torques (n).
    k_sigma
        Switching gains [N m], one number or one per joint.
    phi
        Boundary-layer width of ``sat(s / Phi)`` [N m s].
    dt
        Control period that integrates the surface's ``z`` [s].
    object_wrench
        As :class:`~cooplift.controllers.arm_team.TeamSDRE`'s.
    riccati_hold_steps
        Failed solves that may reuse the last solution.

    Notes
    -----
    ``diagnostics``: ``sliding_surface`` and ``u_switch`` (one per joint, in the
    plant's joint order) and ``riccati_held``.  The controller is called once per
    period, in time order; the first call fixes ``e(0)``.
    """

    def __init__(
        self,
        model: TeamDesignModel,
        Q,
        R,
        *,
        k_sigma=1.0,
        phi: float = 0.02,
        dt: float = 1e-3,
        object_wrench: ObjectWrench | None = None,
        riccati_hold_steps: int = 0,
    ) -> None:
        n = model.team.n
        self.model = model
        self.Q = check_weight("controller.Q", Q, 2 * n, definite=False)
        self.R = check_weight("controller.R", R, n, definite=True)
        self.Rinv = np.linalg.inv(self.R)
        self.k_sigma = _per_joint("k_sigma", k_sigma, n)
        self.phi = _positive("phi", phi)
        self.dt = _positive("dt", dt)
        blocks = model.blocks if model.policy == "independent" else None
        self.riccati = _Riccati(model, n, blocks, riccati_hold_steps)
        self.hold = self.riccati.hold
        self.object_wrench = object_wrench
        self._z = np.zeros(2 * n)
        self._e0: FloatArray | None = None
        self._diag = {
            "sliding_surface": np.zeros(n),
            "u_switch": np.zeros(n),
            "riccati_held": np.zeros(1),
        }

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def reset(self) -> None:
        """Restart the surface integrator and the warm start."""
        self._z[:] = 0.0
        self._e0 = None
        self.riccati.reset()

    def gain(self, x, terms=None) -> FloatArray:
        """The nominal SDRE gain ``R^-1 B' K`` (n, 2n) in the arm-major joint state."""
        A, B = self.model.sdc(x, terms)
        P = self.riccati.solve(A, B, self.Q, self.R)
        self._diag["riccati_held"][0] = self.hold.held
        return self.Rinv @ (B.T @ P)

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        model = self.model
        terms = model.terms(state)
        A, B = model.sdc(state, terms)
        P = self.riccati.solve(A, B, self.Q, self.R)
        self._diag["riccati_held"][0] = self.hold.held
        K = self.Rinv @ (B.T @ P)
        q, qd = model.joint_state(state)
        e = np.concatenate([q - reference.position, qd - reference.velocity])
        e = e[model.to_arm_major]
        if self._e0 is None:
            self._e0 = e.copy()
        # s = B# w = Mbar (rate part of w), w = e - e(0) - z (arm-major -> plant order)
        n = model.team.n
        w = np.empty(2 * n)
        w[model.to_arm_major] = e - self._e0 - self._z
        s = np.asarray(terms["Mbar"], dtype=float) @ w[n:]
        self._z += self.dt * ((A - B @ K) @ e)
        sw = self.k_sigma * np.clip(s / self.phi, -1.0, 1.0)
        self._diag["sliding_surface"][:] = s
        self._diag["u_switch"][:] = -sw
        u = -K @ e - sw
        return u + model.compensation(
            terms, _object_wrench(self.object_wrench, t, state, reference, terms)
        )
