"""Desired motions: ``trajectory(t) -> Reference`` with every derivative the feed-forward needs.

- :mod:`~cooplift.trajectories.profiles`: time scalings (rest-to-rest quintic, Paper B's
  literal polynomial).
- :mod:`~cooplift.trajectories.planar`: task-space lines and holds, and their joint
  references for arms.
- :mod:`~cooplift.trajectories.joint`: joint-space quintic and hold.
- :mod:`~cooplift.trajectories.spatial`: 3-D point-to-point and spiral paths for flying teams.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cooplift._lazy import lazy_exports

if TYPE_CHECKING:  # the names, for type checkers; imported on first use at run time
    from cooplift.trajectories.joint import JointHold, JointQuintic
    from cooplift.trajectories.profiles import LiteralPaperB, Quintic

#: Where each public name lives (submodules are imported on first use).
_EXPORTS = {
    "JointHold": "joint",
    "JointQuintic": "joint",
    "LiteralPaperB": "profiles",
    "Quintic": "profiles",
}

__all__ = [
    "JointHold",
    "JointQuintic",
    "LiteralPaperB",
    "Quintic",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
