"""The public kernels of the 3-link planar arm, for plugin kernels (see docs/extending.md)
and for the controller and trajectory kernels of the other packages.

The functions of :mod:`cooplift.plants._arm_kernels` under a stable name:
``@njit(cache=True)`` functions over the packed parameter vector
(:data:`P_LAYOUT`, :data:`N_PARAMS` entries; :attr:`cooplift.plants.arm.PlanarArm.kernel_params`).
The ``*_terms`` functions are the laws in scalars (``inline="always"``), for loops that
evaluate them many times at one configuration; :data:`XB`, :data:`YB` and :data:`BV1` are
named offsets into ``p``.
"""

from cooplift.plants._arm_kernels import (
    BV1,
    N_PARAMS,
    P_LAYOUT,
    XB,
    YB,
    arm_terms,
    coriolis_matrix,
    coriolis_terms,
    forward_dynamics,
    forward_kinematics,
    friction,
    friction_nonviscous,
    friction_nonviscous_terms,
    gravity,
    gravity_terms,
    inv3,
    inv3_terms,
    inverse_kinematics,
    jacobian,
    jacobian_dot_qd,
    jacobian_dot_qd_terms,
    jacobian_terms,
    mass_matrix,
    mass_matrix_partial_terms,
    mass_matrix_partials,
    mass_matrix_terms,
    sdc,
    torque_limits,
    workspace,
)

__all__ = [
    "BV1",
    "N_PARAMS",
    "P_LAYOUT",
    "XB",
    "YB",
    "arm_terms",
    "coriolis_matrix",
    "coriolis_terms",
    "forward_dynamics",
    "forward_kinematics",
    "friction",
    "friction_nonviscous",
    "friction_nonviscous_terms",
    "gravity",
    "gravity_terms",
    "inv3",
    "inv3_terms",
    "inverse_kinematics",
    "jacobian",
    "jacobian_dot_qd",
    "jacobian_dot_qd_terms",
    "jacobian_terms",
    "mass_matrix",
    "mass_matrix_partial_terms",
    "mass_matrix_partials",
    "mass_matrix_terms",
    "sdc",
    "torque_limits",
    "workspace",
]
