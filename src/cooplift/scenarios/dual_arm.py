"""Scenario kind ``dual_arm``: two 3-link arms carrying a payload along a line (Paper B).

Case 1 (``plant.mode = "independent"``): each arm carries its own point mass
(``payload.left``, ``payload.right``).  Case 2 (``"sharing"``, mode P of models.md §6, or
``"closed"``, mode C): both hold one rigid object (``[object]``).  The path
is the object's centre; each arm tracks its grasp point on it.

Controllers (``controller.type``): ``robust_sdre`` (models.md §5), ``sdre`` (the
nominal SDRE with ``Q = c^2 Qhat``, the certainty-equivalent of the robust
design) and ``miss`` (models.md §7, weights ``miss_weight_scale * Qhat``, ``Rhat``).
Policies (``controller.policy``): ``independent`` (one Riccati equation per
arm), ``overall`` (one stacked, block-diagonal equation) or ``object``
(cooplift's own: the object pose as the state, the six torques as inputs,
:mod:`cooplift.controllers.object_space`; nominal SDRE on the closed chain).

Uncertainty: one ``gamma = diag(rand(6)) gamma0`` per arm (left first) from
the seeded generator; the plant's dynamics use the perturbed lengths and
masses, the controller and the task output (direct kinematics, Paper B eqs.
37-38) the nominal ones (models.md §9).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, Self

import numpy as np
from pydantic import Field

from cooplift.controllers.compensation import DualArmCompensation
from cooplift.controllers.robust_sdre import RobustSDRE
from cooplift.controllers.stacked import StackedSDRE
from cooplift.disturbances.uncertainty import draw_gamma, perturb_arm
from cooplift.errors import ConfigError, UnreachablePoseError
from cooplift.plants.arm import ArmParams, PlanarArm
from cooplift.plants.dual_arm import DualArm, DualArmPlant, ObjectParams, min_effort_split
from cooplift.plugins import BuildContext, build, register_builtin
from cooplift.protocols import FloatArray
from cooplift.scenarios.base import Prepared, ScenarioBase, Strict, with_overrides
from cooplift.scenarios.derive import section_of
from cooplift.scenarios.sections import (
    ArmSection,
    ArmWeights,
    ComponentSection,
    LinePath,
    NonNeg,
    NonNeg3,
    Pos3,
    PosFloat,
    Saturation,
    UncertaintySection,
    Vec2,
)
from cooplift.trajectories.dual_arm import DualArmReference
from cooplift.trajectories.planar import ArmJointReference

__all__ = ["DualArmReference", "Scenario", "StackedSDRE"]

_REFERENCE_CACHE: dict[tuple, DualArmReference] = {}

#: Paper B Case 1 split of the 5.3 kg payload (left : right), models.md §8.
CASE1_RATIO = (3.1, 2.2)


class PayloadSection(Strict):
    """``[payload]``: Case 1 point masses at each end effector (plant mode ``independent``)."""

    left: float = Field(3.1, ge=0, le=1e3, description="Point mass of the left arm [kg].")
    right: float = Field(2.2, ge=0, le=1e3, description="Point mass of the right arm [kg].")


#: The fields of :class:`ObjectSection` (a base built at run time: typed ``Any``).
_ObjectSectionBase: Any = section_of(
    ObjectParams,
    bounds={"mass": {"ge": 0, "le": 1e3}, "width": {"ge": 0, "le": 10}, "inertia": {"ge": 0}},
)


class ObjectSection(_ObjectSectionBase):
    """``[object]``: the rigid bar both arms hold (Case 2; the fields of ObjectParams)."""

    def params(self) -> ObjectParams:
        return self.build()


class PlantSection(Strict):
    """``[plant]``: how the payload loads the arms."""

    mode: Literal["independent", "sharing", "closed"] = Field(
        "sharing",
        description="independent: Case 1 point masses; sharing: mode P (minimum-effort "
        "split, paper); closed: exact closed chain (mode C; models.md §6).",
    )
    share_inertia: bool = Field(
        False,
        description="Mode P: include each arm's own lagged inertial torque in the split "
        "(Paper B's literal reading; unstable, see docs/paper_b.md).",
    )


PAPER_B_GAMMA0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]
"""Paper B's bounds on the relative errors of (l1, l2, l3, m1, m2, m3)."""


