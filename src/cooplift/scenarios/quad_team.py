"""Scenario kind ``quad_team``: quadrotors rigidly grasping one payload (Paper A).

Two modes:

* ``mode = "carry"``: the team (composite rigid body, full 3-D rotation) carries
  the payload along ``[trajectory]`` under ``[wind]``; the controller is
  decentralised (models.md §2 A2) unless ``controller.type = "lqr"`` (centralised), or a
  plugin controller of the whole team (:mod:`cooplift.plugins`).
* ``mode = "grasp"``: every quadrotor starts from its own position and attitude
  (``quadrotors[k].start_offset``, ``start_attitude``) and flies, separately
  simulated, a rest-to-rest quintic of the common duration ``grasp.duration`` to
  its grasp point on the payload resting at ``grasp.payload_position``.  The
  result's ``arrival_time_spread_s`` is the spread of the instants at which the
  vehicles enter (and stay in) a ball of radius ``grasp.arrival_radius``
  around their grasp points.
* ``mode = "mission"``: Paper A's whole mission in one run -- approach on
  time-scaled references to one commanded contact time, inelastic grasp, lift off
  the ground, carry along ``[trajectory]``, put down, release, hover
  (``[mission]``; see :mod:`cooplift.scenarios.quad_mission`).

The plant uses parameters perturbed by ``[uncertainty]`` (seeded), the
controller the nominal ones.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, ClassVar, Literal, Self

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from cooplift.controllers.quad_lqr import hover_lqr_law
from cooplift.controllers.quad_sdre import (
    CascadedSDRELaw,
    DecentralisedTeamController,
    EulerModel,
    QuadrotorController,
    SDREWeights,
    SensorNoise,
    SwarmController,
)
from cooplift.controllers.rosmc import ROSMCLaw, SlidingParams, chattering_index
from cooplift.disturbances import (
    ConstantWind,
    DiscreteGust,
    DrydenTurbulence,
    NoDisturbance,
    SumWind,
    perturb_quadrotor,
    perturb_team,
)
from cooplift.disturbances.uncertainty import QuadUncertainty
from cooplift.errors import ConfigError
from cooplift.plants.quad_team import (
    Attachment,
    Payload,
    QuadTeam,
    TeamParams,
    euler_from_quaternion,
    quaternion_from_euler,
    rotation_matrix,
    team_state,
)
from cooplift.plants.quadrotor import (
    PRESETS,
    QuadrotorParams,
    QuadSwarm,
    hover_state,
    motor_available_torque,
    motor_torque,
)
from cooplift.plugins import BuildContext, build_plugin
from cooplift.protocols import Disturbance
from cooplift.scenarios.base import Prepared, ScenarioBase, SimSection, Strict, with_overrides
from cooplift.scenarios.derive import section_of
from cooplift.scenarios.quad_mission import MissionSection
from cooplift.scenarios.sections import ComponentSection
from cooplift.sim import SimulationResult
from cooplift.trajectories.spatial import HoldPose, QuinticPose, Spiral, Stacked

__all__ = ["Scenario", "case_metrics"]

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
NonNeg3 = Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=3, max_length=3)]
Pos3 = Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=3, max_length=3)]
Pose = Annotated[list[float], Field(min_length=4, max_length=4)]
SENSOR_FIELDS = ("position", "velocity", "attitude", "rate")


#: Ranges of the ``[quadrotor]`` overrides (every element of a list).
QUAD_BOUNDS: dict[str, dict[str, float]] = {
    "mass": {"gt": 0},
    "arm_length": {"gt": 0},
    "inertia": {"gt": 0},
    "thrust_coefficient": {"gt": 0},
    "drag_coefficient": {"gt": 0},
    "angular_drag": {"ge": 0},
    "translational_drag": {"ge": 0},
    "motor_stall_torque": {"gt": 0},
    "motor_no_load_speed": {"gt": 0},
    "rotor_speed_limit": {"gt": 0},
}


class QuadrotorSection(
    section_of(  # type: ignore[misc]  # a base built at run time
        QuadrotorParams,
        exclude=("rotor_inertia", "gravity"),
        bounds=QUAD_BOUNDS,
        optional=True,
        optional_doc="Default: the preset's value.",
    )
):
    """``[quadrotor]``: parameters shared by every vehicle (a preset plus overrides).

    Every override is a field of :class:`~cooplift.plants.quadrotor.QuadrotorParams`.
    """

    preset: Literal["B", "Z"] = Field("B", description="Parameter set (models.md §1): B or Z.")

    def params(self) -> QuadrotorParams:
        given = {k: v for k, v in self.values().items() if v is not None}
        return dataclasses.replace(PRESETS[self.preset], **given)


class QuadrotorPlacement(Strict):
    """``[[quadrotors]]``: one vehicle's grasp point and (grasp mode) start pose."""

    position: Vec3 = Field(description="Grasp point in the payload frame, from its centre [m].")
    yaw: float = Field(0.0, description="Yaw of the vehicle relative to the payload [rad].")
    start_offset: Vec3 = Field(
        [0.0, 0.0, 0.0], description="Grasp mode: start position minus grasp point [m]."
    )
    start_attitude: Vec3 = Field(
        [0.0, 0.0, 0.0], description="Grasp mode: start (phi, theta, psi) [rad]."
    )
    start_velocity: Vec3 = Field([0.0, 0.0, 0.0], description="Mission mode: start velocity [m/s].")


