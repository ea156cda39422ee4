"""Robust optimal sliding-mode control (ROSMC, Paper A; models.md §4).

Each subsystem of the SDRE cascade (:mod:`cooplift.controllers.quad_sdre`)
gets an SDRE-designed integral sliding surface

    s(t) = G [ e(t) - e(0) - int_0^t (A(x) - B K(x)) e dtau ],   K = R^-1 B' P(x),

with ``G = B^+`` (so ``G B = I``, models.md §4 default).  ``s(0) = 0``: there is no
reaching phase, and on ``s = 0`` the error obeys the nominal optimal dynamics
``de/dt = (A - B K) e`` whatever the matched disturbance.  The input is

    u = u_ff - K e - (G B)^-1 [ k_s s + eta sat(s / Phi) ],

``sat`` per component (boundary layer ``Phi`` instead of ``sgn``), with
``eta = disturbance_bound + eta_0``.  Inside the layer the switching term is
linear, ``(k_s + eta/Phi) s``; since ``ds/dt = -(k_s + eta/Phi) s + G d`` there,
``s`` settles at ``G d / (k_s + eta/Phi)`` and the term cancels a slowly
varying matched disturbance ``d``.

The integral is accumulated with the control period (rectangle rule, the
same sample the law uses), so the surface is exactly the discrete-time
counterpart of the one above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cooplift.controllers import _rosmc_kernels as SMK
from cooplift.controllers.quad_sdre import CascadedSDRELaw, EulerModel, SDREWeights
from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray

__all__ = [
    "IntegralSlidingSurface",
    "ROSMCLaw",
    "SlidingParams",
    "cascade_modes",
    "chattering_index",
    "min_damping",
]


@dataclass(frozen=True)
class SlidingParams:
    """Switching-term parameters of one subsystem (models.md §4 defaults, [P])."""

    k_s: float = 2.0
    """Proportional reaching gain [1/s]."""
    eta0: float = 0.1
    """Margin of the switching gain above the disturbance bound [units of G d]."""
    disturbance_bound: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Assumed bound on ``|G d|`` per channel [units of G d]; ``eta = bound + eta0``."""
    boundary_layer: float = 0.05
    """Half-width ``Phi`` of the boundary layer [units of s]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.k_s) and self.k_s >= 0):
            raise ConfigError("controller.sliding.k_s", "a non-negative gain", self.k_s)
        if not (math.isfinite(self.eta0) and self.eta0 >= 0):
            raise ConfigError("controller.sliding.eta0", "a non-negative gain", self.eta0)
        if not (math.isfinite(self.boundary_layer) and self.boundary_layer > 0):
            raise ConfigError(
                "controller.sliding.boundary_layer", "a positive width", self.boundary_layer
            )
        if len(self.disturbance_bound) != 3 or min(self.disturbance_bound) < 0:
            raise ConfigError(
                "controller.sliding.disturbance_bound",
                "three non-negative numbers",
                self.disturbance_bound,
            )

    @property
    def eta(self) -> FloatArray:
        """Switching gain per channel."""
        return np.asarray(self.disturbance_bound, dtype=float) + self.eta0


class IntegralSlidingSurface:
    """The SDRE-designed integral surface of one subsystem (discrete accumulation).

    Its memory (layout ``S_*`` of :mod:`cooplift.controllers._rosmc_kernels`) is
    ``memory``; :func:`~cooplift.controllers._rosmc_kernels.sliding_input` is the law.
    """

    def __init__(self, params: SlidingParams) -> None:
        self.params = params
        self.memory = np.zeros(SMK.SURF_SIZE)
        self.s = np.zeros(3)
        self.switching = np.zeros(3)
        self._work = (np.zeros(6), np.zeros(3), np.zeros((3, 3)))

    def _field(self, at: int, size: int) -> FloatArray | None:
        return self.memory[at : at + size].copy() if self.memory[SMK.S_STARTED] else None

    @property
    def e0(self) -> FloatArray | None:
        """The error at the first step (None before it)."""
        return self._field(SMK.S_E0, 6)

    @property
    def integral(self) -> FloatArray | None:
        """The accumulated ``int (A - B K) e`` (None before the first step)."""
        return self._field(SMK.S_INTEGRAL, 6)

    def input(
        self, t: float, e: FloatArray, A: FloatArray, B: FloatArray, K: FloatArray
    ) -> FloatArray:
        """Switching input ``-(G B)^-1 [k_s s + eta sat(s/Phi)]`` at time ``t``."""
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        G = np.linalg.pinv(B)
        p = self.params
        SMK.sliding_input(
            self.memory,
            0,
            float(t),
            f(e),
            f(A - B @ K),
            f(G),
            f(G @ B),
            p.k_s,
            f(p.eta),
            p.boundary_layer,
            self.s,
            self.switching,
            *self._work,
        )
        return self.switching.copy()


class ROSMCLaw(CascadedSDRELaw):
    """SDRE cascade plus integral sliding mode on both subsystems.

    Parameters
    ----------
    model, weights
        As :class:`~cooplift.controllers.quad_sdre.CascadedSDRELaw`.
    translational, rotational
        Switching parameters of the position (units of m/s for ``s``, m/s^2 for
        ``eta``) and attitude (N m s for ``s``, N m for ``eta``) subsystems.

    The surfaces live in the law's ``memory`` (the kernel
    :func:`cooplift.controllers._quad_kernels.cascade_wrench` runs them).
    """

    name = "rosmc"

    def __init__(
        self,
        model: EulerModel,
        weights: SDREWeights | None = None,
        *,
        translational: SlidingParams | None = None,
        rotational: SlidingParams | None = None,
        **kwargs,
    ) -> None:
        sliding = (translational or SlidingParams(), rotational or SlidingParams())
        super().__init__(model, weights, sliding=sliding, **kwargs)


def chattering_index(u: FloatArray, dt: float) -> float:
    """Mean absolute rate of change of a command series ``u`` (N, m) per second,
    summed over its components: a simple measure of chattering."""
    u = np.asarray(u, dtype=float)
    if u.shape[0] < 2:
        return 0.0
    return float(np.mean(np.sum(np.abs(np.diff(u, axis=0)), axis=1)) / dt)


def cascade_modes(
    position_bandwidth: float,
    attitude_bandwidth: float,
    sliding_gain: float,
    gravity: float = 9.81,
) -> NDArray[np.inexact]:
    """Eigenvalues of one horizontal axis of the ROSMC cascade, linearised at hover.

    States ``(x, dx, theta, dtheta, s)``: ``ddx = g theta``, the attitude loop
    ``ddtheta = -k1 (theta - v/g) - k2 dtheta`` (natural frequency
    ``attitude_bandwidth``, damping 0.707), the position law
    ``v = -kp x - kd dx - lambda s`` (``position_bandwidth``, 0.707) and the
    integral surface ``ds/dt = g theta + kp x + kd dx`` (``G = B^+``).
    ``sliding_gain`` is ``lambda = k_s + eta/Phi``, the switching term's slope
    inside the boundary layer.  ``lambda = 0`` gives the nominal SDRE cascade,
    characteristic polynomial ``s^4 + k2 s^3 + k1 s^2 + k1 kd s + k1 kp`` (for
    bandwidths 2 and 8 rad/s: a double pair at ``4 (-0.707 +- 0.707 j)``), with
    ``s`` a decoupled integrator (eigenvalue 0).
    """
    kp, kd = position_bandwidth**2, math.sqrt(2.0) * position_bandwidth
    k1, k2 = attitude_bandwidth**2, math.sqrt(2.0) * attitude_bandwidth
    g = gravity
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 2] = g
    A[2, 3] = 1.0
    A[3, :] = [-k1 * kp / g, -k1 * kd / g, -k1, -k2, -k1 * sliding_gain / g]
    A[4, :] = [kp, kd, g, 0.0, 0.0]
    return np.linalg.eigvals(A)


def min_damping(eigs: NDArray[np.inexact]) -> float:
    """Smallest damping ratio ``-Re/|lambda|`` among non-zero eigenvalues."""
    e = np.asarray(eigs)
    e = e[np.abs(e) > 1e-12]
    return float(np.min(-e.real / np.abs(e)))
