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
about 0.3 s of a 1 s command, needed to compile but not to load.  :func:`refresh`
therefore also *adopts* the module's kernels (:func:`adopt`): the cache objects
of each ``@njit(cache=True)`` dispatcher the module defines are switched to
cooplift's subclasses of numba's ``FunctionCache``, its cache file and its
implementation (:func:`_lean_classes`), whose load initialises only the numba
runtime (the symbols loaded code calls) and loads.  Nothing is loaded at
import: a kernel loads its cached code at its first call, as numba's lazy
dispatchers do.  numba's own classes and functions are not changed, so the
user's own ``@njit(cache=True)`` functions load and compile exactly as without
cooplift (``tests/test_kernelcache.py`` checks it in a fresh process).
A cache miss still compiles as before: numba's compiler refreshes both contexts
itself before compiling.  ``COOPLIFT_NUMBA_REFRESH=1`` keeps numba's own
behaviour for cooplift's kernels too, and so does a numba without the internals
this relies on (the range it is tested with is pinned in ``pyproject.toml``).

Three more costs of a load are numba's, not the kernel's, and the lean loader
skips them for cooplift's kernels (switched off with the rest by
``COOPLIFT_NUMBA_REFRESH=1``):

- numba compiles the LLVM functions of its runtime (reference counts, atomics)
  in every process before the first kernel runs, about 30 ms;
  :func:`initialize_runtime` compiles them once with object caching on, keeps the
  object code in ``cooplift/__pycache__/numba_runtime.<key>.nrt`` (the key names
  numba, llvmlite, Python, the CPU and the optimisation level) and loads it as a
  cached kernel is loaded;
- numba parses the whole LLVM bitcode stored beside each cached object to learn
  which names the object defines (about 60 % of a load: 0.8 MB of bitcode for a
  single-arm run).  :func:`_unserialize_lazily` reads the names from the object's
  ELF symbol table instead (the same set: ``tests/test_lazy.py`` checks it),
  into a library of a subclass of numba's (:func:`_lean_library_class`) that
  parses the bitcode only when a new compile links it.  Objects other than
  64-bit little-endian ELF are loaded by numba's own code;
- unpickling a cached kernel's environments imports the module of each compiled
  function for its globals, which for numba's own implementation modules
  (``numba.np.arrayobj`` and what it imports, about 35 ms) only object-mode code
  reads; cooplift's cache file unpickles with :class:`_LeanUnpickler`, whose
  :func:`_rebuild_env_lazily` gives those environments their constants now and
  their module's globals when that module is imported (a one-shot import hook,
  :class:`_FillGlobals`, that removes itself once they are filled).

Loaded code that calls LAPACK or BLAS (``np.linalg.solve``, ``@`` on matrices)
takes the routines from SciPy's Cython modules ``scipy.linalg.cython_lapack``
and ``cython_blas``: numba's C helper imports them by name at the first call,
and importing a submodule runs its package first, ``scipy.linalg`` with all of
its Python (about 0.15 s of CPU here, for two tables of function pointers).
:func:`preload_lapack_modules`, called by the first lean load, loads the two
extension modules from their files instead (the same modules, registered under
the same names), and gives them to ``scipy.linalg`` as attributes when that
package is imported later, as its own import would have (a one-shot import hook
that removes itself then).  The Riccati solver loads ``_flapack`` and ``cython_lapack``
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
import pickle
import struct
import sys
import types
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "adopt",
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
    adopt(ns)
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


