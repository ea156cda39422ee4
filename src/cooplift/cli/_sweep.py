"""``cooplift sweep``: Monte Carlo / grid studies into a resumable SQLite file.

Forms (``run`` is the default subcommand, so the bare form works)::

    cooplift sweep SPEC.toml --db FILE.sqlite [--workers N | --scheduler tcp://H:P | --dask-local]
    cooplift sweep run SPEC.toml --db FILE.sqlite      # the same, explicit
    cooplift sweep status FILE.sqlite
    cooplift sweep report FILE.sqlite [--out DIR]

A first argument that is not a subcommand name is taken as the spec of
``sweep run`` (a spec file literally named ``status`` needs ``sweep run status``).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from cooplift.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_VERDICT, error, literal, plain
from cooplift.cli._app import app
from cooplift.errors import ConfigError, StoreError

__all__ = ["sweep_app"]

EXIT_CASES_FAILED = 1


class DefaultRunGroup(TyperGroup):
    """A command group whose unknown first word is the argument of ``run``."""

    default_command = "run"

    def resolve_command(self, ctx: Any, args: list[str]) -> tuple[str | None, Any, list[str]]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = [self.default_command, *args]
        return super().resolve_command(ctx, args)


sweep_app = typer.Typer(
    cls=DefaultRunGroup,
    help="Monte Carlo sweeps: `sweep SPEC.toml --db F`, `sweep status F`, `sweep report F`.",
    no_args_is_help=True,
)
app.add_typer(sweep_app, name="sweep")


def _fmt(v: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v * scale:.{digits}f}"


def _print_summary(store, meta: dict[str, str], console) -> Any:
    from rich.table import Table

    from cooplift.cli import literal as escape
    from cooplift.sweeps.report import summarize

    rows = store.rows()
    e_max = float(meta.get("error_bound", "nan"))
    s = summarize(rows, planned=store.n_planned(), error_bound=e_max)
    name = escape(meta.get("name", ""))
    console.print(
        f"[bold]{name}[/bold]: {s.stored}/{s.planned} cases stored; statuses: "
        + ", ".join(f"{escape(k)} {v}" for k, v in s.statuses.items())
    )
    if s.pass_rate is not None:
        console.print(
            f"pass rate (completed, error <= {e_max * 1e3:g} mm): {100 * s.pass_rate:.1f} %; "
            f"feasible (also within actuator envelopes): {100 * (s.feasible_rate or 0):.1f} %"
        )
    dist = Table(title="distribution over cases")
    for col in ("metric", "min", "p5", "median", "p95", "max"):
        dist.add_column(col, justify="left" if col == "metric" else "right")
    for label, q, scale in (
        ("max error [mm]", s.max_error_m, 1e3),
        ("max input norm", s.max_input_norm, 1.0),
    ):
        cells = (_fmt(q[k], scale) for k in ("min", "p5", "median", "p95", "max"))
        dist.add_row(escape(label), *cells)
    console.print(dist)
    if s.by_controller:
        per = Table(title="by controller")
        for col in (
            "controller",
            "cases",
            "pass rate",
            "feasible",
            "median max error [mm]",
            "p95 [mm]",
            "capacity [kg]",
        ):
            per.add_column(escape(col), justify="left" if col == "controller" else "right")
        for c, d in s.by_controller.items():
            per.add_row(
                escape(c),
                str(d["cases"]),
                _fmt(d["pass_rate"], 100, 1) + " %",
                _fmt(d["feasible_rate"], 100, 1) + " %",
                _fmt(d["median_max_error_m"], 1e3),
                _fmt(d.get("max_error_m", {}).get("p95"), 1e3),
                _fmt(d["capacity_kg"], 1.0, 3),
            )
        console.print(per)
        console.print(
            "capacity: the heaviest payload feasible in every case at and below it "
            "(needs the payload's mass as an axis: payload.mass, or object.mass for arms "
            "holding an object)"
        )
    return s, rows


def _report_dir(db: Path, out: Path | None) -> Path:
    return out if out is not None else db.with_name(db.stem + "-report")


def _write_report(store, meta, rows, summary, out: Path, console) -> None:
    from cooplift.sim.outdir import atomic_directory
    from cooplift.sim.result import write_json_atomic
    from cooplift.sweeps.report import write_plots

    with atomic_directory(out, kind="sweep-report") as tmp:
        plots = write_plots(
            rows,
            tmp,
            error_bound=float(meta.get("error_bound", "nan")),
            title=plain(meta.get("name", "")),
        )
        write_json_atomic(tmp / "summary.json", summary.to_dict())
    console.print(
        literal(f"report: {out}/summary.json; plots: " + ", ".join(p.name for p in plots))
    )


@sweep_app.command("run")
def sweep_run(
    spec: Annotated[Path, typer.Argument(help="Sweep file (TOML).")],
    db: Annotated[
        Path | None, typer.Option("--db", help="Results file (SQLite); resumed if it exists.")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Local worker processes (default: all cores).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Run on a Dask cluster: tcp://HOST:PORT.")
    ] = None,
    dask_local: Annotated[
        bool, typer.Option("--dask-local", help="Start a distributed.LocalCluster for the run.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Report directory (default: <db>-report).")
    ] = None,
    no_report: Annotated[
        bool, typer.Option("--no-report", help="No summary or plots at the end.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> int:
    """Run (or resume) a sweep: one row per case in --db, then a summary and plots."""
    from cooplift.budgets import workers_from

    if db is None:
        raise ConfigError(
            "--db", "a results file, e.g. --db out/sweep.sqlite (resumed if it exists)"
        )
    if workers is not None:
        workers = workers_from("--workers", workers)
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from cooplift.sim.outdir import check_output_directory
    from cooplift.sweeps.executors import make_executor
    from cooplift.sweeps.runner import open_sweep, run_sweep
    from cooplift.sweeps.store import check_db_path

    check_db_path(db)
    if not no_report:
        check_output_directory(_report_dir(db, out))
    executor = make_executor(workers, scheduler=scheduler, dask_local=dask_local)
    preflight = getattr(executor, "preflight", None)
    if preflight is not None:
        preflight()  # an unreachable scheduler: one line, before any store exists
    plan, store = open_sweep(spec, db, executor)  # checks on the workers it keeps
    err = Console(stderr=True)
    console = Console(width=max(100, Console().width))
    state: dict[str, Any] = {"passed": 0, "done": 0, "failed": 0, "todo": 0, "t0": time.time()}
    tty = sys.stderr.isatty() and not quiet
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("pass {task.fields[passed]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=err,
        disable=not tty,
        transient=False,
    )
    task_id = progress.add_task("sweep", total=None, passed=0)

    def on_start(todo: int, skipped: int) -> None:
        state["todo"] = todo
        progress.update(task_id, total=todo)
        if not quiet:
            err.print(
                literal(
                    f"{len(plan.cases)} cases, {skipped} already in {db}, {todo} to run on "
                    f"{executor.description}"
                )
            )

    def on_case(row: dict[str, Any] | None, failure: str | None) -> None:
        state["done"] += 1
        if row is not None and row.get("passed"):
            state["passed"] += 1
        if failure is not None:
            state["failed"] += 1
            err.print(f"[red]case failed[/red] (not stored, retried on re-run): {literal(failure)}")
        progress.update(task_id, advance=1, passed=state["passed"])
        if not tty and not quiet and state["todo"]:
            step = max(1, state["todo"] // 10)
            if state["done"] % step == 0 or state["done"] == state["todo"]:
                el = time.time() - state["t0"]
                eta = el / state["done"] * (state["todo"] - state["done"])
                err.print(f"  {state['done']}/{state['todo']} cases, ETA {eta:.0f} s")

    try:
        with progress:
            result = run_sweep(plan, store, executor, on_start=on_start, on_case=on_case)
    except KeyboardInterrupt:
        n = len(store.done_keys())
        store.close()
        error(f"interrupted: {n} of {len(plan.cases)} cases stored in {db}; run again to resume")
        return EXIT_INTERRUPTED
    except StoreError as err:  # e.g. the disk is full: the rows written so far are intact
        try:
            n = len(store.done_keys())
        except StoreError:
            n = -1
        store.close()
        kept = f"{n} of {len(plan.cases)} cases stored" if n >= 0 else "earlier cases kept"
        error(f"{err}; {kept}; fix it and run the same command to resume")
        return EXIT_CASES_FAILED
    try:
        if not no_report:
            meta = store.meta()
            summary, rows = _print_summary(store, meta, console)
            _write_report(store, meta, rows, summary, _report_dir(db, out), console)
        if result.aborted is not None:
            n = len(store.done_keys())
            error(
                f"{result.aborted}; {n} of {len(plan.cases)} cases stored in {db}; run the "
                "same command to resume"
            )
            return EXIT_CASES_FAILED
        if result.failed:
            error(
                f"{len(result.failed)} case(s) failed and were not stored (`sweep status` "
                f"lists them; the same command retries them); first: case "
                f"{result.failed[0][0]}: {result.failed[0][1]}"
            )
            return EXIT_CASES_FAILED
        rows = store.rows()
        if rows and not any(r.get("feasible") for r in rows):  # every case failed its verdict
            error(f"no case of {len(rows)} met its requirements (feasible 0 %)")
            return EXIT_VERDICT
    finally:
        store.close()
    return EXIT_OK


@sweep_app.command("status")
def sweep_status(
    db: Annotated[Path, typer.Argument(help="Results file written by `cooplift sweep`.")],
) -> int:
    """How far a sweep has got: cases stored / planned, statuses, last case."""
    from cooplift.sweeps.store import SweepStore

    with SweepStore.open(db) as store:
        meta = store.meta()
        planned, counts = store.n_planned(), store.counts()
        done = sum(counts.values())
        last = store.con.execute("SELECT max(finished_at) FROM cases").fetchone()[0]
        failures = store.failures()
    typer.echo(plain(f"{db}: sweep {meta.get('name', '?')!r} of {meta.get('scenario', '?')}"))
    typer.echo(f"cases: {done}/{planned} stored ({100 * done / max(planned, 1):.1f} %)")
    typer.echo(plain("statuses: " + (", ".join(f"{k} {v}" for k, v in counts.items()) or "-")))
    typer.echo(plain(f"created {meta.get('created', '?')}, last case {last or '-'}"))
    if failures:
        crashed = sum(f["kind"] == "crashed" for f in failures)
        typer.echo(
            f"failed, not stored (retried on resume): {len(failures)} case(s), {crashed} of "
            f"them by killing their worker process, {len(failures) - crashed} by raising"
        )
        for f in failures[:5]:
            runs = f"failed in {f['attempts']} run(s)"
            typer.echo(plain(f"  case {f['idx']} ({runs}): {f['reason']}"))
        if len(failures) > 5:
            typer.echo(f"  ... and {len(failures) - 5} more (table `failures` of the file)")
    if done < planned:
        typer.echo("incomplete: run the same `cooplift sweep SPEC --db FILE` to resume")
    return EXIT_OK


@sweep_app.command("report")
def sweep_report(
    db: Annotated[Path, typer.Argument(help="Results file written by `cooplift sweep`.")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Report directory (default: <db>-report).")
    ] = None,
) -> int:
    """Summary (pass rate, error and input distributions, capacity per controller) and plots."""
    from rich.console import Console

    from cooplift.sim.outdir import check_output_directory
    from cooplift.sweeps.store import SweepStore

    check_output_directory(_report_dir(db, out))
    console = Console(width=max(100, Console().width))
    with SweepStore.open(db) as store:
        meta = store.meta()
        summary, rows = _print_summary(store, meta, console)
    _write_report(None, meta, rows, summary, _report_dir(db, out), console)
    return EXIT_OK
