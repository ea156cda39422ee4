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
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol, TypeVar

from cooplift.errors import ConfigError, CoopliftError
from cooplift.parallel import default_workers, spawn_pool, stop_pool

__all__ = [
    "DaskExecutor",
    "Executor",
    "InlineExecutor",
    "ProcessExecutor",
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
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | BaseException]]: ...

    def close(self) -> None: ...


class WorkersLost(CoopliftError, RuntimeError):
    """The workers keep dying: the executor gives up (the finished items were yielded).

    A :class:`CoopliftError`, so that the command line prints it as one line.
    """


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
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | BaseException]]:
        for item in items:
            try:
                yield item, fn(item)
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as err:  # handed to the caller per item
                yield item, err


class ProcessExecutor(_Reusable):
    """Local worker processes (spawn start method), started once and reused.

    A worker that dies (SIGKILL, the OOM killer, a crash in compiled code)
    breaks the pool: new workers are started and the items that were in
    flight are submitted again, each at most ``retries`` times; an item that
    keeps killing its worker is yielded with the error.

    Parameters
    ----------
    workers
        Number of processes.
    retries
        Times an item lost with a dead worker is run again.
    """

    def __init__(self, workers: int, *, retries: int = 1) -> None:
        if not (isinstance(workers, int) and workers >= 1):
            raise ConfigError("--workers", "an integer >= 1", workers)
        self.workers = workers
        self.retries = retries
        self.description = f"{workers} local processes"
        self._stack: contextlib.ExitStack | None = None
        self._pool: ProcessPoolExecutor | None = None

    def _started(self) -> ProcessPoolExecutor:
        if self._pool is None:
            stack = contextlib.ExitStack()
            self._pool = stack.enter_context(spawn_pool(self.workers))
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
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | BaseException]]:
        it = iter(items)
        pending: dict[Future[R], tuple[T, int]] = {}
        again: list[tuple[T, int]] = []  # lost with a dead worker: (item, tries so far)
        fruitless = 0  # pool restarts in a row with nothing finished in between
        ran = False  # the current pool finished an item (a death before that is not the items')

        def take() -> tuple[T, int] | None:
            if again:
                return again.pop(0)
            try:
                return next(it), 0
            except StopIteration:
                return None

        try:
            while True:
                broken = False
                pool = self._started()
                while len(pending) < 2 * self.workers:
                    nxt = take()
                    if nxt is None:
                        break
                    try:
                        pending[pool.submit(fn, nxt[0])] = nxt
                    except BrokenProcessPool:  # it broke since the last wait: not run, not tried
                        again.insert(0, nxt)
                        broken = True
                        break
                if not pending and not broken:
                    break
                if not broken:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        item, tries = pending.pop(fut)
                        err = fut.exception()
                        if isinstance(err, BrokenProcessPool):
                            broken = True
                            pending[fut] = (item, tries)  # handled with the others below
                            continue
                        fruitless, ran = 0, True
                        yield item, (err if err is not None else fut.result())
                if broken:  # every item in flight is lost: new workers, submit them again
                    fruitless += 1
                    if fruitless > 5:
                        raise WorkersLost(
                            "local worker processes keep dying (killed or out of memory) "
                            "before they finish anything"
                        )
                    lost = list(pending.values())
                    pending.clear()
                    self._abort()
                    for item, tries in lost:
                        if not ran:  # the pool died starting up: not these items' doing
                            again.append((item, tries))
                        elif tries < self.retries:
                            again.append((item, tries + 1))
                        else:
                            yield item, BrokenProcessPool("a worker process died (retried)")
                    ran = False
        except BaseException:  # Ctrl-C, a failed store, an abandoned iteration
            self._abort()
            raise
        pool = self._pool
        if pool is not None and getattr(pool, "_broken", False):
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
            yield client

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | BaseException]]:
        from distributed import as_completed

        it = iter(items)
        client = self._started()
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        self.workers = n_workers
        limit = 2 * n_workers
        pending: dict[Any, tuple[Any, T]] = {}
        ac = as_completed()

        def fill() -> None:
            while len(pending) < limit:
                try:
                    item = next(it)
                except StopIteration:
                    return
                fut = client.submit(fn, item, pure=False, retries=self.retries)
                pending[fut.key] = (fut, item)
                ac.add(fut)

        try:
            fill()
            for fut in ac:
                _, item = pending.pop(fut.key)
                try:
                    result: Any = fut.result()
                except (KeyboardInterrupt, SystemExit):
                    raise
                except Exception as err:  # a failed or killed task
                    result = err
                fut.release()
                yield item, result
                fill()
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel([f for f, _ in pending.values()])
            self.close()
            raise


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
        return DaskExecutor(None, workers=workers)
    n = default_workers() if workers is None else workers
    if not (isinstance(n, int) and n >= 1):
        raise ConfigError("--workers", "an integer >= 1", workers)
    return InlineExecutor() if n == 1 else ProcessExecutor(n)
