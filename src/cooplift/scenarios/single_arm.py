"""Scenario kind ``single_arm``: one 3-link arm carrying a point mass along a planar path."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Literal, Self

import numpy as np
from pydantic import Field

from cooplift.controllers.sdre import ArmCompensation, ArmSDC, SDRETracking
from cooplift.disturbances.uncertainty import draw_gamma, perturb_arm
from cooplift.errors import ConfigError, InfeasibleLoadError, UnreachablePoseError
from cooplift.plants.arm import ArmPlant, PlanarArm
from cooplift.plugins import GROUPS, BuildContext, build, build_plugin, register_builtin
from cooplift.scenarios.base import Prepared, ScenarioBase, Strict
from cooplift.scenarios.sections import (
    ArmSection,
    ArmWeights,
    ComponentSection,
    LinePath,
    Saturation,
    UncertaintySection,
)
from cooplift.trajectories.planar import ArmJointReference

__all__ = ["ARM_BLOCKS", "Scenario"]

#: The arm's SDC model is one 6-state block.
ARM_BLOCKS = [(list(range(6)), list(range(3)))]


class Payload(Strict):
    """``[payload]``: a point mass rigidly held at the end effector."""

    mass: float = Field(3.1, ge=0, le=1e4, description="Payload mass [kg].")


def _plugin_doc(role: str, builtin: str) -> str:
    return (
        f"{role.capitalize()}: {builtin}, or a plugin ('package.module:factory' or a name "
        f"registered in the {GROUPS[role]} entry-point group)."
    )


class SingleArmController(ComponentSection):
    """``[controller]``: nominal SDRE tracking with the u_add compensation (models.md §3, §5).

    ``type`` may also name a plugin controller (``"package.module:factory"`` or a
    name registered in the ``cooplift.controllers`` entry-point group, see
    :mod:`cooplift.plugins`); its own parameters go in ``[controller.params]``
    and the SDRE fields below are then not used.
    """

    role = "controller"
    builtins = ("sdre",)

    type: str = Field("sdre", description=_plugin_doc("controller", "sdre"))
    params: dict[str, Any] = Field(
        {}, description="Parameters of a plugin controller (validated by its factory)."
    )
    weights: ArmWeights = ArmWeights()
    feedforward: bool = Field(False, description="Add D qdd_d + (C + B_v) qd_d (models.md §5).")
    compensate_friction: bool = Field(True, description="Include b_nv(qd) in u_add.")
    riccati_hold_steps: int = Field(
        0, ge=0, description="Failed Riccati solves that may reuse the last gain before stopping."
    )


class PlantChoice(ComponentSection):
    """``[plant]``: the simulated arm (default: the rigid arm of ``[arm]`` and ``[payload]``).

    A plugin factory gets the built-in plant as ``context.plant`` (it may wrap it)
    and the nominal arm as ``context.model``; it returns a plant with 6 states
    ``(q, qd)`` and 3 joint-torque inputs, which the trajectory and controller use.
    """

    role = "plant"
    builtins = ("arm",)

    type: str = Field("arm", description=_plugin_doc("plant", "arm"))


class TrajectoryChoice(ComponentSection):
    """``[trajectory]``: the joint reference (default: the IK of the ``[path]`` line).

    A plugin factory gets the built-in reference as ``context.trajectory``; it
    returns a trajectory of joint positions, rates and accelerations (3 each).
    """

    role = "trajectory"
    builtins = ("path",)

    type: str = Field("path", description=_plugin_doc("trajectory", "path"))


class DisturbanceChoice(ComponentSection):
    """``[disturbance]``: extra joint torques on the plant [N m] (default: none)."""

    role = "disturbance"
    builtins = ("none",)

    type: str = Field("none", description=_plugin_doc("disturbance", "none"))


class Scenario(ScenarioBase):
    """One arm tracking a straight line with a point-mass payload (Paper B Case 1, one arm)."""

    kind: Literal["single_arm"] = "single_arm"
    arm: ArmSection = ArmSection()
    payload: Payload = Payload()
    path: LinePath = LinePath()
    controller: SingleArmController = SingleArmController()
    plant: PlantChoice = PlantChoice()
    trajectory: TrajectoryChoice = TrajectoryChoice()
    disturbance: DisturbanceChoice = DisturbanceChoice()
    uncertainty: UncertaintySection = UncertaintySection()
    saturation: Saturation = True
    initial_offset: list[float] = Field(
        [0.0, 0.0, 0.0],
        min_length=3,
        max_length=3,
        description="Initial joint-angle error added to the IK start [rad].",
    )

    controller_types = ("sdre",)
    plugin_roles: ClassVar[dict[str, tuple[str, ...]]] = {
        "trajectory": TrajectoryChoice.builtins,
        "plant": PlantChoice.builtins,
        "disturbance": DisturbanceChoice.builtins,
        "controller": SingleArmController.builtins,
    }
    default_error_bound = 0.04  # m (models.md §8)
    envelope_kind = "torque_envelope"

    @property
    def payload_kg(self) -> float:
        return self.payload.mass

    def with_payload(self, mass_kg: float) -> Self:
        return self.model_copy(update={"payload": Payload(mass=float(mass_kg))})

    def random_sources(self) -> tuple[str, ...]:
        return self.uncertainty.sources()

    def with_controller(self, name: str) -> Self:
        if name == self.controller.type:
            return self
        if name not in self.controller_types:
            raise ConfigError("controller.type", " or ".join(self.controller_types), name)
        ctrl = self.controller.model_copy(update={"type": name, "params": {}})
        return self.model_copy(update={"controller": ctrl})

    def prepare(self) -> Prepared:
        nominal = self.arm.params(payload=self.payload.mass)
        ctrl_arm = PlanarArm(nominal)
        rng = np.random.default_rng(
            self.uncertainty.seed if self.uncertainty.seed is not None else self.seed
        )
        gamma = draw_gamma(self.uncertainty.gamma0, rng)
        true_arm = PlanarArm(perturb_arm(nominal, gamma)) if np.any(gamma) else ctrl_arm

        line = self.path.line()
        try:
            # check the whole path, also the part after t_final, and the run's span
            t_check = max(self.sim.t_final, self.path.duration)
            ref = ArmJointReference(ctrl_arm, line, elbow=self.path.elbow, t_check=t_check)
        except UnreachablePoseError as err:
            raise ConfigError("path", f"a path inside the arm's workspace ({err})") from None
        # models.md §9: perturbed parameters in the dynamics, nominal lengths for IK/FK
        plant = ArmPlant(true_arm, saturation=self.saturation, name="arm", kinematics=ctrl_arm)
        ctx = BuildContext(
            self.kind, ctrl_arm, plant, ref, self.sim.dt_control, self.seed, scenario=self
        )
        meta: dict[str, Any] = {}
        # plugins in the order trajectory, plant, disturbance, controller (cooplift.plugins)
        for section in (self.trajectory, self.plant, self.disturbance):
            if section.is_plugin:
                built = build_plugin(
                    section.type, section.role, f"{section.role}.type", ctx, section.params
                )
                ctx = dataclasses.replace(ctx, **{section.role: built})
                meta[section.role] = section.type
        plant, ref, disturbance = ctx.plant, ctx.trajectory, ctx.disturbance
        r0 = ref(0.0)
        if not self.plant.is_plugin:  # the static hold of the built-in arm
            try:
                true_arm.gravity_check(r0.position)
            except InfeasibleLoadError as err:
                raise ConfigError(
                    "payload.mass", f"a payload the motors can hold at rest ({err})"
                ) from None
        x0 = np.concatenate([r0.position + np.asarray(self.initial_offset), np.zeros(3)])

        controller = build(
            self.controller.type,
            "controller",
            "controller.type",
            ctx,
            self.controller.params,
            self.controller,
        )
        meta = {
            "controller": self.controller.type,
            "policy": "single",
            "payload_kg": self.payload.mass,
            "gamma": gamma.tolist(),
            **meta,
        }
        return Prepared(
            plant, controller, ref, x0, self.sim.settings(), disturbance=disturbance, metadata=meta
        )


@register_builtin("single_arm", "controller", "sdre")
def _sdre(ctx: BuildContext, c: SingleArmController) -> SDRETracking:
    """The built-in ``sdre`` controller of a single arm, on the nominal arm ``ctx.model``."""
    w = c.weights
    Q = np.diag([w.q] * 3 + [w.q * w.v] * 3)
    comp = ArmCompensation(ctx.model, friction=c.compensate_friction, feedforward=c.feedforward)
    return SDRETracking(
        ArmSDC(ctx.model),
        Q,
        np.diag(w.r),
        compensation=comp,
        blocks=ARM_BLOCKS,
        riccati_hold_steps=c.riccati_hold_steps,
    )
