"""The public kernels of the Moore–Penrose allocation (models.md §2).

The functions of :mod:`cooplift.allocation._kernels` that the controller kernels call,
under a stable name (``@njit(cache=True)``): the team's rotor commands
(:func:`rotor_speeds`) and one vehicle's (:func:`vehicle_speeds`).
"""

from cooplift.allocation._kernels import rotor_speeds, vehicle_speeds

__all__ = ["rotor_speeds", "vehicle_speeds"]
