"""``python -m cooplift`` is the ``cooplift`` command."""

from cooplift.cli import main

main()
