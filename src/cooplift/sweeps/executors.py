"""Where sweep cases run: in-process, on local processes, or on a Dask cluster.

An executor has one verb, ``imap_unordered(fn, items)``, yielding
``(item, result_or_exception)`` pairs as they finish.  ``fn`` must be a
top-level function (picklable by reference) and its results small: a sweep
worker returns metrics, never time series.  At most ``2 x workers`` items are
in flight, so a 10,000-case sweep never holds 10,000 pending tasks.

Workers are started once, at the first call, and kept for the next calls (a
sweep checks its cases and then runs them on the same processes) until
:meth:`close` or the end of a ``with`` block; an interrupted or failed call
stops them at once.

Dask is an optional extra (``pip install cooplift[dask]``): it is imported
only inside :class:`DaskExecutor`.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from cooplift.errors import ConfigError, CoopliftError
from cooplift.parallel import default_workers, run_in_slot, spawn_pool, stop_pool

__all__ = [
    "DaskExecutor",
    "Executor",
    "InlineExecutor",
    "ProcessExecutor",
    "WorkerCrashed",
    "WorkersLost",
    "default_workers",
    "make_executor",
    "spawn_pool",
]

T = TypeVar("T")
R = TypeVar("R")


class Executor(Protocol):
    """Runs a function over items and yields results as they complete."""

    workers: int
    description: str

    def imap_unordered(
        self,
        fn: Callable[[T], R],
        items: Iterable[T],
        *,
        split: Callable[[T], list[T] | None] | None = None,
    ) -> Iterator[tuple[T, R | BaseException]]: ...

    def close(self) -> None: ...


class WorkersLost(CoopliftError, RuntimeError):
    """The workers keep dying: the executor gives up (the finished items were yielded).

    A :class:`CoopliftError`, so that the command line prints it as one line.
    """


class WorkerCrashed(CoopliftError, RuntimeError):
    """An item's worker process died while running it, more often than the retry limit."""


