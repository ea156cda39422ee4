"""Scenario kind ``arm_team``: N URDF arms rigidly holding one object along a path in SE(3).

``[[arms]]`` names each arm's URDF (a file, or a robot shipped by
``example-robot-data``: see :data:`cooplift.plants.urdf_model.ROBOTS`), its base
pose, its tip frame and its grasp on the object (the tip frame's pose in the
object's frame, whose origin is the centre of mass).  ``[object]`` gives the mass,
box size and inertia; ``[path]`` the waypoints, moved through rest to rest.  The
initial configuration is solved from the grasps by inverse kinematics.  The plant
is the exact closed chain (:mod:`cooplift.plants.arm_team`); the controllers
(``controller.type``) are ``sdre`` and ``computed_torque``
(:mod:`cooplift.controllers.arm_team`), ``robust_sdre`` and ``miss``
(:mod:`cooplift.controllers.arm_team_robust`) or a plugin, under the ``team`` or
``independent`` policy.  ``[uncertainty]`` perturbs the plant's link masses, link
inertias and joint friction (:mod:`cooplift.plants.arm_team_uncertainty`); the
controllers keep the nominal model.  See ``docs/arm_team.md``.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal, Self

import numpy as np
from pydantic import Field

from cooplift.errors import ConfigError
from cooplift.plugins import BuildContext, build_plugin
from cooplift.scenarios.base import Prepared, ScenarioBase, Strict, with_overrides
from cooplift.scenarios.sections import ComponentSection, Pos3, PosFloat

__all__ = ["Scenario"]

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]

_REFERENCE_CACHE: dict[str, object] = {}


class Pose(Strict):
    """A pose: position [m] and URDF roll-pitch-yaw [rad] (``R = Rz(y) Ry(p) Rx(r)``)."""

    xyz: Vec3 = Field([0.0, 0.0, 0.0], description="Position [m].")
    rpy: Vec3 = Field([0.0, 0.0, 0.0], description="Roll, pitch, yaw [rad].")

    def matrix(self):
        from cooplift.plants.arm_team import rpy_matrix

        return rpy_matrix(self.rpy), np.array(self.xyz, dtype=float)


class ArmEntry(Strict):
    """``[[arms]]``: one arm."""

    urdf: str = Field(
        description="A URDF file, or a robot of example-robot-data: panda, ur3, ur5, ur10, "
        "kinova, xarm7 (the 'urdf' extra)."
    )
    tip: str | None = Field(None, description="Tip frame (default: the robot's flange/TCP).")
    base: Pose = Field(Pose(), description="Base pose in the world.")
    grasp: Pose = Field(description="Tip frame's pose in the object's frame.")
    seed: list[float] | None = Field(None, description="Start of the initial IK [rad].")


class ObjectEntry(Strict):
    """``[object]``: the rigid object the arms hold."""

    mass: float = Field(3.0, ge=0, le=1e3, description="Mass [kg].")
    size: Pos3 = Field([0.2, 0.3, 0.15], description="Box edge lengths [m].")
    inertia: list[float] | None = Field(
        None,
        description="Principal moments [kg m^2] about the centre of mass (default: uniform box).",
    )


class TeamPath(Strict):
    """``[path]``: the object's path, rest to rest through waypoints."""

    waypoints: Annotated[list[Pose], Field(min_length=2)] = Field(
        description="Object poses (centre of mass), the first one the start."
    )
    t_start: float = Field(0.5, ge=0, description="Hold before the move [s].")
    duration: PosFloat = Field(4.0, description="Length of the move [s].")


