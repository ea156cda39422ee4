"""The sweep worker: run cases, return their metrics rows (never their time series).

:func:`run_batch`, :func:`check_batch` and :func:`run_case` are top-level
functions of a module without side effects at import, so process pools with
the spawn start method and Dask workers can import them by name.

A :class:`CaseBatch` is many cases of one sweep: the sweep's shared part (its
base scenario, overrides and pass window: a :class:`SweepContext`, pickled
once by the driver) and, per case, only its index, key and axis values.  A
worker unpickles a context once and keeps it (:func:`context_of`), builds
each case from it exactly as the planner did (:func:`~cooplift.sweeps.spec.build_case`),
checks that the case's key is the planned one, and runs it.

A row is a flat dict of numbers and short strings plus one JSON blob; the
:class:`~cooplift.sim.SimulationResult` is dropped before the next case, so a
worker never holds more than one case's time series.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import socket
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cooplift.capacity.batched import engine_of
from cooplift.capacity.scenario import payload_fields
from cooplift.capacity.search import Evaluation
from cooplift.errors import ConfigError, InfeasibleLoadError
from cooplift.requirements import judge
from cooplift.scenarios.base import parse_scenario
from cooplift.sim.result import ExitStatus, SimulationResult

__all__ = [
    "METRIC_COLUMNS",
    "CaseBatch",
    "CaseFailure",
    "CaseTask",
    "SweepContext",
    "check_batch",
    "context_of",
    "run_batch",
    "run_case",
]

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


@dataclass(frozen=True)
class SweepContext:
    """What every case of one sweep shares (sent to a worker once, then kept)."""

    base: Any
    """The base scenario object (pickled with its class, so a user's plugin stays itself)."""
    overrides: dict[str, Any]
    error_bound: float
    error_after: float = 0.0


@dataclass(frozen=True)
class CaseBatch:
    """Cases of one sweep for one task: ``(index, key, params)`` each, and the shared context.

    ``context`` is the pickled :class:`SweepContext` (the same bytes object for
    every batch of a sweep, so the driver pickles it once); ``token`` names it
    in a worker's cache.
    """

    token: str
    context: bytes
    cases: tuple[tuple[int, str, dict[str, Any]], ...]
    threads: int | None = None
    """Numba threads of the worker's batches (``None``: every core; 1 in a pool worker)."""

    def __len__(self) -> int:
        return len(self.cases)


@dataclass(frozen=True)
class CaseFailure:
    """A case whose run raised (a bug, not a result): not stored, retried on the next run."""

    index: int
    message: str


#: Contexts this process has unpickled, newest last (a worker serves one sweep at a time).
_CONTEXTS: OrderedDict[str, SweepContext] = OrderedDict()
_KEEP_CONTEXTS = 4


_CONTEXTS_LOCK = threading.Lock()  # Dask may run tasks on threads of one process


def context_of(batch: CaseBatch) -> SweepContext:
    """The batch's context, unpickled once per process and kept for the next batches."""
    with _CONTEXTS_LOCK:
        ctx = _CONTEXTS.get(batch.token)
        if ctx is None:
            ctx = pickle.loads(batch.context)
            _CONTEXTS[batch.token] = ctx
            while len(_CONTEXTS) > _KEEP_CONTEXTS:
                _CONTEXTS.popitem(last=False)
        else:
            _CONTEXTS.move_to_end(batch.token)
        return ctx


def _build(ctx: SweepContext, key: str, params: Mapping[str, Any]) -> Any:
    from cooplift.sweeps.spec import build_case, case_key

    sc = build_case(ctx.base, ctx.overrides, params)
    got = case_key(sc.model_dump(mode="json", exclude_none=True), ctx.error_bound, ctx.error_after)
    if got != key:  # the worker would run another scenario than the one planned
        raise RuntimeError(
            f"case {params!r} rebuilt in the worker has key {got}, planned {key} "
            "(is the scenario class deterministic?)"
        )
    return sc


def run_batch(batch: CaseBatch) -> list[dict[str, Any] | CaseFailure]:
    """Run every case of ``batch``; one row (or :class:`CaseFailure`) per case, in order.

    The cases run through :func:`~cooplift.capacity.batched.run_scenarios`:
    those whose compositions allow step together in batches of the compiled
    engine (``batch.threads`` numba threads), the others one by one, as
    ``cooplift run`` runs them; each row's ``engine`` names the engine that
    ran it.  A case that raises does not stop the others of its batch.
    """
    from cooplift.capacity.batched import run_scenarios

    ctx = context_of(batch)
    out: list[dict[str, Any] | CaseFailure | None] = [None] * len(batch.cases)
    built: list[tuple[int, Any, float]] = []  # (position, scenario, seconds to build)
    for pos, (index, key, params) in enumerate(batch.cases):
        t0 = time.perf_counter()
        try:
            built.append((pos, _build(ctx, key, params), time.perf_counter() - t0))
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as err:  # reported per case by the runner
            out[pos] = _failure(index, err)
    t0 = time.perf_counter()
    share, left = 0.0, 0  # a batch's time per world, and its worlds still to be rowed

    def row(k: int, outcome: SimulationResult | Exception) -> dict[str, Any] | CaseFailure:
        """Case ``k``'s row, made as soon as its run is done (its series dropped with it).

        Its ``wall_s``: its build, its run (an equal share of its batch's) and its row.
        """
        nonlocal t0, share, left
        pos, sc, build_s = built[k]
        index, key, params = batch.cases[pos]
        now = time.perf_counter()
        since = now - t0  # since the previous row was made
        worlds = getattr(outcome, "metadata", {}).get("batch_worlds")
        if worlds:
            if left == 0:  # the batch's first row: the batch ran since
                share, left, since = since / worlds, int(worlds), 0.0
            left -= 1
            since += share
        try:
            return _row(
                sc,
                index,
                key,
                params,
                ctx.error_bound,
                ctx.error_after,
                outcome,
                now - build_s - since,
            )
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as err:  # reported per case by the runner
            return _failure(index, err)
        finally:
            t0 = time.perf_counter()

    rows = run_scenarios([sc for _, sc, _ in built], threads=batch.threads, then=row)
    for (pos, _, _), r in zip(built, rows, strict=True):
        out[pos] = r
    return [r for r in out if r is not None]


def _failure(index: int, err: BaseException) -> CaseFailure:
    return CaseFailure(index, f"{type(err).__name__}: {err}".splitlines()[0])


def check_batch(batch: CaseBatch) -> tuple[int, str, str, Any] | None:
    """Build every case of ``batch`` as ``cooplift run`` would (without running it).

    Returns ``None`` when all can run, else ``(index, field, expected, got)``
    of the first :class:`~cooplift.errors.ConfigError` (see
    :func:`~cooplift.sweeps.spec.check_cases`).
    """
    from cooplift.sweeps.spec import _check_case

    ctx = context_of(batch)
    for index, key, params in batch.cases:
        try:
            _check_case(_build(ctx, key, params), params)
        except ConfigError as err:
            got = err.got
            try:
                pickle.dumps(got)
            except Exception:  # pragma: no cover - an unpicklable value: send its repr
                got = repr(got)
            return index, err.field, err.expected, got
    return None


def run_case(task: CaseTask) -> dict[str, Any]:
    """Run one case and return its row for the results store.

    A case that its scenario rejects at build time (e.g. a payload the motors
    cannot hold at rest) gives a row with status ``"rejected"``.  Other
    exceptions propagate: the runner reports them and does not store a row,
    so a re-run retries the case.
    """
    t0 = time.perf_counter()
    sc = task.scenario if task.scenario is not None else parse_scenario(task.doc)
    try:
        outcome: SimulationResult | Exception = sc.run()
    except (InfeasibleLoadError, ConfigError) as err:
        outcome = err
    return _row(
        sc, task.index, task.key, task.params, task.error_bound, task.error_after, outcome, t0
    )


def _row(
    sc: Any,
    index: int,
    key: str,
    params: Mapping[str, Any],
    error_bound: float,
    error_after: float,
    outcome: SimulationResult | Exception,
    t0: float,
) -> dict[str, Any]:
    """The row of a case whose ``sc.run()`` gave ``outcome`` (its result or its exception).

    Only a refusal (:class:`InfeasibleLoadError`, :class:`ConfigError`) is a
    row; another exception is raised again (a bug: not stored, retried).
    """
    row: dict[str, Any] = {"case_key": key, "idx": index}
    row["params"] = json.dumps(_clean(params), sort_keys=True)
    row["payload_kg"] = _num(sc.payload_kg)
    row["controller"] = getattr(getattr(sc, "controller", None), "type", None)
    if isinstance(outcome, InfeasibleLoadError | ConfigError):
        err = outcome
        # only a payload the actuators cannot hold is a load-capacity verdict; any
        # other refusal is this case's configuration (deterministic, so stored too)
        static = isinstance(err, InfeasibleLoadError) or (
            getattr(err, "field", None) in payload_fields(sc)
        )
        rejected = "static_hold" if static else f"invalid[{getattr(err, 'field', '?')}]"
        row.update(
            status="rejected",
            passed=0,
            feasible=0,
            binding_constraint=rejected,
            binding_time_s=0.0,
            message=str(err),
            metrics=json.dumps({}),
        )
        return _finish(row, t0)
    if isinstance(outcome, BaseException):
        raise outcome
    res = outcome
    if res.status is ExitStatus.INTERRUPTED:
        raise KeyboardInterrupt
    # the one definition of pass: the scenario's requirements, with the sweep's E_max window
    req = sc.resolved_requirements(error_bound=error_bound, error_after=error_after)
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
        engine=engine_of(res),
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
