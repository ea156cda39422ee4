"""cooplift: controllers for teams of robots that carry one payload together.

Plants (planar arms, quadrotor teams), Riccati solvers, SDRE / robust SDRE /
sliding-mode controllers, allocation, disturbances, trajectories, a fixed-step
simulation loop, a dynamic load-carrying-capacity search and sweeps.
"""

from __future__ import annotations

__version__ = "0.1.0"
