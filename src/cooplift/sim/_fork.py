"""Run a call in a forked child process and collect its result or its exception.

Used to draw figures on a second core: the child inherits everything the parent
has imported (matplotlib, the result arrays), so starting it costs a fork, not
an interpreter.  Forking is only done where it is safe: a POSIX ``fork``, more
than one usable CPU, and no other Python thread running (a thread holding a lock
at the fork would leave the child's copy locked for ever).
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["Forked", "can_fork", "fork_call", "usable_cpus"]


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether :func:`fork_call` may fork here (POSIX, >= 2 CPUs, single-threaded)."""
    return hasattr(os, "fork") and usable_cpus() >= 2 and threading.active_count() == 1


class Forked:
    """A call running in a child process; :meth:`result` waits for it."""

    def __init__(self, pid: int, fd: int) -> None:
        self.pid = pid
        self._fd = fd
        self._done = False

    def result(self) -> Any:
        """The call's return value; re-raises its exception in this process."""
        if self._done:
            raise RuntimeError(f"worker process {self.pid}: result already collected")
        try:
            with os.fdopen(self._fd, "rb") as fh:
                data = fh.read()
        except BaseException:
            self.cancel()
            raise
        _, status = os.waitpid(self.pid, 0)
        self._done = True
        if not data:
            raise RuntimeError(
                f"worker process {self.pid} ended without a result "
                f"(wait status {status}: killed or out of memory?)"
            )
        ok, value = pickle.loads(data)
        if ok:
            return value
        raise value

    def wait(self) -> None:
        """Wait for the child to end, ignoring its result."""
        try:
            self.result()
        except Exception:
            pass

    def cancel(self) -> None:
        """Interrupt the child (``SIGINT``: its writes clean up after themselves), reap it."""
        if self._done:
            return
        self._done = True
        try:
            os.close(self._fd)
        except OSError:
            pass
        _end(self.pid, signal.SIGINT)


def _fork(fds: tuple[int, ...], *, plain_sigterm: bool = False) -> int:
    """``os.fork()`` with SIGINT and SIGTERM held until it has returned on both sides.

    A Ctrl-C that lands inside the fork would interrupt Python's at-fork hooks (a
    stray "Exception ignored" traceback from logging's lock); held, it is raised in
    the parent once the child exists, which is then ended and reaped, with ``fds``
    (the pipes made for it) closed.  The child starts with nothing pending;
    ``plain_sigterm`` gives it SIGTERM's default action (the kernel ends it, no
    Python code runs: nothing half-imported speaks on the shared stderr).
    """
    held = (signal.SIGINT, signal.SIGTERM)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        pid = os.fork()
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        raise
    if pid == 0:
        if plain_sigterm:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        return 0
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # runs a held handler now
    except BaseException:
        for fd in fds:
            try:
                os.close(fd)
            except OSError:
                pass
        _end(pid, signal.SIGTERM)
        raise
    return pid


def _end(pid: int, sig: int) -> None:
    """Send ``sig`` to the child ``pid`` (if it still runs) and reap it."""
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass


def _payload(fn: Callable[..., Any], args: tuple[Any, ...]) -> bytes:
    try:
        out: tuple[bool, Any] = (True, fn(*args))
    except BaseException as exc:  # the parent re-raises it
        out = (False, exc)
    try:
        data = pickle.dumps(out)
        pickle.loads(data)  # an exception whose class cannot be rebuilt: send its text
    except Exception:
        err = out[1] if not out[0] else None
        text = f"{type(err).__name__}: {err}" if err is not None else "unpicklable result"
        data = pickle.dumps((False, RuntimeError(text)))
    return data


