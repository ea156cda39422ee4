"""``cooplift dlcc --uncertain N``: the capacity with a confidence bound on its pass probability."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from cooplift.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_VERDICT, error, plain
from cooplift.errors import ConfigError

__all__ = ["DEFAULT_CONFIDENCE", "DEFAULT_PASS_PROBABILITY", "dlcc_uncertain"]

#: ``--confidence`` when not given.
DEFAULT_CONFIDENCE = 0.95
#: ``--pass-probability`` when not given.
DEFAULT_PASS_PROBABILITY = 0.9

_FLAGS = {"start": "--start", "step": "--step", "tol": "--tol", "max_mass": "--max-mass"}


def _fmt_kg(v: float | None) -> str:
    return "none feasible" if v is None else f"{v:.3f} kg"


def dlcc_uncertain(
    scenario: str,
    *,
    uncertain: int | None,
    confidence: float | None,
    pass_probability: float | None,
    scheduler: str | None,
    dask_local: bool,
    controller: str | None,
    policy: str | None,
    compare: bool,
    out: Path | None,
    error_bound: float | None,
    error_after: float | None,
    start: float | None,
    step: float | None,
    tol: float,
    max_mass: float | None,
    workers: int | None,
    sets: list[str] | None,
    no_plots: bool,
    quiet: bool,
    resume: bool,
) -> int:
    """The body of ``cooplift dlcc`` with ``--uncertain`` (see its help)."""
    from rich.console import Console

    from cooplift.capacity.journal import EvaluationJournal, journal_path, search_id
    from cooplift.capacity.scenario import current_policy, select
    from cooplift.capacity.uncertain import (
        check_settings,
        plot_pass_probability,
        uncertain_capacity,
    )
    from cooplift.cli import literal as escape
    from cooplift.cli._commands import check_output_directory, load_with_sets, safe_name
    from cooplift.sim.outdir import atomic_directory
    from cooplift.sim.result import write_json_atomic

    if uncertain is None:
        given = next(
            flag
            for flag, v in (
                ("--confidence", confidence),
                ("--pass-probability", pass_probability),
                ("--scheduler", scheduler),
                ("--dask-local", dask_local or None),
            )
            if v is not None
        )
        raise ConfigError(
            given, "--uncertain N with it (it sets the bound on N draws per mass)", "no --uncertain"
        )
    if compare:
        raise ConfigError("--compare", "one controller and policy at a time with --uncertain", True)
    c = DEFAULT_CONFIDENCE if confidence is None else confidence
    p = DEFAULT_PASS_PROBABILITY if pass_probability is None else pass_probability
    check_settings(uncertain, c, p)  # bad N, c, p: one line before anything is loaded
    if workers is not None and workers < 1:
        raise ConfigError("--workers", "an integer >= 1", workers)
    if scheduler and workers is not None:
        raise ConfigError("--workers", "no --workers with --scheduler (the cluster's own)", workers)
    sc = load_with_sets(scenario, sets or [])
    chosen = select(sc, controller, policy)
    if not chosen.random_sources():
        raise ConfigError(
            "--uncertain",
            "a scenario with random draws switched on (e.g. --set 'uncertainty.gamma0=[...]' for "
            f"an arm); {sc.name or scenario!r} has none, so its {uncertain} draws would all be "
            "the same run",
            uncertain,
        )
    target = (
        out if out is not None else Path("out") / "dlcc" / safe_name(sc.name or Path(scenario).stem)
    )
    check_output_directory(target)
    err = Console(stderr=True, width=max(140, Console(stderr=True).width))
    console = Console(width=max(140, Console().width))

    cname = controller or str(getattr(getattr(chosen, "controller", None), "type", "default"))
    pname = current_policy(chosen)
    search: dict[str, Any] = dict(
        error_bound=error_bound,
        error_after=error_after,
        start=start,
        step=step,
        tol=tol,
        max_mass=max_mass,
        uncertain=uncertain,
        confidence=c,
        pass_probability=p,
    )
    ident = search_id(chosen.model_dump(mode="json"), cname, pname, **search)
    from cooplift.sweeps.executors import make_executor

    executor = None
    if scheduler or dask_local:
        executor = make_executor(workers, scheduler=scheduler, dask_local=dask_local)
        preflight = getattr(executor, "preflight", None)
        if preflight is not None:
            preflight()
    journal = EvaluationJournal(journal_path(target), resume=resume)
    known = journal.known_draws(ident)
    if resume and not quiet:
        err.print(escape(f"resuming: {len(known)} draw(s) in {journal.path}"))

    def on_draw(mass: float, index: int, ev) -> None:
        journal.record_draw(ident, mass, index, ev)

    def show(ev) -> None:
        if quiet:
            return
        verdict = "[green]feasible[/green]" if ev.feasible else "[red]fails[/red]"
        fails = ev.failures_by_constraint()
        why = "" if not fails else "  failed: " + ", ".join(f"{k} {v}" for k, v in fails.items())
        err.print(
            f"  m = {ev.mass_kg:8.4f} kg  {verdict}  {ev.passes}/{ev.n_run} passed, "
            f"P_L = {ev.lower:.3f}{escape(why)}  ({ev.wall_s:.1f} s of runs)"
        )

    try:
        try:
            result = uncertain_capacity(
                chosen,
                draws=uncertain,
                confidence=c,
                pass_probability=p,
                error_bound=error_bound,
                error_after=error_after,
                start=start,
                step=step,
                tol=tol,
                max_mass=max_mass,
                workers=workers,
                executor=executor,
                executor_for=make_executor,
                known_draws=known,
                on_draw=on_draw,
                on_evaluation=show,
            )
        finally:
            if executor is not None:
                executor.close()
    except KeyboardInterrupt:
        journal.close()
        error(
            plain(
                f"interrupted: {journal.n_draws} draw(s) kept in {journal.path}; "
                "run the same command with --resume to continue"
            )
        )
        return EXIT_INTERRUPTED
    except ConfigError as e:  # name the option the user typed, not the search's argument
        journal.close()
        if e.field in _FLAGS:
            raise ConfigError(_FLAGS[e.field], e.expected, e.got) from None
        raise
    except BaseException:
        journal.close()
        raise

    from rich.table import Table

    table = Table(
        title=escape(
            f"DLCC with a {c:g} lower bound on P(pass) >= {p:g}, {uncertain} draws per mass: "
            f"{sc.name or scenario}"
        )
    )
    cols = (
        "controller",
        "policy",
        "capacity",
        "P_L at capacity",
        "passes",
        "binding (failed draws above)",
        "masses",
        "runs",
        "time",
    )
    for col in cols:
        table.add_column(col, no_wrap=True)
    at = result.at_capacity
    cap = _fmt_kg(result.capacity_kg)
    if result.capacity_kg is not None and not result.search.bounded:
        cap = f">= {cap}"
    counts = ", ".join(f"{k} {v}" for k, v in result.binding_counts.items()) or "-"
    table.add_row(
        escape(cname),
        escape(pname),
        cap,
        "-" if at is None else f"{at.lower:.4f}",
        "-" if at is None else f"{at.passes}/{at.n_run}",
        escape(counts),
        str(len(result.evaluations)),
        str(result.runs),
        f"{result.wall_s:.1f} s",
    )
    console.print(table)
    for note in result.notes():
        console.print(f"[yellow]note[/yellow]: {escape(note)}")
    plots: list[Path] = []
    with atomic_directory(target, kind="dlcc") as tmp:
        write_json_atomic(tmp / "dlcc.json", {cname: {pname: result.summary()}})
        write_json_atomic(tmp / "dlcc_details.json", {cname: {pname: result.to_dict()}})
        if not no_plots:
            name = f"pass_probability_{cname}_{pname}.png"
            name = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)
            plot_pass_probability(
                result, tmp / name, title=f"{sc.name or scenario}: {cname} / {pname}"
            )
            plots.append(target / name)
    journal.remove()  # the result is saved: nothing left to resume
    if not quiet:
        console.print(escape(f"results: {target}/dlcc.json, {target}/dlcc_details.json"))
        if plots:
            console.print("plots: " + escape(", ".join(str(x) for x in plots)))
    sys.stdout.flush()
    return EXIT_VERDICT if result.capacity_kg is None else EXIT_OK
