"""Monte Carlo and grid sweeps with a resumable SQLite results store.

- :mod:`~cooplift.sweeps.spec`: the sweep file (TOML, pydantic) and the seeded
  case generator;
- :mod:`~cooplift.sweeps.worker`: the spawn-safe worker (a batch of cases -> their rows);
- :mod:`~cooplift.sweeps.executors`: in-process, local processes, Dask;
- :mod:`~cooplift.sweeps.store`: the SQLite store (WAL, one transaction per finished task);
- :mod:`~cooplift.sweeps.runner`: plan, skip finished cases, run, store;
- :mod:`~cooplift.sweeps.report`: summary and figures.
"""

from cooplift.sweeps.executors import (
    DaskExecutor,
    InlineExecutor,
    ProcessExecutor,
    default_workers,
    make_executor,
)
from cooplift.sweeps.report import SweepSummary, empirical_capacity, summarize, write_plots
from cooplift.sweeps.runner import SweepRun, open_sweep, run_sweep
from cooplift.sweeps.spec import Axis, Case, SweepPlan, SweepSpec, load_spec, plan_sweep
from cooplift.sweeps.store import SweepStore

__all__ = [
    "Axis",
    "Case",
    "DaskExecutor",
    "InlineExecutor",
    "ProcessExecutor",
    "SweepPlan",
    "SweepRun",
    "SweepSpec",
    "SweepStore",
    "SweepSummary",
    "default_workers",
    "empirical_capacity",
    "load_spec",
    "make_executor",
    "open_sweep",
    "plan_sweep",
    "run_sweep",
    "summarize",
    "write_plots",
]
