"""``cooplift run | scenarios | validate | schema | reproduce``."""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cooplift.cli import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_PARTIAL,
    EXIT_VERDICT,
    app,
    plain,
)
from cooplift.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Iterator

scenarios_app = typer.Typer(
    help="List the built-in scenarios, or print one as TOML.", invoke_without_command=True
)
app.add_typer(scenarios_app, name="scenarios")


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
    import re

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


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="A TOML file or a built-in scenario name.")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Output directory (default out/<name>).")
    ] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    animate: Annotated[
        bool,
        typer.Option(
            "--animate",
            help="Also write animation.gif (and animation.mp4 with cooplift[video] or ffmpeg).",
        ),
    ] = False,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a field, e.g. --set payload.mass=3.0 (repeatable)."),
    ] = None,
    quiet: Annotated[
        bool,
        typer.Option("--quiet", "-q", help="No table, no progress: one line with the outcome."),
    ] = False,
    timeseries: Annotated[
        str,
        typer.Option(
            "--timeseries",
            help="Time-series file: npz (default: binary, exact, fastest), parquet (columnar, "
            "needs pyarrow), csv (text) or none.",
        ),
    ] = "npz",
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Exit 4 when the run fails its verdict ([requirements]), for scripts.",
        ),
    ] = False,
    log_every: Annotated[
        int | None,
        typer.Option(
            "--log-every",
            help="Keep every N-th control sample in the saved time series and figures (sets "
            "sim.log_every; metrics and verdicts use every sample).",
        ),
    ] = None,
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
            typer.echo(f"{res.status.value}{verdict}: {target}/metrics.json")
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


@scenarios_app.callback()
def scenarios_list(ctx: typer.Context) -> None:
    """List the built-in scenarios."""
    if ctx.invoked_subcommand is not None:
        return
    from rich.console import Console
    from rich.table import Table

    from cooplift.scenarios.base import builtin_names, builtin_path, read_toml

    table = Table(title="built-in scenarios (cooplift scenarios show NAME)")
    table.add_column("name")
    table.add_column("kind")
    table.add_column("description")
    for name in builtin_names():
        doc = read_toml(builtin_path(name))
        table.add_row(name, str(doc.get("kind", "?")), str(doc.get("description", "")))
    Console().print(table)


@scenarios_app.command("show")
def scenarios_show(
    name: Annotated[
        str, typer.Argument(help="A built-in scenario name or a TOML file of your own.")
    ],
    resolved: Annotated[
        bool,
        typer.Option(
            "--resolved", help="Every key with its value, defaults included (files: always)."
        ),
    ] = False,
    sets: Annotated[list[str] | None, typer.Option("--set", help="Override a field.")] = None,
) -> None:
    """Print a built-in scenario as TOML, or a scenario file with every default resolved."""
    from cooplift.scenarios import builtin_text
    from cooplift.scenarios.base import builtin_names, commented_toml

    is_builtin = name in builtin_names() and not Path(name).is_file()
    if is_builtin and not resolved and not sets:
        sys.stdout.write(builtin_text(name))
        return
    sc = load_with_sets(name, sets or [])
    src = f"built-in scenario {name}" if is_builtin else str(name)
    sys.stdout.write(
        commented_toml(
            sc,
            header=f"{src}, every key resolved (cooplift {_version()}).\n"
            "Keys shown as comments are computed from others when not set.",
        )
    )


def _version() -> str:
    from cooplift import __version__

    return __version__


