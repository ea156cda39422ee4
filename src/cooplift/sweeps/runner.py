"""Run a sweep into its store, resuming where an earlier run stopped."""

from __future__ import annotations

import hashlib
import json
import math
import pickle
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cooplift.errors import ConfigError
from cooplift.sweeps.executors import Executor, InlineExecutor, WorkerCrashed, WorkersLost
from cooplift.sweeps.spec import SweepPlan, check_cases, load_spec, plan_sweep
from cooplift.sweeps.store import SweepStore
from cooplift.sweeps.worker import CaseBatch, CaseFailure, SweepContext, check_batch, run_batch

__all__ = ["SweepRun", "batches", "open_sweep", "run_sweep"]

#: Aim of one task's compute time [s]: long enough that a task's overhead (a
#: round trip to a worker, one store transaction) is small and that its cases
#: fill batches of the compiled engine (:mod:`cooplift.capacity.batched`),
#: short enough to balance the end of the sweep between workers and to commit often.
TASK_SECONDS = 2.0
#: Most cases in one task (and so in one store transaction).
MAX_BATCH = 64
#: Cases per task of the check before the store exists (a check is milliseconds).
CHECK_BATCH = 64


@dataclass
class SweepRun:
    """What one invocation of :func:`run_sweep` did.

    Attributes
    ----------
    total
        Cases in the sweep.
    skipped
        Cases already in the store when the run started.
    stored
        Cases run and stored now.
    failed
        ``(case index, one-line error)`` of cases that raised, or whose worker
        process died while running them more often than the executor retries
        (see :class:`~cooplift.sweeps.executors.ProcessExecutor`); they are
        not stored but noted in the store's ``failures`` table, and the next
        run retries them.
    aborted
        Why the run stopped before every case was tried (the workers keep
        dying before they run anything), or ``None``.
    """

    total: int
    skipped: int
    stored: int = 0
    failed: list[tuple[int, str]] = field(default_factory=list)
    aborted: str | None = None

    @property
    def complete(self) -> bool:
        return self.skipped + self.stored == self.total


def _context(plan: SweepPlan) -> tuple[str, bytes]:
    """The sweep's shared part, pickled once, and its token (for the workers' caches)."""
    if plan.base is None:
        raise ValueError("a plan made by plan_sweep (it holds the base scenario)")
    ctx = SweepContext(plan.base, dict(plan.spec.overrides), plan.error_bound, plan.error_after)
    blob = pickle.dumps(ctx, protocol=pickle.HIGHEST_PROTOCOL)
    return hashlib.sha256(plan.plan_hash.encode() + blob).hexdigest()[:24], blob


def batches(
    plan: SweepPlan,
    cases: Sequence[tuple[int, str, dict[str, Any]]],
    size: Callable[[], int],
    *,
    threads: int | None = None,
) -> Iterator[CaseBatch]:
    """``cases`` of ``plan`` as consecutive :class:`CaseBatch` es, each ``size()`` long.

    ``threads``: numba threads each task's batches step their worlds on
    (``None``: every core, for a task run in this process).
    """
    token, blob = _context(plan)
    i = 0
    while i < len(cases):
        n = max(1, int(size()))
        yield CaseBatch(token, blob, tuple(cases[i : i + n]), threads)
        i += n


def _one_case_each(batch: CaseBatch) -> list[CaseBatch] | None:
    """A batch of several cases as one-case batches (``None`` for a single case)."""
    if len(batch.cases) < 2:
        return None
    return [CaseBatch(batch.token, batch.context, (c,), batch.threads) for c in batch.cases]


def _check_on(plan: SweepPlan, executor: Executor) -> None:
    """Build every case as ``cooplift run`` would, on the executor's workers.

    Raises the :class:`ConfigError` of the first case (in plan order) that cannot run.
    """
    cases = [(c.index, c.key, c.params) for c in plan.cases]
    first: tuple[int, str, str, Any] | None = None
    for _, res in executor.imap_unordered(check_batch, batches(plan, cases, lambda: CHECK_BATCH)):
        if isinstance(res, BaseException):
            raise res
        if res is not None and (first is None or res[0] < first[0]):
            first = res
    if first is not None:
        _, fld, expected, got = first  # the field already names the case
        raise ConfigError(fld, expected, got)


def open_sweep(
    spec_path: str | Path, db: str | Path, executor: Executor | None = None
) -> tuple[SweepPlan, SweepStore]:
    """Validate the sweep file, plan its cases and open (or create) its store.

    Every configuration error is raised before the store is touched: every
    case is built as ``cooplift run`` builds it (:func:`check_cases`), except
    when ``db`` already holds this very plan (its cases were checked when it
    was created), so a resumed sweep starts at once.  With ``executor`` the
    check runs on its workers, many cases per task, and the workers stay up
    for :func:`run_sweep` (on an error they are stopped).
    """
    spec, root = load_spec(spec_path)
    plan = plan_sweep(spec, root, check=False)
    if SweepStore.existing_plan_hash(db) != plan.plan_hash:
        # (a reordered spec is checked again: cheap next to running it)
        if executor is None or isinstance(executor, InlineExecutor):
            check_cases(plan)
        else:
            try:
                _check_on(plan, executor)
            except BaseException:
                executor.close()
                raise
    meta: dict[str, Any] = {
        "name": spec.name or Path(spec_path).stem,
        "description": spec.description,
        "scenario": plan.source,
        "kind": plan.kind,
        "sampling": spec.sampling,
        "plan_hash": plan.plan_hash,
        "n_cases": len(plan.cases),
        "axes": plan.axes,
        "error_bound": plan.error_bound,
        "error_after": plan.error_after,
        "spec": spec.model_dump(mode="json"),
    }
    rows = [(c.index, c.key, json.dumps(c.params, sort_keys=True)) for c in plan.cases]
    store = SweepStore.create_or_resume(db, meta=meta, plan=rows)
    try:
        store.lock_for_run()
    except BaseException:
        store.close()
        raise
    return plan, store


