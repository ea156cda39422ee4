"""Mixed SDRE-SMC (MiSS), Paper B's baseline from its reference [19] (SPEC §7).

For each arm, the nominal SDRE gain plus a boundary-layer switching term on an
SDRE-designed integral sliding surface, with no auxiliary input::

    u = -R^-1 B' K(x) e + u_add - K_sigma sat(s / Phi)
    s = B+ [ e - e(0) - z ],   zdot = (A - B R^-1 B' K) e,   z(0) = 0

``K`` solves the nominal SDRE with ``(A(x, v0), B(x), Qhat, Rhat)``;
``B+ = (B'B)^-1 B' = [0, D]`` for an arm.  ``z`` is integrated with forward
Euler at the control period (the controller is called once per period, in
time order).  At ``t = 0`` the surface is zero, so there is no reaching phase.

The gains of [19] are not available; the defaults are SPEC §7's [P] values
``K_sigma = diag(5, 5, 2)`` N m and ``Phi = 0.02``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from cooplift.controllers.robust_sdre import ArmRiccati, Policy
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError
from cooplift.plants import _arm_kernels as K
from cooplift.plants.arm import PlanarArm
from cooplift.plants.dual_arm import arm_major_index
from cooplift.protocols import FloatArray, Reference

__all__ = ["MiSS"]

TermFunction = Callable[[float, FloatArray, Reference], FloatArray]


class MiSS:
    """Mixed SDRE-SMC tracking of one or more planar arms (SPEC §7).

    Parameters
    ----------
    arms
        Nominal arm models.
    Q, R
        Per-arm SDRE weights (Paper B: the same ``Qhat, Rhat`` as the proposed controller).
    k_sigma
        Switching gains per joint [N m] (3 numbers, the same for every arm).
    phi
        Boundary-layer width of ``sat(s / Phi)`` [N m s].
    compensation
        ``(t, x, ref) -> u_add``.
    dt
        Control period used to integrate the surface's ``z`` [s].
    policy
        ``"overall"`` or ``"independent"`` Riccati formulation (same gains).
    riccati_hold_steps
        Failed solves that may reuse the last gain.

    Notes
    -----
    ``diagnostics``: ``sliding_surface`` (3 per arm), ``u_switch`` and ``riccati_held``.
    """

    def __init__(
        self,
        arms: Sequence[PlanarArm],
        Q: Sequence,
        R: Sequence,
        *,
        k_sigma: Sequence[float] = (5.0, 5.0, 2.0),
        phi: float = 0.02,
        compensation: TermFunction | None = None,
        dt: float = 1e-3,
        policy: Policy = "overall",
        riccati_hold_steps: int = 0,
    ) -> None:
        self.arms = list(arms)
        n = len(self.arms)
        self._am = arm_major_index(n)
        if len(Q) != n or len(R) != n:
            raise ConfigError("controller.weights", f"one weight set per arm ({n})", len(Q))
        self.Q = [check_weight(f"controller.Q[{k}]", q, 6, definite=False) for k, q in enumerate(Q)]
        self.R = [check_weight(f"controller.R[{k}]", r, 3, definite=True) for k, r in enumerate(R)]
        self.Rinv = [np.linalg.inv(r) for r in self.R]
        ks = np.asarray(k_sigma, float)
        if ks.shape != (3,) or not np.all(np.isfinite(ks)) or np.any(ks < 0):
            raise ConfigError(
                "controller.k_sigma", "3 non-negative numbers (N m)", list(ks.ravel())
            )
        if not (np.isfinite(phi) and phi > 0):
            raise ConfigError("controller.phi", "a positive boundary-layer width", phi)
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError("controller.dt", "a positive control period (s)", dt)
        self.k_sigma = ks
        self.phi = float(phi)
        self.dt = float(dt)
        self.compensation = compensation
        self.riccati = ArmRiccati(n, 6, 3, policy)
        self.policy = policy
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self._A = [np.zeros((6, 6)) for _ in range(n)]
        self._B = [np.zeros((6, 3)) for _ in range(n)]
        self._ws = [K.workspace() for _ in range(n)]
        self._z = np.zeros((n, 6))
        self._e0: FloatArray | None = None
        self._P: list[FloatArray] | None = None
        self._diag = {
            "sliding_surface": np.zeros(3 * n),
            "u_switch": np.zeros(3 * n),
            "riccati_held": np.zeros(1),
        }

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def reset(self) -> None:
        """Restart the surface integrator and the warm starts."""
        self._z[:] = 0.0
        self._e0 = None
        self._P = None
        self.riccati.reset()

    def design(self, state: FloatArray) -> list[FloatArray]:
        """Nominal SDRE solutions per arm at ``state`` (positions first)."""
        state = state[self._am]
        for k, arm in enumerate(self.arms):
            ws = self._ws[k]
            K.sdc(arm._p, state[6 * k : 6 * k + 6], self._A[k], self._B[k], ws["D"], ws["Dinv"],
                  ws["C"], ws["dD"])  # fmt: skip
        self._P = self.hold.guard(
            lambda: [p.copy() for p in self.riccati.solve(self._A, self._B, self.Q, self.R)],
            self._P,
        )
        self._diag["riccati_held"][0] = self.hold.held
        return self._P

    def gains(self, state: FloatArray) -> list[FloatArray]:
        """Feedback gains ``R^-1 B' K`` (3x6) per arm."""
        P = self.design(state)
        return [self.Rinv[k] @ (self._B[k].T @ P[k]) for k in range(len(self.arms))]

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        P = self.design(state)
        n = len(self.arms)
        sa = state[self._am]  # arm-major; ``state`` (positions first) goes to u_add
        e = np.empty((n, 6))
        for k in range(n):
            e[k, 0:3] = sa[6 * k : 6 * k + 3] - reference.position[3 * k : 3 * k + 3]
            e[k, 3:6] = sa[6 * k + 3 : 6 * k + 6] - reference.velocity[3 * k : 3 * k + 3]
        if self._e0 is None:
            self._e0 = e.copy()
        u = np.empty(3 * n)
        d = self._diag
        for k in range(n):
            A, B = self._A[k], self._B[k]
            G = self.Rinv[k] @ (B.T @ P[k])
            u_opt = -(G @ e[k])
            w = e[k] - self._e0[k] - self._z[k]
            D = self._ws[k]["D"]  # D(q) of this step, left by K.sdc
            s = D @ w[3:6]
            u_sw = -self.k_sigma * np.clip(s / self.phi, -1.0, 1.0)
            u[3 * k : 3 * k + 3] = u_opt + u_sw
            d["sliding_surface"][3 * k : 3 * k + 3] = s
            d["u_switch"][3 * k : 3 * k + 3] = u_sw
            # z(t + dt) = z(t) + dt (A - B G) e
            self._z[k] += self.dt * ((A - B @ G) @ e[k])
        if self.compensation is not None:
            u += self.compensation(t, state, reference)
        return u
