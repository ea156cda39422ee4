"""Scenario kind ``single_arm``: one 3-link arm carrying a point mass along a planar path."""

from __future__ import annotations

from typing import Any, Literal, Self

import numpy as np
from pydantic import Field, field_validator, model_validator

from cooplift.controllers.sdre import ArmCompensation, ArmSDC, SDRETracking
from cooplift.disturbances.uncertainty import draw_gamma, perturb_arm
from cooplift.errors import ConfigError, InfeasibleLoadError, UnreachablePoseError
from cooplift.plants.arm import ArmPlant, PlanarArm
from cooplift.plugins import BuildContext, build_plugin, resolve
from cooplift.scenarios.base import Prepared, ScenarioBase, Strict
from cooplift.scenarios.sections import ArmSection, ArmWeights, LinePath, UncertaintySection
from cooplift.trajectories.planar import ArmJointReference

__all__ = ["ARM_BLOCKS", "Scenario"]

#: The arm's SDC model is one 6-state block.
ARM_BLOCKS = [(list(range(6)), list(range(3)))]


class Payload(Strict):
    """``[payload]``: a point mass rigidly held at the end effector."""

    mass: float = Field(3.1, ge=0, le=1e4, description="Payload mass [kg].")


class SingleArmController(Strict):
    """``[controller]``: nominal SDRE tracking with the u_add compensation (SPEC §3, §5).

    ``type`` may also name a plugin controller (``"package.module:factory"`` or a
    name registered in the ``cooplift.controllers`` entry-point group, see
    :mod:`cooplift.plugins`); its own parameters go in ``[controller.params]``
    and the SDRE fields below are then not used.
    """

    type: str = Field(
        "sdre",
        description="Controller: sdre, or a plugin ('package.module:factory' or a name "
        "registered in the cooplift.controllers entry-point group).",
    )
    params: dict[str, Any] = Field(
        {}, description="Parameters of a plugin controller (validated by its factory)."
    )
    weights: ArmWeights = ArmWeights()
    feedforward: bool = Field(False, description="Add D qdd_d + (C + B_v) qd_d (SPEC §5 flag).")
    compensate_friction: bool = Field(True, description="Include b_nv(qd) in u_add.")
    riccati_hold_steps: int = Field(
        0, ge=0, description="Failed Riccati solves that may reuse the last gain before stopping."
    )

    @field_validator("type")
    @classmethod
    def _known_type(cls, name: str) -> str:
        if name != "sdre":
            try:
                resolve(name, "controller", "controller.type")  # syntax / registration only
            except ConfigError as err:
                other = err.expected.removeprefix("a built-in controller, ")
                raise ValueError(f"'sdre' or {other}") from None
        return name

    @model_validator(mode="after")
    def _params_for_plugins(self) -> Self:
        if self.type == "sdre" and self.params:
            raise ValueError("no [controller.params] for the built-in sdre (a plugin's table)")
        return self


class Scenario(ScenarioBase):
    """One arm tracking a straight line with a point-mass payload (Paper B Case 1, one arm)."""

    kind: Literal["single_arm"] = "single_arm"
    arm: ArmSection = ArmSection()
    payload: Payload = Payload()
    path: LinePath = LinePath()
    controller: SingleArmController = SingleArmController()
    uncertainty: UncertaintySection = UncertaintySection()
    saturation: bool = Field(True, description="Apply the motor torque-speed envelope.")
    initial_offset: list[float] = Field(
        [0.0, 0.0, 0.0],
        min_length=3,
        max_length=3,
        description="Initial joint-angle error added to the IK start [rad].",
    )

    controller_types = ("sdre",)

    @property
    def payload_kg(self) -> float:
        return self.payload.mass

    def with_payload(self, mass_kg: float) -> Self:
        return self.model_copy(update={"payload": Payload(mass=float(mass_kg))})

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
        r0 = ref(0.0)
        try:
            true_arm.gravity_check(r0.position)
        except InfeasibleLoadError as err:
            raise ConfigError(
                "payload.mass", f"a payload the motors can hold at rest ({err})"
            ) from None
        x0 = np.concatenate([r0.position + np.asarray(self.initial_offset), np.zeros(3)])

        # SPEC §9: perturbed parameters in the dynamics, nominal lengths for IK/FK
        plant = ArmPlant(true_arm, saturation=self.saturation, name="arm", kinematics=ctrl_arm)
        if self.controller.type == "sdre":
            controller = self._sdre(ctrl_arm)
        else:
            ctx = BuildContext(self.kind, ctrl_arm, plant, ref, self.sim.dt_control, self.seed)
            controller = build_plugin(
                self.controller.type, "controller", "controller.type", ctx, self.controller.params
            )
        meta = {
            "controller": self.controller.type,
            "policy": "single",
            "payload_kg": self.payload.mass,
            "gamma": gamma.tolist(),
        }
        return Prepared(plant, controller, ref, x0, self.sim.settings(), metadata=meta)

    def _sdre(self, ctrl_arm: PlanarArm) -> SDRETracking:
        c = self.controller
        w = c.weights
        Q = np.diag([w.q] * 3 + [w.q * w.v] * 3)
        comp = ArmCompensation(ctrl_arm, friction=c.compensate_friction, feedforward=c.feedforward)
        return SDRETracking(
            ArmSDC(ctrl_arm), Q, np.diag(w.r), compensation=comp, blocks=ARM_BLOCKS,
            riccati_hold_steps=c.riccati_hold_steps,
        )  # fmt: skip
