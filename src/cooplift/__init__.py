"""cooplift: controllers for teams of robots that carry one payload together.

Plants (planar arms, quadrotor teams), Riccati solvers, SDRE / robust SDRE /
sliding-mode controllers, allocation, disturbances, trajectories, a fixed-step
simulation loop, a dynamic load-carrying-capacity search and sweeps.
"""

from __future__ import annotations

__version__ = "0.1.0"

#: Top-level names, imported on first use (``import cooplift`` stays light).
_LAZY = {
    "load_result": "cooplift.sim.load",
    "linearize": "cooplift.linear",
    "sdc_statespace": "cooplift.linear",
    "closed_loop_statespace": "cooplift.linear",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'cooplift' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
