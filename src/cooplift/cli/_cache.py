"""``cooplift cache``: where the kernel cache is, what it holds, and pruning it."""

from __future__ import annotations

from typing import Annotated

import typer

from cooplift.cli import literal
from cooplift.cli._app import app

cache_app = typer.Typer(
    help="Show the kernel cache (compiled kernels, generated loops), or prune it.",
    invoke_without_command=True,
)
app.add_typer(cache_app, name="cache")


def _groups(files):
    out: dict[tuple[str, str], list] = {}
    for f in files:
        out.setdefault((f.kind, f.owner), []).append(f)
    return out


@cache_app.callback()
def cache_show(ctx: typer.Context) -> None:
    """Show the cache's folders, size and contents per module (and what prune would free)."""
    if ctx.invoked_subcommand is not None:
        return
    import numba
    from rich.console import Console
    from rich.table import Table

    from cooplift import _cachefiles as C
    from cooplift.sim.compiled.compose import loop_dirs

    files = C.cache_files()
    stale = {f.path for f in C.stale_files(files)}
    console = Console()
    total = sum(f.size for f in files)
    note = C.env_note()
    console.print(
        f"cooplift kernel cache (numba {numba.__version__}): {len(files)} files, "
        f"{C.human(total)}" + (f" ({literal(note)})" if note else ""),
        highlight=False,
    )
    folders = sorted({str(f.path.parent) for f in files if f.kind != "loop"})
    console.print("kernels: " + literal(", ".join(folders) or "(none yet)"), highlight=False)
    console.print(
        "loops: " + literal(", ".join(str(d) for d in dict.fromkeys(loop_dirs()))), highlight=False
    )
    table = Table()
    for col, just in (
        ("module", "left"),
        ("kind", "left"),
        ("files", "right"),
        ("size", "right"),
        ("stale", "right"),
    ):
        table.add_column(col, justify=just, overflow="fold")  # type: ignore[arg-type]
    for (kind, owner), group in sorted(_groups(files).items()):
        old = [f for f in group if f.path in stale]
        table.add_row(
            literal(owner),
            kind,
            str(len(group)),
            C.human(sum(f.size for f in group)),
            f"{len(old)} ({C.human(sum(f.size for f in old))})" if old else "-",
        )
    console.print(table)
    freed = sum(f.size for f in files if f.path in stale)
    console.print(
        f"stale: {len(stale)} files, {C.human(freed)} (`cooplift cache prune` removes them)",
        highlight=False,
    )


@cache_app.command("prune")
def cache_prune(
    all_loops: Annotated[
        bool,
        typer.Option(
            "--all-loops",
            help="Also remove every generated loop module (they are "
            "written and compiled again when a run needs them).",
        ),
    ] = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="List what would be removed; remove nothing.")
    ] = False,
) -> None:
    """Remove the cache files no current source uses (only files cooplift's cache wrote)."""
    from cooplift import _cachefiles as C

    stale = C.stale_files(loops="all" if all_loops else "stale")
    size = sum(f.size for f in stale)
    if dry_run:
        for f in stale:
            typer.echo(f"would remove {f.path}")
        typer.echo(f"would remove {len(stale)} files, {C.human(size)}")
        return
    freed = C.remove(stale)
    typer.echo(f"removed {len(stale)} files, {C.human(freed)}")
