"""Where sweep cases run: in-process, on local processes, or on a Dask cluster.

An executor has one verb, ``imap_unordered(fn, items)``, yielding
``(item, result_or_exception)`` pairs as they finish.  ``fn`` must be a
top-level function (picklable by reference) and its results small: a sweep
worker returns metrics, never time series.  At most ``2 x workers`` items are
in flight, so a 10,000-case sweep never holds 10,000 pending tasks.

Dask is an optional extra (``pip install cooplift[dask]``): it is imported
only inside :class:`DaskExecutor`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from typing import Any, Protocol, TypeVar

from cooplift.errors import ConfigError, CoopliftError
from cooplift.parallel import default_workers, spawn_pool

__all__ = [
    "DaskExecutor",
    "Executor",
    "InlineExecutor",
    "ProcessExecutor",
    "default_workers",
    "make_executor",
    "spawn_pool",
]

T = TypeVar("T")
R = TypeVar("R")


class Executor(Protocol):
    """Runs a function over items and yields results as they complete."""

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | BaseException]]: ...


class InlineExecutor:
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


class ProcessExecutor:
    """Local worker processes (spawn start method).

    Parameters
    ----------
    workers
        Number of processes.
    """

    def __init__(self, workers: int) -> None:
        if not (isinstance(workers, int) and workers >= 1):
            raise ConfigError("--workers", "an integer >= 1", workers)
        self.workers = workers
        self.description = f"{workers} local processes"

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | BaseException]]:
        it = iter(items)
        with spawn_pool(self.workers) as pool:
            pending: dict[Future[R], T] = {}

            def fill() -> None:
                while len(pending) < 2 * self.workers:
                    try:
                        item = next(it)
                    except StopIteration:
                        return
                    pending[pool.submit(fn, item)] = item

            fill()
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    item = pending.pop(fut)
                    err = fut.exception()
                    yield item, (err if err is not None else fut.result())
                fill()


class DaskExecutor:
    """Cases as tasks on a Dask cluster.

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
        with self._client() as client:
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

            fill()
            try:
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
                client.cancel([f for f, _ in pending.values()])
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
