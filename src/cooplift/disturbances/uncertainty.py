"""Parametric uncertainty: perturbed copies of nominal parameters.

The plant is built from a perturbed sample, the controller from the nominal
values (STYLE §6; never a global generator: every draw takes a
``numpy.random.Generator``).  Arms follow Paper B, ``gamma = diag(rand(6))
gamma0`` with each relative error uniform on ``[0, gamma0_i)``
(:func:`draw_gamma`, :func:`perturb_arm`); quadrotors draw each relative
error uniformly from ``[-fraction, +fraction]`` (:func:`perturb_quadrotor`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from cooplift.errors import ConfigError

if TYPE_CHECKING:  # annotations only: an arm scenario does not import the flying plants
    from cooplift.plants.arm import ArmParams
    from cooplift.plants.quad_team import TeamParams
    from cooplift.plants.quadrotor import QuadrotorParams

__all__ = ["PAPER_B_GAMMA0", "draw_gamma", "perturb_arm", "perturb_quadrotor", "perturb_team"]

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


def _check(fr: float, field: str) -> float:
    if not (0.0 <= fr < 1.0):
        raise ConfigError(field, "a relative error in [0, 1)", fr)
    return float(fr)


def _factor(rng: np.random.Generator, fr: float, size: int | None = None) -> np.ndarray | float:
    return 1.0 + rng.uniform(-fr, fr, size=size) if fr > 0 else (np.ones(size) if size else 1.0)


def perturb_quadrotor(
    params: QuadrotorParams,
    rng: np.random.Generator,
    *,
    mass: float = 0.0,
    inertia: float = 0.0,
    drag: float = 0.25,
) -> QuadrotorParams:
    """A perturbed copy of one quadrotor's parameters.

    Parameters
    ----------
    mass, inertia, drag
        Relative half-widths for the mass, the three moments of inertia and the
        six drag coefficients K_fa, K_ft (SPEC §4 default: 25 % on drag).
    """
    mass, inertia, drag = (
        _check(v, f"uncertainty.{n}")
        for v, n in ((mass, "mass"), (inertia, "inertia"), (drag, "drag"))
    )
    fm = float(_factor(rng, mass))
    fi = _factor(rng, inertia, 3)
    fa = _factor(rng, drag, 3)
    ft = _factor(rng, drag, 3)
    return dataclasses.replace(
        params,
        mass=params.mass * fm,
        inertia=tuple(float(v) for v in np.asarray(params.inertia) * fi),
        angular_drag=tuple(float(v) for v in np.asarray(params.angular_drag) * fa),
        translational_drag=tuple(float(v) for v in np.asarray(params.translational_drag) * ft),
    )


def perturb_team(
    params: TeamParams,
    rng: np.random.Generator,
    *,
    mass: float = 0.0,
    inertia: float = 0.0,
    drag: float = 0.25,
) -> TeamParams:
    """A perturbed copy of a team: every quadrotor and the payload drawn independently."""
    quads = tuple(
        perturb_quadrotor(q, rng, mass=mass, inertia=inertia, drag=drag) for q in params.quadrotors
    )
    pl = params.payload
    fm = float(_factor(rng, _check(mass, "uncertainty.mass")))
    fi = _factor(rng, inertia, 3)
    ft = _factor(rng, drag, 3)
    payload = dataclasses.replace(
        pl,
        mass=pl.mass * fm,
        inertia=tuple(float(v) for v in np.asarray(pl.inertia) * fi),
        translational_drag=tuple(float(v) for v in np.asarray(pl.translational_drag) * ft),
    )
    return dataclasses.replace(params, quadrotors=quads, payload=payload)
