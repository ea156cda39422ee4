"""The public kernels of the spatial serial chains, for the other packages.

The functions of :mod:`cooplift.plants._chain_kernels` that controllers, trajectories and
reports call, under a stable name (``@njit(cache=True)``): frame and joint placements, the
frame Jacobian and bias acceleration, and the chain's dynamics terms (RNEA, CRBA, Coriolis).
"""

from cooplift.plants._chain_kernels import (
    coriolis_matrix,
    crba,
    frame_bias_acceleration,
    frame_jacobian,
    frame_placement,
    joint_placements,
    rnea,
)

__all__ = [
    "coriolis_matrix",
    "crba",
    "frame_bias_acceleration",
    "frame_jacobian",
    "frame_placement",
    "joint_placements",
    "rnea",
]