class PayloadSection(
    section_of(  # type: ignore[misc]  # a base built at run time
        Payload,
        only=("mass", "translational_drag"),
        bounds={"mass": {"ge": 0, "le": 1e3}, "translational_drag": {"ge": 0}},
    )
):
    """``[payload]``: the carried object (mass and drag: the fields of Payload)."""

    shape: Literal["cross", "custom"] = Field(
        "cross", description="cross: two crossed uniform bars; custom: give inertia."
    )
    half_length: float = Field(0.5, gt=0, description="Cross: half-length of each bar [m].")
    inertia: NonNeg3 | None = Field(None, description="custom: principal moments [kg m^2].")

    @model_validator(mode="after")
    def _inertia_given(self):
        if self.shape == "custom" and self.inertia is None:
            raise ValueError("shape = 'custom' needs payload.inertia")
        return self

    def payload(self) -> Payload:
        if self.shape == "cross":
            ip = self.mass * self.half_length**2 / 6.0
            inertia = (ip, ip, 2 * ip)
        else:
            inertia = tuple(self.inertia)  # type: ignore[assignment, arg-type]
        return self.build(inertia=inertia)


class TrajectorySection(Strict):
    """``[trajectory]`` of the payload centre (carry mode)."""

    type: Literal["spiral", "point_to_point", "hold"] = Field("spiral", description="Path type.")
    radius: float = Field(1.0, ge=0, description="spiral: radius [m].")
    angular_rate: float = Field(0.5, description="spiral: rate [rad/s].")
    z0: float = Field(1.0, description="spiral: start height [m].")
    climb: float = Field(0.1, description="spiral: climb rate [m/s].")
    center: Annotated[list[float], Field(min_length=2, max_length=2)] = Field(
        [0.0, 0.0], description="spiral: centre (x, y) [m]."
    )
    start: Pose = Field([0.0, 0.0, 0.0, 0.0], description="point_to_point / hold: (x, y, z, psi).")
    goal: Pose = Field([1.0, 1.0, 2.0, 0.0], description="point_to_point: (x, y, z, psi).")
    duration: float = Field(10.0, gt=0, description="point_to_point: quintic duration [s].")
    yaw: float = Field(0.0, description="spiral: heading [rad].")

    def build(self):
        if self.type == "spiral":
            return Spiral(
                self.radius, self.angular_rate, self.z0, self.climb, self.center, self.yaw
            )
        if self.type == "point_to_point":
            return QuinticPose(self.start, self.goal, self.duration)
        return HoldPose(self.start)


#: Ranges of a ``[controller.rotational]`` / ``[controller.translational]`` value.
SLIDING_BOUNDS: dict[str, dict[str, float]] = {
    "k_s": {"ge": 0},
    "eta0": {"ge": 0},
    "disturbance_bound": {"ge": 0},
    "boundary_layer": {"gt": 0},
}


class SlidingSection(section_of(SlidingParams, bounds=SLIDING_BOUNDS)):  # type: ignore[misc]
    """Switching term of one ROSMC subsystem (``[controller.rotational]``; models.md §4)."""

    def params(self) -> SlidingParams:
        return self.build()


