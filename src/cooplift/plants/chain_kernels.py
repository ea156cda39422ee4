"""The public kernels of the spatial serial chains, for the trajectory kernels.

The functions of :mod:`cooplift.plants._chain_kernels` that other packages call, under a
stable name (``@njit(cache=True)``): a frame's placement and its Jacobian.
"""

from cooplift.plants._chain_kernels import frame_jacobian, frame_placement

__all__ = ["frame_jacobian", "frame_placement"]
