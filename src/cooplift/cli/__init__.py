"""The ``cooplift`` command line.

Exit codes (also in the README):

- 0: success;
- 1: an unexpected exception: the traceback is shown, then one line saying
  whether it was raised in a user's own code (a plugin's controller, plant,
  ...: the file and line are named) or inside cooplift (a bug: please report it);
- 2: bad input (a scenario field, a file, an option): one line naming it;
- 3: the run ended early with a recorded status (diverged, ground contact,
  non-finite, Riccati failure): the partial result is saved and marked
  ``"partial": true``;
- 4: with ``run --check``: the run failed its verdict (any ``[requirements]``
  not met, an early end included);
- 130: interrupted (Ctrl-C, or SIGTERM as sent by ``timeout`` and batch
  schedulers, which is handled the same way).
"""

from __future__ import annotations

import sys
from typing import Any

from cooplift.errors import FOUNDATIONS, CoopliftError

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_PARTIAL = 3
EXIT_VERDICT = 4
EXIT_INTERRUPTED = 130


def __getattr__(name: str) -> Any:
    """``app``, the typer application, made on first use (:mod:`cooplift.cli._app`).

    A plain ``cooplift run`` does not import typer (:func:`main`).
    """
    if name == "app":
        from cooplift.cli._app import app

        return app
    raise AttributeError(f"module 'cooplift.cli' has no attribute {name!r}")


def _register() -> None:
    from cooplift.cli import _commands  # noqa: F401  (registers run, scenarios, ...)

    for optional in ("_dlcc", "_sweep", "_report", "_cache"):
        try:
            __import__(f"cooplift.cli.{optional}")
        except ModuleNotFoundError as err:
            if err.name != f"cooplift.cli.{optional}":
                raise


#: Longest error line printed (a bad value inside it is already cut to a few hundred chars).
MAX_ERROR_CHARS = 2000


def plain(text: object) -> str:
    """``text`` with every control character written as an escape (``\\x1b``, ``\\n``).

    What a user or a file names (scenario names, paths, store metadata) is
    printed literally: no terminal escape sequence, no line break of its own.
    """
    s = str(text)
    if s.isprintable():
        return s
    out = []
    for ch in s:
        if ch.isprintable() or ch == " ":
            out.append(ch)
        else:
            out.append(repr(ch)[1:-1] if ord(ch) < 0x10000 else f"\\U{ord(ch):08x}")
    return "".join(out)


def literal(text: object) -> str:
    """``text`` for a rich console: control characters escaped, rich markup escaped."""
    from rich.markup import escape

    return escape(plain(text))


def error(message: str) -> None:
    """Print a one-line error to stderr (control characters escaped, length bounded)."""
    line = plain(message)
    if len(line) > MAX_ERROR_CHARS:
        line = line[: MAX_ERROR_CHARS - 4] + " ..."
    sys.stderr.write(f"cooplift: error: {line}\n")


def _click_modules() -> list:
    """The click implementations in use: typer >= 0.20 vendors one (``typer._click``)."""
    mods = []
    try:
        from typer import _click as vendored

        mods.append(vendored)
    except ImportError:  # pragma: no cover - older typer
        pass
    if not mods or "click" in sys.modules:  # the separate click only if it is in use
        try:
            import click

            mods.append(click)
        except ImportError:  # pragma: no cover - click not installed separately
            pass
    return mods


