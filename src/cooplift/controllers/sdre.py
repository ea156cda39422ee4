"""Nominal SDRE tracking control (models.md §3) and the arm's compensation term.

At every control step the state-dependent coefficient form ``xdot = A(x) x +
B(x) u`` is evaluated at the measured state, the algebraic Riccati equation
``A'P + PA - P B R^-1 B' P + Q = 0`` is solved (warm-started) and::

    u = u_ff - R^-1 B' P(x) e + u_add,     e = x - x_d

where ``x_d = [reference.position, reference.velocity]``, ``u_add`` collects
what the SDC form cannot hold (gravity, the non-viscous friction, the object
force: models.md §5 eqs. 32-33) and ``u_ff`` is an optional model feed-forward.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TypeVar

import numpy as np

from cooplift.controllers import _sdre_kernels as SK
from cooplift.errors import ConfigError, RiccatiError
from cooplift.protocols import FloatArray, KernelSpec, Reference

__all__ = ["ArmCompensation", "ArmSDC", "RiccatiGainHold", "SDRETracking", "check_weight"]

T = TypeVar("T")
SDCFunction = Callable[[FloatArray], tuple[FloatArray, FloatArray]]
TermFunction = Callable[[float, FloatArray, Reference], FloatArray]


def check_weight(name: str, W, n: int, *, definite: bool) -> FloatArray:
    """Validate a weight matrix: shape ``(n, n)``, finite, symmetric, (semi)definite.

    Raises :class:`ConfigError` naming ``name`` and what was expected.
    """
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = np.diag(W)
    if W.shape != (n, n):
        raise ConfigError(name, f"a {n}x{n} matrix (or {n} diagonal entries)", W.shape)
    if not np.all(np.isfinite(W)):
        raise ConfigError(name, "finite entries", "NaN or inf")
    if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise ConfigError(name, "a symmetric matrix", "an asymmetric one")
    W = 0.5 * (W + W.T)
    eig = np.linalg.eigvalsh(W)
    scale = max(1.0, float(np.abs(eig).max()))
    if definite and eig.min() <= 1e-14 * scale:
        raise ConfigError(
            name, "a positive definite matrix", f"smallest eigenvalue {eig.min():.3g}"
        )
    if not definite and eig.min() < -1e-12 * scale:
        raise ConfigError(
            name, "a positive semi-definite matrix", f"smallest eigenvalue {eig.min():.3g}"
        )
    return W


class RiccatiGainHold:
    """Fallback policy when a Riccati solve fails inside a loop.

    The last good solution is reused for at most ``max_hold`` consecutive
    control steps; on the next failure the :class:`RiccatiError` propagates
    (and the simulation stops with ``ExitStatus.RICCATI_FAILURE``).
    ``max_hold = 0`` (default) stops at the first failure.
    """

    def __init__(self, max_hold: int = 0) -> None:
        if max_hold < 0:
            raise ConfigError("riccati_hold_steps", "an integer >= 0", max_hold)
        self.max_hold = int(max_hold)
        self.held = 0
        self.failures = 0

    def on_failure(self, err: RiccatiError, last: T | None) -> T:
        self.failures += 1
        if last is None or self.held >= self.max_hold:
            raise err
        self.held += 1
        return last

    def on_success(self) -> None:
        self.held = 0

    def guard(self, solve: Callable[[], T], last: T | None) -> T:
        """Run ``solve()``; on a :class:`RiccatiError` return ``last`` if the policy allows.

        The one place where a controller's Riccati solve meets the fallback:
        success resets the hold count, a failure reuses ``last`` (the last good
        solution) for at most ``max_hold`` consecutive steps, then re-raises.
        """
        try:
            value = solve()
        except RiccatiError as err:
            return self.on_failure(err, last)
        self.on_success()
        return value


class SDRETracking:
    """SDRE tracking controller for a plant given in SDC form.

    Parameters
    ----------
    sdc
        ``x -> (A, B)``, the state-dependent coefficients at the measured state.
    Q, R
        State and input weights (``Q`` positive semi-definite, ``R`` positive
        definite), constant.
    compensation
        ``(t, x, reference) -> u_add``; added to the feedback (models.md §5 eq. 33).
    feedforward
        ``(t, x, reference) -> u_ff``; added too (optional).
    blocks
        Block structure of ``(A, B, Q, R)`` for the Riccati solver:
        a sequence of ``(state_indices, input_indices)``.
    riccati_hold_steps
        How many consecutive failed Riccati solves may reuse the last good
        solution before the run stops (see :class:`RiccatiGainHold`).

    Notes
    -----
    ``diagnostics`` exposes the Riccati iterations and the fallback count of
    the latest step, for the simulation log.
    """

    def __init__(
        self,
        sdc: SDCFunction,
        Q,
        R,
        *,
        compensation: TermFunction | None = None,
        feedforward: TermFunction | None = None,
        blocks: Sequence[tuple[Sequence[int], Sequence[int]]] | None = None,
        riccati_hold_steps: int = 0,
        n_states: int | None = None,
        n_inputs: int | None = None,
    ) -> None:
        from cooplift.riccati import WarmCARE

        Q = np.asarray(Q, float)
        n = n_states if n_states is not None else (Q.shape[0] if Q.ndim == 2 else Q.size)
        self.Q = check_weight("Q", Q, n, definite=False)
        R = np.asarray(R, float)
        m = n_inputs if n_inputs is not None else (R.shape[0] if R.ndim == 2 else R.size)
        self.R = check_weight("R", R, m, definite=True)
        self.Rinv = np.linalg.inv(self.R)
        self.sdc = sdc
        self.compensation = compensation
        self.feedforward = feedforward
        self.solver = WarmCARE(n, m, blocks=blocks)
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self._P: FloatArray | None = None
        self._diag = {"riccati_held": np.zeros(1)}
        self.n, self.m = n, m
        self._xs = np.zeros(n)
        self._tmp = np.zeros(m)
        self._k: dict[str, np.ndarray] | None = None  # the arm kernel's state (compiled())
        self._spec: KernelSpec | None = None  # the kernel record update() runs

    @property
    def P(self) -> FloatArray | None:
        """The latest Riccati solution (None before the first step)."""
        return self._P

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def riccati(self, A: FloatArray, B: FloatArray) -> FloatArray:
        """Solve the step's Riccati equation, applying the hold policy on failure."""
        self._P = self.hold.guard(lambda: self.solver.solve(A, B, self.Q, self.R), self._P)
        self._diag["riccati_held"][0] = self.hold.held
        return self._P

    def gain(self, x: FloatArray) -> FloatArray:
        """Feedback gain ``R^-1 B(x)' P(x)`` at state ``x``."""
        A, B = self.sdc(x)
        P = self.riccati(A, B)
        return self.Rinv @ (B.T @ P)

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        """The step's command; an arm law (:meth:`compiled_reason` empty) runs its kernel.

        The kernel (:func:`cooplift.controllers._sdre_kernels.arm_sdre_update`) is the one
        the compiled engine runs, on the same state, so the two engines share one law;
        a general SDC model is evaluated piece by piece here.
        """
        if not self.compiled_reason():
            return self._update_kernel(t, state, reference)
        A, B = self.sdc(state)
        P = self.riccati(A, B)
        xd = np.concatenate([reference.position, reference.velocity])
        e = state - xd
        u = np.empty(self.m)
        SK.sdre_feedback(P, B, self.Rinv, e, self._xs, self._tmp, u)
        if self.compensation is not None:
            u = u + self.compensation(t, state, reference)
        if self.feedforward is not None:
            u = u + self.feedforward(t, state, reference)
        return u

    def _update_kernel(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        """:meth:`update` through the arm kernel, serving its requests as the engine does."""
        spec = self._spec if self._spec is not None else self.compiled()
        assert spec is not None
        self._spec = spec
        f = np.ascontiguousarray
        x = f(state, dtype=float)
        q_r, qd_r = f(reference.position, dtype=float), f(reference.velocity, dtype=float)
        qdd_r = f(reference.acceleration, dtype=float)
        u, diag = np.empty(self.m), np.zeros(1)
        t = float(t)
        while True:
            code = SK.arm_sdre_update(t, x, q_r, qd_r, qdd_r, u, diag, *spec.params, *spec.state)
            if code == 0:
                break
            self._serve(code, t)
        assert self._k is not None
        if self._k["held"][0] == 0.0:
            self.hold.on_success()  # the kernel's warm step succeeded
        self._finish()
        return u

    # ------------------------------------------------------------ compiled form
    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        if not isinstance(self.sdc, ArmSDC):
            return "its SDC model is a Python callable, not an ArmSDC"
        comp = self.compensation
        if not isinstance(comp, ArmCompensation) or comp.external_wrench is not None:
            return "its compensation is not an ArmCompensation without external wrench"
        if comp.arm is not self.sdc.arm:
            return "its compensation and SDC model use different arm models"
        if self.feedforward is not None:
            return "its feed-forward is a Python callable"
        from cooplift.riccati import WarmCARE

        solver = type(self.solver)
        if not issubclass(solver, WarmCARE):
            return "its Riccati solver is not a WarmCARE (the kernel runs WarmCARE's step)"
        if (
            solver.solve is not WarmCARE.solve
            or solver.solve_with_gain is not WarmCARE.solve_with_gain
        ):
            return "its Riccati solver overrides WarmCARE's solve (the kernel would bypass it)"
        return ""

    def compiled(self) -> KernelSpec | None:
        """The arm SDRE kernel (:func:`cooplift.controllers._sdre_kernels.arm_sdre_update`).

        Offered when the SDC model is an :class:`ArmSDC` and the compensation an
        :class:`ArmCompensation` of the same arm (no Python callables in the
        law).  The kernel runs the warm Riccati step on this controller's own
        solver state; when the warm step is not accepted it asks Python, which
        runs the solver's cold path and the gain-hold policy (:meth:`_serve`).
        """
        if self.compiled_reason():
            return None
        comp = self.compensation
        assert isinstance(comp, ArmCompensation) and isinstance(self.sdc, ArmSDC)
        fs, ist, P = self.solver.kernel_state()
        n, m = self.n, self.m
        z = np.zeros
        if self._k is None:  # one state for the life of the controller, whichever engine steps
            self._k = dict(
                Pgiven=z((n, n)),
                Plast=z((n, n)),
                mode=np.zeros(2, dtype=np.int64),
                held=z(1),
                A=z((n, n)),
                B=z((n, m)),
            )
        k = self._k
        ws = comp.workspace
        flags = np.zeros(2)
        flags[SK.FLAG_FRICTION] = float(comp.use_friction)
        flags[SK.FLAG_FEEDFORWARD] = float(comp.use_ff)
        return KernelSpec(
            "controller",
            {"update": "cooplift.controllers._sdre_kernels:arm_sdre_update"},
            params=(self.sdc.arm.kernel_params, self.Q, self.R, self.Rinv, flags),
            state=(
                fs,
                ist,
                P,
                k["Pgiven"],
                k["Plast"],
                k["mode"],
                k["held"],
                k["A"],
                k["B"],
                ws["D"],
                ws["Dinv"],
                ws["C"],
                ws["dD"],
                z(n),
                z(n),
                z(m),
                z(m),
            ),
            diagnostics={"riccati_held": 1},
            on_request=self._serve,
            finish=self._finish,
        )

    def _serve(self, code: int, t: float) -> None:
        """The kernel could not accept the warm Riccati step: solve here (cold path, hold)."""
        k = self._k
        assert k is not None
        if k["held"][0] == 0.0:
            self.hold.on_success()  # the kernel solved the steps since the last request
        last = k["Plast"].copy() if k["mode"][1] else None
        try:
            P, _ = self.solver.solve_with_gain(k["A"].copy(), k["B"].copy(), self.Q, self.R)
        except RiccatiError as err:
            k["Pgiven"][:] = self.hold.on_failure(err, last)  # re-raises when it may not hold
            k["held"][0] = float(self.hold.held)
        else:
            self.hold.on_success()
            k["Pgiven"][:] = P
            k["Plast"][:] = P
            k["held"][0] = 0.0
            k["mode"][1] = 1
        k["mode"][0] = SK.MODE_GIVEN

    def _finish(self) -> None:
        k = self._k
        assert k is not None
        self._P = k["Plast"].copy() if k["mode"][1] else None
        self._diag["riccati_held"][0] = k["held"][0]


class ArmSDC:
    """The SDC model ``x -> (A(x), B(x))`` of a planar arm (Paper B eq. 30), as a callable.

    Passing it (rather than a lambda) to :class:`SDRETracking` lets the
    controller offer its compiled kernel.
    """

    def __init__(self, arm) -> None:
        self.arm = arm

    def __call__(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.arm.sdc(x[:3], x[3:])


class ArmCompensation:
    """The compensation ``u_add = G(q) + b_nv(qd) - J^T f_e`` of models.md §5 (eq. 32).

    Evaluated with the controller's (nominal) model at the measured state.
    ``external_wrench`` (optional) gives the object wrench ``f_e`` on the end
    effector ``(f_x, f_y, m_z)`` [N, N, N m] as a function of
    ``(t, x, reference)``; a payload point mass is already part of the
    model's gravity.

    With ``feedforward=True`` it also adds ``D qdd_d + (C + diag b_v) qd_d``
    (models.md §5 optional flag; off by default to stay faithful to the paper).
    """

    def __init__(
        self,
        arm,
        *,
        external_wrench: TermFunction | None = None,
        feedforward: bool = False,
        friction: bool = True,
    ) -> None:
        self.arm = arm
        self.external_wrench = external_wrench
        self.use_ff = feedforward
        self.use_friction = friction
        self._flags = np.zeros(2)
        self._flags[SK.FLAG_FRICTION] = float(friction)
        self._flags[SK.FLAG_FEEDFORWARD] = float(feedforward)
        self._tmp = np.zeros(3)
        from cooplift.plants.arm_kernels import workspace

        self._ws = workspace()

    @property
    def workspace(self) -> dict[str, FloatArray]:
        return self._ws

    def __call__(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        u = np.empty(3)
        ws = self._ws
        SK.arm_compensation(
            self.arm.kernel_params,
            np.asarray(state, float),
            reference.velocity,
            reference.acceleration,
            self._flags,
            ws["D"],
            ws["C"],
            ws["dD"],
            self._tmp,
            u,
        )
        if self.external_wrench is not None:
            fe = self.external_wrench(t, state, reference)
            u = u - self.arm.jacobian(state[:3]).T @ fe
        return u