class TranslationalSliding(SlidingSection):
    """``[controller.translational]``: the position subsystem's switching term, calibrated.

    models.md §4 proposes k_s = 2, eta0 = 0.1, Phi = 0.05 (slope k_s + eta0/Phi = 4 1/s inside
    the layer); linearised at hover that leaves the position/attitude cascade with a mode
    of damping ratio 0.006 (:func:`cooplift.controllers.rosmc.cascade_modes`), which rings
    for tens of seconds.  The default is slope 1 1/s (damping >= 0.30); `reproduce
    paper-a` also runs the proposed values.
    """

    k_s: float = Field(0.5, ge=0, description="Reaching gain [1/s] (models.md §4: 2; calibrated).")
    eta0: float = Field(0.05, ge=0, description="Switching margin eta_0 (models.md §4: 0.1).")
    boundary_layer: float = Field(0.1, gt=0, description="Boundary layer Phi (models.md §4: 0.05).")


class QuadSimSection(SimSection):
    """``[sim]`` of a quadrotor team: a 5 ms control period by default."""

    dt_control: float = Field(
        0.005, gt=0, le=1.0, description="Control period [s]; SDRE solved every step."
    )


class NoiseSection(section_of(SensorNoise, bounds={k: {"ge": 0} for k in SENSOR_FIELDS})):  # type: ignore[misc]
    """``[controller.sensor_noise]``: per-quadrotor measurement noise (1 sigma)."""


#: The models.md §4 weight-rule bandwidths a scenario sets (``q_p`` only scales P).
BANDWIDTHS = ("attitude_bandwidth", "position_bandwidth", "yaw_bandwidth")


class ControllerSection(
    section_of(SDREWeights, only=BANDWIDTHS, bounds={k: {"gt": 0} for k in BANDWIDTHS}),  # type: ignore[misc]
    ComponentSection,
):
    """``[controller]``: rosmc (default), sdre (nominal) or lqr (centralised, hover gains).

    The bandwidths are fields of :class:`~cooplift.controllers.quad_sdre.SDREWeights`.

    ``type`` may also name a plugin controller of the whole team (carry mode;
    ``"package.module:factory"`` or a name in the ``cooplift.controllers``
    entry-point group, :mod:`cooplift.plugins`): its factory gets the nominal
    :class:`~cooplift.plants.quad_team.TeamParams` as ``context.model`` and its
    own ``[controller.params]``; it runs compiled when it offers a kernel (e.g.
    ``examples/plugins/quad_geometric.py``), as Python otherwise, and the fields below
    are not used.
    """

    role = "controller"
    builtins = ("rosmc", "sdre", "lqr")

    type: str = Field(
        "rosmc",
        description="Controller: rosmc, sdre, lqr, or a plugin ('package.module:factory' or "
        "a name registered in the cooplift.controllers entry-point group; carry mode).",
    )
    attitude_rate_feedforward: bool = Field(
        False, description="Use filtered differences of the desired roll/pitch as desired rates."
    )
    max_tilt: float = Field(0.6, gt=0, lt=1.5, description="Largest commanded tilt [rad] ([P]).")
    allocation_weights: Annotated[
        list[Annotated[float, Field(gt=0)]], Field(min_length=4, max_length=4)
    ] = Field([1.0, 1.0, 1.0, 1.0], description="(w_F, w_M, w_M, w_psi) of W_q (models.md §2).")
    translational: TranslationalSliding = TranslationalSliding()
    rotational: SlidingSection = SlidingSection()
    sensor_noise: NoiseSection = NoiseSection()
    riccati_hold_steps: int = Field(0, ge=0, description="Failed solves that reuse the last P.")

    @model_validator(mode="after")
    def _lqr_reads_the_true_state(self):
        nz = self.sensor_noise
        if self.type == "lqr" and (nz.position or nz.velocity or nz.attitude or nz.rate):
            raise ValueError(
                "no sensor_noise with type = 'lqr': the centralised baseline reads the true "
                "state (use rosmc or sdre for per-vehicle noisy sensing)"
            )
        return self


