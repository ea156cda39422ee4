"""Run a sweep into its store, resuming where an earlier run stopped."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cooplift.sweeps.executors import Executor, InlineExecutor
from cooplift.sweeps.spec import SweepPlan, check_cases, load_spec, plan_sweep
from cooplift.sweeps.store import SweepStore
from cooplift.sweeps.worker import CaseTask, run_case

__all__ = ["SweepRun", "open_sweep", "run_sweep"]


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
        ``(case index, one-line error)`` of cases whose worker raised; they
        are not stored, so the next run retries them.
    """

    total: int
    skipped: int
    stored: int = 0
    failed: list[tuple[int, str]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.skipped + self.stored == self.total


def open_sweep(spec_path: str | Path, db: str | Path) -> tuple[SweepPlan, SweepStore]:
    """Validate the sweep file, plan its cases and open (or create) its store.

    Every configuration error is raised before the store is touched: every
    case is built as ``cooplift run`` builds it (:func:`check_cases`), except
    when ``db`` already holds this very plan (its cases were checked when it
    was created), so a resumed sweep starts at once.
    """
    spec, root = load_spec(spec_path)
    plan = plan_sweep(spec, root, check=False)
    if SweepStore.existing_plan_hash(db) != plan.plan_hash:
        check_cases(plan)  # (a reordered spec is checked again: cheap next to running it)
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


def run_sweep(
    plan: SweepPlan,
    store: SweepStore,
    executor: Executor | None = None,
    *,
    on_start: Callable[[int, int], None] | None = None,
    on_case: Callable[[dict[str, Any] | None, str | None], None] | None = None,
) -> SweepRun:
    """Run the cases of ``plan`` that ``store`` does not hold yet.

    Parameters
    ----------
    plan, store
        From :func:`open_sweep`.
    executor
        Where to run (default: in this process).
    on_start
        Called once with ``(cases to run, cases already stored)``.
    on_case
        Called after each case with ``(row, None)`` or ``(None, error)``.

    Each row is written in its own transaction as soon as its case finishes;
    ``KeyboardInterrupt`` propagates after the executor has been stopped, with
    every finished case stored.
    """
    ex = executor if executor is not None else InlineExecutor()
    done = store.done_keys()
    index = store.plan_index()  # a reordered spec keeps the indices of the store's plan
    todo = [
        CaseTask(
            index.get(c.key, c.index),
            c.key,
            c.params,
            c.doc,
            c.error_bound,
            c.error_after,
            c.scenario,
        )
        for c in plan.cases
        if c.key not in done
    ]
    run = SweepRun(total=len(plan.cases), skipped=len(plan.cases) - len(todo))
    if on_start is not None:
        on_start(len(todo), run.skipped)
    for task, result in ex.imap_unordered(run_case, todo):
        if isinstance(result, BaseException):
            msg = f"{type(result).__name__}: {result}".splitlines()[0]
            run.failed.append((task.index, msg))
            if on_case is not None:
                on_case(None, msg)
            continue
        store.insert(result)  # False only if another run stored it meanwhile
        run.stored += 1
        if on_case is not None:
            on_case(result, None)
    return run
