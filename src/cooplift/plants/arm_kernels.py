"""The public kernels of the 3-link planar arm, for plugin kernels (see docs/extending.md).

The functions of :mod:`cooplift.plants._arm_kernels` under a stable name:
``@njit(cache=True)`` functions over the packed parameter vector
(:data:`P_LAYOUT`; :attr:`cooplift.plants.arm.PlanarArm.kernel_params`).
"""

from cooplift.plants._arm_kernels import (
    P_LAYOUT,
    arm_terms,
    coriolis_matrix,
    forward_dynamics,
    forward_kinematics,
    friction,
    friction_nonviscous,
    gravity,
    inv3,
    inverse_kinematics,
    jacobian,
    jacobian_dot_qd,
    mass_matrix,
    sdc,
    torque_limits,
    workspace,
)

__all__ = [
    "P_LAYOUT",
    "arm_terms",
    "coriolis_matrix",
    "forward_dynamics",
    "forward_kinematics",
    "friction",
    "friction_nonviscous",
    "gravity",
    "inv3",
    "inverse_kinematics",
    "jacobian",
    "jacobian_dot_qd",
    "mass_matrix",
    "sdc",
    "torque_limits",
    "workspace",
]
