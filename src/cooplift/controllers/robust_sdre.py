"""Robust SDRE via the auxiliary system (Paper B §2, models.md §5), for one or more planar arms.

For each arm with nominal SDC ``(A(x, v0), B(x))`` the controller solves, at
every control step, the algebraic Riccati equation of the *auxiliary system*::

    xdot = A x + Bbar u_total,   Bbar = [B, alpha (I - B B#)],   u_total = [u; u_hat]
    Qbar = H + a^2 M + c^2 Qhat,  Rbar = diag(Rhat, (a^2 + b^2) I)
    0 = K A + A' K - K Bbar Rbar^-1 Bbar' K + Qbar

and applies ``u = -Rhat^-1 B' K e + u_add``; the robust (virtual) input
``u_hat = -(a^2 + b^2)^-1 alpha (I - B B#)' K e = Omega e`` acts on the
unmatched channel and is only logged.  For an arm ``B = [0; D^-1]``, so
``B# = [0, D]`` and ``I - B B# = blkdiag(I3, 0)``: the three zero columns of
``alpha (I - B B#)`` add nothing to the Riccati equation and are dropped (the
auxiliary input has 3 rather than 6 entries per arm; the solution is the same).

Uncertainty bounds (Paper B eqs. 9-10), evaluated at every step in a compiled
kernel: ``Delta A = A(x, v) - A(x, v0)`` at each vertex ``v`` of the box of
relative parameter errors ``gamma_i in [0, gamma0_i]`` (the draw of Paper B is
one-sided, ``gamma = diag(rand(6)) gamma0``); with ``vertices="upper"`` only
the vertex ``gamma = gamma0`` is used.  For the matrices
``N_H(v) = (B# dA)' Rhat (B# dA)`` and ``N_M(v) = alpha^-2 dA' dA`` the
element-wise worst case ``E_ij = max_v |N_ij(v)|`` is taken; then

- ``bound="dominant"`` (default): ``H = diag(sum_j E_ij) + eps I``, which is
  positive semi-definite and >= every ``N(v)`` in the Loewner order (a
  symmetric matrix whose entries are bounded by ``E`` is dominated by the
  diagonal matrix of ``E``'s row sums);
- ``bound="elementwise"``: ``H = E + eps I`` (the literal reading of Paper B's eqs. 9-10; ``E`` is
  not guaranteed positive semi-definite).

Vertex evaluation is a heuristic: ``Delta A`` is not affine in the
parameters (``D^-1`` is not), so the vertices need not bound the interior.

The theorem's condition ``c^2 Qhat - 2 (a^2 + b^2) Omega' Omega > 0`` is
checked every step and its smallest eigenvalue logged (``theorem_margin``).
With Paper B's ``Qhat = q blkdiag(I3, 0)`` the velocity block of
``c^2 Qhat`` is zero, so the strict inequality cannot hold whenever ``Omega``
has a velocity component; the margin is logged as a diagnostic, not enforced.

Policies: ``"overall"`` solves one Riccati equation for the stacked model
(Paper B eqs. 34-35, block diagonal: the solver is given the blocks);
``"independent"`` solves one per arm.  Both give the same gains.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

import numpy as np

from cooplift.controllers import _robust_kernels as RB
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError, RiccatiError
from cooplift.plants import arm_kernels as ARM
from cooplift.plants.arm import PlanarArm
from cooplift.plants.dual_arm import arm_major_index
from cooplift.protocols import FloatArray, KernelSpec, Reference

__all__ = [
    "ArmRiccati",
    "Policy",
    "RobustSDRE",
    "uncertainty_bounds",
    "vertex_parameters",
    "vertex_record",
]

Policy = Literal["independent", "overall"]
TermFunction = Callable[[float, FloatArray, Reference], FloatArray]


# ----------------------------------------------------------------- uncertainty bounds
def vertex_parameters(
    arm: PlanarArm, gamma0: Sequence[float], *, vertices: str = "all"
) -> np.ndarray:
    """Packed parameter vectors of the uncertainty-box vertices, shape ``(n_vertices, N_PARAMS)``.

    Vertices of ``gamma_i in {0, gamma0_i}`` (lengths then masses); the nominal
    vertex and duplicates (``gamma0_i = 0``) are dropped.
    """
    g0 = np.asarray(gamma0, float)
    if g0.shape != (6,):
        raise ConfigError("uncertainty.gamma0", "6 numbers (l1, l2, l3, m1, m2, m3)", g0.shape)
    for i, v in enumerate(g0):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"uncertainty.gamma0[{i}]", "a non-negative finite number", float(v))
    if vertices not in ("all", "upper"):
        raise ConfigError("controller.vertices", "'all' or 'upper'", vertices)
    active = [i for i in range(6) if g0[i] > 0]
    combos = (
        [tuple(active)]
        if vertices == "upper"
        else [c for r in range(1, len(active) + 1) for c in itertools.combinations(active, r)]
    )
    if not active:
        return np.zeros((0, ARM.N_PARAMS))
    out = np.empty((len(combos), ARM.N_PARAMS))
    for j, c in enumerate(combos):
        g = np.zeros(6)
        g[list(c)] = g0[list(c)]
        out[j] = arm.params.scaled(1.0 + g[:3], 1.0 + g[3:]).packed
    return out


def vertex_record(pv: np.ndarray) -> np.ndarray:
    """The vertex parameters ``pv`` laid out for the bounds kernel (a flat float array).

    ``V_LANES`` (:mod:`~cooplift.controllers._robust_kernels`) entries of header,
    the first the number of vertices, then blocks of ``V_LANES`` vertices; in each
    block row ``i`` holds parameter ``i`` (``i <`` ``V_ROWS``) of the block's
    vertices side by side, so that the kernel reads one parameter of consecutive
    vertices from consecutive addresses.  The last block is filled up with copies
    of the last vertex (a repeated vertex leaves the element-wise maxima as they
    are).  ``pv``: the ``(n_vertices, N_PARAMS)`` rows of :func:`vertex_parameters`.
    """
    pv = np.asarray(pv, float)
    if pv.ndim != 2 or pv.shape[1] != ARM.N_PARAMS:
        raise ConfigError(
            "pv", f"an (n_vertices, {ARM.N_PARAMS}) array of packed parameters", pv.shape
        )
    nv, lanes, rows = pv.shape[0], RB.V_LANES, RB.V_ROWS
    nb = -(-nv // lanes)
    cols = np.empty((nb * lanes, rows))
    cols[:nv] = pv[:, :rows]
    if nv:
        cols[nv:] = pv[-1, :rows]
    out = np.zeros(lanes + nb * rows * lanes)
    out[0] = nv
    out[lanes:] = cols.reshape(nb, lanes, rows).transpose(0, 2, 1).ravel()
    return out


class _BoundsWork:
    def __init__(self) -> None:
        self.A0 = np.zeros((6, 6))
        self.B0 = np.zeros((6, 3))
        self.D = np.zeros((3, 3))
        self.Dinv = np.zeros((3, 3))
        self.C = np.zeros((3, 3))
        self.dD = np.zeros((3, 3, 3))
        self.E = np.zeros((2, 3, 3))
        self.W = np.zeros(RB.N_LANE_WORK)


def uncertainty_bounds(
    arm: PlanarArm,
    x,
    Rhat,
    alpha: float,
    gamma0: Sequence[float] | None = None,
    *,
    pv: np.ndarray | None = None,
    bound: str = "dominant",
    eps: float = 1e-6,
    vertices: str = "all",
) -> tuple[FloatArray, FloatArray]:
    """Uncertainty bounds ``(H, M)`` (6x6 each) of Paper B eqs. (9)-(10) at state ``x``.

    Parameters
    ----------
    arm
        Nominal arm model.
    x
        Arm state ``[q, qd]``.
    Rhat
        Input weight (3x3).
    alpha
        Scaling of the unmatched channel.
    gamma0
        Relative bounds of (l1, l2, l3, m1, m2, m3); or give ``pv`` directly.
    pv
        Vertex parameter vectors (:func:`vertex_parameters`), laid out for the
        kernel by :func:`vertex_record` at each call.
    bound
        ``"dominant"`` or ``"elementwise"`` (see the module docstring).
    eps
        The ``epsilon I`` added to both.
    """
    if pv is None:
        pv = vertex_parameters(arm, gamma0 if gamma0 is not None else [0.0] * 6, vertices=vertices)
    if bound not in ("dominant", "elementwise"):
        raise ConfigError("controller.bound", "'dominant' or 'elementwise'", bound)
    H = np.empty((6, 6))
    M = np.empty((6, 6))
    w = _BoundsWork()
    P = vertex_record(pv)
    RB.uncertainty_bounds(
        arm.kernel_params,
        P,
        np.asarray(x, float),
        np.asarray(Rhat, float),
        float(alpha),
        bound == "dominant",
        float(eps),
        H,
        M,
        w.A0,
        w.B0,
        w.D,
        w.Dinv,
        w.C,
        w.dD,
        w.E,
        w.W,
    )
    return H, M


# ----------------------------------------------------------------- block Riccati
class ArmRiccati:
    """One Riccati equation per arm, solved per arm or stacked with its blocks.

    Each arm ``k`` has ``n_x`` states and ``n_u`` inputs.  ``policy="overall"``
    assembles the block-diagonal stacked equation (inputs ordered by input
    group: first every arm's first ``n_first`` inputs, then the rest, as
    ``u_total = [u; u_hat]``) and gives :class:`~cooplift.riccati.WarmCARE`
    the blocks; ``"independent"`` keeps one solver per arm.

    ``solve(A, B, Q, R)`` takes lists of per-arm matrices and returns the
    per-arm solutions ``P_k`` (views into internal arrays, overwritten by the
    next call).
    """

    def __init__(
        self,
        n_arms: int,
        n_x: int,
        n_u: int,
        policy: Policy = "overall",
        *,
        n_first: int | None = None,
    ) -> None:
        from cooplift.riccati import WarmCARE

        if policy not in ("independent", "overall"):
            raise ConfigError("controller.policy", "'independent' or 'overall'", policy)
        self.policy = policy
        self.n_arms, self.n_x, self.n_u = n_arms, n_x, n_u
        nf = n_u if n_first is None else n_first
        cols: list[list[int]] = []  # the stacked solver's input columns per arm
        if policy == "independent":
            self.solvers = [
                WarmCARE(n_x, n_u, blocks=[(range(n_x), range(n_u))]) for _ in range(n_arms)
            ]
        else:
            # input index of arm k's j-th input in the stacked vector
            for k in range(n_arms):
                c = [k * nf + j for j in range(nf)]
                c += [n_arms * nf + k * (n_u - nf) + j for j in range(n_u - nf)]
                cols.append(c)
            N, Mn = n_arms * n_x, n_arms * n_u
            blocks = [(list(range(k * n_x, (k + 1) * n_x)), cols[k]) for k in range(n_arms)]
            self.solver = WarmCARE(N, Mn, blocks=blocks)

        # the warm step's kernel state (RB.arms_riccati), shared with the controller kernels
        self._solvers = [self.solver] if policy == "overall" else list(self.solvers)
        ks = [sv.kernel_state() for sv in self._solvers]
        ns = len(self._solvers)
        nxs, nus = (n_arms * n_x, n_arms * n_u) if policy == "overall" else (n_x, n_u)
        nb = 1 if policy == "overall" else n_arms
        z = np.zeros
        self.cols = np.array(
            cols if policy == "overall" else [list(range(n_u))] * n_arms, dtype=np.int64
        )
        self.given = z(ns, dtype=np.int64)
        self.Plast = z((n_arms, n_x, n_x))
        self.mode = z(RB.N_MODE, dtype=np.int64)
        self.held = z(1)
        self._istat = z((ns, 4), dtype=np.int64)
        self._fstat = z(ns)
        self._state = (
            tuple(k[0] for k in ks),
            tuple(k[1] for k in ks),
            tuple(k[2] for k in ks),
            z((nb, nxs, nxs)),
            z((nb, nxs, nus)),
            z((nb, nxs, nxs)),
            z((nb, nus, nus)),
            self.given,
            self.Plast,
            self.mode,
            self.held,
            self._istat,
            self._fstat,
        )

    def kernel_state(self) -> tuple:
        """``(fs, ist, Ps, SA, SB, SQ, SR, given, Plast, mode, held, istat, fstat)``.

        The state arguments of :func:`~cooplift.controllers._robust_kernels.arms_riccati`
        (``fs, ist, Ps`` tuples of the solvers' own warm-start arrays).
        """
        return self._state

    def reset(self) -> None:
        """Forget the warm starts and the last solution."""
        for sv in self._solvers:
            sv.reset()
        self.mode[:] = 0
        self.given[:] = 0
        self.held[0] = 0.0

    def serve(self, hold: RiccatiGainHold) -> None:
        """``on_request`` of the controller kernels: the cold path, then the hold policy.

        The kernel returned because solver ``mode[M_SOLVER]``'s warm step was
        not accepted: solve it here as :meth:`WarmCARE.solve_with_gain
        <cooplift.riccati.WarmCARE.solve_with_gain>` would.  On failure the
        last solution is held if ``hold`` allows (``mode[M_HOLD]``); otherwise
        the :class:`~cooplift.errors.RiccatiError` propagates.
        """
        if self.held[0] == 0.0:
            hold.on_success()  # the kernel solved the steps since the last request
        s = int(self.mode[RB.M_SOLVER])
        SA, SB, SQ, SR = self._state[3:7]
        try:
            self._solvers[s].cold_after_kernel(
                SA[s], SB[s], SQ[s], SR[s], int(self.mode[RB.M_CODE])
            )
        except RiccatiError as err:
            hold.on_failure(err, True if self.mode[RB.M_HAVE] else None)  # raises if no hold
            self.mode[RB.M_HOLD] = 1
            self.held[0] = float(hold.held)
            return
        self.given[s] = 1

    def flush(self, hold: RiccatiGainHold) -> None:
        """Add the kernel's warm-call counts to the solvers' ``stats``; sync ``hold``."""
        for s, sv in enumerate(self._solvers):
            row = self._istat[s]
            if row[RB.S_CALLS]:
                st = sv.stats
                st.calls += int(row[RB.S_CALLS])
                st.newton_iterations += int(row[RB.S_ITS])
                st.factorisations += int(row[RB.S_FACT])
                st.last_iterations = int(row[RB.S_LAST])
                st.last_residual = float(self._fstat[s])
                row[:] = 0
        if self.held[0] == 0.0 and self.mode[RB.M_HAVE]:
            hold.on_success()

    @property
    def solution(self) -> list[FloatArray] | None:
        """Copies of the last per-arm solutions (None before the first)."""
        return [p.copy() for p in self.Plast] if self.mode[RB.M_HAVE] else None

    @property
    def kernel_ready(self) -> bool:
        """False when ``solver``/``solvers`` were replaced (then :meth:`solve` calls them)."""
        now = [self.solver] if self.policy == "overall" else list(self.solvers)
        return len(now) == len(self._solvers) and all(a is b for a, b in zip(now, self._solvers))

    def solve(self, A, B, Q, R) -> list[FloatArray]:
        """Per-arm solutions ``P_k`` of per-arm data (views, overwritten by the next call)."""
        Ak, Bk, Qk, Rk = (np.ascontiguousarray(np.asarray(v, float)) for v in (A, B, Q, R))
        st = self._state
        if not self.kernel_ready:  # a replaced solver: its own solve_with_gain on the equations
            RB.arms_riccati_data(Ak, Bk, Qk, Rk, self.cols, *st[3:7])
            now = [self.solver] if self.policy == "overall" else list(self.solvers)
            nx = self.n_x
            for k in range(self.n_arms):
                s, o = (0, k * nx) if self.policy == "overall" else (k, 0)
                if k == 0 or self.policy != "overall":
                    P, _ = now[s].solve_with_gain(st[3][s], st[4][s], st[5][s], st[6][s])
                self.Plast[k] = P[o : o + nx, o : o + nx]
            return list(self.Plast)
        hold = self.mode[RB.M_HOLD]
        self.mode[RB.M_HOLD] = 0
        try:
            while RB.arms_riccati(Ak, Bk, Qk, Rk, self.cols, *st[3:7], *st[0:3], *st[7:]):
                s = int(self.mode[RB.M_SOLVER])
                self._solvers[s].cold_after_kernel(
                    st[3][s], st[4][s], st[5][s], st[6][s], int(self.mode[RB.M_CODE])
                )
                self.given[s] = 1
        finally:
            self.given[:] = 0
            self.mode[RB.M_HOLD] = hold
            self.flush(RiccatiGainHold())
        return list(self.Plast)


# ----------------------------------------------------------------- compensation
# ----------------------------------------------------------------- controller
class ArmKernelLaw:
    """What the several-arm laws (robust SDRE, MiSS) share around their kernel.

    A subclass sets ``_kernel`` (its controller slot, an ``@njit`` function), ``_slot``
    (its import path) and ``_c_comp`` (the index of the compensation flag in its
    ``cfg`` record), and builds ``_params`` (ending with the compensation's kernel
    arguments), ``_state`` (starting with :meth:`ArmRiccati.kernel_state`),
    ``_flat`` (the diagnostics) and ``_cfg``.  :meth:`update` calls the kernel,
    serving its Riccati requests (:meth:`ArmRiccati.serve`), as the compiled
    engine does through :meth:`compiled`.
    """

    _kernel: Callable
    _slot: str
    _c_comp: int
    arms: list[PlanarArm]
    hold: RiccatiGainHold
    riccati: Any  # the ArmRiccati, or a replacement with solve(A, B, Q, R)
    _riccati: ArmRiccati
    _cfg: FloatArray
    _params: tuple
    _state: tuple
    _flat: FloatArray
    _diag: dict[str, FloatArray]
    _compensation: TermFunction | None
    _comp_reason: str

    def design(self, state: FloatArray) -> list[FloatArray]:
        """The Riccati solutions per arm at ``state`` (solved in Python)."""
        raise NotImplementedError

    @property
    def P(self) -> list[FloatArray] | None:
        """Copies of the Riccati solutions per arm used at the latest step (None before)."""
        return self._riccati.solution

    @property
    def compensation(self) -> TermFunction | None:
        """``(t, x, ref) -> u_add``, added to the feedback (its kernel when it offers one)."""
        return self._compensation

    @compensation.setter
    def compensation(self, comp: TermFunction | None) -> None:
        self._compensation = comp
        args, why = kernel_compensation(comp, self.arms)
        self._cfg[self._c_comp] = float(comp is not None and not why)
        self._comp_reason = why
        self._params = (*self._params[:-1], args)

    def _solve_held(self, A, B, Q, R) -> list[FloatArray]:
        """``self.riccati.solve`` under the gain hold; the result becomes the kernel's ``Plast``."""
        rk = self._riccati
        P = self.hold.guard(lambda: [q.copy() for q in self.riccati.solve(A, B, Q, R)], rk.solution)
        rk.Plast[:] = P
        rk.mode[RB.M_HAVE] = 1
        rk.held[0] = self.hold.held
        self._diag["riccati_held"][0] = self.hold.held
        return P

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        x = np.asarray(state, float)
        if not self._kernel_riccati():  # a replaced solver: solved in Python, then held
            self.design(x)
            self._riccati.mode[RB.M_HOLD] = 1
        self._before_update()
        u = np.empty(3 * len(self.arms))
        while self._kernel(
            t,
            x,
            reference.position,
            reference.velocity,
            reference.acceleration,
            u,
            self._flat,
            *self._params,
            *self._state,
        ):
            self._riccati.serve(self.hold)
        self._riccati.flush(self.hold)
        if self.compensation is not None and self._cfg[self._c_comp] == 0.0:
            u += self.compensation(t, state, reference)
        return u

    def _before_update(self) -> None:
        pass

    def _kernel_riccati(self) -> bool:
        return self.riccati is self._riccati and self._riccati.kernel_ready

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if not self._kernel_riccati():
            return "its Riccati solver was replaced by a Python object"
        return self._comp_reason

    def _spec(self, params: tuple, diagnostics: Mapping[str, int]) -> KernelSpec | None:
        if self.compiled_reason():
            return None
        self._before_update()
        return KernelSpec(
            "controller",
            {"update": self._slot},
            params=params,
            state=self._state,
            diagnostics=diagnostics,
            on_request=lambda code, t: self._riccati.serve(self.hold),
            finish=lambda: self._riccati.flush(self.hold),
        )


class RobustSDRE(ArmKernelLaw):
    """Robust SDRE tracking of one or more planar arms (models.md §5).

    State packing: positions first, ``[q_1, .., q_n, qd_1, .., qd_n]`` (the
    plant's, Paper B eqs. 34-35; :func:`~cooplift.plants.dual_arm.arm_major_index`
    gives the per-arm blocks), inputs ``3k .. 3k+2``; the reference holds the
    joint positions, rates and accelerations of all arms, arm by arm.

    Parameters
    ----------
    arms
        Nominal arm models (the controller never sees the perturbed plant).
    Qhat, Rhat
        Per-arm subsidiary weights (6x6 positive semi-definite, 3x3 positive definite).
    a, b, c, alpha
        Design parameters (Paper B: 15, 30, 5, 0.5).
    gamma0
        Relative uncertainty bounds of (l1, l2, l3, m1, m2, m3) used for H and M.
    compensation
        ``(t, x, ref) -> u_add`` (all arms); e.g.
        :class:`~cooplift.controllers.compensation.DualArmCompensation`.
    policy
        ``"overall"`` or ``"independent"`` (same gains; see :class:`ArmRiccati`).
    vertices, bound, eps
        How H and M are computed (module docstring).
    riccati_hold_steps
        Failed solves that may reuse the last gain (:class:`RiccatiGainHold`).
    theorem_every
        Evaluate the theorem's margin every this many steps (held in between).

    Notes
    -----
    ``diagnostics`` (logged every step): ``theorem_margin`` (per arm, smallest
    eigenvalue of ``c^2 Qhat - 2 (a^2 + b^2) Omega' Omega``), ``u_robust``
    (the auxiliary input ``u_hat = Omega e``, 3 per arm), ``u_feedback`` (the
    optimal part ``-Rhat^-1 B' K e``), ``H_trace`` and ``M_trace`` per arm and
    ``riccati_held``.
    """

    _kernel = staticmethod(RB.robust_update)
    _slot = "cooplift.controllers._robust_kernels:robust_update"
    _c_comp = RB.C_COMP

    def __init__(
        self,
        arms: Sequence[PlanarArm],
        Qhat: Sequence,
        Rhat: Sequence,
        *,
        a: float = 15.0,
        b: float = 30.0,
        c: float = 5.0,
        alpha: float = 0.5,
        gamma0: Sequence[float] = (0.3, 0.1, 0.05, 0.5, 0.3, 0.2),
        compensation: TermFunction | None = None,
        policy: Policy = "overall",
        vertices: str = "all",
        bound: str = "dominant",
        eps: float = 1e-6,
        riccati_hold_steps: int = 0,
        theorem_every: int = 10,
    ) -> None:
        self.arms = list(arms)
        n = len(self.arms)
        self._am = arm_major_index(n)
        if theorem_every < 1:
            raise ConfigError("controller.theorem_every", "an integer >= 1", theorem_every)
        self.theorem_every = int(theorem_every)
        self._step = 0
        if len(Qhat) != n or len(Rhat) != n:
            raise ConfigError("controller.weights", f"one weight set per arm ({n})", len(Qhat))
        for name, v in (("a", a), ("b", b), ("c", c), ("alpha", alpha)):
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"controller.{name}", "a positive number", v)
        if bound not in ("dominant", "elementwise"):
            raise ConfigError("controller.bound", "'dominant' or 'elementwise'", bound)
        self.Qhat = [
            check_weight(f"controller.Qhat[{k}]", q, 6, definite=False) for k, q in enumerate(Qhat)
        ]
        self.Rhat = [
            check_weight(f"controller.Rhat[{k}]", r, 3, definite=True) for k, r in enumerate(Rhat)
        ]
        self.Rhat_inv = [np.linalg.inv(r) for r in self.Rhat]
        self.a, self.b, self.c, self.alpha = float(a), float(b), float(c), float(alpha)
        self.ab2 = self.a**2 + self.b**2
        self.pv = [vertex_parameters(arm, gamma0, vertices=vertices) for arm in self.arms]
        self._vrec = [vertex_record(pv) for pv in self.pv]  # what the kernel reads
        self.bound = bound
        self.eps = float(eps)
        self._riccati = self.riccati = ArmRiccati(n, 6, 6, policy, n_first=3)
        self.policy = policy
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self._w = [_BoundsWork() for _ in range(n)]
        self._H = [np.zeros((6, 6)) for _ in range(n)]
        self._M = [np.zeros((6, 6)) for _ in range(n)]
        self.check_theorem = True
        # the kernel's records (RB.robust_update): params, then state
        cfg = np.zeros(RB.N_CFG)
        cfg[RB.C_ALPHA], cfg[RB.C_AB2], cfg[RB.C_A2] = self.alpha, self.ab2, self.a**2
        cfg[RB.C_EPS], cfg[RB.C_DOMINANT] = self.eps, float(bound == "dominant")
        cfg[RB.C_EVERY] = self.theorem_every
        Rbar = np.zeros((n, 6, 6))
        for k in range(n):
            Rbar[k, 0:3, 0:3] = self.Rhat[k]
            Rbar[k, 3:6, 3:6] = self.ab2 * np.eye(3)
        self._cfg = cfg
        self._params = (
            self._am,
            _stack([a.kernel_params for a in self.arms]),
            _stack(self._vrec),
            _stack(self.Rhat),
            _stack(self.Rhat_inv),
            _stack([self.c**2 * q for q in self.Qhat]),
            Rbar,
            self.riccati.cols,
            cfg,
            (),
        )
        self.compensation = compensation
        z = np.zeros
        w = self._w[0]
        self._flat = z(9 * n + 1)
        self._state = (
            *self.riccati.kernel_state(),
            z(n),
            z((n, 6, 6)),
            z((n, 6, 6)),
            z((n, 6, 6)),
            z((n, 6, 6)),
            z((n, 6, 6)),
            z(6 * n),
            w.A0,
            w.B0,
            w.D,
            w.Dinv,
            w.C,
            w.dD,
            w.E,
            w.W,
            z(6),
            z(6),
            z(3),
            z((3, 6)),
            z((6, 6)),
            z(3 * n),
        )
        f = self._flat
        self._diag = {
            "theorem_margin": f[0:n],
            "u_robust": f[n : 4 * n],
            "u_feedback": f[4 * n : 7 * n],
            "H_trace": f[7 * n : 8 * n],
            "M_trace": f[8 * n : 9 * n],
            "riccati_held": f[9 * n :],
        }

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def bounds(self, k: int, xk: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(H, M)`` of arm ``k`` at its state ``xk`` (internal arrays)."""
        w = self._w[k]
        RB.uncertainty_bounds(
            self.arms[k].kernel_params,
            self._vrec[k],
            xk,
            self.Rhat[k],
            self.alpha,
            self.bound == "dominant",
            self.eps,
            self._H[k],
            self._M[k],
            w.A0,
            w.B0,
            w.D,
            w.Dinv,
            w.C,
            w.dD,
            w.E,
            w.W,
        )
        return self._H[k], self._M[k]

    def design(self, state: FloatArray) -> list[FloatArray]:
        """Solve the step's auxiliary Riccati equations at ``state``; return ``K_k`` per arm."""
        p, st = self._params, self._state
        Ak, Bk, Wq, Hk, Mk = st[14:19]
        RB.robust_design(
            np.asarray(state, float),
            p[0],
            p[1],
            p[2],
            p[3],
            p[5],
            p[8],
            Ak,
            Bk,
            Wq,
            Hk,
            Mk,
            *st[19:28],
        )
        P = self._solve_held(Ak, Bk, Wq, p[6])
        for k in range(len(self.arms)):
            self._diag["H_trace"][k] = np.trace(Hk[k])
            self._diag["M_trace"][k] = np.trace(Mk[k])
        return P

    def gains(self, state: FloatArray) -> list[FloatArray]:
        """Applied feedback gains ``Rhat^-1 B' K`` (3x6) per arm at ``state``."""
        P = self.design(state)
        B = self._state[15]
        return [self.Rhat_inv[k] @ (B[k][:, 0:3].T @ P[k]) for k in range(len(self.arms))]

    def _before_update(self) -> None:
        self._cfg[RB.C_THEOREM] = float(self.check_theorem)

    # ------------------------------------------------------------ compiled form
    def compiled(self) -> KernelSpec | None:
        """The slot :func:`~cooplift.controllers._robust_kernels.robust_update` on this
        controller's records; cold Riccati solves and the gain hold run in Python
        (:meth:`ArmRiccati.serve`)."""
        return self._spec(self._params, {k: v.size for k, v in self._diag.items()})


def _stack(arrays) -> np.ndarray:
    return np.ascontiguousarray(np.stack([np.asarray(a, float) for a in arrays]))


def kernel_compensation(compensation, arms) -> tuple[tuple, str]:
    """``(args, why)``: the compensation's kernel arguments (or a placeholder) and why not.

    ``args`` are the trailing arguments of
    :func:`~cooplift.controllers._compensation_kernels.dual_compensation`;
    ``why`` is empty when the controller kernel adds the term itself.
    """
    from cooplift.controllers.compensation import DualArmCompensation

    get = getattr(compensation, "kernel_args", None)
    args = get() if callable(get) else None
    if args is not None:
        return args, ""
    placeholder = DualArmCompensation(arms).kernel_args()
    assert placeholder is not None
    if compensation is None:
        return placeholder, ""
    why = getattr(compensation, "compiled_reason", None)
    why = why() if callable(why) else "a Python callable"
    return placeholder, f"its compensation offers no kernel ({why})"