@app.command()
def new(
    kind: Annotated[
        str, typer.Argument(help="Scenario kind: single_arm, dual_arm, quad_team, cable_team.")
    ],
    file: Annotated[
        Path, typer.Argument(help="The TOML file to write (must not exist, unless --force).")
    ],
    from_: Annotated[
        str | None,
        typer.Option(
            "--from", help="Start from this built-in scenario (default: the kind's defaults)."
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option("--force", help="Replace FILE if it is a regular file (and say so)."),
    ] = False,
) -> None:
    """Write a complete, commented scenario file: every key, its value and what it means."""
    from cooplift.scenarios.base import (
        KIND_REFERENCE,
        commented_toml,
        load_scenario,
        parse_scenario,
        scenario_class,
    )

    scenario_class(kind)  # one line naming `kind` if unknown
    replaces = _check_new_file(file, force)
    if from_ is not None:
        sc = load_scenario(from_)
        if sc.kind != kind:
            raise ConfigError("--from", f"a built-in scenario of kind {kind!r}", from_)
        sc = sc.model_copy(update={"name": file.stem})
        header = f"A {kind} scenario, from the built-in {from_} (cooplift {_version()})."
    else:
        ref = load_scenario(KIND_REFERENCE[kind])
        doc = {"kind": kind, "name": file.stem, "sim": {"t_final": ref.sim.t_final}}
        sc = parse_scenario(doc)
        header = f"A {kind} scenario with the kind's defaults (cooplift {_version()})."
    text = commented_toml(
        sc,
        header=header + "\nEvery key is given; delete the ones you do not change (they keep these"
        "\nvalues). Run it with `cooplift run " + file.name + "`.",
    )
    from cooplift._files import write_atomic

    try:
        write_atomic(file, text, replace=replaces)
    except FileExistsError:  # made by someone else since it was checked: left alone
        raise ConfigError("FILE", "a new file (cooplift does not replace it)", str(file)) from None
    except OSError as err:
        why = err.strerror
        raise ConfigError("FILE", f"a file cooplift can write ({why})", str(file)) from None
    if replaces:
        typer.echo(f"replaced {plain(file)} (--force: the earlier file is gone)")
    else:
        typer.echo(f"wrote {plain(file)}")


def _check_new_file(file: Path, force: bool) -> bool:
    """Refuse, before any work, a FILE that ``new`` may not write; True if it replaces one.

    ``new`` writes a new file; with ``--force`` it replaces a regular file, never a
    symbolic link (dangling or not), a directory, a FIFO or a device.
    """
    import errno
    import os
    import stat

    shown = str(file)
    try:
        st = os.lstat(file)
    except FileNotFoundError:
        st = None
    except OSError as err:
        why = "a shorter name" if err.errno == errno.ENAMETOOLONG else err.strerror
        raise ConfigError("FILE", f"a file path ({why})", shown) from None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise ConfigError("FILE", "a path that is not a symbolic link", shown)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError("FILE", "a file path, not a directory, FIFO or device", shown)
        if not force:
            raise ConfigError(
                "FILE", "a new file (cooplift does not replace it; --force does)", shown
            )
    parent = file.parent
    if not parent.is_dir():
        raise ConfigError("FILE", "a path in an existing directory", shown)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError("FILE", "a path in a directory you can write to", shown)
    return st is not None


@app.command()
def validate(
    scenario: Annotated[str, typer.Argument(help="A TOML file or a built-in scenario name.")],
    sets: Annotated[list[str] | None, typer.Option("--set", help="Override a field.")] = None,
    import_plugins: Annotated[
        bool,
        typer.Option(
            "--import-plugins",
            help="Also import the plugin modules the file names (runs their code) and "
            "check their parameters.",
        ),
    ] = False,
) -> None:
    """Check a scenario file (fields, reachability, payload at rest, size) without running it.

    Plugin modules the file names are listed, not imported (importing runs their
    code), unless --import-plugins is given.  Also estimates the run: control
    samples, memory of the logged arrays, and compute time (measured on a run of
    at most 200 control steps).
    """
    import time

    from cooplift.scenarios import plugin_modules, with_overrides

    sc = load_with_sets(scenario, sets or [])
    plugins = plugin_modules(sc.model_dump(mode="json"))
    for field, name, module in plugins:
        typer.echo(f"imports: {plain(module)} (from {field} = {plain(repr(name))})")
    if plugins and not import_plugins:
        typer.echo(
            f"ok: {plain(sc.name or scenario)} ({sc.kind}): fields valid; plugin modules not "
            "imported (--import-plugins imports them and checks the whole scenario)"
        )
        return
    b = sc.check_budget(sc.prepare())
    probe_steps = min(200, b.steps - 1)
    probe = with_overrides(sc, {"sim.t_final": probe_steps * sc.sim.dt_control})
    probe.run()  # warm-up (a compiled loop may load from its cache)
    t0 = time.perf_counter()
    probe.run()
    per_step = (time.perf_counter() - t0) / probe_steps
    mib = b.bytes / 2**20
    typer.echo(
        f"ok: {plain(sc.name or scenario)} ({sc.kind}): {b.steps:,} control samples x {b.signals} "
        f"signals, about {mib:,.1f} MiB of arrays, about {per_step * (b.steps - 1):,.1f} s "
        f"to run (measured on {probe_steps} steps)"
    )


@app.command()
def schema(
    kind: Annotated[str | None, typer.Argument(help="Scenario kind (default: all kinds).")] = None,
    defaults: Annotated[
        bool,
        typer.Option(
            "--defaults", help="A readable list instead: every key, its default and its meaning."
        ),
    ] = False,
) -> None:
    """Print the JSON schema of scenario files (for editor completion of TOML)."""
    from cooplift.scenarios.base import KINDS, scenario_class

    kinds = [kind] if kind else list(KINDS)
    if defaults:
        from cooplift.scenarios.base import (
            KIND_REFERENCE,
            commented_toml,
            load_scenario,
            parse_scenario,
        )

        for k in kinds:
            scenario_class(k)
            t = load_scenario(KIND_REFERENCE[k]).sim.t_final
            sc = parse_scenario({"kind": k, "sim": {"t_final": t}})
            sys.stdout.write(
                commented_toml(sc, header=f"Defaults of kind {k} (sim.t_final is required).") + "\n"
            )
        return
    schemas = {}
    for k in kinds:
        try:
            schemas[k] = scenario_class(k).model_json_schema()
        except ConfigError:
            if kind:
                raise
    doc: dict[str, Any]
    if len(schemas) == 1:
        doc = next(iter(schemas.values()))
    else:
        doc = {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "cooplift scenario",
            "oneOf": list(schemas.values()),
        }
    sys.stdout.write(json.dumps(doc, indent=2) + "\n")


#: The entry-point group through which installed packages add studies to ``reproduce``
#: (the repository's ``cooplift_studies`` registers ``paper-a`` and ``paper-b``).
STUDY_GROUP = "cooplift.studies"


def _studies() -> dict[str, Any]:
    """``{name: entry point}`` of the installed studies."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=STUDY_GROUP)}


@app.command()
def reproduce(
    paper: Annotated[str, typer.Argument(help="A study: paper-a or paper-b.")],
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("out/reproduce"),
    quick: Annotated[
        bool, typer.Option("--quick", help="Shorter runs and fewer seeds (for smoke tests).")
    ] = False,
) -> None:
    """Regenerate a paper's results: figures, metrics.json and report.md in --out."""
    studies = _studies()
    if paper not in studies:
        if not studies:
            want = (
                f"an installed study (none is registered in {STUDY_GROUP!r}: install "
                "cooplift from its repository, which ships cooplift_studies)"
            )
            raise ConfigError("PAPER", want, paper)
        raise ConfigError("PAPER", " or ".join(sorted(studies)), paper)
    check_output_directory(out)
    module = studies[paper].load()
    module.reproduce(out, quick=quick)
    typer.echo(plain(f"wrote {out}/report.md, {out}/metrics.json and figures"))
