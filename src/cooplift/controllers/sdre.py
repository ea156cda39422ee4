"""Nominal SDRE tracking control (SPEC §3) and the arm's compensation term.

At every control step the state-dependent coefficient form ``xdot = A(x) x +
B(x) u`` is evaluated at the measured state, the algebraic Riccati equation
``A'P + PA - P B R^-1 B' P + Q = 0`` is solved (warm-started) and::

    u = u_ff - R^-1 B' P(x) e + u_add,     e = x - x_d

where ``x_d = [reference.position, reference.velocity]``, ``u_add`` collects
what the SDC form cannot hold (gravity, the non-viscous friction, the object
force: SPEC §5 eqs. 32-33) and ``u_ff`` is an optional model feed-forward.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TypeVar

import numpy as np

from cooplift.errors import ConfigError, RiccatiError
from cooplift.protocols import FloatArray, Reference

__all__ = ["ArmCompensation", "RiccatiGainHold", "SDRETracking", "check_weight"]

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
        ``(t, x, reference) -> u_add``; added to the feedback (SPEC §5 eq. 33).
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
        A, B = self.sdc(state)
        P = self.riccati(A, B)
        xd = np.concatenate([reference.position, reference.velocity])
        e = state - xd
        u = -(self.Rinv @ (B.T @ (P @ e)))
        if self.compensation is not None:
            u = u + self.compensation(t, state, reference)
        if self.feedforward is not None:
            u = u + self.feedforward(t, state, reference)
        return u


class ArmCompensation:
    """The compensation ``u_add = G(q) + b_nv(qd) - J^T f_e`` of SPEC §5 (eq. 32).

    Evaluated with the controller's (nominal) model at the measured state.
    ``external_wrench`` (optional) gives the object wrench ``f_e`` on the end
    effector ``(f_x, f_y, m_z)`` [N, N, N m] as a function of
    ``(t, x, reference)``; a payload point mass is already part of the
    model's gravity.

    With ``feedforward=True`` it also adds ``D qdd_d + (C + diag b_v) qd_d``
    (SPEC §5 optional flag; off by default to stay faithful to the paper).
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
        self._bv = np.asarray(arm.params.viscous, float)

    def __call__(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        q, qd = state[:3], state[3:6]
        u = self.arm.gravity(q)
        if self.use_friction:
            u = u + self.arm.friction_nonviscous(qd)
        if self.external_wrench is not None:
            fe = self.external_wrench(t, state, reference)
            u = u - self.arm.jacobian(q).T @ fe
        if self.use_ff:
            D = self.arm.mass_matrix(q)
            C = self.arm.coriolis_matrix(q, qd)
            u = u + D @ reference.acceleration + (C + np.diag(self._bv)) @ reference.velocity
        return u
