"""Joint-space references."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cooplift.errors import ConfigError
from cooplift.protocols import Reference
from cooplift.trajectories.profiles import Quintic

__all__ = ["JointHold", "JointQuintic"]


@dataclass(frozen=True)
class JointQuintic:
    """Rest-to-rest quintic from ``q0`` to ``q1`` in ``duration`` seconds, then hold.

    The ``task`` field of the reference is empty (no task-space target).
    """

    q0: tuple[float, ...]
    q1: tuple[float, ...]
    duration: float

    def __post_init__(self) -> None:
        if len(self.q0) != len(self.q1):
            raise ConfigError("q1", f"{len(self.q0)} joint values like q0", len(self.q1))

    def __call__(self, t: float) -> Reference:
        s, ds, dds = Quintic(self.duration)(t)
        a = np.asarray(self.q0, float)
        d = np.asarray(self.q1, float) - a
        return Reference(a + d * s, d * ds, d * dds)


@dataclass(frozen=True)
class JointHold:
    """Stay at joint configuration ``q``."""

    q: tuple[float, ...]

    def __call__(self, t: float) -> Reference:
        z = np.zeros(len(self.q))
        return Reference(np.asarray(self.q, float), z, z.copy())