class DualArmSection(ArmSection):
    """``[left_arm]`` / ``[right_arm]``: models.md §6 placeholders with the two calibrated values.

    The link inertias (placeholder: uniform bars m l^2/12) and the viscous friction are
    calibrated (docs/paper_b.md): without them the robust design's poles (about
    1e5 rad/s) make a 1 kHz controller unstable.
    """

    inertias: Pos3 | None = Field(
        [1.0, 0.5, 0.2],
        description="Centroidal inertias [kg m^2] (calibrated: link + reflected motor inertia).",
    )
    viscous: NonNeg3 = Field(
        [0.1, 0.1, 0.05],
        description="Viscous friction b_v [N m s/rad] (calibrated; placeholder 0.5, 0.4, 0.2).",
    )


class LeftArmSection(DualArmSection):
    """``[left_arm]`` (base at x = -0.5 m)."""

    base: Vec2 = Field([-0.5, 0.0], description="Position of joint 1 [m].")


class RightArmSection(DualArmSection):
    """``[right_arm]`` (base at x = +0.5 m)."""

    base: Vec2 = Field([0.5, 0.0], description="Position of joint 1 [m].")


class DualArmWeights(ArmWeights):
    """Riccati weights of one arm, ``Qhat = q blkdiag(I3, v I3)``, ``Rhat = diag(r)``.

    ``q = 5 x 10^p`` with p = 1, calibrated (models.md §9 proposal p = 4, "tune p to hit
    max|e| of a few mm").
    """

    q: PosFloat = Field(5.0e1, description="Position weight (5 x 10^p, p = 1 calibrated).")


class RightArmWeights(DualArmWeights):
    """Weights of the right arm (Paper B: R = 1e-3 I)."""

    r: Pos3 = Field([1e-3, 1e-3, 1e-3], description="Diagonal of R [1/(N m)^2].")


class DualArmUncertainty(UncertaintySection):
    """``[uncertainty]``: Paper B's bounds by default (``gamma0 = 0`` for the nominal plant)."""

    gamma0: Annotated[list[NonNeg], Field(min_length=6, max_length=6)] = Field(
        PAPER_B_GAMMA0,
        description="Bounds on the relative errors of (l1, l2, l3, m1, m2, m3); default Paper "
        "B's [0.3, 0.1, 0.05, 0.5, 0.3, 0.2].",
    )


class DualArmController(ComponentSection):
    """``[controller]``: which law, which policy, and its design parameters.

    ``type`` may also name a plugin controller (``"package.module:factory"`` or a
    name registered in the ``cooplift.controllers`` entry-point group, see
    :mod:`cooplift.plugins`): its factory gets the nominal :class:`DualArm` as
    ``context.model``, its own parameters in ``[controller.params]``; it runs on
    the Python loop and the fields below are not used.
    """

    role = "controller"
    builtins = ("robust_sdre", "sdre", "miss")

    type: str = Field(
        "robust_sdre",
        description="robust_sdre (models.md §5), sdre (nominal), miss (models.md §7), or a plugin "
        "('package.module:factory' or a name registered in the cooplift.controllers "
        "entry-point group).",
    )
    policy: Literal["independent", "overall", "object"] = Field(
        "overall",
        description="One Riccati equation per arm, one for the stacked model, or 'object': "
        "the object pose as the state (cooplift's own; type 'sdre', plant mode 'closed').",
    )
    object_q: float = Field(
        2.5e4, gt=0, description="Object policy: weight on the object pose error [1/m^2]."
    )
    object_v: float = Field(0.0, ge=0, description="Object policy: rate weight relative to q.")
    left: DualArmWeights = DualArmWeights()
    right: RightArmWeights = RightArmWeights()
    a: float = Field(15.0, gt=0, description="Design parameter a (Paper B: 15).")
    b: float = Field(30.0, gt=0, description="Design parameter b (Paper B: 30).")
    c: float = Field(5.0, gt=0, description="Design parameter c (Paper B: 5).")
    alpha: float = Field(0.5, gt=0, description="Scaling of the unmatched channel (Paper B: 0.5).")
    vertices: Literal["all", "upper"] = Field(
        "all", description="Uncertainty vertices for H, M: all 2^6 or only gamma = gamma0."
    )
    bound: Literal["dominant", "elementwise"] = Field(
        "dominant", description="How the vertex worst case becomes H, M (see robust_sdre)."
    )
    k_sigma: list[float] = Field(
        [5.0, 5.0, 2.0], min_length=3, max_length=3, description="MiSS switching gains [N m]."
    )
    phi: float = Field(0.02, gt=0, description="MiSS boundary layer.")
    miss_weight_scale: float = Field(
        1.0, gt=0, description="MiSS uses Q = miss_weight_scale * Qhat (models.md §7: 1)."
    )
    feedforward: bool = Field(False, description="Add D qdd_d + (C + B_v) qd_d to u_add.")
    compensate_friction: bool = Field(True, description="Include b_nv(qd) in u_add.")
    riccati_hold_steps: int = Field(0, ge=0, description="Failed solves that may reuse a gain.")