class WindSection(Strict):
    """``[wind]``: none, constant, gust (models.md §4 1-cos) or dryden; ``turbulence`` adds Dryden.

    No ``[wind]`` (or no ``type``) means no wind; the Paper A scenarios set the gust.
    """

    type: Literal["none", "constant", "gust", "dryden"] = Field(
        "none", description="Model (default: no wind)."
    )
    velocity: Vec3 = Field([0.0, 0.0, 0.0], description="constant: wind velocity [m/s].")
    amplitude: Vec3 = Field([3.0, 0.0, 0.0], description="gust: peak V_m [m/s].")
    start: float = Field(5.0, description="gust: t0 [s].")
    rise_time: float = Field(2.0, gt=0, description="gust: T_g [s].")
    end: float = Field(11.0, description="gust: t1, start of the decay [s].")
    sigma: NonNeg3 = Field([1.0, 1.0, 0.5], description="dryden: sigma_u,v,w [m/s].")
    length_scale: Pos3 = Field([200.0, 200.0, 50.0], description="dryden: L_u,v,w [m].")
    airspeed: float = Field(3.0, gt=0, description="dryden: mean airspeed V [m/s].")
    turbulence: bool = Field(False, description="Add Dryden turbulence to the gust/constant wind.")

    def build(self, rng: np.random.Generator) -> Disturbance:
        def dryden() -> DrydenTurbulence:
            return DrydenTurbulence(rng, self.sigma, self.length_scale, self.airspeed)

        if self.type == "none":
            return NoDisturbance(3)
        if self.type == "dryden":
            return dryden()
        if self.type == "constant":
            base: Disturbance = ConstantWind(self.velocity)
        else:
            base = DiscreteGust(self.amplitude, self.start, self.rise_time, self.end)
        return SumWind([base, dryden()]) if self.turbulence else base


class UncertaintySection(
    section_of(QuadUncertainty, bounds={k: {"ge": 0, "lt": 1} for k in ("mass", "inertia", "drag")})  # type: ignore[misc]
):
    """``[uncertainty]``: relative half-widths of uniform parametric errors (plant only).

    The keys are the fields of :class:`~cooplift.disturbances.uncertainty.QuadUncertainty`.
    """


class GraspSection(Strict):
    """``[grasp]``: the grasp phase (mode = grasp)."""

    payload_position: Vec3 = Field([0.0, 0.0, 0.0], description="Payload centre at rest [m].")
    duration: float = Field(5.0, gt=0, description="Common quintic duration of every approach [s].")
    arrival_radius: float = Field(
        0.01, gt=0, description="Arrived: within this of the grasp point [m]."
    )


