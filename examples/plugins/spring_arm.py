"""A spring-balanced arm, as a cooplift plant plugin (see docs/extending.md).

Industrial arms often carry a gravity balancer: a preloaded spring on a joint
that holds part of the weight so the motors need not.  Here each joint ``i``
gets the passive torque

    tau_s,i = preload_i + stiffness_i (rest_i - q_i)    [N m]

on top of the built-in rigid arm.  The plant wraps the built-in one (the
factory receives it as ``context.plant``) and adds the spring torque to its
disturbance input, which the arm model defines as an extra joint torque, so
the arm's own dynamics, actuator envelope and task output are reused, not
restated.  The controller does not know about the spring.

A scenario file names the factory: ``[plant] type = "spring_arm:spring_balanced"``
(this folder must be on ``PYTHONPATH``).  ``spring_arm:kernel_spring_balanced`` is
the same plant as three kernels over named records (:class:`cooplift.plugins.
KernelPlant` derives its Python methods from them): it runs compiled.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from cooplift.plants import arm_kernels
from cooplift.plugins import KernelPlant

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
NonNeg3 = Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=3, max_length=3)]


class SpringParams(BaseModel):
    """``[plant.params]`` (validated by cooplift before the factory runs)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    preload: Vec3 = [0.0, 0.0, 0.0]
    """Spring torque at the rest angles [N m]."""
    stiffness: NonNeg3 = [0.0, 0.0, 0.0]
    """Torsional stiffness of each spring [N m/rad]."""
    rest: Vec3 = [0.0, 0.0, 0.0]
    """Joint angles at which each spring gives its preload [rad]."""


class SpringBalancedArm:
    """The built-in arm plant plus a preloaded torsional spring at each joint."""

    def __init__(self, arm_plant, preload, stiffness, rest) -> None:
        self.arm = arm_plant
        self.preload = np.asarray(preload, float)
        self.stiffness = np.asarray(stiffness, float)
        self.rest = np.asarray(rest, float)
        for name in (
            "n_states",
            "n_inputs",
            "n_disturbance",
            "state_names",
            "input_names",
            "task_names",
            "input_groups",
            "task_groups",
        ):
            setattr(self, name, getattr(arm_plant, name))

    def spring_torque(self, q):
        return self.preload + self.stiffness * (self.rest - q)

    def derivative(self, t, x, u, d):
        return self.arm.derivative(t, x, u, d + self.spring_torque(x[:3]))

    def actuate(self, x, u_cmd):
        return self.arm.actuate(x, u_cmd)

    def input_limits(self, x):
        return self.arm.input_limits(x)

    def task_output(self, x):
        return self.arm.task_output(x)


def spring_balanced(context, params: SpringParams) -> SpringBalancedArm:
    """Factory: wraps the scenario's built-in arm plant (``context.plant``)."""
    return SpringBalancedArm(context.plant, params.preload, params.stiffness, params.rest)


# -- the kernel form: three kernels over named records, a factory (runs compiled) ------------
@njit(cache=True)
def spring_derivative(t, x, u, d, xdot, p, preload, stiffness, rest, tau, D, Dinv, C, dD, work):
    """The arm's dynamics with the spring torque added to the joint torques ``d``."""
    for j in range(3):
        tau[j] = d[j] + (preload[j] + stiffness[j] * (rest[j] - x[j]))
    arm_kernels.forward_dynamics(p, x, u, tau, xdot, D, Dinv, C, dD, work)


@njit(cache=True)
def spring_actuate(x, u_cmd, u_app, lo, hi, p, saturate):
    """The arm's motors: the torque-speed envelope at the joint rates (if saturating)."""
    if saturate != 0.0:
        arm_kernels.torque_limits(p, x[3:], lo, hi)
    else:
        lo[:] = -np.inf
        hi[:] = np.inf
    for j in range(3):
        u_app[j] = min(max(u_cmd[j], lo[j]), hi[j])


@njit(cache=True)
def spring_task(x, y, p_kin, pose):
    """End-effector position ``(x, y)``."""
    arm_kernels.forward_kinematics(p_kin, x[:3], pose)
    y[0] = pose[0]
    y[1] = pose[1]


def kernel_spring_balanced(context, params: SpringParams) -> KernelPlant:
    """Factory of the kernel form: the built-in arm's records, the spring's, a workspace."""
    p, p_kin, saturate = context.plant.compiled().params  # the arm of [arm] and [payload]
    return KernelPlant(
        spring_derivative,
        spring_actuate,
        spring_task,
        like=context.plant,
        params={
            "p": p,
            "p_kin": p_kin,
            "saturate": saturate,
            "preload": np.asarray(params.preload, float),
            "stiffness": np.asarray(params.stiffness, float),
            "rest": np.asarray(params.rest, float),
        },
        state={
            "tau": np.zeros(3),
            "pose": np.zeros(3),
            "D": np.zeros((3, 3)),
            "Dinv": np.zeros((3, 3)),
            "C": np.zeros((3, 3)),
            "dD": np.zeros((3, 3, 3)),
            "work": np.zeros((3, 3)),
        },
    )
