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

Three more costs of a load are numba's, not the kernel's, and the lean loader
skips them (both are switched off with the rest by ``COOPLIFT_NUMBA_REFRESH=1``):

- numba compiles the LLVM functions of its runtime (reference counts, atomics)
  in every process before the first kernel runs, about 30 ms;
  :func:`initialize_runtime` compiles them once with object caching on, keeps the
  object code in ``cooplift/__pycache__/numba_runtime.<key>.nrt`` (the key names
  numba, llvmlite, Python, the CPU and the optimisation level) and loads it as a
  cached kernel is loaded;
- numba parses the whole LLVM bitcode stored beside each cached object to learn
  which names the object defines (about 60 % of a load: 0.8 MB of bitcode for a
  single-arm run).  :func:`_unserialize_lazily` reads the names from the object's
  ELF symbol table instead (the same set: ``tests/test_startup.py`` checks it) and
  parses the bitcode only when a new compile links the library.  Objects other
  than 64-bit little-endian ELF are loaded by numba's own code;
- unpickling a cached kernel's environments imports the module of each compiled
  function for its globals, which for numba's own implementation modules
  (``numba.np.arrayobj`` and what it imports, about 35 ms) only object-mode code
  reads; :func:`_rebuild_env_lazily` gives those environments their constants now
  and their module's globals when that module is imported.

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
import struct
import sys
import types
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "dependency_files",
    "fast_cache_loads",
    "initialize_runtime",
    "load_linalg_extension",
    "preload_lapack_modules",
    "refresh",
    "source_digest",
]


def _is_kernel(obj: Any) -> bool:
    return type(obj).__module__.startswith("numba.") and hasattr(obj, "py_func")


#: Per module name, the kernel modules its namespace reaches (:func:`_kernel_modules`),
#: kept once the module has finished importing (its namespace no longer grows).
_REACHES: dict[str, tuple[str, ...]] = {}


def _imported(mod: types.ModuleType) -> bool:
    return not getattr(getattr(mod, "__spec__", None), "_initializing", False)


#: Per module name, whether it holds a kernel (kept as :data:`_REACHES` is).
_HOLDS: dict[str, bool] = {}


def _holds_kernels(mod: types.ModuleType) -> bool:
    hit = _HOLDS.get(mod.__name__)
    if hit is None:
        hit = any(_is_kernel(v) for v in list(vars(mod).values()))
        if _imported(mod):
            _HOLDS[mod.__name__] = hit
    return hit


def _kernel_modules(ns: Mapping[str, Any]) -> Iterator[str]:
    for value in list(ns.values()):
        if _is_kernel(value):
            yield value.py_func.__module__
        elif isinstance(value, types.ModuleType) and _holds_kernels(value):
            yield value.__name__


def _reached(mod: types.ModuleType) -> tuple[str, ...]:
    hit = _REACHES.get(mod.__name__)
    if hit is None:
        hit = tuple(dict.fromkeys(_kernel_modules(vars(mod))))
        if _imported(mod):
            _REACHES[mod.__name__] = hit
    return hit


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
        todo.extend(_reached(mod))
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
    initialize_runtime(target_context)  # NRT symbols and functions: what loaded code calls
    with self._guard_against_spurious_io_errors():
        return self._load_overload(sig, target_context)


def _runtime_cache_file(codegen) -> Path:
    """Where the compiled NRT functions of this numba, LLVM and CPU are kept."""
    import llvmlite
    import numba
    from numba.core import config

    key = repr((numba.__version__, llvmlite.__version__, sys.version_info[:2],
                codegen.magic_tuple(), config.OPT, config.MACHINE_BITS))  # fmt: skip
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    return Path(__file__).resolve().parent / "__pycache__" / f"numba_runtime.{digest}.nrt"


def _runtime_library(ctx):
    """The NRT library numba's ``compile_nrt_functions`` builds, from its cached object code.

    The same IR module (``nrtdynmod.create_nrt_module``), compiled once with
    object caching on; later processes load that object code as numba loads a
    cached kernel (``unserialize_library``) instead of optimising and compiling
    the module again (about 30 ms of every process that runs a kernel).
    """
    import pickle

    from numba.core.runtime import nrtdynmod

    codegen = ctx.codegen()
    path = _runtime_cache_file(codegen)
    try:
        state = pickle.loads(path.read_bytes())
        if isinstance(state, tuple) and len(state) == 3 and state[:2] == ("nrt", "object"):
            return codegen.unserialize_library(state)
    except (OSError, pickle.UnpicklingError, EOFError, ValueError, TypeError):
        pass  # no (readable) cache yet: compile below
    ir_mod, library = nrtdynmod.create_nrt_module(ctx)
    library.enable_object_caching()
    library.add_ir_module(ir_mod)
    library.finalize()
    try:
        data = pickle.dumps(library.serialize_using_object_code())
        path.parent.mkdir(exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)  # whole or not at all, also with concurrent workers
    except OSError:  # a read-only install: compile again in the next process
        pass
    return library


