"""Compiled (numba) closed loops, selected by a scenario's ``sim.engine``.

- :mod:`.compose`: the loop composed of the components' own kernels (every
  component offers ``compiled()``); used by ``single_arm``, ``quad_team`` and by
  any scenario whose components all offer kernels, user plugins included.
- :mod:`.dual_arm`: the loop of the built-in dual-arm components.

Every kernel is ``@njit(cache=True)`` and calls no LAPACK, so a new process
loads the machine code from ``__pycache__`` instead of compiling it again.
Numba invalidates a cached function when its own source file changes, not when
a function it calls in another module does; each kernel module therefore ends
with :func:`cooplift._kernelcache.refresh`, which hashes the modules it
actually imports kernels from and drops its cache when they changed.
"""