class Scenario(ScenarioBase):
    """Two arms carrying a payload along Paper B's straight line."""

    kind: Literal["dual_arm"] = "dual_arm"
    left_arm: LeftArmSection = LeftArmSection()
    right_arm: RightArmSection = RightArmSection()
    plant: PlantSection = PlantSection()
    payload: PayloadSection = PayloadSection()
    object: ObjectSection = ObjectSection()
    path: LinePath = LinePath()
    controller: DualArmController = DualArmController()
    uncertainty: DualArmUncertainty = DualArmUncertainty()
    saturation: Saturation = True

    controller_types = ("robust_sdre", "sdre", "miss")
    plugin_roles: ClassVar[dict[str, tuple[str, ...]]] = {"controller": controller_types}
    default_error_bound = 0.04  # m (models.md §8)
    envelope_kind = "torque_envelope"
    #: Paper B's two policies: ``independent`` is Case 1 (separate arms, each with its
    #: share of the payload as a point mass, one Riccati equation per arm),
    #: ``cooperative`` Case 2 (both arms hold one object, minimum-effort split,
    #: stacked Riccati equation).
    policy_overrides: ClassVar[dict[str, dict[str, Any]]] = {
        "independent": {"plant.mode": "independent", "controller.policy": "independent"},
        "cooperative": {"plant.mode": "sharing", "controller.policy": "overall"},
    }

    # ------------------------------------------------------------------ contract
    @property
    def payload_kg(self) -> float:
        if self.plant.mode == "independent":
            return self.payload.left + self.payload.right
        return self.object.mass

    def with_payload(self, mass_kg: float) -> Self:
        m = float(mass_kg)
        if self.plant.mode == "independent":
            tot = self.payload.left + self.payload.right
            fl = self.payload.left / tot if tot > 0 else CASE1_RATIO[0] / sum(CASE1_RATIO)
            return self.model_copy(
                update={"payload": PayloadSection(left=m * fl, right=m * (1.0 - fl))}
            )
        return self.model_copy(update={"object": self.object.model_copy(update={"mass": m})})

    def random_sources(self) -> tuple[str, ...]:
        return self.uncertainty.sources()

    def with_controller(self, name: str) -> Self:
        if name == self.controller.type:  # its own, also a plugin's
            return self
        if name not in self.controller_types:
            raise ConfigError("controller.type", " or ".join(self.controller_types), name)
        # re-validated (model_copy would skip the validators that couple fields)
        # a plugin's [controller.params] are its own: the built-in gets none
        over = {"controller.type": name, "controller.params": {}}
        return with_overrides(self, over)  # type: ignore[return-value]

    # ------------------------------------------------------------------ building
    def arm_params(self) -> tuple[ArmParams, ArmParams]:
        """Nominal parameters of both arms (with the Case 1 point masses if independent)."""
        ind = self.plant.mode == "independent"
        pl = self.payload.left if ind else 0.0
        pr = self.payload.right if ind else 0.0
        return self.left_arm.params(payload=pl), self.right_arm.params(payload=pr)

    def gammas(self) -> tuple[FloatArray, FloatArray]:
        """The per-arm relative parameter errors of this scenario's seed (left, right)."""
        seed = self.uncertainty.seed if self.uncertainty.seed is not None else self.seed
        rng = np.random.default_rng(seed)
        return draw_gamma(self.uncertainty.gamma0, rng), draw_gamma(self.uncertainty.gamma0, rng)

    def _object(self) -> ObjectParams | None:
        return None if self.plant.mode == "independent" else self.object.params()

    def reference(self, arms: tuple[PlanarArm, PlanarArm]) -> DualArmReference:
        """Joint references for both arms on the object path (checked for reachability).

        Memoised per process on everything the reference depends on (path,
        object grasp geometry, arm kinematics, duration), so the seeds of a
        robustness study share one reference and its evaluated samples.
        """
        key = (
            self.path.model_dump_json(),
            self.object.width,
            tuple(self.object.grasp_angles),
            arms[0].params.lengths,
            arms[0].params.base,
            arms[1].params.lengths,
            arms[1].params.base,
            self.sim.t_final,
        )
        ref = _REFERENCE_CACHE.get(key)
        if ref is None:
            ref = self._build_reference(arms)
            if len(_REFERENCE_CACHE) > 16:
                _REFERENCE_CACHE.clear()
            _REFERENCE_CACHE[key] = ref
        return ref

    def _build_reference(self, arms: tuple[PlanarArm, PlanarArm]) -> DualArmReference:
        line = self.path.line()
        obj = self.object.params()
        refs = []
        for k, ((rx, ry), ga) in enumerate(zip(obj.grasp_offsets, obj.grasp_angles)):
            c, s = math.cos(line.phi), math.sin(line.phi)
            sub = line.offset(c * rx - s * ry, s * rx + c * ry, ga)
            side = ("left", "right")[k]
            try:
                refs.append(
                    ArmJointReference(arms[k], sub, elbow=self.path.elbow, t_check=self.sim.t_final)
                )
            except UnreachablePoseError as err:
                if obj.width > 0:
                    try:
                        ArmJointReference(
                            arms[k],
                            line.offset(0.0, 0.0, ga),
                            elbow=self.path.elbow,
                            t_check=self.sim.t_final,
                        )
                    except UnreachablePoseError:
                        pass
                    else:
                        raise ConfigError(
                            "object.width",
                            f"an object the arms can reach (the {side} grasp leaves the "
                            f"workspace: {err})",
                            obj.width,
                        ) from None
                raise ConfigError(
                    "path", f"a path inside the {side} arm's workspace ({err})"
                ) from None
        return DualArmReference((refs[0], refs[1]), t_final=self.sim.t_final)

    def _check_holdable(self, arms: tuple[PlanarArm, PlanarArm], q0: FloatArray, obj) -> None:
        """ConfigError if the motors cannot hold the payload at rest at the start pose."""
        qs = (q0[0:3], q0[3:6])
        if obj is None:
            shares = [np.zeros(3), np.zeros(3)]
        else:
            from cooplift.plants.dual_arm import grasp_transport

            Js = [a.jacobian(q) for a, q in zip(arms, qs)]
            taus = [a.gravity(q) for a, q in zip(arms, qs)]
            Ws = [grasp_transport(r) for r in obj.grasp_offsets]
            g = arms[0].params.gravity
            shares = min_effort_split(Js, Ws, taus, np.array([0.0, -obj.mass * g, 0.0]))
        for k, (arm, q) in enumerate(zip(arms, qs)):
            u = arm.gravity(q) - arm.jacobian(q).T @ shares[k]
            stall = np.asarray(arm.params.stall_torque)
            j = int(np.argmax(np.abs(u) / stall))
            if abs(u[j]) > stall[j]:
                side = ("left", "right")[k]
                fld = f"payload.{side}" if obj is None else "object.mass"
                mass = (self.payload.left, self.payload.right)[k] if obj is None else obj.mass
                raise ConfigError(
                    fld,
                    f"a payload the motors can hold at rest ({side} joint {j + 1} needs "
                    f"{abs(u[j]):.1f} N m, stall torque {stall[j]:.1f} N m)",
                    mass,
                )

    def build_controller(
        self, nominal: DualArm, *, dt: float | None = None, plant: Any = None, reference: Any = None
    ):
        """The controller named in ``[controller]`` (built-in or plugin), on the nominal model."""
        ctx = BuildContext(
            self.kind,
            nominal,
            plant,
            reference,
            dt if dt is not None else self.sim.dt_control,
            self.seed,
            scenario=self,
        )
        return build(
            self.controller.type,
            "controller",
            "controller.type",
            ctx,
            self.controller.params,
            self.controller,
        )

    def prepare(self) -> Prepared:
        nl, nr = self.arm_params()
        obj = self._object()
        nominal = DualArm(nl, nr, obj)
        gl, gr = self.gammas()
        true_params = (
            perturb_arm(nl, gl) if np.any(gl) else nl,
            perturb_arm(nr, gr) if np.any(gr) else nr,
        )
        true_model = DualArm(*true_params, obj)
        ref = self.reference(nominal.arms)
        r0 = ref(0.0)
        if self.plant.mode == "closed" and (np.any(gl) or np.any(gr)):
            # the object is physically grasped: start from the true arms' IK
            q0 = self._true_start(true_model)
        else:
            q0 = r0.position
        self._check_holdable(true_model.arms, q0, obj)
        x0 = np.concatenate([q0, np.zeros(6)])  # [qL, qR, qdL, qdR]
        plant = DualArmPlant(
            true_model,
            self.plant.mode,
            saturation=self.saturation,
            share_inertia=self.plant.share_inertia,
            output_model=nominal,
        )
        controller = self.build_controller(nominal, plant=plant, reference=ref)
        meta = {
            "controller": self.controller.type,
            "policy": self.controller.policy,
            "plant_mode": self.plant.mode,
            "payload_kg": self.payload_kg,
            "gamma_left": gl.tolist(),
            "gamma_right": gr.tolist(),
        }
        return Prepared(plant, controller, ref, x0, self.sim.settings(), metadata=meta)

    def _true_start(self, true_model: DualArm) -> FloatArray:
        line = self.path.line()
        tp = line(0.0)
        poses = true_model.grasp_poses(tp.pose)
        out = []
        for arm, p in zip(true_model.arms, poses):
            try:
                out.append(arm.inverse_kinematics(p[0], p[1], p[2], self.path.elbow))
            except UnreachablePoseError as err:
                raise ConfigError(
                    "path.start", f"a start pose the true arms reach ({err})"
                ) from None
        return np.concatenate(out)


