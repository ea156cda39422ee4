"""``cooplift dlcc``: the dynamic load-carrying capacity of a scenario (SPEC §8)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from cooplift.cli import EXIT_INTERRUPTED, EXIT_OK, app, error, plain
from cooplift.errors import ConfigError

__all__ = ["dlcc"]


def _fmt_kg(v: float | None) -> str:
    return "none feasible" if v is None else f"{v:.3f} kg"


def _fmt_t(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f} s"


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in s)


@app.command()
def dlcc(
    scenario: Annotated[str, typer.Argument(help="A TOML file or a built-in scenario name.")],
    controller: Annotated[
        str | None, typer.Option("--controller", help="Controller (default: the scenario's).")
    ] = None,
    policy: Annotated[
        str | None,
        typer.Option("--policy", help="Load-sharing policy, e.g. independent or cooperative."),
    ] = None,
    compare: Annotated[
        bool, typer.Option("--compare", help="Every controller and policy; writes dlcc.json.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output directory (default out/dlcc/<name>).")
    ] = None,
    error_bound: Annotated[
        float | None,
        typer.Option("--error-bound", help="E_max [m] (default 0.04 arms, 0.1 quadrotors)."),
    ] = None,
    error_after: Annotated[
        float,
        typer.Option("--error-after", help="Apply E_max from this time on [s] (default 0)."),
    ] = 0.0,
    start: Annotated[float, typer.Option("--start", help="First payload m0 [kg].")] = 0.0,
    step: Annotated[
        float | None, typer.Option("--step", help="Stepping increment [kg] (default: payload).")
    ] = None,
    tol: Annotated[float, typer.Option("--tol", help="Bisection tolerance [kg].")] = 0.01,
    max_mass: Annotated[
        float | None, typer.Option("--max-mass", help="Give up above this [kg].")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            help="Parallel runs per round (default: all cores if one run takes over 1 s).",
        ),
    ] = None,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a field, e.g. --set sim.t_final=2 (repeatable)."),
    ] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the figures.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only the result.")] = False,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume", help="Continue an interrupted search (same options): reuse its runs."
        ),
    ] = False,
) -> int:
    """Heaviest payload carried along the trajectory within the actuator envelopes and E_max.

    Steps the payload up from --start by --step until a constraint fails (a
    commanded torque or rotor speed outside its envelope, a task error above
    E_max, or a run that stops early), then bisects to --tol.  Prints the
    capacity and the binding constraint with its time, and writes dlcc.json,
    dlcc_details.json and a plot of every constraint's margin against the
    payload into --out.  Every evaluation is journaled as it finishes; after
    Ctrl-C (or SIGTERM), the same command with --resume runs only the rest.
    """
    from rich.console import Console

    from cooplift.capacity import compare_capacity, scenario_capacity
    from cooplift.capacity.journal import EvaluationJournal, journal_path, search_id
    from cooplift.capacity.scenario import current_policy, select
    from cooplift.cli import literal as escape
    from cooplift.cli._commands import check_output_directory, load_with_sets, safe_name
    from cooplift.sim.outdir import atomic_directory
    from cooplift.sim.result import write_json_atomic

    if compare and (controller or policy):
        raise ConfigError("--compare", "no --controller/--policy with --compare", True)
    sc = load_with_sets(scenario, sets or [])
    if workers is not None and workers < 1:
        raise ConfigError("--workers", "an integer >= 1", workers)
    n = workers
    target = (
        out if out is not None else Path("out") / "dlcc" / safe_name(sc.name or Path(scenario).stem)
    )
    check_output_directory(target)
    err = Console(stderr=True)
    console = Console(width=max(100, Console().width))

    def show(ev) -> None:
        if quiet:
            return
        b = ev.binding
        verdict = "[green]feasible[/green]" if ev.feasible else "[red]fails[/red]"
        detail = "" if b is None else f"  {escape(b.label)} margin {b.value:+.3f}"
        err.print(f"  m = {ev.mass_kg:8.4f} kg  {verdict}{detail}  ({ev.wall_s:.1f} s)")

    search: dict[str, Any] = dict(
        error_bound=error_bound,
        error_after=error_after,
        start=start,
        step=step,
        tol=tol,
        max_mass=max_mass,
    )
    journal = EvaluationJournal(journal_path(target), resume=resume)
    current = {"search": ""}

    def ident(c: str, p: str, s: Any) -> str:
        return search_id(s.model_dump(mode="json"), c, p, **search)

    def record(ev) -> None:
        journal.record(current["search"], ev)
        show(ev)

    if resume and not quiet:
        err.print(escape(f"resuming: {journal.n_known} evaluation(s) in {journal.path}"))
    try:
        if compare:

            def begin(c: str, p: str) -> None:
                if not quiet:
                    err.print(f"[bold]{escape(c)} / {escape(p)}[/bold]")

            def known_for(c: str, p: str, s: Any) -> list:
                current["search"] = ident(c, p, s)
                return journal.known(current["search"])

            results = compare_capacity(
                sc, workers=n, on_start=begin, on_evaluation=record, known_for=known_for,
                **search,
            )  # fmt: skip
        else:
            chosen = select(sc, controller, policy)
            c = controller or str(getattr(getattr(chosen, "controller", None), "type", "default"))
            p = current_policy(chosen)
            current["search"] = ident(c, p, chosen)
            cap = scenario_capacity(
                chosen, workers=n, on_evaluation=record, known=journal.known(current["search"]),
                **search,
            )  # fmt: skip
            results = {c: {p: cap}}
    except KeyboardInterrupt:
        journal.close()
        error(
            plain(
                f"interrupted: {journal.n_known} evaluation(s) kept in {journal.path}; "
                "run the same command with --resume to continue"
            )
        )
        return EXIT_INTERRUPTED
    except BaseException:
        journal.close()
        raise

    from rich.table import Table

    table = Table(title=escape(f"DLCC: {sc.name or scenario}"))
    for col in ("controller", "policy", "capacity", "binding constraint", "at t", "runs", "time"):
        table.add_column(
            col, justify="right" if col in ("capacity", "at t", "runs") else "left", no_wrap=True
        )
    summary: dict[str, dict[str, Any]] = {}
    details: dict[str, dict[str, Any]] = {}
    plots: list[Path] = []
    for c, per in results.items():
        for p, r in per.items():
            summary.setdefault(c, {})[p] = r.summary()
            details.setdefault(c, {})[p] = r.to_dict()
            cap = _fmt_kg(r.capacity_kg) if r.bounded else f">= {_fmt_kg(r.capacity_kg)}"
            table.add_row(
                escape(c), escape(p), cap, escape(r.binding_constraint), _fmt_t(r.binding_time_s),
                str(len(r.evaluations)), f"{r.wall_s:.1f} s",
            )  # fmt: skip
            if not r.monotone:
                err.print(
                    f"[yellow]warning[/yellow]: {escape(c)}/{escape(p)}: feasibility is not "
                    "monotone in the payload on the masses tried; the capacity is the first "
                    "transition found"
                )
    console.print(table)
    with atomic_directory(target, kind="dlcc") as tmp:
        write_json_atomic(tmp / "dlcc.json", summary)
        write_json_atomic(tmp / "dlcc_details.json", details)
        if not no_plots:
            from cooplift.capacity.plots import plot_margins

            for c, per in results.items():
                for p, r in per.items():
                    name = f"margins_{_slug(c)}_{_slug(p)}.png"
                    title = f"{sc.name or scenario}: {c} / {p}"
                    plot_margins(r, tmp / name, title=title)
                    plots.append(target / name)
    journal.remove()  # the result is saved: nothing left to resume
    if not quiet:
        console.print(escape(f"results: {target}/dlcc.json, {target}/dlcc_details.json"))
        if plots:
            console.print("plots: " + escape(", ".join(str(p) for p in plots)))
    sys.stdout.flush()
    return EXIT_OK