def _runtime_cache_file(codegen) -> Path:
    """Where the compiled NRT functions of this numba, LLVM and CPU are kept."""
    import llvmlite
    import numba
    from numba.core import config

    key = repr(
        (
            numba.__version__,
            llvmlite.__version__,
            sys.version_info[:2],
            codegen.magic_tuple(),
            config.OPT,  # type: ignore[attr-defined]  # numba's config sets it at run time
            config.MACHINE_BITS,
        )
    )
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
            return _unserialize_lazily(codegen, state) or codegen.unserialize_library(state)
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
    Used where a cached kernel is loaded (the lean loader of :func:`_lean_classes`); numba's own
    initialisation runs instead when its NRT debugging options are on, or where
    its runtime lacks the attributes relied on (checked against numba 0.68).
    """
    from numba.core import config
    from numba.core.compiler_lock import global_compiler_lock
    from numba.core.runtime import rtsys

    if getattr(rtsys, "_init", True):
        return
    if config.DEBUG_NRT or not hasattr(type(rtsys), "library"):  # type: ignore[attr-defined]  # set at run time
        rtsys.initialize(ctx)
        return
    from llvmlite import binding as ll
    from numba.core.runtime import _nrt_python as _nrt  # type: ignore[attr-defined]  # a C extension

    with global_compiler_lock:
        if rtsys._init:
            return
        if config.NRT_STATS:  # type: ignore[attr-defined]  # set at run time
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
        sections = [
            struct.unpack_from("<IIQQQQIIQQ", obj, shoff + i * shentsize) for i in range(shnum)
        ]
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


def _unserialize_lazily(codegen, state):
    """numba's ``CPUCodeLibrary._unserialize`` of a cached object, its LLVM module unparsed.

    Numba parses the whole LLVM bitcode stored beside the machine code (most of
    a load's cost) to learn the names the library defines, and keeps the module
    to link it into a later compile.  The names are read from the object's own
    symbol table instead, and the bitcode is parsed only if a new compile links
    this library (``_get_module_for_linking`` of :func:`_lean_library_class`).
    ``None`` for anything else (numba's own ``unserialize_library`` then).
    """
    name, kind, data = state
    names = _elf_defined_symbols(data[0]) if kind == "object" else None
    if names is None:
        return None
    object_code, shared_bitcode = data
    self = _lean_library_class(codegen._library_class)(codegen, name)
    self.enable_object_caching()
    self._set_compiled_object(object_code)
    self._cooplift_bitcode = shared_bitcode
    self._finalize_final_module()
    self._codegen._engine._defined_symbols |= names
    return self


#: Per numba library class, its subclass whose instances parse their bitcode when linked.
_LEAN_LIBRARIES: dict[type, type] = {}


def _lean_library_class(base: type) -> type:
    """A subclass of numba's ``base`` library class for libraries loaded unparsed.

    Only the libraries :func:`_unserialize_lazily` creates are of this class;
    numba's own class is left as it is.
    """
    cls = _LEAN_LIBRARIES.get(base)
    if cls is None:

        def _get_module_for_linking(self):
            bitcode = self.__dict__.pop("_cooplift_bitcode", None)
            if bitcode is not None and self._shared_module is None:
                from llvmlite import binding as ll

                self._shared_module = ll.parse_bitcode(bitcode)
            return base._get_module_for_linking(self)

        cls = type(
            f"Lean{base.__name__}",
            (base,),
            {
                "__module__": __name__,
                "_get_module_for_linking": _get_module_for_linking,
                "__doc__": "A cached numba library whose LLVM bitcode is parsed when it is linked.",
            },
        )
        _LEAN_LIBRARIES[base] = cls
    return cls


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
    original = environment._rebuild_env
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


class _LeanUnpickler(pickle.Unpickler):
    """Unpickles a cached kernel with :func:`_rebuild_env_lazily` for numba's ``_rebuild_env``.

    Only the streams cooplift's cache files read (:func:`_lean_classes`) use it.
    """

    def find_class(self, module, name):
        if module == "numba.core.environment" and name == "_rebuild_env":
            return _rebuild_env_lazily
        return super().find_class(module, name)


#: The parameters of numba's ``CompileResult._rebuild`` that :func:`_rebuild_lean` mirrors.
_REBUILD_PARAMS = (
    "target_context",
    "libdata",
    "fndesc",
    "env",
    "signature",
    "objectmode",
    "lifted",
    "typeann",
    "reload_init",
    "referenced_envs",
)


def _rebuild_lean(
    result_class,
    target_context,
    libdata,
    fndesc,
    env,
    signature,
    objectmode,
    lifted,
    typeann,
    reload_init,
    referenced_envs,
):
    """numba's ``CompileResult._rebuild``, its library loaded by :func:`_unserialize_lazily`."""
    if reload_init:
        for fn in reload_init:
            fn()
    codegen = target_context.codegen()
    library = _unserialize_lazily(codegen, libdata) or codegen.unserialize_library(libdata)
    cfunc = target_context.get_executable(library, fndesc, env)
    cr = result_class(
        target_context=target_context,
        typing_context=target_context.typing_context,
        library=library,
        environment=env,
        entry_point=cfunc,
        fndesc=fndesc,
        type_annotation=typeann,
        signature=signature,
        objectmode=objectmode,
        lifted=lifted,
        typing_error=None,
        call_helper=None,
        metadata=None,
        reload_init=reload_init,
        referenced_envs=referenced_envs,
    )
    for e in referenced_envs:
        library.codegen.set_env(e.env_name, e)
    return cr


#: ``(cache, cache file, cache implementation)`` classes of :func:`_lean_classes`, once built.
_LEAN: list[tuple[type, type, type]] = []


def _lean_classes() -> tuple[type, type, type] | None:
    """cooplift's subclasses of numba's ``FunctionCache``, its cache file and implementation.

    A dispatcher that :func:`adopt` gives them loads its cached code the lean
    way; every other dispatcher (the user's own) keeps numba's classes, which
    are not changed.  ``None`` where numba lacks the internals relied on (then
    nothing is adopted: numba loads as it does).
    """
    if _LEAN:
        return _LEAN[0]
    import inspect

    from numba.core import caching, compiler
    from numba.core.runtime import rtsys

    needed = (
        hasattr(caching, "FunctionCache") and hasattr(caching, "IndexDataCacheFile"),
        hasattr(caching, "CompileResultCacheImpl") and hasattr(rtsys, "initialize"),
        all(
            hasattr(caching.Cache, n)
            for n in ("_load_overload", "_guard_against_spurious_io_errors")
        ),
        all(hasattr(caching.IndexDataCacheFile, n) for n in ("_load_data", "_data_path")),
    )
    if not all(needed):
        return None
    try:
        rebuild: Any = compiler.CompileResult._rebuild  # a classmethod: its function is __func__
        params = tuple(inspect.signature(rebuild.__func__).parameters)
    except (AttributeError, TypeError, ValueError):
        return None
    if params[1:] != _REBUILD_PARAMS:
        return None

    class LeanCacheFile(caching.IndexDataCacheFile):
        """numba's cache file, its data unpickled by :class:`_LeanUnpickler`."""

        def _load_data(self, name):
            with open(self._data_path(name), "rb") as f:
                return _LeanUnpickler(f).load()

    class LeanCacheImpl(caching.CompileResultCacheImpl):
        """numba's implementation, a cached library loaded by :func:`_unserialize_lazily`."""

        def rebuild(self, target_context, payload):
            return _rebuild_lean(compiler.CompileResult, target_context, *payload)

    class LeanFunctionCache(caching.FunctionCache):
        """numba's cache of one function, loaded without refreshing the target context.

        numba's ``load_overload`` first refreshes the target context (imports
        every lowering registry: needed to compile, not to load); this
        initialises only the runtime (:func:`initialize_runtime`) and SciPy's
        LAPACK tables (:func:`preload_lapack_modules`), then loads.  A miss
        returns None, and the dispatcher compiles as numba does.
        """

        _impl_class = LeanCacheImpl

        def load_overload(self, sig, target_context):
            initialize_runtime(target_context)
            preload_lapack_modules()
            with self._guard_against_spurious_io_errors():
                return self._load_overload(sig, target_context)

    for cls in (LeanCacheFile, LeanCacheImpl, LeanFunctionCache):
        cls.__module__ = __name__
    _LEAN.append((LeanFunctionCache, LeanCacheFile, LeanCacheImpl))
    return _LEAN[0]


def fast_cache_loads() -> bool:
    """Whether :func:`adopt` gives cooplift's kernels the lean loader (nothing is installed).

    False when switched off with ``COOPLIFT_NUMBA_REFRESH=1`` or when numba
    lacks the internals this relies on (numba's own loader is used then).
    """
    if os.environ.get("COOPLIFT_NUMBA_REFRESH") == "1":
        return False
    return _lean_classes() is not None


def adopt(ns: Mapping[str, Any]) -> int:
    """Give the cached kernels defined in module ``ns`` cooplift's lean loader; how many.

    Each ``@njit(cache=True)`` dispatcher of the module (not one it imported
    from elsewhere) has its cache objects switched to the subclasses of
    :func:`_lean_classes`; numba's classes and every other dispatcher are left
    as they are.  Called by :func:`refresh` and for generated loop modules.
    Nothing is loaded now: a kernel loads its cached code at its first call.
    """
    name = ns.get("__name__")
    if not fast_cache_loads():
        return 0
    lean_cache, lean_file, lean_impl = _LEAN[0]
    base: Any = lean_cache.__mro__[1]
    done = 0
    for value in list(ns.values()):
        if not _is_kernel(value) or value.py_func.__module__ != name:
            continue
        cache: Any = getattr(value, "_cache", None)
        if cache.__class__ is base:
            cache.__class__ = lean_cache
            cache._impl.__class__ = lean_impl
            cache._cache_file.__class__ = lean_file
            done += 1
        elif type(cache) is lean_cache:
            done += 1
    return done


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
        found = spec.submodule_search_locations if spec is not None else None
        base = Path(next(iter(found or ()))) / "linalg"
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
