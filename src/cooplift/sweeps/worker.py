"""The sweep worker: run one case, return its metrics row (never its time series).

:func:`run_case` is a top-level function of a module without side effects at
import, so process pools with the spawn start method and Dask workers can
import it by name.  The row it returns is a flat dict of numbers and short
strings plus one JSON blob; the :class:`~cooplift.sim.SimulationResult` is
dropped before returning, so a worker never holds more than one case's time
series.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from cooplift.capacity.constraints import judge
from cooplift.capacity.scenario import payload_fields
from cooplift.capacity.search import Evaluation
from cooplift.errors import ConfigError, InfeasibleLoadError
from cooplift.scenarios.base import parse_scenario
from cooplift.sim.result import ExitStatus

__all__ = ["METRIC_COLUMNS", "CaseTask", "run_case"]

#: Result columns of a case row, with their SQLite types (the store's schema).
METRIC_COLUMNS: dict[str, str] = {
    "controller": "TEXT",
    "policy": "TEXT",
    "payload_kg": "REAL",
    "status": "TEXT NOT NULL",
    "status_time_s": "REAL",
    "passed": "INTEGER NOT NULL",
    "feasible": "INTEGER NOT NULL",
    "max_error_m": "REAL",
    "rms_error_m": "REAL",
    "max_input_norm": "REAL",
    "saturated_fraction": "REAL",
    "envelope_margin": "REAL",
    "error_margin": "REAL",
    "binding_constraint": "TEXT",
    "binding_time_s": "REAL",
    "message": "TEXT",
    "metrics": "TEXT",
}


@dataclass(frozen=True)
class CaseTask:
    """What a worker needs for one case (small and picklable)."""

    index: int
    key: str
    params: dict[str, Any]
    doc: dict[str, Any]
    error_bound: float
    error_after: float = 0.0
    scenario: Any = None
    """The scenario object to run (pickled with its class); ``None``: rebuild from ``doc``."""


def _clean(obj: Any) -> Any:
    """JSON-safe copy: non-finite floats -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _num(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def run_case(task: CaseTask) -> dict[str, Any]:
    """Run one case and return its row for the results store.

    A case that its scenario rejects at build time (e.g. a payload the motors
    cannot hold at rest) gives a row with status ``"rejected"``.  Other
    exceptions propagate: the runner reports them and does not store a row,
    so a re-run retries the case.
    """
    t0 = time.perf_counter()
    sc = task.scenario if task.scenario is not None else parse_scenario(task.doc)
    row: dict[str, Any] = {"case_key": task.key, "idx": task.index}
    row["params"] = json.dumps(_clean(task.params), sort_keys=True)
    row["payload_kg"] = _num(sc.payload_kg)
    row["controller"] = getattr(getattr(sc, "controller", None), "type", None)
    try:
        res = sc.run()
    except (InfeasibleLoadError, ConfigError) as err:
        # only a payload the actuators cannot hold is a load-capacity verdict; any
        # other refusal is this case's configuration (deterministic, so stored too)
        static = isinstance(err, InfeasibleLoadError) or (
            getattr(err, "field", None) in payload_fields(sc)
        )
        binding = "static_hold" if static else f"invalid[{getattr(err, 'field', '?')}]"
        row.update(
            status="rejected", passed=0, feasible=0, binding_constraint=binding,
            binding_time_s=0.0, message=str(err), metrics=json.dumps({}),
        )  # fmt: skip
        return _finish(row, t0)
    if res.status is ExitStatus.INTERRUPTED:
        raise KeyboardInterrupt
    # the one definition of pass: the scenario's requirements, with the sweep's E_max window
    req = sc.resolved_requirements(error_bound=task.error_bound, error_after=task.error_after)
    verdict, margins = judge(res, req)
    ev = Evaluation(sc.payload_kg, verdict.passed, margins)
    env = [m.value for m in margins if m.name.endswith("]") and "envelope[" in m.name]
    err_m = [m.value for m in margins if m.name.startswith("error_bound[")]
    metrics = res.metrics
    binding = ev.binding
    row.update(
        controller=str(res.metadata.get("controller", row["controller"])),
        policy=str(res.metadata.get("policy", "")),
        status=res.status.value,
        status_time_s=_num(res.status_time),
        passed=int(res.status.ok and all(v >= 0 for v in err_m)),
        feasible=int(ev.feasible),  # the run's verdict (1: pass), as for run --check and DLCC
        max_error_m=_num(metrics.get("max_error_m")),
        rms_error_m=_num(metrics.get("rms_error_m")),
        max_input_norm=_num(metrics.get("max_input_norm")),
        saturated_fraction=_num(metrics.get("saturated_fraction")),
        envelope_margin=_num(min(env)) if env else None,
        error_margin=_num(min(err_m)) if err_m else None,
        # a case that passed has no binding constraint (its tightest margin is in metrics)
        binding_constraint=None if binding is None or ev.feasible else binding.label,
        binding_time_s=(None if binding is None or ev.feasible else _num(binding.violation_time)),
        message=res.message,
        metrics=json.dumps(
            _clean(
                {
                    **metrics,
                    "verdict": verdict.value,
                    "verdict_reasons": list(verdict.reasons),
                    "margins": [m.to_dict() for m in margins],
                    "tightest": None if binding is None else binding.label,
                }
            ),
            sort_keys=True,
        ),
    )
    del res  # the time series never leaves the worker
    return _finish(row, t0)


def _finish(row: dict[str, Any], t0: float) -> dict[str, Any]:
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row
