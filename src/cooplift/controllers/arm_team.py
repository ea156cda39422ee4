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

The formulas are compiled kernels (:mod:`cooplift.controllers._arm_team_kernels`) that
the Python methods call and the compiled engine composes: both engines run one law.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Literal

import numpy as np

from cooplift.controllers import _arm_team_kernels as TEAM_LAW
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError, RiccatiError, SimulationDiverged
from cooplift.plants.arm_team import ArmTeam
from cooplift.protocols import FloatArray, KernelSpec, Reference

__all__ = [
    "ComputedTorquePD",
    "TeamDesignModel",
    "TeamSDRE",
    "min_effort_shares",
    "serve_request",
]

Policy = Literal["independent", "team"]
#: ``(t, x, reference) -> F``: the wrench [N, N m] the arms must apply to the object at its
#: centre of mass, world axes.
ObjectWrench = Callable[[float, FloatArray, Reference], FloatArray]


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
    Js = [np.asarray(J, dtype=float) for J in jacobians]
    sizes = [J.shape[1] for J in Js]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    n, N = int(offsets[-1]), len(Js)
    Jall = np.zeros((6 * N, n))
    for k, J in enumerate(Js):
        Jall[6 * k : 6 * k + 6, offsets[k] : offsets[k + 1]] = J
    A = np.ascontiguousarray(transports, dtype=float).reshape(N, 6, 6)
    tau = np.concatenate([np.asarray(t, dtype=float) for t in taus])
    W = np.concatenate([np.asarray(w, dtype=float) for w in weights])
    out = np.empty((N, 6))
    if not TEAM_LAW.effort_shares(Jall, offsets, A, tau, W, np.asarray(F, dtype=float), out):
        raise SimulationDiverged("the wrench split is singular (an arm is singular)")
    return list(out)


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
        idx: list[int] = []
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
        fric_c = team.fric.copy()
        fric_c[:, 0] = 0.0  # viscous friction is in the SDC model; Coulomb in u_add
        policy_code = TEAM_LAW.POLICY_TEAM if policy == "team" else TEAM_LAW.POLICY_INDEPENDENT
        #: The model record of the kernels (:mod:`cooplift.controllers._arm_team_kernels`).
        self.kernel_params: tuple = (
            team.topo,
            team.body,
            np.ascontiguousarray(team.tips, dtype=np.int64),
            team.tipR,
            team.tipp,
            team.gp,
            team.obj_packed,
            team.gravity,
            fric_c,
            np.ascontiguousarray(team.offsets, dtype=np.int64),
            np.concatenate(self.effort_weights),
            self.to_arm_major,
            np.array([policy_code], dtype=np.int64),
            np.ascontiguousarray(team.fric[:, 0]),
        )

    def workspace(self) -> dict[str, FloatArray]:
        """Fresh arrays for the terms of the kernels (``team_terms``)."""
        n, N = self.team.n, self.team.n_arms
        z = np.zeros
        return {
            "M": z((n, n)),
            "Mbar": z((n, n)),
            "C": z((n, n)),
            "G": z(n),
            "bc": z(n),
            "Jall": z((6 * N, n)),
            "Aall": z((N, 6, 6)),
            "Mo": z((6, 6)),
            "F_bias": z(6),
            "T": z((6, n)),
            "shares": z((N, 6)),
        }

    def _terms_into(self, x, ws: dict[str, FloatArray]) -> None:
        p = self.kernel_params
        terms_kernel: Callable[..., bool] = TEAM_LAW.team_terms
        ok = terms_kernel(
            *p[:10],
            p[12],
            np.asarray(x, dtype=float),
            ws["M"],
            ws["Mbar"],
            ws["C"],
            ws["G"],
            ws["bc"],
            ws["Jall"],
            ws["Aall"],
            ws["Mo"],
            ws["F_bias"],
            ws["T"],
        )
        if not ok:
            raise SimulationDiverged("a tip Jacobian is not finite")

    def joint_state(self, x) -> tuple[FloatArray, FloatArray]:
        """``(q, qd)`` of a plant state."""
        n = self.team.n
        return np.asarray(x[:n], float), np.asarray(x[n + 7 : 2 * n + 7], float)

    def terms(self, x) -> dict[str, Any]:
        """``M, Mbar, C, G, b_c, J_k, A_k, Mo, F_bias`` at plant state ``x`` (object pose
        measured); ``J`` and ``A`` are lists of the arms' ``J_k`` (6, n_k) and ``A_k`` (6, 6)."""
        team = self.team
        ws = self.workspace()
        self._terms_into(x, ws)
        Js = [ws["Jall"][6 * k : 6 * k + 6, team.arm_slice(k)].copy() for k in range(team.n_arms)]
        out: dict[str, object] = {
            "M": ws["M"],
            "Mbar": ws["Mbar"],
            "C": ws["C"],
            "G": ws["G"],
            "bc": ws["bc"],
            "J": Js,
            "A": list(ws["Aall"]),
            "Mo": ws["Mo"],
            "F_bias": ws["F_bias"],
            "_ws": ws,
        }
        return out

    def sdc(self, x, terms=None) -> tuple[FloatArray, FloatArray]:
        """``(A, B)`` of the joint state in arm-major order (2n, 2n), (2n, n)."""
        t = self.terms(x) if terms is None else terms
        n = self.team.n
        A, B = np.empty((2 * n, 2 * n)), np.empty((2 * n, n))
        p = self.kernel_params
        if not TEAM_LAW.team_sdc(t["Mbar"], t["C"], p[13], self.to_arm_major, p[9], p[12], A, B):
            raise SimulationDiverged("the design model's Mbar is not positive definite")
        return A, B

    def _packed(self, terms) -> dict[str, FloatArray]:
        ws = terms.get("_ws")
        if ws is None:  # terms assembled by hand: pack them
            team = self.team
            ws = self.workspace()
            for k in range(team.n_arms):
                ws["Jall"][6 * k : 6 * k + 6, team.arm_slice(k)] = terms["J"][k]
                ws["Aall"][k] = terms["A"][k]
            ws["G"][:] = terms["G"]
            ws["bc"][:] = terms["bc"]
        return ws

    def shares(self, terms, F) -> list[FloatArray]:
        """Minimum-effort shares ``w_k`` of the object wrench ``F`` (see the module)."""
        ws = self._packed(terms)
        p = self.kernel_params
        out = np.empty((self.team.n_arms, 6))
        if not TEAM_LAW.effort_shares(
            ws["Jall"],
            p[9],
            ws["Aall"],
            np.asarray(terms["G"], float),
            p[10],
            np.asarray(F, dtype=float),
            out,
        ):
            raise SimulationDiverged("the wrench split is singular (an arm is singular)")
        return list(out)

    def compensation(self, terms, F) -> FloatArray:
        """``u_add = G + b_c + sum_k J_k^T w_k`` [N m]."""
        ws = self._packed(terms)
        p = self.kernel_params
        u = np.empty(self.team.n)
        if not TEAM_LAW.compensation(
            ws["Jall"],
            p[9],
            ws["Aall"],
            np.asarray(terms["G"], float),
            np.asarray(terms["bc"], float),
            p[10],
            np.asarray(F, float),
            np.empty((self.team.n_arms, 6)),
            u,
        ):
            raise SimulationDiverged("the wrench split is singular (an arm is singular)")
        return u