class _Sizer:
    """Cases per task from the measured time per case (:data:`TASK_SECONDS` a task).

    Starts at one case per task; never so large that fewer than four tasks per
    worker remain, so the last tasks end together.
    """

    def __init__(self, todo: int, workers: int, fixed: int | None) -> None:
        self.left = todo
        self.workers = max(1, workers)
        self.fixed = fixed
        self.seconds = 0.0
        self.cases = 0

    def record(self, rows: Sequence[Any]) -> None:
        for r in rows:
            if isinstance(r, dict) and r.get("wall_s") is not None:
                self.seconds += float(r["wall_s"])
                self.cases += 1

    def __call__(self) -> int:
        if self.fixed is not None:
            n = self.fixed
        elif self.cases == 0:
            n = 1
        else:
            per = self.seconds / self.cases
            n = max(1, min(MAX_BATCH, math.floor(TASK_SECONDS / max(per, 1e-6))))
            n = max(1, min(n, self.left // (4 * self.workers) or 1))
        n = min(n, max(self.left, 1))
        self.left -= n
        return n


def run_sweep(
    plan: SweepPlan,
    store: SweepStore,
    executor: Executor | None = None,
    *,
    on_start: Callable[[int, int], None] | None = None,
    on_case: Callable[[dict[str, Any] | None, str | None], None] | None = None,
    batch_size: int | None = None,
) -> SweepRun:
    """Run the cases of ``plan`` that ``store`` does not hold yet.

    Parameters
    ----------
    plan, store
        From :func:`open_sweep`.
    executor
        Where to run (default: in this process).  Its workers are stopped
        when the sweep ends.
    on_start
        Called once with ``(cases to run, cases already stored)``.
    on_case
        Called after each case with ``(row, None)`` or ``(None, error)``.
    batch_size
        Cases per task; default: adaptive, about :data:`TASK_SECONDS` of
        compute per task (one case per task until the first has been timed).
        The rows do not depend on it.

    The rows of a task are written in one transaction as soon as it finishes
    (streamed: nothing is held back for the end); ``KeyboardInterrupt``
    propagates after the executor has been stopped, with every finished task
    stored.
    """
    if batch_size is not None and not (isinstance(batch_size, int) and batch_size >= 1):
        raise ConfigError("batch_size", "an integer >= 1", batch_size)
    ex = executor if executor is not None else InlineExecutor()
    done = store.done_keys()
    index = store.plan_index()  # a reordered spec keeps the indices of the store's plan
    todo = [(index.get(c.key, c.index), c.key, c.params) for c in plan.cases if c.key not in done]
    run = SweepRun(total=len(plan.cases), skipped=len(plan.cases) - len(todo))
    if on_start is not None:
        on_start(len(todo), run.skipped)
    sizer = _Sizer(len(todo), getattr(ex, "workers", 1), batch_size)
    keys = {i: k for i, k, _ in todo}
    try:
        # one process per core, each stepping its batches on one thread; in this process,
        # a batch steps its worlds on every core
        threads = None if isinstance(ex, InlineExecutor) else 1
        items = batches(plan, todo, sizer, threads=threads)
        try:
            results = ex.imap_unordered(run_batch, items, split=_one_case_each)
        except TypeError:  # an executor of one's own, without ``split``
            results = ex.imap_unordered(run_batch, items)
        for batch, result in results:
            crashed = isinstance(result, WorkerCrashed)
            if isinstance(result, BaseException):  # the whole task failed
                msg = str(result) if crashed else f"{type(result).__name__}: {result}"
                msg = msg.splitlines()[0]
                result = [CaseFailure(i, msg) for i, _, _ in batch.cases]
            rows = [r for r in result if isinstance(r, dict)]
            sizer.record(rows)
            run.stored += store.insert_many(rows)  # a key already stored is kept, not counted
            failures = [r for r in result if isinstance(r, CaseFailure)]
            store.record_failures(
                [
                    (keys[f.index], f.index, "crashed" if crashed else "raised", f.message)
                    for f in failures
                ]
            )
            for r in result:
                if isinstance(r, CaseFailure):
                    run.failed.append((r.index, r.message))
                if on_case is not None:
                    if isinstance(r, CaseFailure):
                        on_case(None, r.message)
                    else:
                        on_case(r, None)
    except WorkersLost as err:  # the finished cases are stored; a resume runs the others
        run.aborted = str(err)
    finally:
        ex.close()
    return run