class Scenario(ScenarioBase):
    """A team of quadrotors grasping or carrying one payload (Paper A)."""

    kind: Literal["quad_team"] = "quad_team"
    sim: QuadSimSection
    mode: Literal["carry", "grasp", "mission"] = Field(
        "carry", description="carry, grasp or mission (see module doc)."
    )
    quadrotor: QuadrotorSection = QuadrotorSection()
    quadrotors: list[QuadrotorPlacement] = Field(
        default_factory=lambda: [
            QuadrotorPlacement(position=[0.5, 0.0, 0.0]),
            QuadrotorPlacement(position=[0.0, 0.5, 0.0]),
            QuadrotorPlacement(position=[-0.5, 0.0, 0.0]),
            QuadrotorPlacement(position=[0.0, -0.5, 0.0]),
        ],
        min_length=1,
        description="One entry per vehicle (default: the models.md §2 cross, L_c = 0.5 m).",
    )
    payload: PayloadSection = PayloadSection()
    trajectory: TrajectorySection = TrajectorySection()
    controller: ControllerSection = ControllerSection()
    wind: WindSection = WindSection()
    uncertainty: UncertaintySection = UncertaintySection()
    grasp: GraspSection = GraspSection()
    mission: MissionSection = MissionSection()
    initial_attitude: Vec3 = Field(
        [0.0, 0.0, 0.0], description="carry: initial (phi, theta, psi) of the team [rad]."
    )
    initial_offset: Vec3 = Field(
        [0.0, 0.0, 0.0], description="carry: initial position minus the trajectory's start [m]."
    )

    controller_types = ("rosmc", "sdre", "lqr")
    plugin_roles: ClassVar[dict[str, tuple[str, ...]]] = {"controller": controller_types}
    default_ground_z = 0.0
    default_error_bound = 0.1  # m (models.md §8)
    envelope_kind = "rotor_envelope"  # rotors are limited in speed, not torque

    @field_validator("controller")
    @classmethod
    def _plugins_carry(cls, ctrl: ControllerSection, info: ValidationInfo) -> ControllerSection:
        mode = info.data.get("mode", "carry")
        if ctrl.is_plugin and mode != "carry":
            raise ValueError(
                f"a built-in controller in mode {mode!r}, which builds one per vehicle "
                "(a plugin controller runs in mode 'carry')"
            )
        return ctrl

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
        nz = self.controller.sensor_noise
        if any(getattr(nz, f) for f in SENSOR_FIELDS):
            out.append("controller.sensor_noise")
        return tuple(out)

    def with_controller(self, name: str) -> Self:
        if name == self.controller.type:  # its own, also a plugin's
            return self
        if name not in self.controller_types:
            raise ConfigError("controller.type", " or ".join(self.controller_types), name)
        # re-validated (model_copy would skip the validators that couple fields)
        # a plugin's [controller.params] are its own: the built-in gets none
        over = {"controller.type": name, "controller.params": {}}
        return with_overrides(self, over)  # type: ignore[return-value]

    # ---------------------------------------------------------------- builders
    def team_params(self) -> TeamParams:
        """Nominal team (raises ConfigError naming the field for a bad layout or payload)."""
        quad = self.quadrotor.params()
        atts = tuple(Attachment(tuple(q.position), q.yaw) for q in self.quadrotors)  # type: ignore[arg-type]
        return TeamParams(
            quadrotors=(quad,) * len(atts), attachments=atts, payload=self.payload.payload()
        )

    def _weights(self) -> SDREWeights:
        return self.controller.build()

    def law_factory(self, model: EulerModel):
        """The per-vehicle law of ``[controller]`` for a vehicle ``model`` (``make(i)``: vehicle i).

        The team controller, the mission's approach swarm and the carry all build their laws
        through it (the mission takes it as an argument).
        """
        c = self.controller
        w = self._weights()
        kw: dict[str, Any] = {
            "max_tilt": c.max_tilt,
            "riccati_hold_steps": c.riccati_hold_steps,
            "attitude_rate_feedforward": c.attitude_rate_feedforward,
        }
        if c.type == "rosmc":
            return lambda: ROSMCLaw(
                model,
                w,
                translational=c.translational.params(),
                rotational=c.rotational.params(),
                **kw,
            )
        if c.type == "sdre":
            return lambda: CascadedSDRELaw(model, w, **kw)
        return lambda: hover_lqr_law(model, w, **kw)

    def run(self, progress=None, *, keep_series: bool = True) -> SimulationResult:
        """As :meth:`ScenarioBase.run`; ``mode = "mission"`` runs the hybrid sequence of
        :func:`cooplift.scenarios.quad_mission.run_mission` (each of its closed loops on
        the engine ``sim.engine`` picks, ``metadata["engine"]`` saying which), judged
        against ``[requirements]`` as every run is.

        ``keep_series=False`` is accepted as for every kind; the team's extra metrics
        (and the mission's phase maps) read the series, so it is kept anyway and
        ``result.series_kept`` says so."""
        if self.mode == "mission":
            from cooplift.scenarios.quad_mission import run_mission

            res = run_mission(self, self.law_factory, progress)
            res.log_every = self.sim.log_every  # thins only what is saved and drawn
            return self.judge(res)
        return super().run(progress, keep_series=keep_series)

    def compiled_loop(self, prep: Prepared, *, keep_series: bool = True):
        """The loop composed of the components' kernels (:mod:`cooplift.sim.compiled.compose`);
        the mission (three runs joined by the grasp and release maps) picks the engine of
        each of its runs itself (:meth:`run`)."""
        if self.mode == "mission":
            return None, "mode = 'mission' picks the engine of each of its closed loops"
        return super().compiled_loop(prep, keep_series=keep_series)

    def prepare(self) -> Prepared:
        nominal = self.team_params()
        rng = np.random.default_rng(self.seed)
        unc = self.uncertainty
        wind = self.wind.build(np.random.default_rng([self.seed, 1]))
        meta = {
            "controller": self.controller.type,
            "payload_kg": self.payload.mass,
            "seed": self.seed,
            "mode": self.mode,
            "n_quadrotors": nominal.n,
        }
        if self.mode == "grasp":
            return self._prepare_grasp(nominal, rng, wind, meta)
        if self.mode == "mission":
            from cooplift.scenarios.quad_mission import prepare_approach

            return prepare_approach(self, self.law_factory)
        true = perturb_team(nominal, rng, **unc.values())
        plant = QuadTeam(true)
        traj = self.trajectory.build()
        if self.controller.is_plugin:
            ctx = BuildContext(
                self.kind, nominal, plant, traj, self.sim.dt_control, self.seed, disturbance=wind
            )
            controller = build_plugin(
                self.controller.type, "controller", "controller.type", ctx, self.controller.params
            )
        else:
            controller = DecentralisedTeamController(
                nominal,
                self.law_factory(EulerModel.from_team(nominal)),
                weights=tuple(self.controller.allocation_weights),
                noise=self.controller.sensor_noise.build(),
                rng=np.random.default_rng([self.seed, 2]),
                centralised=self.controller.type == "lqr",
            )
        r0 = traj(0.0)
        att = list(self.initial_attitude)
        att[2] += r0.position[3]
        # state holds the composite COM; the trajectory is of the payload centre
        R0 = rotation_matrix(quaternion_from_euler(*att))
        p0 = r0.position[:3] + np.asarray(self.initial_offset) + R0 @ nominal.com_offset
        x0 = team_state(p0, att)
        meta["policy"] = {
            "lqr": "centralised",
            "rosmc": "decentralised",
            "sdre": "decentralised",
        }.get(self.controller.type, "plugin")
        return Prepared(
            plant,
            controller,
            traj,
            x0,
            self.sim.settings(),
            disturbance=wind,
            metadata=meta,
            finalize=lambda res: res.extra_metrics.update(
                case_metrics(res, plant=plant, mode="carry", params=true)
            ),
        )

    def _prepare_grasp(self, nominal: TeamParams, rng, wind, meta) -> Prepared:
        unc = self.uncertainty
        quads_true = tuple(perturb_quadrotor(q, rng, **unc.values()) for q in nominal.quadrotors)
        plant = QuadSwarm(quads_true)
        base = np.asarray(self.grasp.payload_position, dtype=float)
        trajs, x0 = [], []
        for q in self.quadrotors:
            goal = np.append(base + np.asarray(q.position), q.yaw)
            start_pos = goal[:3] + np.asarray(q.start_offset)
            start = np.append(start_pos, q.start_attitude[2])
            trajs.append(QuinticPose(start, goal, self.grasp.duration))
            xq = hover_state(start_pos, q.start_attitude[2])
            xq[0], xq[2] = q.start_attitude[0], q.start_attitude[1]
            x0.append(xq)
        model = EulerModel.from_quadrotor(nominal.quadrotors[0])
        make = self.law_factory(model)
        controller = SwarmController(
            [QuadrotorController(nominal.quadrotors[0], make()) for _ in self.quadrotors]
        )
        meta["policy"] = "separate"
        goals = np.array([t.goal[:3] for t in trajs])
        radius = self.grasp.arrival_radius
        return Prepared(
            plant,
            controller,
            Stacked(trajs),
            np.concatenate(x0),
            self.sim.settings(),
            disturbance=wind,
            metadata=meta,
            finalize=lambda res: res.extra_metrics.update(
                case_metrics(
                    res,
                    plant=plant,
                    mode="grasp",
                    params=quads_true,
                    goals=goals,
                    radius=radius,
                    duration=self.grasp.duration,
                )
            ),
        )