def _exc(name: str) -> tuple[type[Any], ...]:  # click's classes, found at run time
    found = []
    for mod in _click_modules():
        cls = getattr(mod.exceptions, name, None) or getattr(mod, name, None)
        if isinstance(cls, type) and cls not in found:
            found.append(cls)
    return tuple(found)


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM handler: stop like Ctrl-C (finished work is kept, workers are stopped)."""
    raise KeyboardInterrupt


def _handle_sigterm() -> None:
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)


class _Interrupted(Exception):
    """Ctrl-C (or SIGTERM) inside a command that the command did not handle itself."""


def _interrupt_is_reported(command):
    """``command`` with a KeyboardInterrupt raised as :class:`_Interrupted`.

    typer turns one, while it parses the arguments or runs the command, into a silent
    ``Exit(130)``, and :func:`main` could not tell it from a command that returned 130
    after saying why; this way it prints one line.
    """
    for name in ("make_context", "invoke"):
        method = getattr(command, name)

        def reporting(*args, _method=method, **kwargs):
            try:
                return _method(*args, **kwargs)
            except KeyboardInterrupt as err:
                raise _Interrupted from err

        setattr(command, name, reporting)
    return command


def _origin(err: BaseException) -> str | None:
    """``file:line`` of the innermost frame of ``err`` in a user's own code, or ``None``.

    Frames of the standard library and of the packages cooplift is built on
    (NumPy, SciPy, ...) are passed over, so an error NumPy raises for a user's
    call is charged to the call; a user's package installed in site-packages is
    the user's code.  ``None`` when that frame is cooplift's own (an internal error).
    """
    import sysconfig
    from pathlib import Path

    stdlib = {Path(sysconfig.get_paths()[k]).resolve() for k in ("stdlib", "platstdlib")}
    frames = []
    tb = err.__traceback__
    while tb is not None:
        frames.append(tb)
        tb = tb.tb_next
    for tb in reversed(frames):
        name = tb.tb_frame.f_code.co_filename
        module = str(tb.tb_frame.f_globals.get("__name__", ""))
        top = module.partition(".")[0]
        if top == "cooplift":
            return None
        if name.startswith("<") and not module:  # <frozen ...>: not a file a user can open
            continue
        if top in FOUNDATIONS:
            continue
        path = Path(name).resolve()
        if "site-packages" not in path.parts and any(path.is_relative_to(d) for d in stdlib):
            continue
        return f"{name}:{tb.tb_lineno}"
    return None


def _unexpected(err: Exception) -> None:
    """Traceback of an unexpected exception, then one line saying where it came from."""
    import traceback

    traceback.print_exception(err)
    what = f"{type(err).__name__}: {err}"
    origin = _origin(err)
    if origin is not None:
        error(f"{what} (raised in your own code at {origin}; the traceback is above)")
    else:
        error(f"internal error, {what} (a bug in cooplift: please report it with the traceback)")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code.

    A plain ``run`` command line (:func:`cooplift.cli._run.parse_run_args`)
    runs without typer; every other one goes through it.
    """
    if argv is None:
        _handle_sigterm()
    args = sys.argv[1:] if argv is None else argv
    fast = None
    if args and args[0] == "run":
        from cooplift.cli._run import parse_run_args

        fast = parse_run_args(args)
    code = _run_plain(fast) if fast is not None else _run_typer(args)
    if argv is None:
        sys.exit(code)
    return code


def _run_plain(kwargs: dict[str, Any]) -> int:
    """``cooplift run`` with its options read (``kwargs``); the exit code, as :func:`_run_typer`."""
    try:
        from cooplift.cli._run import run_command

        rv = run_command(**kwargs)
    except CoopliftError as err:
        error(str(err))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        error("interrupted")
        return EXIT_INTERRUPTED
    except Exception as err:  # reported with its traceback, exit 1
        _unexpected(err)
        return EXIT_INTERNAL
    return rv if isinstance(rv, int) else EXIT_OK


def _run_typer(args: list[str]) -> int:
    """The command line ``args`` read and run by typer; the exit code."""
    import typer

    no_args_help = _exc("NoArgsIsHelpError")
    usage = _exc("UsageError")
    exit_ = _exc("Exit")
    abort = _exc("Abort")
    click_exc = _exc("ClickException")
    try:
        _register()
        command = _interrupt_is_reported(typer.main.get_command(__getattr__("app")))
        rv = command.main(args=args, prog_name="cooplift", standalone_mode=False)
    except CoopliftError as err:
        error(str(err))
        code = EXIT_BAD_INPUT
    except no_args_help as err:
        sys.stdout.write(err.ctx.get_help() + "\n")
        code = EXIT_OK
    except usage as err:
        msg = err.format_message()
        if err.ctx is not None:
            msg += f" (see `{err.ctx.command_path} --help`)"
        error(msg)
        code = EXIT_BAD_INPUT
    except exit_ as err:
        code = err.exit_code
    except abort + (KeyboardInterrupt, _Interrupted):  # noqa: RUF005  # mypy reads a sum
        error("interrupted")
        code = EXIT_INTERRUPTED
    except click_exc as err:
        error(err.format_message())
        code = EXIT_BAD_INPUT
    except Exception as err:  # reported with its traceback, exit 1
        _unexpected(err)
        code = EXIT_INTERNAL
    else:
        code = rv if isinstance(rv, int) else EXIT_OK
    return code
