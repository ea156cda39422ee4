"""Desired motions: ``trajectory(t) -> Reference`` with every derivative the feed-forward needs.

- :mod:`~cooplift.trajectories.profiles`: time scalings (rest-to-rest quintic, Paper B's
  literal polynomial).
- :mod:`~cooplift.trajectories.planar`: task-space lines and holds, and their joint
  references for arms.
- :mod:`~cooplift.trajectories.joint`: joint-space quintic and hold.
- :mod:`~cooplift.trajectories.spatial`: 3-D point-to-point and spiral paths for flying teams.
"""

from cooplift.trajectories.joint import JointHold, JointQuintic
from cooplift.trajectories.profiles import LiteralPaperB, Quintic

__all__ = ["JointHold", "JointQuintic", "LiteralPaperB", "Quintic"]
