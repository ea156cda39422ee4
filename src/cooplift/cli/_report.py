"""``cooplift report DIR``: the self-contained interactive report of a run."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cooplift.cli import app


@app.command()
def report(
    directory: Annotated[Path, typer.Argument(help="A run directory (cooplift run --out DIR).")],
) -> None:
    """Write DIR/report.html: metrics, every figure and an interactive replay (opens offline)."""
    from cooplift.report.html import write_report

    typer.echo(f"wrote {write_report(directory)}")
