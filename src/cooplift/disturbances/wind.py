"""Deterministic wind: constant wind, the 1 - cos discrete gust, sums."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cooplift.disturbances import _kernels as DK
from cooplift.errors import ConfigError
from cooplift.protocols import Disturbance, FloatArray

__all__ = ["ConstantWind", "DiscreteGust", "SumWind"]


def _vec3(v: Sequence[float], field: str) -> FloatArray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(field, "three finite numbers (m/s)", v)
    return a


class ConstantWind:
    """Steady wind ``velocity`` (3,) [m/s] in the world frame."""

    def __init__(self, velocity: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.velocity = _vec3(velocity, "wind.velocity")

    def force(self, t: float, state: FloatArray) -> FloatArray:
        """Wind velocity [m/s]."""
        return self.velocity


class DiscreteGust:
    """1 - cos discrete gust with a plateau (SPEC §4).

    ``V(t) = V_m/2 (1 - cos(pi (t - t0)/T_g))`` on ``[t0, t0 + T_g]``,
    ``V_m`` until ``t1``, then the mirrored decay ``V_m/2 (1 + cos(pi (t - t1)/T_g))``
    on ``[t1, t1 + T_g]`` and zero afterwards.

    Parameters
    ----------
    amplitude
        Peak wind velocity ``V_m`` (3,) [m/s]; SPEC default 3 m/s along x.
    start
        ``t0`` [s] (default 5).
    rise_time
        ``T_g`` [s] (default 2), also used for the decay.
    end
        ``t1`` [s], start of the decay (default 11); must be at least ``t0 + T_g``.
    """

    def __init__(
        self,
        amplitude: Sequence[float] = (3.0, 0.0, 0.0),
        start: float = 5.0,
        rise_time: float = 2.0,
        end: float = 11.0,
    ) -> None:
        self.amplitude = _vec3(amplitude, "wind.amplitude")
        if not (math.isfinite(rise_time) and rise_time > 0):
            raise ConfigError("wind.rise_time", "a positive duration (s)", rise_time)
        if not math.isfinite(start):
            raise ConfigError("wind.start", "a finite time (s)", start)
        if not (math.isfinite(end) and end >= start + rise_time):
            raise ConfigError(
                "wind.end", f"a time >= start + rise_time = {start + rise_time:g} s", end
            )
        self.start, self.rise_time, self.end = float(start), float(rise_time), float(end)

    def profile(self, t: float) -> float:
        """Scalar gust shape in ``[0, 1]``."""
        return DK.gust_profile(float(t), self.start, self.rise_time, self.end)

    @property
    def duration(self) -> float:
        """Time during which the gust is non-zero [s]."""
        return self.end + self.rise_time - self.start

    def force(self, t: float, state: FloatArray) -> FloatArray:
        """Wind velocity [m/s]."""
        return self.profile(t) * self.amplitude


class SumWind:
    """Sum of several wind models (e.g. gust plus turbulence)."""

    def __init__(self, parts: Sequence[Disturbance]) -> None:
        self.parts = tuple(parts)

    def force(self, t: float, state: FloatArray) -> FloatArray:
        """Sum of the parts' wind velocities [m/s]."""
        out = np.zeros(3)
        for p in self.parts:
            out = out + p.force(t, state)
        return out
