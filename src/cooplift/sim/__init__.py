"""Fixed-step closed-loop simulation and its result object."""

from cooplift.sim.loop import SimSettings, check_components, rk4_step, simulate
from cooplift.sim.output import save_result
from cooplift.sim.result import (
    ExitStatus,
    SimulationResult,
    Verdict,
    atomic_directory,
    write_json_atomic,
)

__all__ = [
    "ExitStatus",
    "SimSettings",
    "SimulationResult",
    "Verdict",
    "atomic_directory",
    "check_components",
    "rk4_step",
    "save_result",
    "simulate",
    "write_json_atomic",
]