def _object_wrench(fn, t, state, reference, terms) -> FloatArray:
    """The wrench ``F`` of ``fn(t, state, reference)``, or the design model's ``F_bias``."""
    return terms["F_bias"] if fn is None else np.asarray(fn(t, state, reference), float)


def serve_request(k: Mapping[str, np.ndarray], solver, hold: RiccatiGainHold, Q, R) -> None:
    """A kernel's warm Riccati step was not accepted: the cold path and the hold policy.

    ``k`` holds the kernel's ``A``, ``B`` (the step's Riccati data), ``Pgiven``, ``Plast``,
    ``mode`` and ``held``; ``solver`` is the :class:`~cooplift.riccati.WarmCARE` whose
    kernel state the kernel runs on, ``Q``, ``R`` the step's weights.  The solution (or the
    held one) goes to ``Pgiven`` and ``mode[0]`` to ``MODE_GIVEN``, so the kernel runs the
    step again on it; a failure that may not be held re-raises.
    """
    if k["held"][0] == 0.0:
        hold.on_success()  # the kernel solved the steps since the last request
    last = k["Plast"].copy() if k["mode"][1] else None
    try:
        P, _ = solver.solve_with_gain(k["A"].copy(), k["B"].copy(), Q, R)
    except RiccatiError as err:
        k["Pgiven"][:] = hold.on_failure(err, last)  # re-raises when it may not hold
        k["held"][0] = float(hold.held)
    else:
        hold.on_success()
        k["Pgiven"][:] = P
        k["Plast"][:] = P
        k["held"][0] = 0.0
        k["mode"][1] = 1
    k["mode"][0] = TEAM_LAW.MODE_GIVEN


