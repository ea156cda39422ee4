"""The ``cooplift`` console script (and ``python -m cooplift``).

A Ctrl-C while the command line is still being imported (typer, rich, click:
the first tenth of a second) ends it as a Ctrl-C anywhere else does, with one
line and exit code 130, not with a traceback.
"""

from __future__ import annotations

import sys


def main() -> None:
    """Import the command line and run it; see :func:`cooplift.cli.main`."""
    try:
        from cooplift.cli import main as run
    except KeyboardInterrupt:
        sys.stderr.write("cooplift: error: interrupted\n")
        raise SystemExit(130) from None
    run()
