"""Mixed SDRE-SMC (MiSS), Paper B's baseline from its reference [19] (models.md §7).

For each arm, the nominal SDRE gain plus a boundary-layer switching term on an
SDRE-designed integral sliding surface, with no auxiliary input::

    u = -R^-1 B' K(x) e + u_add - K_sigma sat(s / Phi)
    s = B+ [ e - e(0) - z ],   zdot = (A - B R^-1 B' K) e,   z(0) = 0

``K`` solves the nominal SDRE with ``(A(x, v0), B(x), Qhat, Rhat)``;
``B+ = (B'B)^-1 B' = [0, D]`` for an arm.  ``z`` is integrated with forward
Euler at the control period (the controller is called once per period, in
time order).  At ``t = 0`` the surface is zero, so there is no reaching phase.

The gains of [19] are not available; the defaults are models.md §7's [P] values
``K_sigma = diag(5, 5, 2)`` N m and ``Phi = 0.02``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from cooplift.controllers import _miss_kernels as MK
from cooplift.controllers.robust_sdre import ArmKernelLaw, ArmRiccati, Policy, _stack
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError
from cooplift.plants.arm import PlanarArm
from cooplift.plants.dual_arm import arm_major_index
from cooplift.protocols import FloatArray, KernelSpec, Reference

__all__ = ["MiSS"]

TermFunction = Callable[[float, FloatArray, Reference], FloatArray]


class MiSS(ArmKernelLaw):
    """Mixed SDRE-SMC tracking of one or more planar arms (models.md §7).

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

    _kernel = staticmethod(MK.miss_update)
    _slot = "cooplift.controllers._miss_kernels:miss_update"
    _c_comp = MK.C_COMP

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
        self._riccati = self.riccati = ArmRiccati(n, 6, 3, policy)
        self.policy = policy
        self.hold = RiccatiGainHold(riccati_hold_steps)
        cfg = np.zeros(MK.N_CFG)
        cfg[MK.C_PHI], cfg[MK.C_DT], cfg[MK.C_FULL] = self.phi, self.dt, 1.0
        self._cfg = cfg
        self._params = (
            self._am,
            _stack([a.kernel_params for a in self.arms]),
            _stack(self.Q),
            _stack(self.R),
            _stack(self.Rinv),
            ks,
            self.riccati.cols,
            cfg,
            (),
        )
        self.compensation = compensation
        z = np.zeros
        self._z = z((n, 6))
        self._e0 = z((n, 6))
        self._state = (
            *self.riccati.kernel_state(),
            self._z,
            self._e0,
            z((n, 6, 6)),
            z((n, 6, 3)),
            z((n, 3, 3)),
            z((n, 3, 3)),
            z((3, 3)),
            z((3, 3, 3)),
            z(6 * n),
            z((n, 6)),
            z(3),
            z((3, 6)),
            z((3, 6)),
            z(6),
            z(3 * n),
        )
        self._flat = z(6 * n + 1)
        f = self._flat
        self._diag = {
            "sliding_surface": f[0 : 3 * n],
            "u_switch": f[3 * n : 6 * n],
            "riccati_held": f[6 * n :],
        }

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def reset(self) -> None:
        """Restart the surface integrator and the warm starts."""
        self._z[:] = 0.0
        self._e0[:] = 0.0
        self.riccati.reset()

    def design(self, state: FloatArray) -> list[FloatArray]:
        """Nominal SDRE solutions per arm at ``state`` (positions first)."""
        p, st = self._params, self._state
        Ak, Bk = st[15], st[16]
        MK.miss_design(
            np.asarray(state, float), p[0], p[1], st[21], Ak, Bk, st[17], st[18], st[19], st[20]
        )
        return self._solve_held(Ak, Bk, p[2], p[3])

    def gains(self, state: FloatArray) -> list[FloatArray]:
        """Feedback gains ``R^-1 B' K`` (3x6) per arm."""
        P = self.design(state)
        B = self._state[16]
        return [self.Rinv[k] @ (B[k].T @ P[k]) for k in range(len(self.arms))]

    # ------------------------------------------------------------ compiled form
    def compiled(self, *, surface_diagnostics: bool = True) -> KernelSpec | None:
        """The slot :func:`~cooplift.controllers._miss_kernels.miss_update` on these records.

        ``surface_diagnostics=False`` logs ``riccati_held`` alone (the nominal
        SDRE's diagnostics).  Cold Riccati solves and the gain hold run in
        Python (:meth:`ArmRiccati.serve`).
        """
        params, diag = self._params, {k: v.size for k, v in self._diag.items()}
        if not surface_diagnostics:
            cfg = self._cfg.copy()
            cfg[MK.C_FULL] = 0.0
            params, diag = (*params[:7], cfg, params[8]), {"riccati_held": 1}
        return self._spec(params, diag)