def fork_call(fn: Callable[..., Any], *args: Any) -> Forked:
    """Start ``fn(*args)`` in a forked child (see :func:`can_fork`); return its handle."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    r, w = os.pipe()
    pid = _fork((r, w))
    if pid == 0:  # the child: never returns into the parent's code
        code = 1
        try:
            os.close(r)
            data = _payload(fn, args)
            with os.fdopen(w, "wb") as fh:
                fh.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return Forked(pid, r)


def _write_frame(fh: Any, data: bytes) -> None:
    fh.write(len(data).to_bytes(8, "little"))
    fh.write(data)
    fh.flush()


def _read_frame(fh: Any) -> bytes | None:
    head = fh.read(8)
    if len(head) < 8:
        return None
    n = int.from_bytes(head, "little")
    data = fh.read(n)
    return data if len(data) == n else None


class Server:
    """A forked child that prepares itself once (``setup()``), then serves calls.

    Started early, it does its slow set-up (importing matplotlib) on the second
    core while this process works; :meth:`call` sends it ``fn(*args)`` (pickled:
    ``fn`` must be importable) and waits for the answer.  :meth:`close` ends it.
    A child that has died is reported by :meth:`call` as :class:`ServerGone`.
    """

    def __init__(self, pid: int, jobs: Any, replies: Any) -> None:
        self.pid = pid
        self._jobs = jobs
        self._replies = replies

    @classmethod
    def start(cls, setup: Callable[[], Any] | None = None) -> Server:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):
                pass
        job_r, job_w = os.pipe()
        rep_r, rep_w = os.pipe()
        _widen(job_w)  # a call carries a run's result: megabytes
        # closed between calls, it holds nothing to finish: SIGTERM ends it at once
        pid = _fork((job_r, job_w, rep_r, rep_w), plain_sigterm=True)
        if pid == 0:
            code = 1
            try:
                os.close(job_w)
                os.close(rep_r)
                _serve(setup, os.fdopen(job_r, "rb"), os.fdopen(rep_w, "wb"))
                code = 0
            except BaseException:  # interrupted or the parent went away: end quietly
                pass
            finally:
                os._exit(code)
        os.close(job_r)
        os.close(rep_w)
        return cls(pid, os.fdopen(job_w, "wb"), os.fdopen(rep_r, "rb"))

    @property
    def alive(self) -> bool:
        """Not closed, and the child has not ended."""
        if self._jobs is None:
            return False
        try:
            pid, _ = os.waitpid(self.pid, os.WNOHANG)
        except ChildProcessError:
            pid = self.pid
        if pid == self.pid:  # ended (and now reaped)
            self._jobs.close()
            self._replies.close()
            self._jobs = self._replies = None
            return False
        return True

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` in the child: its value, or its exception raised here."""
        self.send(fn, *args)
        return self.receive()

    def send(self, fn: Callable[..., Any], *args: Any) -> None:
        """Start ``fn(*args)`` in the child; :meth:`receive` collects its answer."""
        self._write(fn, args, True)

    def post(self, fn: Callable[..., Any], *args: Any) -> None:
        """Have the child run ``fn(*args)`` before its next call, with no answer.

        For work that only makes a later call faster: its value is dropped and
        its exception ignored (the later call meets the same problem and reports it).
        """
        self._write(fn, args, False)

    def _write(self, fn: Callable[..., Any], args: tuple[Any, ...], answer: bool) -> None:
        if self._jobs is None:
            raise ServerGone(f"worker process {self.pid} is closed")
        try:
            _write_frame(self._jobs, pickle.dumps((fn, args, answer)))
        except (BrokenPipeError, OSError) as exc:
            self.close()
            raise ServerGone(f"worker process {self.pid} has ended") from exc

    def receive(self) -> Any:
        """The answer to the call :meth:`send` started: its value, or its exception raised here."""
        if self._replies is None:
            raise ServerGone(f"worker process {self.pid} is closed")
        try:
            data = _read_frame(self._replies)
        except BaseException:
            self.close(interrupt=True)
            raise
        if data is None:
            self.close()
            raise ServerGone(f"worker process {self.pid} ended without a result")
        ok, value = pickle.loads(data)
        if ok:
            return value
        raise value

    def close(self, *, interrupt: bool = False) -> None:
        """End the child and reap it.

        Between calls (or still in its set-up) the child holds nothing it must
        finish, so it is terminated at once; ``interrupt`` (a call was cut short)
        sends ``SIGINT`` instead, so the call's writes clean up after themselves.
        """
        if self._jobs is None:
            return
        for fh in (self._jobs, self._replies):
            try:
                fh.close()
            except OSError:
                pass
        self._jobs = self._replies = None
        _end(self.pid, signal.SIGINT if interrupt else signal.SIGTERM)


def _widen(fd: int) -> None:
    """Give the pipe ``fd`` a 1 MiB buffer where the OS allows it (Linux: ``F_SETPIPE_SZ``).

    With the default 64 KiB, sending a run's result of a few megabytes takes dozens of
    turns between the two processes, each waiting for the other to be scheduled.
    """
    try:
        import fcntl

        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, 1 << 20)
    except (ImportError, AttributeError, OSError):  # not Linux, or over the system's limit
        pass


class ServerGone(RuntimeError):
    """The :class:`Server` child is no longer there to take a call."""


def _serve(setup: Callable[[], Any] | None, jobs: Any, replies: Any) -> None:
    if setup is not None:
        try:
            setup()
        except Exception:  # the first call meets the same problem and reports it
            pass
    while (data := _read_frame(jobs)) is not None:
        fn, args, answer = pickle.loads(data)
        if answer:
            _write_frame(replies, _payload(fn, args))
            continue
        try:
            fn(*args)
        except Exception:  # see Server.post
            pass
