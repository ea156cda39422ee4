"""The ``cooplift`` console script (and ``python -m cooplift``).

A Ctrl-C while the command line is still being imported (typer, rich, click:
the first tenth of a second) ends it as a Ctrl-C anywhere else does, with one
line and exit code 130, not with a traceback.

Once the command has returned, the process ends without the interpreter's
finalisation: after a run, tearing down the modules and objects of NumPy,
numba and LLVM's JIT (which nothing reads any more) can take longer than the
run's own loop (``bench/bench_answer.py`` times both exits in one run).  What an
ordinary exit does that matters is done first, in its order: the threading
module's exit hooks run and non-daemon threads are joined,
the ``atexit`` functions run (cooplift ends its figure process there, coverage
tools write their data), and standard output and error are flushed; then
:func:`os._exit` ends the process with the command's exit code.
``COOPLIFT_FULL_EXIT=1`` keeps the interpreter's own exit.
"""

from __future__ import annotations

import os
import sys


def main() -> None:
    """Import the command line and run it; see :func:`cooplift.cli.main`."""
    try:
        from cooplift.cli import main as run
    except KeyboardInterrupt:
        sys.stderr.write("cooplift: error: interrupted\n")
        raise SystemExit(130) from None
    if os.environ.get("COOPLIFT_FULL_EXIT") == "1":
        run()
        return
    try:
        run()
    except SystemExit as done:
        code = exit_code(done.code)
    else:  # pragma: no cover - cooplift.cli.main ends with sys.exit
        code = 0
    finish(code)


def exit_code(value: object) -> int:
    """The process exit code of ``SystemExit(value)``, as the interpreter computes it.

    ``None`` is 0, an integer is itself, anything else is printed to standard
    error and is 1.
    """
    if value is None:
        return 0
    if isinstance(value, int):
        return value
    sys.stderr.write(f"{value}\n")
    return 1


def finish(code: int) -> None:
    """End the process with ``code``: threads joined, ``atexit`` run, output flushed."""
    import atexit
    import threading

    shutdown = getattr(threading, "_shutdown", None)
    if shutdown is not None:  # what the interpreter's exit calls: the threading atexit
        shutdown()  # hooks (thread pools told to stop), then the non-daemon threads joined
    else:  # pragma: no cover - CPython has it
        me = threading.current_thread()
        for thread in threading.enumerate():
            if thread is not me and not thread.daemon:
                thread.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):  # a closed pipe: what the interpreter's exit returns
            code = code or 120
    os._exit(code)
