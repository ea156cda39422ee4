"""Scenario sections shared by the arm kinds: arm parameters, paths, controller weights."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, Self

from pydantic import Field, ValidationInfo, field_validator, model_validator

from cooplift.plants.arm import ArmParams
from cooplift.plugins import check_type
from cooplift.scenarios.base import Strict
from cooplift.scenarios.derive import section_of
from cooplift.trajectories.planar import StraightLine
from cooplift.trajectories.profiles import LiteralPaperB, Quintic

__all__ = [
    "ArmSection",
    "ArmWeights",
    "ComponentSection",
    "LinePath",
    "Pos3",
    "Saturation",
    "UncertaintySection",
]

PosFloat = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Pos3 = Annotated[list[PosFloat], Field(min_length=3, max_length=3)]
NonNeg3 = Annotated[list[NonNeg], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]
#: The arm kinds' top-level ``saturation`` key (default True).
Saturation = Annotated[bool, Field(description="Apply the motor torque-speed envelope.")]


#: Ranges of the ``[arm]`` values (every element of a list).
ARM_BOUNDS: dict[str, dict[str, float]] = {
    "lengths": {"gt": 0},
    "masses": {"gt": 0},
    "com": {"ge": 0},
    "inertias": {"ge": 0},
    "gravity": {"ge": 0},
    "viscous": {"ge": 0},
    "coulomb": {"ge": 0},
    "static": {"ge": 0},
    "stribeck_speed": {"gt": 0},
    "smoothing_speed": {"gt": 0},
    "stall_torque": {"gt": 0},
    "no_load_speed": {"gt": 0},
}


#: The fields of :class:`ArmSection` (a base built at run time: typed ``Any``).
_ArmSectionBase: Any = section_of(ArmParams, exclude=("payload",), bounds=ARM_BOUNDS)


class ArmSection(_ArmSectionBase):
    """``[arm]``: physical parameters of a 3-link arm (defaults: models.md §6 placeholders).

    Every key, default and description is a field of
    :class:`~cooplift.plants.arm.ArmParams`; the payload comes from ``[payload]``.
    """

    @field_validator("com")
    @classmethod
    def _com_within_links(cls, com, info: ValidationInfo):
        lengths = info.data.get("lengths")
        if com is not None and lengths is not None:
            for i, (r, ll) in enumerate(zip(com, lengths)):
                if r > ll:
                    raise ValueError(f"distances within the links (com[{i}] = {r} m > {ll} m)")
        return com

    def params(self, payload: float = 0.0) -> ArmParams:
        return self.build(payload=payload)


class LinePath(Strict):
    """``[path]``: a straight task-space line at constant orientation (Paper B, models.md §9)."""

    start: Vec2 = Field([0.0, -0.5], description="Start point (x, y) [m].")
    end: Vec2 = Field([0.0, 0.5], description="End point (x, y) [m].")
    phi: float = Field(0.0, description="End-effector orientation [rad].")
    duration: PosFloat = Field(5.0, description="Time to travel the line [s].")
    profile: Literal["quintic", "paper-literal"] = Field(
        "quintic",
        description="Time scaling: rest-to-rest quintic, or Paper B's OCR'd polynomial.",
    )
    extrapolate: bool = Field(
        False, description="Keep evaluating the quintic after `duration` (models.md §9 reading)."
    )
    elbow: Literal["up", "down"] = Field("up", description="IK branch.")

    def line(self) -> StraightLine:
        prof: Quintic | LiteralPaperB
        if self.profile == "quintic":
            prof = Quintic(self.duration, extrapolate=self.extrapolate)
        else:
            prof = LiteralPaperB(self.duration)
        (x0, y0), (x1, y1) = self.start, self.end
        return StraightLine((x0, y0), (x1, y1), self.phi, prof)


class ArmWeights(Strict):
    """Riccati weights of one arm: ``Q = q blkdiag(I3, v I3)``, ``R = diag(r)``.

    Defaults are models.md §9's reading of Paper B's weights: ``Q = 5e4 blkdiag(I3, 0)``
    (p = 4) and ``R = 1e-2 diag(0.1, 0.1, 1)`` (q = -2) for the left arm.
    """

    q: PosFloat = Field(
        5.0e4, description="Position weight (Paper B: 5 x 10^p, p lost in the OCR; p = 4 proposed)."
    )
    v: NonNeg = Field(0.0, description="Velocity weight relative to q (paper: 0).")
    r: Pos3 = Field([1e-3, 1e-3, 1e-2], description="Diagonal of R [1/(N m)^2].")


class UncertaintySection(Strict):
    """``[uncertainty]``: Paper B's parametric uncertainty ``gamma = diag(rand(6)) gamma0``.

    The plant uses lengths ``l (1 + gamma[0:3])`` and masses ``m (1 + gamma[3:6])``;
    the controller keeps the nominal values.  Draws come from ``seed``.
    """

    gamma0: Annotated[
        list[Annotated[float, Field(ge=0, le=10)]], Field(min_length=6, max_length=6)
    ] = Field(
        [0.0] * 6,
        description="Bounds on the relative errors of (l1, l2, l3, m1, m2, m3), each in "
        "[0, 10] (10: a true value up to 11 times the nominal); paper: "
        "[0.3, 0.1, 0.05, 0.5, 0.3, 0.2].",
    )
    seed: int | None = Field(None, ge=0, description="Seed of the draw; default: scenario seed.")

    def sources(self) -> tuple[str, ...]:
        """``("uncertainty.gamma0",)`` when some bound is non-zero, else ``()``."""
        return ("uncertainty.gamma0",) if any(g > 0 for g in self.gamma0) else ()


class ComponentSection(Strict):
    """A section naming one component: a built-in name, or a plugin and its parameters.

    Subclasses set :attr:`role` and :attr:`builtins` (the first is the default
    ``type``).  A plugin is ``"package.module:factory"`` or a name registered in
    the role's entry-point group (:mod:`cooplift.plugins`); the reference is
    checked here without importing anything, ``params`` when it is built.
    """

    role: ClassVar[str]
    builtins: ClassVar[tuple[str, ...]]

    type: str
    params: dict[str, Any] = Field(
        {}, description="Parameters of a plugin (validated by its factory's Params model)."
    )

    @field_validator("type")
    @classmethod
    def _known_type(cls, name: str) -> str:
        return check_type(name, cls.role, cls.builtins)

    @model_validator(mode="after")
    def _params_for_plugins(self) -> Self:
        if self.type in self.builtins and self.params:
            raise ValueError(
                f"no [{self.role}.params] for the built-in {self.type} (a plugin's table)"
            )
        return self

    @property
    def is_plugin(self) -> bool:
        return self.type not in self.builtins
