"""``cooplift run``: what the command does, without the command-line library.

:func:`run_command` is the command; :func:`parse_run_args` reads a plain
``run`` command line (the options of ``cooplift run --help``, nothing else) so
that :func:`cooplift.cli.main` can run it without importing typer and building
the whole command line (about a tenth of ``--no-plots``'s time beyond its
floor, ``bench/bench_answer.py``).  Any other command line, or one it is not
sure of (``--help``, an unknown or repeated option, a value that looks like an
option), goes through typer, which then gives its usual answer; a test checks
that both read every accepted line alike.
"""

from __future__ import annotations

import contextlib
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cooplift.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_PARTIAL, EXIT_VERDICT, plain
from cooplift.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Iterator


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``["payload.mass=3.0", "sim.t_final=2"]`` -> ``{"payload.mass": 3.0, ...}`` (TOML values)."""
    from cooplift.scenarios.base import MAX_FILE_BYTES, loads_toml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("--set", "KEY=VALUE with a dotted KEY, e.g. payload.mass=3.0", item)
        if len(item) > MAX_FILE_BYTES:
            raise ConfigError("--set", f"a value of at most {MAX_FILE_BYTES // 2**20} MiB", key)
        try:
            value = loads_toml(f"v = {raw.strip()}", where=f"--set {key}")["v"]
        except ConfigError as err:
            if "nested" in err.expected:
                raise
            value = raw.strip()  # a bare word is a string
        out[key] = value
    return out


def load_with_sets(scenario: str, sets: list[str]):
    from cooplift.scenarios import load_scenario, with_overrides

    sc = load_scenario(scenario)
    if sets:
        sc = with_overrides(sc, parse_sets(sets))
    return sc


def _progress_run(sc, quiet: bool, keep_series: bool = True):
    """Run a scenario with a rich progress bar on an interactive terminal.

    ``keep_series=False``: nothing will be saved or drawn from the series, so the
    run computes its metrics as it goes and keeps none (flat memory).
    """
    kw = _series_kwargs(sc, keep_series)
    if quiet or not sys.stderr.isatty():
        return sc.run(**kw)
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeRemainingColumn(),
        transient=True,
    ) as bar:
        task = bar.add_task(sc.name or sc.kind, total=1.0)
        return sc.run(progress=lambda f: bar.update(task, completed=f), **kw)


def _series_kwargs(sc, keep_series: bool) -> dict[str, bool]:
    """``run`` keyword asking for no series, where the kind's ``run`` offers it."""
    if keep_series:
        return {}
    import inspect

    return {"keep_series": False} if "keep_series" in inspect.signature(sc.run).parameters else {}


#: Verdict reasons printed under the run table (metrics.json has them all).
_MAX_REASONS = 6


def input_unit(res) -> str:
    """The unit shared by every input name (``"N m"``, ``"rad/s"``), or ``""`` if mixed."""
    units = {m.group(1) for n in res.input_names if (m := re.search(r"\[([^\]]*)\]\s*$", n))}
    return units.pop() if len(units) == 1 else ""


def print_metrics(res, out: Path | None, plots: list[str]) -> None:
    """The run's answer (:func:`print_answer`) and the files it wrote (:func:`print_files`)."""
    print_answer(res)
    if out is not None:
        print_files(out, plots)


def loop_speed(res) -> str:
    """``"loop 33x real time (6,600 steps/s)"`` from the run's metadata, or ``""``.

    The figures are those the run recorded (``metadata["real_time_factor"]``,
    ``metadata["loop_steps_per_second"]``), not computed here.
    """
    rtf = res.metadata.get("real_time_factor")
    if not isinstance(rtf, int | float) or isinstance(rtf, bool) or not rtf > 0:
        return ""
    text = f"loop {rtf:,.1f}x real time" if rtf < 10 else f"loop {rtf:,.0f}x real time"
    rate = res.metadata.get("loop_steps_per_second")
    if isinstance(rate, int | float) and not isinstance(rate, bool) and rate > 0:
        text += f" ({rate:,.0f} steps/s)"
    return text


