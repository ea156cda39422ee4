"""Wrench allocation for a rigidly grasped team (SPEC §2): weighted Moore–Penrose,
its closed form for symmetric layouts, rotor speeds and the clipping report."""

from cooplift.allocation.moore_penrose import (
    Allocator,
    ClipReport,
    allocation_matrix,
    clip_report,
    closed_form_allocation,
    weighted_pinv_allocation,
)

__all__ = [
    "Allocator",
    "ClipReport",
    "allocation_matrix",
    "clip_report",
    "closed_form_allocation",
    "weighted_pinv_allocation",
]