class _Reusable:
    """``with`` support for executors whose workers outlive one call."""

    def close(self) -> None:
        """Stop the workers (a later call starts new ones)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InlineExecutor(_Reusable):
    """Run every item in this process, one after the other (``--workers 1``)."""

    workers = 1
    description = "in-process"

    def imap_unordered(
        self,
        fn: Callable[[T], R],
        items: Iterable[T],
        *,
        split: Callable[[T], list[T] | None] | None = None,
    ) -> Iterator[tuple[T, R | BaseException]]:
        for item in items:  # (nothing here can kill the process running an item)
            try:
                yield item, fn(item)
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as err:  # handed to the caller per item
                yield item, err


def _describe_exit(code: int | None) -> str:
    """How a worker process ended, in words (``-11`` -> ``killed by SIGSEGV``)."""
    if code is None:
        return "ended"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


@dataclass
class _Entry:
    """An item of :meth:`ProcessExecutor.imap_unordered` and what happened to it so far."""

    item: Any
    crashes: int = 0  # workers that died while running it
    reason: str = ""
    slot: int = -1


class ProcessExecutor(_Reusable):
    """Local worker processes (spawn start method), started once and reused.

    A worker that dies (SIGKILL, the OOM killer, a crash in compiled code, a
    user's component calling ``os._exit``) breaks the pool.  The driver then
    looks up which task was *running* on the dead process (each worker notes
    its pid in a shared slot as it starts a task, :func:`~cooplift.parallel.run_in_slot`),
    starts new workers and submits every lost task again.  Only that task is
    charged with the death: the tasks that were queued, or running on a worker
    the broken pool stopped, run again free.  A charged task of several cases
    is split into one-case tasks (``split``), so one bad case cannot take its
    batch with it; a task whose worker died under it more than ``retries``
    times is yielded with a :class:`WorkerCrashed` error naming how the
    process ended, and the other items go on.  Deaths that no running task
    explains (new workers dying as they start) end the iteration with
    :class:`WorkersLost` after six restarts in a row.

    Parameters
    ----------
    workers
        Number of processes.
    retries
        Times a task is run again after its worker died while running it
        (default 1: a case that kills its worker twice is given up).
    """

    def __init__(self, workers: int, *, retries: int = 1) -> None:
        if not (isinstance(workers, int) and workers >= 1):
            raise ConfigError("--workers", "an integer >= 1", workers)
        if not (isinstance(retries, int) and retries >= 0):
            raise ConfigError("retries", "an integer >= 0", retries)
        self.workers = workers
        self.retries = retries
        self.description = f"{workers} local processes"
        self._stack: contextlib.ExitStack | None = None
        self._pool: ProcessPoolExecutor | None = None
        self._slots: Any = None
        self.restarts = 0
        """Pools started again after a worker died (over this executor's life)."""

    def _started(self) -> ProcessPoolExecutor:
        if self._pool is None:
            if self._slots is None:
                ctx = multiprocessing.get_context("spawn")
                self._slots = ctx.RawArray("q", 2 * self.workers)
            stack = contextlib.ExitStack()
            self._pool = stack.enter_context(spawn_pool(self.workers, slots=self._slots))
            self._stack = stack
        return self._pool

    def close(self) -> None:
        """Let the worker processes end (after the work already submitted)."""
        stack = self._stack
        self._pool = self._stack = None
        if stack is not None:
            stack.close()  # spawn_pool's normal exit: shutdown(wait=True)

    def _abort(self) -> None:
        """Stop the worker processes now, cancelling their work."""
        pool, stack = self._pool, self._stack
        self._pool = self._stack = None
        if pool is not None:
            stop_pool(pool)
        if stack is not None:
            stack.close()  # (shutting down a stopped pool returns at once)

    def imap_unordered(
        self,
        fn: Callable[[T], R],
        items: Iterable[T],
        *,
        split: Callable[[T], list[T] | None] | None = None,
    ) -> Iterator[tuple[T, R | BaseException]]:
        """Yield ``(item, fn(item) or its exception)`` as they finish.

        ``split(item)``: smaller items that together do the same work (or
        ``None``); used for an item whose worker died while running it.  The
        yielded pairs are then the smaller items'.
        """
        it = iter(items)
        cap = 2 * self.workers
        pending: dict[Future[R], _Entry] = {}
        again: deque[_Entry] = deque()  # lost with a dead worker, to submit first
        fruitless = 0  # pool restarts in a row that no running task explains
        seen_pool: Any = None
        procs: dict[int, Any] = {}

        def take() -> _Entry | None:
            if again:
                return again.popleft()
            try:
                return _Entry(next(it))
            except StopIteration:
                return None

        try:
            while True:
                broken = False
                pool = self._started()
                slots = self._slots
                while len(pending) < cap:
                    nxt = take()
                    if nxt is None:
                        break
                    used = {e.slot for e in pending.values()}
                    nxt.slot = next(s for s in range(cap) if s not in used)
                    slots[nxt.slot] = 0
                    try:
                        pending[pool.submit(run_in_slot, nxt.slot, fn, nxt.item)] = nxt
                    except (BrokenProcessPool, RuntimeError):  # it broke since the last wait
                        again.appendleft(nxt)
                        broken = True
                        break
                if pool is not seen_pool:  # the worker processes of this pool, as they start
                    seen_pool, procs = pool, {}
                procs.update(getattr(pool, "_processes", None) or {})
                if not pending and not broken:
                    break
                if not broken:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        entry = pending.pop(fut)
                        err = fut.exception()
                        if isinstance(err, BrokenProcessPool):
                            broken = True
                            pending[fut] = entry  # handled with the others below
                            continue
                        fruitless = 0
                        yield entry.item, (err if err is not None else fut.result())
                if not broken:
                    continue
                # every task in flight is lost: find the one running on the dead worker
                lost = list(pending.values())
                pending.clear()
                started = {e.slot: int(slots[e.slot]) for e in lost}
                self._abort()  # (joins the old workers: their exit codes are known now)
                self.restarts += 1
                dead = {
                    p.pid: p.exitcode
                    for p in procs.values()
                    if p.exitcode is not None and p.exitcode != -signal.SIGTERM
                }  # the broken pool stops the others with SIGTERM
                charged = False
                for entry in lost:
                    pid = started[entry.slot]
                    if not pid or (dead and pid not in dead):
                        again.append(entry)  # queued, or on a worker that was only stopped
                        continue
                    charged = True
                    entry.crashes += 1
                    entry.reason = _describe_exit(dead.get(pid, -signal.SIGTERM))
                    parts = split(entry.item) if split is not None else None
                    if parts:
                        again.extend(_Entry(p) for p in parts)
                    elif entry.crashes > self.retries:
                        times = "once" if entry.crashes == 1 else f"{entry.crashes} times"
                        yield (
                            entry.item,
                            WorkerCrashed(
                                f"its worker process died while running it, {times} "
                                f"(last: {entry.reason}); not run again"
                            ),
                        )
                    else:
                        again.append(entry)
                fruitless = 0 if charged else fruitless + 1
                if fruitless > 5:
                    raise WorkersLost(
                        "local worker processes keep dying (killed or out of memory) "
                        f"before they run anything: {fruitless} restarts in a row"
                    )
        except BaseException:  # Ctrl-C, a failed store, an abandoned iteration
            self._abort()
            raise
        last = self._pool
        if last is not None and getattr(last, "_broken", False):
            self._abort()  # a worker died at the very end: start fresh ones next time


class DaskExecutor(_Reusable):
    """Cases as tasks on a Dask cluster (a local cluster is started once and reused).

    Parameters
    ----------
    scheduler
        Address of a running scheduler (``tcp://HOST:PORT``); ``None`` starts a
        :class:`distributed.LocalCluster` for the duration of the sweep.
    workers
        Workers of the local cluster (ignored with ``scheduler``).
    processes
        Local cluster: worker processes (True) or threads in this process.
    retries
        Times a task is resubmitted after it failed (a lost worker is handled
        by the scheduler itself, which reruns its tasks elsewhere).
    """

    def __init__(
        self,
        scheduler: str | None = None,
        *,
        workers: int | None = None,
        processes: bool = True,
        retries: int = 1,
    ) -> None:
        _require_dask()
        self.scheduler = scheduler
        self.n_local = workers or default_workers()
        self.processes = processes
        self.retries = retries
        self.workers = self.n_local
        self.description = (
            f"Dask scheduler {scheduler}"
            if scheduler
            else f"Dask LocalCluster ({self.n_local} {'processes' if processes else 'threads'})"
        )
        self._stack: contextlib.ExitStack | None = None
        self._live: Any = None
        self._cluster: Any = None  # the LocalCluster this executor started

    def _started(self) -> Any:
        if self._live is None:
            stack = contextlib.ExitStack()
            try:
                self._live = stack.enter_context(self._client())
            except BaseException:
                stack.close()
                raise
            self._stack = stack
        return self._live

    def close(self) -> None:
        """Disconnect (and stop the local cluster, if this executor started one)."""
        stack = self._stack
        self._live = self._stack = None
        if stack is not None:
            with contextlib.suppress(Exception):
                stack.close()

    def preflight(self) -> None:
        """Connect to the scheduler once, before anything is written (one-line error if not)."""
        if not self.scheduler:
            return
        with self._client(timeout="5s") as client:
            if not client.scheduler_info().get("workers"):
                raise ConfigError(
                    "--scheduler", "a Dask scheduler with at least one worker", self.scheduler
                )

    @contextlib.contextmanager
    def _client(self, timeout: str = "10s") -> Iterator[Any]:
        from distributed import Client, LocalCluster

        if self.scheduler:
            try:
                client = Client(self.scheduler, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as err:
                raise ConfigError(
                    "--scheduler", f"a reachable Dask scheduler ({err})", self.scheduler
                ) from None
            with client:
                yield client
            return
        with (
            LocalCluster(
                n_workers=self.n_local,
                threads_per_worker=1,
                processes=self.processes,
                dashboard_address=None,
                silence_logs=40,
            ) as cluster,
            Client(cluster) as client,
        ):
            self._cluster = cluster
            try:
                yield client
            finally:
                self._cluster = None

    def imap_unordered(
        self,
        fn: Callable[[T], R],
        items: Iterable[T],
        *,
        split: Callable[[T], list[T] | None] | None = None,
    ) -> Iterator[tuple[T, R | BaseException]]:
        """Yield ``(item, fn(item) or its exception)`` as they finish.

        A lost worker is the scheduler's business: it runs the worker's tasks
        again elsewhere, and gives a task up (``KilledWorker``) once workers
        died running it more than ``distributed.scheduler.allowed-failures``
        times (Dask's default: 3).  A worker holds more tasks than the one it
        runs, and the scheduler charges all of them, so a task given up is
        split (``split``, as in :meth:`ProcessExecutor.imap_unordered`) into
        smaller ones, so that one bad case does not take its batch with it, and
        a task that cannot be split runs once more with nothing else in flight;
        given up again, it is yielded with a :class:`WorkerCrashed` error.
        """
        from distributed import wait as dask_wait
        from distributed.scheduler import KilledWorker

        it = iter(items)
        client = self._started()
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        self.workers = n_workers
        limit = 2 * n_workers
        pending: dict[Any, tuple[Any, T, bool]] = {}  # key -> (future, item, run alone)
        again: deque[T] = deque()  # parts of a task given up, to submit first
        alone: deque[T] = deque()  # given up among others: to run once more, alone

        def submit(item: T, solo: bool) -> None:
            fut = client.submit(fn, item, pure=False, retries=self.retries)
            pending[fut.key] = (fut, item, solo)

        def fill() -> None:
            while alone:  # a suspect runs with nothing else in flight
                if pending:
                    return
                submit(alone.popleft(), True)
                return
            while len(pending) < limit:
                if again:
                    item = again.popleft()
                else:
                    try:
                        item = next(it)
                    except StopIteration:
                        return
                submit(item, False)

        try:
            fill()
            while pending:
                fut = self._next_done([f for f, _, _ in pending.values()], dask_wait)
                if fut is None:
                    continue
                _, item, solo = pending.pop(fut.key)
                try:
                    result: Any = fut.result()
                except (KeyboardInterrupt, SystemExit):
                    raise
                except KilledWorker as err:
                    fut.release()
                    parts = split(item) if split is not None else None
                    if parts or not solo:
                        # a worker holds more than the task it runs, and every task it held
                        # is charged with its death: the one that kills runs alone to be sure
                        if parts:
                            again.extend(parts)
                        else:
                            alone.append(item)
                        fill()
                        continue
                    result = WorkerCrashed(
                        "Dask workers died while running it alone, each time (KilledWorker: "
                        "more than distributed.scheduler.allowed-failures); not run again"
                    )
                    result.__cause__ = err
                except Exception as err:  # a failed task
                    result = err
                fut.release()
                yield item, result
                fill()
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel([f for f, _, _ in pending.values()])
            self.close()
            raise

    def _next_done(self, futures: list[Any], dask_wait: Any) -> Any:
        """A finished future of ``futures``, or ``None`` after a few seconds without one.

        Waiting, the local cluster is kept at its size: a ``LocalCluster``
        closes a worker whose process keeps dying as it restarts (one that
        did not come back within ``distributed.deploy.lost-worker-timeout``),
        and with none left the sweep would wait forever.
        """
        try:
            done = dask_wait(futures, timeout=5.0, return_when="FIRST_COMPLETED").done
        except TimeoutError:
            done = set()
        if done:
            return next(iter(done))
        cluster = self._cluster
        if cluster is not None:
            with contextlib.suppress(Exception):
                if len(cluster.scheduler_info.get("workers", {})) < self.n_local:
                    cluster.scale(self.n_local)  # reopens the closed workers
        return None


def _require_dask() -> None:
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError:
        raise CoopliftError(
            "Dask is not installed: pip install 'cooplift[dask]' (needed for "
            "--scheduler and --dask-local)"
        ) from None


def make_executor(
    workers: int | None = None, *, scheduler: str | None = None, dask_local: bool = False
) -> Executor:
    """The executor the CLI options ask for.

    ``scheduler`` (a Dask address) wins over ``dask_local``; otherwise local
    processes (``workers`` of them, default all cores), in-process when 1.
    """
    if scheduler and dask_local:
        raise ConfigError("--scheduler", "either --scheduler or --dask-local, not both", scheduler)
    if scheduler:
        return DaskExecutor(scheduler)
    if dask_local:
        from cooplift.budgets import workers_from

        if workers is not None:
            workers = workers_from("--workers", workers)
        return DaskExecutor(None, workers=workers)
    from cooplift.budgets import workers_from

    n = default_workers() if workers is None else workers_from("--workers", workers)
    return InlineExecutor() if n == 1 else ProcessExecutor(n)
