"""``cooplift dlcc``: the dynamic load-carrying capacity of a scenario (models.md §8)."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from cooplift.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_VERDICT, error, plain
from cooplift.cli._app import app
from cooplift.errors import ConfigError

__all__ = ["dlcc"]


def _fmt_kg(v: float | None) -> str:
    return "none feasible" if v is None else f"{v:.3f} kg"


def _fmt_t(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f} s"


def _fmt_margin(v: float) -> str:
    """A margin as the figures draw it: clipped at -1 (a diverged run's margin is huge)."""
    from cooplift.capacity.plots import FLOOR

    return f"< {FLOOR:+.0f}" if v < FLOOR else f"{v:+.3f}"


#: The names of the search's arguments as this command's options.
_OPTION = {"start": "--start", "step": "--step", "tol": "--tol", "max_mass": "--max-mass"}


def _missing_parents(path: Path) -> list[Path]:
    """The folders above ``path`` that do not exist yet, deepest first."""
    out = []
    d = Path(os.path.abspath(path)).parent
    while not d.exists():
        out.append(d)
        d = d.parent
    return out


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
        float | None,
        typer.Option(
            "--error-after",
            help="Apply E_max from this time on [s] (default: the scenario's [requirements]).",
        ),
    ] = None,
    start: Annotated[
        float | None,
        typer.Option("--start", help="First payload m0 [kg] (default: the scenario's payload)."),
    ] = None,
    step: Annotated[
        float | None, typer.Option("--step", help="Grid spacing [kg] (default: the payload).")
    ] = None,
    tol: Annotated[float, typer.Option("--tol", help="Bisection tolerance [kg].")] = 0.01,
    max_mass: Annotated[
        float | None,
        typer.Option(
            "--max-mass", help="Upper end of the scan [kg] (default: twice the first failure)."
        ),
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
    uncertain: Annotated[
        int | None,
        typer.Option(
            "--uncertain",
            help="N draws of the scenario's uncertainty per mass: a capacity with a confidence "
            "bound on its pass probability.",
        ),
    ] = None,
    confidence: Annotated[
        float | None,
        typer.Option(
            "--confidence", help="With --uncertain: confidence of the lower bound (default 0.95)."
        ),
    ] = None,
    pass_probability: Annotated[
        float | None,
        typer.Option(
            "--pass-probability",
            help="With --uncertain: required pass probability p (default 0.9).",
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="With --uncertain: run the draws on this Dask scheduler."),
    ] = None,
    dask_local: Annotated[
        bool,
        typer.Option(
            "--dask-local", help="With --uncertain: run the draws on a Dask LocalCluster."
        ),
    ] = False,
) -> int:
    """Heaviest payload carried along the trajectory within the scenario's requirements.

    A payload is feasible when its run passes the scenario's verdict
    ([requirements]: commanded torques or rotor speeds inside their envelopes,
    task error below E_max, a run that completes).  Probes --start (default:
    the scenario's payload), steps up by --step until a mass fails, scans a
    coarse grid from 0 to --max-mass, and refines both ends of every feasible
    interval to --tol.  Prints the capacity, the feasible intervals and the
    binding constraint with its time, and writes dlcc.json, dlcc_details.json
    and a plot of every constraint's margin against the payload into --out.
    Every evaluation is journaled as it finishes; after Ctrl-C (or SIGTERM),
    the same command with --resume runs only the rest.

    With --uncertain N each mass is judged from N draws of the scenario's
    uncertainty: feasible when the one-sided Clopper-Pearson lower bound at
    --confidence on its pass probability is >= --pass-probability (see
    docs/dlcc.md).
    """
    if (
        uncertain is not None
        or confidence is not None
        or pass_probability is not None
        or (scheduler is not None or dask_local)
    ):
        from cooplift.cli._dlcc_uncertain import dlcc_uncertain

        return dlcc_uncertain(
            scenario,
            uncertain=uncertain,
            confidence=confidence,
            pass_probability=pass_probability,
            scheduler=scheduler,
            dask_local=dask_local,
            controller=controller,
            policy=policy,
            compare=compare,
            out=out,
            error_bound=error_bound,
            error_after=error_after,
            start=start,
            step=step,
            tol=tol,
            max_mass=max_mass,
            workers=workers,
            sets=sets,
            no_plots=no_plots,
            quiet=quiet,
            resume=resume,
        )
    from rich.console import Console

    from cooplift.budgets import workers_from
    from cooplift.capacity import compare_capacity, scenario_capacity
    from cooplift.capacity.journal import EvaluationJournal, journal_path, search_id
    from cooplift.capacity.scenario import (
        check_requirement_options,
        current_policy,
        resolve_search,
        select,
    )
    from cooplift.cli import literal as escape
    from cooplift.cli._commands import check_output_directory, load_with_sets, safe_name
    from cooplift.sim.outdir import atomic_directory
    from cooplift.sim.result import write_json_atomic

    # every option is checked before anything is run or written (no journal, no folder)
    if compare and (controller or policy):
        raise ConfigError("--compare", "no --controller/--policy with --compare", True)
    n = None if workers is None else workers_from("--workers", workers)
    check_requirement_options(error_bound, error_after)
    sc = load_with_sets(scenario, sets or [])
    resolve_search(sc, start=start, step=step, tol=tol, max_mass=max_mass, names=_OPTION)
    target = (
        out if out is not None else Path("out") / "dlcc" / safe_name(sc.name or Path(scenario).stem)
    )
    check_output_directory(target)
    chosen = None if compare else select(sc, controller, policy)
    err = Console(stderr=True)
    console = Console(width=max(140, Console().width))

    def show(ev) -> None:
        if quiet:
            return
        b = ev.binding
        verdict = "[green]feasible[/green]" if ev.feasible else "[red]fails[/red]"
        detail = "" if b is None else f"  {escape(b.label)} margin {_fmt_margin(b.value)}"
        err.print(f"  m = {ev.mass_kg:8.4f} kg  {verdict}{detail}  ({ev.wall_s:.1f} s)")

    search: dict[str, Any] = dict(
        error_bound=error_bound,
        error_after=error_after,
        start=start,
        step=step,
        tol=tol,
        max_mass=max_mass,
    )
    jpath = journal_path(target)
    created = _missing_parents(jpath)
    journal = EvaluationJournal(jpath, resume=resume)
    current = {"search": ""}

    def ident(c: str, p: str, s: Any) -> str:
        return search_id(s.model_dump(mode="json"), c, p, **search)

    def record(ev) -> None:
        journal.record(current["search"], ev)
        show(ev)

    def discard_if_empty() -> None:
        """A search refused before its first evaluation leaves nothing behind."""
        if journal.n_known == 0:
            journal.remove()
            for d in created:
                with contextlib.suppress(OSError):
                    d.rmdir()
        else:
            journal.close()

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
                sc,
                workers=n,
                on_start=begin,
                on_evaluation=record,
                known_for=known_for,
                **search,
            )
        else:
            assert chosen is not None
            c = controller or str(getattr(getattr(chosen, "controller", None), "type", "default"))
            p = current_policy(chosen)
            current["search"] = ident(c, p, chosen)
            cap = scenario_capacity(
                chosen,
                workers=n,
                on_evaluation=record,
                known=journal.known(current["search"]),
                **search,
            )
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
        discard_if_empty()
        raise

    from rich.table import Table

    table = Table(title=escape(f"DLCC: {sc.name or scenario}"))
    cols = (
        "controller",
        "policy",
        "capacity",
        "feasible intervals",
        "binding constraint",
        "at t",
        "runs",
        "time",
    )
    for col in cols:
        table.add_column(
            col, justify="right" if col in ("capacity", "at t", "runs") else "left", no_wrap=True
        )
    summary: dict[str, dict[str, Any]] = {}
    details: dict[str, dict[str, Any]] = {}
    plots: list[Path] = []
    notes: list[str] = []
    for c, per in results.items():
        for p, r in per.items():
            summary.setdefault(c, {})[p] = r.summary()
            details.setdefault(c, {})[p] = r.to_dict()
            cap_text = _fmt_kg(r.capacity_kg) if r.bounded else f">= {_fmt_kg(r.capacity_kg)}"
            spans = ", ".join(f"{a:.3f}-{b:.3f}" for a, b in r.intervals) or "-"
            table.add_row(
                escape(c),
                escape(p),
                cap_text,
                spans,
                escape(r.binding_constraint),
                _fmt_t(r.binding_time_s),
                str(len(r.evaluations)),
                f"{r.wall_s:.1f} s",
            )
            notes += [f"{c}/{p}: {note}" for note in r.notes()]
    console.print(table)
    for note in notes:
        console.print(f"[yellow]note[/yellow]: {escape(note)}")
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
    # no payload feasible for any controller and policy searched: the search's answer is a failure
    none = all(r.capacity_kg is None for per in results.values() for r in per.values())
    return EXIT_VERDICT if none else EXIT_OK
