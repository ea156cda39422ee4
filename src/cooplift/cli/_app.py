"""The typer application of the ``cooplift`` command line (``cooplift.cli.app``)."""

from __future__ import annotations

import typer


def _version_callback(value: bool) -> None:
    if value:
        from cooplift import __version__

        typer.echo(f"cooplift {__version__}")
        raise typer.Exit(0)


app = typer.Typer(
    name="cooplift",
    help="Design, simulate and stress-test controllers for robot teams carrying one payload.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        help="Print the version and exit.",
        callback=_version_callback,
        is_eager=True,
    ),
) -> None:
    """Design, simulate and stress-test controllers for robot teams carrying one payload."""
