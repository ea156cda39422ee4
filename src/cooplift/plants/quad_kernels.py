"""The public kernels of the quadrotors, for the controller kernels and plugin kernels.

The functions of :mod:`cooplift.plants._quad_kernels` that other packages call, under a
stable name (``@njit(cache=True)``): the quaternion rotation, one quadrotor's Euler state
and SDC form (models.md §1), the rotor-speed quantity ``omega_bar`` and the vehicles'
measurement model with its work-array size :data:`SENSE_WORK`.
"""

from cooplift.plants._quad_kernels import (
    SENSE_WORK,
    euler_sdc,
    euler_state,
    measured_structure,
    omega_bar,
    rotation,
)

__all__ = [
    "SENSE_WORK",
    "euler_sdc",
    "euler_state",
    "measured_structure",
    "omega_bar",
    "rotation",
]
