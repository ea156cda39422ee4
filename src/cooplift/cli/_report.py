"""``cooplift report DIR``: the self-contained interactive report of a run."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cooplift.cli._app import app


@app.command()
def report(
    directory: Annotated[Path, typer.Argument(help="A run directory (cooplift run --out DIR).")],
) -> None:
    """Write DIR/report.html: metrics, every figure and an interactive replay (opens offline).

    Reading the result runs none of its code (no plugin module is imported) and the
    page embeds only the folder's own regular files; a damaged file is one line naming
    it (exit 2).
    """
    from cooplift.cli import plain
    from cooplift.report.html import write_report

    typer.echo(f"wrote {plain(write_report(directory))}")