# ------------------------------------------------------------------ built-in controllers
def _arm_laws(ctx: BuildContext, c: DualArmController):
    """What the built-in laws share: the arms, their compensation and weights, the period."""
    sc = ctx.scenario
    nominal = ctx.model
    arms = list(nominal.arms)
    comp = DualArmCompensation(
        arms,
        nominal.obj,
        friction=c.compensate_friction,
        feedforward=c.feedforward,
        share_inertia=sc.plant.share_inertia,
    )
    Qhat = [np.diag([w.q] * 3 + [w.q * w.v] * 3) for w in (c.left, c.right)]
    Rhat = [np.diag(w.r) for w in (c.left, c.right)]
    if c.policy == "object" and (c.type != "sdre" or sc.plant.mode != "closed"):
        raise ConfigError(
            "controller.policy",
            "'independent' or 'overall' ('object' needs controller.type = 'sdre' and "
            "plant.mode = 'closed')",
            "object",
        )
    return arms, comp, Qhat, Rhat


def _arms_policy(c: DualArmController) -> Literal["independent", "overall"]:
    """The policy of a law of the arms (``'object'`` was refused by :func:`_arm_laws`)."""
    return "overall" if c.policy == "overall" else "independent"


@register_builtin("dual_arm", "controller", "robust_sdre")
def _robust_sdre(ctx: BuildContext, c: DualArmController) -> RobustSDRE:
    """The robust SDRE of both arms (models.md §5)."""
    arms, comp, Qhat, Rhat = _arm_laws(ctx, c)
    return RobustSDRE(
        arms,
        Qhat,
        Rhat,
        a=c.a,
        b=c.b,
        c=c.c,
        alpha=c.alpha,
        gamma0=ctx.scenario.uncertainty.gamma0,
        compensation=comp,
        policy=_arms_policy(c),
        vertices=c.vertices,
        bound=c.bound,
        riccati_hold_steps=c.riccati_hold_steps,
    )