class TeamController(ComponentSection):
    """``[controller]``: which law, which policy, and its gains.

    ``type`` may also name a plugin controller; its factory gets the nominal
    :class:`~cooplift.controllers.arm_team.TeamDesignModel` as ``context.model``.
    """

    role = "controller"
    builtins = ("sdre", "computed_torque", "robust_sdre", "miss")

    type: str = Field(
        "sdre",
        description="sdre, computed_torque, robust_sdre (models.md §5), miss (§7), or a plugin.",
    )
    policy: Literal["team", "independent"] = Field(
        "team",
        description="team: one Riccati equation, the object's inertia coupling the arms; "
        "independent: one per arm, each carrying 1/N of it.",
    )
    q_position: PosFloat = Field(400.0, description="SDRE weight on joint errors [1/rad^2].")
    q_velocity: float = Field(4.0, ge=0, description="SDRE weight on joint rate errors.")
    r: PosFloat = Field(
        100.0,
        description="SDRE weight on torques relative to their effort limits: R = diag(r / "
        "effort^2) (a wrist's small torques cost as much as a shoulder's large ones).",
    )
    kp: PosFloat = Field(100.0, description="Computed torque: position gain [1/s^2].")
    kd: PosFloat = Field(20.0, description="Computed torque: rate gain [1/s].")
    riccati_hold_steps: int = Field(0, ge=0, description="Failed solves that may reuse a gain.")
    a: PosFloat = Field(15.0, description="Robust SDRE: design parameter a (Paper B: 15).")
    b: PosFloat = Field(30.0, description="Robust SDRE: design parameter b (Paper B: 30).")
    c: PosFloat = Field(
        5.0,
        description="Robust SDRE: design parameter c (Paper B: 5); Qhat = Q / c^2, so that "
        "c^2 Qhat is the SDRE's weight.",
    )
    alpha: PosFloat = Field(0.5, description="Robust SDRE: scale of the unmatched channel.")
    vertices: Literal["all", "upper"] = Field(
        "all", description="Robust SDRE: the uncertainty box's vertices for H, M."
    )
    bound: Literal["dominant", "elementwise"] = Field(
        "dominant", description="Robust SDRE: how the vertices' worst case becomes H, M."
    )
    k_sigma: PosFloat = Field(
        0.05, description="MiSS: switching gain of each joint, relative to its effort limit."
    )
    phi: PosFloat = Field(0.02, description="MiSS: boundary-layer width [N m s].")


class TeamUncertainty(Strict):
    """``[uncertainty]``: relative errors of the plant's arms (the controllers stay nominal).

    Each link's mass, each link's inertia and each joint's friction are scaled by
    ``1 + gamma``, ``gamma = U[0, 1) * bound`` drawn per joint from ``seed`` (one-sided, as
    Paper B draws its errors).  The robust SDRE's bounds cover the same box.
    """

    mass: float = Field(0.0, ge=0, le=10, description="Bound of each link's relative mass error.")
    inertia: float = Field(
        0.0, ge=0, le=10, description="Bound of each link's relative inertia error."
    )
    friction: float = Field(
        0.0, ge=0, le=10, description="Bound of each joint's relative friction error."
    )
    seed: int | None = Field(None, ge=0, description="Seed of the draw; default: scenario seed.")

    def errors(self):
        """The bounds as :class:`~cooplift.plants.arm_team_uncertainty.TeamParameterErrors`."""
        from cooplift.plants.arm_team_uncertainty import TeamParameterErrors

        return TeamParameterErrors(self.mass, self.inertia, self.friction)

    def sources(self) -> tuple[str, ...]:
        """``("uncertainty",)`` when some bound is non-zero, else ``()``."""
        return ("uncertainty",) if max(self.mass, self.inertia, self.friction) > 0 else ()


#: The Panda's "ready" configuration in Franka's own examples [rad].
PANDA_READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]


def _default_arms() -> list[ArmEntry]:
    """The kind's default team: built-in ``two-panda-box``'s two Pandas, facing each other."""
    h = math.pi / 2
    return [
        ArmEntry(
            urdf="panda",
            base=Pose(xyz=[0.0, -0.55, 0.0], rpy=[0.0, 0.0, h]),
            grasp=Pose(xyz=[0.0, -0.15, 0.0], rpy=[-h, 0.0, 0.0]),
            seed=PANDA_READY,
        ),
        ArmEntry(
            urdf="panda",
            base=Pose(xyz=[0.0, 0.55, 0.0], rpy=[0.0, 0.0, -h]),
            grasp=Pose(xyz=[0.0, 0.15, 0.0], rpy=[-h, 0.0, math.pi]),
            seed=PANDA_READY,
        ),
    ]


def _default_path() -> TeamPath:
    """``two-panda-box``'s path: 0.4 m along x while turning 30 degrees about z."""
    return TeamPath(
        waypoints=[
            Pose(xyz=[-0.2, 0.0, 0.45], rpy=[0.0, 0.0, 0.0]),
            Pose(xyz=[0.2, 0.0, 0.45], rpy=[0.0, 0.0, math.radians(30.0)]),
        ]
    )


