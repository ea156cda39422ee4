"""Parametric uncertainty: perturbed plant parameters drawn from a seeded generator.

The plant is built from a perturbed sample, the controller from the nominal
parameters (never a global: every draw takes a ``numpy.random.Generator``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams

__all__ = ["PAPER_B_GAMMA0", "draw_gamma", "perturb_arm"]

#: Paper B's bounds on the relative errors of (l1, l2, l3, m1, m2, m3) (SPEC §9).
PAPER_B_GAMMA0 = (0.3, 0.1, 0.05, 0.5, 0.3, 0.2)


def draw_gamma(gamma0: Sequence[float], rng: np.random.Generator) -> np.ndarray:
    """``gamma = diag(rand(6)) gamma0``: each relative error uniform on ``[0, gamma0_i)``."""
    g0 = np.asarray(gamma0, dtype=float)
    if g0.shape != (6,):
        raise ConfigError("uncertainty.gamma0", "6 numbers (l1, l2, l3, m1, m2, m3)", g0.shape)
    for i, v in enumerate(g0):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"uncertainty.gamma0[{i}]", "a non-negative finite number", float(v))
    return rng.random(6) * g0


def perturb_arm(params: ArmParams, gamma: Sequence[float]) -> ArmParams:
    """Arm parameters with ``l_true = l (1 + gamma[0:3])`` and ``m_true = m (1 + gamma[3:6])``."""
    g = np.asarray(gamma, dtype=float)
    return params.scaled(1.0 + g[:3], 1.0 + g[3:])
