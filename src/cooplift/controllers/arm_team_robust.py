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

Both laws are compiled kernels (:func:`~cooplift.controllers._arm_team_kernels.team_robust_update`,
:func:`~cooplift.controllers._arm_team_kernels.team_miss_update`) that :meth:`update` calls
and the compiled engine composes, so both engines run one law; a step whose warm
Riccati solve is not accepted is solved cold in Python
(:func:`~cooplift.controllers.arm_team.serve_request`) by both.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from cooplift.controllers import _arm_team_kernels as TEAM_LAW
from cooplift.controllers.arm_team import (
    ObjectWrench,
    TeamDesignModel,
    _kernel_ready,
    serve_request,
)
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError, SimulationDiverged
from cooplift.plants.arm_team_uncertainty import TeamParameterErrors, scaled_team
from cooplift.protocols import FloatArray, KernelSpec, Reference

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


class _TeamKernelLaw:
    """What the two laws share: the kernel call of :meth:`update`, its compiled form, the
    Python side of its Riccati requests and the Python object wrench."""

    _slot = ""
    model: TeamDesignModel
    object_wrench: ObjectWrench | None
    riccati: _Riccati
    _params: tuple
    _state: tuple
    _k: dict[str, np.ndarray]
    _flat: FloatArray
    _diag: dict[str, FloatArray]
    _ws: dict[str, FloatArray]
    _comp: FloatArray

    def _request_data(self) -> tuple:
        """``(Q, R)`` of the Python solve of a request."""
        raise NotImplementedError

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        x = _kernel_ready(state)
        kernel = getattr(TEAM_LAW, self._slot.rsplit(":", 1)[1])
        args = (
            _kernel_ready(reference.position),
            _kernel_ready(reference.velocity),
            _kernel_ready(reference.acceleration),
        )
        u = np.empty(self.model.team.n)
        while True:
            code = kernel(t, x, *args, u, self._flat, *self._params, *self._state)
            if code == 0:
                break
            self._serve(int(code), t)
        if self.object_wrench is not None:  # the same law, the user's wrench shared instead
            ws = self._ws
            F = np.asarray(self.object_wrench(t, state, reference), float)
            u += self.model.compensation({"_ws": ws, "G": ws["G"], "bc": ws["bc"]}, F)
            u -= self._comp
        return u

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if self.object_wrench is not None:
            return "its object wrench is a Python callable"
        return ""

    def compiled(self) -> KernelSpec | None:
        """The law's kernel on this controller's own state (:meth:`update` runs it too)."""
        if self.compiled_reason():
            return None
        return KernelSpec(
            "controller",
            {"update": self._slot},
            params=self._params,
            state=self._state,
            diagnostics={k: v.size for k, v in self._diag.items()},
            on_request=self._serve,
        )

    def _serve(self, code: int, t: float) -> None:
        serve_request(self._k, self.riccati.solver, self.riccati.hold, *self._request_data())

    def _reset_kernel(self) -> None:
        self.riccati.reset()
        self._k["mode"][:] = 0
        self._k["held"][:] = 0.0


