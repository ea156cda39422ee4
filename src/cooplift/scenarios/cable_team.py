"""Scenario kind ``cable_team``: quadrotors lifting one payload on cables.

The plant is :class:`~cooplift.plants.cable_team.CableTeam` (taut and slack cables,
located events, ground contact; ``docs/cables.md``), stepped by its own ``advance``
kernel in the composed loop; the controller is the geometric baseline (Lee, Sreenath & Kumar,
CDC 2013) or cooplift's SDRE cable controller (:mod:`cooplift.controllers.cable`).
The trajectory is the payload's: quintic segments through ``[trajectory]`` waypoints
(lift off the ground, carry, put down).  Wind as for the rigid team (``[wind]``).

Requirements of this kind (``[requirements]``, on top of every kind's): a cable
tension bound, a payload swing bound and a window in which no cable may be slack.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, ClassVar, Literal, Self

import numpy as np
from pydantic import Field, model_validator

from cooplift.controllers.cable import CableGains, GeometricCableController, SDRECableController
from cooplift.disturbances.uncertainty import CableUncertainty, perturb_cable_team
from cooplift.errors import ConfigError
from cooplift.plants.cable_team import (
    BODY,
    Cable,
    CablePayload,
    CableTeam,
    CableTeamParams,
    cable_team_state,
)
from cooplift.plugins import BuildContext, build_plugin
from cooplift.requirements import Margin, Requirements, worst_margin
from cooplift.scenarios.base import (
    Prepared,
    RequirementsSection,
    ScenarioBase,
    SimSection,
    Strict,
    with_overrides,
)
from cooplift.scenarios.derive import section_of
from cooplift.scenarios.quad_team import QuadrotorSection, WindSection
from cooplift.scenarios.sections import ComponentSection
from cooplift.sim import SimulationResult
from cooplift.trajectories.mission import Piecewise
from cooplift.trajectories.spatial import QuinticPose

__all__ = ["CableRequirements", "Scenario", "cable_metrics"]

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Pose = Annotated[list[float], Field(min_length=4, max_length=4)]
Pos3 = Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=3, max_length=3)]


class CableSimSection(SimSection):
    """``[sim]`` of a cable team: 5 ms control, 1 kHz physics by default."""

    dt_control: float = Field(0.005, gt=0, le=1.0, description="Control period [s].")
    dt_sim: float | None = Field(
        0.001, gt=0, le=1.0, description="Physics step [s] (events are located inside it)."
    )


class CableEntry(Strict):
    """``[[cables]]``: one vehicle and its cable."""

    length: float = Field(1.0, gt=0, description="Cable length [m].")
    attachment: Vec3 = Field(
        [0.0, 0.0, 0.0], description="Attachment on the payload, payload frame, from its COM [m]."
    )
    stiffness: float | None = Field(
        None, gt=0, description="Elastic cable: axial stiffness [N/m] (default: inextensible)."
    )
    damping: float = Field(0.0, ge=0, description="Elastic cable: axial damping [N s/m].")
    start_slack: float = Field(
        0.1, ge=0, description="Start: the vehicle this much short of its cable's length [m]."
    )


class PayloadSection(Strict):
    """``[payload]``: a box (inertia and resting height from its size) or a point mass."""

    mass: float = Field(1.0, gt=0, le=1e3, description="Mass [kg] (the cable model needs one).")
    shape: Literal["box", "point"] = Field("box", description="box or point (a point mass).")
    size: Pos3 = Field([0.8, 0.6, 0.1], description="box: edge lengths (x, y, z) [m].")
    com_offset: Vec3 = Field(
        [0.0, 0.0, 0.0], description="Centre of mass minus the box centre, box frame [m]."
    )
    translational_drag: Vec3 = Field(
        [0.08, 0.08, 0.08], description="Linear drag on the relative airspeed [N s/m]."
    )
    rest_height: float | None = Field(
        None,
        ge=0,
        description="Height of the COM above the ground at rest [m] "
        "(default: box: half its height less the offset; point: 0.05).",
    )

    def _drag(self) -> tuple[float, float, float]:
        dx, dy, dz = self.translational_drag
        return (float(dx), float(dy), float(dz))

    def payload(self) -> CablePayload:
        if self.shape == "point":
            rest = 0.05 if self.rest_height is None else self.rest_height
            return CablePayload(
                mass=self.mass,
                point_mass=True,
                rest_height=rest,
                translational_drag=self._drag(),
            )
        a, b, c = self.size
        m = self.mass
        inertia = (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)
        rest = c / 2 - self.com_offset[2] if self.rest_height is None else self.rest_height
        return CablePayload(
            mass=m,
            inertia=inertia,
            rest_height=rest,
            translational_drag=self._drag(),
        )


class TrajectorySection(Strict):
    """``[trajectory]``: the payload COM through waypoints, a rest-to-rest quintic each."""

    waypoints: list[Pose] = Field(
        [[0.0, 0.0, 0.05, 0.0], [0.0, 0.0, 1.05, 0.0]],
        min_length=2,
        description="Poses (x, y, z, psi) [m, rad]; the first is the start (at rest).",
    )
    durations: list[Annotated[float, Field(gt=0)]] = Field(
        [4.0], min_length=1, description="Duration of each segment [s]."
    )
    start: float = Field(1.0, ge=0, description="Hold the first waypoint this long [s].")
    pause: float = Field(1.0, ge=0, description="Hold between segments [s].")

    @model_validator(mode="after")
    def _counts(self):
        if len(self.durations) != len(self.waypoints) - 1:
            raise ValueError(
                f"one duration per segment: {len(self.waypoints) - 1} for "
                f"{len(self.waypoints)} waypoints, got {len(self.durations)}"
            )
        return self

    def build(self) -> Piecewise:
        pieces, t = [], self.start
        for k, T in enumerate(self.durations):
            q = QuinticPose(self.waypoints[k], self.waypoints[k + 1], T, t0=t)
            pieces.append((0.0 if k == 0 else t, q))
            t += T + self.pause
        return Piecewise(pieces)

    @property
    def end_time(self) -> float:
        return self.start + sum(self.durations) + self.pause * (len(self.durations) - 1)


GAIN_FIELDS = (
    "payload_bandwidth",
    "payload_attitude_bandwidth",
    "cable_bandwidth",
    "attitude_bandwidth",
    "damping",
    "spread_angle",
    "max_tilt",
    "slack_margin",
    "blend_height",
)


class ControllerSection(
    section_of(  # type: ignore[misc]  # a base built at run time
        CableGains,
        only=GAIN_FIELDS,
        bounds={
            **{k: {"gt": 0} for k in GAIN_FIELDS},
            "spread_angle": {"ge": 0, "lt": 1.2},
            "max_tilt": {"gt": 0, "lt": 1.5},
            "slack_margin": {"ge": 0},
        },
    ),
    ComponentSection,
):
    """``[controller]``: sdre (cooplift's, default) or geometric (Lee, Sreenath & Kumar 2013).

    The gains are fields of :class:`~cooplift.controllers.cable.CableGains`.  ``type``
    may also name a plugin controller of the whole team (``"package.module:factory"``
    or a name in the ``cooplift.controllers`` entry-point group, :mod:`cooplift.plugins`):
    its factory gets the nominal :class:`~cooplift.plants.cable_team.CableTeamParams` as
    ``context.model`` and its own ``[controller.params]``; the gains below are then used
    only to place the vehicles at the start.
    """

    role = "controller"
    builtins = ("sdre", "geometric")

    type: str = Field(
        "sdre",
        description="Controller: sdre, geometric, or a plugin ('package.module:factory' or "
        "a name registered in the cooplift.controllers entry-point group).",
    )
    allocation_weights: list[Annotated[float, Field(gt=0)]] | None = Field(
        None, description="sdre: allocation weight per vehicle (default 1 each)."
    )


_UNCERTAINTY_BASE: Any = section_of(
    CableUncertainty,
    bounds={f.name: {"ge": 0, "lt": 1} for f in dataclasses.fields(CableUncertainty)},
)


class CableUncertaintySection(_UNCERTAINTY_BASE):
    """``[uncertainty]``: relative half-widths of uniform parametric errors (plant only:
    the controllers keep the nominal team).

    The keys are the fields of :class:`~cooplift.disturbances.uncertainty.CableUncertainty`;
    every default is 0.
    """


class CableRequirementsSection(RequirementsSection):
    """``[requirements]``: every kind's, and the cable team's own bounds."""

    tension_bound: float | None = Field(
        None, gt=0, description="Largest cable tension [N] (default: none)."
    )
    swing_bound: float | None = Field(
        None, gt=0, description="Largest angle of a taut cable from the vertical [rad]."
    )
    taut_window: Annotated[list[float], Field(min_length=2, max_length=2)] | None = Field(
        None, description="[t0, t1] [s]: no cable may be slack in it (e.g. while carrying)."
    )

    def resolve(
        self, *, error_bound: float, envelope: str, ground_z: float | None = None
    ) -> Requirements:
        base = super().resolve(error_bound=error_bound, envelope=envelope, ground_z=ground_z)
        return CableRequirements(
            **{f.name: getattr(base, f.name) for f in dataclasses.fields(Requirements)},
            tension_bound=self.tension_bound,
            swing_bound=self.swing_bound,
            taut_window=None if self.taut_window is None else tuple(self.taut_window),  # type: ignore[arg-type]
        )


# ------------------------------------------------------------- requirements
@dataclasses.dataclass(frozen=True)
class TensionBound:
    """The largest tension of every cable stays at or below ``bound`` [N]
    (margin ``(bound - T) / bound``)."""

    bound: float
    name: str = "cable_tension"

    def margin(self, result: SimulationResult) -> Margin:
        T = result.extras.get("cable.tension")
        if T is None or T.size == 0:
            return Margin(self.name, math.inf)
        return worst_margin(result.time, (self.bound - np.max(T, axis=1)) / self.bound, self.name)


@dataclasses.dataclass(frozen=True)
class SwingBound:
    """The largest angle of a taut cable from the vertical stays at or below ``bound``."""

    bound: float
    name: str = "payload_swing"

    def margin(self, result: SimulationResult) -> Margin:
        a = result.extras.get("cable.swing")
        if a is None or a.size == 0:
            return Margin(self.name, math.inf)
        return worst_margin(result.time, (self.bound - a[:, 0]) / self.bound, self.name)


@dataclasses.dataclass(frozen=True)
class TautWindow:
    """No cable is slack from ``t0`` to ``t1`` (margin -1 at a slack sample)."""

    t0: float
    t1: float
    name: str = "slack_cable"

    def margin(self, result: SimulationResult) -> Margin:
        flags = result.extras.get("cable.taut")
        if flags is None or flags.size == 0:
            return Margin(self.name, math.inf)
        inside = (result.time >= self.t0) & (result.time <= self.t1)
        m = np.where(inside, np.where(np.all(flags > 0.5, axis=1), 1.0, -1.0), np.nan)
        return worst_margin(result.time, m, self.name)


@dataclasses.dataclass(frozen=True)
class CableRequirements(Requirements):
    """:class:`~cooplift.requirements.Requirements` and the cable team's own."""

    tension_bound: float | None = None
    swing_bound: float | None = None
    taut_window: tuple[float, float] | None = None

    def to_dict(self) -> dict[str, object]:
        return {
            **super().to_dict(),
            "tension_bound_N": self.tension_bound,
            "swing_bound_rad": self.swing_bound,
            "taut_window_s": None if self.taut_window is None else list(self.taut_window),
        }

    def constraints(self, result: SimulationResult) -> list:
        cons = super().constraints(result)
        extra: list = []
        if self.tension_bound is not None:
            extra.append(TensionBound(self.tension_bound))
        if self.swing_bound is not None:
            extra.append(SwingBound(self.swing_bound))
        if self.taut_window is not None:
            extra.append(TautWindow(*self.taut_window))
        return cons[:-1] + extra + cons[-1:]  # the status stays last


# ---------------------------------------------------------------- scenario
class Scenario(ScenarioBase):
    """Quadrotors lifting one payload on cables."""

    kind: Literal["cable_team"] = "cable_team"
    sim: CableSimSection
    quadrotor: QuadrotorSection = QuadrotorSection()
    cables: list[CableEntry] = Field(
        default_factory=lambda: [
            CableEntry(attachment=[0.4 * sx, 0.3 * sy, 0.05])
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
        ],
        min_length=1,
        max_length=12,
        description="One entry per vehicle (default: four, at the corners of the box top).",
    )
    payload: PayloadSection = PayloadSection()
    trajectory: TrajectorySection = TrajectorySection()
    controller: ControllerSection = ControllerSection()
    wind: WindSection = WindSection()
    uncertainty: CableUncertaintySection = CableUncertaintySection()
    requirements: CableRequirementsSection = CableRequirementsSection()
    ground_z: float = Field(0.0, description="Ground height [m].")

    controller_types = ("sdre", "geometric")
    plugin_roles: ClassVar[dict[str, tuple[str, ...]]] = {"controller": controller_types}
    default_ground_z = 0.0
    default_error_bound = 0.3  # m, [P]: a payload swinging on cables (docs/cables.md)
    envelope_kind = "rotor_envelope"  # rotors are limited in speed, not torque

    @model_validator(mode="after")
    def _layout(self):
        if self.payload.shape == "point":
            for i, c in enumerate(self.cables):
                if any(v != 0.0 for v in c.attachment):
                    raise ValueError(f"cables[{i}].attachment = (0, 0, 0) on a point-mass payload")
        w = self.controller.allocation_weights
        if w is not None and len(w) != len(self.cables):
            raise ValueError(f"controller.allocation_weights: one per cable ({len(self.cables)})")
        return self

    # --------------------------------------------------------------- protocol
    @property
    def payload_kg(self) -> float:
        return self.payload.mass

    def with_payload(self, mass_kg: float) -> Self:
        return self.model_copy(
            update={"payload": self.payload.model_copy(update={"mass": float(mass_kg)})}
        )

    def random_sources(self) -> tuple[str, ...]:
        out: list[str] = []
        if any(v > 0 for v in self.uncertainty.values().values()):
            out.append("uncertainty")
        w = self.wind
        if (w.type == "dryden" or w.turbulence) and any(s > 0 for s in w.sigma):
            out.append("wind")
        return tuple(out)

    def true_params(self, nominal: CableTeamParams) -> CableTeamParams:
        """The plant's team: ``nominal`` perturbed by ``[uncertainty]`` (seeded by ``seed``;
        ``nominal`` itself when every half-width is 0)."""
        unc = CableUncertainty(**self.uncertainty.values())
        if not any(v > 0 for v in dataclasses.astuple(unc)):
            return nominal
        return perturb_cable_team(nominal, np.random.default_rng(self.seed), unc)

    def with_controller(self, name: str) -> Self:
        if name == self.controller.type:
            return self
        if name not in self.controller_types:
            raise ConfigError("controller.type", " or ".join(self.controller_types), name)
        # a plugin's [controller.params] are its own: the built-in gets none
        over = {"controller.type": name, "controller.params": {}}
        return with_overrides(self, over)  # type: ignore[return-value]

    # ---------------------------------------------------------------- builders
    def team_params(self) -> CableTeamParams:
        """The nominal team (ConfigError naming the field for a bad layout)."""
        quad = self.quadrotor.params()
        pl = self.payload.payload()
        off = np.asarray(self.payload.com_offset, float)
        cables = tuple(
            Cable(c.length, tuple(np.asarray(c.attachment, float) - off), c.stiffness, c.damping)
            for c in self.cables
        )
        return CableTeamParams((quad,) * len(cables), cables, pl, ground_z=self.ground_z)

    def gains(self, params: CableTeamParams) -> CableGains:
        return self.controller.build(rest_height=self.ground_z + params.payload.rest_height)

    def prepare(self) -> Prepared:
        params = self.team_params()
        true = self.true_params(params)
        plant = CableTeam(true)
        gains = self.gains(params)
        w = self.controller.allocation_weights
        sdre = SDRECableController(params, gains, None if w is None else np.array(w))
        traj = self.trajectory.build()
        wind = self.wind.build(np.random.default_rng([self.seed, 1]))
        if self.controller.type == "geometric":
            controller: Any = GeometricCableController(params, gains)
        elif self.controller.is_plugin:
            ctx = BuildContext(
                self.kind, params, plant, traj, self.sim.dt_control, self.seed, disturbance=wind
            )
            controller = build_plugin(
                self.controller.type, "controller", "controller.type", ctx, self.controller.params
            )
        else:
            controller = sdre
        start = controller if hasattr(controller, "nominal_directions") else sdre
        x0 = self.initial_state(true, plant, start)
        meta = {
            "controller": self.controller.type,
            "payload_kg": self.payload.mass,
            "seed": self.seed,
            "n_quadrotors": params.n,
            "policy": "cooperative" if not self.controller.is_plugin else "plugin",
        }
        return Prepared(
            plant,
            controller,
            traj,
            x0,
            self.sim.settings(),
            disturbance=wind,
            metadata=meta,
            finalize=lambda res: cable_metrics(res, plant, wind),
        )

    def initial_state(self, params: CableTeamParams, plant: CableTeam, controller):
        """Payload at rest at the first waypoint; each vehicle hovering above its
        attachment along the cable direction the controller's allocation asks for
        (:meth:`~cooplift.controllers.cable.GeometricCableController.nominal_directions`),
        ``start_slack`` short of its length (``params``: the plant's, true, team)."""
        w0 = self.trajectory.waypoints[0]
        z_rest = self.ground_z + params.payload.rest_height
        pL = np.array([w0[0], w0[1], max(w0[2], z_rest)])
        c, s = math.cos(w0[3]), math.sin(w0[3])
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        qL = np.array([math.cos(w0[3] / 2), 0.0, 0.0, math.sin(w0[3] / 2)])
        dirs = controller.nominal_directions(R)
        pq = [
            pL + R @ params.attachments[k] + (c.length - e.start_slack) * dirs[k]
            for k, (e, c) in enumerate(zip(self.cables, params.cables, strict=True))
        ]
        x = cable_team_state(np.array(pq), pL, payload_quaternion=qL)
        hover = np.repeat([q.hover_speed for q in params.quadrotors], 4)
        return plant.initial_state(x, hover)


# ------------------------------------------------------------------ metrics
def cable_metrics(res: SimulationResult, plant: CableTeam, wind) -> None:
    """Tensions, swing and flags at every sample into ``res.extras``; event counts,
    tension and swing extremes, the constraint residual into ``res.extra_metrics``."""
    n = plant.n
    N = res.time.size
    T = np.zeros((N, n))
    swing = np.zeros((N, 1))
    resid = 0.0
    for k in range(N):
        x = res.states[k]
        T[k] = plant.tensions(res.time[k], x, res.input_applied[k], wind.force(res.time[k], x))
        swing[k, 0] = plant.swing_angle(x)
        g = plant.geometry(x)
        taut = x[BODY * (n + 1) : BODY * (n + 1) + n] > 0.5
        if np.any(taut & ~plant.params.elastic):
            resid = max(resid, float(np.max(np.abs(g.phi[taut & ~plant.params.elastic]))))
    flags = res.states[:, BODY * (n + 1) : BODY * (n + 1) + n] if N else np.zeros((0, n))
    res.extras["cable.tension"] = T
    res.extras["cable.swing"] = swing
    res.extras["cable.taut"] = flags.copy()
    ev = plant.events
    kinds = [e.kind for e in ev]
    m = res.extra_metrics
    m["taut_events"] = kinds.count("taut")
    m["slack_events"] = kinds.count("slack")
    m["liftoff_times_s"] = [e.time for e in ev if e.kind == "liftoff"]
    m["touchdown_times_s"] = [e.time for e in ev if e.kind == "touchdown"]
    m["events"] = [
        {"time_s": e.time, "kind": e.kind, "cable": e.cable, "impulse_Ns": e.impulse} for e in ev
    ]
    m["max_tension_N"] = float(np.max(T)) if N else math.nan
    m["max_swing_rad"] = float(np.max(swing)) if N else math.nan
    m["max_constraint_residual_m"] = resid
    if N:
        en = res.error_norm()
        m["max_position_error_m"] = float(np.max(en))
        m["rms_position_error_m"] = float(np.sqrt(np.mean(en**2)))
        m["final_position_error_m"] = float(en[-1])
        m["rotor_saturated_fraction"] = float(np.mean(np.any(res.saturated, axis=1)))
    m["controller"] = res.metadata.get("controller")
    m["payload_kg"] = res.metadata.get("payload_kg")