# ------------------------------------------------------------------ metrics
def _attitudes(res: SimulationResult, mode: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Actual and reference Euler angles, (N, k, 3) each."""
    X = res.states
    if mode == "carry":
        act = np.array([euler_from_quaternion(x[6:10]) for x in X])[:, None, :]
        ref = res.extras.get("attitude_ref")
        ref = np.full_like(act, np.nan) if ref is None else ref[:, None, :]
        return act, ref
    act = np.stack([X[:, 12 * k + np.array([0, 2, 4])] for k in range(n)], axis=1)
    ref = np.stack(
        [res.extras.get(f"q{k}.attitude_ref", np.full((X.shape[0], 3), np.nan)) for k in range(n)],
        axis=1,
    )
    return act, ref


def case_metrics(
    res: SimulationResult,
    *,
    plant,
    mode: str,
    params,
    goals: np.ndarray | None = None,
    radius: float = 0.02,
    duration: float = 0.0,
) -> dict[str, Any]:
    """The Paper A metrics of one run (schema in docs/paper_a.md)."""
    out: dict[str, Any] = {}
    if res.time.size == 0:
        return out
    dt = float(res.time[1] - res.time[0]) if res.time.size > 1 else 0.0
    if mode == "carry":
        en = res.error_norm()
    else:
        n = len(params)
        E = res.task_error.reshape(len(res.time), n, 3)
        en = np.max(np.linalg.norm(E, axis=2), axis=1)
    out["max_position_error_m"] = float(np.max(en))
    out["rms_position_error_m"] = float(np.sqrt(np.mean(en**2)))
    late = res.time >= 5.0
    out["max_position_error_after_5s_m"] = float(np.max(en[late])) if np.any(late) else math.nan
    out["rms_position_error_after_5s_m"] = (
        float(np.sqrt(np.mean(en[late] ** 2))) if np.any(late) else math.nan
    )
    out["final_position_error_m"] = float(en[-1])
    nq = len(params.quadrotors) if mode == "carry" else len(params)
    act, ref = _attitudes(res, mode, nq)
    d = act - ref
    d[..., 2] = (d[..., 2] + math.pi) % (2 * math.pi) - math.pi
    out["max_attitude_error_rad"] = (
        float(np.nanmax(np.abs(d))) if np.any(np.isfinite(d)) else math.nan
    )
    out["max_tilt_rad"] = float(np.max(np.abs(act[..., :2])))
    if mode == "carry":
        out["max_body_rate_rad_s"] = float(np.max(np.linalg.norm(res.states[:, 10:13], axis=1)))
    W = res.input_applied
    out["max_rotor_speed_rad_s"] = float(np.max(W))
    out["min_rotor_speed_rad_s"] = float(np.min(W))
    out["rotor_speed_limit_rad_s"] = float(np.max(res.input_upper))
    out["rotor_saturated_fraction"] = float(np.mean(np.any(res.saturated, axis=1)))
    out["rotor_clipped_samples"] = int(np.sum(np.any(res.saturated, axis=1)))
    # what clipping did to the delivered wrench (carry: composite wrench)
    if mode == "carry":
        Wm = plant.consts.wrench_map
        cmd2 = np.sign(res.input_commanded) * res.input_commanded**2
        dw = (W**2 - cmd2) @ Wm.T
        out["max_wrench_clip_error"] = {
            "force_N": float(np.max(np.abs(dw[:, 0]))),
            "torque_Nm": float(np.max(np.linalg.norm(dw[:, 1:], axis=1))),
        }
    # motor torque against the torque-speed envelope (models.md §8 C1)
    quads = params.quadrotors if mode == "carry" else params
    qp = quads[0]
    wdot = np.gradient(W, res.time, axis=0) if W.shape[0] > 2 else np.zeros_like(W)
    tau = motor_torque(W, wdot, qp)
    avail = motor_available_torque(W, qp)
    out["max_motor_torque_Nm"] = float(np.max(tau))
    out["motor_envelope_exceeded_fraction"] = float(np.mean(np.any(tau > avail, axis=1)))
    # chattering of the commanded rotor speeds
    if dt > 0:
        out["chattering_rad_s2"] = chattering_index(res.input_commanded, dt) / W.shape[1]
    s_keys = [k for k in res.extras if k.endswith("s_trans") or k.endswith("s_rot")]
    if s_keys:
        out["max_abs_sliding"] = {k: float(np.nanmax(np.abs(res.extras[k]))) for k in s_keys}
    if mode == "grasp" and goals is not None:
        n = len(params)
        P = res.task.reshape(len(res.time), n, 3)
        dist = np.linalg.norm(P - goals[None, :, :], axis=2)
        arrivals = []
        for k in range(n):
            outside = np.nonzero(dist[:, k] > radius)[0]
            if outside.size == 0:
                arrivals.append(0.0)
            elif outside[-1] == len(res.time) - 1:
                arrivals.append(math.nan)
            else:
                arrivals.append(float(res.time[outside[-1] + 1]))
        arr = np.array(arrivals)
        out["arrival_times_s"] = [None if math.isnan(a) else a for a in arrivals]
        out["arrival_radius_m"] = radius
        out["planned_arrival_s"] = duration
        out["arrival_time_spread_s"] = (
            float(np.max(arr) - np.min(arr)) if np.all(np.isfinite(arr)) else None
        )
    out["controller"] = res.metadata.get("controller")
    out["payload_kg"] = res.metadata.get("payload_kg")
    out["seed"] = res.metadata.get("seed")
    return out
