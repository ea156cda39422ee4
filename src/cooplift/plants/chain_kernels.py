"""The public kernels of the spatial serial chains, for the other packages.

The functions of :mod:`cooplift.plants._chain_kernels` that controllers, trajectories and
reports call, under a stable name (``@njit(cache=True)``): frame and joint placements (also
from one shared placement pass), the frame Jacobian and bias acceleration, the chain's dynamics
terms (RNEA, CRBA, Coriolis), its Cholesky solves, and the arm team's joint friction and
quaternion-to-matrix map (:mod:`cooplift.plants._team_kernels`).
"""

from cooplift.plants._chain_kernels import (
    cholesky_apply,
    cholesky_apply_columns,
    cholesky_factor,
    coriolis_from_world,
    coriolis_matrix,
    crba,
    crba_from_local,
    frame_bias_acceleration,
    frame_bias_from_pass,
    frame_from_joint,
    frame_jacobian,
    frame_placement,
    jacobian_from_placements,
    joint_placements,
    local_placements,
    rnea,
    rnea_from_local,
    world_from_local,
)
from cooplift.plants._team_kernels import joint_friction, quat_to_matrix

__all__ = [
    "cholesky_apply",
    "cholesky_apply_columns",
    "cholesky_factor",
    "coriolis_from_world",
    "coriolis_matrix",
    "crba",
    "crba_from_local",
    "frame_bias_acceleration",
    "frame_bias_from_pass",
    "frame_from_joint",
    "frame_jacobian",
    "frame_placement",
    "jacobian_from_placements",
    "joint_friction",
    "joint_placements",
    "local_placements",
    "quat_to_matrix",
    "rnea",
    "rnea_from_local",
    "world_from_local",
]
