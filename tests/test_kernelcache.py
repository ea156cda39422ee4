"""Importing and running cooplift leaves numba as it is for the user's own code.

cooplift's lean loader of cached kernels is given to cooplift's dispatchers
only (subclasses of numba's cache classes, see ``cooplift._kernelcache``).
In a fresh process: numba's classes and functions are the same objects before
and after cooplift ran a scenario, the user's own ``@njit(cache=True)``
function keeps numba's cache class, and it compiles, caches and loads exactly
as in a process that never imported cooplift (the same cache hits, the same
numba modules imported by the load).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

_USER = textwrap.dedent(
    """
    import numpy as np
    from numba import njit

    @njit(cache=True)
    def smooth(x, a):
        out = np.empty_like(x)
        acc = x[0]
        for i in range(x.shape[0]):
            acc = a * acc + (1.0 - a) * x[i]
            out[i] = acc
        return out
    """
)

_PROBE = textwrap.dedent(
    """
    import json, sys
    import numba
    from numba.core import caching, codegen, compiler, environment
    from numba.core.runtime import rtsys
    OWN = {
        "Cache.load_overload": (caching.Cache, "load_overload"),
        "FunctionCache": (caching, "FunctionCache"),
        "FunctionCache._impl_class": (caching.FunctionCache, "_impl_class"),
        "IndexDataCacheFile._load_data": (caching.IndexDataCacheFile, "_load_data"),
        "CompileResultCacheImpl.rebuild": (caching.CompileResultCacheImpl, "rebuild"),
        "CPUCodeLibrary._unserialize": (codegen.CPUCodeLibrary, "_unserialize"),
        "CPUCodeLibrary._get_module_for_linking":
            (codegen.CPUCodeLibrary, "_get_module_for_linking"),
        "JITCPUCodegen._library_class": (codegen.JITCPUCodegen, "_library_class"),
        "CompileResult._rebuild": (compiler.CompileResult, "_rebuild"),
        "environment._rebuild_env": (environment, "_rebuild_env"),
        "rtsys.initialize": (type(rtsys), "initialize"),
    }
    def identities():
        return {k: id(vars(o).get(n, getattr(o, n))) for k, (o, n) in OWN.items()}
    before = identities()
    hooks = list(sys.meta_path)
    with_cooplift = sys.argv[1] == "cooplift"
    lean = None
    if with_cooplift:
        from cooplift.scenarios import load_scenario
        assert load_scenario("single-arm-line").run().status.value == "completed"
        from cooplift.plants import _arm_kernels
        lean = type(_arm_kernels.mass_matrix_terms._cache).__name__
    import numpy as np
    sys.path.insert(0, sys.argv[2])
    import user_kernels
    x = np.linspace(0.0, 1.0, 50)
    y = user_kernels.smooth(x, 0.5)
    ref = np.empty_like(x); acc = x[0]
    for i in range(x.size):
        acc = 0.5 * acc + 0.5 * x[i]; ref[i] = acc
    f = user_kernels.smooth
    after = identities()
    import scipy.linalg
    print(json.dumps({
        "changed": sorted(k for k in before if before[k] != after[k]),
        "cache_class": type(f._cache).__module__ + "." + type(f._cache).__qualname__,
        "impl_class": type(f._cache._impl).__qualname__,
        "file_class": type(f._cache._cache_file).__qualname__,
        "hits": len(f.stats.cache_hits), "misses": len(f.stats.cache_misses),
        "same": bool(np.array_equal(y, ref)),
        "after_the_load": sorted(m for m in ("numba.np.arraymath", "numba.np.linalg")
                                 if m in sys.modules),
        "hooks_left": [type(h).__name__ for h in sys.meta_path if h not in hooks],
        "linalg_attrs": all(getattr(scipy.linalg, n) is sys.modules.get("scipy.linalg." + n)
                            for n in ("cython_blas", "cython_lapack")),
        "lean": lean,
    }))
    """
)


def _probe(which: str, folder, env) -> dict:
    p = subprocess.run(
        [sys.executable, "-c", _PROBE, which, str(folder)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("first", ["numba", "cooplift"])
def test_cooplift_changes_nothing_of_numba_for_the_users_own_cached_kernels(tmp_path, first):
    """The same user kernel, its cache filled by a process with or without cooplift, then
    loaded by both: numba's objects unchanged, numba's classes, numba's cache behaviour."""
    folder = tmp_path / "user"
    folder.mkdir()
    (folder / "user_kernels.py").write_text(_USER)
    # numba's own loader for every kernel; the cache where this process has it (under `make
    # test`, NUMBA_CACHE_DIR: the suite's kernels are found compiled there, and the user's
    # kernel, a new file each time, is compiled, cached and loaded as beside its file)
    env = dict(os.environ)
    env.pop("COOPLIFT_NUMBA_REFRESH", None)
    second = "cooplift" if first == "numba" else "numba"
    runs = [_probe(first, folder, env), _probe(second, folder, env), _probe(first, folder, env)]
    for run in runs:
        assert run["changed"] == []  # numba's classes and functions: the same objects
        assert run["cache_class"] == "numba.core.caching.FunctionCache"
        assert run["impl_class"] == "CompileResultCacheImpl"
        assert run["file_class"] == "IndexDataCacheFile"
        assert run["same"] and run["linalg_attrs"]
        assert run["hooks_left"] == []  # cooplift's one-shot import hooks are gone
    assert [(r["hits"], r["misses"]) for r in runs] == [(0, 1), (1, 0), (1, 0)]
    # numba's own loader refreshes its registries for the user's kernel, with cooplift too
    assert (
        runs[1]["after_the_load"]
        == runs[2]["after_the_load"]
        == ["numba.np.arraymath", "numba.np.linalg"]
    )
    lean = [r["lean"] for r in runs if r["lean"] is not None]
    assert lean and set(lean) == {"LeanFunctionCache"}  # cooplift's own kernels: lean