class TeamRobustSDRE(_TeamKernelLaw):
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
        As :class:`~cooplift.controllers.arm_team.TeamSDRE`'s (a Python callable keeps the
        controller on the Python loop).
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

    _slot = "cooplift.controllers._arm_team_kernels:team_robust_update"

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
        nv = len(teams)
        vbody = np.zeros((nv, *team.body.shape))
        vdamp = np.zeros((nv, n))
        for v, tv in enumerate(teams):
            vbody[v], vdamp[v] = tv.body, tv.fric[:, 0]
        am = model.to_arm_major
        # the unmatched channel alpha (I - B B#): one column per joint position
        E = np.zeros((2 * n, n))
        E[:n, :] = np.eye(n)
        self._E = alpha * E[am, :]
        self.Rbar = np.zeros((2 * n, 2 * n))
        self.Rbar[:n, :n] = self.Rhat
        self.Rbar[n:, n:] = self.ab2 * np.eye(n)
        blocks = None
        mask = np.ones((2 * n, 2 * n))
        if model.policy == "independent":
            blocks = [(s, u + [n + j for j in u]) for s, u in model.blocks]
            mask[:] = 0.0
            for s, _ in model.blocks:
                mask[np.ix_(s, s)] = 1.0
        self.riccati = _Riccati(model, 2 * n, blocks, riccati_hold_steps)
        self.hold = self.riccati.hold
        self.object_wrench = object_wrench
        cfg = np.zeros(TEAM_LAW.N_RCFG)
        cfg[TEAM_LAW.RC_A2], cfg[TEAM_LAW.RC_AB2] = self.a**2, self.ab2
        cfg[TEAM_LAW.RC_ALPHA], cfg[TEAM_LAW.RC_EPS] = self.alpha, self.eps
        cfg[TEAM_LAW.RC_DOMINANT] = 1.0 if bound == "dominant" else 0.0
        cfg[TEAM_LAW.RC_EVERY] = self.theorem_every
        self._cfg = cfg
        self._Qc2 = self.c**2 * self.Qhat
        self._params = (
            *model.kernel_params,
            self._Qc2,
            self.Rhat,
            self.Rhat_inv,
            self.Rbar,
            self._E,
            vbody,
            vdamp,
            mask,
            cfg,
        )
        z = np.zeros
        fs, ist, P = self.riccati.solver.kernel_state()
        self._ws = ws = model.workspace()
        k = self._k = dict(
            Pgiven=z((2 * n, 2 * n)),
            Plast=z((2 * n, 2 * n)),
            mode=z(3, dtype=np.int64),
            held=z(1),
            A=z((2 * n, 2 * n)),
            Bsdc=z((2 * n, n)),
            B=z((2 * n, 2 * n)),  # Bbar, the data of a request's solve
            Qbar=z((2 * n, 2 * n)),
            H=z((2 * n, 2 * n)),
            Hm=z((2 * n, 2 * n)),
            store=z(3),
        )
        self._comp = z(n)
        self._state = (
            fs,
            ist,
            P,
            *(k[name] for name in ("Pgiven", "Plast", "mode", "held", "A", "Bsdc", "B")),
            *(k[name] for name in ("Qbar", "H", "Hm", "store")),
            *(ws[name] for name in ("M", "Mbar", "C", "G", "bc", "Jall", "Aall", "Mo")),
            *(ws[name] for name in ("F_bias", "T", "shares")),
            z(2 * n),
            z(2 * n),
            z(2 * n),
            z(n),
            self._comp,
            z((n, 2 * n)),
        )
        self._flat = f = z(n + 4)
        self._diag = {
            "theorem_margin": f[0:1],
            "u_robust": f[1 : n + 1],
            "H_trace": f[n + 1 : n + 2],
            "M_trace": f[n + 2 : n + 3],
            "riccati_held": f[n + 3 :],
        }

    def _request_data(self) -> tuple:
        return self._k["Qbar"], self.Rbar

    def reset(self) -> None:
        """Forget the warm start, the last solution and the step count."""
        self._reset_kernel()

    def bounds(self, x, terms=None) -> tuple[FloatArray, FloatArray]:
        """``(H, M)`` (2n, 2n, arm-major) at plant state ``x`` (see the module; the
        kernel :func:`~cooplift.controllers._arm_team_kernels.robust_bounds`)."""
        t = self.model.terms(x) if terms is None else terms
        p = self._params
        n2 = 2 * self.model.team.n
        H, M = np.empty((n2, n2)), np.empty((n2, n2))
        bounds_kernel: Callable[..., bool] = TEAM_LAW.robust_bounds
        if not bounds_kernel(
            p[0],
            p[1],
            _kernel_ready(x),
            *(np.asarray(t[k], dtype=float) for k in ("Mbar", "M", "C")),
            p[13],
            p[11],
            self.Rhat,
            *p[19:],
            H,
            M,
            np.zeros(3),
        ):
            raise SimulationDiverged("a vertex's design model is not positive definite")
        return H, M

    def design(self, x, terms=None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(P, A, B)``: the auxiliary Riccati solution and the nominal SDC pair at ``x``
        (an inspection: it advances the solver's warm start as a control step would)."""
        t = self.model.terms(x) if terms is None else terms
        A, B = self.model.sdc(x, t)
        H, M = self.bounds(x, t)
        Qbar = H + self.a**2 * M + self._Qc2
        P = self.riccati.solve(A, np.hstack([B, self._E]), Qbar, self.Rbar)
        self._diag["H_trace"][0] = np.trace(H)
        self._diag["M_trace"][0] = np.trace(M)
        self._diag["riccati_held"][0] = self.hold.held
        return P, A, B

    def gain(self, x, terms=None) -> FloatArray:
        """The applied gain ``Rhat^-1 B' K`` (n, 2n) in the arm-major joint state."""
        P, _, B = self.design(x, terms)
        return self.Rhat_inv @ (B.T @ P)


class TeamMiSS(_TeamKernelLaw):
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
        As :class:`~cooplift.controllers.arm_team.TeamSDRE`'s (a Python callable keeps the
        controller on the Python loop).
    riccati_hold_steps
        Failed solves that may reuse the last solution.

    Notes
    -----
    ``diagnostics``: ``sliding_surface`` and ``u_switch`` (one per joint, in the
    plant's joint order) and ``riccati_held``.  The controller is called once per
    period, in time order; the first call fixes ``e(0)``.
    """

    _slot = "cooplift.controllers._arm_team_kernels:team_miss_update"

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
        cfg = np.zeros(TEAM_LAW.N_MCFG)
        cfg[TEAM_LAW.MC_PHI], cfg[TEAM_LAW.MC_DT] = self.phi, self.dt
        self._params = (*model.kernel_params, self.Q, self.R, self.Rinv, self.k_sigma, cfg)
        z = np.zeros
        fs, ist, P = self.riccati.solver.kernel_state()
        self._ws = ws = model.workspace()
        k = self._k = dict(
            Pgiven=z((2 * n, 2 * n)),
            Plast=z((2 * n, 2 * n)),
            mode=z(3, dtype=np.int64),
            held=z(1),
            A=z((2 * n, 2 * n)),
            B=z((2 * n, n)),
        )
        self._z = z(2 * n)
        self._e0 = z(2 * n)
        self._comp = z(n)
        self._state = (
            fs,
            ist,
            P,
            *(k[name] for name in ("Pgiven", "Plast", "mode", "held", "A", "B")),
            *(ws[name] for name in ("M", "Mbar", "C", "G", "bc", "Jall", "Aall", "Mo")),
            *(ws[name] for name in ("F_bias", "T", "shares")),
            z(2 * n),
            z(2 * n),
            self._e0,
            self._z,
            z((n, 2 * n)),
            z((n, 2 * n)),
            z(2 * n),
            self._comp,
        )
        self._flat = f = z(2 * n + 1)
        self._diag = {
            "sliding_surface": f[0:n],
            "u_switch": f[n : 2 * n],
            "riccati_held": f[2 * n :],
        }

    def _request_data(self) -> tuple:
        return self.Q, self.R

    def reset(self) -> None:
        """Restart the surface integrator and the warm start."""
        self._z[:] = 0.0
        self._e0[:] = 0.0
        self._reset_kernel()

    def gain(self, x, terms=None) -> FloatArray:
        """The nominal SDRE gain ``R^-1 B' K`` (n, 2n) in the arm-major joint state (an
        inspection: it advances the solver's warm start as a control step would)."""
        A, B = self.model.sdc(x, terms)
        P = self.riccati.solve(A, B, self.Q, self.R)
        self._diag["riccati_held"][0] = self.hold.held
        return self.Rinv @ (B.T @ P)