def _kernel_ready(x) -> FloatArray:
    arr = np.asarray(x, dtype=float)
    return arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)


class TeamSDRE:
    """SDRE tracking of the arms' joint references, with the object's wrench shared.

    ``u = -K(z) (z - z_d) + u_add``, ``K = R^-1 B' P`` from the SDC model of
    :class:`TeamDesignModel` (one Riccati equation for the team, or one per arm under
    the ``independent`` policy), warm-started (:class:`~cooplift.riccati.WarmCARE`).
    The law is :func:`~cooplift.controllers._arm_team_kernels.team_sdre_update`, which
    :meth:`update` calls and the compiled engine composes (:meth:`compiled`); a step
    whose warm Riccati solve is not accepted is solved cold in Python by both.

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
        A Python callable here keeps the controller on the Python loop.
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
        self.Rinv = np.linalg.inv(self.R)
        blocks = model.blocks if model.policy == "independent" else None
        self.solver = WarmCARE(2 * n, n, blocks=blocks)
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self.object_wrench = object_wrench
        self._K: FloatArray | None = None
        self._diag = {"riccati_held": np.zeros(1)}
        fs, ist, P = self.solver.kernel_state()
        z = np.zeros
        ws = model.workspace()
        self._k: dict[str, np.ndarray] = dict(
            Pgiven=z((2 * n, 2 * n)),
            Plast=z((2 * n, 2 * n)),
            mode=z(2, dtype=np.int64),
            held=z(1),
            A=z((2 * n, 2 * n)),
            B=z((2 * n, n)),
        )
        k = self._k
        self._state: tuple = (
            fs,
            ist,
            P,
            k["Pgiven"],
            k["Plast"],
            k["mode"],
            k["held"],
            k["A"],
            k["B"],
            ws["M"],
            ws["Mbar"],
            ws["C"],
            ws["G"],
            ws["bc"],
            ws["Jall"],
            ws["Aall"],
            ws["Mo"],
            ws["F_bias"],
            ws["T"],
            ws["shares"],
            z(2 * n),
            z(2 * n),
            z(n),
            z(n),
        )
        self._params: tuple = (*model.kernel_params, self.Q, self.R, self.Rinv)
        self._u = z(n)
        self._dg = z(1)

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def gain(self, x, terms=None) -> FloatArray:
        """``K(z)`` (n, 2n) in the arm-major joint state (an inspection: it advances the
        solver's warm start as a control step would)."""
        A, B = self.model.sdc(x, terms)

        def solve():
            return self.solver.gain(A, B, self.Q, self.R)

        self._K = self.hold.guard(solve, self._K)
        self._diag["riccati_held"][0] = self.hold.held
        return self._K

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        if self.object_wrench is not None:
            return self._update_with_wrench(t, state, reference)
        x = _kernel_ready(state)
        args = (
            _kernel_ready(reference.position),
            _kernel_ready(reference.velocity),
            _kernel_ready(reference.acceleration),
        )
        u, dg = self._u, self._dg
        while True:
            code = TEAM_LAW.team_sdre_update(t, x, *args, u, dg, *self._params, *self._state)
            if code == 0:
                break
            self._serve(int(code), t)
        self._diag["riccati_held"][0] = dg[0]
        return u.copy()

    def _update_with_wrench(self, t: float, state: FloatArray, reference: Reference):
        terms = self.model.terms(state)
        K = self.gain(state, terms)
        q, qd = self.model.joint_state(state)
        e = np.concatenate([q - reference.position, qd - reference.velocity])
        u = -K @ e[self.model.to_arm_major]
        F = _object_wrench(self.object_wrench, t, state, reference, terms)
        return u + self.model.compensation(terms, F)

    # ------------------------------------------------------------ compiled form
    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if self.object_wrench is not None:
            return "its object wrench is a Python callable"
        return ""

    def compiled(self) -> KernelSpec | None:
        """The team SDRE kernel (:func:`~cooplift.controllers._arm_team_kernels.team_sdre_update`)
        on this controller's own state (the Python :meth:`update` runs the same kernel)."""
        if self.compiled_reason():
            return None
        return KernelSpec(
            "controller",
            {"update": "cooplift.controllers._arm_team_kernels:team_sdre_update"},
            params=self._params,
            state=self._state,
            diagnostics={"riccati_held": 1},
            on_request=self._serve,
            finish=self._finish,
        )

    def _serve(self, code: int, t: float) -> None:
        serve_request(self._k, self.solver, self.hold, self.Q, self.R)

    def _finish(self) -> None:
        self._diag["riccati_held"][0] = self._k["held"][0]


class ComputedTorquePD:
    """Computed torque with PD: the baseline.

    ``u = Mbar (qdd_d - Kd (qd - qd_d) - Kp (q - q_d)) + (C + D_v) qd + u_add`` on the
    design model (``u_add`` as :class:`TeamSDRE`'s); the law is
    :func:`~cooplift.controllers._arm_team_kernels.computed_torque_update`, run by
    :meth:`update` and composed by the compiled engine.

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
        ws = model.workspace()
        self._params: tuple = (*model.kernel_params, self.kp, self.kd)
        self._state: tuple = (
            ws["M"],
            ws["Mbar"],
            ws["C"],
            ws["G"],
            ws["bc"],
            ws["Jall"],
            ws["Aall"],
            ws["Mo"],
            ws["F_bias"],
            ws["T"],
            ws["shares"],
            np.zeros(n),
            np.zeros(n),
        )
        self._u = np.zeros(n)
        self._dg = np.zeros(1)

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        if self.object_wrench is not None:
            terms = self.model.terms(state)
            q, qd = self.model.joint_state(state)
            v = reference.acceleration - self.kd * (qd - reference.velocity)
            v = v - self.kp * (q - reference.position)
            Mbar, C = np.asarray(terms["Mbar"]), np.asarray(terms["C"])
            u = Mbar @ v + (C + np.diag(self.model.team.fric[:, 0])) @ qd
            F = _object_wrench(self.object_wrench, t, state, reference, terms)
            return u + self.model.compensation(terms, F)
        TEAM_LAW.computed_torque_update(
            t,
            _kernel_ready(state),
            _kernel_ready(reference.position),
            _kernel_ready(reference.velocity),
            _kernel_ready(reference.acceleration),
            self._u,
            self._dg,
            *self._params,
            *self._state,
        )
        return self._u.copy()

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if self.object_wrench is not None:
            return "its object wrench is a Python callable"
        return ""

    def compiled(self) -> KernelSpec | None:
        """The computed-torque kernel
        (:func:`~cooplift.controllers._arm_team_kernels.computed_torque_update`)."""
        if self.compiled_reason():
            return None
        return KernelSpec(
            "controller",
            {"update": "cooplift.controllers._arm_team_kernels:computed_torque_update"},
            params=self._params,
            state=self._state,
        )
