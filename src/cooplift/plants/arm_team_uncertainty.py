"""Parametric uncertainty of URDF arm teams: copies with scaled link and friction parameters.

Three groups of parameters, each scaled by ``1 + gamma`` with ``gamma`` a relative error
(Paper B's form, models.md §6 "Parametric uncertainty", carried over to URDF arms):

- ``mass``: each moving link's mass (its centre of mass stays where the URDF puts it, so
  its first moment scales too);
- ``inertia``: each link's rotational inertia about its centre of mass;
- ``friction``: each joint's viscous and Coulomb friction.

The kinematics (joint placements, tip frames, grasps) and the object are never
perturbed: the object's mass is what the load-capacity search varies, and the
references, inverse kinematics and the controllers' design model stay nominal.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cooplift.errors import ConfigError
from cooplift.plants._chain_kernels import IC, MASS
from cooplift.plants.arm_team import DEFAULT_COULOMB_EPS, ArmTeam
from cooplift.plants.urdf_model import ArmModel
from cooplift.protocols import FloatArray

__all__ = ["GROUPS", "TeamParameterErrors", "scaled_arm", "scaled_team"]

#: The perturbed parameter groups, in this order everywhere.
GROUPS = ("mass", "inertia", "friction")


@dataclass(frozen=True)
class TeamParameterErrors:
    """Bounds of the relative errors of a team's dynamic parameters.

    Attributes
    ----------
    mass, inertia, friction
        Bounds ``gamma0 >= 0`` [-] of the relative errors of each link's mass, each
        link's rotational inertia and each joint's friction.  A draw is
        ``gamma = U[0, 1) * gamma0`` per joint and group (one-sided, as Paper B draws
        ``gamma = diag(rand(6)) gamma0``).
    """

    mass: float = 0.0
    inertia: float = 0.0
    friction: float = 0.0

    def __post_init__(self) -> None:
        for name in GROUPS:
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"uncertainty.{name}", "a non-negative relative bound", v)
            object.__setattr__(self, name, v)

    @property
    def bounds(self) -> FloatArray:
        """``(mass, inertia, friction)`` bounds."""
        return np.array([self.mass, self.inertia, self.friction])

    @property
    def active(self) -> bool:
        """Whether any bound is non-zero."""
        return bool(np.any(self.bounds > 0))

    def draw(self, n: int, rng: np.random.Generator) -> FloatArray:
        """Relative errors ``gamma`` (3, n): one per group (rows) and joint (columns)."""
        return rng.random((3, n)) * self.bounds[:, None]

    def vertices(self, mode: str = "all") -> FloatArray:
        """Group-wise vertices of the box ``[0, gamma0]^3``, shape ``(n_vertices, 3)``.

        ``"all"``: every vertex but the nominal one (up to 7; a zero bound adds none);
        ``"upper"``: only ``gamma = gamma0``.  Every joint of a group shares the
        vertex's value (the box of per-joint errors has ``2^(3n)`` vertices).
        """
        if mode not in ("all", "upper"):
            raise ConfigError("controller.vertices", "'all' or 'upper'", mode)
        g0 = self.bounds
        act = [i for i in range(3) if g0[i] > 0]
        if not act:
            return np.zeros((0, 3))
        if mode == "upper":
            return g0[None, :].copy()
        out = []
        for bits in range(1, 2 ** len(act)):
            g = np.zeros(3)
            for j, i in enumerate(act):
                if bits >> j & 1:
                    g[i] = g0[i]
            out.append(g)
        return np.array(out)


def _factors(value, n: int, name: str) -> FloatArray:
    f = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ConfigError(f"uncertainty.{name}", "positive scale factors", value)
    return f


def scaled_arm(arm: ArmModel, mass=1.0, inertia=1.0, friction=1.0) -> ArmModel:
    """A copy of ``arm`` with link masses, link inertias and joint friction scaled.

    Parameters
    ----------
    arm
        The nominal arm.
    mass, inertia, friction
        Factors ``1 + gamma``: scalars or one per joint (the link each joint moves).
    """
    n = arm.n
    fm, fi, ff = (_factors(v, n, g) for v, g in zip((mass, inertia, friction), GROUPS))
    body = np.array(arm.body)
    body[:, MASS] *= fm
    body[:, IC : IC + 9] *= fi[:, None]
    body.setflags(write=False)
    damping = np.array(arm.damping) * ff
    coulomb = np.array(arm.friction) * ff
    damping.setflags(write=False)
    coulomb.setflags(write=False)
    return replace(arm, body=body, damping=damping, friction=coulomb)


def scaled_team(team: ArmTeam, gamma) -> ArmTeam:
    """A copy of ``team`` whose arms' parameters are scaled by ``1 + gamma``.

    Parameters
    ----------
    team
        The nominal team.
    gamma
        Relative errors: shape (3,) (one per group, every joint alike) or (3, n) (per
        group and joint of the whole team, arm after arm).
    """
    g = np.asarray(gamma, dtype=float)
    if g.shape == (3,):
        g = np.repeat(g[:, None], team.n, axis=1)
    if g.shape != (3, team.n):
        raise ConfigError("uncertainty", f"relative errors of shape (3,) or (3, {team.n})", g.shape)
    arms = []
    for k, arm in enumerate(team.arms):
        s = team.arm_slice(k)
        arms.append(scaled_arm(arm, 1.0 + g[0, s], 1.0 + g[1, s], 1.0 + g[2, s]))
    return ArmTeam(
        arms,
        list(zip(team.gR, team.gp)),
        team.obj,
        gravity=team.gravity,
        alpha=float(team.stab[0]),
        kq=float(team.stab[1]),
        coulomb_eps=float(team.fric[0, 2]) if team.n else DEFAULT_COULOMB_EPS,
    )