def initialize_runtime(ctx) -> None:
    """numba's ``rtsys.initialize(ctx)``, with its compiled functions loaded from a cache.

    Numba compiles the few LLVM functions of its runtime (reference counting,
    atomics) in every process before the first kernel runs; this registers the
    same C helpers and takes the compiled functions from :func:`_runtime_library`.
    Used where a cached kernel is loaded (:func:`fast_cache_loads`); numba's own
    initialisation runs instead when its NRT debugging options are on, or where
    its runtime lacks the attributes relied on (checked against numba 0.68).
    """
    from numba.core import config
    from numba.core.compiler_lock import global_compiler_lock
    from numba.core.runtime import rtsys

    if getattr(rtsys, "_init", True):
        return
    if config.DEBUG_NRT or not hasattr(type(rtsys), "library"):
        rtsys.initialize(ctx)
        return
    from llvmlite import binding as ll
    from numba.core.runtime import _nrt_python as _nrt

    with global_compiler_lock:
        if rtsys._init:
            return
        if config.NRT_STATS:
            _nrt.memsys_enable_stats()
        for py_name, address in _nrt.c_helpers.items():  # as rtsys.initialize names them
            ll.add_symbol(py_name if py_name.startswith("_") else "NRT_" + py_name, address)
        rtsys._library = _runtime_library(ctx)
        rtsys._init = True


