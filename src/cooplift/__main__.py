"""``python -m cooplift`` is the ``cooplift`` command."""

from cooplift._console import main

main()
