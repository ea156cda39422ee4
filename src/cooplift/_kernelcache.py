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

Loading cached machine code, not compiling it, is what a process that runs a
scenario does.  Numba's ``Cache.load_overload`` first *refreshes* the target
context, which imports every lowering registry numba has (its whole NumPy and
CPython implementation, SciPy's BLAS and LAPACK through ``numba.np.linalg``):
about 0.3 s of a 1 s command, needed to compile but not to load.  Importing
this module therefore installs :func:`_load_overload_without_refresh`, which
initialises only the numba runtime (the symbols loaded code calls) and loads.
A cache miss still compiles as before: numba's compiler refreshes both contexts
itself before compiling.  ``COOPLIFT_NUMBA_REFRESH=1`` keeps numba's own
behaviour, and so does a numba without the internals this relies on.

Loaded code that calls LAPACK or BLAS (``np.linalg.solve``, ``@`` on matrices)
takes the routines from SciPy's Cython modules ``scipy.linalg.cython_lapack``
and ``cython_blas``: numba's C helper imports them by name at the first call,
and importing a submodule runs its package first, ``scipy.linalg`` with all of
its Python (about 0.15 s of CPU here, for two tables of function pointers).
:func:`preload_lapack_modules` loads the two extension modules from their files
instead (the same modules, registered under the same names), and gives them to
``scipy.linalg`` as attributes when that package is imported later, as its own
import would have.  The Riccati solver loads ``_flapack`` and ``cython_lapack``
through the same :func:`load_linalg_extension`.  ``COOPLIFT_LAPACK_PRELOAD=0``
switches all of it off (every SciPy module is then imported through its
package); ``COOPLIFT_NUMBA_REFRESH=1`` switches off the preload for numba (numba's
own behaviour throughout).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import types
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "dependency_files",
    "fast_cache_loads",
    "load_linalg_extension",
    "preload_lapack_modules",
    "refresh",
    "source_digest",
]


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


def _load_overload_without_refresh(self, sig, target_context):  # a numba Cache method
    from numba.core.runtime import rtsys

    rtsys.initialize(target_context)  # NRT symbols and atomics: what loaded code calls
    with self._guard_against_spurious_io_errors():
        return self._load_overload(sig, target_context)


def fast_cache_loads() -> bool:
    """Load numba's cached code without importing every lowering registry first.

    Returns True when installed (idempotent); False when switched off with
    ``COOPLIFT_NUMBA_REFRESH=1`` or when numba's ``Cache`` lacks the methods
    this relies on (its own loader is then left as it is).
    """
    if os.environ.get("COOPLIFT_NUMBA_REFRESH") == "1":
        return False
    try:
        from numba.core import caching
        from numba.core.runtime import rtsys
    except ImportError:  # pragma: no cover - numba is a dependency
        return False
    cache = caching.Cache
    if cache.load_overload is _load_overload_without_refresh:
        return True
    needed = ("_load_overload", "_guard_against_spurious_io_errors")
    if not all(hasattr(cache, n) for n in needed) or not hasattr(rtsys, "initialize"):
        return False
    cache.load_overload = _load_overload_without_refresh
    return True


_LAPACK_MODULES = ("cython_blas", "cython_lapack")
#: Stems of ``scipy.linalg`` extensions loaded from their files before ``scipy.linalg``
#: itself was imported; the package gets them as attributes when it is.
_PRELOADED: list[str] = []


class _GiveSubmodules:
    """A one-shot import hook: once ``scipy.linalg`` is imported, set the preloaded
    extension modules as its attributes (what importing them through it does)."""

    def find_spec(self, name, path=None, target=None):
        if name != "scipy.linalg":
            return None
        sys.meta_path.remove(self)
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            spec = find(name, path, target) if find is not None else None
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        run = getattr(loader, "exec_module", None)
        if run is None:
            return spec

        def exec_module(module):
            run(module)
            for sub in _PRELOADED:
                mod = sys.modules.get(f"scipy.linalg.{sub}")
                if mod is not None and not hasattr(module, sub):
                    setattr(module, sub, mod)

        loader.exec_module = exec_module
        return spec


def _linalg_extension_file(stem: str) -> Path | None:
    try:
        spec = importlib.util.find_spec("scipy")
        base = Path(next(iter(spec.submodule_search_locations or ()))) / "linalg"
    except (ImportError, ValueError, StopIteration, AttributeError, TypeError):
        return None
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = base / (stem + suffix)
        if path.is_file():
            return path
    return None


def load_linalg_extension(stem: str) -> types.ModuleType | None:
    """The compiled module ``scipy.linalg.<stem>`` loaded from its file, or ``None``.

    Registered in :data:`sys.modules` under its own name, without running
    ``scipy/linalg/__init__`` (about 0.15-0.3 s here); a later ``import
    scipy.linalg`` reuses the module and gets it as an attribute.  ``None`` where
    no such file is found (another SciPy layout): the caller imports it the
    ordinary way then, and also under ``COOPLIFT_LAPACK_PRELOAD=0``.  The one
    loader of SciPy extensions in cooplift (numba's LAPACK tables, the Riccati
    solver's ``_flapack`` and ``cython_lapack``).
    """
    name = f"scipy.linalg.{stem}"
    mod = sys.modules.get(name)
    if mod is not None:
        return mod
    if os.environ.get("COOPLIFT_LAPACK_PRELOAD") == "0":
        return None
    path = _linalg_extension_file(stem)
    if path is None:
        return None
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    package = sys.modules.get("scipy.linalg")
    if package is not None:
        setattr(package, stem, module)
    else:
        if not _PRELOADED:
            sys.meta_path.insert(0, _GiveSubmodules())
        _PRELOADED.append(stem)
    return module


def preload_lapack_modules() -> bool:
    """Load ``scipy.linalg.cython_blas``/``cython_lapack`` without ``scipy.linalg``.

    Returns True when both are in :data:`sys.modules` afterwards (preloaded now or
    imported before); False when switched off (``COOPLIFT_LAPACK_PRELOAD=0`` or
    ``COOPLIFT_NUMBA_REFRESH=1``) or
    when SciPy's files are not where this expects them (numba imports them the
    ordinary way then).
    """
    names = [f"scipy.linalg.{sub}" for sub in _LAPACK_MODULES]
    if all(n in sys.modules for n in names):
        return True
    off = os.environ.get("COOPLIFT_LAPACK_PRELOAD") == "0"
    if off or os.environ.get("COOPLIFT_NUMBA_REFRESH") == "1" or "scipy.linalg" in sys.modules:
        return False
    if any(_linalg_extension_file(sub) is None for sub in _LAPACK_MODULES):
        return False
    return all(load_linalg_extension(sub) is not None for sub in _LAPACK_MODULES)


fast_cache_loads()
preload_lapack_modules()