def print_answer(res) -> None:
    """The verdict and the key metrics of a run, printed (and flushed) at once.

    ``cooplift run`` calls it as soon as the loop has ended, before any file
    or figure is written: the first line is the status and the verdict.  Plain
    text (:mod:`cooplift.cli._table`): rich is not imported for it.
    """
    from cooplift.cli._table import box_table, red

    verdict = "" if res.verdict is None else f", verdict {res.verdict.value}"
    unit = input_unit(res)
    headers = [
        "group",
        "max error (mm)",
        "RMS error (mm)",
        f"max input norm{f' ({unit})' if unit else ''}",
        "saturated",
    ]
    rows = []
    for name, g in res.metrics["groups"].items():  # exact even with --log-every

        def fmt(key: str, scale: float = 1.0, digits: int = 2, g=g, suffix: str = "") -> str:
            v = g.get(key)
            return "-" if v is None else f"{v * scale:.{digits}f}{suffix}"

        rows.append(
            [
                name,
                fmt("max_error_m", 1e3),
                fmt("rms_error_m", 1e3),
                fmt("max_input_norm"),
                fmt("saturated_fraction", 100.0, 1, suffix=" %"),
            ]
        )
    title = f"{res.metadata.get('scenario', '')}: status {res.status.value}{verdict}"
    lines = [box_table(title, headers, rows, right=[False, True, True, True, True])]
    speed = loop_speed(res)
    if speed:
        lines.append(speed)
    if res.partial:
        lines.append(f"{red('run ended early')} ({res.status.value}): {plain(res.message)}")
        failure = res.metadata.get("failure")
        frames = failure.get("frames") if isinstance(failure, dict) else None
        if frames:  # the user's own frames, innermost last (none of cooplift's)
            lines.append("  in your code:")
            lines += [f"    {plain(str(line))}" for line in frames]
    if res.verdict is not None and not res.verdict.passed:
        lines.append(f"{red('verdict fail')}:")
        lines += [f"  - {plain(reason)}" for reason in res.verdict.reasons[:_MAX_REASONS]]
        if len(res.verdict.reasons) > _MAX_REASONS:
            more = len(res.verdict.reasons) - _MAX_REASONS
            lines.append(f"  ... and {more} more (all in metrics.json: verdict_reasons)")
    sys.stdout.write("\n".join(lines) + "\n")
    sys.stdout.flush()


def print_files(out: Path, plots: list[str]) -> None:
    """The files a run wrote into ``out`` (after :func:`print_answer`), in plain text."""
    files = [f"{out}/metrics.json"] + [f"{out}/{p.name}" for p in out.glob("timeseries.*")]
    lines = ["results: " + plain(", ".join(files))]
    if plots:
        lines.append("plots: " + plain(", ".join(f"{out}/{p}" for p in plots)))
    sys.stdout.write("\n".join(lines) + "\n")
    sys.stdout.flush()


#: ``run``'s options taking a value: option -> keyword of :func:`run_command`.
_VALUE_OPTIONS = {
    "--out": "out",
    "--set": "sets",
    "--timeseries": "timeseries",
    "--log-every": "log_every",
}
#: ``run``'s flags: option -> keyword of :func:`run_command`.
_FLAGS = {
    "--no-plots": "no_plots",
    "--animate": "animate",
    "--quiet": "quiet",
    "-q": "quiet",
    "--check": "check",
}
_DIGITS = re.compile(r"[0-9]{1,18}")


def parse_run_args(args: list[str]) -> dict[str, Any] | None:
    """The keywords of :func:`run_command` for a plain ``run`` command line, else ``None``.

    ``args`` is the command line after the program name.  Only what typer
    reads in one obvious way is accepted: ``run``, one scenario, the options
    of ``cooplift run`` written ``--opt VALUE`` or ``--opt=VALUE``, each at
    most once (``--set`` repeatable), a ``--log-every`` of decimal digits.
    ``None`` for anything else (``--help``, ``--``, an unknown or repeated
    option, a missing value, a value or scenario starting with ``-``, an
    empty one): typer then reads the line and answers as it always did.
    """
    if not args or args[0] != "run":
        return None
    kw: dict[str, Any] = {}
    sets: list[str] = []
    i = 1
    while i < len(args):
        arg = args[i]
        i += 1
        if arg in _FLAGS:
            key = _FLAGS[arg]
            if key in kw:
                return None
            kw[key] = True
            continue
        name, eq, value = arg.partition("=")
        if name in _VALUE_OPTIONS and arg.startswith("--"):
            if not eq:
                if i >= len(args):
                    return None
                value = args[i]
                i += 1
            if not value or value.startswith("-"):
                return None
            key = _VALUE_OPTIONS[name]
            if key == "sets":
                sets.append(value)
                continue
            if key in kw:
                return None
            if key == "log_every":
                if not _DIGITS.fullmatch(value):
                    return None
                kw[key] = int(value)
            else:
                kw[key] = Path(value) if key == "out" else value
            continue
        if arg.startswith("-") or not arg or "scenario" in kw:
            return None
        kw["scenario"] = arg
    if "scenario" not in kw:
        return None
    if sets:
        kw["sets"] = sets
    return kw