class Scenario(ScenarioBase):
    """N URDF arms carrying one object."""

    kind: Literal["arm_team"] = "arm_team"
    arms: Annotated[list[ArmEntry], Field(min_length=1, max_length=8)] = Field(
        default_factory=_default_arms, description="The arms (default: two Pandas)."
    )
    object: ObjectEntry = ObjectEntry()
    path: TeamPath = Field(default_factory=_default_path, description="The object's path.")
    controller: TeamController = TeamController()
    uncertainty: TeamUncertainty = TeamUncertainty()
    gravity: Vec3 = Field([0.0, 0.0, -9.81], description="Gravity [m/s^2].")
    saturation: bool = Field(True, description="Clip torques to the torque-speed envelope.")

    controller_types = ("sdre", "computed_torque", "robust_sdre", "miss")
    default_error_bound = 0.04  # m, as Paper B's arms (models.md §8)
    envelope_kind = "torque_envelope"
    policy_types: ClassVar[tuple[str, ...]] = ("independent", "team")
    plugin_roles: ClassVar[dict[str, tuple[str, ...]]] = {"controller": controller_types}

    # ------------------------------------------------------------------ contract
    @property
    def payload_kg(self) -> float:
        return self.object.mass

    def with_payload(self, mass_kg: float) -> Self:
        return self.model_copy(
            update={"object": self.object.model_copy(update={"mass": float(mass_kg)})}
        )

    def random_sources(self) -> tuple[str, ...]:
        return self.uncertainty.sources()

    def resolved_requirements(self, **overrides):
        """As every kind's, with each joint's URDF position limits as a constraint
        (``joint_limit[arm0.panda_joint5]``; a joint without finite limits has none)."""
        import dataclasses

        from cooplift.plants.urdf_model import read_urdf
        from cooplift.requirements import StateBound

        req = super().resolved_requirements()
        bounds, col = [], 0
        for k, a in enumerate(self.arms):
            model = read_urdf(a.urdf, a.tip, field=f"arms[{k}].urdf", tip_field=f"arms[{k}].tip")
            for j, joint in enumerate(model.joint_names):
                lo, hi = float(model.lower[j]), float(model.upper[j])
                if np.isfinite(lo) and np.isfinite(hi) and lo < hi:
                    bounds.append(StateBound(col + j, lo, hi, f"joint_limit[arm{k}.{joint}]"))
            col += model.n
        req = dataclasses.replace(req, state_bounds=tuple(bounds))
        return dataclasses.replace(req, **overrides) if overrides else req

    def plant_team(self, team):
        """The plant's team: ``team`` with this scenario's draw of ``[uncertainty]``."""
        from cooplift.plants.arm_team_uncertainty import scaled_team

        unc = self.uncertainty
        if not unc.sources():
            return team
        rng = np.random.default_rng(unc.seed if unc.seed is not None else self.seed)
        return scaled_team(team, unc.errors().draw(team.n, rng))

    def with_controller(self, name: str) -> Self:
        if name == self.controller.type:
            return self
        if name not in self.controller_types:
            raise ConfigError("controller.type", " or ".join(self.controller_types), name)
        return with_overrides(self, {"controller.type": name, "controller.params": {}})  # type: ignore[return-value]

    def with_policy(self, name: str) -> Self:
        if name not in self.policy_types:
            raise ConfigError("--policy", " or ".join(self.policy_types), name)
        return with_overrides(self, {"controller.policy": name})  # type: ignore[return-value]

    # ------------------------------------------------------------------ building
    def team(self):
        """The :class:`~cooplift.plants.arm_team.ArmTeam` of this scenario."""
        from cooplift.plants.arm_team import ArmTeam, TeamObject
        from cooplift.plants.urdf_model import read_urdf

        arms, grasps = [], []
        for k, a in enumerate(self.arms):
            model = read_urdf(a.urdf, a.tip, field=f"arms[{k}].urdf", tip_field=f"arms[{k}].tip")
            arms.append(model.placed(*a.base.matrix()))
            grasps.append(a.grasp.matrix())
            if a.seed is not None and len(a.seed) != model.n:
                raise ConfigError(f"arms[{k}].seed", f"{model.n} joint angles", len(a.seed))
        o = self.object
        obj = TeamObject(o.mass, tuple(o.size), None if o.inertia is None else tuple(o.inertia))
        return ArmTeam(arms, grasps, obj, gravity=self.gravity)

    def _path(self):
        from cooplift.trajectories.arm_team import ObjectPath

        poses = [w.matrix() for w in self.path.waypoints]
        return ObjectPath(
            [p for _, p in poses], [R for R, _ in poses], self.path.t_start, self.path.duration
        )

    def _reference(self, team, q0):
        import hashlib

        from cooplift.trajectories.arm_team import TeamJointReference

        # keyed on the built team (what the URDF files hold now, not their names), the
        # IK start and the path: an edited URDF or another start gives another reference
        h = hashlib.sha256(self.model_dump_json(include={"path", "gravity"}).encode())
        h.update(f"{self.sim.t_final!r} {self.object.size!r}".encode())
        for a in (team.topo, team.body, team.tips, team.tipR, team.tipp, team.gR, team.gp, q0):
            arr = np.ascontiguousarray(a)
            h.update(f"{arr.dtype}{arr.shape}".encode())
            h.update(arr.tobytes())
        key = h.hexdigest()
        ref = _REFERENCE_CACHE.get(key)
        if ref is None:
            ref = TeamJointReference(team, self._path(), q0, self.sim.t_final)
            if len(_REFERENCE_CACHE) > 8:
                _REFERENCE_CACHE.clear()
            _REFERENCE_CACHE[key] = ref
        return ref

    def build_controller(self, model):
        """The controller named in ``[controller]`` on the design model."""
        from cooplift.controllers.arm_team import ComputedTorquePD, TeamSDRE

        c = self.controller
        team = model.team
        if c.type == "computed_torque":
            return ComputedTorquePD(model, c.kp, c.kd)
        w = []
        for k in range(team.n_arms):
            nk = team.arms[k].n
            w += [c.q_position] * nk + [c.q_velocity] * nk
        effort = np.concatenate([a.effort_limit for a in team.arms])
        R = np.diag(c.r / effort**2)
        hold = c.riccati_hold_steps
        if c.type == "robust_sdre":
            from cooplift.controllers.arm_team_robust import TeamRobustSDRE

            return TeamRobustSDRE(
                model,
                np.diag(w) / c.c**2,
                R,
                a=c.a,
                b=c.b,
                c=c.c,
                alpha=c.alpha,
                uncertainty=self.uncertainty.errors(),
                vertices=c.vertices,
                bound=c.bound,
                riccati_hold_steps=hold,
            )
        if c.type == "miss":
            from cooplift.controllers.arm_team_robust import TeamMiSS

            return TeamMiSS(
                model,
                np.diag(w),
                R,
                k_sigma=c.k_sigma * effort,
                phi=c.phi,
                dt=self.sim.dt_control,
                riccati_hold_steps=hold,
            )
        return TeamSDRE(model, np.diag(w), R, riccati_hold_steps=hold)

    def prepare(self) -> Prepared:
        from cooplift.controllers.arm_team import TeamDesignModel
        from cooplift.plants.arm_team import ArmTeamPlant

        team = self.team()
        first = self.path.waypoints[0].matrix()
        seeds = [a.seed for a in self.arms]
        x0 = team.rest_state(first[0], first[1], seeds)
        ref = self._reference(team, x0[: team.n])
        plant = ArmTeamPlant(self.plant_team(team), saturation=self.saturation)
        model = TeamDesignModel(team, self.controller.policy)
        if self.controller.is_plugin:
            ctx = BuildContext(self.kind, model, plant, ref, self.sim.dt_control, self.seed)
            controller = build_plugin(
                self.controller.type, "controller", "controller.type", ctx, self.controller.params
            )
        else:
            controller = self.build_controller(model)
        meta = {
            "controller": self.controller.type,
            "policy": self.controller.policy,
            "payload_kg": self.payload_kg,
            "robots": [a.name for a in team.arms],
        }
        return Prepared(plant, controller, ref, x0, self.sim.settings(), metadata=meta)
