"""Dryden turbulence (MIL-F-8785C spectral forms) from a seeded generator.

Shaping filters driven by white noise, with time constants ``tau_i = L_i / V``:

* longitudinal: ``H_u(s) = K_u / (1 + tau_u s)``
* lateral and vertical: ``H(s) = K (1 + sqrt(3) tau s) / (1 + tau s)^2``

The gains ``K`` are set so that each stationary output has standard deviation
``sigma_i`` exactly (computed from the filter's Lyapunov equation, so no PSD
normalisation convention is involved).  The filters are discretised exactly
(Van Loan) on a fixed sample grid and the wind is interpolated linearly in
between, so ``force(t, x)`` is a deterministic function of ``t``: the RK4
stages see a continuous signal and two runs with one seed are identical.
Samples are generated lazily as time advances.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg

from cooplift.disturbances import _kernels as DK
from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray, KernelSpec

__all__ = ["DrydenTurbulence"]


def _filter(order: int, tau: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit-gain shaping filter (A, B, C) of the given order."""
    if order == 1:
        return np.array([[-1.0 / tau]]), np.array([[1.0]]), np.array([[1.0 / tau]])
    # (1 + sqrt3 tau s) / (tau s + 1)^2, controllable canonical form
    a1, a0 = 2.0 / tau, 1.0 / tau**2
    A = np.array([[0.0, 1.0], [-a0, -a1]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[a0, math.sqrt(3.0) * tau * a0]])
    return A, B, C


class DrydenTurbulence:
    """Stationary Dryden turbulence, world-frame components (x = longitudinal).

    Parameters
    ----------
    rng
        Seeded ``numpy.random.Generator`` (never the global random state).
    sigma
        Standard deviations ``(sigma_u, sigma_v, sigma_w)`` [m/s].
    length_scale
        Turbulence scale lengths ``(L_u, L_v, L_w)`` [m].
    airspeed
        Mean speed ``V`` of the vehicle relative to the air mass [m/s] (> 0).
    sample_time
        Grid of the discretised filters [s].
    """

    def __init__(
        self,
        rng: np.random.Generator,
        sigma: Sequence[float] = (1.0, 1.0, 0.5),
        length_scale: Sequence[float] = (200.0, 200.0, 50.0),
        airspeed: float = 3.0,
        sample_time: float = 0.01,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("wind.rng", "a numpy.random.Generator", type(rng).__name__)
        sig = np.asarray(sigma, dtype=float)
        L = np.asarray(length_scale, dtype=float)
        if sig.shape != (3,) or np.any(~(sig >= 0)):
            raise ConfigError("wind.sigma", "three non-negative numbers (m/s)", sigma)
        if L.shape != (3,) or np.any(~(L > 0)):
            raise ConfigError("wind.length_scale", "three positive lengths (m)", length_scale)
        if not (math.isfinite(airspeed) and airspeed > 0):
            raise ConfigError("wind.airspeed", "a positive speed (m/s)", airspeed)
        if not (math.isfinite(sample_time) and sample_time > 0):
            raise ConfigError("wind.sample_time", "a positive duration (s)", sample_time)
        self.rng = rng
        self.sigma = sig
        self.dt = float(sample_time)
        self._Ad: list[FloatArray] = []
        self._Ld: list[FloatArray] = []
        self._C: list[FloatArray] = []
        self._x: list[FloatArray] = []
        for i, order in enumerate((1, 2, 2)):
            A, B, C = _filter(order, L[i] / airspeed)
            Pss = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
            var = (C @ Pss @ C.T).item()
            n = A.shape[0]
            M = np.zeros((2 * n, 2 * n))
            M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
            E = scipy.linalg.expm(M * self.dt)
            Ad = E[n:, n:].T
            Qd = Ad @ E[:n, n:]
            Qd = 0.5 * (Qd + Qd.T)
            self._Ad.append(Ad)
            self._Ld.append(np.linalg.cholesky(Qd + 1e-300 * np.eye(n)))
            gain = sig[i] / math.sqrt(var) if var > 0 else 0.0
            self._C.append(gain * C)
            # start in the stationary distribution
            self._x.append(np.linalg.cholesky(Pss) @ rng.standard_normal(n))
        self._table = np.zeros((64, 3))
        self._table[0] = self._output()
        self._n = 1  # samples drawn so far

    def _output(self) -> FloatArray:
        return np.array([(self._C[i] @ self._x[i]).item() for i in range(3)])

    def _extend(self, k: int) -> None:
        """Draw the samples up to index ``k`` (the table grows by doubling)."""
        if k >= self._table.shape[0]:
            grown = np.zeros((max(2 * self._table.shape[0], k + 1), 3))
            grown[: self._n] = self._table[: self._n]
            self._table = grown
        while self._n <= k:
            for i in range(3):
                n = self._x[i].shape[0]
                self._x[i] = self._Ad[i] @ self._x[i] + self._Ld[i] @ self.rng.standard_normal(n)
            self._table[self._n] = self._output()
            self._n += 1

    def sample_table(self, t_end: float) -> FloatArray:
        """The samples on the grid ``k dt`` covering ``[0, t_end]`` (K, 3), drawn now if needed.

        The draws come from this disturbance's own generator in grid order, so
        reading the table (e.g. the compiled loop) gives the values ``force`` returns.
        """
        self._extend(math.floor(max(t_end, 0.0) / self.dt) + 1)
        return self._table[: self._n].copy()

    def force(self, t: float, state: FloatArray) -> FloatArray:
        """Turbulent wind velocity at time ``t >= 0`` [m/s]."""
        self._extend(math.floor(max(t, 0.0) / self.dt) + 1)
        out = np.empty(3)
        DK.turbulence(self._table, self.dt, float(t), out)
        return out

    def kernel_record(self) -> FloatArray:
        """Record of :func:`cooplift.disturbances._kernels.wind_velocity` (turbulence on)."""
        rec = np.zeros(DK.WIND_SIZE)
        rec[DK.W_TURB], rec[DK.W_DT] = 1.0, self.dt
        return rec

    def compiled(self, horizon: float | None = None) -> KernelSpec | None:
        """The wind kernel on the samples covering ``[0, horizon]`` [s], drawn now from this
        disturbance's own generator (the engine passes the run's length)."""
        if horizon is None:
            return None
        from cooplift.disturbances.wind import wind_spec

        return wind_spec(self.kernel_record(), self.sample_table(horizon + 2.0 * self.dt))

    def compiled_reason(self) -> str:
        return "its samples need the run's horizon (compiled(horizon=...))"