@register_builtin("dual_arm", "controller", "sdre")
def _sdre(ctx: BuildContext, c: DualArmController) -> Any:
    """The nominal SDRE of both arms, or of the object with ``policy = 'object'``."""
    arms, comp, Qhat, Rhat = _arm_laws(ctx, c)
    if c.policy == "object":
        from cooplift.controllers.object_space import ObjectSpaceSDRE

        Qo = np.diag([c.object_q] * 3 + [c.object_q * c.object_v] * 3)
        R6 = np.diag([*c.left.r, *c.right.r])
        return ObjectSpaceSDRE(
            ctx.model, Qo, R6, compensation=comp, riccati_hold_steps=c.riccati_hold_steps
        )
    return StackedSDRE(
        arms,
        [c.c**2 * q for q in Qhat],
        Rhat,
        compensation=comp,
        policy=c.policy,
        dt=ctx.dt_control,
        riccati_hold_steps=c.riccati_hold_steps,
    )


@register_builtin("dual_arm", "controller", "miss")
def _miss(ctx: BuildContext, c: DualArmController) -> Any:
    """MiSS, the sliding-mode law of both arms."""
    from cooplift.controllers.miss import MiSS

    arms, comp, Qhat, Rhat = _arm_laws(ctx, c)
    return MiSS(
        arms,
        [c.miss_weight_scale * q for q in Qhat],
        Rhat,
        k_sigma=c.k_sigma,
        phi=c.phi,
        compensation=comp,
        policy=_arms_policy(c),
        dt=ctx.dt_control,
        riccati_hold_steps=c.riccati_hold_steps,
    )
