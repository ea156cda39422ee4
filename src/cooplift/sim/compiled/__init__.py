"""Compiled (numba) closed loops that reproduce :func:`cooplift.sim.simulate` for built-in kinds.

Selected by a scenario's ``sim.engine`` (``auto`` uses them where they exist).
Every kernel is ``@njit(cache=True)`` and calls no LAPACK, so a new process
loads the machine code from ``__pycache__`` instead of compiling it again.

Numba invalidates a cached function when *its own* source file changes, not
when a function it calls in another module does.  The loops here inline the
plant, controller and Riccati kernels of other modules, so importing this
package first compares a hash of those modules with the one recorded beside
the cache and, if they differ, deletes this package's cached machine code
(it is then compiled again on first use).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_PKG = _HERE.parent.parent  # src/cooplift
#: Modules whose kernels the compiled loops call (and so embed).
_DEPENDENCIES = ("plants", "riccati", "controllers", "sim/compiled", "trajectories")


def _dependency_hash() -> str:
    h = hashlib.sha256()
    for sub in _DEPENDENCIES:
        for path in sorted((_PKG / sub).glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _ensure_fresh_cache() -> None:
    cache = _HERE / "__pycache__"
    stamp = cache / "dependencies.sha256"
    try:
        digest = _dependency_hash()
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return
        if cache.is_dir():
            for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest + "\n")
    except OSError:  # read-only install: numba then caches elsewhere or not at all
        return


_ensure_fresh_cache()
