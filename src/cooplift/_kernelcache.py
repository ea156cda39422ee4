"""Keep numba's on-disk cache of a kernel module consistent with the kernels it calls.

Numba invalidates the cached machine code of a function when *its own* source
file changes, not when a jitted function it calls in another module does, yet
the cached code embeds the callee.  A kernel module therefore ends with::

    refresh(globals())

which hashes the sources of every module whose jitted functions it reaches
(found from its globals: jitted functions and modules holding them, followed
transitively), compares the digest with the one stored beside its cache, and
deletes the module's cached code if they differ.  The dependency list is what
the module actually imports, not a hand-kept list.
"""

from __future__ import annotations

import hashlib
import sys
import types
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = ["dependency_files", "refresh", "source_digest"]


def _is_kernel(obj: Any) -> bool:
    return type(obj).__module__.startswith("numba.") and hasattr(obj, "py_func")


def _kernel_modules(ns: Mapping[str, Any]) -> Iterator[str]:
    for value in list(ns.values()):
        if _is_kernel(value):
            yield value.py_func.__module__
        elif isinstance(value, types.ModuleType) and any(
            _is_kernel(v) for v in vars(value).values()
        ):
            yield value.__name__


def dependency_files(module_name: str) -> list[Path]:
    """Source files of ``module_name`` and every kernel module it reaches (sorted)."""
    seen: set[str] = set()
    todo = [module_name]
    files: set[Path] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        mod = sys.modules.get(name)
        path = getattr(mod, "__file__", None)
        if mod is None or path is None:
            continue
        files.add(Path(path).resolve())
        todo.extend(_kernel_modules(vars(mod)))
    return sorted(files)


def source_digest(files: list[Path]) -> str:
    h = hashlib.sha256()
    for path in files:
        h.update(path.name.encode())
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(b"?")
    return h.hexdigest()


def refresh(ns: Mapping[str, Any]) -> None:
    """Drop the cached machine code of module ``ns`` if a kernel it calls changed."""
    name = ns.get("__name__")
    path = ns.get("__file__")
    if not name or not path:
        return
    src = Path(path).resolve()
    digest = source_digest(dependency_files(name))
    cache = src.parent / "__pycache__"
    stamp = cache / f"{src.stem}.deps.sha256"
    try:
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return
        if cache.is_dir():
            for f in [*cache.glob(f"{src.stem}.*.nbi"), *cache.glob(f"{src.stem}.*.nbc")]:
                f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest + "\n")
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        return
