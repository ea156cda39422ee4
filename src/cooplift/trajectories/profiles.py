"""Scalar time-scaling profiles ``s(t)`` with their first two derivatives."""

from __future__ import annotations

import math
from dataclasses import dataclass

from cooplift.errors import ConfigError
from cooplift.trajectories import _planar_kernels as PK

__all__ = ["LiteralPaperB", "Quintic"]


@dataclass(frozen=True)
class Quintic:
    """Rest-to-rest quintic ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = t / duration``.

    ``s`` goes from 0 to 1 with zero velocity and acceleration at both ends.

    Attributes
    ----------
    duration
        Time to go from 0 to 1 [s].
    extrapolate
        If True the polynomial is evaluated beyond ``duration`` (models.md §9
        reading of Paper B: "the distance grows after reaching the endpoint");
        if False (default) ``s`` stays at 1 after ``duration``.
    """

    duration: float
    extrapolate: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError("duration", "a positive number of seconds", self.duration)

    def __call__(self, t: float) -> tuple[float, float, float]:
        return PK.quintic(self.duration, self.extrapolate, float(t))

    def kernel_record(self) -> tuple[float, float, float]:
        """``(profile code, duration, extrapolate)`` for the compiled kernels."""
        return PK.PROFILE_QUINTIC, self.duration, float(self.extrapolate)


@dataclass(frozen=True)
class LiteralPaperB:
    """The OCR'd polynomial of Paper B, ``6.625 tau^4 - 12.125 tau^3 + 6.25 tau^2``.

    Kept as a switchable option (models.md §9, ambiguity 1): it does not reach the
    end point at rest (``s(1) = 0.75``, ``s'(1) != 0``), so some terms were
    lost in the OCR.  ``tau = t / duration``; normalised so the path length
    multiplies ``s``.
    """

    duration: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError("duration", "a positive number of seconds", self.duration)

    def __call__(self, t: float) -> tuple[float, float, float]:
        return PK.literal_paper_b(self.duration, float(t))

    def kernel_record(self) -> tuple[float, float, float]:
        """``(profile code, duration, extrapolate)`` for the compiled kernels."""
        return PK.PROFILE_LITERAL, self.duration, 0.0
