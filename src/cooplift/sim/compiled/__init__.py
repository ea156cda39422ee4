"""Compiled (numba) closed loops that reproduce :func:`cooplift.sim.simulate` for built-in kinds.

Selected by a scenario's ``sim.engine`` (``auto`` uses them where they exist).
Every kernel is ``@njit(cache=True)`` and calls no LAPACK, so a new process
loads the machine code from ``__pycache__`` instead of compiling it again.
"""