def run_command(
    scenario: str,
    out: Path | None = None,
    no_plots: bool = False,
    animate: bool = False,
    sets: list[str] | None = None,
    quiet: bool = False,
    timeseries: str = "npz",
    check: bool = False,
    log_every: int | None = None,
) -> int:
    """Run a scenario and write metrics.json, the time series and figures into --out."""
    if timeseries not in ("npz", "parquet", "csv", "none"):
        raise ConfigError("--timeseries", "npz, parquet, csv or none", timeseries)
    if timeseries == "parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            raise ConfigError(
                "--timeseries", "npz, csv or none (parquet needs pyarrow)", timeseries
            )
    if log_every is not None:
        from cooplift.budgets import MAX_LOG_EVERY, check_int

        log_every = check_int(
            "--log-every",
            log_every,
            low=1,
            high=MAX_LOG_EVERY,
            what="keep every {}-th control sample",
        )
        sets = [*(sets or []), f"sim.log_every={log_every}"]
    with _figure_process(not no_plots):  # imports matplotlib on the other core meanwhile
        sc = load_with_sets(scenario, sets or [])
        target = out if out is not None else Path("out") / safe_name(sc.name or Path(scenario).stem)
        check_output_directory(target)
        keep = timeseries != "none" or not no_plots or animate  # anything to write from it?
        res = _progress_run(sc, quiet, keep)
        if quiet:  # the answer first, before any file or figure is written
            verdict = "" if res.verdict is None else f", verdict {res.verdict.value}"
            sys.stdout.write(f"{res.status.value}{verdict}: {plain(target)}/metrics.json\n")
            sys.stdout.flush()
        else:
            print_answer(res)
        from cooplift.sim.output import save_result

        save_result(
            res,
            target,
            plots=not no_plots,
            timeseries=timeseries,
            also=lambda tmp: _run_extras(res, sc, tmp, animate),
        )
    if not quiet:
        print_files(target, sorted(p.name for p in target.glob("*.png")))
    from cooplift.sim.result import ExitStatus  # numpy: only for commands that run

    if res.status is ExitStatus.INTERRUPTED:
        return EXIT_INTERRUPTED
    if check and (res.verdict is None or not res.verdict.passed):
        return EXIT_VERDICT
    return EXIT_PARTIAL if res.partial else EXIT_OK


@contextlib.contextmanager
def _figure_process(plots: bool) -> Iterator[None]:
    """The process that draws the figures, started now (see `cooplift.sim.plots.prestarted`).

    Until the block ends, what this process holds so far (the command line's
    modules) is frozen (:func:`gc.freeze`): no garbage collection walks it, so
    after the fork neither process rewrites those objects' pages (for
    ``paper-b-cooperative``, about 3,200 copy-on-write faults in this process
    before its verdict instead of 4,300, on top of its 17,900 minor faults).
    Unfrozen at the end, unless something else had frozen objects before.
    """
    if not plots:
        yield
        return
    import gc

    from cooplift.sim.plots import prestarted

    freeze = gc.get_freeze_count() == 0
    if freeze:
        gc.freeze()
    try:
        with prestarted():
            yield
    finally:
        if freeze:
            gc.unfreeze()


def safe_name(name: str) -> str:
    """A scenario name as one directory name (no separators, no '..', no control characters)."""
    out = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name).strip(".")
    return out[:100] or "result"


def _run_extras(res, sc, directory: Path, animate: bool) -> None:
    """Files ``run`` adds to its result: ``scenario.toml`` (for `report`), the replay of a
    scenario with plugins (``replay.json``) and the animation."""
    from cooplift.scenarios import plugin_modules
    from cooplift.sim.load import write_scenario

    write_scenario(sc, directory)
    if plugin_modules(sc.model_dump(mode="json")):  # `report` never imports a plugin
        from cooplift.report.html import write_replay

        write_replay(res, sc, directory)
    if animate:
        from cooplift.report.animate import animate as write_animation

        write_animation(res, sc, directory / "animation.gif")


def check_output_directory(target: Path, *, option: str = "--out") -> Path:
    """Refuse, before any work, an output path cooplift may not write.

    The rules are those of :mod:`cooplift.sim.outdir`; returns the directory
    that will receive the files.
    """
    from cooplift.sim.outdir import check_output_directory

    return check_output_directory(target, option=option)