def _elf_defined_symbols(obj: bytes) -> set[str] | None:
    """Names of the symbols an ELF64 little-endian object file defines (``None``: not one).

    What numba reads from the parsed LLVM module beside a cached object: every
    function and global variable the library defines (section and file symbols
    and undefined references left out).
    """
    if obj[:4] != b"\x7fELF" or obj[4:6] != b"\x02\x01":  # ELFCLASS64, ELFDATA2LSB
        return None
    try:
        (shoff,) = struct.unpack_from("<Q", obj, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", obj, 0x3A)
        sections = [struct.unpack_from("<IIQQQQIIQQ", obj, shoff + i * shentsize)
                    for i in range(shnum)]  # fmt: skip
        names: set[str] = set()
        for _, kind, _, _, offset, size, link, _, _, _ in sections:
            if kind != 2:  # SHT_SYMTAB
                continue
            strings = sections[link][4]
            table = obj[offset : offset + size]
            for name, info, _, shndx, _, _ in struct.iter_unpack("<IBBHQQ", table):
                if shndx == 0 or not name or info & 0xF in (3, 4):  # undefined, section, file
                    continue
                start = strings + name
                names.add(obj[start : obj.index(b"\0", start)].decode())
    except (struct.error, IndexError, ValueError, UnicodeDecodeError):
        return None
    return names


def _unserialize_lazily(cls, codegen, state):  # a numba CodeLibrary classmethod
    """numba's ``_unserialize`` of a cached object, leaving its LLVM module unparsed.

    Numba parses the whole LLVM bitcode stored beside the machine code (most of
    a load's cost) to learn the names the library defines, and keeps the module
    to link it into a later compile.  The names are read from the object's own
    symbol table instead, and the bitcode is parsed only if a new compile links
    this library (:func:`_module_for_linking`).
    """
    name, kind, data = state
    names = _elf_defined_symbols(data[0]) if kind == "object" else None
    if names is None:
        return _NUMBA_CODELIB["_unserialize"].__func__(cls, codegen, state)
    object_code, shared_bitcode = data
    self = codegen.create_library(name)
    self.enable_object_caching()
    self._set_compiled_object(object_code)
    self._cooplift_bitcode = shared_bitcode
    self._finalize_final_module()
    self._codegen._engine._defined_symbols |= names
    return self


def _module_for_linking(self):  # a numba CodeLibrary method
    bitcode = self.__dict__.pop("_cooplift_bitcode", None)
    if bitcode is not None and self._shared_module is None:
        from llvmlite import binding as ll

        self._shared_module = ll.parse_bitcode(bitcode)
    return _NUMBA_CODELIB["_get_module_for_linking"](self)


#: Globals of environments rebuilt before their numba module was imported, by module.
_PENDING_GLOBALS: dict[str, list[dict[str, Any]]] = {}


def _rebuild_env_lazily(modname, consts, env_name):  # replaces numba's environment._rebuild_env
    """numba's ``_rebuild_env``, without importing a numba module for its globals.

    A cached kernel's code keeps an environment per compiled function (its
    constants, and its module's globals for object mode).  Unpickling one
    imports the function's module; for numba's own implementation modules
    (``numba.np.arrayobj`` and what it imports: about 35 ms) nothing reads those
    globals, since only object-mode code does.  Such an environment gets its
    constants now and a globals dict that is filled from the module when it is
    imported (numba's compiler imports it before any compile).
    """
    from numba.core import environment

    env = environment.lookup_environment(env_name)
    if env is not None:
        return env
    original = _NUMBA_ENV.get("_rebuild_env")
    if original is None:  # switched off (COOPLIFT_NUMBA_REFRESH=1): numba's own
        original = environment._rebuild_env
        if original is _rebuild_env_lazily:  # pragma: no cover - installed implies recorded
            raise RuntimeError("cooplift: numba's _rebuild_env was replaced but not recorded")
        return original(modname, consts, env_name)
    if not isinstance(modname, str) or not modname.startswith("numba.") or modname in sys.modules:
        return original(modname, consts, env_name)
    scope: dict[str, Any] = {"__name__": modname}
    env = environment.Environment(scope)
    env.consts[:] = consts
    env.env_name = env_name
    environment.Environment._memo[env_name] = env
    if not _PENDING_GLOBALS:
        sys.meta_path.insert(0, _FillGlobals())
    _PENDING_GLOBALS.setdefault(modname, []).append(scope)
    return env


# An environment pickled while this replacement is installed (a kernel compiled and
# cached in this process) names its rebuild function by where it is found; named as
# numba's own, a cache file stays loadable by numba alone, with or without cooplift
# or its loader (``COOPLIFT_NUMBA_REFRESH=1``).
_rebuild_env_lazily.__module__ = "numba.core.environment"
_rebuild_env_lazily.__qualname__ = "_rebuild_env"


class _FillGlobals:
    """An import hook: when a module of :data:`_PENDING_GLOBALS` has been imported, copy
    its namespace into the environments' globals waiting for it."""

    def find_spec(self, name, path=None, target=None):
        if name not in _PENDING_GLOBALS:
            return None
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            spec = find(name, path, target) if find is not None and finder is not self else None
            if spec is not None:
                break
        else:
            return None
        run = getattr(spec.loader, "exec_module", None)
        if run is None:  # pragma: no cover - numba's modules are source files
            return spec

        def exec_module(module):
            run(module)
            for scope in _PENDING_GLOBALS.pop(name, ()):
                scope.update(vars(module))
            if not _PENDING_GLOBALS and self in sys.meta_path:
                sys.meta_path.remove(self)

        spec.loader.exec_module = exec_module
        return spec


#: numba's own functions that :func:`fast_cache_loads` replaces.
_NUMBA_ENV: dict[str, Any] = {}


def _lazy_environments(environment_module) -> bool:
    current = getattr(environment_module, "_rebuild_env", None)
    if current is _rebuild_env_lazily:
        return True
    needed = ("Environment", "lookup_environment")
    if current is None or not all(hasattr(environment_module, n) for n in needed):
        return False
    if not hasattr(environment_module.Environment, "_memo"):
        return False
    _NUMBA_ENV["_rebuild_env"] = current
    environment_module._rebuild_env = _rebuild_env_lazily
    return True


#: numba's own CodeLibrary methods that :func:`fast_cache_loads` replaces.
_NUMBA_CODELIB: dict[str, Any] = {}


def _lazy_bitcode(codegen_module) -> bool:
    lib = codegen_module.CPUCodeLibrary
    if lib.__dict__.get("_get_module_for_linking") is _module_for_linking:
        return True
    engine = getattr(codegen_module, "JitEngine", None)
    needed = ("_unserialize", "_get_module_for_linking", "_finalize_final_module",
              "_set_compiled_object", "enable_object_caching")  # fmt: skip
    if engine is None or not all(n in vars(lib) or hasattr(lib, n) for n in needed):
        return False
    if not hasattr(engine, "_load_defined_symbols") or "_unserialize" not in vars(lib):
        return False
    _NUMBA_CODELIB.update(_unserialize=vars(lib)["_unserialize"],
                          _get_module_for_linking=lib._get_module_for_linking)  # fmt: skip
    lib._unserialize = classmethod(_unserialize_lazily)
    lib._get_module_for_linking = _module_for_linking
    return True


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
    from numba.core import codegen, environment

    cache.load_overload = _load_overload_without_refresh
    _lazy_bitcode(codegen)
    _lazy_environments(environment)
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
