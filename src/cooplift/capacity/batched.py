"""Many scenarios' runs, as batches of the compiled engine where their compositions allow.

The studies (a sweep's cases, the masses of a capacity round, the N draws of
``dlcc --uncertain``) run many scenarios that differ only in parameters.
:func:`run_scenarios` gives each the result :meth:`Scenario.run
<cooplift.scenarios.base.ScenarioBase.run>` gives it (the same arrays, status,
message, metadata and verdict) and steps the ones that can share a call in
batches of :func:`~cooplift.sim.compiled.batch.run_batch` (numba threads over
worlds in this process).  A scenario runs on its own, exactly as
``Scenario.run`` does, when

- its ``sim.engine`` is ``"python"``, or its kind (or a user's subclass) has a
  compiled loop or a ``run`` of its own;
- a component offers no kernel (it runs on the Python loop);
- its run is long enough that ``Scenario.run`` checks its memory budget;
- no other scenario of the call has its kernels and sim settings (a batch of one);
- its group cannot be a batch (record types differ) or the batch raises: each of
  the group then runs on its own, so that it fails (or not) as it does alone.

:func:`engine_of` names the engine that ran a result: ``"compiled-batch"``,
``"compiled"`` or ``"python"``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from cooplift.sim.result import SimulationResult

__all__ = ["BATCH_WORLDS", "can_batch", "engine_of", "run_scenarios"]

T = TypeVar("T")

#: Most worlds in one batch: their log buffers are held together (a 5 s run at 1 kHz of
#: Paper B Case 2 logs about 3 MB), and a batch this size keeps every thread busy.
BATCH_WORLDS = 16


def engine_of(res: SimulationResult) -> str:
    """The engine that ran ``res``: ``"compiled-batch"``, ``"compiled"`` or ``"python"``."""
    if "batch_worlds" in res.metadata:
        return "compiled-batch"
    return str(res.metadata.get("engine", "python"))


@contextlib.contextmanager
def _threads(n: int | None) -> Iterator[None]:
    """Numba's threads for the block (``None``: as they are)."""
    if n is None:
        yield
        return
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(n), getattr(numba.config, "NUMBA_NUM_THREADS", 1))))
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _batchable(sc: Any) -> tuple[Any, Any, str] | None:
    """``(prepared run, kernel plan, engine reason)`` of a scenario a batch may run, else None."""
    from cooplift.scenarios.base import ScenarioBase
    from cooplift.sim.compiled.compose import kernel_plan

    cls = type(sc)
    if sc.sim.engine == "python" or any(
        getattr(cls, name) is not getattr(ScenarioBase, name)
        for name in ("compiled_loop", "run", "_run_engine")
    ):  # a kind (or a user's class) that runs its own way runs as it does
        return None
    if sc.sim.t_final / sc.sim.dt_control > 1e6:  # Scenario.run checks its budget first
        return None
    prep = sc._prepared()
    plan, why = kernel_plan(prep)
    if plan is None:
        return None
    return prep, plan, why


def can_batch(sc: Any) -> bool:
    """Whether :func:`run_scenarios` would step ``sc`` in a batch (beside its like)."""
    try:
        return _batchable(sc) is not None
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception:  # prepare() refuses it: it runs (and fails) on its own
        return False


def _group_key(prep: Any, plan: Any) -> tuple:
    st = prep.settings
    kernels = tuple(
        (role, tuple(sorted(spec.functions.items())), tuple(spec.diagnostics.items()))
        for role, spec in sorted(plan.items())
    )
    return (kernels, st.n_control_steps, st.substeps, st.dt_control, st.state_bound)


def _single(sc: Any) -> SimulationResult | Exception:
    try:
        return sc.run()
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as err:  # the caller's, per scenario (a refusal is a result of a study)
        return err


def run_scenarios(
    scenarios: Sequence[Any],
    *,
    worlds: int = BATCH_WORLDS,
    threads: int | None = None,
    then: Callable[[int, SimulationResult | Exception], T] | None = None,
) -> list[Any]:
    """Each scenario's ``run()`` result, or the exception its ``run()`` raises, in order.

    Parameters
    ----------
    scenarios
        Scenario objects (:mod:`cooplift.scenarios`).
    worlds
        Most worlds in one batch.
    threads
        Numba threads a batch steps its worlds on (``None``: numba's setting,
        every core; a process that shares the cores with others asks for 1).
    then
        ``then(k, outcome)`` is called as soon as scenario ``k``'s run is done
        and its value is returned in place of the outcome, so that a caller who
        keeps only numbers (a sweep's row, an evaluation's margins) holds at most
        one batch's time series.
    """
    from cooplift.sim.compiled.batch import run_batch

    take = then if then is not None else (lambda k, outcome: outcome)
    out: dict[int, Any] = {}
    groups: dict[tuple, list[tuple[int, Any, Any, str]]] = {}
    for k, sc in enumerate(scenarios):
        try:
            got = _batchable(sc)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as err:  # prepare() refused it, as run() would
            out[k] = take(k, err)
            continue
        if got is None:
            out[k] = take(k, _single(sc))
            continue
        prep, plan, why = got
        groups.setdefault(_group_key(prep, plan), []).append((k, prep, plan, why))
    size = max(1, int(worlds))
    for members in groups.values():
        for at in range(0, len(members), size):
            part = members[at : at + size]
            results: list[SimulationResult] | None = None
            if len(part) > 1:
                try:
                    with _threads(threads):
                        results = run_batch([p for _, p, _, _ in part], [q for _, _, q, _ in part])
                except (KeyboardInterrupt, SystemExit):
                    raise
                except Exception:  # e.g. record types that differ: each runs alone, as run()
                    results = None
            if results is None:
                for k, *_ in part:
                    out[k] = take(k, _single(scenarios[k]))
                continue
            for (k, prep, _, why), res in zip(part, results, strict=True):
                out[k] = take(k, _finish(scenarios[k], prep, res, why))
            del results  # (the batch's buffers go with its last result)
    assert len(out) == len(scenarios)  # every scenario got its result or its exception
    return [out[k] for k in range(len(scenarios))]


def _finish(sc: Any, prep: Any, res: SimulationResult, why: str) -> SimulationResult | Exception:
    """What ``Scenario.run`` does to a compiled run's result (extra metrics, engine, verdict)."""
    try:
        if prep.finalize is not None:
            prep.finalize(res)
        res.metadata.update(engine="compiled", engine_reason=why)
        res.log_every = sc.sim.log_every
        return sc.judge(res)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as err:  # as run() would raise it
        return err
