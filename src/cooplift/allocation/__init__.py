"""Wrench allocation for a rigidly grasped team (models.md §2): weighted Moore–Penrose,
its closed form for symmetric layouts, rotor speeds and the clipping report.

The names are those of :mod:`cooplift.allocation.moore_penrose` (its ``__all__``)."""

from cooplift.allocation import moore_penrose
from cooplift.allocation.moore_penrose import *  # noqa: F403

__all__: list[str] = []
__all__ += moore_penrose.__all__
