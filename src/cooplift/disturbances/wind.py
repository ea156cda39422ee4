"""Deterministic wind: constant wind, the 1 - cos discrete gust, sums."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cooplift.disturbances import _kernels as DK
from cooplift.errors import ConfigError
from cooplift.protocols import Disturbance, FloatArray, KernelSpec

__all__ = ["ConstantWind", "DiscreteGust", "SumWind"]


def wind_spec(rec: FloatArray, table: FloatArray | None = None) -> KernelSpec:
    """The compiled form of a wind record (:func:`cooplift.disturbances._kernels.wind_velocity`)."""
    tab = np.zeros((2, 3)) if table is None else np.ascontiguousarray(table, dtype=float)
    return KernelSpec(
        "disturbance",
        {"force": "cooplift.disturbances._kernels:wind_velocity"},
        params=(rec, tab),
        state=(np.zeros(3),),
    )


def _record(**fields: float | Sequence[float] | FloatArray) -> FloatArray:
    rec = np.zeros(DK.WIND_SIZE)
    for name, value in fields.items():
        at = getattr(DK, name)
        v = np.atleast_1d(np.asarray(value, dtype=float))
        rec[at : at + v.size] = v
    return rec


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

    def kernel_record(self) -> FloatArray:
        """Record of :func:`cooplift.disturbances._kernels.wind_velocity`."""
        return _record(W_CONST=self.velocity)

    def compiled(self) -> KernelSpec:
        return wind_spec(self.kernel_record())


class DiscreteGust:
    """1 - cos discrete gust with a plateau (models.md §4).

    ``V(t) = V_m/2 (1 - cos(pi (t - t0)/T_g))`` on ``[t0, t0 + T_g]``,
    ``V_m`` until ``t1``, then the mirrored decay ``V_m/2 (1 + cos(pi (t - t1)/T_g))``
    on ``[t1, t1 + T_g]`` and zero afterwards.

    Parameters
    ----------
    amplitude
        Peak wind velocity ``V_m`` (3,) [m/s]; default 3 m/s along x (models.md §4).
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

    def kernel_record(self) -> FloatArray:
        """Record of :func:`cooplift.disturbances._kernels.wind_velocity`."""
        return _record(
            W_AMP=self.amplitude, W_T0=self.start, W_TG=self.rise_time, W_T1=self.end, W_GUST=1.0
        )

    def compiled(self) -> KernelSpec:
        return wind_spec(self.kernel_record())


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

    def _records(self) -> list[FloatArray] | None:
        recs = [getattr(p, "kernel_record", None) for p in self.parts]
        return [r() for r in recs if callable(r)] if all(callable(r) for r in recs) else None

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        recs = self._records()
        if recs is None:
            return "not all its parts are wind models with a kernel record"
        turb = [r[DK.W_TURB] != 0.0 for r in recs]
        gust = [r[DK.W_GUST] != 0.0 for r in recs]
        steady = [not (a or b) for a, b in zip(turb, gust)]
        if sum(turb) > 1 or sum(gust) > 1 or sum(steady) > 1:
            return "it sums more than one wind of a kind (constant, gust, turbulence)"
        if len(recs) > 2 and any(turb[:-1]):
            return "its turbulence is not its last part (the kernel adds it last)"
        return ""

    def compiled(self, horizon: float | None = None) -> KernelSpec | None:
        """One :func:`~cooplift.disturbances._kernels.wind_velocity` record for the sum
        (at most one constant wind, one gust and one turbulence, added in the order the
        Python sum adds them); ``horizon`` [s] as for :class:`DrydenTurbulence`."""
        if self.compiled_reason():
            return None
        table = None
        for p in self.parts:
            sample = getattr(p, "sample_table", None)
            if callable(sample):
                if horizon is None:
                    return None
                spec = p.compiled(horizon=horizon)  # type: ignore[attr-defined]  # a DrydenTurbulence
                table = spec.params[1]
        records = self._records()
        assert records is not None  # compiled_reason() checked it
        return wind_spec(np.sum(records, axis=0), table)
