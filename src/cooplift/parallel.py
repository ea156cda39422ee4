"""Local worker processes that die with their driver (shared by capacity search and sweeps).

:func:`spawn_pool` is the one place cooplift starts a process pool: the spawn
start method (no forked state), workers that ignore SIGINT (Ctrl-C is the
driver's) and end when the driver ends, however it ends
(:func:`die_with_parent`), and on an exception in the driver (Ctrl-C, or
SIGTERM, which the CLI turns into ``KeyboardInterrupt``) pending work
cancelled and the worker processes stopped.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from cooplift.errors import ConfigError

__all__ = ["default_workers", "die_with_parent", "run_in_slot", "spawn_pool", "stop_pool"]

#: In a worker of ``spawn_pool(slots=...)``: the pool's shared array of who runs what.
_SLOTS: Any = None


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _ignore_sigint() -> None:
    """Ctrl-C is handled by the parent alone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def die_with_parent(parent_pid: int, *, poll_s: float = 0.5) -> None:
    """Make this (worker) process end when ``parent_pid`` ends, however it ends.

    On Linux the kernel sends SIGKILL at the parent's death
    (``prctl(PR_SET_PDEATHSIG)``); everywhere a daemon thread also polls the
    parent pid every ``poll_s`` seconds and exits the process when the worker
    has been re-parented.  Both cover a driver killed with SIGKILL, which runs
    no clean-up of its own.
    """
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the watch was set
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="cooplift-parent-watch", daemon=True).start()


def _worker_init(parent_pid: int, slots: Any = None) -> None:
    """Initialiser of pool workers: no Ctrl-C of their own, die with the driver."""
    global _SLOTS
    _SLOTS = slots
    _ignore_sigint()
    die_with_parent(parent_pid)


T = TypeVar("T")
R = TypeVar("R")


def run_in_slot(slot: int, fn: Callable[[T], R], item: T) -> R:
    """In a worker: write this process's pid into ``slots[slot]``, then return ``fn(item)``.

    With the ``slots`` array of :func:`spawn_pool` the driver learns which
    worker process had started which task, so when a worker dies it can tell
    the task that was running on it from the tasks that were only queued or
    ran on a worker the pool stopped afterwards.
    """
    if _SLOTS is not None:
        _SLOTS[slot] = os.getpid()
    return fn(item)


@contextlib.contextmanager
def spawn_pool(workers: int, *, slots: Any = None) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` with the spawn start method (no forked state).

    ``slots``: a shared integer array (``multiprocessing`` ``RawArray`` of the
    spawn context) that :func:`run_in_slot` writes in the workers.

    Workers ignore SIGINT and end when this process ends, even by SIGKILL
    (:func:`die_with_parent`); on exit (also on Ctrl-C or SIGTERM, which the
    CLI turns into ``KeyboardInterrupt``) pending work is cancelled and the
    worker processes are stopped.
    """
    if not (isinstance(workers, int) and workers >= 1):
        raise ConfigError("--workers", "an integer >= 1", workers)
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),) if slots is None else (os.getpid(), slots),
    )
    try:
        yield pool
    except BaseException:
        stop_pool(pool)
        raise
    else:
        pool.shutdown(wait=True)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel pending work and stop the worker processes, running ones included.

    ``concurrent.futures`` has no public way to stop a worker in the middle of a
    task, so the processes are taken from the pool (``_processes``, which is
    ``None`` once the pool has shut down) and terminated.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())  # stop running cases too
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout=5)
