"""``cooplift run | scenarios | validate | schema | reproduce``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cooplift.cli import plain
from cooplift.cli._app import app
from cooplift.cli._run import (  # noqa: F401  (the run command's parts, used from here too)
    _progress_run,
    check_output_directory,
    input_unit,
    load_with_sets,
    loop_speed,
    parse_sets,
    print_answer,
    print_files,
    print_metrics,
    run_command,
    safe_name,
)
from cooplift.errors import ConfigError

if TYPE_CHECKING:
    pass

scenarios_app = typer.Typer(
    help="List the built-in scenarios, or print one as TOML.", invoke_without_command=True
)
app.add_typer(scenarios_app, name="scenarios")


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
    return run_command(
        scenario,
        out=out,
        no_plots=no_plots,
        animate=animate,
        sets=sets,
        quiet=quiet,
        timeseries=timeseries,
        check=check,
        log_every=log_every,
    )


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
