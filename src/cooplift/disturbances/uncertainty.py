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
from cooplift.protocols import FloatArray

if TYPE_CHECKING:  # annotations only: an arm scenario does not import the flying plants
    from cooplift.plants.arm import ArmParams
    from cooplift.plants.cable_team import CableTeamParams
    from cooplift.plants.quad_team import TeamParams
    from cooplift.plants.quadrotor import QuadrotorParams

__all__ = [
    "PAPER_B_GAMMA0",
    "QUAD_UNCERTAINTY",
    "CableUncertainty",
    "QuadUncertainty",
    "check_gamma0",
    "draw_gamma",
    "perturb_arm",
    "perturb_cable_team",
    "perturb_quadrotor",
    "perturb_team",
]

#: Paper B's bounds on the relative errors of (l1, l2, l3, m1, m2, m3) (models.md §9).
PAPER_B_GAMMA0 = (0.3, 0.1, 0.05, 0.5, 0.3, 0.2)


def check_gamma0(gamma0: Sequence[float]) -> np.ndarray:
    """Paper B's error bounds ``gamma0`` as an array of 6 non-negative finite numbers,
    or a :class:`ConfigError` naming ``uncertainty.gamma0``."""
    g0 = np.asarray(gamma0, dtype=float)
    if g0.shape != (6,):
        raise ConfigError("uncertainty.gamma0", "6 numbers (l1, l2, l3, m1, m2, m3)", g0.shape)
    for i, v in enumerate(g0):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"uncertainty.gamma0[{i}]", "a non-negative finite number", float(v))
    return g0


def draw_gamma(gamma0: Sequence[float], rng: np.random.Generator) -> np.ndarray:
    """``gamma = diag(rand(6)) gamma0``: each relative error uniform on ``[0, gamma0_i)``."""
    return rng.random(6) * check_gamma0(gamma0)


def perturb_arm(params: ArmParams, gamma: Sequence[float] | FloatArray) -> ArmParams:
    """Arm parameters with ``l_true = l (1 + gamma[0:3])`` and ``m_true = m (1 + gamma[3:6])``."""
    g = np.asarray(gamma, dtype=float)
    return params.scaled(1.0 + g[:3], 1.0 + g[3:])


@dataclasses.dataclass(frozen=True)
class QuadUncertainty:
    """Relative half-widths of a quadrotor team's uniform parametric errors (plant only):
    each parameter is multiplied by ``1 + U(-w, w)``, ``0 <= w < 1``."""

    mass: float = 0.0
    """Mass of each body."""
    inertia: float = 0.0
    """Moments of inertia of each body."""
    drag: float = 0.25
    """K_fa and K_ft (models.md §4: 25 %)."""

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "drag"):
            fr = getattr(self, name)
            if not (0.0 <= fr < 1.0):
                raise ConfigError(f"uncertainty.{name}", "a relative error in [0, 1)", fr)


#: The default half-widths (models.md §4: 25 % on drag, exact mass and inertia).
QUAD_UNCERTAINTY = QuadUncertainty()


def _scaled(params, rng: np.random.Generator, widths: Sequence[tuple[str, float]]):
    """A copy of the dataclass ``params`` with each named field multiplied by
    ``1 + U(-w, w)`` (one draw per entry of a tuple field; no draw where ``w = 0``), the
    fields drawn in the order given."""
    changes = {}
    for name, fr in widths:
        value = getattr(params, name)
        if isinstance(value, tuple):
            f = 1.0 + rng.uniform(-fr, fr, size=len(value)) if fr > 0 else np.ones(len(value))
            changes[name] = tuple(float(v) for v in np.asarray(value) * f)
        else:
            changes[name] = value * (float(1.0 + rng.uniform(-fr, fr)) if fr > 0 else 1.0)
    return dataclasses.replace(params, **changes)


def perturb_quadrotor(
    params: QuadrotorParams,
    rng: np.random.Generator,
    *,
    mass: float = QUAD_UNCERTAINTY.mass,
    inertia: float = QUAD_UNCERTAINTY.inertia,
    drag: float = QUAD_UNCERTAINTY.drag,
) -> QuadrotorParams:
    """A perturbed copy of one quadrotor's parameters.

    Parameters
    ----------
    mass, inertia, drag
        Relative half-widths for the mass, the three moments of inertia and the
        six drag coefficients K_fa, K_ft (:class:`QuadUncertainty`; models.md §4
        default: 25 % on drag).
    """
    QuadUncertainty(mass, inertia, drag)  # the checks
    widths = (
        ("mass", mass),
        ("inertia", inertia),
        ("angular_drag", drag),
        ("translational_drag", drag),
    )
    return _scaled(params, rng, widths)


def perturb_team(
    params: TeamParams,
    rng: np.random.Generator,
    *,
    mass: float = QUAD_UNCERTAINTY.mass,
    inertia: float = QUAD_UNCERTAINTY.inertia,
    drag: float = QUAD_UNCERTAINTY.drag,
) -> TeamParams:
    """A perturbed copy of a team: every quadrotor (:func:`perturb_quadrotor`) and then
    the payload (mass, inertia, translational drag) drawn independently."""
    QuadUncertainty(mass, inertia, drag)  # the checks
    quads = tuple(
        perturb_quadrotor(q, rng, mass=mass, inertia=inertia, drag=drag) for q in params.quadrotors
    )
    widths = (("mass", mass), ("inertia", inertia), ("translational_drag", drag))
    return dataclasses.replace(
        params, quadrotors=quads, payload=_scaled(params.payload, rng, widths)
    )


@dataclasses.dataclass(frozen=True)
class CableUncertainty:
    """Relative half-widths of a cable team's uniform parametric errors (plant only):
    each parameter is multiplied by ``1 + U(-w, w)``, ``0 <= w < 1``.  Every default is
    0 (the built-in cable scenarios run their nominal team)."""

    payload_mass: float = 0.0
    """The payload's mass."""
    payload_inertia: float = 0.0
    """The payload's three principal moments of inertia."""
    cable_length: float = 0.0
    """Each cable's length."""
    mass: float = 0.0
    """Each vehicle's mass."""
    inertia: float = 0.0
    """Each vehicle's moments of inertia."""
    drag: float = 0.0
    """Each vehicle's K_fa and K_ft, and the payload's translational drag."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            fr = getattr(self, f.name)
            if not (0.0 <= fr < 1.0):
                raise ConfigError(f"uncertainty.{f.name}", "a relative error in [0, 1)", fr)


def perturb_cable_team(
    params: CableTeamParams, rng: np.random.Generator, unc: CableUncertainty
) -> CableTeamParams:
    """A perturbed copy of a cable team, drawn in this order: every vehicle
    (:func:`perturb_quadrotor` with ``unc.mass``, ``unc.inertia``, ``unc.drag``), the
    payload (mass, inertia, translational drag) and the cable lengths (one draw each).
    A half-width of 0 draws nothing."""
    quads = tuple(
        perturb_quadrotor(q, rng, mass=unc.mass, inertia=unc.inertia, drag=unc.drag)
        for q in params.quadrotors
    )
    widths = (
        ("mass", unc.payload_mass),
        ("inertia", unc.payload_inertia),
        ("translational_drag", unc.drag),
    )
    payload = _scaled(params.payload, rng, widths)
    cables = tuple(_scaled(c, rng, (("length", unc.cable_length),)) for c in params.cables)
    return dataclasses.replace(params, quadrotors=quads, payload=payload, cables=cables)
